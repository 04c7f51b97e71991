"""TODO docstring (protocols)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from beadpack.core.validate import check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.state import Packing
from beadpack.protocols.compression import set_friction
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    LOOSE_FACTOR,
    QUASISTATIC_INERTIA,
    StageReport,
    _log_stage,
    equilibrate,
)

# ---------------------------------------------------------------------------
# series
# ---------------------------------------------------------------------------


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


def vibrate(p: Packing, pressure: float, recipe: CRecipe, *, seed: int = 0, cundall: float = FAST_CUNDALL,
            progress: bool = False) -> list:  # fmt: skip
    """Series C from an A packing (in place): dilation, agitation, recompression (see :class:`CRecipe`).

    The recompression runs under the paper's dynamics until the criteria hold within a factor 100,
    then Cundall damping ``cundall`` (0: viscous only) settles it, as in :func:`compress_gas`.
    """
    reports = []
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
        check_range("zeta", recipe.zeta, 0.0, math.inf)
        p.law = ContactLaw(mu=p.law.mu, zeta=recipe.zeta)
    set_friction(p, recipe.mu_agitation)
    v = recipe.agitation * math.sqrt(pressure / p.material.rho)
    p.vel = rng.normal(0.0, v, (p.n, 3))
    p.vel -= p.vel.mean(axis=0)
    p.omega[:] = 0.0
    p.nbr_pos = None  # force a list rebuild at the new scale
    p.cell_gain = None
    sim = Simulation(p, CellControl.fixed())
    tau = math.sqrt(float(p.mass.mean()) / (p.diameter * pressure))
    nsteps = int(recipe.duration * tau / p.dt) + 1
    t0 = time.perf_counter()
    r = sim.run(nsteps)
    rep = StageReport("vibrate: agitation", nsteps, time.perf_counter() - t0, True, r.inertia_max)
    _log_stage(p, rep)
    reports.append(rep)
    set_friction(p, 0.3)
    reports.append(
        equilibrate(
            p,
            CellControl.isotropic(pressure, inertia=recipe.inertia),
            name="vibrate: recompress",
            cundall=0.0,
            criteria=EquilibriumCriteria().scaled(LOOSE_FACTOR),
            progress=progress,
        )  # fmt: skip
    )
    p.law = ContactLaw(mu=p.law.mu, zeta=zeta_settle)
    reports.append(
        equilibrate(
            p,
            CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA),
            name="vibrate: settle",
            cundall=cundall,
            progress=progress,
        )  # fmt: skip
    )
    return reports
