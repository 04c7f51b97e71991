"""Molecular dynamics of frictional spheres in a deformable periodic cell.

Integration is leapfrog (velocity Verlet in kick–drift form): forces at
positions x(n) with velocities v(n−½); then v(n+½) = v(n−½) + dt F(n)/m,
x(n+1) = (x(n) + dt v(n+½)) · L(n+1)/L(n).  Velocities are *fluctuating*
velocities, relative to the affine flow of the cell (eq. 8); the grains are
carried affinely when the cell deforms.

Per step, two race-free parallel kernels.  The pair kernel
(:func:`beadpack.engine.pair_kernel.pair_forces_accumulate`) cuts the pair list into one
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

The kernels take a few typed records (:class:`~beadpack.engine.pair_kernel.Grains`,
:class:`~beadpack.engine.pair_kernel.PairList`, :class:`CellState`,
:class:`~beadpack.engine.pair_kernel.Buffers`, :class:`~beadpack.engine.pair_kernel.ContactParams`,
:class:`StepParams`), built by :class:`Simulation` from the packing's own arrays, so the kernels update
the packing in place.  The integrator's own state, the adaptive cell parameters, is the
:class:`IntegratorState` record, kept in ``Packing.integrator`` for exact restarts.
"""

from __future__ import annotations

import ast
import logging
import math
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

from beadpack.core.errors import NumericalBlowUp, ParameterError
from beadpack.core.threads import adaptive_threads, at_most_threads
from beadpack.core.validate import check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.equilibrium import EquilibriumCriteria, EquilibriumReport, equilibrium_report
from beadpack.engine.geometry import min_image, pair_sums
from beadpack.engine.hertz import hertz_impact_overlap, hertz_overlap_from_force, hertz_stiffness
from beadpack.engine.neighbours import build_pairs, fits_blocks, remap_history, reorder_for_blocks, traversal_order
from beadpack.engine.pair_kernel import (
    NCOL,
    Buffers,
    Grains,
    PairList,
    chunk_bounds,
    contact_params,
    pair_forces,
    pair_forces_accumulate,
)
from beadpack.engine.state import Packing

logger = logging.getLogger(__name__)

DEFAULT_DT_FRACTION = 0.04
#: overlap (relative to the diameter) beyond which the run stops
DEFAULT_MAX_OVERLAP = 0.25

#: a callback of :meth:`Simulation.run` and :meth:`Simulation.relax`
Callback = Callable[["Simulation"], None]


# ---------------------------------------------------------------------------
# the kernels' records
# ---------------------------------------------------------------------------


class CellState(NamedTuple):
    """The cell as the time loop takes it: ``L`` and ``L_dot`` are updated in place."""

    L: np.ndarray  # (3,) lengths
    L_dot: np.ndarray  # (3,) dL/dt
    modes: np.ndarray  # (3,) int64, STRESS or STRAIN_RATE (:mod:`beadpack.engine.cell`)
    target: np.ndarray  # (3,) stress targets Σ_αα (Pa) of stress axes
    rate: np.ndarray  # (3,) imposed strain rates of strain-rate axes (1/s, shrinking positive)
    mass: np.ndarray  # (3,) cell masses M_α
    omega: np.ndarray  # (3,) cell-mode frequencies ω_α
    damping: float  # ζ_c
    rate_cap: float  # ε̇_max (1/s)


class StepParams(NamedTuple):
    """Scalars of the leapfrog step."""

    dt: float  # time step (s)
    cundall: float  # local damping D (0: off)
    rmax: float  # largest grain radius (for the list-rebuild check)


@nb.njit(cache=True, fastmath=True)
def _integrate_chunk(c, grains, buf, ref_pos, cell, step):
    """:func:`integrate_particles` for the grains of chunk ``c``; serial.  ``cell`` (12,) holds the new
    lengths, their inverses, the affine factors L_new/L_old and the inverse lengths at the list build."""
    pos, vel, omega, force, torque = grains.pos, grains.vel, grains.omega, grains.force, grains.torque
    mass, inertia = grains.mass, grains.inertia
    acc, pbounds, kin, disp_max = buf.acc, buf.grain_bounds, buf.kin, buf.disp_max
    dt, cundall = step.dt, step.cundall
    l0, l1, l2 = cell[0], cell[1], cell[2]
    il0, il1, il2 = cell[3], cell[4], cell[5]
    s0, s1, s2 = cell[6], cell[7], cell[8]
    ir0, ir1, ir2 = cell[9], cell[10], cell[11]
    n = pos.shape[0]
    nacc = acc.shape[0] // n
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
        dx = min_image(x * il0 - ref_pos[p, 0] * ir0, 1.0) * l0
        dy = min_image(y * il1 - ref_pos[p, 1] * ir1, 1.0) * l1
        dz = min_image(z * il2 - ref_pos[p, 2] * ir2, 1.0) * l2
        d2 = dx * dx + dy * dy + dz * dz
        if d2 > dmax:
            dmax = d2
    kin[c, 0] = k0
    kin[c, 1] = k1
    kin[c, 2] = k2
    disp_max[c] = dmax


@nb.njit(cache=True, parallel=True, fastmath=True)
def integrate_particles(grains, buf, L_old, L_new, pairs, step):
    """Sum each grain's force over the pair chunks, then kick and drift that grain.

    ``buf.acc`` holds one (n, 6) block per pair chunk (see
    :func:`beadpack.engine.pair_kernel.pair_forces_accumulate`); each row is cleared once
    read, so the blocks are zero for the next step's pair kernel.  Grains are cut into the
    fixed chunks ``buf.grain_bounds``; chunk ``c`` leaves its part of the kinetic
    stress ``Σ m v_α²`` in ``buf.kin[c]`` and its largest squared non-affine
    displacement since the list was built (at ``pairs.ref_pos``, ``pairs.ref_L``) in ``buf.disp_max[c]``.
    Each chunk is a call of a serial function: numba's parallel loops lose writes to arrays held in a
    named tuple (numba issues 5872, 7135), a plain function does not.
    """
    ref_L = pairs.ref_L
    # the cell's factors, computed once for all chunks: L_new, 1/L_new, L_new/L_old, 1/L at the list build
    cell = np.empty(12)
    for a in range(3):
        cell[a] = L_new[a]
        cell[3 + a] = 1.0 / L_new[a]
        cell[6 + a] = L_new[a] / L_old[a]
        cell[9 + a] = 1.0 / ref_L[a]
    for c in nb.prange(buf.grain_bounds.shape[0] - 1):
        _integrate_chunk(c, grains, buf, pairs.ref_pos, cell, step)


@nb.njit(cache=True)
def update_cell(cell, virial, kin, dt):
    """One leapfrog step of the cell lengths (``cell.L_dot`` updated in place); returns the new L.  Serial, tiny."""
    L, L_dot = cell.L, cell.L_dot
    vol = L[0] * L[1] * L[2]
    L_new = np.empty(3)
    for a in range(3):
        if cell.modes[a] == 0:
            sig = (virial[a] + kin[a]) / vol
            acc = vol / (cell.mass[a] * L[a]) * (sig - cell.target[a])
            acc -= 2.0 * cell.damping * cell.omega[a] * L_dot[a]
            ld = L_dot[a] + dt * acc
            cap = cell.rate_cap * L[a]
            if ld > cap:
                ld = cap
            elif ld < -cap:
                ld = -cap
            L_dot[a] = ld
        else:
            L_dot[a] = -cell.rate[a] * L[a]
        L_new[a] = L[a] + dt * L_dot[a]
    return L_new


@nb.njit(cache=True)
def advance_steps(nsteps, grains, pairs, cell, buf, law, step, t_now):
    """Up to ``nsteps`` leapfrog steps without returning to Python.

    ``grains``, ``pairs``, ``buf``, ``law``: the records of :mod:`beadpack.engine.pair_kernel`;
    ``cell`` a :class:`CellState` (``cell.L`` is updated in place); ``step`` a :class:`StepParams`.
    Stops after the step at which the Verlet list may miss a pair (the caller
    rebuilds it).  Returns (steps done, new time).
    Chunked partial sums (virial, kinetic stress) are added in chunk order.
    """
    L, L_dot = cell.L, cell.L_dot
    vir, kin, disp_max = buf.virial, buf.kin, buf.disp_max
    nbr_L, skin = pairs.ref_L, pairs.skin
    dt, rmax = step.dt, step.rmax
    rate = np.empty(3)
    virial = np.empty(3)
    ksum = np.empty(3)
    done = 0
    for _ in range(nsteps):
        for a in range(3):
            rate[a] = -L_dot[a] / L[a]
        pair_forces_accumulate(grains, pairs, L, rate, law, dt, buf)
        for a in range(3):
            virial[a] = 0.0
            ksum[a] = 0.0
            for c in range(vir.shape[0]):
                virial[a] += vir[c, a]
            for c in range(kin.shape[0]):
                ksum[a] += kin[c, a]
        L_new = update_cell(cell, virial, ksum, dt)
        integrate_particles(grains, buf, L, L_new, pairs, step)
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


# ---------------------------------------------------------------------------
# the integrator's own state
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class IntegratorState:
    """The adaptive cell parameters of a :class:`Simulation`, the one part of an exact restart that is not
    the physical state of the packing.

    Every ``refresh_every`` steps the Simulation re-evaluates, from the current contacts, the cell masses
    ``cell_mass`` (M_α, with the floor that keeps ω_c dt ≤ 0.3), the cell-mode frequencies ``cell_omega``
    (ω_α) and the strain-rate cap ``rate_cap`` (ε̇_max), for the cell control ``control``
    (:meth:`CellControl.to_dict`); docs/model.md.  Between two refreshes they are constant, so a run
    continued from a saved state must start from the same values: the Simulation keeps the record in
    ``Packing.integrator`` as :meth:`to_dict` (plain data, which every state file stores exactly).  A
    Simulation under another control computes them afresh.
    """

    control: dict
    cell_mass: tuple[float, float, float]
    cell_omega: tuple[float, float, float]
    rate_cap: float

    def to_dict(self) -> dict:
        return {
            "control": self.control,
            "cell_mass": list(self.cell_mass),
            "cell_omega": list(self.cell_omega),
            "rate_cap": self.rate_cap,
        }

    @classmethod
    def from_dict(cls, d: dict) -> IntegratorState:
        return cls(dict(d["control"]), tuple(d["cell_mass"]), tuple(d["cell_omega"]), float(d["rate_cap"]))

    @classmethod
    def from_legacy(cls, cell_gain: np.ndarray, control_key: str) -> IntegratorState:
        """The record of a state saved before this class existed: ``cell_gain`` = [M_1..3, ω_1..3, ε̇_max]
        and ``meta["_cell_control"]`` = ``repr(sorted(control.to_dict().items()))``."""
        g = [float(x) for x in np.asarray(cell_gain, dtype=np.float64)]
        return cls(dict(ast.literal_eval(control_key)), tuple(g[0:3]), tuple(g[3:6]), g[6])

    @classmethod
    def of(cls, p: Packing) -> IntegratorState | None:
        """The record a packing holds, if any (``p.integrator``, or the legacy ``cell_gain`` fields)."""
        if p.integrator is not None:
            return cls.from_dict(p.integrator)
        key = p.meta.get("_cell_control")
        if p.cell_gain is not None and isinstance(key, str):
            return cls.from_legacy(p.cell_gain, key)
        return None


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


#: grains below which a :class:`Simulation` runs on one thread whatever numba's thread count (its chunk
#: count, so its round-off, is part of a reproducible run and stays as it was chosen). With the passive
#: OpenMP wait policy (the default until 2026-12-25, :mod:`beadpack.core.threads`) every parallel region
#: woke a sleeping thread, about 60 µs per region here: on 2 cores, quiet (2026-12-24), n = 200 ran at
#: 43 µs per step on 1 thread and 163–184 µs on 2; n = 4000 at 656–719 µs on 1 and 636–653 µs on 2
#: (`benchmarks/bench_small_threads.py`).
SERIAL_BELOW = 2000
#: steps between two choices of the thread count of a multi-chunk simulation (core/threads.py)
ADAPT_EVERY = 100


class Simulation:
    """Drives a :class:`Packing` in time under a :class:`CellControl`.

    The packing is advanced in place (it is an ADVANCE step, docs/protocols.md); call
    ``packing.copy()`` first to keep the original.  ``cundall`` is the local-damping coefficient D
    (0 = off, the paper-faithful dynamics with viscous normal damping only).

    ``refresh_every``: every that many steps *of the absolute step count* (``packing.step``) the time
    step and the cell parameters (:class:`IntegratorState`) are re-evaluated and the state is checked
    for a blow-up, so that a run continued from a saved state takes the same path as an uninterrupted
    one.  (:meth:`relax` checks the equilibrium criteria on its own period, ``equilibrium_every``.)

    Callbacks: both :meth:`run` and :meth:`relax` take ``callback(sim: Simulation) -> None``; run calls
    it after each refresh, relax after each equilibrium check, with the report in
    :attr:`last_equilibrium`.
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
        refresh_every: int = 100,
        only_contacts: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        if packing.n < 2:
            raise ParameterError(f"n = {packing.n} grains: at least 2 are needed")
        check_range("cundall", cundall, 0.0, 1.0, high_open=True)
        check_range("dt_fraction", dt_fraction, 0.0, 0.5, low_open=True)
        check_range("max_overlap", max_overlap, 0.0, 1.0, low_open=True)
        if dt is not None:
            check_range("dt", dt, 0.0, math.inf, low_open=True)
        self.refresh_every = check_int("refresh_every", refresh_every, 1)
        _check_finite(packing)
        self.p = packing
        self.control = control if control is not None else CellControl.fixed()
        self.cundall = float(cundall)
        self.dt_fraction = float(dt_fraction)
        self.fixed_dt = dt
        self.max_overlap = float(max_overlap)
        self.criteria = criteria if criteria is not None else EquilibriumCriteria()
        #: the equilibrium report of :meth:`relax`'s last check (None before one)
        self.last_equilibrium: EquilibriumReport | None = None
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
        self._mass = np.ascontiguousarray(packing.dynamic_mass)
        self._inertia = np.ascontiguousarray(packing.dynamic_inertia)
        # the inertia number's grain mass is the physical one, with or without density scaling
        self._grain_mass = float(packing.mass.mean())
        self._rmax = float(packing.radius.max())
        # the fastest contact of a polydisperse packing is between two of its smallest grains
        self._rmin = float(packing.radius.min())
        self._poly = self._rmin < self._rmax * (1.0 - 1e-12)
        self._mass_min = float(self._mass.min()) if self._poly else 0.0
        self._modes = self.control.mode_codes
        n = packing.n
        # one chunk per thread, fixed for the life of the simulation (reproducibility); a small packing
        # runs on one thread (:data:`SERIAL_BELOW`)
        self.nchunk = 1 if n < SERIAL_BELOW else max(int(nb.get_num_threads()), 1)
        self._buf = Buffers(
            acc=np.zeros((self.nchunk * n, 6)),
            virial=np.zeros((self.nchunk, 3)),
            h_max=np.zeros(self.nchunk),
            kin=np.zeros((self.nchunk, 3)),
            disp_max=np.zeros(self.nchunk),
            grain_bounds=chunk_bounds(n, self.nchunk),
        )
        self.rebuilds = 0
        self._refreshed: tuple[int, object] = (-1, None)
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
            if not fits_blocks(packing.pair_i, packing.pair_j, n, self.nchunk):
                # a list that a run with another chunk count left: the same pairs, put in this run's order
                o = reorder_for_blocks(packing.pair_i, packing.pair_j, packing.h_prev, n, self.nchunk)
                packing.pair_i, packing.pair_j = packing.pair_i[o], packing.pair_j[o]
                packing.tangential, packing.h_prev = packing.tangential[o], packing.h_prev[o]
            self._pair_setup()
        # the kinetic stress of the last half step, as the particle kernel leaves it
        self._buf.kin[0] = np.einsum("i,ia->a", self._mass, packing.vel * packing.vel)
        if packing.dt <= 0 or dt is not None:
            packing.dt = self.time_step()
        saved = IntegratorState.of(packing)
        if saved is not None and saved.control == self.control.to_dict():
            self._set_integrator(saved)
        else:
            self._update_cell_params()
        # the record lives in packing.integrator only (the fields of states saved before it are dropped)
        packing.cell_gain = None
        packing.meta.pop("_cell_control", None)

    # ------------------------------------------------------------ neighbours
    @property
    def threads(self) -> int:
        """Threads the step runs on: one per chunk."""
        return self.nchunk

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

    # ------------------------------------------------- the kernels' records
    def _grains(self) -> Grains:
        p = self.p
        return Grains(p.pos, p.vel, p.omega, p.radius, self._mass, self._inertia, p.force, p.torque)

    def _pairs(self, tang: np.ndarray | None = None, h_prev: np.ndarray | None = None) -> PairList:
        p = self.p
        tang = p.tangential if tang is None else tang
        h_prev = p.h_prev if h_prev is None else h_prev
        return PairList(p.pair_i, p.pair_j, self._active, tang, h_prev, self._bounds, p.nbr_pos, p.nbr_L, self.skin)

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
        mstar = 0.5 * self._grain_mass
        if self._poly:  # the stiffest, lightest pair: two of the smallest grains, at the mean grain's force
            rstar = 0.5 * self._rmin
            mstar = 0.5 * self._mass_min
        et = p.material.E_tilde
        pr = self._target_pressure()
        # typical normal force under P (eq. 2 with zΦ ≈ 3.8), and its overlap
        n_typ = math.pi * a * a * pr / 3.8
        h_p = float(hertz_overlap_from_force(n_typ, rstar, et))
        c = p.contacts(include_zero_force=True) if contacts is None else contacts
        h_max = float(c.overlap.max()) if len(c) else 0.0
        # head-on Hertz collision at twice the fastest grain speed
        vmax = 2.0 * float(np.sqrt((p.vel**2).sum(axis=1).max())) if p.n else 0.0
        h_coll = hertz_impact_overlap(vmax, mstar, rstar, et)
        h_ref = max(h_max, 2.0 * h_p, h_coll)
        kn = float(hertz_stiffness(h_ref, rstar, et))
        return self.dt_fraction * math.pi * math.sqrt(mstar / kn)

    def _update_cell_params(self, contacts=None) -> None:
        """Recompute cell mass, cell-mode frequency and rate cap (the :class:`IntegratorState`)."""
        p = self.p
        a = p.diameter
        mass = self.control.cell_mass(p.L, self._grain_mass, a)
        cap = self.control.rate_cap(self._grain_mass, a)
        c = p.contacts() if contacts is None else contacts.loaded()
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
        self._set_integrator(IntegratorState(self.control.to_dict(), tuple(float(x) for x in mass),
                                             tuple(float(x) for x in omega_c), float(cap)))  # fmt: skip

    def _set_integrator(self, state: IntegratorState) -> None:
        self.integrator = state
        self.p.integrator = state.to_dict()
        self._cell_mass = np.array(state.cell_mass, dtype=np.float64)
        self._omega_c = np.array(state.cell_omega, dtype=np.float64)
        self._rate_cap = float(state.rate_cap)

    # ------------------------------------------------------------------ run
    def _advance(self, nsteps: int) -> int:
        """Advance up to ``nsteps``; stops early when the list must be rebuilt.

        A multi-chunk simulation returns to Python every :data:`ADAPT_EVERY` steps to choose its thread
        count (:func:`beadpack.core.threads.adaptive_threads`); the steps are the same either way.
        """
        p = self.p
        c = self.control
        cell = CellState(p.L, p.L_dot, self._modes, c.stress, c.strain_rate, self._cell_mass, self._omega_c,
                         float(c.cell_damping), self._rate_cap)  # fmt: skip
        step = StepParams(float(p.dt), self.cundall, self._rmax)
        law = contact_params(p.material, p.law)
        if law.mu == 0.0:
            # the frictionless pair kernel leaves the history alone: without friction it is zero
            p.tangential.fill(0.0)
        grains, pairs = self._grains(), self._pairs()
        every = nsteps if self.nchunk == 1 else ADAPT_EVERY
        done = 0
        while done < nsteps:
            k = min(nsteps - done, every)
            # a one-chunk simulation wakes no idle thread; on a busy machine the chunks share fewer threads
            with at_most_threads(adaptive_threads(self.nchunk)):
                d, p.time = advance_steps(int(k), grains, pairs, cell, self._buf, law, step, float(p.time))
            done += int(d)
            if d < k:
                break
        p.step += done
        return done

    def _check_blowup(self) -> None:
        p = self.p
        if not (np.isfinite(p.pos).all() and np.isfinite(p.vel).all() and np.isfinite(p.L).all()):
            bad = np.where(~np.isfinite(p.pos).all(axis=1) | ~np.isfinite(p.vel).all(axis=1))[0]
            raise NumericalBlowUp(
                f"non-finite state at step {p.step} (grains {bad[:10].tolist()}); dt = {p.dt:.3e} s. "
                "Try a smaller dt_fraction or a lower inertia number."
            )
        hmax = float(self._buf.h_max.max())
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

    def run(self, nsteps: int, *, callback: Callback | None = None) -> RunReport:
        """Advance exactly ``nsteps`` steps (in place); ``callback(sim)`` after each refresh (class docstring)."""
        nsteps = check_int("nsteps", nsteps, 0)
        _check_finite(self.p)
        p = self.p
        t0 = _time.perf_counter()
        target = p.step + nsteps
        every = self.refresh_every
        imax = 0.0
        r0 = self.rebuilds
        while p.step < target:
            next_refresh = (p.step // every + 1) * every
            chunk = min(target, next_refresh) - p.step
            done = self._advance(chunk)
            if done < chunk:
                self._check_blowup()
                self._rebuild()
            if p.step % every == 0:
                self._check_blowup()
                self._refresh()
                imax = max(imax, self.inertia_number())
                if callback is not None:
                    callback(self)
        self._check_blowup()
        return RunReport(steps=nsteps, seconds=_time.perf_counter() - t0, inertia_max=imax,
                         rebuilds=self.rebuilds - r0)  # fmt: skip

    def _refresh(self) -> None:
        # one contact list for both updates: building it is the serial cost of this call; kept for an
        # equilibrium check at the same step (:meth:`relax`)
        c = self.p.contacts(include_zero_force=True)
        self._refreshed = (self.p.step, c)
        if self.fixed_dt is None:
            self.p.dt = self.time_step(c)
        self._update_cell_params(c)

    def equilibrium(self, contacts=None) -> EquilibriumReport:
        """The criteria now (:func:`equilibrium_report`; ``contacts``: this state's full contact list if at hand)."""
        return equilibrium_report(self.p, self.control, self.criteria, contacts=contacts)

    def relax(
        self,
        max_steps: int = 1_000_000,
        *,
        equilibrium_every: int = 200,
        min_steps: int = 0,
        callback: Callback | None = None,
    ) -> RunReport:
        """Run (in place) until the equilibrium criteria hold, measured every ``equilibrium_every`` steps.

        ``callback(sim)`` is called after each measurement, with the report in :attr:`last_equilibrium`.
        """
        max_steps = check_int("max_steps", max_steps, 0)
        every = check_int("equilibrium_every", equilibrium_every, 1)
        t0 = _time.perf_counter()
        steps = 0
        imax = 0.0
        r0 = self.rebuilds
        rep = None
        while steps < max_steps:
            n = min(every, max_steps - steps)
            r = self.run(n)
            steps += n
            imax = max(imax, r.inertia_max)
            # the refresh that ended the run measured this very state's contacts: reuse them
            step, c = self._refreshed
            rep = self.last_equilibrium = self.equilibrium(c if step == self.p.step else None)
            if callback is not None:
                callback(self)
            if steps >= min_steps and rep.ok:
                return RunReport(steps, _time.perf_counter() - t0, True, rep, imax, self.rebuilds - r0)
        return RunReport(steps, _time.perf_counter() - t0, False, rep, imax, self.rebuilds - r0)

    # ------------------------------------------------------------ pair data
    def pair_table(self) -> np.ndarray:
        """Per-pair forces at the current positions, history untouched (columns: :func:`pair_forces`)."""
        p = self.p
        out = np.zeros((p.pair_i.shape[0], NCOL))
        pairs = self._pairs(p.tangential.copy(), p.h_prev.copy())
        pair_forces(self._grains(), pairs, p.L, -p.L_dot / p.L, contact_params(p.material, p.law), p.dt, out, False)
        return out

    def step_stress(self) -> np.ndarray:
        """Diagonal stress the cell control acted on in the last step: every contact force
        (viscous part included) and the kinetic term, eq. (1)."""
        return (self._buf.virial.sum(axis=0) + self._buf.kin.sum(axis=0)) / self.p.volume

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
        i, j = p.pair_i, p.pair_j
        f = pair_sums(i, j, out[:, 0:3], p.n)
        tq = np.zeros((p.n, 3))
        for a in range(3):
            tq[:, a] = np.bincount(i, out[:, 3 + a], p.n) + np.bincount(j, out[:, 6 + a], p.n)
        v = p.vel + 0.5 * p.dt * f / m[:, None]
        w = p.omega + 0.5 * p.dt * tq / self._inertia[:, None]
        ek = 0.5 * float(np.sum(m[:, None] * v * v))
        er = 0.5 * float(np.sum(self._inertia[:, None] * w * w))
        h = out[:, 11]
        eh = 0.4 * float(np.sum(out[:, 10] * h))
        c = h > 0
        rstar = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])
        kt = p.material.alpha_T * hertz_stiffness(h, rstar, p.material.E_tilde)
        t2 = np.sum(p.tangential**2, axis=1)
        et = 0.5 * float(np.sum(t2[c] / kt[c])) if c.any() else 0.0
        return {"kinetic": ek, "rotational": er, "hertz": eh, "tangential": et, "total": ek + er + eh + et}


#: the fields of a packing that must be finite before it is run
_FINITE_FIELDS = ("pos", "radius", "L", "vel", "omega", "L_dot", "tangential", "h_prev")


def _check_finite(p: Packing) -> None:
    """Refuse a non-finite state (a NaN or inf would reach the kernels), naming the field and the first index."""
    for name in _FINITE_FIELDS:
        v = np.asarray(getattr(p, name))
        bad = ~np.isfinite(v)
        if bad.any():
            idx = tuple(int(x) for x in np.argwhere(bad)[0])
            where = f"[{', '.join(map(str, idx))}]" if idx else ""
            raise ParameterError(
                f"packing.{name}{where} = {float(v[idx])!r} is not finite: a state must be finite to be run"
            )
    if not math.isfinite(p.dt):
        raise ParameterError(f"packing.dt = {p.dt!r} is not finite: a state must be finite to be run")
