"""TODO docstring (analysis)."""

from __future__ import annotations

import math

import numpy as np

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
