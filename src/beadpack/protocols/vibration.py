"""Series C: an equilibrated A packing "vibrated" (dilated, agitated, recompressed; §III, paper I).

Our idealised recipe (:class:`CRecipe`, **[choice]** in docs/protocols.md); :func:`vibrate` applies it
in place and returns one :class:`~beadpack.protocols.stages.StageReport` for its three stages.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from beadpack.core.validate import check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.state import Packing
from beadpack.protocols.compression import set_friction
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    LOOSE_FACTOR,
    MAX_STEPS,
    QUASISTATIC_INERTIA,
    StageReport,
    _log_stage,
    equilibrate,
)


@dataclass
class CRecipe:
    """Idealised vibration of series C (our recipe; paper I's exact one is not known).

    From an equilibrated A state: (1) dilate homogeneously, positions and cell
    scaled by ``1 + dilation``, so that every contact opens; (2) agitate: random
    Gaussian velocities of r.m.s. ``agitation`` × √(P/ρ) in the rigid dilated cell,
    with friction ``mu_agitation``, for ``duration`` inertial times; (3) recompress
    with μ = 0.3 under P at inertia number ``inertia``.  ``zeta`` (None: the law's)
    is the normal damping during (2) and (3); the settled state has the law's own.
    """

    dilation: float = 0.005
    agitation: float = 0.05
    duration: float = 2.0
    mu_agitation: float = 0.3
    inertia: float = 1e-3
    zeta: float | None = 0.05

    def __post_init__(self) -> None:
        check_range("dilation", self.dilation, 0.0, 1.0, low_open=True)
        check_range("agitation", self.agitation, 0.0, math.inf)
        check_range("duration", self.duration, 0.0, math.inf)
        check_range("mu_agitation", self.mu_agitation, 0.0, math.inf, allow_inf=True)
        check_range("inertia", self.inertia, 0.0, math.inf, low_open=True)
        if self.zeta is not None:
            check_range("zeta", self.zeta, 0.0, math.inf)


def vibrate(p: Packing, pressure: float, recipe: CRecipe | None = None, *, seed: int = 0,
            cundall: float = FAST_CUNDALL, inertia: float = QUASISTATIC_INERTIA,
            max_steps: int = MAX_STEPS) -> StageReport:  # fmt: skip
    """Series C from an A packing (in place): dilation, agitation, recompression (see :class:`CRecipe`).

    The recompression runs under the paper's dynamics until the criteria hold within a factor 100,
    then Cundall damping ``cundall`` (0: viscous only) settles it at inertia number ``inertia``, as in
    :func:`~beadpack.protocols.gas.jam`.  ``max_steps`` is the budget of each of those two stages.
    Returns the report of the three stages together (each is also in ``p.meta["stages"]``).
    """
    recipe = CRecipe() if recipe is None else recipe
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    max_steps = check_int("max_steps", max_steps, 1)
    rng = np.random.default_rng([seed, 0xC])
    f = 1.0 + recipe.dilation
    p.pos *= f
    p.L = p.L * f
    p.L_dot[:] = 0.0
    # contacts are open: the stored tangential history goes with them
    p.tangential[:] = 0.0
    p.h_prev[:] = 0.0
    zeta_settle = p.law.zeta
    if recipe.zeta is not None:
        p.law = ContactLaw(mu=p.law.mu, zeta=recipe.zeta)
    set_friction(p, recipe.mu_agitation)
    v = recipe.agitation * math.sqrt(pressure / p.material.rho)
    p.vel = rng.normal(0.0, v, (p.n, 3))
    p.vel -= p.vel.mean(axis=0)
    p.omega[:] = 0.0
    p.nbr_pos = None  # force a list rebuild at the new scale
    p.integrator = None  # and new cell parameters
    p.cell_gain = None
    sim = Simulation(p, CellControl.fixed())
    tau = math.sqrt(float(p.mass.mean()) / (p.diameter * pressure))
    nsteps = int(recipe.duration * tau / p.dt) + 1
    t0 = time.perf_counter()
    r = sim.run(nsteps)
    agitation = StageReport("vibrate: agitation", nsteps, time.perf_counter() - t0, True, r.inertia_max)
    _log_stage(p, agitation)
    set_friction(p, 0.3)
    recompress = equilibrate(
        p, CellControl.isotropic(pressure, inertia=recipe.inertia), name="vibrate: recompress", cundall=0.0,
        max_steps=max_steps, criteria=EquilibriumCriteria().scaled(LOOSE_FACTOR),
    )  # fmt: skip
    p.law = ContactLaw(mu=p.law.mu, zeta=zeta_settle)
    settle = equilibrate(p, CellControl.isotropic(pressure, inertia=inertia), name="vibrate: settle", cundall=cundall,
                         max_steps=max_steps)  # fmt: skip
    return StageReport("vibrate", 0, 0.0, True, 0.0).then(agitation).then(recompress).then(settle)
