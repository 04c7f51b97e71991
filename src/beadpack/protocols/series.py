"""Assembly of the paper's series (A, A0, B, C, D, Z; §III, paper I): :func:`prepare` and its
:class:`PrepareOptions`.

The granular gas is the common starting point (:mod:`beadpack.protocols.gas`).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from beadpack.core.errors import ParameterError
from beadpack.core.material import DEFAULT_DIAMETER, GLASS, Material
from beadpack.core.psd import MONO, PSD, as_psd
from beadpack.core.validate import check_choice, check_grain_count, check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Packing
from beadpack.protocols.compression import set_friction
from beadpack.protocols.gas import GAS_FINISHES, compress_gas, gas_velocity, granular_gas, jam
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    GAS_INERTIA,
    GAS_VELOCITY,
    QUASISTATIC_INERTIA,
    GasStage,
    _minimise_and_check,
    equilibrate,
)
from beadpack.protocols.vibration import CRecipe, vibrate

_GAS = {"inertia": GAS_INERTIA, "zeta": None, "velocity": GAS_VELOCITY}

#: recipe parameters of every series; documented in docs/protocols.md.  ``gas``: the gas stage's
#: inertia number, normal damping ζ (None: the contact law's) and r.m.s. velocity (× √(P_v/ρ), P_v = 1 Pa:
#: :func:`beadpack.protocols.gas.gas_velocity`).
#: D's gas is kept agitated and weakly damped while it is compressed slowly (**[choice]**): a cold,
#: near-critically damped gas freezes into a loose network before friction matters (Φ ≈ 0.578 for
#: μ = 0.3 and μ = ∞ alike); agitated, it jams as a gas, at the paper's Φ ≈ 0.59.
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


#: series whose preparations start from the same jammed gas (stage 1, for the same seed, n, pressure and
#: options): A's frictionless gas, which A0 finishes without friction and C vibrates.  A campaign computes it once
#: per sample (a ``gas`` step, :func:`jammed_gas`) instead of once per series.
SHARED_GAS = {"A": "A", "A0": "A", "C": "A"}


@dataclass(frozen=True)
class PrepareOptions:
    """How :func:`prepare` assembles a packing; every field is checked on construction.

    ``material`` and ``diameter`` (m) of the grains; ``psd``: their size distribution
    (:mod:`beadpack.core.psd`; a :class:`~beadpack.core.psd.PSD`, its string form such as
    ``"lognormal:sigma=0.2"`` or its record; default monodisperse), whose number-mean diameter is
    ``diameter`` unless it fixes absolute sizes (uniform, sieve; docs/psd.md).  ``cundall``: Cundall
    damping D of the final equilibrations (0 = paper-faithful throughout).  ``inertia``: inertia number
    of the quasistatic stages (the gas's final equilibration, "friction on", C's settling, the release of
    sliding contacts).
    ``max_steps``: step budget of each equilibration stage.  ``phi0``: solid fraction of the gas.
    The gas stage: ``gas_cundall`` (0: the paper's dynamics), and ``gas_inertia``, ``gas_zeta``,
    ``gas_velocity`` (None: the series' ``SERIES[s]["gas"]``): its inertia number, normal damping and
    r.m.s. velocity in units of √(P_v/ρ), P_v = 1 Pa.  ``gas_finish``: ``"md"`` (the default, the recipe of
    the paper's campaigns) or ``"minimise"``: a frictionless gas (A, A0, C) goes to the enthalpy minimiser
    once it is jammed instead of creeping to equilibrium under MD (:func:`~beadpack.protocols.gas.jam`).
    ``c_recipe``: C's vibration (None: :class:`CRecipe`).  ``mass_floor`` ∈ [0, 1]: density scaling of the
    dynamics (:attr:`~beadpack.engine.state.Packing.dynamic_mass`; 0, the default: true masses), for wide size
    distributions whose lightest grains set the time step (docs/psd.md, "Density scaling").
    """

    material: Material = GLASS
    diameter: float = DEFAULT_DIAMETER
    cundall: float = FAST_CUNDALL
    inertia: float = QUASISTATIC_INERTIA
    max_steps: int = 3_000_000
    phi0: float = 0.45
    gas_cundall: float = 0.0
    gas_inertia: float | None = None
    gas_zeta: float | None = None
    gas_velocity: float | None = None
    gas_finish: str = "md"
    c_recipe: CRecipe | None = None
    psd: PSD = field(default=MONO)
    mass_floor: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "psd", as_psd(self.psd))
        if not isinstance(self.material, Material):
            raise ParameterError(f"material = {self.material!r} must be a beadpack Material")
        check_range("diameter", self.diameter, 0.0, math.inf, low_open=True)
        check_range("cundall", self.cundall, 0.0, 1.0, high_open=True)
        check_range("inertia", self.inertia, 0.0, math.inf, low_open=True)
        check_int("max_steps", self.max_steps, 1)
        check_range("phi0", self.phi0, 0.0, 0.55, low_open=True)
        check_range("gas_cundall", self.gas_cundall, 0.0, 1.0, high_open=True)
        if self.gas_inertia is not None:
            check_range("gas_inertia", self.gas_inertia, 0.0, math.inf, low_open=True)
        if self.gas_zeta is not None:
            check_range("gas_zeta", self.gas_zeta, 0.0, math.inf)
        if self.gas_velocity is not None:
            check_range("gas_velocity", self.gas_velocity, 0.0, math.inf)
        check_choice("gas_finish", self.gas_finish, GAS_FINISHES)
        check_range("mass_floor", self.mass_floor, 0.0, 1.0)
        if self.c_recipe is not None and not isinstance(self.c_recipe, CRecipe):
            raise ParameterError(f"c_recipe = {self.c_recipe!r} must be a CRecipe")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["material"] = self.material.to_dict()
        d["psd"] = self.psd.to_dict()
        return d


def _options(opts: PrepareOptions | None, fields: dict) -> PrepareOptions:
    opts = opts if opts is not None else PrepareOptions()
    if fields:
        unknown = sorted(set(fields) - {f.name for f in dataclasses.fields(PrepareOptions)})
        if unknown:
            raise ParameterError(f"prepare() got {', '.join(unknown)}: not fields of PrepareOptions")
        opts = dataclasses.replace(opts, **fields)
    return opts


def _gas_recipe(series: str, n: int, pressure: float | None, seed: int, opts: PrepareOptions) -> dict:
    """What stage 1 of a series' preparation (the gas, compressed until jammed) depends on."""
    if series not in SERIES:
        raise ParameterError(f"series = {series!r} is not one of {', '.join(SERIES)}")
    n = check_grain_count("n", n)
    pressure = SERIES[series]["pressure"] if pressure is None else pressure
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    base = SHARED_GAS.get(series, series)
    gas = SERIES[base]["gas"]
    return {
        "base": base, "n": n, "pressure": float(pressure), "seed": seed, "mu0": SERIES[base]["assembly_mu"],
        "gas_inertia": gas["inertia"] if opts.gas_inertia is None else opts.gas_inertia,
        "gas_zeta": gas["zeta"] if opts.gas_zeta is None else opts.gas_zeta,
        "gas_velocity": gas["velocity"] if opts.gas_velocity is None else opts.gas_velocity,
        "gas_cundall": opts.gas_cundall, "phi0": opts.phi0, "max_steps": opts.max_steps,
        **({"gas_finish": opts.gas_finish} if opts.gas_finish != "md" else {}),
        **({"mass_floor": opts.mass_floor} if opts.mass_floor > 0 else {}),
        "material": opts.material.to_dict(), "diameter": opts.diameter, "psd": opts.psd.to_dict(),
    }  # fmt: skip


def _stops_after_gas(series: str) -> bool:
    """Whether the preparation goes on from the jammed gas without its final equilibration (friction follows)."""
    rec = SERIES[series]
    return series == "C" or rec["final_mu"] != SERIES[SHARED_GAS.get(series, series)]["assembly_mu"]


def jammed_gas(
    series: str,
    n: int,
    pressure: float | None = None,
    *,
    seed: int = 0,
    options: PrepareOptions | None = None,
    snapshot: Callable[[Packing], None] | None = None,
    resume: Packing | None = None,
    **fields,
) -> Packing:
    """Stage 1 of :func:`prepare` for a series of :data:`SHARED_GAS`: its gas compressed until jammed.  A MAKE step.

    ``prepare(s, ..., gas=jammed_gas(s, ...))`` gives the state that ``prepare(s, ...)`` gives, bit for bit, for
    every ``s`` that shares the gas (A, A0, C); the recipe is recorded in ``meta["jammed_gas"]`` and checked there.

    The compression is long (1.7 M steps at n = 4000), so it can be continued: ``snapshot(q)`` is called now and
    then with a partial state (its progress in ``q.meta["jammed_gas_partial"]``); ``resume=q`` continues from
    one and ends in the state of the uninterrupted run, bit for bit.  A partial state of another recipe is
    refused.
    """
    opts = _options(options, fields)
    if series not in SHARED_GAS:
        raise ParameterError(f"series = {series!r}: only {', '.join(SHARED_GAS)} start from a shared jammed gas")
    rec = _gas_recipe(series, n, pressure, seed, opts)
    if resume is None:
        p = granular_gas(rec["n"], opts.phi0, seed=seed, diameter=opts.diameter, material=opts.material,
                         law=ContactLaw(mu=rec["mu0"]), velocity=gas_velocity(rec["gas_velocity"], opts.material),
                         psd=opts.psd, mass_floor=opts.mass_floor)  # fmt: skip
        done = 0
    else:
        part = resume.meta.get("jammed_gas_partial") if isinstance(resume, Packing) else None
        if not isinstance(part, dict) or {k: v for k, v in part.items() if k != "steps"} != rec:
            raise ParameterError(f"resume = a partial gas of {_recipe_line(part)}, not of this one "
                                 f"({_recipe_line(rec)})")  # fmt: skip
        p = resume.copy()
        del p.meta["jammed_gas_partial"]
        done = int(part["steps"])

    def _snap(q: Packing, steps: int) -> None:
        q.meta["jammed_gas_partial"] = {**rec, "steps": int(steps)}
        try:
            snapshot(q)
        finally:
            del q.meta["jammed_gas_partial"]

    jam(p, rec["pressure"], inertia=rec["gas_inertia"], cundall=opts.gas_cundall, max_steps=opts.max_steps,
        gas_zeta=rec["gas_zeta"], final=False, snapshot=_snap if snapshot is not None else None,
        done_before=done, gas_finish=opts.gas_finish)  # fmt: skip
    p.meta["jammed_gas"] = rec
    return p


def prepare(
    series: str,
    n: int,
    pressure: float | None = None,
    *,
    seed: int = 0,
    options: PrepareOptions | None = None,
    gas: Packing | None = None,
    **fields,
) -> Packing:
    """Assemble a packing of the given series (§III; paper I).  A MAKE step: returns a new packing.

    * A: gas compressed with μ = 0 (fast: random close packing), then μ = 0.3.
    * A0: as A, frictionless throughout.
    * B: gas compressed with μ₀ = 0.02, then μ = 0.3.
    * C: an A packing vibrated (:func:`vibrate`), then μ = 0.3.
    * D: gas compressed with μ = 0.3.
    * Z: gas compressed with μ = ∞ (no sliding).

    ``pressure`` defaults to the series' preparation pressure (10 kPa; 1 kPa for
    D and Z).  ``options`` (:class:`PrepareOptions`; keyword ``fields`` of it override it, e.g.
    ``prepare("A", 1000, diameter=2e-3)``) set the grains and the recipe.  The gas is compressed with
    the paper's dynamics (viscous normal damping only, ``gas_cundall = 0``: local damping would slow the
    rearrangements); the final equilibration uses Cundall damping ``cundall``.  Frictionless assemblies
    that are followed by friction (A, B, C) stop once the network is formed (criteria within a factor
    100) and reach full equilibrium with μ = 0.3.  Every stage is logged in ``meta["stages"]``, the
    recipe in ``meta["prepare"]``, the grain-size distribution in ``meta["psd"]`` (``options.psd``,
    e.g. ``prepare("A", 1000, psd="bi:ratio=2,fraction=0.5")``).

    ``gas``: the series' jammed gas from :func:`jammed_gas` (same n, pressure, seed and options; refused
    otherwise), which skips stage 1: A, A0 and C of one seed share it.  It is not changed.
    """
    opts = _options(options, fields)
    gas_rec = _gas_recipe(series, n, pressure, seed, opts)  # checks series, n and pressure
    rec = SERIES[series]
    n, pressure = gas_rec["n"], gas_rec["pressure"]
    gas_inertia, gas_zeta, gas_v = gas_rec["gas_inertia"], gas_rec["gas_zeta"], gas_rec["gas_velocity"]
    t0 = time.perf_counter()
    mu0 = gas_rec["mu0"]
    cundall, inertia, max_steps = opts.cundall, opts.inertia, opts.max_steps
    final = not _stops_after_gas(series)
    if gas is not None:
        if series not in SHARED_GAS:
            raise ParameterError(f"gas: series {series!r} does not start from a shared jammed gas "
                                 f"(only {', '.join(SHARED_GAS)})")  # fmt: skip
        if not isinstance(gas, Packing) or gas.meta.get("jammed_gas") != gas_rec:
            given = gas.meta.get("jammed_gas") if isinstance(gas, Packing) else gas
            raise ParameterError(f"gas = the jammed gas of {_recipe_line(given)}, not of this preparation "
                                 f"({_recipe_line(gas_rec)})")  # fmt: skip
        p = gas.copy()
        del p.meta["jammed_gas"]
        if final:  # A0: the frictionless finish that jam() would have run (enthalpy minimum, MD check)
            ctl = CellControl.isotropic(pressure, inertia=inertia)
            gas_stage = GasStage.isotropic(pressure, gas_inertia, opts.gas_cundall, p.law, gas_zeta)
            _minimise_and_check(p, pressure, ctl, cundall, max_steps, gas=gas_stage)
    else:
        p = compress_gas(n, pressure, seed=seed, mu=mu0, material=opts.material, diameter=opts.diameter,
                         phi0=opts.phi0, velocity=gas_velocity(gas_v, opts.material), inertia=gas_inertia,
                         cundall=opts.gas_cundall, max_steps=max_steps, gas_zeta=gas_zeta, final=final,
                         final_cundall=cundall, final_inertia=inertia, psd=opts.psd,
                         mass_floor=opts.mass_floor, gas_finish=opts.gas_finish)  # fmt: skip
    c_recipe = opts.c_recipe or CRecipe()
    if series == "C":
        set_friction(p, 0.3)
        vibrate(p, pressure, c_recipe, seed=seed, cundall=cundall, inertia=inertia, max_steps=max_steps)
    elif rec["final_mu"] != mu0:
        set_friction(p, rec["final_mu"])
        equilibrate(p, CellControl.isotropic(pressure, inertia=inertia), name="friction on", cundall=cundall,
                    max_steps=max_steps)  # fmt: skip
    if cundall > 0 and 0.0 < p.law.mu < math.inf:
        release_sliding(p, pressure, seed=seed, inertia=inertia)
    p.meta["series"] = series
    p.meta["prepare"] = {
        "series": series, "n": n, "pressure": pressure, "seed": seed, "cundall": cundall,
        "gas_inertia": gas_inertia, "gas_cundall": opts.gas_cundall, "gas_zeta": gas_zeta, "gas_velocity": gas_v,
        "phi0": opts.phi0, "seconds": time.perf_counter() - t0,
        "c_recipe": asdict(c_recipe) if series == "C" else None,
        "material": opts.material.to_dict(), "diameter": opts.diameter, "inertia": inertia, "max_steps": max_steps,
        "psd": opts.psd.to_dict(), "gas_given": gas is not None, "gas_finish": opts.gas_finish,
        "mass_floor": opts.mass_floor,
    }  # fmt: skip
    warn_if_unfinished(p, f"prepare({series!r}, n={n}, seed={seed})")
    return p


def warn_if_unfinished(p: Packing, what: str) -> bool:
    """Warn (RuntimeWarning) when the last stage of ``p.meta["stages"]`` did not meet its criteria; True if it did.

    Seen: an A0 gas on which four rounds of the minimiser and its MD checks all fail (docs/protocols.md); the
    finish now lets such a gas creep and starts again (:func:`~beadpack.protocols.stages.creep`), so a warning
    means that the retries failed too.
    """
    stages = p.meta.get("stages") or []
    if not stages or stages[-1].get("converged", True):
        return True
    last = stages[-1]
    warnings.warn(
        f"{what}: the state is not equilibrated: its last stage, {last['name']!r}, did not meet the "
        f"equilibrium criteria in {last['steps']} steps (p.meta['stages'])",
        RuntimeWarning,
        stacklevel=3,
    )
    return False


def _recipe_line(rec) -> str:
    if not isinstance(rec, dict):
        return f"{type(rec).__name__} (no jammed-gas record)"
    return ", ".join(f"{k} {rec.get(k)}" for k in ("base", "n", "pressure", "seed", "mu0", "max_steps"))
