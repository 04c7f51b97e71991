"""Small-strain triaxial tests: the elastic range, reversibility and the initial contact network (§VII).

An isotropic equilibrated state under pressure P is compressed along axis 0
(``ε̇₁`` imposed) while σ₂ = σ₃ = P are held by the stress-controlled cell
(:meth:`beadpack.cell.CellControl.triaxial`), with the paper-faithful dynamics
(viscous normal damping only, no Cundall damping).  Recorded: the deviator
``q = σ₁ − σ₃``, the volumetric strain ``ε_v = ε₁ + ε₂ + ε₃`` and ``ε₁``
(strains relative to the initial state, shrinking positive, ``ε_α = −ΔL_α/L_α``,
§II B), compared with linear elasticity, eq. (31)::

    q = E* ε₁,        ε_v = (1 − 2ν*) ε₁,

E*, ν* from the stiffness matrix of the initial state (:func:`beadpack.elastic.moduli.moduli`).

Protocol choices (ours, documented in docs/triaxial.md):

* **Rate ramp.**  A strain of 1e-7 at I = 1e-4 is reached in 1e-3 τ_i
  (τ_i = √(m/(aP))), far shorter than the relaxation time of the non-affine
  displacements, so a sudden start measures the affine (Voigt) stiffness.
  The axial rate therefore grows with the strain, ``ε̇₁ = (ε₁ + ε₀)/τ_g``
  (exponential growth of ε₁ with time constant τ_g = ``growth_time`` τ_i),
  until it reaches the target ``I √(aP/m)``; every decade of strain takes the
  same 2.3 τ_g, and the inertia number never exceeds the target.
* **Light lateral cell.**  The viscous lag of a stress-controlled axis is
  ``≈ 2ζ_c ν √(C P/I_c) τ_i ε̇₁``; with the default cell inertia I_c = 1e-4 it
  would exceed q itself.  The lateral axes' mass is set by ``cell_inertia``
  (default ``LATERAL_CELL_INERTIA`` = 10), a light, critically damped cell.
* **Baseline and noise.**  Before loading the state is held at zero axial rate
  for ``settle_time`` τ_i; the mean deviator of the last half of that window,
  q₀, is subtracted (q is the deviator *increment* from the initial state),
  and its standard deviation and drift are reported against the smallest
  signal E*·first_strain.
* **Averaging.**  Stresses are sampled about every 0.01 τ_g and averaged over a
  window ±``window`` (relative) of ε₁ around each recorded strain.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from beadpack.core.errors import BeadpackError, NotEquilibrated, ParameterError
from beadpack.core.validate import check_range
from beadpack.elastic.estimates import estimates
from beadpack.elastic.moduli import moduli as matrix_moduli
from beadpack.elastic.options import StiffnessModel
from beadpack.engine.cell import CellControl
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria, equilibrium_report
from beadpack.engine.network import ContactNetwork, mobilized_fraction
from beadpack.engine.state import Packing
from beadpack.experiments.triaxial_curves import (
    ELASTIC_TOLERANCE,
    _analyse_unloading,
    _binned,
    _interp_log,
    _slope_through_origin,
    _smooth,
    elastic_threshold,
    initial_fit_window,
)

#: inertia numbers of §VII: below 1e-5 for the fragile low-pressure samples, else 1e-4
LOW_PRESSURE = 10e3
#: default inertia number of the isotropic cycle: its outcome in frictional (C) states still depends on the
#: rate at I = 1e-4 (recoverable fraction 0.77 there against 0.86 at 1e-5, n = 500), so 1e-5
ISOTROPIC_INERTIA = 1e-5
#: inertia number that sets the mass of the stress-controlled lateral axes of a triaxial run
#: (CellControl.mass_inertia): a light cell that follows the imposed axial rate closely
LATERAL_CELL_INERTIA = 10.0
#: the lateral axes' strain-rate cap, as an inertia number: far above the quasistatic rates of a test
LATERAL_RATE_CAP = 1.0
#: inertia number of the isotropic cycle's cell, three stress-controlled axes (their mass and rate cap)
ISOTROPIC_CELL_INERTIA = 1.0


#: an elastic threshold closer than this factor to ``first_strain`` leaves the initial slope unresolved
REFINE_FACTOR = 5.0
#: the smallest first strain of a refined start (stress resolution of a double-precision state)
MIN_FIRST_STRAIN = 1e-11


def default_inertia(pressure: float) -> float:
    """I = 1e-5 below 10 kPa, 1e-4 otherwise (§VII).

    A state prepared at 10 kPa measures 10 kPa only to the equilibrium tolerance
    (1e-4 P), so the comparison allows 0.1 %.
    """
    return 1e-5 if pressure < LOW_PRESSURE * (1.0 - 1e-3) else 1e-4


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------


@dataclass
class TriaxialResult:
    """Outcome of :func:`triaxial_test`; ``to_dict`` gives the JSON record (docs/triaxial.md)."""

    pressure: float
    n: int
    phi: float
    z: float
    kappa: float
    table: pd.DataFrame  # loading curve, one row per recorded strain
    history: pd.DataFrame  # raw samples of the loading run
    E_matrix: float
    nu_matrix: float
    E_matrix_isotropic: float
    nu_matrix_isotropic: float
    moduli_source: str
    E_init_slope: float
    nu_init_slope: float
    fit_max_strain: float
    eps1_elas: float
    q_elas_over_P: float
    epsv_elas: float
    eps1_elas_slope: float
    q_elas_over_P_slope: float
    noise: dict
    settings: dict
    inertia_number_max: float
    steps: int
    wall_time: float
    phases: dict = field(default_factory=dict)
    unloading: list = field(default_factory=list)
    initial_network: dict | None = None
    isotropic: dict | None = None
    tables: dict = field(default_factory=dict)  # raw samples of the other runs, by name
    mobilized_fraction: float = math.nan
    E_matrix_sliding: float = math.nan

    # -- convenience --------------------------------------------------------
    @property
    def peak_q_over_p_initial_network(self) -> float | None:
        return None if self.initial_network is None else self.initial_network["peak_q_over_p"]

    @property
    def recoverable_fraction(self) -> float | None:
        return None if self.isotropic is None else self.isotropic["recoverable_fraction"]

    def to_dict(self) -> dict:
        """JSON-ready record (no tables; see :func:`write_outputs` for those)."""

        def clean(v):
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items() if not isinstance(x, pd.DataFrame)}
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            if isinstance(v, (np.floating, float)):
                return None if not math.isfinite(float(v)) else float(v)
            if isinstance(v, np.integer):
                return int(v)
            if isinstance(v, np.ndarray):
                return clean(v.tolist())
            return v

        d = {
            "E_init_slope": self.E_init_slope,
            "E_matrix": self.E_matrix,
            "nu_init_slope": self.nu_init_slope,
            "nu_matrix": self.nu_matrix,
            "eps1_elas": self.eps1_elas,
            "q_elas_over_P": self.q_elas_over_P,
            "epsv_elas": self.epsv_elas,
            "peak_q_over_p_initial_network": self.peak_q_over_p_initial_network,
            "recoverable_fraction": self.recoverable_fraction,
            "inertia_number_max": self.inertia_number_max,
            "wall_time": self.wall_time,
            "steps": self.steps,
            "E_init_over_E_matrix": self.E_init_slope / self.E_matrix if self.E_matrix > 0 else None,
            "epsv_slope_ratio": _safe_ratio(1.0 - 2.0 * self.nu_init_slope, 1.0 - 2.0 * self.nu_matrix),
            "E_matrix_isotropic": self.E_matrix_isotropic,
            "E_matrix_sliding": self.E_matrix_sliding,
            "mobilized_fraction": self.mobilized_fraction,
            "nu_matrix_isotropic": self.nu_matrix_isotropic,
            "moduli_source": self.moduli_source,
            "fit_max_strain": self.fit_max_strain,
            "eps1_elas_slope": self.eps1_elas_slope,
            "q_elas_over_P_slope": self.q_elas_over_P_slope,
            "pressure": self.pressure,
            "n": self.n,
            "phi": self.phi,
            "z": self.z,
            "kappa": self.kappa,
            "noise": self.noise,
            "phases": self.phases,
            "settings": self.settings,
            "unloading": self.unloading,
            "initial_network": self.initial_network,
            "isotropic_cycle": self.isotropic,
        }
        return clean(d)


def _safe_ratio(a: float, b: float) -> float | None:
    return float(a / b) if b != 0 and math.isfinite(a) and math.isfinite(b) else None


# ---------------------------------------------------------------------------
# the driver: one Simulation under triaxial control with sampling
# ---------------------------------------------------------------------------


class TriaxialCell:
    """A packing under ``CellControl.triaxial`` with cundall = 0, sampled as it runs."""

    def __init__(
        self,
        packing: Packing,
        pressure: float,
        *,
        cell_inertia: float,
        only_contacts: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.p = packing
        self.P = float(pressure)
        self.control = CellControl.triaxial(0.0, self.P, inertia=LATERAL_RATE_CAP, mass_inertia=cell_inertia)
        self.sim = Simulation(packing, self.control, cundall=0.0, only_contacts=only_contacts)
        self.allowed = None  # sorted keys i·n + j of the pairs allowed to interact
        if only_contacts is not None:
            ci, cj = (np.asarray(x, np.int64) for x in only_contacts)
            self.allowed = np.unique(np.minimum(ci, cj) * packing.n + np.maximum(ci, cj))
        self.new_contacts_max = 0
        m = float(packing.mass.mean())
        self.tau_i = math.sqrt(m / (packing.diameter * self.P))
        self.L0 = packing.L.copy()
        self._mass = packing.dynamic_mass
        self._rot = packing.dynamic_inertia
        self.q0 = 0.0  # deviators of the initial state, subtracted (elastic and total)
        self.q0t = 0.0
        self.rows: list[tuple] = []
        self.steps = 0
        self.imax = 0.0

    def strain(self) -> np.ndarray:
        return (self.L0 - self.p.L) / self.L0

    def total_stress(self) -> np.ndarray:
        """Diagonal of the stress the cell control acts on: all contact forces (viscous part
        included) and the kinetic term, as left by the last step."""
        return self.sim.step_stress()

    def elastic_stress(self) -> np.ndarray:
        """Diagonal of eq. (1) with the elastic contact forces (plus the kinetic term).

        With a restricted contact set, pairs that overlap without being allowed
        to interact (grains pass through each other) are left out.
        """
        p = self.p
        if self.allowed is None:
            return np.diag(p.stress())
        c = p.contacts()
        keep = np.isin(c.i * p.n + c.j, self.allowed)
        f = c.force[keep]
        s = np.einsum("ka,ka->a", f, c.branch[keep]) + np.einsum("i,ia->a", self._mass, p.vel**2)
        return s / p.volume

    def count_new_contacts(self) -> int:
        """Pairs carrying a force in the last step that are not in the allowed set (must stay 0)."""
        if self.allowed is None:
            return 0
        p = self.p
        loaded = self.sim.pair_table()[:, 10] > 0.0
        keys = p.pair_i[loaded].astype(np.int64) * p.n + p.pair_j[loaded]
        return int((~np.isin(keys, self.allowed)).sum())

    def sample(self, phase: int) -> tuple:
        p = self.p
        s = self.elastic_stress()
        if self.allowed is not None:
            self.new_contacts_max = max(self.new_contacts_max, self.count_new_contacts())
        st = self.total_stress()
        e = self.strain()
        q = s[0] - 0.5 * (s[1] + s[2])
        qt = st[0] - 0.5 * (st[1] + st[2])
        i_num = self.sim.inertia_number()
        if phase > 0:
            self.imax = max(self.imax, i_num)
        ke = 0.5 * float(np.sum(self._mass * np.sum(p.vel**2, axis=1)) + np.sum(self._rot * np.sum(p.omega**2, axis=1)))
        ke /= p.n * self.P * p.diameter**3
        row = (phase, p.time, e[0], e[1], e[2], s[0], s[1], s[2], q - self.q0, st[0], st[1], st[2], qt - self.q0t,
               i_num, ke)  # fmt: skip
        self.rows.append(row)
        return row

    def advance(self, nsteps: int, rate: float) -> None:
        self.control.strain_rate[0] = rate
        self.sim.run(int(nsteps))
        self.steps += int(nsteps)

    def frame(self) -> pd.DataFrame:
        cols = ["phase", "time", "eps1", "eps2", "eps3", "sigma1", "sigma2", "sigma3", "q",
                "sigma1_total", "sigma2_total", "sigma3_total", "q_total", "inertia", "kinetic"]  # fmt: skip
        df = pd.DataFrame(self.rows, columns=cols)
        df["eps_v"] = df.eps1 + df.eps2 + df.eps3
        df["q_over_P"] = df.q / self.P
        df["q_total_over_P"] = df.q_total / self.P
        return df


def settle_cell(run: TriaxialCell, settle_time: float, every: int) -> dict:
    """Hold at zero axial rate; set q₀ and the strain origin; return the noise record."""
    n_total = max(int(settle_time * run.tau_i / run.p.dt), 4 * every)
    done = 0
    while done < n_total:
        run.advance(every, 0.0)
        done += every
        run.sample(0)
    df = run.frame()
    tail = df.iloc[len(df) // 2 :]
    q = tail.q.to_numpy()
    run.q0 = float(q.mean())
    run.q0t = float(tail.q_total.mean())
    run.L0 = run.p.L.copy()
    # the rows of the settle phase keep their raw q; later rows are relative to q0
    drift = float(q[-1] - q[0]) if q.size > 1 else 0.0
    return {
        "q_std_over_P": float(q.std() / run.P),
        "q_drift_over_P": float(drift / run.P),
        "q0_over_P": float(run.q0 / run.P),
        "settle_steps": int(done),
    }


def _load(
    run: TriaxialCell,
    *,
    rate_max: float,
    tau_g: float,
    eps_end: float,
    eps_seed: float,
    every: int,
    stop=None,
    phase: int = 1,
) -> None:
    """Axial loading with the exponential ramp ε̇₁ = min(ε̇_max, (ε₁ + ε₀)/τ_g) up to ``eps_end``."""
    while True:
        e1 = float(run.strain()[0])
        if e1 >= eps_end:
            return
        rate = min(rate_max, (max(e1, 0.0) + eps_seed) / tau_g)
        run.advance(every, rate)
        row = run.sample(phase)
        if stop is not None and stop(row):
            return


def _unload(run: TriaxialCell, *, rate: float, reverse_time: float, every: int, max_time: float, phase: int) -> None:
    """Reverse ε̇₁ smoothly (half cosine over ``reverse_time``) and unload until q ≤ 0."""
    t0 = run.p.time
    q_rev = None
    below = 0
    while True:
        t = run.p.time - t0
        if t < reverse_time:
            r = rate * math.cos(math.pi * t / reverse_time)
        else:
            r = -rate
        run.advance(every, r)
        row = run.sample(phase)
        q = row[8]
        if q_rev is None or (t < reverse_time and q > q_rev):
            q_rev = q
        if t >= reverse_time and q <= 0.0:
            below += 1
            if below >= 5:  # a few samples past the crossing, for the interpolation
                return
        if t > max_time:
            return


# ---------------------------------------------------------------------------
# moduli of the initial state
# ---------------------------------------------------------------------------


def axis_moduli(C: np.ndarray, axis: int = 0) -> tuple[float, float]:
    """E and ν for a uniaxial stress increment along ``axis``, shear strains zero (rectangular cell).

    The 3×3 normal block of C is inverted: lateral normal stresses held, no
    shear of the cell, exactly the triaxial test's boundary conditions.
    """
    S3 = np.linalg.inv(np.asarray(C, float)[:3, :3])
    others = [b for b in range(3) if b != axis]
    E = 1.0 / S3[axis, axis]
    nu = -0.5 * (S3[axis, others[0]] + S3[axis, others[1]]) / S3[axis, axis]
    return float(E), float(nu)


def _initial_moduli(packing: Packing, given, sliding: bool) -> tuple[float, float, float, float, str, float]:
    """(E_axis, ν_axis, E*, ν*, source, E_axis with sliding contacts) from ``given`` or the stiffness matrix.

    The sliding variant (``moduli(sliding=True)``, eq. A4: contacts at the
    Coulomb limit that load keep sliding) is computed only when asked for.
    """
    nan = math.nan
    if given is not None:
        if isinstance(given, (tuple, list)) and len(given) == 2:
            E, nu = float(given[0]), float(given[1])
            check_range("moduli E", E, 0.0, math.inf, low_open=True)
            check_range("moduli nu", nu, -1.0, 0.5, low_open=True, high_open=True)
            return E, nu, E, nu, "given", nan
        d = given.to_dict() if hasattr(given, "to_dict") else dict(given)
        if "C" in d:
            Ea, na = axis_moduli(np.asarray(d["C"], float))
            return Ea, na, float(d["E"]), float(d["nu"]), "given stiffness matrix", nan
        return float(d["E"]), float(d["nu"]), float(d["E"]), float(d["nu"]), "given", nan
    network = ContactNetwork.of(packing)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            res = matrix_moduli(packing, network=network)
    except BeadpackError as exc:  # a state whose stiffness matrix has a mechanism
        warnings.warn(f"stiffness-matrix moduli unavailable ({exc}); using the initial slopes", stacklevel=3)
        return nan, nan, nan, nan, "initial slope", nan
    Ea, na = axis_moduli(res.C)
    E_sl = nan
    if sliding and packing.law.mu > 0:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                E_sl = axis_moduli(matrix_moduli(packing, StiffnessModel(sliding=True), network=network).C)[0]
        except BeadpackError:  # pragma: no cover - a sliding set may leave a mechanism
            E_sl = nan
    return Ea, na, float(res.E), float(res.nu), "stiffness matrix", E_sl


# ---------------------------------------------------------------------------
# the tests
# ---------------------------------------------------------------------------


def _check_equilibrated(packing: Packing, pressure: float, refuse: bool) -> None:
    # The stress criterion is measured about the mean pressure of the state, not about the
    # (unknown) target of its preparation: ±1e-4 P about a target is ±2e-4 P about the mean.
    crit = EquilibriumCriteria(stress_tol=2.0 * EquilibriumCriteria().stress_tol)
    rep = equilibrium_report(packing, CellControl.isotropic(pressure), crit)
    if not rep.ok:
        msg = f"the initial state is not an isotropic equilibrium under P = {pressure:.4g} Pa: {rep}"
        if refuse:
            raise NotEquilibrated(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)


def _state_pressure(packing: Packing) -> float:
    P = float(np.trace(packing.stress()) / 3.0)
    if not P > 0:
        raise ParameterError(f"the state carries no pressure (P = {P:g} Pa); a triaxial test needs P > 0")
    return P


def triaxial_test(
    packing: Packing,
    *,
    max_strain: float = 1e-3,
    inertia: float | None = None,
    n_points: int | None = None,
    first_strain: float = 1e-7,
    unload_at: Sequence[float] = (),
    initial_contacts_only: bool = False,
    isotropic: bool = False,
    moduli=None,
    refuse_unequilibrated: bool = True,
    growth_time: float = 1.0,
    cell_inertia: float | None = None,
    settle_time: float = 0.5,
    window: float = 0.05,
    fit_max_strain: float = 1e-6,
    initial_network_strain: float | None = None,
    tolerance: float = ELASTIC_TOLERANCE,
    sliding_moduli: bool = True,
    isotropic_inertia: float = ISOTROPIC_INERTIA,
    refine_start: bool = True,
) -> TriaxialResult:
    """Axisymmetric triaxial compression of an isotropic state at small strain (§VII, Figs. 12–18).

    ``max_strain``: last axial strain; ``inertia``: target inertia number I of
    the axial rate (default :func:`default_inertia`); ``n_points``: recorded
    strains, log-spaced from ``first_strain`` (default 10 per decade);
    ``unload_at``: axial strains at which an unloading branch (ε̇₁ reversed,
    σ₂ = σ₃ = P kept) starts; ``initial_contacts_only``: also run the test with
    only the contacts of the initial state (peak q/σ₃, Fig. 16 blue curves), up
    to ``initial_network_strain`` (default ``max_strain``); ``isotropic``: also
    run the isotropic cycle P → 2P → P (:func:`isotropic_cycle`, Fig. 17) at
    ``isotropic_inertia``;
    ``moduli``: E*, ν* as a :class:`~beadpack.elastic.moduli.ModuliResult`, its
    dict, or an ``(E, nu)`` pair (default: computed from the stiffness matrix).
    ``growth_time`` (τ_i units) is the ramp time constant, ``cell_inertia`` the
    inertia number that sets the mass of the stress-controlled axes (None: ``LATERAL_CELL_INERTIA`` for
    the lateral axes of the loading runs, ``ISOTROPIC_CELL_INERTIA`` for the isotropic cycle),
    ``settle_time`` (τ_i) the zero-rate hold
    before loading, ``window`` the relative averaging window and
    ``fit_max_strain`` the upper end of the initial-slope fit (narrowed by :func:`initial_fit_window`);
    ``sliding_moduli`` also computes E along axis 1 with the contacts at the
    Coulomb limit sliding (``E_matrix_sliding``).  ``refine_start``: when the
    elastic threshold lies within ``REFINE_FACTOR`` of ``first_strain``, or the curve
    is out of the tolerance band from its first point (either way the initial slope is
    not resolved), the loading is repeated from ε₁^elas/20 up to ``first_strain`` and
    those points are added below the curve (:func:`_refined_start`; docs/triaxial.md,
    "D at 1 kPa").  The packing is not modified.
    """
    t_start = time.perf_counter()
    check_range("max_strain", max_strain, 0.0, 0.1, low_open=True)
    check_range("first_strain", first_strain, 0.0, max_strain, low_open=True, high_open=True)
    if inertia is not None:
        check_range("inertia", inertia, 0.0, 0.1, low_open=True)
    check_range("growth_time", growth_time, 0.0, math.inf, low_open=True)
    if cell_inertia is not None:
        check_range("cell_inertia", cell_inertia, 0.0, math.inf, low_open=True)
    lateral_inertia = LATERAL_CELL_INERTIA if cell_inertia is None else float(cell_inertia)
    check_range("settle_time", settle_time, 0.0, math.inf)
    check_range("window", window, 0.0, 0.5, low_open=True, high_open=True)
    check_range("fit_max_strain", fit_max_strain, first_strain, math.inf)
    check_range("tolerance", tolerance, 0.0, 1.0, low_open=True, high_open=True)
    unload_at = sorted(float(u) for u in unload_at)
    for u in unload_at:
        check_range("unload_at", u, first_strain, max_strain)
    if initial_network_strain is not None:
        check_range("initial_network_strain", initial_network_strain, first_strain, 0.1)
    decades = math.log10(max_strain / first_strain)
    if n_points is None:
        n_points = max(int(round(10 * decades)) + 1, 3)
    if int(n_points) != n_points or n_points < 3:
        raise ParameterError(f"n_points = {n_points!r} is outside the allowed range [3, inf) (an integer)")

    P = _state_pressure(packing)
    _check_equilibrated(packing, P, refuse_unequilibrated)
    I_target = default_inertia(P) if inertia is None else float(inertia)
    E_ax, nu_ax, E_iso, nu_iso, source, E_sl = _initial_moduli(packing, moduli, sliding_moduli)
    c0 = packing.contacts()

    p = packing.copy()
    p.vel[:] = 0.0  # the equilibrium criteria allow a tiny kinetic energy: start from rest
    p.omega[:] = 0.0
    run = TriaxialCell(p, P, cell_inertia=lateral_inertia)
    tau_g = growth_time * run.tau_i
    rate_max = I_target / run.tau_i
    eps_seed = first_strain / 100.0
    every = max(1, int(round(0.01 * tau_g / p.dt)))
    t0 = time.perf_counter()
    noise = settle_cell(run, settle_time, every)
    noise["first_signal_over_P"] = (E_ax if math.isfinite(E_ax) else math.nan) * first_strain / P
    phases = {"settle": {"steps": run.steps, "seconds": time.perf_counter() - t0}}

    targets = np.logspace(math.log10(first_strain), math.log10(max_strain), int(n_points))
    unloading: list[dict] = []
    tables: dict[str, pd.DataFrame] = {}
    t0 = time.perf_counter()
    s0 = run.steps
    for k, u in enumerate(unload_at):
        _load(run, rate_max=rate_max, tau_g=tau_g, eps_end=u, eps_seed=eps_seed, every=every)
        branch = TriaxialCell(p.copy(), P, cell_inertia=lateral_inertia)
        branch.L0, branch.q0, branch.q0t = run.L0, run.q0, run.q0t
        rate_u = min(rate_max, (max(float(run.strain()[0]), 0.0) + eps_seed) / tau_g)
        tb = time.perf_counter()
        _unload(branch, rate=rate_u, reverse_time=0.3 * tau_g, every=every,
                max_time=4.0 * u / rate_u + tau_g, phase=2)  # fmt: skip
        bdf = branch.frame()
        unloading.append({"eps1_start": u, "steps": branch.steps, "seconds": time.perf_counter() - tb,
                          "inertia_number_max": branch.imax})  # fmt: skip
        tables[f"unload_{k + 1}"] = bdf
    _load(run, rate_max=rate_max, tau_g=tau_g, eps_end=max_strain * (1.0 + window), eps_seed=eps_seed, every=every)
    t_unload = sum(u["seconds"] for u in unloading)
    phases["loading"] = {"steps": run.steps - s0, "seconds": time.perf_counter() - t0 - t_unload}
    if unloading:
        phases["unloading"] = {"steps": sum(u["steps"] for u in unloading), "seconds": t_unload}
    hist = run.frame()
    loading = hist[hist.phase == 1]
    table = _binned(loading, targets, window)

    E_slope, nu_slope = _initial_slope(table, first_strain, fit_max_strain, window)
    if not math.isfinite(E_ax):
        E_ax, nu_ax, E_iso, nu_iso = E_slope, nu_slope, E_slope, nu_slope
    eps_elas, _ = _thresholds(table, E_ax, nu_ax, E_slope, tolerance)[0]
    first_read, early_hist = first_strain, None
    # also when the curve is out of the band from its first point (ε₁^elas = first_strain): the threshold
    # may lie below the record (D at 1 kPa, seed 2), or the state is soft from zero strain
    if refine_start and eps_elas < REFINE_FACTOR * first_strain:
        first_read = max(eps_elas / 20.0, MIN_FIRST_STRAIN)
        t0 = time.perf_counter()
        early, early_hist, early_noise, early_steps = _refined_start(
            packing, P, first_read, first_strain, cell_inertia=lateral_inertia, settle_time=settle_time,
            growth_time=growth_time, rate_max=rate_max, window=window,
        )  # fmt: skip
        phases["refine_start"] = {"steps": early_steps, "seconds": time.perf_counter() - t0}
        noise["refined_first_signal_over_P"] = E_ax * first_read / P if math.isfinite(E_ax) else math.nan
        noise["refined_q_std_over_P"] = early_noise["q_std_over_P"]
        table = pd.concat([early, table], ignore_index=True)
        E_slope, nu_slope = _initial_slope(table, first_read, fit_max_strain, window)
    (eps_elas, _), (epsv_elas, _), (eps_elas_slope, _) = _thresholds(table, E_ax, nu_ax, E_slope, tolerance)
    e1, qv = table.eps1.to_numpy(), table.q.to_numpy()
    q_elas = _interp_log(e1, qv, eps_elas) / P
    q_elas_slope = _interp_log(e1, qv, eps_elas_slope) / P

    for rec, (name, bdf) in zip(unloading, tables.items(), strict=True):
        rec.update(_analyse_unloading(bdf, P, E_ax))
        rec["name"] = name
    if early_hist is not None:
        tables["refine_start"] = early_hist
    imax = max([run.imax] + [u["inertia_number_max"] for u in unloading])

    ini = None
    if initial_contacts_only:
        t0 = time.perf_counter()
        ini, ini_df = _initial_network_run(
            packing, P, c0, rate_max=rate_max, tau_g=tau_g, eps_seed=eps_seed, every=every,
            eps_end=initial_network_strain or max_strain, cell_inertia=lateral_inertia, settle_time=settle_time,
            first_strain=first_strain,
        )  # fmt: skip
        ini["seconds"] = time.perf_counter() - t0
        tables["initial_network"] = ini_df
        # not in the global maximum: past its peak the initial network fails dynamically by nature
        phases["initial_network"] = {"steps": ini["steps"], "seconds": ini["seconds"]}
    iso = None
    if isotropic:
        t0 = time.perf_counter()
        iso_cell = ISOTROPIC_CELL_INERTIA if cell_inertia is None else cell_inertia
        iso = isotropic_cycle(packing, inertia=isotropic_inertia, bulk_modulus=_bulk(E_iso, nu_iso),
                              refuse_unequilibrated=False, cell_inertia=iso_cell)  # fmt: skip
        phases["isotropic_cycle"] = {"steps": iso["steps"], "seconds": time.perf_counter() - t0}
        imax = max(imax, iso["inertia_number_max"])
        tables["isotropic_cycle"] = iso.pop("table")

    steps = run.steps + phases.get("refine_start", {}).get("steps", 0) + sum(u["steps"] for u in unloading)
    steps += (ini["steps"] if ini else 0) + (iso["steps"] if iso else 0)
    res = TriaxialResult(
        pressure=P,
        n=packing.n,
        phi=packing.phi,
        z=2.0 * len(c0) / packing.n,
        kappa=packing.material.kappa(P),
        table=table,
        history=hist,
        E_matrix=E_ax,
        nu_matrix=nu_ax,
        E_matrix_isotropic=E_iso,
        nu_matrix_isotropic=nu_iso,
        moduli_source=source,
        E_init_slope=E_slope,
        nu_init_slope=nu_slope,
        fit_max_strain=fit_max_strain,
        eps1_elas=eps_elas,
        q_elas_over_P=q_elas,
        epsv_elas=epsv_elas,
        eps1_elas_slope=eps_elas_slope,
        q_elas_over_P_slope=q_elas_slope,
        noise=noise,
        settings={
            "max_strain": max_strain,
            "inertia": I_target,
            "first_strain": first_strain,
            "first_strain_refined": first_read if first_read < first_strain else None,
            "n_points": int(n_points),
            "unload_at": unload_at,
            "growth_time": growth_time,
            "cell_inertia": lateral_inertia,
            "settle_time": settle_time,
            "window": window,
            "tolerance": tolerance,
            "tau_i": run.tau_i,
            "dt": p.dt,
            "sample_every": every,
            "cundall": 0.0,
            "isotropic_inertia": isotropic_inertia,
        },
        inertia_number_max=imax,
        steps=steps,
        wall_time=time.perf_counter() - t_start,
        phases=phases,
        unloading=unloading,
        initial_network=ini,
        isotropic=iso,
        tables=tables,
        mobilized_fraction=mobilized_fraction(c0, packing.law.mu),
        E_matrix_sliding=E_sl,
    )
    return res


def _initial_slope(
    table: pd.DataFrame, first_strain: float, fit_max_strain: float, window: float
) -> tuple[float, float]:
    """E and ν of the initial slope: fits through the origin of q and ε_v over :func:`initial_fit_window`."""
    e1, qv, ev = table.eps1.to_numpy(), table.q.to_numpy(), table.eps_v.to_numpy()
    fit = e1 <= initial_fit_window(e1, qv, first_strain, fit_max_strain) * (1.0 + window)
    return _slope_through_origin(e1[fit], qv[fit]), 0.5 * (1.0 - _slope_through_origin(e1[fit], ev[fit]))


def _thresholds(table: pd.DataFrame, E: float, nu: float, E_slope: float, tolerance: float) -> tuple:
    """ε₁^elas (q against E ε₁), ε_v^elas (against (1 − 2ν) ε₁, eq. 31) and ε₁^elas against the initial slope."""
    e1, qv, ev = table.eps1.to_numpy(), table.q.to_numpy(), table.eps_v.to_numpy()
    return (
        elastic_threshold(e1, qv, E * e1, tolerance),
        elastic_threshold(e1, ev, (1.0 - 2.0 * nu) * e1, tolerance),
        elastic_threshold(e1, qv, E_slope * e1, tolerance),
    )


def _refined_start(
    packing: Packing, P: float, first: float, upto: float, *, cell_inertia: float, settle_time: float,
    growth_time: float, rate_max: float, window: float,
) -> tuple[pd.DataFrame, pd.DataFrame, dict, int]:  # fmt: skip
    """The same loading again, recorded from ``first`` (10 per decade) to just below ``upto``.

    The ramp ε̇₁ = (ε₁ + ε₀)/τ_g starts from ε₀ = ``first``/100, as the main run's does
    from its own first strain, so the two runs follow the same curve where they overlap.
    Returns the binned rows, the raw samples, the noise record and the steps.
    """
    p = packing.copy()
    p.vel[:] = 0.0
    p.omega[:] = 0.0
    run = TriaxialCell(p, P, cell_inertia=cell_inertia)
    tau_g = growth_time * run.tau_i
    every = max(1, int(round(0.01 * tau_g / p.dt)))
    noise = settle_cell(run, settle_time, every)
    _load(run, rate_max=rate_max, tau_g=tau_g, eps_end=upto, eps_seed=first / 100.0, every=every)
    hist = run.frame()
    k = max(int(round(10 * math.log10(upto / first))), 1)
    targets = np.logspace(math.log10(first), math.log10(upto), k + 1)[:-1]
    return _binned(hist[hist.phase == 1], targets, window), hist, noise, run.steps


def _bulk_of_state(packing: Packing) -> float:
    """B of the stiffness matrix; the effective-medium B^e (eq. 23) if that fails."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return float(matrix_moduli(packing).B)
    except BeadpackError:  # a state whose stiffness matrix has a mechanism
        return float(estimates(packing).to_dict()["B_e"])


def _bulk(E: float, nu: float) -> float | None:
    if not (math.isfinite(E) and math.isfinite(nu)) or nu >= 0.5:
        return None
    return E / (3.0 * (1.0 - 2.0 * nu))


def _initial_network_run(
    packing, P, c0, *, rate_max, tau_g, eps_seed, every, eps_end, cell_inertia, settle_time, first_strain
):
    """The same loading with only the contacts of the initial state (§VII, Fig. 16 blue curves)."""
    p = packing.copy()
    p.vel[:] = 0.0
    p.omega[:] = 0.0
    run = TriaxialCell(p, P, cell_inertia=cell_inertia, only_contacts=(c0.i, c0.j))
    settle_cell(run, settle_time, every)
    state = {"peak": -math.inf}

    def stop(row) -> bool:
        # once the network has failed (q well past a real peak) the rest is not needed; below
        # first_strain, or below q = 1e-3 P, q is noise and its "peaks" do not count
        if row[2] < first_strain:
            return False
        q = row[12]
        state["peak"] = max(state["peak"], q)
        return state["peak"] > 1e-3 * P and q < 0.5 * state["peak"]

    _load(run, rate_max=rate_max, tau_g=tau_g, eps_end=eps_end, eps_seed=eps_seed, every=every, stop=stop)
    df = run.frame()
    ld = df[(df.phase == 1) & (df.eps1 >= first_strain)]
    # Past the failure the grains move fast and interpenetrate (no new contact may form): the
    # elastic stress of the surviving contacts is then meaningless, so the peak is read on the
    # total stress (viscous forces included) that the cell boundaries carry.
    qs = _smooth(ld.q_total.to_numpy(), 5)
    s3 = 0.5 * (ld.sigma2_total.to_numpy() + ld.sigma3_total.to_numpy())
    ratio = qs / s3
    k = int(np.argmax(ratio))
    c1 = run.p.contacts()
    inside = np.isin(c1.i * packing.n + c1.j, run.allowed)
    peaked = bool(k < len(ratio) - 1 and ratio[-1] < ratio[k] * 0.98)
    return {
        "peak_q_over_p": float(ratio[k]),
        "eps1_at_peak": float(ld.eps1.iloc[k]),
        "peak_reached": peaked,
        "new_contacts": run.new_contacts_max,
        "n_initial_contacts": len(c0),
        "n_final_contacts": int(inside.sum()),
        "n_overlapping_not_allowed": int((~inside).sum()),
        "steps": run.steps,
        "inertia_number_max": run.imax,
        "inertia_number_max_before_peak": float(ld.inertia.iloc[: k + 1].max()),
        "kinetic_at_peak": float(ld.kinetic.iloc[k]),
    }, df


def isotropic_cycle(
    packing: Packing,
    *,
    factor: float = 2.0,
    inertia: float | None = None,
    bulk_modulus: float | None = None,
    hold_time: float = 5.0,
    max_hold_time: float = 40.0,
    cell_inertia: float = ISOTROPIC_CELL_INERTIA,
    refuse_unequilibrated: bool = True,
    every: int = 20,
) -> dict:
    """Isotropic pressure cycle P → factor·P → P at the quasistatic rate (§VII, Fig. 17).

    ``inertia`` defaults to ``ISOTROPIC_INERTIA`` = 1e-5 (the outcome still depends on the rate at 1e-4).

    The stress target is ramped along a half cosine, slowly enough that the
    cell strain rate stays near ``inertia`` (estimated with ``bulk_modulus``,
    default B of the stiffness matrix), then held at each end for at least
    ``hold_time`` τ_i and on, by steps of τ_i, until the equilibrium criteria
    hold (at most ``max_hold_time`` τ_i); ε_v at the end of each hold is
    averaged over its last 0.5 τ_i.  ``recoverable_fraction`` = (ε_v(fP) − ε_v(back at P)) /
    ε_v(fP).  Paper-faithful dynamics (cundall = 0).  The packing is not modified.
    """
    check_range("factor", factor, 1.0, 100.0, low_open=True)
    if inertia is not None:
        check_range("inertia", inertia, 0.0, 0.1, low_open=True)
    check_range("hold_time", hold_time, 0.0, math.inf, low_open=True)
    check_range("max_hold_time", max_hold_time, hold_time, math.inf)
    P = _state_pressure(packing)
    _check_equilibrated(packing, P, refuse_unequilibrated)
    I_target = ISOTROPIC_INERTIA if inertia is None else float(inertia)
    if bulk_modulus is None:
        bulk_modulus = _bulk_of_state(packing)
    p = packing.copy()
    p.vel[:] = 0.0
    p.omega[:] = 0.0
    control = CellControl.isotropic(P, inertia=cell_inertia)
    sim = Simulation(p, control, cundall=0.0)
    tau_i = math.sqrt(float(p.mass.mean()) / (p.diameter * P))
    L0 = p.L.copy()
    # per-axis strain of the pressure change, ΔP/(3B); the half cosine peaks at π/2 times the mean rate
    eps_axis = (factor - 1.0) * P / (3.0 * bulk_modulus)
    t_ramp = max(0.5 * math.pi * eps_axis / I_target, 0.5) * tau_i
    rows: list[tuple] = []
    imax = 0.0
    steps = 0
    t_wall = time.perf_counter()

    def go(phase: int, p_from: float, p_to: float, duration: float, ramp: bool) -> None:
        nonlocal imax, steps
        t0 = p.time
        while p.time - t0 < duration:
            s = (p.time - t0) / duration
            target = p_from + (p_to - p_from) * (0.5 - 0.5 * math.cos(math.pi * s)) if ramp else p_to
            control.stress[:] = target
            sim.run(every)
            steps += every
            imax = max(imax, sim.inertia_number())
            e = (L0 - p.L) / L0
            sig = np.diag(p.stress())
            rows.append((phase, p.time, target, float(sig.mean()), float(e.sum())))

    def hold(phase: int, target: float) -> tuple:
        # at least hold_time; then on until the equilibrium criteria hold (a decompressed frictional
        # packing may creep and rearrange for many τ_i), at most max_hold_time
        t0 = p.time
        go(phase, target, target, hold_time * tau_i, False)
        eq = sim.equilibrium()
        while not eq.ok and p.time - t0 < max_hold_time * tau_i:
            go(phase, target, target, tau_i, False)
            eq = sim.equilibrium()
        return eq, (p.time - t0) / tau_i

    go(1, P, factor * P, t_ramp, True)
    top, t_top = hold(2, factor * P)
    go(3, factor * P, P, t_ramp, True)
    end, t_end = hold(4, P)
    df = pd.DataFrame(rows, columns=["phase", "time", "target", "pressure", "eps_v"])

    def tail(ph):
        d = df[df.phase == ph]
        return float(d.eps_v[d.time >= d.time.max() - 0.5 * tau_i].mean())

    ev_top, ev_end = tail(2), tail(4)
    # ε_v right after the unloading ramp: a difference from epsv_end is creep at constant P
    d3 = df[df.phase == 3]
    ev_ramp = float(d3.eps_v.iloc[-1]) if len(d3) else math.nan
    return {
        "factor": factor,
        "pressure": P,
        "epsv_top": ev_top,
        "epsv_end": ev_end,
        "epsv_after_unloading_ramp": ev_ramp,
        "recoverable_fraction": (ev_top - ev_end) / ev_top if ev_top != 0 else math.nan,
        "secant_bulk_modulus": (factor - 1.0) * P / ev_top if ev_top > 0 else math.nan,
        "ramp_time_over_tau_i": t_ramp / tau_i,
        "hold_top_over_tau_i": t_top,
        "hold_end_over_tau_i": t_end,
        "equilibrated_top": top.ok,
        "equilibrated_end": end.ok,
        "equilibrium_top": top.to_dict(),
        "equilibrium_end": end.to_dict(),
        "inertia_number_max": imax,
        "steps": steps,
        "seconds": time.perf_counter() - t_wall,
        "table": df,
    }
