"""Assembly protocols of the paper's series (A, A0, B, C, D, Z; §III, paper I).

The granular gas is the common starting point: :func:`granular_gas`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict

from beadpack.core.errors import ParameterError
from beadpack.core.material import DEFAULT_DIAMETER, GLASS
from beadpack.core.validate import check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.state import Packing
from beadpack.protocols.compression import set_friction
from beadpack.protocols.gas import compress_gas
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.stages import FAST_CUNDALL, GAS_INERTIA, GAS_VELOCITY, QUASISTATIC_INERTIA, equilibrate
from beadpack.protocols.vibration import CRecipe, vibrate

#: recipe parameters of every series; documented in docs/protocols.md.  ``gas``: the gas stage's
#: inertia number, normal damping ζ (None: the contact law's) and r.m.s. velocity (× √(a P₀/ρ)).
#: D's gas is kept agitated and weakly damped while it is compressed slowly (**[choice]**): a cold,
#: near-critically damped gas freezes into a loose network before friction matters (Φ ≈ 0.578 for
#: μ = 0.3 and μ = ∞ alike); agitated, it jams as a gas, at the paper's Φ ≈ 0.59.
_GAS = {"inertia": GAS_INERTIA, "zeta": None, "velocity": GAS_VELOCITY}
SERIES = {
    "A": {"assembly_mu": 0.0, "final_mu": 0.3, "pressure": 10e3, "gas": _GAS},
    "A0": {"assembly_mu": 0.0, "final_mu": 0.0, "pressure": 10e3, "gas": _GAS},
    "B": {"assembly_mu": 0.02, "final_mu": 0.3, "pressure": 10e3, "gas": _GAS},
    "C": {"assembly_mu": 0.0, "final_mu": 0.3, "pressure": 10e3, "gas": _GAS},
    "D": {
        "assembly_mu": 0.3,
        "final_mu": 0.3,
        "pressure": 1e3,
        "gas": {"inertia": 1e-3, "zeta": 0.05, "velocity": 3.0},
    },
    "Z": {"assembly_mu": math.inf, "final_mu": math.inf, "pressure": 1e3, "gas": _GAS},
}


def prepare(
    series: str,
    n: int,
    pressure: float | None = None,
    *,
    seed: int = 0,
    cundall: float = FAST_CUNDALL,
    gas_cundall: float = 0.0,
    gas_inertia: float | None = None,
    gas_zeta: float | None = None,
    gas_velocity: float | None = None,
    phi0: float = 0.45,
    c_recipe: CRecipe | None = None,
    progress: bool = False,
) -> Packing:
    """Assemble a packing of the given series (§III; paper I).

    * A: gas compressed with μ = 0 (fast: random close packing), then μ = 0.3.
    * A0: as A, frictionless throughout.
    * B: gas compressed with μ₀ = 0.02, then μ = 0.3.
    * C: an A packing vibrated (:func:`vibrate`), then μ = 0.3.
    * D: gas compressed with μ = 0.3.
    * Z: gas compressed with μ = ∞ (no sliding).

    ``pressure`` defaults to the series' preparation pressure (10 kPa; 1 kPa for
    D and Z).  The gas is compressed with the paper's dynamics (viscous normal
    damping only, ``gas_cundall = 0``: local damping would slow the
    rearrangements); the final equilibration uses Cundall damping ``cundall``
    (``0`` = paper-faithful throughout).  Frictionless assemblies that are
    followed by friction (A, B, C) stop once the network is formed (criteria
    within a factor 100) and reach full equilibrium with μ = 0.3.  ``gas_inertia``,
    ``gas_zeta`` and ``gas_velocity`` (None: the series' ``SERIES[s]["gas"]``) set the
    gas stage: its inertia number, normal damping and r.m.s. velocity in units of
    √(a P₀/ρ), P₀ = 1 kPa.
    """
    if series not in SERIES:
        raise ParameterError(f"series = {series!r} is not one of {', '.join(SERIES)}")
    rec = SERIES[series]
    pressure = rec["pressure"] if pressure is None else pressure
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    base = "A" if series == "C" else series
    gas = SERIES[base]["gas"]
    gas_inertia = gas["inertia"] if gas_inertia is None else gas_inertia
    gas_zeta = gas["zeta"] if gas_zeta is None else gas_zeta
    gas_velocity = gas["velocity"] if gas_velocity is None else gas_velocity
    check_range("gas_inertia", gas_inertia, 0.0, math.inf, low_open=True)
    check_range("gas_velocity", gas_velocity, 0.0, math.inf)
    if gas_zeta is not None:
        check_range("gas_zeta", gas_zeta, 0.0, math.inf)
    t0 = time.perf_counter()
    mu0 = SERIES[base]["assembly_mu"]
    v_gas = gas_velocity * math.sqrt(DEFAULT_DIAMETER * 1e3 / GLASS.rho)
    p, _ = compress_gas(n, pressure, seed=seed, mu=mu0, phi0=phi0, inertia=gas_inertia, cundall=gas_cundall,
                        progress=progress, gas_zeta=gas_zeta, velocity=v_gas,
                        final=not (series == "C" or rec["final_mu"] != mu0), final_cundall=cundall)  # fmt: skip
    if series == "C":
        set_friction(p, 0.3)
        vibrate(p, pressure, c_recipe or CRecipe(), seed=seed, cundall=cundall, progress=progress)
    elif rec["final_mu"] != mu0:
        set_friction(p, rec["final_mu"])
        equilibrate(p, CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA), name="friction on",
                    cundall=cundall, progress=progress)  # fmt: skip
    if cundall > 0 and 0.0 < p.law.mu < math.inf:
        release_sliding(p, pressure, seed=seed)
    p.meta["series"] = series
    p.meta["prepare"] = {
        "series": series, "n": n, "pressure": pressure, "seed": seed, "cundall": cundall,
        "gas_inertia": gas_inertia, "gas_cundall": gas_cundall, "gas_zeta": gas_zeta, "gas_velocity": gas_velocity,
        "phi0": phi0, "seconds": time.perf_counter() - t0,
        "c_recipe": asdict(c_recipe or CRecipe()) if series == "C" else None,
    }  # fmt: skip
    return p
