"""Unload–reload at a state under σ₂ = σ₃: do the DEM's initial slopes follow the stiffness matrix?

Issue #15, item 4: at a stop of a stress path (or at an isotropic state) the triaxial cell
(:class:`~beadpack.experiments.triaxial.TriaxialCell`: the lateral stresses held at their value
in the state, the axial strain imposed) first holds the state, then **unloads** the axial strain
by ``amplitude`` and **reloads** it by twice that, so that the reload passes the starting point.
Each leg follows a half-cosine strain history, so that its rate is zero at both ends and no leg
starts with a jolt.  All contacts are free: friction, sliding and new contacts all act, as in
the material itself.

The initial slope dq/dε₁ of each leg, fitted through the leg's start over its first
``fit_fraction`` of strain, is compared with the stiffness-matrix prediction for these boundary
conditions: lateral normal stresses held and no shear of the cell, so that
``E₁ = 1/S₁₁`` and ``ν₁ = −(S₁₂ + S₁₃)/(2 S₁₁)``, with S the inverse of the normal 3×3 block of C
(:func:`~beadpack.experiments.triaxial.axis_moduli`).  That matrix keeps every contact stuck; beside it
the same E₁ is given with the contacts at the Coulomb limit sliding when they load (eq. A4,
``StiffnessModel(sliding=True)``), the softest linear response of the state.  A measured slope between
the two says that contacts at the limit slide.  q is the deviator of the elastic contact forces, eq. (1),
as in the triaxial test, and strains shrink positive.

A measurement: it works on a copy and leaves the packing unchanged.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_int, check_range
from beadpack.elastic.moduli import moduli as matrix_moduli
from beadpack.elastic.options import StiffnessModel
from beadpack.engine.network import ContactNetwork
from beadpack.engine.state import Packing
from beadpack.experiments.triaxial import LATERAL_CELL_INERTIA, TriaxialCell, axis_moduli, settle_cell
from beadpack.experiments.triaxial_curves import _slope_through_origin

#: the legs, in order: (name, direction of ε₁, length in units of the amplitude)
LEGS = (("unload", -1.0, 1.0), ("reload", 1.0, 2.0))


@dataclass(frozen=True)
class UnloadReloadOptions:
    """How the check is driven (validated on construction).

    ``amplitude``: axial strain of the unloading leg (the reload is twice as long);
    ``leg_time`` (τ_i): the duration of the unloading leg (the reload, twice as long, has the
    same rates).  A small stroke must still be slow next to the lateral cell's response and to
    the elastic transit time, so the duration is set directly; the peak inertia number
    (π/2)·``amplitude``/``leg_time`` follows, and is reported;
    ``settle_time`` (τ_i = √(m/(aσ₃))): the hold at zero rate before the first leg;
    ``fit_fraction``: the share of a leg's amplitude over which its initial slope is fitted;
    ``cell_inertia``: the inertia number that sets the mass of the lateral axes (the triaxial test's light cell);
    ``samples``: stress samples per unit of amplitude; ``sliding``: also give E₁ with the contacts
    at the Coulomb limit sliding (eq. A4; one more factorisation).
    """

    amplitude: float = 1e-5
    leg_time: float = 10.0
    settle_time: float = 2.0
    fit_fraction: float = 0.5
    cell_inertia: float = LATERAL_CELL_INERTIA
    samples: int = 100
    sliding: bool = True

    def __post_init__(self) -> None:
        check_range("amplitude", self.amplitude, 0.0, 1e-3, low_open=True)
        check_range("leg_time", self.leg_time, 0.0, 1e4, low_open=True)
        check_range("settle_time", self.settle_time, 0.0, math.inf)
        check_range("fit_fraction", self.fit_fraction, 0.0, 1.0, low_open=True)
        check_range("cell_inertia", self.cell_inertia, 0.0, math.inf, low_open=True)
        object.__setattr__(self, "samples", check_int("samples", self.samples, 10))


@dataclass
class UnloadReloadResult:
    """Measured and predicted initial slopes (Pa); ``*_ratio`` = measured/predicted (stuck contacts);
    ``E_matrix_sliding``: the prediction with sliding contacts (nan when not asked for)."""

    E_matrix: float
    nu_matrix: float
    E_matrix_sliding: float
    E_unload: float
    E_reload: float
    nu_unload: float
    nu_reload: float
    sigma_lateral: float
    q_over_p: float
    inertia_max: float
    steps: int
    seconds: float
    options: dict
    history: pd.DataFrame = field(repr=False)

    @property
    def E_unload_ratio(self) -> float:
        return self.E_unload / self.E_matrix

    @property
    def E_reload_ratio(self) -> float:
        return self.E_reload / self.E_matrix

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k != "history"}
        d["E_unload_ratio"] = self.E_unload_ratio
        d["E_reload_ratio"] = self.E_reload_ratio
        return d


def _checked_stiffness(C, name: str) -> np.ndarray:
    C = np.asarray(C, dtype=float)
    if C.shape != (6, 6) or not np.all(np.isfinite(C)):
        raise ParameterError(f"{name} must be a finite 6×6 stiffness, not an array of shape {C.shape}")
    return C


def _lateral_stress(packing: Packing) -> tuple[float, float, float]:
    """(σ₃ held, p, q/p) of a state whose axes 2 and 3 carry the same normal stress."""
    s = np.diag(packing.stress())
    lateral = 0.5 * float(s[1] + s[2])
    if not lateral > 0:
        raise ParameterError(f"the state's lateral stress (σ₂ + σ₃)/2 = {lateral:g} Pa must be > 0")
    p = float(s.mean())
    return lateral, p, float((s[0] - lateral) / p)


def _leg(cell: TriaxialCell, direction: float, length: float, opts: UnloadReloadOptions, phase: int) -> None:
    """One half-cosine leg: ε₁ moves by ``direction · length · amplitude``, rate zero at both ends."""
    stroke = length * opts.amplitude
    duration = length * opts.leg_time * cell.tau_i
    dt = cell.p.dt
    n_samples = max(int(round(opts.samples * length)), 10)
    every = max(1, int(round(duration / n_samples / dt)))
    t0 = cell.p.time
    while cell.p.time - t0 < duration:
        t_mid = cell.p.time - t0 + 0.5 * every * dt
        rate = direction * 0.5 * math.pi * stroke / duration * math.sin(math.pi * min(t_mid / duration, 1.0))
        cell.advance(every, rate)
        cell.sample(phase)


def _initial_slopes(
    start: tuple[float, float, float], leg: pd.DataFrame, amplitude: float, fit_fraction: float
) -> tuple[float, float]:
    """dq/dε₁ and −dε_lateral/dε₁ through ``start`` (ε₁, ε_lateral, q), over the first ``fit_fraction``."""
    d1 = leg.eps1.to_numpy() - start[0]
    dlat = 0.5 * (leg.eps2.to_numpy() + leg.eps3.to_numpy()) - start[1]
    dq = leg.q.to_numpy() - start[2]
    keep = np.abs(d1) <= fit_fraction * amplitude
    if keep.sum() < 3:
        return math.nan, math.nan
    return _slope_through_origin(d1[keep], dq[keep]), -_slope_through_origin(d1[keep], dlat[keep])


def unload_reload(
    packing: Packing,
    options: UnloadReloadOptions | None = None,
    *,
    C: np.ndarray | None = None,
    C_sliding: np.ndarray | None = None,
    network: ContactNetwork | None = None,
) -> UnloadReloadResult:
    """Unload and reload the axial strain of ``packing`` (module docstring) and compare the slopes with C.

    ``C``: the state's 6×6 stiffness (Pa, Voigt order) when already known, e.g. from a path stop's
    record; otherwise it is computed (:func:`beadpack.elastic.moduli.moduli`, with ``network``
    passed on); ``C_sliding`` likewise for the sliding prediction (``options.sliding``).  The packing
    is not modified.
    """
    opts = options or UnloadReloadOptions()
    t_start = time.perf_counter()
    lateral, p_mean, q_over_p = _lateral_stress(packing)
    if network is None and (C is None or (opts.sliding and C_sliding is None)):
        network = ContactNetwork.of(packing)  # once, for both matrices
    if C is None:
        C = matrix_moduli(packing, network=network).C
    E_m, nu_m = axis_moduli(_checked_stiffness(C, "C"), 0)
    E_sl = math.nan
    if opts.sliding:
        if C_sliding is None:
            C_sliding = matrix_moduli(packing, StiffnessModel(sliding=True), network=network).C
        E_sl = axis_moduli(_checked_stiffness(C_sliding, "C_sliding"), 0)[0]

    p = packing.copy()
    p.vel[:] = 0.0
    p.omega[:] = 0.0
    cell = TriaxialCell(p, lateral, cell_inertia=opts.cell_inertia)
    hold_every = max(1, int(round(0.02 * cell.tau_i / p.dt)))
    settle_cell(cell, opts.settle_time, hold_every)
    slopes = {}
    start = (0.0, 0.0, 0.0)  # the settle sets the strain origin and q₀ (q is relative to it from here on)
    for phase, (name, direction, length) in enumerate(LEGS, start=1):
        _leg(cell, direction, length, opts, phase)
        leg = cell.frame()
        leg = leg[leg.phase == phase]
        slopes[name] = _initial_slopes(start, leg, opts.amplitude, opts.fit_fraction)
        last = leg.iloc[-1]
        start = (float(last.eps1), 0.5 * float(last.eps2 + last.eps3), float(last.q))
    hist = cell.frame()
    return UnloadReloadResult(
        E_matrix=E_m, nu_matrix=nu_m, E_matrix_sliding=E_sl,
        E_unload=slopes["unload"][0], E_reload=slopes["reload"][0],
        nu_unload=slopes["unload"][1], nu_reload=slopes["reload"][1],
        sigma_lateral=lateral, q_over_p=q_over_p,
        inertia_max=float(cell.imax), steps=int(cell.steps), seconds=time.perf_counter() - t_start,
        options=asdict(opts), history=hist,
    )  # fmt: skip
