"""The contact network of a state, computed once and passed on (paper I, §II C of paper III).

:class:`ContactNetwork` holds what every later stage derives from the contacts of one
:class:`~beadpack.engine.state.Packing`: the contacts themselves (``Packing.contacts()``), the
force-carrying ones (``N > force_tol``), the rattler mask (found iteratively, :func:`rattlers`),
the backbone contacts between two non-rattlers, each grain's backbone contact count, the backbone
grains and their local numbering, and the divalent grains (exactly 2 backbone contacts: the
floppy rotations of the stiffness matrix, paper III App. B, and the x₂ of eq. 20).  Build it
with :meth:`ContactNetwork.of` and hand it to ``analyse``, ``state_statistics``, ``estimates``,
``assemble``, ``equilibrium_imbalance`` and ``moduli`` (their ``network=`` argument), so that the
contacts and the rattlers of a state are found once.

Also here, as functions of a :class:`~beadpack.engine.state.Contacts` record: the rattler and
backbone rules, the contact stress Σ f⊗r/Ω (eq. 1 without the kinetic term), and the friction
mobilization |T|/(μN) with its statistics (§II C, App. A); :func:`mobilized_fraction` is the one
definition of the mobilized fraction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_range
from beadpack.engine.state import Contacts, Packing

#: a contact is counted as sliding when ``|T| >= mu N (1 - SLIDING_RTOL)``
SLIDING_RTOL = 1e-9


# ---------------------------------------------------------------------------
# rattlers and the backbone
# ---------------------------------------------------------------------------


def rattlers(contacts: Contacts, n: int, frictional: bool = True, force_tol: float = 0.0) -> np.ndarray:
    """Boolean mask of rattlers, found iteratively (paper I; §II C).

    A grain with fewer than 2 force-carrying contacts (fewer than 4 without
    friction) cannot carry force in equilibrium: it is a rattler, its contacts
    are discarded, and the count is repeated until nothing changes.
    ``force_tol`` (N) discards contacts whose normal force is at most that.
    """
    kmin = 2 if frictional else 4
    active = contacts.N > force_tol
    ci = contacts.i[active]
    cj = contacts.j[active]
    alive = np.ones(ci.shape[0], dtype=bool)
    ratt = np.zeros(n, dtype=bool)
    while True:
        counts = np.bincount(ci[alive], minlength=n) + np.bincount(cj[alive], minlength=n)
        new = (counts < kmin) & ~ratt
        if not new.any():
            break
        ratt |= new
        alive &= ~(ratt[ci] | ratt[cj])
    return ratt


def backbone_contacts(contacts: Contacts, ratt: np.ndarray, force_tol: float = 0.0) -> Contacts:
    """Contacts between non-rattlers that carry force."""
    keep = (contacts.N > force_tol) & ~ratt[contacts.i] & ~ratt[contacts.j]
    return contacts.subset(keep)


def is_frictional(packing: Packing) -> bool:
    """True when the packing's contact law has friction (μ > 0): selects the rattler rule and H formula."""
    return bool(packing.law.mu > 0.0)


def contact_counts(contacts: Contacts, n: int) -> np.ndarray:
    """Number of contacts of each grain (int array of length n)."""
    return np.bincount(contacts.i, minlength=n) + np.bincount(contacts.j, minlength=n)


# ---------------------------------------------------------------------------
# the network of one state
# ---------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    a.flags.writeable = False
    return a


def _frozen_contacts(c: Contacts) -> Contacts:
    for k in c.__dataclass_fields__:
        _frozen(getattr(c, k))
    return c


@dataclass(frozen=True, eq=False)
class ContactNetwork:
    """The contacts, rattlers and backbone of one state, built once by :meth:`of` (arrays read-only).

    ``n`` grains; ``frictional``: the rattler rule used (a grain needs 2 force-carrying contacts,
    4 without friction); ``force_tol`` (N): contacts with ``N <= force_tol`` carry no force;
    ``contacts``: every contact with N > 0 (``Packing.contacts()``: the stress and the
    equilibrium use these); ``carrying``: those with N > force_tol (the same object when
    force_tol = 0); ``rattlers``: (n,) bool mask; ``backbone``: carrying contacts between two
    non-rattlers; ``counts``: (n,) backbone contacts of each grain (0 for a rattler);
    ``grains``: packing indices of the non-rattlers, ascending; ``grain_index``: (n,) packing
    index → position in ``grains`` (-1 for a rattler).
    """

    n: int
    frictional: bool
    force_tol: float
    contacts: Contacts
    carrying: Contacts
    rattlers: np.ndarray
    backbone: Contacts
    counts: np.ndarray
    grains: np.ndarray
    grain_index: np.ndarray

    @classmethod
    def of(cls, packing: Packing, *, frictional: bool | None = None, force_tol: float = 0.0) -> ContactNetwork:
        """The network of ``packing``: one ``Packing.contacts()`` call and one rattler search.

        ``frictional`` defaults to the packing's law (μ > 0, :func:`is_frictional`); the moduli
        pass ``not frictionless`` (A00 uses the frictionless rule on a frictional state).
        """
        if frictional is not None and not isinstance(frictional, (bool, np.bool_)):
            raise ParameterError(f"frictional = {frictional!r} must be true, false or None")
        force_tol = check_range("force_tol", force_tol, 0.0, math.inf)
        fr = is_frictional(packing) if frictional is None else bool(frictional)
        n = packing.n
        allc = packing.contacts()
        carrying = allc if force_tol == 0.0 else allc.subset(allc.N > force_tol)
        ratt = rattlers(carrying, n, frictional=fr, force_tol=force_tol)
        back = backbone_contacts(carrying, ratt, force_tol=force_tol)
        grains = np.flatnonzero(~ratt)
        gidx = -np.ones(n, np.int64)
        gidx[grains] = np.arange(grains.size)
        for c in (allc, carrying, back):
            _frozen_contacts(c)
        return cls(
            n=n,
            frictional=fr,
            force_tol=force_tol,
            contacts=allc,
            carrying=carrying,
            rattlers=_frozen(ratt),
            backbone=back,
            counts=_frozen(contact_counts(back, n)),
            grains=_frozen(grains),
            grain_index=_frozen(gidx),
        )

    @property
    def n_rattlers(self) -> int:
        return int(self.n - self.grains.size)

    @property
    def n_backbone(self) -> int:
        """Number of non-rattler grains."""
        return int(self.grains.size)

    @property
    def divalent(self) -> np.ndarray:
        """Packing indices of the grains with exactly 2 backbone contacts (ascending).

        With friction each has one floppy mode, the rotation about the line through its two
        contact points, which the stiffness matrix removes (App. B); their fraction is x₂ (eq. 20).
        """
        return np.flatnonzero(self.counts == 2)

    def check(self, packing: Packing, *, frictional: bool | None = None, name: str = "network") -> ContactNetwork:
        """``self`` if it can be the network of ``packing`` (same grain count, and rattler rule when given)."""
        if self.n != packing.n:
            raise ParameterError(f"{name} has {self.n} grains but the packing has {packing.n}: not its network")
        if frictional is not None and bool(frictional) != self.frictional:
            want = "frictional (< 2 contacts)" if frictional else "frictionless (< 4 contacts)"
            raise ParameterError(
                f"{name} was built with frictional = {self.frictional}; this computation needs the {want} "
                f"rattler rule: build it with ContactNetwork.of(packing, frictional={bool(frictional)})"
            )
        return self


def network_of(packing: Packing, network: ContactNetwork | None, *, frictional: bool | None = None) -> ContactNetwork:
    """``network`` checked against ``packing`` (see :meth:`ContactNetwork.check`), or a new one built from it."""
    if network is None:
        return ContactNetwork.of(packing, frictional=frictional)
    if not isinstance(network, ContactNetwork):
        raise ParameterError(f"network = {network!r} is not a ContactNetwork (build one with ContactNetwork.of)")
    return network.check(packing, frictional=frictional)


# ---------------------------------------------------------------------------
# friction mobilization (§II C, App. A)
# ---------------------------------------------------------------------------


def mobilization(contacts: Contacts, mu: float) -> np.ndarray:
    """|T| / (μ N) of each contact: nan for μ = 0 (no friction), 0 for μ = ∞."""
    check_range("mu", mu, 0.0, math.inf, allow_inf=True)
    m = len(contacts)
    if mu == 0.0:
        return np.full(m, np.nan)
    if math.isinf(mu):
        return np.zeros(m)
    t = np.linalg.norm(contacts.T, axis=1) if m else np.zeros(0)
    cap = mu * contacts.N
    return np.divide(t, cap, out=np.zeros(m), where=cap > 0.0)


def mobilized_fraction(contacts: Contacts, mu: float, threshold: float = 0.99) -> float:
    """Fraction of contacts with |T|/(μN) > threshold (nan for μ = 0 or no contact, 0 for μ = ∞)."""
    r = mobilization(contacts, mu)
    if r.size == 0 or mu == 0.0:
        return math.nan
    return float(np.mean(r > threshold))


def mobilization_histogram(contacts: Contacts, mu: float, bins: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Histogram of |T|/(μN) on [0, 1]: ``edges`` (bins+1) and the fraction of contacts in each bin.

    Values at exactly 1 fall in the last bin.  μ = 0 or no contact gives nan fractions.
    """
    check_range("bins", bins, 1, math.inf)
    edges = np.linspace(0.0, 1.0, int(bins) + 1)
    r = mobilization(contacts, mu)
    if r.size == 0 or mu == 0.0:
        return edges, np.full(int(bins), np.nan)
    counts, _ = np.histogram(np.minimum(r, 1.0), bins=edges)
    return edges, counts / r.size


def sliding_count(contacts: Contacts, mu: float, rtol: float = SLIDING_RTOL) -> int:
    """Number of contacts at the Coulomb limit, |T| >= μN (1 - rtol); 0 for μ = 0 or ∞.

    In an equilibrated state it is 0 (§II C): Coulomb holds as a strict inequality.
    """
    check_range("mu", mu, 0.0, math.inf, allow_inf=True)
    if mu == 0.0 or math.isinf(mu) or len(contacts) == 0:
        return 0
    t = np.linalg.norm(contacts.T, axis=1)
    return int(np.count_nonzero((contacts.N > 0.0) & (t >= mu * contacts.N * (1.0 - rtol))))
