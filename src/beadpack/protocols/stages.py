"""The building block of every protocol: one stage of MD to equilibrium (:func:`equilibrate`), its
:class:`StageReport`, and the recipe constants the series share (docs/protocols.md).

Every stage appends its report to ``packing.meta["stages"]`` and logs a one-line summary at INFO level
(progress lines every few seconds while it runs), through ``logging.getLogger(__name__)``.

Inertia number (§VII): I = ε̇ √(m/(aP)) (:meth:`~beadpack.engine.dynamics.Simulation.inertia_number`),
with m the mean grain mass and a the mean diameter.  For equal spheres that is the paper's I; for a
polydisperse packing it is a convention (the mean grain), not a per-grain inertia number (docs/psd.md).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.minimize import minimize_enthalpy
from beadpack.engine.state import Packing

logger = logging.getLogger(__name__)

#: gas-compression inertia number (fast enough to avoid crystallisation, paper I)
GAS_INERTIA = 1e-2
#: r.m.s. velocity per component of the gas, in units of √(P_v/ρ) with P_v = :data:`GAS_VELOCITY_PRESSURE`
GAS_VELOCITY = 0.1
#: the pressure of the gas velocity unit √(P_v/ρ) (Pa): 1 Pa, i.e. 2 cm/s for glass, whatever the diameter
GAS_VELOCITY_PRESSURE = 1.0
#: Cundall local damping used in the fast relaxation path (0 = paper-faithful)
FAST_CUNDALL = 0.7
#: default inertia number of quasistatic stages (§VII: I ≤ 1e-4; 1e-5 for fragile states)
QUASISTATIC_INERTIA = 1e-4
#: factor on the criteria of the loose stages (a jammed network, before its final settling)
LOOSE_FACTOR = 100.0
#: a frictionless gas counts as jammed (``gas_finish = "minimise"``) when the criteria hold within this factor and
#: Φ changed by less than :data:`JAM_PHI_TOL` (relative) over the last :data:`JAM_WINDOW` steps
JAM_FACTOR = 1000.0
JAM_WINDOW = 10_000
JAM_PHI_TOL = 5e-5
#: default step budget of one equilibration stage
MAX_STEPS = 2_000_000
#: when the rounds of a frictionless finish all fail, the gas creeps this many more steps under its own stage-1
#: settings and the finish starts again, at most :data:`CREEP_RETRIES` times (seen: an A0 gas at n = 4000 still
#: rearranging when its stage 1 ended; docs/protocols.md)
CREEP_STEPS = 300_000
CREEP_RETRIES = 2
#: seconds between two progress lines of a running stage
PROGRESS_SECONDS = 5.0


@dataclass
class StageReport:
    """Cost and outcome of one protocol stage (or of several, chained by :meth:`then`)."""

    name: str
    steps: int
    seconds: float
    converged: bool
    inertia_max: float
    equilibrium: dict | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    def then(self, later: StageReport) -> StageReport:
        """This stage followed by ``later``: costs added, outcome of the later one (name kept)."""
        return StageReport(self.name, self.steps + later.steps, self.seconds + later.seconds, later.converged,
                           max(self.inertia_max, later.inertia_max), later.equilibrium)  # fmt: skip


def _log_stage(p: Packing, rep: StageReport) -> None:
    """Record a finished stage in ``p.meta["stages"]`` and log it at INFO level."""
    p.meta.setdefault("stages", []).append(rep.to_dict())
    logger.info("%s: %d steps, %.1f s, %s, Φ = %.4f", rep.name, rep.steps, rep.seconds,
                "converged" if rep.converged else "NOT converged", p.phi)  # fmt: skip


def equilibrate(
    p: Packing,
    control: CellControl,
    *,
    name: str = "equilibrate",
    cundall: float = FAST_CUNDALL,
    max_steps: int = MAX_STEPS,
    equilibrium_every: int = 500,
    criteria: EquilibriumCriteria | None = None,
    min_steps: int = 0,
    snapshot: Callable[[Packing, int], None] | None = None,
    done_before: int = 0,
) -> StageReport:
    """Run ``p`` (in place) under ``control`` until the equilibrium criteria hold (after at least ``min_steps``).

    The criteria are measured every ``equilibrium_every`` steps; progress is logged at INFO level
    every :data:`PROGRESS_SECONDS`.  ``snapshot(p, steps)``, if given, is called after each measurement
    whose criteria fail, with the stage's steps so far: a state to continue the stage from.  A stage
    continued from such a state (``done_before`` = its steps, ``max_steps`` the whole stage's budget) takes
    the path of the uninterrupted one, step for step, and reports the whole stage's steps.
    """
    sim = Simulation(p, control, cundall=cundall, criteria=criteria)
    t0 = time.perf_counter()
    last = [t0]
    start = p.step - done_before

    def progress(s: Simulation) -> None:
        if logger.isEnabledFor(logging.INFO) and time.perf_counter() - last[0] > PROGRESS_SECONDS:
            last[0] = time.perf_counter()
            eq = s.last_equilibrium
            logger.info("[%s] step %d: Φ = %.4f, P = %.4g Pa, %s", name, s.p.step, s.p.phi, eq.pressure, eq)
        if snapshot is not None and not s.last_equilibrium.ok:
            snapshot(s.p, s.p.step - start)

    r = sim.relax(max(max_steps - done_before, 0), equilibrium_every=equilibrium_every, callback=progress,
                  min_steps=max(min_steps - done_before, 0))  # fmt: skip
    rep = StageReport(
        name, done_before + r.steps, time.perf_counter() - t0, r.converged, r.inertia_max,
        r.equilibrium.to_dict() if r.equilibrium else None,
    )  # fmt: skip
    _log_stage(p, rep)
    return rep


def compress_until_jammed(
    p: Packing,
    control: CellControl,
    *,
    name: str,
    cundall: float,
    max_steps: int,
    snapshot: Callable[[Packing, int], None] | None = None,
    done_before: int = 0,
) -> StageReport:
    """Run ``p`` (in place) until it is jammed: the criteria hold within :data:`JAM_FACTOR` and Φ changed by
    less than :data:`JAM_PHI_TOL` (relative) over the last :data:`JAM_WINDOW` steps.

    The criteria alone pass in transients of a gas that still compacts (A, n = 1000: at Φ 0.628, 0.006 below
    the jammed Φ).  ``snapshot`` and ``done_before`` as in :func:`equilibrate` (one snapshot per window).
    """
    sim = Simulation(p, control, cundall=cundall, criteria=EquilibriumCriteria().scaled(JAM_FACTOR))
    t0 = time.perf_counter()
    steps, imax, ok, rep = done_before, 0.0, False, None
    while steps < max_steps and not ok:
        phi0 = p.phi
        n = min(JAM_WINDOW, max_steps - steps)
        r = sim.run(n)
        steps += n
        imax = max(imax, r.inertia_max)
        rep = sim.equilibrium()
        ok = rep.ok and abs(p.phi - phi0) <= JAM_PHI_TOL * phi0
        if snapshot is not None and not ok:
            snapshot(p, steps)
    out = StageReport(name, steps, time.perf_counter() - t0, ok, imax, rep.to_dict() if rep else None)
    _log_stage(p, out)
    return out


@dataclass(frozen=True)
class GasStage:
    """How a gas's stage 1 ran, to continue it by: its cell control, its local damping and its contact law."""

    control: CellControl
    cundall: float
    law: ContactLaw

    @classmethod
    def isotropic(cls, pressure: float, inertia: float, cundall: float, law: ContactLaw,
                  zeta: float | None = None) -> GasStage:  # fmt: skip
        """Stage 1 of a gas under isotropic ``pressure`` at inertia number ``inertia``, with local damping
        ``cundall`` and the contact law ``law``, its normal damping replaced by ``zeta`` where given."""
        return cls(CellControl.isotropic(pressure, inertia=inertia), float(cundall),
                   law if zeta is None else ContactLaw(mu=law.mu, zeta=zeta))  # fmt: skip


def creep(p: Packing, gas: GasStage, steps: int, *, name: str = "creep gas") -> StageReport:
    """``steps`` more MD steps of stage 1 (in place) under ``gas``, whatever the criteria say: the time a gas that
    is still rearranging needs.  The packing keeps its own law afterwards.  Its report is converged when the
    equilibrium criteria hold at the end."""
    law = p.law
    p.law = gas.law
    t0 = time.perf_counter()
    try:
        sim = Simulation(p, gas.control, cundall=gas.cundall)
        r = sim.run(steps)
        eq = sim.equilibrium()
    finally:
        p.law = law
    rep = StageReport(name, r.steps, time.perf_counter() - t0, eq.ok, r.inertia_max, eq.to_dict())
    _log_stage(p, rep)
    return rep


def _minimise_and_check(p: Packing, pressure: float, ctl: CellControl, cundall: float, max_steps: int,
                        rounds: int = 4, gas: GasStage | None = None) -> StageReport:  # fmt: skip
    """Frictionless finish (in place): enthalpy minimum, then an MD check of at most 50 000 steps, repeated.

    A minimiser can stop at a point that MD then leaves along a soft, unstable direction, and
    MD alone creeps for millions of steps in such near-isostatic networks (seen: A0, n = 1000);
    a failed check therefore minimises again from where MD left the packing.  If every round fails and the
    gas's stage 1 is given (``gas``), the gas was still rearranging: it :func:`creep` s
    ``min(CREEP_STEPS, max_steps)`` more steps and the rounds start again, at most :data:`CREEP_RETRIES` times.
    A finish that converges never creeps, so its state is the one it was without this fallback.
    """
    rep = _finish_rounds(p, pressure, ctl, cundall, max_steps, rounds)
    for _ in range(CREEP_RETRIES if gas is not None else 0):
        if rep.converged:
            break
        rep = rep.then(creep(p, gas, min(CREEP_STEPS, max_steps)))
        rep = rep.then(_finish_rounds(p, pressure, ctl, cundall, max_steps, rounds))
    return rep


def _finish_rounds(p: Packing, pressure: float, ctl: CellControl, cundall: float, max_steps: int,
                   rounds: int) -> StageReport:  # fmt: skip
    """The rounds of :func:`_minimise_and_check`: minimum, MD check, until a check passes or ``rounds`` are done."""
    rep = None
    for _ in range(rounds):
        t1 = time.perf_counter()
        info = minimize_enthalpy(p, pressure)
        rep_m = StageReport("enthalpy minimisation", info.evaluations, time.perf_counter() - t1, info.success, 0.0,
                            info.to_dict())  # fmt: skip
        _log_stage(p, rep_m)
        check = equilibrate(p, ctl, name="equilibrate mu=0", cundall=cundall, max_steps=min(max_steps, 50_000))
        rep = rep_m.then(check) if rep is None else rep.then(rep_m).then(check)
        if check.converged:
            break
    return rep
