"""Quasistatic isotropic pressure paths (paper II): :func:`compress_to` a new pressure level (in place),
the half-decade levels of the paper's cycles, and :func:`set_friction`.
"""

from __future__ import annotations

import math

from beadpack.core.validate import check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.state import Packing
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    LOOSE_FACTOR,
    QUASISTATIC_INERTIA,
    StageReport,
    _minimise_and_check,
    equilibrate,
)

#: relative slack of ``down_to`` in :func:`half_decade_levels`: a state's measured pressure is its nominal one
#: within the stress criterion (1e-4), and a level within this of ``down_to`` is the start of the cycle
DOWN_TO_RTOL = 1e-3


def half_decade_levels(p_min: float = 1e3, p_max: float = 100e6, *, down_to: float | None = None) -> list[float]:
    """Half-decade pressure levels p_min … p_max, and back down to ``down_to`` (paper II).

    ``down_to`` may be a state's measured pressure: the levels go down to the last one not below it by more
    than :data:`DOWN_TO_RTOL`, so a cycle from 10 kPa measured as 10 000.4 Pa returns to 10 kPa.
    """
    check_range("p_min", p_min, 0.0, math.inf, low_open=True)
    check_range("p_max", p_max, p_min, math.inf)
    k0 = round(2 * math.log10(p_min))
    k1 = round(2 * math.log10(p_max))
    up = [10 ** (k / 2) for k in range(k0, k1 + 1)]
    up = [round(x, 6 - int(math.floor(math.log10(x)))) for x in up]
    if down_to is None:
        return up
    check_range("down_to", down_to, 0.0, p_max, low_open=True)
    down = [x for x in reversed(up[:-1]) if x >= down_to * (1 - DOWN_TO_RTOL)]
    return up + down


def compress_to(
    p: Packing,
    pressure: float,
    *,
    inertia: float = QUASISTATIC_INERTIA,
    cundall: float = FAST_CUNDALL,
    max_steps: int = 3_000_000,
) -> StageReport:
    """Quasistatic isotropic change of the pressure to ``pressure`` (up or down, in place), then full equilibrium.

    Frictionless packings are taken by MD to the new pressure only within a factor 100 of the
    criteria; the enthalpy minimiser then finishes and MD checks the result.  Their soft,
    near-isostatic networks otherwise creep for millions of steps (seen: A0, n = 1000, 10 →
    31.6 kPa, not converged after 3 million steps).  Frictional packings settled with local damping
    (``cundall > 0``) end with :func:`~beadpack.protocols.sliding.release_sliding` at the same
    inertia number.  ``max_steps`` is the budget of each stage.
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    max_steps = check_int("max_steps", max_steps, 1)
    ctl = CellControl.isotropic(pressure, inertia=inertia)
    name = f"compress to {pressure:g} Pa"
    if p.law.mu == 0.0:
        loose = EquilibriumCriteria().scaled(LOOSE_FACTOR)
        rep = equilibrate(p, ctl, name=name, cundall=cundall, max_steps=max_steps, criteria=loose)
        return rep.then(_minimise_and_check(p, pressure, ctl, cundall, max_steps))
    rep = equilibrate(p, ctl, name=name, cundall=cundall, max_steps=max_steps)
    if cundall > 0 and 0.0 < p.law.mu < math.inf:
        r2 = release_sliding(p, pressure, seed=p.seed + p.step, inertia=inertia)
        rep = rep.then(r2)
    return rep


def set_friction(p: Packing, mu: float) -> None:
    """Change the friction coefficient of a packing's contact law (in place; history kept)."""
    p.law = ContactLaw(mu=mu, zeta=p.law.zeta)
