"""Molecular dynamics of frictional spheres in a deformable periodic cell.

Integration is leapfrog (velocity Verlet in kick–drift form): forces at
positions x(n) with velocities v(n−½); then v(n+½) = v(n−½) + dt F(n)/m,
x(n+1) = (x(n) + dt v(n+½)) · L(n+1)/L(n).  Velocities are *fluctuating*
velocities, relative to the affine flow of the cell (eq. 8); the grains are
carried affinely when the cell deforms.

Per step, two race-free parallel kernels.  The pair kernel
(:func:`beadpack.contact.pair_forces_accumulate`) cuts the pair list into one
fixed chunk per thread; each chunk sums its pairs' forces into its own
per-grain block, so no two threads write the same memory (no atomics).  The
particle kernel then gathers each grain's force from those blocks, in chunk
order, and integrates that grain.  Results are bit-for-bit deterministic for
a given thread count (the chunk count is the thread count at construction).

Damping: the contact law's normal viscous damping (fraction ζ of critical, the
paper-faithful dissipation) and, optionally, Cundall's local non-viscous
damping ``F_k ← F_k − D |F_k| sign(v_k)`` (a fast relaxer for quasistatic
equilibria; not part of the physical model, documented in docs/model.md).

Time step: ``dt = dt_fraction · π √(m* / K_N(h_ref))``, a fraction of the
Hertz contact time at the reference overlap ``h_ref = max(h_max, 2 h_P, h_v)``:
the largest current overlap, twice the overlap a contact takes under the
target pressure (eq. 2 with zΦ = 3.8), or the peak overlap of a head-on
collision at twice the fastest grain speed, whichever is largest.  Default ``dt_fraction = 0.04``.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from beadpack.core.errors import NumericalBlowUp, ParameterError
from beadpack.core.validate import check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import mu_code
from beadpack.engine.equilibrium import EquilibriumCriteria, EquilibriumReport, equilibrium_report
from beadpack.engine.hertz import hertz_overlap_from_force, hertz_stiffness
from beadpack.engine.neighbours import build_pairs, remap_history, traversal_order
from beadpack.engine.pair_kernel import NCOL, chunk_bounds, pair_forces, pair_forces_accumulate
from beadpack.engine.state import Packing

DEFAULT_DT_FRACTION = 0.04
#: overlap (relative to the diameter) beyond which the run stops
DEFAULT_MAX_OVERLAP = 0.25


@nb.njit(cache=True, parallel=True, fastmath=True)
def integrate_particles(
    pos, vel, omega, force, torque, mass, inertia, acc, pbounds, L_old, L_new, dt, cundall, ref_pos, ref_L,
    kin, disp_max,
):  # fmt: skip
    """Sum each grain's force over the pair chunks, then kick and drift that grain.

    ``acc`` holds one (n, 6) block per pair chunk (see
    :func:`beadpack.contact.pair_forces_accumulate`); each row is cleared once
    read, so the blocks are zero for the next step's pair kernel.  Grains are cut into the
    fixed chunks ``pbounds``; chunk ``c`` leaves its part of the kinetic
    stress ``Σ m v_α²`` in ``kin[c]`` and its largest squared non-affine
    displacement since the list was built in ``disp_max[c]``.
    """
    n = pos.shape[0]
    nacc = acc.shape[0] // n
    l0, l1, l2 = L_new[0], L_new[1], L_new[2]
    il0, il1, il2 = 1.0 / l0, 1.0 / l1, 1.0 / l2
    s0, s1, s2 = l0 / L_old[0], l1 / L_old[1], l2 / L_old[2]
    ir0, ir1, ir2 = 1.0 / ref_L[0], 1.0 / ref_L[1], 1.0 / ref_L[2]
    for c in nb.prange(pbounds.shape[0] - 1):
        k0 = 0.0
        k1 = 0.0
        k2 = 0.0
        dmax = 0.0
        for p in range(pbounds[c], pbounds[c + 1]):
            fx = 0.0
            fy = 0.0
            fz = 0.0
            tx = 0.0
            ty = 0.0
            tz = 0.0
            for b in range(nacc):
                q = b * n + p
                fx += acc[q, 0]
                fy += acc[q, 1]
                fz += acc[q, 2]
                tx += acc[q, 3]
                ty += acc[q, 4]
                tz += acc[q, 5]
                for col in range(6):
                    acc[q, col] = 0.0
            force[p, 0] = fx
            force[p, 1] = fy
            force[p, 2] = fz
            torque[p, 0] = tx
            torque[p, 1] = ty
            torque[p, 2] = tz
            vx = vel[p, 0]
            vy = vel[p, 1]
            vz = vel[p, 2]
            wx = omega[p, 0]
            wy = omega[p, 1]
            wz = omega[p, 2]
            if cundall > 0.0:
                fx -= cundall * abs(fx) * np.sign(vx)
                fy -= cundall * abs(fy) * np.sign(vy)
                fz -= cundall * abs(fz) * np.sign(vz)
                tx -= cundall * abs(tx) * np.sign(wx)
                ty -= cundall * abs(ty) * np.sign(wy)
                tz -= cundall * abs(tz) * np.sign(wz)
            mp = mass[p]
            im = dt / mp
            ii = dt / inertia[p]
            vx += fx * im
            vy += fy * im
            vz += fz * im
            vel[p, 0] = vx
            vel[p, 1] = vy
            vel[p, 2] = vz
            omega[p, 0] = wx + tx * ii
            omega[p, 1] = wy + ty * ii
            omega[p, 2] = wz + tz * ii
            k0 += mp * vx * vx
            k1 += mp * vy * vy
            k2 += mp * vz * vz
            # drift, affine rescaling with the cell, wrap into [0, L)
            x = (pos[p, 0] + dt * vx) * s0
            y = (pos[p, 1] + dt * vy) * s1
            z = (pos[p, 2] + dt * vz) * s2
            x -= l0 * math.floor(x * il0)
            y -= l1 * math.floor(y * il1)
            z -= l2 * math.floor(z * il2)
            if x >= l0:
                x = 0.0
            if y >= l1:
                y = 0.0
            if z >= l2:
                z = 0.0
            pos[p, 0] = x
            pos[p, 1] = y
            pos[p, 2] = z
            # non-affine displacement since the list was built (minimum image, reduced units)
            dx = x * il0 - ref_pos[p, 0] * ir0
            dy = y * il1 - ref_pos[p, 1] * ir1
            dz = z * il2 - ref_pos[p, 2] * ir2
            dx = (dx - np.rint(dx)) * l0
            dy = (dy - np.rint(dy)) * l1
            dz = (dz - np.rint(dz)) * l2
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > dmax:
                dmax = d2
        kin[c, 0] = k0
        kin[c, 1] = k1
        kin[c, 2] = k2
        disp_max[c] = dmax


@nb.njit(cache=True)
def update_cell(L, L_dot, virial, kin, modes, target, rate, cell_mass, omega_c, cell_damping, rate_cap, dt):
    """One leapfrog step of the cell lengths; returns the new L.  Serial, tiny."""
    vol = L[0] * L[1] * L[2]
    L_new = np.empty(3)
    for a in range(3):
        if modes[a] == 0:
            sig = (virial[a] + kin[a]) / vol
            acc = vol / (cell_mass[a] * L[a]) * (sig - target[a])
            acc -= 2.0 * cell_damping * omega_c[a] * L_dot[a]
            ld = L_dot[a] + dt * acc
            cap = rate_cap * L[a]
            if ld > cap:
                ld = cap
            elif ld < -cap:
                ld = -cap
            L_dot[a] = ld
        else:
            L_dot[a] = -rate[a] * L[a]
        L_new[a] = L[a] + dt * L_dot[a]
    return L_new


@nb.njit(cache=True)
def advance_steps(
    nsteps, pos, vel, omega, radius, mass, inertia, L, L_dot, pair_i, pair_j, active, tang, h_prev, bounds, acc,
    vir, h_max, force, torque, pbounds, nbr_pos, nbr_L, kin, disp_max, modes, target, srate, cell_mass, omega_c,
    cell_damping, rate_cap, e_tilde, alpha_t, mu, zeta, dt, cundall, rmax, skin, t_now,
):  # fmt: skip
    """Up to ``nsteps`` leapfrog steps without returning to Python.

    Stops after the step at which the Verlet list may miss a pair (the caller
    rebuilds it).  ``L`` is updated in place.  Returns (steps done, new time).
    Chunked partial sums (virial, kinetic stress) are added in chunk order.
    """
    rate = np.empty(3)
    virial = np.empty(3)
    ksum = np.empty(3)
    done = 0
    for _ in range(nsteps):
        for a in range(3):
            rate[a] = -L_dot[a] / L[a]
        pair_forces_accumulate(pos, vel, omega, radius, mass, L, rate, pair_i, pair_j, active, tang, h_prev,
                               bounds, acc, vir, h_max, e_tilde, alpha_t, mu, zeta, dt)  # fmt: skip
        for a in range(3):
            virial[a] = 0.0
            ksum[a] = 0.0
            for c in range(vir.shape[0]):
                virial[a] += vir[c, a]
            for c in range(kin.shape[0]):
                ksum[a] += kin[c, a]
        L_new = update_cell(L, L_dot, virial, ksum, modes, target, srate, cell_mass, omega_c,
                            cell_damping, rate_cap, dt)  # fmt: skip
        integrate_particles(pos, vel, omega, force, torque, mass, inertia, acc, pbounds, L, L_new, dt, cundall,
                            nbr_pos, nbr_L, kin, disp_max)  # fmt: skip
        strain = 0.0
        for a in range(3):
            L[a] = L_new[a]
            e = abs(L[a] / nbr_L[a] - 1.0)
            if e > strain:
                strain = e
        t_now += dt
        done += 1
        dmax = 0.0
        for c in range(disp_max.shape[0]):
            if disp_max[c] > dmax:
                dmax = disp_max[c]
        if 2.0 * math.sqrt(dmax) + 2.0 * strain * (2.0 * rmax + skin) > skin:
            break
    return done, t_now


@dataclass
class RunReport:
    """What a call to :meth:`Simulation.run` or :meth:`Simulation.relax` did."""

    steps: int
    seconds: float
    converged: bool = False
    equilibrium: EquilibriumReport | None = None
    inertia_max: float = 0.0
    rebuilds: int = 0
    history: list = field(default_factory=list)

    def to_dict(self) -> dict:
        d = {
            "steps": self.steps,
            "seconds": self.seconds,
            "converged": self.converged,
            "inertia_max": self.inertia_max,
            "rebuilds": self.rebuilds,
        }
        if self.equilibrium is not None:
            d["equilibrium"] = self.equilibrium.to_dict()
        return d


class Simulation:
    """Drives a :class:`Packing` in time under a :class:`CellControl`.

    The packing is advanced in place; call ``packing.copy()`` first to keep the
    original.  ``cundall`` is the local-damping coefficient D (0 = off, the
    paper-faithful dynamics with viscous normal damping only).
    """

    def __init__(
        self,
        packing: Packing,
        control: CellControl | None = None,
        *,
        cundall: float = 0.0,
        dt_fraction: float = DEFAULT_DT_FRACTION,
        skin: float | None = None,
        max_overlap: float = DEFAULT_MAX_OVERLAP,
        criteria: EquilibriumCriteria | None = None,
        dt: float | None = None,
        check_every: int = 100,
        only_contacts: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if packing.n < 2:
            raise ParameterError(f"n = {packing.n} grains: at least 2 are needed")
        check_range("cundall", cundall, 0.0, 1.0, high_open=True)
        check_range("dt_fraction", dt_fraction, 0.0, 0.5, low_open=True)
        check_range("max_overlap", max_overlap, 0.0, 1.0, low_open=True)
        self._allowed = None
        if dt is not None:
            check_range("dt", dt, 0.0, math.inf, low_open=True)
        self.p = packing
        self.control = control if control is not None else CellControl.fixed()
        self.cundall = float(cundall)
        self.dt_fraction = float(dt_fraction)
        self.fixed_dt = dt
        self.max_overlap = float(max_overlap)
        self.criteria = criteria if criteria is not None else EquilibriumCriteria()
        a = packing.diameter
        if skin is None:
            skin = packing.skin if packing.skin > 0 else 0.1 * a
        check_range("skin", skin, 0.0, math.inf, low_open=True)
        self.skin = float(skin)
        # the pair kernel's minimum image assumes positions inside the cell
        outside = (packing.pos < 0.0) | (packing.pos >= packing.L)
        if outside.any():
            packing.pos[:] = np.mod(packing.pos, packing.L)
            packing.pos[packing.pos >= packing.L] = 0.0
        self._mass = np.ascontiguousarray(packing.mass)
        self._inertia = np.ascontiguousarray(packing.inertia)
        self._grain_mass = float(self._mass.mean())
        self._rmax = float(packing.radius.max())
        self._mu = mu_code(packing.law.mu)
        self._modes = self.control.mode_codes
        n = packing.n
        # one chunk per thread, fixed for the life of the simulation (reproducibility)
        self.nchunk = max(int(nb.get_num_threads()), 1)
        self._pbounds = chunk_bounds(n, self.nchunk)
        self._disp_max = np.zeros(self.nchunk)
        self._vir = np.zeros((self.nchunk, 3))
        self._h_max = np.zeros(self.nchunk)
        self._acc = np.zeros((self.nchunk * n, 6))
        self._omega_c = np.zeros(3)
        self.rebuilds = 0
        # restrict forces to a given contact set (i, j): no new contact can form
        if only_contacts is not None:
            ci, cj = (np.asarray(x, dtype=np.int64) for x in only_contacts)
            lo, hi = np.minimum(ci, cj), np.maximum(ci, cj)
            self._allowed = np.unique(lo * packing.n + hi)
        else:
            self._allowed = None
        # a fresh packing (no list yet), a loaded one whose list is missing, or a
        # restricted contact set (the list must be filtered)
        if (packing.nbr_pos is None or packing.skin != self.skin or packing.pair_i.size == 0
                or self._allowed is not None):  # fmt: skip
            self._rebuild(first=packing.nbr_pos is None)
        else:
            self._pair_setup()
        self.check_every = int(check_every)
        if self.check_every < 1:
            raise ParameterError(f"check_every = {check_every} must be >= 1")
        # the kinetic stress of the last half step, as the particle kernel leaves it
        self._kin = np.zeros((self.nchunk, 3))
        self._kin[0] = np.einsum("i,ia->a", self._mass, packing.vel * packing.vel)
        if packing.dt <= 0 or dt is not None:
            packing.dt = self.time_step()
        key = repr(sorted(self.control.to_dict().items()))
        if packing.cell_gain is None or packing.meta.get("_cell_control") != key:
            packing.meta["_cell_control"] = key
            self._update_cell_params()
        self._load_cell_params()

    # ------------------------------------------------------------ neighbours
    def _pair_setup(self) -> None:
        p = self.p
        self._bounds = chunk_bounds(p.pair_i.shape[0], self.nchunk)
        if self._allowed is None:
            self._active = np.ones(p.pair_i.shape[0], np.int8)
        else:
            keys = p.pair_i.astype(np.int64) * p.n + p.pair_j
            self._active = np.isin(keys, self._allowed).astype(np.int8)

    def _rebuild(self, first: bool = False) -> None:
        p = self.p
        ni, nj = build_pairs(p.pos, p.radius, p.L, self.skin)
        if self._allowed is not None:
            # only the given contacts exist: drop every other pair from the list, so that
            # forces, stresses and equilibrium checks all ignore them
            keep = np.isin(ni.astype(np.int64) * p.n + nj, self._allowed)
            ni, nj = ni[keep], nj[keep]
        if p.pair_i.size:
            t, h = remap_history(p.pair_i, p.pair_j, p.tangential, p.h_prev, ni, nj, p.n)
        else:
            t, h = np.zeros((ni.shape[0], 3)), np.zeros(ni.shape[0])
        o = traversal_order(h, self.nchunk)
        p.pair_i, p.pair_j, p.tangential, p.h_prev = ni[o], nj[o], t[o], h[o]
        p.nbr_pos = p.pos.copy()
        p.nbr_L = p.L.copy()
        p.skin = self.skin
        self._pair_setup()
        if not first:
            self.rebuilds += 1

    # -------------------------------------------------------------- controls
    def _target_pressure(self) -> float:
        pr = self.control.reference_pressure
        if pr <= 0:
            pr = max(self.p.pressure(), 1e-30)
        return pr

    def time_step(self, contacts=None) -> float:
        """dt = dt_fraction · π √(m*/K_N(h_ref)) (module docstring)."""
        if self.fixed_dt is not None:
            return float(self.fixed_dt)
        p = self.p
        a = p.diameter
        rstar = 0.25 * a
        et = p.material.E_tilde
        pr = self._target_pressure()
        # typical normal force under P (eq. 2 with zΦ ≈ 3.8), and its overlap
        n_typ = math.pi * a * a * pr / 3.8
        h_p = float(hertz_overlap_from_force(n_typ, rstar, et))
        c = p.contacts(include_zero_force=True) if contacts is None else contacts
        h_max = float(c.overlap.max()) if len(c) else 0.0
        # head-on Hertz collision at twice the fastest grain speed
        vmax = 2.0 * float(np.sqrt((p.vel**2).sum(axis=1).max())) if p.n else 0.0
        mstar = 0.5 * self._grain_mass
        h_coll = (15.0 * mstar * vmax**2 / (16.0 * 0.5 * et * math.sqrt(rstar))) ** 0.4
        h_ref = max(h_max, 2.0 * h_p, h_coll)
        kn = float(hertz_stiffness(h_ref, rstar, et))
        return self.dt_fraction * math.pi * math.sqrt(mstar / kn)

    def _update_cell_params(self, contacts=None) -> None:
        """Recompute cell mass, cell-mode frequency and rate cap; stored in the packing."""
        p = self.p
        a = p.diameter
        mass = self.control.cell_mass(p.L, self._grain_mass, a)
        cap = self.control.rate_cap(self._grain_mass, a)
        c = p.contacts() if contacts is None else contacts.subset(contacts.N > 0.0)
        if len(c):
            # Longitudinal stiffness of the cell mode, ≈ B + 4G/3 ≈ 2.8 B^e with the
            # effective-medium B^e of the *current* stress and coordination (eq. 23);
            # a gas with transient collisions thus gets almost no cell damping.
            # the contact part of eq. (1), from the contacts at hand
            sig = max(float(np.einsum("ka,ka->", c.force, c.branch)) / (3.0 * p.volume), 0.0)
            zphi = 2.0 * len(c) / p.n * p.phi
            be = 0.5 * (zphi * p.material.E_tilde / (3.0 * math.pi)) ** (2.0 / 3.0) * sig ** (1.0 / 3.0)
            voigt = np.einsum("k,ka->a", c.K_N, (c.normal * c.branch) ** 2) / p.volume
            caa = np.minimum(2.8 * be, voigt)
            # Damp the cell only in proportion to the share of the load that a
            # contact network carries: a compressing gas must not be held back.
            ref = self.control.reference_pressure
            share = min(sig / ref, 1.0) ** 6 if ref > 0 else 1.0
        else:
            caa = np.zeros(3)
            share = 0.0
        if len(c):
            # a light cell must stay well inside the leapfrog stability limit: ω_c dt ≤ 0.3
            mass = np.maximum(mass, p.volume * voigt * (p.dt / 0.3) ** 2 / p.L**2)
        omega_c = share * np.sqrt(p.volume * caa / (mass * p.L**2))
        p.cell_gain = np.concatenate([mass, omega_c, [cap]])

    def _load_cell_params(self) -> None:
        g = self.p.cell_gain
        self._cell_mass = g[0:3].copy()
        self._omega_c = g[3:6].copy()
        self._rate_cap = float(g[6])

    # ------------------------------------------------------------------ run
    def _advance(self, nsteps: int) -> int:
        """Advance up to ``nsteps``; stops early when the list must be rebuilt."""
        p = self.p
        c = self.control
        done, p.time = advance_steps(
            int(nsteps), p.pos, p.vel, p.omega, p.radius, self._mass, self._inertia, p.L, p.L_dot,
            p.pair_i, p.pair_j, self._active, p.tangential, p.h_prev, self._bounds, self._acc, self._vir,
            self._h_max, p.force, p.torque, self._pbounds, p.nbr_pos, p.nbr_L, self._kin, self._disp_max, self._modes,
            c.stress, c.strain_rate, self._cell_mass, self._omega_c, float(c.cell_damping), self._rate_cap,
            p.material.E_tilde, p.material.alpha_T, self._mu, float(p.law.zeta), float(p.dt), self.cundall,
            self._rmax, self.skin, float(p.time),
        )  # fmt: skip
        p.step += int(done)
        return int(done)

    def _check_blowup(self) -> None:
        p = self.p
        if not (np.isfinite(p.pos).all() and np.isfinite(p.vel).all() and np.isfinite(p.L).all()):
            bad = np.where(~np.isfinite(p.pos).all(axis=1) | ~np.isfinite(p.vel).all(axis=1))[0]
            raise NumericalBlowUp(
                f"non-finite state at step {p.step} (grains {bad[:10].tolist()}); dt = {p.dt:.3e} s. "
                "Try a smaller dt_fraction or a lower inertia number."
            )
        hmax = float(self._h_max.max())
        if hmax > self.max_overlap * p.diameter:
            k = int(np.argmax(self.pair_table()[:, 11]))
            raise NumericalBlowUp(
                f"overlap h/a = {hmax / p.diameter:.3g} between grains {int(p.pair_i[k])} and {int(p.pair_j[k])} "
                f"at step {p.step} exceeds max_overlap = {self.max_overlap:g}; dt = {p.dt:.3e} s. "
                "The compression is too fast or dt too large."
            )

    def inertia_number(self) -> float:
        """Current I = max_α |ε̇_α| √(m/(aP))."""
        pr = self._target_pressure()
        rate = float(np.max(np.abs(self.p.L_dot / self.p.L)))
        return rate * math.sqrt(self._grain_mass / (self.p.diameter * pr))

    def run(self, nsteps: int, *, callback=None) -> RunReport:
        """Advance exactly ``nsteps`` steps.

        Every ``check_every`` steps *of the absolute step count* the time step
        and the cell parameters are re-evaluated, so that a run continued from a
        saved state takes the same path as an uninterrupted one.
        """
        if nsteps < 0:
            raise ParameterError(f"nsteps = {nsteps} must be >= 0")
        p = self.p
        t0 = _time.perf_counter()
        target = p.step + int(nsteps)
        ce = self.check_every
        imax = 0.0
        r0 = self.rebuilds
        while p.step < target:
            next_check = (p.step // ce + 1) * ce
            chunk = min(target, next_check) - p.step
            done = self._advance(chunk)
            if done < chunk:
                self._check_blowup()
                self._rebuild()
            if p.step % ce == 0:
                self._check_blowup()
                self._periodic()
                imax = max(imax, self.inertia_number())
                if callback is not None:
                    callback(self)
        self._check_blowup()
        return RunReport(
            steps=int(nsteps), seconds=_time.perf_counter() - t0, inertia_max=imax, rebuilds=self.rebuilds - r0
        )

    def _periodic(self) -> None:
        # one contact list for both updates: building it is the serial cost of this call
        c = self.p.contacts(include_zero_force=True)
        if self.fixed_dt is None:
            self.p.dt = self.time_step(c)
        self._update_cell_params(c)
        self._load_cell_params()

    def equilibrium(self) -> EquilibriumReport:
        return equilibrium_report(self.p, self.control, self.criteria)

    def relax(
        self,
        max_steps: int = 1_000_000,
        *,
        check_every: int = 200,
        min_steps: int = 0,
        callback=None,
    ) -> RunReport:
        """Run until the equilibrium criteria hold (checked every ``check_every`` steps)."""
        t0 = _time.perf_counter()
        steps = 0
        imax = 0.0
        r0 = self.rebuilds
        rep = None
        while steps < max_steps:
            n = min(check_every, max_steps - steps)
            r = self.run(n)
            steps += n
            imax = max(imax, r.inertia_max)
            rep = self.equilibrium()
            if callback is not None:
                callback(self, rep)
            if steps >= min_steps and rep.ok:
                return RunReport(steps, _time.perf_counter() - t0, True, rep, imax, self.rebuilds - r0)
        return RunReport(steps, _time.perf_counter() - t0, False, rep, imax, self.rebuilds - r0)

    # ------------------------------------------------------------ pair data
    def pair_table(self) -> np.ndarray:
        """Per-pair forces at the current positions, history untouched (columns: :func:`pair_forces`)."""
        p = self.p
        out = np.zeros((p.pair_i.shape[0], NCOL))
        pair_forces(
            p.pos, p.vel, p.omega, p.radius, self._mass, p.L, -p.L_dot / p.L, p.pair_i, p.pair_j, self._active,
            p.tangential.copy(), p.h_prev.copy(), out, p.material.E_tilde, p.material.alpha_T, self._mu,
            float(p.law.zeta), p.dt, False,
        )  # fmt: skip
        return out

    def step_stress(self) -> np.ndarray:
        """Diagonal stress the cell control acted on in the last step: every contact force
        (viscous part included) and the kinetic term, eq. (1)."""
        return (self._vir.sum(axis=0) + self._kin.sum(axis=0)) / self.p.volume

    # ------------------------------------------------------------- energies
    def energies(self) -> dict:
        """Kinetic (translation, rotation), Hertz and tangential elastic energies (J).

        Leapfrog velocities live at half steps; the kinetic energy at the
        current positions uses v(n) ≈ v(n+½) − ½ dt F(n)/m with the forces of
        the last step, which is second-order accurate.
        """
        p = self.p
        m = self._mass
        # forces at the current positions without touching the history
        out = self.pair_table()
        f = np.zeros((p.n, 3))
        tq = np.zeros((p.n, 3))
        np.add.at(f, p.pair_j, out[:, 0:3])
        np.add.at(f, p.pair_i, -out[:, 0:3])
        np.add.at(tq, p.pair_i, out[:, 3:6])
        np.add.at(tq, p.pair_j, out[:, 6:9])
        v = p.vel + 0.5 * p.dt * f / m[:, None]
        w = p.omega + 0.5 * p.dt * tq / self._inertia[:, None]
        ek = 0.5 * float(np.sum(m[:, None] * v * v))
        er = 0.5 * float(np.sum(self._inertia[:, None] * w * w))
        h = out[:, 11]
        eh = 0.4 * float(np.sum(out[:, 10] * h))
        c = h > 0
        kt = (
            p.material.alpha_T
            * p.material.E_tilde
            * np.sqrt(
                (p.radius[p.pair_i] * p.radius[p.pair_j] / (p.radius[p.pair_i] + p.radius[p.pair_j])) * np.maximum(h, 0)
            )
        )
        t2 = np.sum(p.tangential**2, axis=1)
        et = 0.5 * float(np.sum(t2[c] / kt[c])) if c.any() else 0.0
        return {"kinetic": ek, "rotational": er, "hertz": eh, "tangential": et, "total": ek + er + eh + et}
