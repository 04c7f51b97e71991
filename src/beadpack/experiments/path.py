"""Anisotropic states along stress paths, with their full stiffness tensor: ``beadpack path STATE -o DIR``.

From an isotropic equilibrated state (pressure P₀) the mixed-control cell
(:class:`~beadpack.engine.cell.CellControl`) is driven along one of three paths:

* ``triaxial``: ε̇₁ imposed, σ₂ = σ₃ = P₀ (constant-σ₃ compression, to large strain through the
  peak towards the critical state);
* ``k0``: ε̇₁ imposed, ε₂ = ε₃ = 0 (oedometric);
* ``proportional``: all axes stress controlled along the straight line σ = P₀ (1 + λ r) of stress
  space, the increments Δσ₁ : Δσ₂ : Δσ₃ = r₁ : r₂ : r₃ fixed (``ratios``; (1, 0, 0) is the
  stress-controlled constant-σ₃ path, (2, −1, −1) the constant-p one).

At each stop (a stress ratio q/p or an axial strain ε₁) the loading stops and the state relaxes
to equilibrium with every axis stress controlled at the stop's stress; the state is saved (atomically),
and its record holds the :func:`~beadpack.structure.microstructure.analyse` record, the 6×6
stiffness of :func:`~beadpack.elastic.moduli.moduli`, its transversely isotropic fit about axis 1
(:func:`~beadpack.elastic.anisotropy.ti_fit`: C11, C33, C44, C66, C13, G_hh/G_hv) and the fabric.
Rerunning the same command resumes after the last finished stop (as :func:`~beadpack.protocols.cycle.run_cycle`).

Definitions (docs/paths.md): q = σ₁ − (σ₂ + σ₃)/2, p = (σ₁ + σ₂ + σ₃)/3 (eq. 1 stresses, compression
positive), ε_α = (L_α⁰ − L_α)/L_α⁰ relative to the input state (shrinking positive, §II B), and the
volumetric strain ε_v = 1 − V/V⁰ (= ε₁ + ε₂ + ε₃ to first order).  The inertia number is bounded by
``inertia`` on the way and by ``stop_inertia`` over the last ``approach`` of each leg and during the
relaxation; both maxima are recorded per stop.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from beadpack.core.errors import BeadpackError, ParameterError
from beadpack.core.validate import check_choice, check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.dynamics import Simulation
from beadpack.engine.state import Packing
from beadpack.protocols.stages import FAST_CUNDALL

log = logging.getLogger(__name__)

KINDS = ("triaxial", "k0", "proportional")
STOP_KINDS = ("q/p", "strain")
#: the largest axial strain a path may reach (20 %: past the peak, near the critical state)
MAX_STRAIN = 0.2
#: q/p of axisymmetric compression with a lateral stress → 0 (σ₃ = p (1 − q/(3p)) > 0): the Mohr–Coulomb
#: limit sin φ → 1, which no state with σ₃ > 0 reaches
Q_OVER_P_LIMIT = 3.0
#: |q/p| below which a q/p stop counts as reached at once (the equilibrium criteria allow ≈ 2e-4 on q/p)
Q_OVER_P_TOL = 5e-4
#: stress lag (relative to p) at which the proportional path's target stops advancing; also the stress error
#: beyond which a relaxation that did not converge means the stop cannot be held
LAG_TOL = 0.02
#: axial strain that a relaxation may add before the state counts as flowing (the stop cannot be held)
FLOW_STRAIN = 5e-3
#: rounds of approach and hold of a q/p stop (:func:`_stop`)
HOLD_ROUNDS = 5
#: relative distance below a q/p stop at which a held state is close enough for the final relaxation
HOLD_TOL = 5e-3
#: the files of a path folder besides the stop states
SPEC_NAME = "path.json"
RESULTS_NAME = "path.csv"


class PathNotReached(BeadpackError):
    """A stop the path did not reach: the state failed (peak, or the path's asymptote) before it."""


# ---------------------------------------------------------------------------
# options, stops
# ---------------------------------------------------------------------------


def parse_stops(text: str, name: str = "stops") -> tuple[float, ...]:
    """Comma-separated numbers, each optionally with a trailing ``%`` (``"0.2,0.4"``, ``"1%,5%,20%"``)."""
    items = [s.strip() for s in str(text).split(",")]
    if not items or any(s == "" for s in items):
        raise ParameterError(f"{name} = '{text}' must be comma-separated numbers, e.g. 0.2,0.4,0.6 or 1%,5%")
    out = []
    for k, s in enumerate(items):
        pct = s.endswith("%")
        v = check_range(f"{name}[{k}]", s[:-1].strip() if pct else s)
        out.append(v / 100.0 if pct else v)
    return tuple(out)


def reachable_q_over_p(kind: str, ratios: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> float:
    """Supremum of q/p on the path while every principal stress stays > 0 (exclusive bound).

    triaxial, k0: :data:`Q_OVER_P_LIMIT` (σ₃ > 0).  proportional: along σ = P₀(1 + λr), λ ≥ 0,
    q/p = λq_r/(1 + λp_r) (q_r = r₁ − (r₂+r₃)/2, p_r = mean r) grows monotonically with λ up to
    the λ at which the smallest σ reaches 0 (or to q_r/p_r if none ever does).
    """
    if kind != "proportional":
        return Q_OVER_P_LIMIT
    r = np.asarray(ratios, float)
    qr = r[0] - 0.5 * (r[1] + r[2])
    pr = float(r.mean())
    if qr <= 0:
        return 0.0
    neg = r[r < 0]
    if neg.size == 0:
        return float(qr / pr)
    lam = float(1.0 / (-neg.min()))
    return float(lam * qr / (1.0 + lam * pr))


@dataclass(frozen=True)
class PathOptions:
    """How a path is driven; validated on construction (one-line :class:`ParameterError`).

    ``kind``: ``triaxial``, ``k0`` or ``proportional``; ``ratios``: Δσ₁ : Δσ₂ : Δσ₃ of the
    proportional path; ``stops``: increasing q/p values (``stop_kind="q/p"``, each in
    [0, :func:`reachable_q_over_p`)) or axial strains (``"strain"``, in [0, ``max_strain``]);
    ``max_strain`` ≤ 0.2: the path gives up on a stop it has not reached by then.
    ``inertia``: bound of the inertia number on the way; ``stop_inertia``: over the last
    ``approach`` (fraction) of each leg, measured in the stop variable (for strain stops at most the
    last ``approach_strain`` of axial strain), and while relaxing;
    ``ramp_time`` (τ_i): time constant of a rate increase (decreases are immediate);
    ``cell_inertia``: the inertia number that sets the mass of the stress-controlled axes on the way
    (a light cell, as in the triaxial test); ``loading_cundall``: local damping on the way (0 =
    the paper's dynamics); ``relax_cundall``: at the stops; ``relax_max_steps``: the step budget
    of one relaxation; ``sample_time`` (τ_i): sampling period of the loading.
    """

    kind: str = "triaxial"
    stops: tuple[float, ...] = (0.2, 0.4, 0.6)
    stop_kind: str = "q/p"
    ratios: tuple[float, float, float] = (1.0, 0.0, 0.0)
    max_strain: float = MAX_STRAIN
    inertia: float = 1e-3
    stop_inertia: float = 1e-4
    approach: float = 0.1
    approach_strain: float = 1e-3
    ramp_time: float = 1.0
    cell_inertia: float = 1.0
    loading_cundall: float = 0.0
    relax_cundall: float = FAST_CUNDALL
    relax_max_steps: int = 600_000
    sample_time: float = 0.02

    def __post_init__(self) -> None:
        check_choice("path", self.kind, KINDS)
        check_choice("stop_kind", self.stop_kind, STOP_KINDS)
        try:
            ratios = tuple(float(check_range(f"ratios[{k}]", x)) for k, x in enumerate(self.ratios))
        except TypeError:
            raise ParameterError(f"ratios = {self.ratios!r} must be three numbers") from None
        if len(ratios) != 3 or not any(ratios):
            raise ParameterError(f"ratios = {self.ratios!r} must be three numbers, not all zero")
        object.__setattr__(self, "ratios", ratios)
        check_range("max_strain", self.max_strain, 0.0, MAX_STRAIN, low_open=True)
        check_range("inertia", self.inertia, 0.0, 0.1, low_open=True)
        check_range("stop_inertia", self.stop_inertia, 0.0, self.inertia, low_open=True)
        check_range("approach", self.approach, 0.0, 1.0)
        check_range("approach_strain", self.approach_strain, 0.0, MAX_STRAIN)
        check_range("ramp_time", self.ramp_time, 0.0, math.inf)
        check_range("cell_inertia", self.cell_inertia, 0.0, math.inf, low_open=True)
        check_range("loading_cundall", self.loading_cundall, 0.0, 1.0, high_open=True)
        check_range("relax_cundall", self.relax_cundall, 0.0, 1.0, high_open=True)
        object.__setattr__(self, "relax_max_steps", check_int("relax_max_steps", self.relax_max_steps, 1))
        check_range("sample_time", self.sample_time, 0.0, 1.0, low_open=True)
        object.__setattr__(self, "stops", self._checked_stops())

    def _checked_stops(self) -> tuple[float, ...]:
        try:
            stops = tuple(self.stops)
        except TypeError:
            raise ParameterError(f"stops = {self.stops!r} must be a list of numbers") from None
        if not stops:
            raise ParameterError("stops = () must hold at least one stop")
        if self.stop_kind == "q/p":
            top = reachable_q_over_p(self.kind, self.ratios)
            if top <= 0:
                raise ParameterError(
                    f"ratios = {self.ratios}: q = Δσ₁ − (Δσ₂ + Δσ₃)/2 must grow along the path for q/p stops"
                )
            why = "σ₃ > 0" if self.kind != "proportional" else "every σ > 0 on this proportional path"
            out = []
            for k, s in enumerate(stops):
                v = check_range(f"stops[{k}]", s)
                if not 0.0 <= v < top:
                    raise ParameterError(
                        f"stops[{k}] = {v:g} is outside the reachable range [0, {top:.4g}) of q/p ({why})"
                    )
                out.append(v)
        else:
            out = [check_range(f"stops[{k}]", s, 0.0, self.max_strain) for k, s in enumerate(stops)]
        for k in range(1, len(out)):
            if not out[k] > out[k - 1]:
                raise ParameterError(
                    f"stops[{k}] = {out[k]:g} must exceed stops[{k - 1}] = {out[k - 1]:g} (stops increase along a path)"
                )
        return tuple(out)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["stops"] = list(self.stops)
        d["ratios"] = list(self.ratios)
        return d


# ---------------------------------------------------------------------------
# records
# ---------------------------------------------------------------------------


@dataclass
class PathStop:
    """One finished stop: the relaxed state, its costs and its stiffness (``to_row``: the CSV scalars)."""

    index: int
    target: float
    stop_kind: str
    state: str
    target_stress: list
    stress: list
    p: float
    q: float
    q_over_p: float
    eps1: float
    eps2: float
    eps3: float
    eps_v: float
    phi: float
    z: float
    converged: bool
    steps_loading: int
    steps_relax: int
    seconds_loading: float
    seconds_relax: float
    seconds_analysis: float  # analyse + moduli + TI fit
    inertia_max_way: float
    inertia_max_near: float
    C11: float = math.nan
    C33: float = math.nan
    C44: float = math.nan
    C66: float = math.nan
    C13: float = math.nan
    G_hh: float = math.nan
    G_hv: float = math.nan
    G_hh_over_G_hv: float = math.nan
    ti_residual: float = math.nan
    B: float = math.nan
    G: float = math.nan
    fabric_axial: float = math.nan
    fabric_anisotropy: float = math.nan
    C: list = field(default_factory=list)
    fabric: list = field(default_factory=list)
    equilibrium: dict = field(default_factory=dict)
    seconds_moduli: float = math.nan
    moduli_error: str | None = None

    def to_dict(self) -> dict:
        return asdict(self)

    def to_row(self) -> dict:
        return {k: v for k, v in asdict(self).items() if isinstance(v, (int, float, str, bool)) or v is None}


# ---------------------------------------------------------------------------
# the path geometry
# ---------------------------------------------------------------------------


def _q_p(s: np.ndarray) -> tuple[float, float]:
    return float(s[0] - 0.5 * (s[1] + s[2])), float(s.mean())


class _Path:
    """The loading of one path from an input state: controls, progress, stop stresses."""

    def __init__(self, opts: PathOptions, source: Packing) -> None:
        self.o = opts
        self.P0 = float(np.trace(source.stress()) / 3.0)
        if not self.P0 > 0:
            raise ParameterError(f"the state carries no pressure (P = {self.P0:g} Pa); a path needs P > 0")
        self.L0 = source.L.copy()
        self.V0 = float(np.prod(self.L0))
        self.m = float(source.mass.mean())
        self.a = float(source.diameter)
        self.r = np.asarray(opts.ratios, float)
        self.lam_rate = None  # dλ/dt per unit inertia number (proportional path)
        if opts.kind == "proportional":
            self.lam_rate = self._lambda_rate(source)

    def tau_i(self, pressure: float) -> float:
        return math.sqrt(self.m / (self.a * pressure))

    def _lambda_rate(self, source: Packing) -> float:
        """dλ/dt that strains the input state at I = 1, from its compliance (the cell cap bounds the rest)."""
        from beadpack.elastic.moduli import moduli

        try:
            S3 = np.linalg.inv(np.asarray(moduli(source).C)[:3, :3])
            de = float(np.abs(S3 @ (self.P0 * self.r)).max())
        except (BeadpackError, np.linalg.LinAlgError):
            # no stiffness matrix: the Hertz scale of the moduli, B ~ Ẽ^(2/3) P^(1/3) (eq. 23 up to a factor)
            de = float(np.abs(self.r).max()) * (self.P0 / source.material.E_tilde) ** (2.0 / 3.0)
        return 1.0 / (self.tau_i(self.P0) * de)

    def strain(self, p: Packing) -> np.ndarray:
        return (self.L0 - p.L) / self.L0

    def eps_v(self, p: Packing) -> float:
        return 1.0 - float(np.prod(p.L)) / self.V0

    def lam_of(self, eta: float) -> float:
        """λ of the proportional path at q/p = η."""
        qr, pr = self.r[0] - 0.5 * (self.r[1] + self.r[2]), float(self.r.mean())
        return float(eta / (qr - eta * pr))

    def path_stress(self, lam: float) -> np.ndarray:
        return self.P0 * (1.0 + lam * self.r)

    def stop_stress(self, target: float, measured: np.ndarray, lam: float) -> np.ndarray:
        """The stress at which the stop relaxes: on the path, at the stop's q/p where that defines it."""
        o = self.o
        if o.kind == "proportional":
            return self.path_stress(self.lam_of(target) if o.stop_kind == "q/p" else lam)
        if o.stop_kind == "strain":
            s = measured.copy()
            if o.kind == "triaxial":
                s[1:] = self.P0
            return s
        if o.kind == "triaxial":  # σ₃ = P₀: p = 3P₀/(3 − η)
            pm = 3.0 * self.P0 / (3.0 - target)
        else:  # k0: the measured p, axisymmetric at q = ηp
            pm = float(measured.mean())
        return np.array([pm * (1.0 + 2.0 * target / 3.0), pm * (1.0 - target / 3.0), pm * (1.0 - target / 3.0)])

    def control(self, inertia: float) -> CellControl:
        o = self.o
        if o.kind == "triaxial":
            return CellControl.triaxial(0.0, self.P0, inertia=inertia, mass_inertia=o.cell_inertia)
        if o.kind == "k0":
            return CellControl(("strain_rate",) * 3, np.zeros(3), np.zeros(3), inertia)
        return CellControl(("stress",) * 3, self.path_stress(0.0), np.zeros(3), inertia, mass_inertia=o.cell_inertia)


# ---------------------------------------------------------------------------
# the legs
# ---------------------------------------------------------------------------


@dataclass
class _Leg:
    steps: int = 0
    seconds: float = 0.0
    imax_way: float = 0.0
    imax_near: float = 0.0
    lam: float = 0.0
    stress: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rows: list = field(default_factory=list)


def _progress(path: _Path, p: Packing, s: np.ndarray) -> float:
    if path.o.stop_kind == "strain":
        return float(path.strain(p)[0])
    q, pm = _q_p(s)
    return q / pm


def _load(path: _Path, p: Packing, target: float, lam0: float, *, slow: bool = False, leg: _Leg | None = None) -> _Leg:
    """Drive ``p`` (in place) along the path until the stop variable reaches ``target`` (``slow``: all at
    ``stop_inertia``); the costs are added to ``leg`` when given."""
    o = path.o
    leg = _Leg(lam=lam0) if leg is None else leg
    t0 = time.perf_counter()
    sig = np.diag(p.stress())
    by_lam = o.kind == "proportional" and o.stop_kind == "q/p"  # the stress target's λ is the progress
    goal = path.lam_of(target) if by_lam else target
    x0 = lam0 if by_lam else _progress(path, p, sig)
    tol = 0.0 if by_lam or o.stop_kind == "strain" else Q_OVER_P_TOL
    if x0 >= goal - tol:
        leg.stress = sig
        leg.seconds += time.perf_counter() - t0
        return leg
    band = x0 if slow else x0 + (1.0 - o.approach) * (goal - x0)
    if o.stop_kind == "strain" and not by_lam:  # a long strain leg: the slow part is capped in strain
        band = max(band, goal - o.approach_strain)
    ctl = path.control(o.stop_inertia if x0 >= band else o.inertia)  # the cap from the first step on
    sim = Simulation(p, ctl, cundall=o.loading_cundall)
    recent: deque = deque(maxlen=5)
    rate = 0.0  # current I (imposed axial rate, or the λ ramp, in units of the inertia number)
    every = max(20, int(round(o.sample_time * path.tau_i(path.P0) / p.dt)))
    x = x0
    dropped = 0  # samples since the rate dropped to stop_inertia
    while True:
        near = x >= band
        dropped = dropped + 1 if near else 0
        i_goal = o.stop_inertia if near else o.inertia
        dt_run = every * p.dt
        pr = ctl.reference_pressure if ctl.reference_pressure > 0 else max(float(sig.mean()), 1e-30)
        tau = path.tau_i(pr)
        if i_goal < rate or o.ramp_time == 0:
            rate = i_goal
        else:
            rate += (i_goal - rate) * min(1.0, dt_run / (o.ramp_time * tau))
        ctl.inertia = max(i_goal, 1e-12)  # the rate cap of the stress-controlled axes
        if o.kind == "proportional":
            # the target waits for the stress: where the state softens (near its peak) the cell strains at
            # its capped rate while λ stands, instead of running ahead to a stress the state cannot carry
            lag = float(np.max(np.abs(sig - ctl.stress))) / pr
            leg.lam += rate * path.lam_rate * dt_run * math.sqrt(path.P0 / pr) * max(0.0, 1.0 - lag / LAG_TOL)
            if by_lam:
                leg.lam = min(leg.lam, goal)
            ctl.stress[:] = path.path_stress(leg.lam)
        else:
            ctl.strain_rate[0] = rate / tau
        sim.run(every)
        leg.steps += every
        sig = np.diag(p.stress())
        recent.append(sig)
        i_now = sim.inertia_number()
        # the first sample after the drop still carries the decay of the way rate (the light lateral cell)
        if near and (dropped > 1 or slow):
            leg.imax_near = max(leg.imax_near, i_now)
        else:
            leg.imax_way = max(leg.imax_way, i_now)
        e = path.strain(p)
        q, pm = _q_p(sig)
        leg.rows.append((p.time, *e, path.eps_v(p), *sig, q / pm, i_now, leg.lam))
        x = leg.lam if by_lam else _progress(path, p, sig)
        if x >= goal:
            break
        if abs(float(e[0])) > o.max_strain or (o.kind == "proportional" and np.min(path.path_stress(leg.lam)) <= 0):
            raise PathNotReached(
                f"the stop {o.stop_kind} = {target:g} was not reached before |ε₁| = {o.max_strain:g} "
                f"(q/p = {q / pm:.4g}): the state fails below it; choose a lower stop or a larger --max-strain"
            )
    leg.stress = np.mean(np.array(recent), axis=0)
    leg.seconds += time.perf_counter() - t0
    return leg


class _Escaped(Exception):
    pass


def _relax(path: _Path, p: Packing, ctl: CellControl, budget: int):
    """Relax ``p`` (in place) under ``ctl`` with ``relax_cundall``; refuse a state that flows (FLOW_STRAIN)."""
    o = path.o
    sim = Simulation(p, ctl, cundall=o.relax_cundall)

    e0 = float(path.strain(p)[0])

    def watch(s: Simulation) -> None:
        e = float(path.strain(s.p)[0])
        if abs(e - e0) > FLOW_STRAIN or abs(e) > o.max_strain + FLOW_STRAIN:
            raise _Escaped

    try:
        return sim.relax(budget, equilibrium_every=500, callback=watch)
    except _Escaped:
        q, pm = _q_p(np.diag(p.stress()))
        raise PathNotReached(
            f"the stop stress q/p = {q / pm:.4g} cannot be held: the state flows (|Δε₁| > {FLOW_STRAIN:g}) "
            "while relaxing (the stop lies above its peak); choose a lower stop"
        ) from None


def _hold(path: _Path, p: Packing) -> tuple:
    """Stop the loading: the leg's control with every strain rate zero, relaxed (at most a third of the budget)."""
    o = path.o
    ctl = path.control(o.stop_inertia)
    ctl.strain_rate[:] = 0.0
    rep = _relax(path, p, ctl, max(1, o.relax_max_steps // 3))
    return rep, np.diag(p.stress())


def _stop(path: _Path, p: Packing, target: float, lam: float) -> tuple:
    """Load to the stop, stop the loading and relax; then relax with every axis stress controlled at the stop's
    stress.  Returns (leg, report of the final relaxation, the stop's stress, steps and seconds of all relaxations).

    Strain-controlled legs are first held at their strain: the state sheds the rate's overstress there (q/p falls
    by up to 0.1 at I = 1e-3 near the peak, n = 200).  A strain stop then keeps the held stress, which is an
    equilibrium already.  A q/p stop is approached again at ``stop_inertia`` and held, until the held q/p is
    within :data:`HOLD_TOL` of the target (relative; at most :data:`HOLD_ROUNDS` rounds), so that the final
    stress-controlled relaxation has only that much creep left to do.
    """
    o = path.o
    leg = _load(path, p, target, lam)
    steps, t0 = 0, time.perf_counter()
    imax_relax = 0.0
    held = leg.stress
    if o.kind != "proportional" and leg.steps > 0:
        for _ in range(HOLD_ROUNDS):
            rep, held = _hold(path, p)
            steps += rep.steps
            imax_relax = max(imax_relax, rep.inertia_max)
            if o.stop_kind == "strain":
                break
            q, pm = _q_p(held)
            if q / pm >= target * (1.0 - HOLD_TOL) - Q_OVER_P_TOL:
                break
            _load(path, p, target, leg.lam, slow=True, leg=leg)
    sig_t = path.stop_stress(target, held, leg.lam)
    ctl = CellControl(("stress",) * 3, sig_t, np.zeros(3), o.stop_inertia)
    rep = _relax(path, p, ctl, o.relax_max_steps)
    steps += rep.steps
    imax_relax = max(imax_relax, rep.inertia_max)
    if not rep.converged:
        if rep.equilibrium is not None and rep.equilibrium.stress > LAG_TOL:
            q, pm = _q_p(sig_t)
            raise PathNotReached(
                f"the stop stress q/p = {q / pm:.4g} cannot be held: after {rep.steps} steps of relaxation the "
                f"stress is still {rep.equilibrium.stress:.3g} P away from it (the stop lies above the state's peak)"
            )
        log.warning("stop at %s not equilibrated after %d steps: %s", sig_t, rep.steps, rep.equilibrium)
    return leg, rep, sig_t, steps, time.perf_counter() - t0, imax_relax


def _measure(p: Packing, out_rec: PathStop, rec_full: dict) -> None:
    """analyse, moduli (6×6 C), the TI fit and the fabric of a relaxed state, into the records."""
    from beadpack.elastic.anisotropy import fabric_axial_anisotropy, ti_fit
    from beadpack.elastic.moduli import moduli
    from beadpack.structure.microstructure import analyse

    a = analyse(p)
    rec_full["analysis"] = a
    out_rec.phi, out_rec.z = float(a["phi"]), float(a["z"])
    F = np.asarray(a["fabric"], float)
    out_rec.fabric = F.tolist()
    out_rec.fabric_anisotropy = float(a["fabric_anisotropy"])
    out_rec.fabric_axial = fabric_axial_anisotropy(F, 1)
    try:
        m = moduli(p)
    except BeadpackError as exc:  # a mechanism: the record says so, the path goes on
        out_rec.moduli_error = str(exc)
        log.warning("stop %d: no stiffness matrix (%s)", out_rec.index, exc)
        return
    mrec = m.to_dict()
    out_rec.seconds_moduli = float(m.seconds)
    rec_full["moduli"] = mrec
    out_rec.C = np.asarray(m.C).tolist()
    out_rec.B, out_rec.G = float(m.B), float(m.G)
    ti = ti_fit(m.C, 1)
    rec_full["ti_fit"] = ti.to_dict()
    for k in ("C11", "C33", "C44", "C66", "C13", "G_hh", "G_hv", "G_hh_over_G_hv"):
        setattr(out_rec, k, getattr(ti, k))
    out_rec.ti_residual = ti.residual


# ---------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------


def _read_json(path):
    import json

    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return d if isinstance(d, dict) else None


def _finished(out, spec_ok: bool) -> list[dict]:
    """The rows of path.csv whose state and record are both on disk (a prefix of the stops)."""
    import pandas as pd

    f = out / RESULTS_NAME
    if not spec_ok or not f.is_file():
        return []
    try:
        rows = pd.read_csv(f).to_dict("records")
    except (OSError, ValueError):
        return []
    done = []
    for k, r in enumerate(rows):
        if r.get("index") != k or not (out / str(r["state"])).is_file() or not (out / _record_name(k)).is_file():
            break
        done.append(r)
    return done


def _file_sha256(path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _same_source(old: dict | None, new: dict) -> dict | None:
    """``old`` with ``new``'s source path when both name a source file of the same content (the folders were
    moved, as a campaign resumed from an archive elsewhere), so that the finished stops stand; else ``old``."""
    if not isinstance(old, dict) or old.get("source") == new["source"]:
        return old
    if old.get("source_sha256") == new["source_sha256"]:
        return {**old, "source": new["source"]}
    if "source_sha256" not in old and isinstance(old.get("source"), str):
        # a path.json written before the hash was recorded: the same campaign state (states/SERIES/sNN/LNN.h5)
        tail = Path(old["source"]).parts[-4:]
        if len(tail) == 4 and tail[0] == "states" and tail == Path(new["source"]).parts[-4:]:
            return {**old, "source": new["source"], "source_sha256": new["source_sha256"]}
    return old


def _extends(old: dict | None, new: dict) -> bool:
    """``new`` is ``old`` with more stops after the old ones (same source, same options): its finished stops stand."""
    try:
        o, n = dict(old["options"]), dict(new["options"])
        so, sn = list(o.pop("stops")), list(n.pop("stops"))
    except (KeyError, TypeError, ValueError):
        return False
    return old.get("source") == new["source"] and o == n and sn[: len(so)] == so


def _state_name(k: int, opts: PathOptions) -> str:
    tag = "qp" if opts.stop_kind == "q/p" else "eps"
    return f"stop_{k:02d}_{tag}{opts.stops[k]:.6g}.h5"


def _record_name(k: int) -> str:
    return f"stop_{k:02d}.json"


def run_path(state_path, out_dir, options: PathOptions | None = None, *, force: bool = False) -> list[dict]:
    """Drive the state in ``state_path`` along the path of ``options`` and measure it at each stop.

    Writes ``out_dir/path.json`` (the spec), per stop ``stop_KK_<stop>.h5`` (the relaxed state),
    ``stop_KK.json`` (the full record: :class:`PathStop`, the analysis and moduli records, the TI
    fit) and ``history_KK.csv`` (the samples of the leg), and ``path.csv`` (one row per stop).
    Rerun with the same arguments, it resumes after the last stop whose state, record and row are
    all on disk (a spec with more stops after the done ones extends the path); a folder holding finished
    stops of another run is refused unless ``force`` (it then starts over).  Everything is checked
    before anything is written.  Returns the rows of ``path.csv`` (dicts, as read back).
    """

    import pandas as pd

    from beadpack.core.errors import StateFileError
    from beadpack.core.records import jsonable
    from beadpack.core.validate import check_output_path
    from beadpack.io.atomic import atomic_write_json, atomic_write_text, remove_stale_temporaries
    from beadpack.io.hdf5 import load_packing, save_packing

    opts = options if options is not None else PathOptions()
    if not isinstance(opts, PathOptions):
        raise ParameterError(f"options = {opts!r} must be a PathOptions")
    source = load_packing(state_path)
    out = check_output_path(out_dir, kind="dir", resume=True, force=force, name="output")
    path = _Path(opts, source)
    spec = {"source": str(Path(state_path).resolve()), "source_sha256": _file_sha256(state_path),
            "options": opts.to_dict()}  # fmt: skip
    spec_file = out / SPEC_NAME
    rows: list[dict] = []
    start_over = False
    if out.is_dir():
        old = _same_source(_read_json(spec_file) if spec_file.exists() else None, spec)
        rows = _finished(out, old == spec or _extends(old, spec))
        if old is None and any(f for f in out.iterdir() if ".tmp-" not in f.name):
            if not force:
                raise ParameterError(f"output = {out} is not empty and holds no path (no {SPEC_NAME}); "
                                     "choose another folder (or use --force)")  # fmt: skip
            start_over = True
        elif old is not None and old != spec and not _extends(old, spec):
            if _finished(out, True) and not force:
                raise StateFileError(f"{out} holds the stops of another path ({old.get('source', '?')}); "
                                     "choose another output folder (or use --force to start over)")  # fmt: skip
            start_over = True
    # ---- writing starts here ----
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out, recursive=False)
    if start_over:
        rows = []
        for pattern in ("stop_*.h5", "stop_*.json", "history_*.csv", RESULTS_NAME):
            for f in out.glob(pattern):
                f.unlink(missing_ok=True)
    if _read_json(spec_file) != spec:
        atomic_write_json(spec_file, spec)
    p = source
    lam = 0.0
    if rows:
        last = rows[-1]
        p = load_packing(out / str(last["state"]))
        lam = float(_read_json(out / _record_name(len(rows) - 1)).get("lambda", 0.0))
        log.info("resuming after stop %d of %d", len(rows), len(opts.stops))
    else:  # the equilibrium criteria allow a tiny kinetic energy: start from rest
        p.vel[:] = 0.0
        p.omega[:] = 0.0
    for k in range(len(rows), len(opts.stops)):
        target = opts.stops[k]
        leg, rep, sig_t, relax_steps, t_relax, imax_relax = _stop(path, p, target, lam)
        lam = leg.lam
        sig = np.diag(p.stress())
        q, pm = _q_p(sig)
        e = path.strain(p)
        name = _state_name(k, opts)
        rec = PathStop(
            index=k, target=target, stop_kind=opts.stop_kind, state=name, target_stress=sig_t.tolist(),
            stress=sig.tolist(), p=pm, q=q, q_over_p=q / pm, eps1=float(e[0]), eps2=float(e[1]), eps3=float(e[2]),
            eps_v=path.eps_v(p), phi=math.nan, z=math.nan, converged=bool(rep.converged), steps_loading=leg.steps,
            steps_relax=relax_steps, seconds_loading=leg.seconds, seconds_relax=t_relax, seconds_analysis=0.0,
            inertia_max_way=leg.imax_way, inertia_max_near=max(leg.imax_near, imax_relax),
            equilibrium=rep.equilibrium.to_dict() if rep.equilibrium is not None else {},
        )  # fmt: skip
        save_packing(p, out / name, extra={"path": spec, "stop": k})
        p = load_packing(out / name)  # go on from the saved state, exactly as a resumed run does
        full: dict = {}
        t0 = time.perf_counter()
        _measure(p, rec, full)
        rec.seconds_analysis = time.perf_counter() - t0
        hist = pd.DataFrame(leg.rows, columns=["time", "eps1", "eps2", "eps3", "eps_v", "sigma1", "sigma2",
                                               "sigma3", "q_over_p", "inertia", "lambda"])  # fmt: skip
        atomic_write_text(out / f"history_{k:02d}.csv", hist.to_csv(index=False))
        atomic_write_json(out / _record_name(k), jsonable({**rec.to_dict(), "lambda": lam, "spec": spec, **full}))
        rows.append(rec.to_row())
        atomic_write_text(out / RESULTS_NAME, pd.DataFrame(rows).to_csv(index=False))
        log.info("stop %d (%s %g): q/p = %.4f, eps1 = %.3g, G_hh/G_hv = %.4f, %d + %d steps, I max %.2g / %.2g",
                 k, opts.stop_kind, target, rec.q_over_p, rec.eps1, rec.G_hh_over_G_hv, leg.steps, relax_steps,
                 rec.inertia_max_way, rec.inertia_max_near)  # fmt: skip
    return _finished(out, True)  # as path.csv holds them, whether computed now or before
