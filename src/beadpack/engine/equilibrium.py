"""Mechanical equilibrium criteria (paper I, recalled; see docs/model.md).

A state is equilibrated when, on the non-rattler grains,

1. every net force is below ``force_tol · a² P``;
2. every net torque is below ``torque_tol · a³ P``;
3. every stress-controlled σ_αα is within ``stress_tol · P`` of its target;
4. the kinetic energy per grain is below ``kinetic_tol · P a³``.

Defaults 1e-4, 1e-4, 1e-4, 1e-8 (``docs/model.md`` explains the choice).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from beadpack.core.validate import check_range
from beadpack.engine.cell import STRESS, CellControl
from beadpack.engine.geometry import net_force_torque
from beadpack.engine.network import rattlers
from beadpack.engine.state import Contacts, Packing


@dataclass(frozen=True)
class EquilibriumCriteria:
    """Tolerances of the four equilibrium criteria, in the reduced units above."""

    force_tol: float = 1e-4
    torque_tol: float = 1e-4
    stress_tol: float = 1e-4
    kinetic_tol: float = 1e-8

    def __post_init__(self) -> None:
        for k, v in asdict(self).items():
            check_range(k, v, 0.0, math.inf, low_open=True)

    def scaled(self, factor: float) -> EquilibriumCriteria:
        """Every tolerance multiplied by ``factor`` (a loose stage before a full equilibration)."""
        return EquilibriumCriteria(**{k: factor * v for k, v in asdict(self).items()})


@dataclass
class EquilibriumReport:
    """How far a state is from each criterion (each value / its tolerance ≤ 1 passes)."""

    force: float  # max |F_i| / (a² P) on non-rattlers
    torque: float  # max |Γ_i| / (a³ P)
    stress: float  # max |σ_αα − Σ_αα| / P on stress-controlled axes
    kinetic: float  # kinetic energy per non-rattler / (P a³)
    criteria: EquilibriumCriteria
    n_rattlers: int
    pressure: float

    @property
    def ratios(self) -> dict:
        c = self.criteria
        return {
            "force": self.force / c.force_tol,
            "torque": self.torque / c.torque_tol,
            "stress": self.stress / c.stress_tol,
            "kinetic": self.kinetic / c.kinetic_tol,
        }

    @property
    def ok(self) -> bool:
        return all(r <= 1.0 for r in self.ratios.values())

    def to_dict(self) -> dict:
        return {
            "force": self.force,
            "torque": self.torque,
            "stress": self.stress,
            "kinetic": self.kinetic,
            "ok": self.ok,
            "n_rattlers": self.n_rattlers,
            "pressure": self.pressure,
            "criteria": asdict(self.criteria),
        }

    def __str__(self) -> str:
        r = self.ratios
        parts = [f"{k} {getattr(self, k):.2e} ({r[k]:.2g}x tol)" for k in ("force", "torque", "stress", "kinetic")]
        return ("equilibrated: " if self.ok else "not equilibrated: ") + ", ".join(parts)


def net_forces(p: Packing, contacts: Contacts | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Net contact force and torque on each grain from the elastic contact forces
    (:func:`beadpack.engine.geometry.net_force_torque` of every overlapping pair; ``contacts``: this state's
    ``p.contacts(include_zero_force=True)`` when the caller has it already)."""
    c = p.contacts(include_zero_force=True) if contacts is None else contacts
    return net_force_torque(c, p.n)


def equilibrium_report(
    p: Packing,
    control: CellControl | None = None,
    criteria: EquilibriumCriteria | None = None,
    *,
    contacts: Contacts | None = None,
) -> EquilibriumReport:
    """Measure the four criteria on a state (rattlers excluded).

    ``contacts``: this state's ``p.contacts(include_zero_force=True)`` when the caller has it already (the
    time loop's refresh at the same step); the report is the same bit for bit, from one contact list
    instead of three.
    """
    criteria = criteria or EquilibriumCriteria()
    c_all = p.contacts(include_zero_force=True) if contacts is None else contacts
    c = c_all.loaded()  # what p.contacts() returns
    ratt = rattlers(c, p.n, frictional=p.law.mu > 0)
    keep = ~ratt
    sig = p.stress(contacts=c)
    pr_now = float(np.trace(sig) / 3.0)
    if control is not None and control.reference_pressure > 0:
        pr = control.reference_pressure
    else:
        pr = max(pr_now, 1e-300)
    a = p.diameter
    f, t = net_forces(p, c_all)
    fmax = float(np.linalg.norm(f[keep], axis=1).max()) if keep.any() else 0.0
    tmax = float(np.linalg.norm(t[keep], axis=1).max()) if keep.any() else 0.0
    serr = 0.0
    if control is not None:
        codes = control.mode_codes
        for ax in range(3):
            if codes[ax] == STRESS:
                serr = max(serr, abs(sig[ax, ax] - control.stress[ax]) / pr)
    m = p.dynamic_mass  # the kinetic energy of the dynamics (density-scaled where mass_floor > 0)
    ke = 0.5 * (m * np.sum(p.vel**2, axis=1)) + 0.5 * p.dynamic_inertia * np.sum(p.omega**2, axis=1)
    keep_ke = keep
    if p.law.mu > 0 and len(c):
        # A frictional grain with 2 contacts has a zero mode (a rigid rotation about the line through
        # its contact points, the floppy mode that the stiffness matrix removes): no force opposes it
        # and no damping acts on it, so kinetic energy caught in it never decays.  It carries no force,
        # so such grains are left out of the kinetic criterion (their forces and torques still count).
        loaded = c.N > 0
        k = np.bincount(c.i[loaded], minlength=p.n) + np.bincount(c.j[loaded], minlength=p.n)
        keep_ke = keep & (k >= 3)
    kmean = float(ke[keep_ke].mean()) if keep_ke.any() else 0.0
    return EquilibriumReport(
        force=fmax / (a * a * pr),
        torque=tmax / (a**3 * pr),
        stress=serr,
        kinetic=kmean / (pr * a**3),
        criteria=criteria,
        n_rattlers=int(ratt.sum()),
        pressure=pr_now,
    )
