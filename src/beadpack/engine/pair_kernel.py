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
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# ---------------------------------------------------------------------------
# the pair kernel
# ---------------------------------------------------------------------------


#: number of columns of the per-pair output buffer of :func:`pair_forces`
NCOL = 15


@nb.njit(cache=True, fastmath=False, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@nb.njit(cache=True, fastmath=True, inline="always")
def _min_image(d, length):
    """Minimum image of a coordinate difference by one shift.

    Positions stay in [0, L) (:func:`beadpack.dynamics.integrate_particles`
    wraps them), so |d| < L; predictable branches beat ``rint`` here.
    """
    if d > 0.5 * length:
        return d - length
    if d < -0.5 * length:
        return d + length
    return d


@nb.njit(cache=True, fastmath=True, inline="always")
def _branch(xi, yi, zi, xj, yj, zj, Lx, Ly, Lz):
    """Branch vector from i to j (minimum image) and its squared length; scalars only."""
    dx = _min_image(xj - xi, Lx)
    dy = _min_image(yj - yi, Ly)
    dz = _min_image(zj - zi, Lz)
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@nb.njit(cache=True, fastmath=True, inline="always")
def _contact_law(dx, dy, dz, d2, ri, rj, mi, mj, dvx, dvy, dvz, wix, wiy, wiz, wjx, wjy, wjz, tx, ty, tz, hp,
                 ex, ey, ez, e_tilde, alpha_t, mu, zeta, dt):  # fmt: skip
    """The contact law of one touching pair (module docstring); scalars only.

    ``(dx, dy, dz)`` is the branch vector from i to j with ``d2`` its square,
    ``dv = v_j - v_i``, ``w`` the spins, ``(tx, ty, tz)`` and ``hp`` the stored
    tangential force and overlap (``hp = 0``: a new contact).  Returns
    ``(fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz)``: the force
    on j, ``q = n x T`` (the torques are ``-li q`` on i and ``-lj q`` on j),
    the lever arms, the total and elastic normal force, the overlap and the
    new tangential force.  Taking no arrays keeps reference counting out of
    the pair loop.
    """
    rs = ri + rj
    d = math.sqrt(d2)
    inv = 1.0 / d
    irs = 1.0 / rs
    nx = dx * inv
    ny = dy * inv
    nz = dz * inv
    h = rs - d
    sq = math.sqrt(ri * rj * irs * h)
    kn = e_tilde * sq
    n_el = (2.0 / 3.0) * kn * h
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
    # normal force: elastic + viscous, never attractive
    n_tot = n_el - zeta * 2.0 * math.sqrt(mi * mj / (mi + mj) * kn) * vn
    if n_tot < 0.0:
        n_tot = 0.0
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


@nb.njit(cache=True, parallel=True, fastmath=True)
def pair_forces(
    pos,
    vel,
    omega,
    radius,
    mass,
    L,
    strain_rate,
    pair_i,
    pair_j,
    active,
    tang,
    h_prev,
    out,
    e_tilde,
    alpha_t,
    mu,
    zeta,
    dt,
    update_history,
):
    """Per-pair table of the forces of every pair in the Verlet list (diagnostics and tests).

    ``pos`` real positions in the cell ``[0, L)``; ``vel`` fluctuating
    velocities (relative to the affine flow ``-strain_rate * x``, with
    ``strain_rate = -dL/dt / L`` per axis, shrinking positive as in §II B).
    ``tang[k]`` the stored tangential force (global frame), ``h_prev[k]`` the
    overlap at the previous update (0 if not in contact).

    ``out[k]`` receives ``(F_x, F_y, F_z, tau_i, tau_j)`` as 9 numbers:
    the force on j (i gets minus that), the torque on i (3) and on j (3).
    Columns 9, 10 hold N (total, ≥ 0) and the elastic N; column 11 the overlap;
    columns 12–14 the diagonal virial F_α r_α of eq. (1).
    ``mu < 0`` encodes infinite friction.  The time loop uses
    :func:`pair_forces_accumulate`, which applies the same law.
    """
    m = pair_i.shape[0]
    Lx, Ly, Lz = L[0], L[1], L[2]
    ex, ey, ez = strain_rate[0], strain_rate[1], strain_rate[2]
    for k in nb.prange(m):
        i = pair_i[k]
        j = pair_j[k]
        dx, dy, dz, d2 = _branch(pos[i, 0], pos[i, 1], pos[i, 2], pos[j, 0], pos[j, 1], pos[j, 2], Lx, Ly, Lz)
        rs = radius[i] + radius[j]
        if d2 >= rs * rs or active[k] == 0:
            for col in range(NCOL):
                out[k, col] = 0.0
            if update_history:
                tang[k, 0] = 0.0
                tang[k, 1] = 0.0
                tang[k, 2] = 0.0
                h_prev[k] = 0.0
            continue
        fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz = _contact_law(
            dx, dy, dz, d2, radius[i], radius[j], mass[i], mass[j], vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1],
            vel[j, 2] - vel[i, 2], omega[i, 0], omega[i, 1], omega[i, 2], omega[j, 0], omega[j, 1], omega[j, 2],
            tang[k, 0], tang[k, 1], tang[k, 2], h_prev[k], ex, ey, ez, e_tilde, alpha_t, mu, zeta, dt,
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
        out[k, 12] = fx * dx
        out[k, 13] = fy * dy
        out[k, 14] = fz * dz


@nb.njit(cache=True, parallel=True, fastmath=True, error_model="numpy")
def pair_forces_accumulate(
    pos, vel, omega, radius, mass, L, strain_rate, pair_i, pair_j, active, tang, h_prev, bounds, acc, virial, h_max,
    e_tilde, alpha_t, mu, zeta, dt,
):  # fmt: skip
    """The time loop's pair kernel: forces and torques summed per grain, race-free.

    The pair list is cut into ``len(bounds) - 1`` fixed chunks; chunk ``c``
    adds the forces of its pairs into its own block ``acc[c*n:(c+1)*n]``
    (columns: force 0–2, torque 3–5; the blocks must be zero on entry, as
    :func:`beadpack.dynamics.integrate_particles` leaves them), its part of the diagonal virial of
    eq. (1) into ``virial[c]`` and its largest overlap into ``h_max[c]``.
    No two chunks write the same memory, so there are no atomics and, for a
    given chunk count, the sums are bit-for-bit reproducible.  The history is
    always updated.
    """
    nchunk = bounds.shape[0] - 1
    n = pos.shape[0]
    Lx, Ly, Lz = L[0], L[1], L[2]
    ex, ey, ez = strain_rate[0], strain_rate[1], strain_rate[2]
    for c in nb.prange(nchunk):
        # unsigned indices spare numba's negative-index wraparound in the hot loop; the block
        # arrives zeroed (the particle kernel clears each row as it gathers it)
        off = np.uint64(c * n)
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        hm = 0.0
        for k in range(np.uint64(bounds[c]), np.uint64(bounds[c + 1])):
            i = np.uint64(pair_i[k])
            j = np.uint64(pair_j[k])
            dx, dy, dz, d2 = _branch(pos[i, 0], pos[i, 1], pos[i, 2], pos[j, 0], pos[j, 1], pos[j, 2], Lx, Ly, Lz)
            ri = radius[i]
            rj = radius[j]
            rs = ri + rj
            if d2 >= rs * rs or active[k] == 0:
                tang[k, 0] = 0.0
                tang[k, 1] = 0.0
                tang[k, 2] = 0.0
                h_prev[k] = 0.0
                continue
            fx, fy, fz, qx, qy, qz, li, lj, n_tot, n_el, h, tx, ty, tz = _contact_law(
                dx, dy, dz, d2, ri, rj, mass[i], mass[j], vel[j, 0] - vel[i, 0], vel[j, 1] - vel[i, 1],
                vel[j, 2] - vel[i, 2], omega[i, 0], omega[i, 1], omega[i, 2], omega[j, 0], omega[j, 1], omega[j, 2],
                tang[k, 0], tang[k, 1], tang[k, 2], h_prev[k], ex, ey, ez, e_tilde, alpha_t, mu, zeta, dt,
            )  # fmt: skip
            tang[k, 0] = tx
            tang[k, 1] = ty
            tang[k, 2] = tz
            h_prev[k] = h
            if h > hm:
                hm = h
            a = off + i
            b = off + j
            acc[a, 0] -= fx
            acc[a, 1] -= fy
            acc[a, 2] -= fz
            acc[a, 3] -= li * qx
            acc[a, 4] -= li * qy
            acc[a, 5] -= li * qz
            acc[b, 0] += fx
            acc[b, 1] += fy
            acc[b, 2] += fz
            acc[b, 3] -= lj * qx
            acc[b, 4] -= lj * qy
            acc[b, 5] -= lj * qz
            v0 += fx * dx
            v1 += fy * dy
            v2 += fz * dz
        virial[c, 0] = v0
        virial[c, 1] = v1
        virial[c, 2] = v2
        h_max[c] = hm


def chunk_bounds(count: int, nchunk: int) -> np.ndarray:
    """Boundaries of ``nchunk`` near-equal contiguous chunks of ``range(count)``."""
    return np.linspace(0, count, max(int(nchunk), 1) + 1).round().astype(np.int64)
