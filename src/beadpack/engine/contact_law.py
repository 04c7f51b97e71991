"""The parameters of the contact law that are not material constants (§II A, App. A): the friction
coefficient μ and the normal viscous damping ζ (a fraction of critical).  The law itself is in
:mod:`beadpack.engine.pair_kernel` (its Hertz part in :mod:`beadpack.engine.hertz`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from beadpack.core.validate import check_range

#: default damping, as a fraction of the critical normal damping (papers I–II,
#: recalled value; see docs/model.md).
DEFAULT_ZETA = 0.98


@dataclass(frozen=True)
class ContactLaw:
    """Parameters of the contact law that are not material constants.

    ``mu`` may be ``0`` (frictionless), finite, or ``math.inf`` (no sliding).
    ``zeta`` is the normal viscous damping as a fraction of critical.  With ``mu = 0`` there is no
    tangential force at all.
    """

    mu: float = 0.3
    zeta: float = DEFAULT_ZETA

    def __post_init__(self) -> None:
        check_range("mu", self.mu, 0.0, math.inf, allow_inf=True)
        check_range("zeta", self.zeta, 0.0, math.inf)

    def to_dict(self) -> dict:
        return asdict(self)


def mu_code(mu: float) -> float:
    """The kernel's encoding of μ: infinite friction is passed as -1."""
    return -1.0 if math.isinf(mu) else float(mu)
