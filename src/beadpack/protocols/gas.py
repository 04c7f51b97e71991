"""TODO docstring (protocols)."""

from __future__ import annotations

import math

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.material import DEFAULT_DIAMETER, GLASS, Material
from beadpack.core.validate import check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.state import Packing
from beadpack.protocols.stages import (
    FAST_CUNDALL,
    GAS_INERTIA,
    GAS_VELOCITY,
    LOOSE_FACTOR,
    QUASISTATIC_INERTIA,
    StageReport,
    _minimise_and_check,
    equilibrate,
)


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
) -> Packing:
    """Random non-overlapping equal spheres at solid fraction ``phi`` in a periodic box.

    Points are drawn uniformly, then overlaps are removed by repeated pairwise
    push-apart moves (vectorised over the pairs of a cell list), which is fast
    well below jamming.  Grains are numbered in :func:`spatial_order`.
    Velocities are Gaussian with r.m.s. ``velocity`` per component (default:
    √(a P₀/ρ)·0.1 with P₀ = 1 kPa, a gentle agitation).
    """
    if int(n) != n or n < 2:
        raise ParameterError(f"n = {n!r} is outside the allowed range [2, inf) (an integer)")
    n = int(n)
    check_range("phi", phi, 0.0, 0.55, low_open=True)
    check_range("diameter", diameter, 0.0, math.inf, low_open=True)
    rng = np.random.default_rng(seed)
    r = 0.5 * diameter
    vol = n * (math.pi / 6.0) * diameter**3 / phi
    asp = np.asarray(aspect, dtype=float)
    L = asp * (vol / np.prod(asp)) ** (1.0 / 3.0)
    pos = rng.random((n, 3)) * L
    radius = np.full(n, r)
    gap = 1e-3 * diameter
    for _ in range(10_000):
        pi, pj = build_pairs(pos, radius, L, gap)
        if pi.size == 0:
            break
        d = pos[pj] - pos[pi]
        d -= L * np.rint(d / L)
        dist = np.linalg.norm(d, axis=1)
        ov = diameter + gap - dist
        hit = dist < diameter
        if not hit.any():
            break
        pi, pj, d, dist, ov = pi[hit], pj[hit], d[hit], dist[hit], ov[hit]
        u = d / np.maximum(dist, 1e-12 * diameter)[:, None]
        move = 0.5 * ov[:, None] * u
        disp = np.zeros_like(pos)
        for a in range(3):
            disp[:, a] = np.bincount(pj, move[:, a], n) - np.bincount(pi, move[:, a], n)
        pos = (pos + disp) % L
    else:  # pragma: no cover - only for phi close to jamming
        raise RuntimeError(f"could not remove overlaps at phi = {phi}")
    pos = pos[spatial_order(pos, L, diameter)]
    if velocity is None:
        velocity = GAS_VELOCITY * math.sqrt(diameter * 1e3 / material.rho)
    vel = rng.normal(0.0, velocity, (n, 3))
    vel -= vel.mean(axis=0)
    p = Packing(pos=pos, radius=radius, L=L, vel=vel, material=material, law=law or ContactLaw(), seed=seed)
    p.meta["protocol"] = [{"step": "granular_gas", "phi": phi, "seed": seed}]
    return p


def compress_gas(
    n: int,
    pressure: float,
    *,
    seed: int = 0,
    mu: float = 0.3,
    phi0: float = 0.45,
    inertia: float = GAS_INERTIA,
    cundall: float = FAST_CUNDALL,
    max_steps: int = 3_000_000,
    minimize: bool | None = None,
    pre_factor: float = LOOSE_FACTOR,
    final: bool = True,
    final_cundall: float | None = None,
    gas_zeta: float | None = None,
    progress: bool = False,
    **gas_kw,
) -> tuple[Packing, StageReport]:
    """Isotropic compression of a granular gas with friction ``mu`` to ``pressure``, until equilibrium.

    Stage 1 compresses the gas under the stress ``pressure`` (Parrinello–Rahman
    cell, strain rate capped at inertia number ``inertia``) until the
    equilibrium criteria hold within a factor ``pre_factor`` (a jammed, nearly
    balanced network).  Stage 2 finishes: frictionless packings by enthalpy
    minimisation (``minimize``, default when μ = 0; :mod:`beadpack.minimize`),
    which skips the slow creep of soft near-isostatic networks, then every
    packing by damped MD until the criteria hold.  With ``final = False`` the
    run stops after stage 1 (used before friction is switched on: the contact
    network is formed, only its residual creep is left).  Stage 1 runs with
    ``cundall`` (the paper's dynamics when 0), stage 2 with ``final_cundall``.
    ``gas_zeta`` (None: the law's default) is the normal damping of stage 1 only;
    ``gas_kw`` go to :func:`granular_gas` (``velocity``, ``aspect``, ...).
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    if gas_zeta is not None:
        check_range("gas_zeta", gas_zeta, 0.0, math.inf)
    law = ContactLaw(mu=mu) if gas_zeta is None else ContactLaw(mu=mu, zeta=gas_zeta)
    p = granular_gas(n, phi0, seed=seed, law=law, **gas_kw)
    if minimize is None:
        minimize = mu == 0.0
    if minimize and mu != 0.0:
        raise ParameterError(f"minimize = True needs mu = 0, not {mu}: friction has no energy function")
    crit = EquilibriumCriteria()
    loose = crit.scaled(pre_factor)
    rep0 = equilibrate(
        p, CellControl.isotropic(pressure, inertia=inertia), name=f"compress gas mu={mu}", cundall=cundall,
        max_steps=max_steps, criteria=loose, progress=progress,
    )  # fmt: skip
    if gas_zeta is not None:
        p.law = ContactLaw(mu=mu)  # the equilibrium states use the model's own damping
    if not final:
        return p, rep0
    ctl = CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA)
    cund = cundall if final_cundall is None else final_cundall
    if minimize:
        return p, rep0.then(_minimise_and_check(p, pressure, ctl, cund, max_steps, progress))
    # The gas compacts under the paper's dynamics; the final damping only settles the jammed network.
    # Local damping from the start slows compaction about threefold (D, n = 1000, 1 kPa: 708 000 steps
    # to equilibrium with it throughout, 242 000 steps to the same Φ without it).
    rep = equilibrate(p, ctl, name=f"equilibrate mu={mu}", cundall=cund, max_steps=max_steps, progress=progress)
    return p, rep0.then(rep)
