"""Control of the periodic rectangular cell (§II, App. C; papers I–II).

The cell lengths ``L_α`` are degrees of freedom.  Each axis is either

* **stress controlled**: a Parrinello–Rahman-like equation drives the diagonal
  Cauchy stress ``σ_αα`` (eq. 1 plus the kinetic term) towards ``Σ_αα``::

      M_α d²L_α/dt² = (Ω / L_α) (σ_αα − Σ_αα) − 2 ζ_c ω_α M_α dL_α/dt

  and the strain rate ``|dL_α/dt| / L_α`` is capped at ``ε̇_max = I_max √(aP/m)``;
* **strain-rate controlled**: ``ε̇_α = −(dL_α/dt)/L_α`` is imposed (shrinking
  strains are positive, §II B).

Cell mass.  ``M_α = Ω m / (L_α² I a)`` is chosen so that a stress imbalance of
order P accelerates the strain rate to the target rate ``I √(aP/m)`` within one
inertial time ``τ_i = √(m/(aP))``: the cell then neither lags behind the grains
nor rattles.  ``ζ_c`` (default 1, critical) damps the cell mode, whose
frequency ``ω_α = √(Ω C_αα / (M_α L_α²))`` is estimated from the affine
(Voigt) stiffness ``C_αα`` of the current contacts.  These choices are ours
(paper I's exact cell mass is not known) and are documented in docs/model.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_range

STRESS = 0
STRAIN_RATE = 1
_MODES = {"stress": STRESS, "strain_rate": STRAIN_RATE}


@dataclass
class CellControl:
    """How each of the three cell lengths evolves.

    ``modes``: per axis ``"stress"`` or ``"strain_rate"``.
    ``stress``: target diagonal stresses Σ_αα (Pa, compression positive).
    ``strain_rate``: imposed ε̇_α (1/s, shrinking positive) on strain-rate axes.
    ``inertia``: target inertia number I; sets the cell mass and the rate cap.
    ``cell_damping``: ζ_c, damping of the cell mode as a fraction of critical.
    ``mass_inertia``: if given, the inertia number that sets the cell mass
    instead of ``inertia`` (a light cell for stress axes that must follow an
    imposed strain rate closely, as the lateral axes of a triaxial test).
    """

    modes: tuple[str, str, str] = ("stress", "stress", "stress")
    stress: np.ndarray = field(default_factory=lambda: np.zeros(3))
    strain_rate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: float = 1e-4
    cell_damping: float = 1.0
    mass_inertia: float | None = None

    def __post_init__(self) -> None:
        self.modes = tuple(self.modes)  # type: ignore[assignment]
        if len(self.modes) != 3 or any(m not in _MODES for m in self.modes):
            raise ParameterError(f"modes = {self.modes!r}: each of the 3 axes must be 'stress' or 'strain_rate'")
        self.stress = np.asarray(self.stress, dtype=np.float64).reshape(3)
        self.strain_rate = np.asarray(self.strain_rate, dtype=np.float64).reshape(3)
        check_range("inertia", self.inertia, 0.0, math.inf, low_open=True)
        check_range("cell_damping", self.cell_damping, 0.0, math.inf)
        if self.mass_inertia is not None:
            check_range("mass_inertia", self.mass_inertia, 0.0, math.inf, low_open=True)
        for a in range(3):
            if self.modes[a] == "stress":
                check_range(f"stress[{a}]", self.stress[a], 0.0, math.inf, low_open=True)
            else:
                check_range(f"strain_rate[{a}]", self.strain_rate[a])

    @classmethod
    def isotropic(cls, pressure: float, inertia: float = 1e-4, **kw) -> CellControl:
        """All three axes under the same stress P."""
        check_range("pressure", pressure, 0.0, math.inf, low_open=True)
        return cls(("stress",) * 3, np.full(3, float(pressure)), np.zeros(3), inertia, **kw)

    @classmethod
    def fixed(cls) -> CellControl:
        """A rigid cell (all strain rates zero)."""
        return cls(("strain_rate",) * 3, np.zeros(3), np.zeros(3), 1.0)

    @classmethod
    def triaxial(cls, axial_rate: float, pressure: float, inertia: float = 1e-4, **kw) -> CellControl:
        """ε̇₁ imposed, σ₂ = σ₃ = P (§VII).  The lateral cell is light (``mass_inertia`` 10 by default)."""
        kw.setdefault("mass_inertia", 10.0)
        check_range("pressure", pressure, 0.0, math.inf, low_open=True)
        return cls(
            ("strain_rate", "stress", "stress"),
            np.array([0.0, pressure, pressure]),
            np.array([axial_rate, 0.0, 0.0]),
            inertia,
            **kw,
        )

    @property
    def mode_codes(self) -> np.ndarray:
        return np.array([_MODES[m] for m in self.modes], dtype=np.int64)

    @property
    def reference_pressure(self) -> float:
        """Pressure that sets the inertial time scale: mean of the stress targets."""
        s = [self.stress[a] for a in range(3) if self.modes[a] == "stress"]
        return float(np.mean(s)) if s else 0.0

    def cell_mass(self, L: np.ndarray, grain_mass: float, diameter: float) -> np.ndarray:
        """M_α = Ω m / (L_α² I a), with I = ``mass_inertia`` when given, else ``inertia``."""
        omega = float(np.prod(L))
        i_m = self.inertia if self.mass_inertia is None else self.mass_inertia
        return omega * grain_mass / (L**2 * i_m * diameter)

    def rate_cap(self, grain_mass: float, diameter: float, pressure: float | None = None) -> float:
        """ε̇_max = I √(aP/m)."""
        p = self.reference_pressure if pressure is None else pressure
        if p <= 0:
            return math.inf
        return self.inertia * math.sqrt(diameter * p / grain_mass)

    def to_dict(self) -> dict:
        return {
            "modes": list(self.modes),
            "stress": self.stress.tolist(),
            "strain_rate": self.strain_rate.tolist(),
            "inertia": self.inertia,
            "cell_damping": self.cell_damping,
            "mass_inertia": self.mass_inertia,
        }
