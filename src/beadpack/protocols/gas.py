"""The granular gas and its isotropic compression: the common start of every series (§III, paper I).

:func:`granular_gas` makes a gas; :func:`jam` compresses one in place until it jams and equilibrates;
:func:`compress_gas` makes a jammed packing (the two in turn).
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.material import DEFAULT_DIAMETER, GLASS, Material
from beadpack.core.psd import PSD, as_psd
from beadpack.core.validate import check_choice, check_grain_count, check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.geometry import minimum_image, pair_sums
from beadpack.engine.minimize import minimize_enthalpy
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.state import Packing
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    GAS_INERTIA,
    GAS_VELOCITY,
    GAS_VELOCITY_PRESSURE,
    LOOSE_FACTOR,
    QUASISTATIC_INERTIA,
    GasStage,
    StageReport,
    _log_stage,
    _minimise_and_check,
    compress_until_jammed,
    equilibrate,
)

logger = logging.getLogger(__name__)


def gas_velocity(velocity: float, material: Material = GLASS) -> float:
    """The r.m.s. gas velocity (m/s) of ``velocity`` in units of √(P_v/ρ), P_v = 1 Pa (docs/protocols.md).

    The unit does not depend on the grain diameter, so that a recipe is scale invariant: grains of any
    size under the same pressure make the same packing, in units of the diameter.
    """
    check_range("velocity", velocity, 0.0, math.inf)
    return velocity * math.sqrt(GAS_VELOCITY_PRESSURE / material.rho)


def spatial_order(pos: np.ndarray, L: np.ndarray, width: float) -> np.ndarray:
    """Permutation that numbers grains cell by cell (cells of side ≈ ``width``).

    Grains that touch then have nearby numbers, so the pair loop reads
    neighbouring grains from the same cache lines (about 6 % faster per step
    at n = 4000, benchmarks/bench_engine.py).  A jammed packing keeps the
    order of the gas it came from, since grains move by less than a diameter.
    """
    nc = np.maximum(np.floor(np.asarray(L) / width).astype(np.int64), 1)
    c = np.floor(pos / L * nc).astype(np.int64) % nc
    return np.argsort((c[:, 0] * nc[1] + c[:, 1]) * nc[2] + c[:, 2], kind="stable")


#: how the gas stage of a frictionless gas ends (:func:`jam`)
GAS_FINISHES = ("md", "minimise")

#: solid fractions a compressed gas reaches: at least that of random close packing of equal spheres
#: (polydisperse random packings are denser), at most that of FCC (a safe bound up to a size ratio of 10)
PHI_JAMMED = (0.64, 0.74)


def _check_cell_fits(n: int, psd: PSD, radius: np.ndarray, L: np.ndarray, phi: float) -> None:
    """The cell of a polydisperse gas must stay wider than twice the largest pair cutoff (d_max + the default
    skin 0.1 ⟨d⟩) once compressed, or the minimum image, and so the neighbour list, fails mid-run.

    Refused before any work if it fails at the loosest jammed Φ (:data:`PHI_JAMMED`); a warning if it may
    fail at the densest.  The message gives the n that is safe at the densest.
    """
    need = 2.0 * (2.0 * float(radius.max()) + 0.2 * float(radius.mean()))
    L_loose, L_dense = (float(np.min(L)) * (phi / p) ** (1.0 / 3.0) for p in PHI_JAMMED)
    if L_dense > need:
        return
    n_safe = math.ceil(n * (need / L_dense) ** 3)
    who = f"n = {n} grains of psd {psd.kind} (d_max/<d> = {radius.max() / radius.mean():.3g})"
    if L_loose <= need:
        raise ParameterError(f"{who} are too few: the compressed cell would be narrower than twice the largest "
                             f"grain plus skin; use n >= {n_safe}")  # fmt: skip
    logger.warning("%s: the cell would be narrower than twice the largest grain plus skin if the packing jammed "
                   "above Phi = %.3g; n >= %d is safe", who, phi * (float(np.min(L)) / need) ** 3, n_safe)  # fmt: skip


def granular_gas(
    n: int,
    phi: float = 0.45,
    *,
    seed: int = 0,
    diameter: float = DEFAULT_DIAMETER,
    material: Material = GLASS,
    law: ContactLaw | None = None,
    velocity: float | None = None,
    aspect: tuple[float, float, float] = (1.0, 1.0, 1.0),
    psd: PSD | str | None = None,
    mass_floor: float = 0.0,
) -> Packing:
    """Random non-overlapping spheres at solid fraction ``phi`` in a periodic box.

    The diameters are drawn from ``psd`` (:mod:`beadpack.core.psd`; default monodisperse, every grain of
    ``diameter``; a relative PSD has number-mean diameter ``diameter``), before the positions, from the same
    generator (the monodisperse PSD draws nothing, so its gas is the equal-sphere gas bit for bit).
    Points are drawn uniformly, then overlaps are removed by repeated pairwise
    push-apart moves (vectorised over the pairs of a cell list), which is fast
    well below jamming.  Grains are numbered in :func:`spatial_order`.
    Velocities are Gaussian with r.m.s. ``velocity`` (m/s) per component (default:
    :func:`gas_velocity` of :data:`GAS_VELOCITY`, 0.1 √(P_v/ρ) = 2 mm/s for glass, a gentle agitation).
    The PSD is recorded in ``meta["psd"]`` (:meth:`~beadpack.core.psd.PSD.to_dict`).
    ``mass_floor`` ∈ [0, 1] sets the packing's density scaling (:attr:`Packing.dynamic_mass`; 0: true masses).
    """
    n = check_grain_count("n", n)
    check_range("mass_floor", mass_floor, 0.0, 1.0)
    check_range("phi", phi, 0.0, 0.55, low_open=True)
    check_range("diameter", diameter, 0.0, math.inf, low_open=True)
    if not isinstance(material, Material):
        raise ParameterError(f"material = {material!r} must be a beadpack Material")
    psd = as_psd(psd)
    rng = np.random.default_rng(seed)
    if psd.is_mono:
        radius = np.full(n, 0.5 * diameter)
        vol = n * (math.pi / 6.0) * diameter**3 / phi
        width = diameter
    else:
        radius = 0.5 * psd.sample(n, rng, diameter)
        vol = (math.pi / 6.0) * float(np.sum((2.0 * radius) ** 3)) / phi
        width = 2.0 * float(radius.mean())
    asp = np.asarray(aspect, dtype=float)
    L = asp * (vol / np.prod(asp)) ** (1.0 / 3.0)
    if not psd.is_mono:
        _check_cell_fits(n, psd, radius, L, phi)
    pos = rng.random((n, 3)) * L
    gap = 1e-3 * width
    for _ in range(10_000):
        pi, pj = build_pairs(pos, radius, L, gap)
        if pi.size == 0:
            break
        d = minimum_image(pos[pj] - pos[pi], L)
        dist = np.linalg.norm(d, axis=1)
        contact = radius[pi] + radius[pj]  # = diameter exactly for equal spheres (0.5 d + 0.5 d)
        ov = contact + gap - dist
        hit = dist < contact
        if not hit.any():
            break
        pi, pj, d, dist, ov = pi[hit], pj[hit], d[hit], dist[hit], ov[hit]
        u = d / np.maximum(dist, 1e-12 * width)[:, None]
        disp = pair_sums(pi, pj, 0.5 * ov[:, None] * u, n)
        pos = (pos + disp) % L
    else:  # pragma: no cover - only for phi close to jamming
        raise RuntimeError(f"could not remove overlaps at phi = {phi}")
    order = spatial_order(pos, L, width)
    pos, radius = pos[order], radius[order]
    velocity = gas_velocity(GAS_VELOCITY, material) if velocity is None else check_range("velocity", velocity, 0.0)
    vel = rng.normal(0.0, velocity, (n, 3))
    vel -= vel.mean(axis=0)
    p = Packing(pos=pos, radius=radius, L=L, vel=vel, material=material, law=law or ContactLaw(), seed=seed,
                mass_floor=float(mass_floor))  # fmt: skip
    p.meta["protocol"] = [{"step": "granular_gas", "phi": phi, "seed": seed}]
    p.meta["psd"] = psd.to_dict()
    return p


def jam(
    p: Packing,
    pressure: float,
    *,
    inertia: float = GAS_INERTIA,
    cundall: float = FAST_CUNDALL,
    max_steps: int = 3_000_000,
    minimize: bool | None = None,
    pre_factor: float = LOOSE_FACTOR,
    final: bool = True,
    final_cundall: float | None = None,
    final_inertia: float = QUASISTATIC_INERTIA,
    gas_zeta: float | None = None,
    snapshot=None,
    done_before: int = 0,
    gas_finish: str = "md",
) -> StageReport:
    """Compress the granular gas ``p`` (in place) isotropically to ``pressure``, until equilibrium.

    Stage 1 compresses the gas under the stress ``pressure`` (Parrinello–Rahman
    cell, strain rate capped at inertia number ``inertia``) until the
    equilibrium criteria hold within a factor ``pre_factor`` (a jammed, nearly
    balanced network).  Stage 2 finishes at inertia number ``final_inertia``: frictionless packings by
    enthalpy minimisation (``minimize``, default when μ = 0; :mod:`beadpack.engine.minimize`),
    which skips the slow creep of soft near-isostatic networks, then every
    packing by damped MD until the criteria hold.  With ``final = False`` the
    run stops after stage 1 (used before friction is switched on: the contact
    network is formed, only its residual creep is left).  Stage 1 runs with
    ``cundall`` (the paper's dynamics when 0), stage 2 with ``final_cundall`` (None: ``cundall``).
    ``gas_zeta`` (None: the law's) is the normal damping of stage 1 only.  ``max_steps`` is the
    budget of each stage.  Returns the report of the stages together.

    ``snapshot(p, steps)`` is called during stage 1 with states to continue it from
    (:func:`~beadpack.protocols.stages.equilibrate`); ``done_before`` > 0 continues stage 1 from such a
    state ``p`` (its law already the gas's: ``gas_zeta`` is then not applied again).

    ``gas_finish = "minimise"`` (frictionless gases only) ends stage 1 once the gas is jammed
    (:func:`~beadpack.protocols.stages.compress_until_jammed`) and lets the enthalpy minimiser take it to
    equilibrium, also when ``final = False``: past jamming the network only creeps under MD (A, n = 1000:
    446 500 → 266 500 steps, seed 1; the validation is in docs/protocols.md).  The default, ``"md"``, is the
    recipe of the paper's campaigns.
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    check_range("final_inertia", final_inertia, 0.0, math.inf, low_open=True)
    check_range("cundall", cundall, 0.0, 1.0, high_open=True)
    if final_cundall is not None:
        check_range("final_cundall", final_cundall, 0.0, 1.0, high_open=True)
    check_range("pre_factor", pre_factor, 1.0, math.inf)
    max_steps = check_int("max_steps", max_steps, 1)
    check_choice("gas_finish", gas_finish, GAS_FINISHES)
    mu = p.law.mu
    if gas_finish == "minimise" and mu != 0.0:
        raise ParameterError(f"gas_finish = 'minimise' needs a frictionless gas (mu = 0), not mu = {mu}")
    if minimize is None:
        minimize = mu == 0.0
    if minimize and mu != 0.0:
        raise ParameterError(f"minimize = True needs mu = 0, not {mu}: friction has no energy function")
    law = p.law if not done_before else ContactLaw(mu=mu)  # a continued gas carries the gas's law
    if gas_zeta is not None:
        check_range("gas_zeta", gas_zeta, 0.0, math.inf)
    # how stage 1 runs: its control and law here, and for a failed finish to continue it
    gas_stage = GasStage.isotropic(pressure, inertia, cundall, p.law, gas_zeta)
    p.law = gas_stage.law
    loose = EquilibriumCriteria().scaled(pre_factor)
    gas_ctl = gas_stage.control
    if gas_finish == "minimise":
        rep0 = compress_until_jammed(p, gas_ctl, name=f"compress gas mu={mu}", cundall=cundall, max_steps=max_steps,
                                     snapshot=snapshot, done_before=done_before)  # fmt: skip
    else:
        rep0 = equilibrate(p, gas_ctl, name=f"compress gas mu={mu}", cundall=cundall, max_steps=max_steps,
                           criteria=loose, snapshot=snapshot, done_before=done_before)  # fmt: skip
    p.law = law  # the equilibrium states use the model's own damping
    if gas_finish == "minimise" and not final:  # the network is formed: its enthalpy minimum, friction follows
        t1 = time.perf_counter()
        info = minimize_enthalpy(p, pressure)
        rep_m = StageReport("enthalpy minimisation", info.evaluations, time.perf_counter() - t1, info.success, 0.0,
                            info.to_dict())  # fmt: skip
        _log_stage(p, rep_m)
        return rep0.then(rep_m)
    if not final:
        return rep0
    ctl = CellControl.isotropic(pressure, inertia=final_inertia)
    cund = cundall if final_cundall is None else final_cundall
    if minimize:
        return rep0.then(_minimise_and_check(p, pressure, ctl, cund, max_steps, gas=gas_stage))
    # The gas compacts under the paper's dynamics; the final damping only settles the jammed network.
    # Local damping from the start slows compaction about threefold (D, n = 1000, 1 kPa: 708 000 steps
    # to equilibrium with it throughout, 242 000 steps to the same Φ without it).
    return rep0.then(equilibrate(p, ctl, name=f"equilibrate mu={mu}", cundall=cund, max_steps=max_steps))


def compress_gas(
    n: int,
    pressure: float,
    *,
    seed: int = 0,
    mu: float = 0.3,
    material: Material = GLASS,
    diameter: float = DEFAULT_DIAMETER,
    phi0: float = 0.45,
    velocity: float | None = None,
    aspect: tuple[float, float, float] = (1.0, 1.0, 1.0),
    psd: PSD | str | None = None,
    mass_floor: float = 0.0,
    **jam_kw,
) -> Packing:
    """A jammed packing in equilibrium under ``pressure``: a :func:`granular_gas` of ``n`` grains
    (``seed``, friction ``mu``, ``material``, ``diameter``, solid fraction ``phi0``, r.m.s. ``velocity``
    in m/s, cell ``aspect``, size distribution ``psd``, density scaling ``mass_floor``) compressed by
    :func:`jam` (``jam_kw``: ``inertia``, ``cundall``,
    ``max_steps``, ``minimize``, ``pre_factor``, ``final``, ``final_cundall``, ``final_inertia``,
    ``gas_zeta``).

    A MAKE step: returns a new packing.  The report of each stage is in ``p.meta["stages"]``; call
    :func:`granular_gas` and :func:`jam` in turn for the report of the whole compression.
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    p = granular_gas(n, phi0, seed=seed, diameter=diameter, material=material, law=ContactLaw(mu=mu),
                     velocity=velocity, aspect=aspect, psd=psd, mass_floor=mass_floor)  # fmt: skip
    jam(p, pressure, **jam_kw)
    return p
