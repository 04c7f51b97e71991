"""Hertz–Mindlin contact law with Coulomb friction (§II A, eqs. 3–6, App. A).

Conventions.  For a pair (i, j) the unit normal ``n`` points from i to j and the
overlap (normal deflection) is ``h = R_i + R_j - |r_ij|``.  The force that i
exerts on j is ``F = N n + T``; grain j receives ``+F``, grain i ``-F``.

* Normal force (eq. 3 integrated): ``N = (4/3) E* sqrt(R*) h^{3/2}`` with
  ``E* = Ẽ/2`` and ``R* = R_i R_j/(R_i+R_j)``; for equal spheres of diameter a
  this is ``N = (Ẽ √a / 3) h^{3/2}`` and ``K_N = dN/dh = (Ẽ√a/2) h^{1/2}``.
* Tangential force, incremental (eq. 4): ``dT = -K_T du_T`` with
  ``K_T = alpha_T K_N``, ``du_T`` the tangential relative displacement of j's
  contact point with respect to i's.
* Elata–Berryman rescaling (App. A, eq. A1): when h decreases,
  ``T <- T (K_T(h_new)/K_T(h_old)) = T (N_new/N_old)^{1/3}``.
* Objectivity: the stored T is carried with the rolling of the normal (projected
  on the new tangent plane, magnitude kept) and rotated about n by the mean spin
  of the pair, exactly (Rodrigues), so a rigid rotation leaves ``|T|`` unchanged.
* Coulomb: ``|T| <= mu N``; ``mu = inf`` never slides, ``mu = 0`` has no T.
* Normal viscous damping, a fraction ``zeta`` of critical for the pair's
  reduced mass: ``N_visc = -zeta * 2 sqrt(m* K_N) dh/dt`` ... added to the
  elastic part, and the total normal force is clipped at 0 (no attraction).

The kernels take a few typed records (named tuples, which numba compiles as structs): :class:`Grains`
(per-grain arrays), :class:`PairList` (the Verlet list, its contact history and its build reference),
:class:`ContactParams` (the law's constants) and :class:`Buffers` (per-chunk scratch of the time loop).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from beadpack.core.material import Material
from beadpack.engine.contact_law import ContactLaw, mu_code
from beadpack.engine.geometry import min_image
from beadpack.engine.hertz import hertz_force_from_stiffness_1, hertz_stiffness_1

#: number of columns of the per-pair output buffer of :func:`pair_forces`
NCOL = 15


# ---------------------------------------------------------------------------
# the kernels' records
# ---------------------------------------------------------------------------


class Grains(NamedTuple):
    """Per-grain arrays (SI), one row per grain; the kernels update ``pos``, ``vel``, ``omega``,
    ``force`` and ``torque`` in place."""

    pos: np.ndarray  # (n, 3) positions in [0, L)
    vel: np.ndarray  # (n, 3) velocities relative to the affine flow (eq. 8)
    omega: np.ndarray  # (n, 3) angular velocities
    radius: np.ndarray  # (n,)
    mass: np.ndarray  # (n,)
    inertia: np.ndarray  # (n,) moments of inertia
    force: np.ndarray  # (n, 3) net force of the last step
    torque: np.ndarray  # (n, 3) net torque of the last step


class PairList(NamedTuple):
    """The Verlet list with its per-pair history (updated in place) and the reference of its build."""

    i: np.ndarray  # (m,) int32, i < j
    j: np.ndarray  # (m,) int32
    active: np.ndarray  # (m,) int8: 0 = the pair is left out (a restricted contact set)
    tang: np.ndarray  # (m, 3) stored tangential force
    h_prev: np.ndarray  # (m,) overlap at the last update (0: not in contact)
    bounds: np.ndarray  # (nchunk + 1,) int64 pair chunks of the time loop (:func:`chunk_bounds`)
    ref_pos: np.ndarray  # (n, 3) positions at the build
    ref_L: np.ndarray  # (3,) cell at the build
    skin: float  # the list holds every pair closer than R_i + R_j + skin


class ContactParams(NamedTuple):
    """Constants of the contact law as the kernels take them (:func:`contact_params`)."""

    e_tilde: float  # Ẽ = E/(1−ν²)
    alpha_t: float  # K_T/K_N (eq. 4)
    mu: float  # friction coefficient, -1 for μ = ∞ (:func:`beadpack.engine.contact_law.mu_code`)
    zeta: float  # normal damping, fraction of critical


class Buffers(NamedTuple):
    """Per-chunk scratch of the time loop; one chunk per thread, so no two threads write the same memory."""

    acc: np.ndarray  # (nchunk * n, 6) force (0–2) and torque (3–5) blocks of the pair chunks, zero between steps
    virial: np.ndarray  # (nchunk, 3) diagonal virial Σ F_α r_α of each pair chunk (eq. 1)
    h_max: np.ndarray  # (nchunk,) largest overlap of each pair chunk
    kin: np.ndarray  # (nchunk, 3) Σ m v_α² of each grain chunk
    disp_max: np.ndarray  # (nchunk,) largest squared non-affine displacement since the build, per grain chunk
    grain_bounds: np.ndarray  # (nchunk + 1,) int64 grain chunks


def contact_params(material: Material, law: ContactLaw) -> ContactParams:
    """The kernels' view of a material and a contact law."""
    return ContactParams(float(material.E_tilde), float(material.alpha_T), mu_code(law.mu), float(law.zeta))


# ---------------------------------------------------------------------------
# the pair kernel
# ---------------------------------------------------------------------------


@nb.njit(cache=True, fastmath=False, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(cache=True, fastmath=True, inline="always")
def _branch(xi, yi, zi, xj, yj, zj, Lx, Ly, Lz):
    """Branch vector from i to j (minimum image) and its squared length; scalars only."""
    dx = min_image(xj - xi, Lx)
    dy = min_image(yj - yi, Ly)
    dz = min_image(zj - zi, Lz)
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@nb.njit(cache=True, fastmath=True, inline="always")
def _normal_part(b, ri, rj, e_tilde):
    """The normal geometry and Hertz force of a touching pair, the part that every contact law shares:
    ``(d, irs, nx, ny, nz, h, kn, n_el)``, the centre distance, 1/(R_i + R_j), the unit normal from i to j,
    the overlap, K_N and the elastic N (eq. 3).  ``b = (dx, dy, dz, d2)`` as :func:`_branch` gives it."""
    dx, dy, dz, d2 = b
    rs = ri + rj
    d = math.sqrt(d2)
    inv = 1.0 / d
    irs = 1.0 / rs
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    h = rs - d
    kn = hertz_stiffness_1(h, ri * rj * irs, e_tilde)
    n_el = hertz_force_from_stiffness_1(kn, h)
    return d, irs, nx, ny, nz, h, kn, n_el


@nb.njit(cache=True, fastmath=True, inline="always")
def _damped_normal_force(n_el, kn, mi, mj, vn, zeta):
    """Elastic plus viscous normal force, never attractive: ``N = N_el − ζ 2 √(m* K_N) dh/dt`` clipped at 0,
    with ``vn = −dh/dt`` the normal relative velocity (module docstring)."""
    n_tot = n_el - zeta * 2.0 * math.sqrt(mi * mj / (mi + mj) * kn) * vn
    if n_tot < 0.0:
        n_tot = 0.0
    return n_tot


@nb.njit(cache=True, fastmath=True, inline="always")
def _contact_law(b, ri, rj, mi, mj, dv, wi, wj, t, hp, e, law, dt):
    """The contact law of one touching pair (module docstring); scalars and tuples of scalars only.

    ``b = (dx, dy, dz, d2)`` is the branch vector from i to j and its square, ``dv = v_j - v_i``,
    ``wi``, ``wj`` the spins, ``t`` and ``hp`` the stored tangential force and overlap (``hp = 0``: a
    new contact), ``e`` the strain rate of the cell, ``law`` a :class:`ContactParams`.  Returns
    ``(fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz)``: the force on j, ``q = n x T``
    (the torques are ``-li q`` on i and ``-lj q`` on j), the lever arms, the total and elastic normal
    force, the overlap and the new tangential force.  Taking no arrays keeps reference counting out of
    the pair loop.
    """
    dx, dy, dz, _ = b
    dvx, dvy, dvz = dv
    wix, wiy, wiz = wi
    wjx, wjy, wjz = wj
    tx, ty, tz = t
    ex, ey, ez = e
    e_tilde, alpha_t, mu, zeta = law
    d, irs, nx, ny, nz, h, kn, n_el = _normal_part(b, ri, rj, e_tilde)
    # lever arms that sum to |r_ij|: a rigid rotation of the pair then gives
    # no relative motion of the contact points (objectivity)
    li = ri * d * irs
    lj = rj * d * irs
    # relative velocity of j's contact point with respect to i's, including
    # the affine part of the cell motion (eq. 8)
    # omega_i x (li n) and omega_j x (-lj n)
    cix, ciy, ciz = _cross(wix, wiy, wiz, nx, ny, nz)
    cjx, cjy, cjz = _cross(wjx, wjy, wjz, nx, ny, nz)
    vx = dvx - ex * dx - lj * cjx - li * cix
    vy = dvy - ey * dy - lj * cjy - li * ciy
    vz = dvz - ez * dz - lj * cjz - li * ciz
    vn = vx * nx + vy * ny + vz * nz
    n_tot = _damped_normal_force(n_el, kn, mi, mj, vn, zeta)
    if mu == 0.0:
        tx = 0.0
        ty = 0.0
        tz = 0.0
    else:
        if hp <= 0.0:
            # a new contact: no stored tangential force
            tx = 0.0
            ty = 0.0
            tz = 0.0
        else:
            # Carry T with the rolling normal (project it on the new tangent plane and keep its
            # magnitude), rotate it about n by the mean spin of the pair (exactly), and scale it
            # with K_T when the contact recedes (Elata–Berryman).  The scalar factors are formed
            # apart from the vector and applied once, which keeps the dependency chain short.
            t2 = tx * tx + ty * ty + tz * tz
            if t2 > 0.0:
                tn = tx * nx + ty * ny + tz * nz
                tx -= tn * nx
                ty -= tn * ny
                tz -= tn * nz
                # magnitude: sqrt(t2/p2) = 1/sqrt(1 - x) with x = tn²/t2, tiny for a normal
                # that turns by ω dt: a series exact to round-off
                x = tn * tn / t2
                if x < 1e-4:
                    s = 1.0 + x * (0.5 + x * (0.375 + x * 0.3125))
                elif x < 1.0:
                    s = math.sqrt(1.0 / (1.0 - x))
                else:
                    s = 1.0
                if h < hp:
                    s *= math.sqrt(h / hp)
                th = 0.5 * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz) * dt
                # cos and sin by their series: exact to round-off for |θ| < 1e-2
                # (θ = ω dt is tiny) and much cheaper than the library calls
                if abs(th) < 1e-2:
                    t2h = th * th
                    c = 1.0 - 0.5 * t2h * (1.0 - t2h / 12.0)
                    sn = th * (1.0 - t2h / 6.0 * (1.0 - t2h / 20.0))
                else:
                    c = math.cos(th)
                    sn = math.sin(th)
                c *= s
                sn *= s
                qx, qy, qz = _cross(nx, ny, nz, tx, ty, tz)
                tx = tx * c + qx * sn
                ty = ty * c + qy * sn
                tz = tz * c + qz * sn
        # incremental tangential elasticity
        kdt = alpha_t * kn * dt
        tx -= kdt * (vx - vn * nx)
        ty -= kdt * (vy - vn * ny)
        tz -= kdt * (vz - vn * nz)
        # Coulomb cap on the elastic normal force
        if mu > 0.0:
            tmax = mu * n_el
            t2 = tx * tx + ty * ty + tz * tz
            if t2 > tmax * tmax:
                s = tmax / math.sqrt(t2)
                tx *= s
                ty *= s
                tz *= s
    qx, qy, qz = _cross(nx, ny, nz, tx, ty, tz)
    return (n_tot * nx + tx, n_tot * ny + ty, n_tot * nz + tz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz)


@nb.njit(cache=True, fastmath=True, inline="always")
def _frictionless_law(b, ri, rj, mi, mj, dv, e, law):
    """:func:`_contact_law` of a frictionless pair (``law.mu == 0``): ``(fx, fy, fz, h)``, the force on j
    and the overlap.

    Without a tangential force there is no torque, and the spins drop out of the normal relative velocity
    (``(ω × n) · n = 0``), so the lever arms and the spin terms are left out.  The force is the full law's to
    round-off, not bit for bit (LLVM contracts the shorter expressions differently; tests/test_dynamics.py).
    """
    dx, dy, dz, _ = b
    dvx, dvy, dvz = dv
    ex, ey, ez = e
    e_tilde, alpha_t, mu, zeta = law
    d, irs, nx, ny, nz, h, kn, n_el = _normal_part(b, ri, rj, e_tilde)
    vx = dvx - ex * dx
    vy = dvy - ey * dy
    vz = dvz - ez * dz
    vn = vx * nx + vy * ny + vz * nz
    n_tot = _damped_normal_force(n_el, kn, mi, mj, vn, zeta)
    return n_tot * nx, n_tot * ny, n_tot * nz, h


@nb.njit(cache=True, fastmath=True)
def _table_chunk(lo, hi, grains, pairs, L, e, law, dt, out, update_history):
    """:func:`pair_forces` for the pairs ``lo:hi``; serial."""
    pos, vel, omega, radius, mass = grains.pos, grains.vel, grains.omega, grains.radius, grains.mass
    pair_i, pair_j, active, tang, h_prev = pairs.i, pairs.j, pairs.active, pairs.tang, pairs.h_prev
    Lx, Ly, Lz = L[0], L[1], L[2]
    for k in range(lo, hi):
        i = pair_i[k]
        j = pair_j[k]
        b = _branch(pos[i, 0], pos[i, 1], pos[i, 2], pos[j, 0], pos[j, 1], pos[j, 2], Lx, Ly, Lz)
        rs = radius[i] + radius[j]
        if b[3] >= rs * rs or active[k] == 0:
            for col in range(NCOL):
                out[k, col] = 0.0
            if update_history:
                tang[k, 0] = 0.0
                tang[k, 1] = 0.0
                tang[k, 2] = 0.0
                h_prev[k] = 0.0
            continue
        fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz = _contact_law(
            b, radius[i], radius[j], mass[i], mass[j],
            (vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1], vel[j, 2] - vel[i, 2]),
            (omega[i, 0], omega[i, 1], omega[i, 2]), (omega[j, 0], omega[j, 1], omega[j, 2]),
            (tang[k, 0], tang[k, 1], tang[k, 2]), h_prev[k], e, law, dt,
        )  # fmt: skip
        if update_history:
            tang[k, 0] = tx
            tang[k, 1] = ty
            tang[k, 2] = tz
            h_prev[k] = h
        out[k, 0] = fx
        out[k, 1] = fy
        out[k, 2] = fz
        out[k, 3] = -li * qx
        out[k, 4] = -li * qy
        out[k, 5] = -li * qz
        out[k, 6] = -lj * qx
        out[k, 7] = -lj * qy
        out[k, 8] = -lj * qz
        out[k, 9] = n_tot
        out[k, 10] = n_el
        out[k, 11] = h
        out[k, 12] = fx * b[0]
        out[k, 13] = fy * b[1]
        out[k, 14] = fz * b[2]


@nb.njit(cache=True, parallel=True)
def pair_forces(grains, pairs, L, strain_rate, law, dt, out, update_history):
    """Per-pair table of the forces of every pair in the Verlet list (diagnostics and tests).

    ``grains`` (:class:`Grains`): real positions in the cell ``[0, L)``, fluctuating velocities (relative
    to the affine flow ``-strain_rate * x``, with ``strain_rate = -dL/dt / L`` per axis, shrinking positive
    as in §II B).  ``pairs`` (:class:`PairList`): ``tang[k]`` the stored tangential force (global frame),
    ``h_prev[k]`` the overlap at the previous update (0 if not in contact); both are updated only if
    ``update_history``.  ``law`` a :class:`ContactParams`, ``dt`` the time step.

    ``out[k]`` receives ``(F_x, F_y, F_z, tau_i, tau_j)`` as 9 numbers:
    the force on j (i gets minus that), the torque on i (3) and on j (3).
    Columns 9, 10 hold N (total, ≥ 0) and the elastic N; column 11 the overlap;
    columns 12–14 the diagonal virial F_α r_α of eq. (1).
    The time loop uses :func:`pair_forces_accumulate`, which applies the same law.
    The pairs are processed in the chunks ``pairs.bounds``, each by a serial function (see
    :func:`pair_forces_accumulate`).
    """
    e = (strain_rate[0], strain_rate[1], strain_rate[2])
    bounds = pairs.bounds
    for c in nb.prange(bounds.shape[0] - 1):
        _table_chunk(bounds[c], bounds[c + 1], grains, pairs, L, e, law, dt, out, update_history)


@nb.njit(cache=True, fastmath=True, inline="always")
def _pair_at(k, pos, radius, pairs, Lx, Ly, Lz):
    """Pair ``k`` of the list as the time loop's chunks take it: ``(i, j, b, ri, rj, touching)``, the grains as
    unsigned indices (they spare numba's negative-index wraparound), the branch vector of :func:`_branch`, the
    radii, and whether the pair is an active, touching contact."""
    i = np.uint64(pairs.i[k])
    j = np.uint64(pairs.j[k])
    b = _branch(pos[i, 0], pos[i, 1], pos[i, 2], pos[j, 0], pos[j, 1], pos[j, 2], Lx, Ly, Lz)
    ri = radius[i]
    rj = radius[j]
    rs = ri + rj
    return i, j, b, ri, rj, not (b[3] >= rs * rs or pairs.active[k] == 0)


@nb.njit(cache=True, fastmath=True, inline="always")
def _add_pair_force(acc, a, q, fx, fy, fz):
    """The force ``F`` on j and ``−F`` on i, added to the rows ``q`` and ``a`` of a chunk's block."""
    acc[a, 0] -= fx
    acc[a, 1] -= fy
    acc[a, 2] -= fz
    acc[q, 0] += fx
    acc[q, 1] += fy
    acc[q, 2] += fz


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def _accumulate_chunk(c, grains, pairs, L, e, law, dt, buf):
    """:func:`pair_forces_accumulate` for pair chunk ``c``; serial."""
    pos, vel, omega, radius, mass = grains.pos, grains.vel, grains.omega, grains.radius, grains.mass
    tang, h_prev = pairs.tang, pairs.h_prev
    bounds = pairs.bounds
    acc, virial, h_max = buf.acc, buf.virial, buf.h_max
    n = pos.shape[0]
    Lx, Ly, Lz = L[0], L[1], L[2]
    # the block arrives zeroed (the particle kernel clears each row as it gathers it)
    off = np.uint64(c * n)
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    hm = 0.0
    for k in range(np.uint64(bounds[c]), np.uint64(bounds[c + 1])):
        i, j, b, ri, rj, touching = _pair_at(k, pos, radius, pairs, Lx, Ly, Lz)
        if not touching:
            tang[k, 0] = 0.0
            tang[k, 1] = 0.0
            tang[k, 2] = 0.0
            h_prev[k] = 0.0
            continue
        fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz = _contact_law(
            b, ri, rj, mass[i], mass[j],
            (vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1], vel[j, 2] - vel[i, 2]),
            (omega[i, 0], omega[i, 1], omega[i, 2]), (omega[j, 0], omega[j, 1], omega[j, 2]),
            (tang[k, 0], tang[k, 1], tang[k, 2]), h_prev[k], e, law, dt,
        )  # fmt: skip
        tang[k, 0] = tx
        tang[k, 1] = ty
        tang[k, 2] = tz
        h_prev[k] = h
        if h > hm:
            hm = h
        a = off + i
        q = off + j
        _add_pair_force(acc, a, q, fx, fy, fz)
        acc[a, 3] -= li * qx
        acc[a, 4] -= li * qy
        acc[a, 5] -= li * qz
        acc[q, 3] -= lj * qx
        acc[q, 4] -= lj * qy
        acc[q, 5] -= lj * qz
        v0 += fx * b[0]
        v1 += fy * b[1]
        v2 += fz * b[2]
    virial[c, 0] = v0
    virial[c, 1] = v1
    virial[c, 2] = v2
    h_max[c] = hm


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def _accumulate_chunk_frictionless(c, grains, pairs, L, e, law, buf):
    """:func:`_accumulate_chunk` for ``law.mu == 0`` (the gas stages of A, A0 and C): the same sums without the
    torques (their blocks stay zero) and without the tangential history (``Simulation`` zeroes it before a
    frictionless run).  A function of its own, so that the frictional chunk compiles to the same code as before."""
    pos, vel, radius, mass = grains.pos, grains.vel, grains.radius, grains.mass
    h_prev = pairs.h_prev
    bounds = pairs.bounds
    acc, virial, h_max = buf.acc, buf.virial, buf.h_max
    n = pos.shape[0]
    Lx, Ly, Lz = L[0], L[1], L[2]
    off = np.uint64(c * n)
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    hm = 0.0
    for k in range(np.uint64(bounds[c]), np.uint64(bounds[c + 1])):
        i, j, b, ri, rj, touching = _pair_at(k, pos, radius, pairs, Lx, Ly, Lz)
        if not touching:
            h_prev[k] = 0.0
            continue
        fx, fy, fz, h = _frictionless_law(
            b, ri, rj, mass[i], mass[j], (vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1], vel[j, 2] - vel[i, 2]), e, law
        )
        h_prev[k] = h
        if h > hm:
            hm = h
        _add_pair_force(acc, off + i, off + j, fx, fy, fz)
        v0 += fx * b[0]
        v1 += fy * b[1]
        v2 += fz * b[2]
    virial[c, 0] = v0
    virial[c, 1] = v1
    virial[c, 2] = v2
    h_max[c] = hm


@nb.njit(cache=True, parallel=True)
def pair_forces_accumulate(grains, pairs, L, strain_rate, law, dt, buf):
    """The time loop's pair kernel: forces and torques summed per grain, race-free.

    The pair list is cut into the fixed chunks ``pairs.bounds``; chunk ``c``
    adds the forces of its pairs into its own block ``buf.acc[c*n:(c+1)*n]``
    (columns: force 0–2, torque 3–5; the blocks must be zero on entry, as
    :func:`beadpack.engine.dynamics.integrate_particles` leaves them), its part of the diagonal virial of
    eq. (1) into ``buf.virial[c]`` and its largest overlap into ``buf.h_max[c]``.
    No two chunks write the same memory, so there are no atomics and, for a
    given chunk count, the sums are bit-for-bit reproducible.  The history is
    always updated.  Each chunk is a call of a serial function: numba's parallel loops lose writes to
    arrays held in a named tuple (numba issues 5872, 7135), a plain function does not.
    """
    e = (strain_rate[0], strain_rate[1], strain_rate[2])
    frictionless = law.mu == 0.0
    for c in nb.prange(pairs.bounds.shape[0] - 1):
        if frictionless:
            _accumulate_chunk_frictionless(c, grains, pairs, L, e, law, buf)
        else:
            _accumulate_chunk(c, grains, pairs, L, e, law, dt, buf)


def chunk_bounds(count: int, nchunk: int) -> np.ndarray:
    """Boundaries of ``nchunk`` near-equal contiguous chunks of ``range(count)``."""
    return np.linspace(0, count, max(int(nchunk), 1) + 1).round().astype(np.int64)
