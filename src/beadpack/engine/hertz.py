"""The Hertz law of the normal contact (§II A, eq. 3), the one place it is written.

For two spheres of radii R_i, R_j with overlap h ≥ 0, ``R* = R_i R_j/(R_i+R_j)`` and ``Ẽ = E/(1−ν²)``::

    N = (2/3) Ẽ √R* h^{3/2},    K_N = dN/dh = Ẽ √(R* h) = (3/2) N / h

(for equal spheres of diameter a, ``N = (Ẽ √a / 3) h^{3/2}``).  Polydisperse: every function takes the
R* of each contact, so the law holds for any radii; only the "equal spheres" forms quoted (R* = a/4) are
monodisperse.  The numpy functions take arrays and clip
h at 0; the ``*_1`` functions are their jitted scalar twins for the numba kernels (h > 0 there), inlined so
that each kernel performs exactly the floating-point operations written here.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# ---------------------------------------------------------------------------
# arrays (analysis, elasticity, protocols)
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


# ---------------------------------------------------------------------------
# scalars (numba kernels)
# ---------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def hertz_stiffness_1(h, r_star, e_tilde):
    """Scalar K_N = Ẽ √(R* h) for h > 0."""
    return e_tilde * math.sqrt(r_star * h)


@nb.njit(cache=True, inline="always")
def hertz_force_from_stiffness_1(k_n, h):
    """Scalar N = (2/3) K_N h, for a kernel that needs both K_N and N."""
    return (2.0 / 3.0) * k_n * h


@nb.njit(cache=True, inline="always")
def hertz_force_1(h, r_star, e_tilde):
    """Scalar N = (2/3) Ẽ √(R* h) h for h > 0, for a kernel that needs N only."""
    return (2.0 / 3.0) * e_tilde * math.sqrt(r_star * h) * h


@nb.njit(cache=True, inline="always")
def hertz_energy_from_force_1(n, h):
    """Scalar elastic energy ∫ N dh = (2/5) N h of a contact at overlap h with Hertz force N."""
    return 0.4 * n * h


def hertz_impact_overlap(v, m_star, r_star, e_tilde):
    """Peak overlap of a head-on Hertz collision at relative speed v (reduced mass m*):
    ``h = (15 m* v² / (16 E* √R*))^{2/5}`` with E* = Ẽ/2 (scalars)."""
    return (15.0 * m_star * v**2 / (16.0 * 0.5 * e_tilde * math.sqrt(r_star))) ** 0.4
