"""TODO docstring (contact)."""

from __future__ import annotations

import numpy as np

# ---------------------------------------------------------------------------
# scalar helpers (also used by the tests and by elasticity)
# ---------------------------------------------------------------------------


def effective_radius(r1, r2):
    """R* = R1 R2 / (R1 + R2)."""
    return r1 * r2 / (r1 + r2)


def hertz_force(h, r_star, e_tilde):
    """Hertz normal force for overlap h ≥ 0: N = (2/3) Ẽ √R* h^{3/2} (E* = Ẽ/2)."""
    h = np.maximum(h, 0.0)
    return (2.0 / 3.0) * e_tilde * np.sqrt(r_star) * h**1.5


def hertz_stiffness(h, r_star, e_tilde):
    """K_N = dN/dh = Ẽ √(R* h) (eq. 3)."""
    h = np.maximum(h, 0.0)
    return e_tilde * np.sqrt(r_star * h)


def hertz_stiffness_from_force(N, r_star, e_tilde):
    """K_N as a function of N (eq. 3): K_N = (3 R*)^{1/3} Ẽ^{2/3} N^{1/3} / 2^{1/3}.

    For equal spheres (R* = a/4) this is (3^{1/3}/2) Ẽ^{2/3} a^{1/3} N^{1/3}.
    """
    N = np.maximum(N, 0.0)
    return (1.5 * r_star) ** (1.0 / 3.0) * e_tilde ** (2.0 / 3.0) * N ** (1.0 / 3.0)


def hertz_overlap_from_force(N, r_star, e_tilde):
    """Inverse of :func:`hertz_force`."""
    N = np.maximum(N, 0.0)
    return (1.5 * N / (e_tilde * np.sqrt(r_star))) ** (2.0 / 3.0)


def hertz_energy(h, r_star, e_tilde):
    """Elastic energy of a Hertz contact, (2/5) N h."""
    return 0.4 * hertz_force(h, r_star, e_tilde) * np.maximum(h, 0.0)
