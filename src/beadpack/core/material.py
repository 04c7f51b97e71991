"""Material constants and the paper's dimensionless groups.

beadpack computes in SI units throughout (Pa, m, kg, s); there are no hidden
reduced units.  This module is the one place where the paper's dimensionless
forms are defined:

* ``E_tilde = E / (1 - nu**2)``                       (§II A)
* ``kappa = (E_tilde / P) ** (2/3)``                  (§II A)
* ``alpha_T = K_T / K_N = (2 - 2 nu) / (2 - nu)``     (eq. 4)
* reduced moduli ``b_r = B / (E_tilde**(2/3) P**(1/3))``, same for ``g_r`` (eq. 25)
* inertia number ``I = eps_dot * sqrt(m / (a P))``    (§VII)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from beadpack.core.validate import check_range

#: default bead diameter (m).  Results stated in the paper's reduced form do not
#: depend on it; 1 mm is a typical glass-bead size.
DEFAULT_DIAMETER = 1.0e-3


@dataclass(frozen=True)
class Material:
    """Elastic solid the beads are made of.  Glass by default (§II A)."""

    E: float = 70.0e9
    nu: float = 0.3
    rho: float = 2500.0

    def __post_init__(self) -> None:
        check_range("E", self.E, 0.0, math.inf, low_open=True)
        check_range("nu", self.nu, -1.0, 0.5, low_open=True, high_open=True)
        check_range("rho", self.rho, 0.0, math.inf, low_open=True)

    @property
    def E_tilde(self) -> float:
        """Plane-strain modulus Ẽ = E/(1−ν²)."""
        return self.E / (1.0 - self.nu**2)

    @property
    def alpha_T(self) -> float:
        """Stiffness ratio K_T/K_N of the simplified Mindlin law (eq. 4)."""
        return (2.0 - 2.0 * self.nu) / (2.0 - self.nu)

    def kappa(self, pressure: float) -> float:
        """Stiffness number κ = (Ẽ/P)^(2/3) (§II A)."""
        check_range("pressure", pressure, 0.0, math.inf, low_open=True)
        return (self.E_tilde / pressure) ** (2.0 / 3.0)

    def pressure_from_kappa(self, kappa: float) -> float:
        check_range("kappa", kappa, 0.0, math.inf, low_open=True)
        return self.E_tilde / kappa**1.5

    def grain_mass(self, diameter: float) -> float:
        return self.rho * math.pi * diameter**3 / 6.0

    def modulus_unit(self, pressure: float) -> float:
        """Ẽ^(2/3) P^(1/3), the unit of the reduced moduli b_r, g_r (eq. 25)."""
        return self.E_tilde ** (2.0 / 3.0) * pressure ** (1.0 / 3.0)

    def to_dict(self) -> dict:
        return asdict(self)


GLASS = Material()


def inertia_number(strain_rate: float, mass: float, diameter: float, pressure: float) -> float:
    """I = ε̇ √(m/(aP)) (§VII)."""
    return abs(strain_rate) * math.sqrt(mass / (diameter * pressure))


def strain_rate_for_inertia(inertia: float, mass: float, diameter: float, pressure: float) -> float:
    """Inverse of :func:`inertia_number`."""
    return inertia * math.sqrt(diameter * pressure / mass)


def inertial_time(mass: float, diameter: float, pressure: float) -> float:
    """τ_i = √(m/(aP)), the time unit of the inertia number."""
    return math.sqrt(mass / (diameter * pressure))
