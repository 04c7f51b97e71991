"""TODO docstring (protocols)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from beadpack.engine.cell import CellControl
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.minimize import minimize_enthalpy
from beadpack.engine.state import Packing

# ---------------------------------------------------------------------------
# assembly
# ---------------------------------------------------------------------------

#: gas-compression inertia number (fast enough to avoid crystallisation, paper I)
GAS_INERTIA = 1e-2
#: r.m.s. velocity per component of the gas, in units of √(a P₀/ρ) with P₀ = 1 kPa
GAS_VELOCITY = 0.1
#: Cundall local damping used in the fast relaxation path (0 = paper-faithful)
FAST_CUNDALL = 0.7
#: default inertia number of quasistatic stages (§VII: I ≤ 1e-4; 1e-5 for fragile states)
QUASISTATIC_INERTIA = 1e-4
#: factor on the criteria of the loose stages (a jammed network, before its final settling)
LOOSE_FACTOR = 100.0


@dataclass
class StageReport:
    """Cost and outcome of one protocol stage."""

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
    p.meta.setdefault("stages", []).append(rep.to_dict())


def equilibrate(
    p: Packing,
    control: CellControl,
    *,
    name: str = "equilibrate",
    cundall: float = FAST_CUNDALL,
    max_steps: int = 2_000_000,
    check_every: int = 500,
    criteria: EquilibriumCriteria | None = None,
    progress: bool = False,
    min_steps: int = 0,
) -> StageReport:
    """Run ``p`` under ``control`` until the equilibrium criteria hold (after at least ``min_steps``)."""
    sim = Simulation(p, control, cundall=cundall, criteria=criteria)
    t0 = time.perf_counter()
    last = [t0]

    def cb(s, eq):
        if progress and time.perf_counter() - last[0] > 5.0:
            last[0] = time.perf_counter()
            print(f"  [{name}] step {s.p.step}: Φ = {s.p.phi:.4f}, P = {eq.pressure:.4g} Pa, {eq}", flush=True)

    r = sim.relax(max_steps, check_every=check_every, callback=cb, min_steps=min_steps)
    rep = StageReport(
        name, r.steps, time.perf_counter() - t0, r.converged, r.inertia_max,
        r.equilibrium.to_dict() if r.equilibrium else None,
    )  # fmt: skip
    _log_stage(p, rep)
    return rep


def _minimise_and_check(p: Packing, pressure: float, ctl: CellControl, cundall: float, max_steps: int,
                        progress: bool, rounds: int = 4) -> StageReport:  # fmt: skip
    """Frictionless finish: enthalpy minimum, then an MD check of at most 50 000 steps, repeated.

    A minimiser can stop at a point that MD then leaves along a soft, unstable direction, and
    MD alone creeps for millions of steps in such near-isostatic networks (seen: A0, n = 1000);
    a failed check therefore minimises again from where MD left the packing.
    """
    rep = None
    for _ in range(rounds):
        t1 = time.perf_counter()
        info = minimize_enthalpy(p, pressure)
        rep_m = StageReport("enthalpy minimisation", info["evaluations"], time.perf_counter() - t1,
                            info["success"], 0.0, info)  # fmt: skip
        _log_stage(p, rep_m)
        if progress:
            print(f"  minimised: {info['iterations']} iterations, {rep_m.seconds:.1f} s", flush=True)
        check = equilibrate(p, ctl, name="equilibrate mu=0", cundall=cundall, max_steps=min(max_steps, 50_000),
                            progress=progress)  # fmt: skip
        rep = rep_m.then(check) if rep is None else rep.then(rep_m).then(check)
        if check.converged:
            break
    return rep
