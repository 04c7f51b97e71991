"""Assembly protocols of the paper's series (A, A0, B, C, D, Z; §III, paper I).

The granular gas is the common starting point: :func:`granular_gas`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from .cell import CellControl
from .contact import ContactLaw
from .dynamics import Simulation
from .equilibrium import EquilibriumCriteria
from .errors import ParameterError, check_range
from .material import DEFAULT_DIAMETER, GLASS, Material
from .minimize import minimize_enthalpy
from .neighbours import build_pairs
from .state import Packing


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


# ---------------------------------------------------------------------------
# assembly
# ---------------------------------------------------------------------------

#: gas-compression inertia number (fast enough to avoid crystallisation, paper I)
GAS_INERTIA = 1e-2
#: r.m.s. velocity per component of the gas, in units of √(a P₀/ρ) with P₀ = 1 kPa
GAS_VELOCITY = 0.1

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


# ---------------------------------------------------------------------------
# quasistatic pressure paths
# ---------------------------------------------------------------------------


def half_decade_levels(p_min: float = 1e3, p_max: float = 100e6, *, down_to: float | None = None) -> list[float]:
    """Half-decade pressure levels p_min … p_max, and back down to ``down_to`` (paper II)."""
    check_range("p_min", p_min, 0.0, math.inf, low_open=True)
    check_range("p_max", p_max, p_min, math.inf)
    k0 = round(2 * math.log10(p_min))
    k1 = round(2 * math.log10(p_max))
    up = [10 ** (k / 2) for k in range(k0, k1 + 1)]
    up = [round(x, 6 - int(math.floor(math.log10(x)))) for x in up]
    if down_to is None:
        return up
    check_range("down_to", down_to, 0.0, p_max, low_open=True)
    down = [x for x in reversed(up[:-1]) if x >= down_to * (1 - 1e-9)]
    return up + down


def compress_to(
    p: Packing,
    pressure: float,
    *,
    inertia: float = QUASISTATIC_INERTIA,
    cundall: float = FAST_CUNDALL,
    max_steps: int = 3_000_000,
    progress: bool = False,
) -> StageReport:
    """Quasistatic isotropic change of the pressure to ``pressure`` (up or down), then full equilibrium.

    Frictionless packings are taken by MD to the new pressure only within a factor 100 of the
    criteria; the enthalpy minimiser then finishes and MD checks the result.  Their soft,
    near-isostatic networks otherwise creep for millions of steps (seen: A0, n = 1000, 10 →
    31.6 kPa, not converged after 3 million steps).
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    ctl = CellControl.isotropic(pressure, inertia=inertia)
    name = f"compress to {pressure:g} Pa"
    if p.law.mu == 0.0:
        loose = EquilibriumCriteria().scaled(LOOSE_FACTOR)
        rep = equilibrate(p, ctl, name=name, cundall=cundall, max_steps=max_steps, criteria=loose, progress=progress)
        return rep.then(_minimise_and_check(p, pressure, ctl, cundall, max_steps, progress))
    rep = equilibrate(p, ctl, name=name, cundall=cundall, max_steps=max_steps, progress=progress)
    if cundall > 0 and 0.0 < p.law.mu < math.inf:
        r2 = release_sliding(p, pressure, seed=p.seed + p.step)
        rep = rep.then(r2)
    return rep


def set_friction(p: Packing, mu: float) -> None:
    """Change the friction coefficient of a packing's contact law (history kept)."""
    p.law = ContactLaw(mu=mu, zeta=p.law.zeta)


def release_sliding(p: Packing, pressure: float, *, amplitude: float = 1e-3, seed: int = 0,
                    max_steps: int = 100_000, rounds: int = 6) -> StageReport:  # fmt: skip
    """Final paper-faithful settling: contacts held exactly at the Coulomb limit are released.

    Cundall's local damping creeps monotonically into equilibrium and leaves
    contacts exactly at ‖T‖ = μN, which well-equilibrated MD states never have
    (§II C, App. A).  A gentle random agitation (r.m.s. ``amplitude``·√(P/ρ), far
    below any rearrangement) followed by relaxation with viscous damping only lets
    those contacts unload elastically; repeated up to ``rounds`` times while any
    contact is still at the limit.  A round whose viscous relaxation has not met the
    criteria after ``max_steps`` ends with a quench (velocities set to zero) and a second
    viscous relaxation.
    """
    from .analysis import rattlers, sliding_count

    rng = np.random.default_rng([seed, 0x51])
    v = amplitude * math.sqrt(pressure / p.material.rho)
    rep = None
    for k in range(rounds):
        # each round agitates half as hard: a strong kick sets new contacts sliding
        kick = rng.normal(0.0, v * 0.5**k, p.vel.shape)
        # Only the backbone is agitated, and rattlers start at rest: a rattler set spinning in its
        # cage keeps hitting its neighbours, which then never settle under viscous damping alone
        # (seen: n = 300, kinetic energy held at 1.5 times the criterion for 400 000 steps).
        ratt = rattlers(p.contacts(), p.n, frictional=p.law.mu > 0)
        kick[ratt] = 0.0
        p.vel[ratt] = 0.0
        p.omega[ratt] = 0.0
        p.vel += kick
        ctl = CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA)
        r = equilibrate(p, ctl, name="release sliding contacts", cundall=0.0, max_steps=max_steps, check_every=500,
                        min_steps=5000)  # fmt: skip
        rep = r if rep is None else rep.then(r)
        if not r.converged:
            # Viscous normal damping does not reach the tangential modes, so a last bit of kinetic
            # energy can linger (seen: 1.1e-8 P a³ against 1e-8 after 400 000 steps, with forces
            # at 1e-6 a²P).  It is quenched: velocities and spins set to zero, then the same
            # viscous relaxation.  (Local damping would remove it too, but its slow creep brings
            # contacts back to the Coulomb limit: seen, 14 of them in a D state of 300 grains.)
            p.vel[:] = 0.0
            p.omega[:] = 0.0
            p.L_dot[:] = 0.0
            r = equilibrate(p, ctl, name="quench", cundall=0.0, max_steps=max_steps, check_every=500)
            rep = rep.then(r)
        if sliding_count(p.contacts(), p.law.mu) == 0:
            break
    if not rep.converged:
        # the viscous relaxation stalled even after a quench (seen once: a C state decompressed to
        # 31.6 kPa, force 1.2 times the criterion after 200 000 steps); local damping settles it, and
        # the contacts its creep brings to the Coulomb limit are unloaded below
        rep = rep.then(equilibrate(p, ctl, name="settle after release", cundall=FAST_CUNDALL, max_steps=max_steps,
                                   check_every=500))  # fmt: skip
    if sliding_count(p.contacts(), p.law.mu) > 0:
        rep = rep.then(unload_sliding(p, pressure, max_steps=max_steps))
    return rep


#: relative unloading of the tangential force of contacts still at the Coulomb limit
UNLOAD_FRACTION = 1e-5


def unload_sliding(p: Packing, pressure: float, *, fraction: float = UNLOAD_FRACTION,
                   max_steps: int = 100_000, rounds: int = 4) -> StageReport:  # fmt: skip
    """Last resort of :func:`release_sliding`: unload the few contacts still at ‖T‖ = μN.

    Each such T is brought to (1 − ``fraction``) μN, an elastic tangential unloading of
    ``fraction``·μN/K_T (≈ 1e-11 a at 10 kPa).  It unbalances a grain by
    ``fraction``·μN, 20 times below the force criterion (1e-4 a²P) for forces up to
    6 times the mean, plus, for a T that the last position update left slightly above
    μN (its N fell after the cap), that excess.  The equilibrium criteria are then
    measured; if they fail, a viscous relaxation follows, and the contacts that it set
    sliding are unloaded in turn (at most ``rounds`` times).  Measured: it leaves 0
    contacts at the limit where six rounds of agitation left 2–18 (n = 4000 B, C and D
    states, and the last level of an A cycle), with no relaxation needed.
    """
    from .analysis import SLIDING_RTOL
    from .contact import hertz_force
    from .equilibrium import equilibrium_report

    check_range("fraction", fraction, 0.0, 1e-3, low_open=True)
    t0 = time.perf_counter()
    mu = p.law.mu
    if not (0.0 < mu < math.inf) or p.pair_i.size == 0:
        return StageReport("unload sliding contacts", 0, 0.0, True, 0.0)
    check_range("rounds", rounds, 1, 100)
    ctl = CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA)
    rep = None
    for _ in range(rounds):
        i, j = p.pair_i.astype(np.int64), p.pair_j.astype(np.int64)
        h = p.radius[i] + p.radius[j] - np.linalg.norm(p.branch_vectors(i, j), axis=1)
        rstar = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])
        N = np.where(h > 0, hertz_force(np.maximum(h, 0.0), rstar, p.material.E_tilde), 0.0)
        t = np.linalg.norm(p.tangential, axis=1)
        at_limit = (h > 0) & (N > 0) & (t >= mu * N * (1.0 - SLIDING_RTOL))
        if rep is not None and not at_limit.any():
            break
        # T is brought to (1 − fraction) μN; a T left above μN by the last position update
        # (the normal force fell after the Coulomb cap was applied) is first brought back to the cone
        scale = (1.0 - fraction) * mu * N[at_limit] / t[at_limit]
        p.tangential[at_limit] *= np.minimum(scale, 1.0)[:, None]
        eq = equilibrium_report(p, ctl)
        r = StageReport(f"unload sliding contacts ({int(at_limit.sum())})", 0, time.perf_counter() - t0, eq.ok, 0.0,
                        eq.to_dict())  # fmt: skip
        _log_stage(p, r)
        rep = r if rep is None else rep.then(r)
        if eq.ok:
            break
        # a larger imbalance (a T well past μN): relax, then unload what that relaxation set sliding
        rep = rep.then(equilibrate(p, ctl, name="relax after unloading", cundall=0.0, max_steps=max_steps,
                                   check_every=500))  # fmt: skip
        t0 = time.perf_counter()
    return rep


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


# ---------------------------------------------------------------------------
# pressure cycles with resumable, per-level outputs
# ---------------------------------------------------------------------------


def run_cycle(
    state_path,
    levels: list[float],
    out_dir,
    *,
    inertia: float = QUASISTATIC_INERTIA,
    cundall: float = FAST_CUNDALL,
    progress: bool = False,
    analyse_each: bool = True,
) -> list[dict]:
    """Quasistatic path through ``levels`` (Pa) from the state in ``state_path``.

    Each level is saved as ``out_dir/level_KK_<P>.h5`` and as a row of
    ``out_dir/results.csv`` (one row per level with the analysis record, the wall
    time, steps and the inertia number reached).  A killed run, restarted with
    the same arguments, resumes after the last saved level.  A folder that holds
    the levels of another run (other source state or other levels) is refused.
    """
    import json
    from pathlib import Path

    import pandas as pd

    from .analysis import analyse
    from .errors import StateFileError
    from .io import atomic_write_json, atomic_write_text, load_packing, save_packing

    if not levels:
        raise ParameterError("levels = [] must hold at least one pressure")
    for k, lv in enumerate(levels):
        check_range(f"levels[{k}]", lv, 0.0, math.inf, low_open=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec = {"source": str(Path(state_path).resolve()), "levels": [float(x) for x in levels], "inertia": inertia,
            "cundall": cundall}  # fmt: skip
    spec_file = out / "cycle.json"
    if spec_file.exists():
        old = json.loads(spec_file.read_text())
        if old != spec:
            raise StateFileError(
                f"{out} holds the levels of another run ({old['source']}, {len(old['levels'])} levels); "
                "choose another output folder"
            )
    else:
        atomic_write_json(spec_file, spec)
    rows: list[dict] = []
    done_file = out / "results.csv"
    if done_file.exists():
        rows = pd.read_csv(done_file).to_dict("records")
    p = None
    if rows:
        last = rows[-1]
        p = load_packing(out / last["state"])
        if progress:
            print(f"resuming after level {len(rows)} ({last['target_pressure']:g} Pa)", flush=True)
    else:
        p = load_packing(state_path)
    for k in range(len(rows), len(levels)):
        lv = levels[k]
        rep = compress_to(p, lv, inertia=inertia, cundall=cundall, progress=progress)
        name = f"level_{k:02d}_{lv:.6g}Pa.h5"
        save_packing(p, out / name, extra={"cycle": spec, "level": k})
        row = {"level": k, "target_pressure": lv, "state": name, "steps": rep.steps, "seconds": rep.seconds,
               "converged": rep.converged, "inertia_max": rep.inertia_max}  # fmt: skip
        if analyse_each:
            rec = analyse(p)
            row.update({kk: v for kk, v in rec.items() if isinstance(v, (int, float, str)) or v is None})
        rows.append(row)
        atomic_write_text(done_file, pd.DataFrame(rows).to_csv(index=False))
        if progress:
            print(f"level {k}: {lv:g} Pa, {rep.steps} steps, {rep.seconds:.1f} s, converged {rep.converged}",
                  flush=True)  # fmt: skip
    return rows
