"""TODO docstring (estimates)."""

from __future__ import annotations

import numpy as np

from beadpack.core.material import GLASS, Material
from beadpack.elastic.effective_medium import effective_medium
from beadpack.engine.state import Contacts


def voigt_isotropic(z: float, phi: float, pressure: float, Z_1_3: float, material: Material = GLASS) -> tuple:
    """Eq. (26): B^Voigt = B^e Z(1/3), G^Voigt = G^e Z(1/3) (isotropic, |r| = a)."""
    d = effective_medium(z, phi, pressure, material)
    return d["B_e"] * Z_1_3, d["G_e"] * Z_1_3


def voigt_average(C: np.ndarray) -> tuple[float, float]:
    """Isotropic Voigt projection of a 6×6 stiffness (engineering shears): (B, G)."""
    C = np.asarray(C, float)
    B = float(C[:3, :3].sum() / 9.0)
    G = float((np.trace(C[:3, :3]) - (C[0, 1] + C[0, 2] + C[1, 2]) + 3.0 * np.trace(C[3:, 3:])) / 15.0)
    return B, G


# ---------------------------------------------------------------------------
# contact sums
# ---------------------------------------------------------------------------


def _strain_operator(branch: np.ndarray) -> np.ndarray:
    """(m, 3, 6): affine relative displacement ε·r for a Voigt strain (engineering shears)."""
    r = branch
    m = r.shape[0]
    A = np.zeros((m, 3, 6))
    for a in range(3):
        A[:, a, a] = r[:, a]
    # (23): ε_23 = γ/2 → (ε r)_2 = γ r3/2, (ε r)_3 = γ r2/2, and likewise
    for col, (p, q) in ((3, (1, 2)), (4, (0, 2)), (5, (0, 1))):
        A[:, p, col] = 0.5 * r[:, q]
        A[:, q, col] = 0.5 * r[:, p]
    return A


def _contact_k(c: Contacts, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    nn = c.normal[:, :, None] * c.normal[:, None, :]
    return K_N[:, None, None] * nn + K_T[:, None, None] * (np.eye(3) - nn)


def affine_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt (affine) stiffness tensor, 6×6: (1/Ω) Σ_c Aᵀ 𝒦 A (App. D, matrix L of eq. D11, all 6 strains)."""
    A = _strain_operator(c.branch)
    k = _contact_k(c, K_N, K_T)
    return np.einsum("mai,mab,mbj->ij", A, k, A) / volume


def spin_voigt_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt estimate with the optimal uniform spin, eqs. (D6)–(D8): L − M N⁻¹ ᵀM, from the contact sums.

    Trial field: affine displacements plus the same rotation ω for every grain;
    the relative displacement of the contact points is then ε·r − r × ω (lever
    arms summing to |r|).  N is singular without tangential stiffness; its
    pseudo-inverse is used (then M = 0).
    """
    A = _strain_operator(c.branch)
    k = _contact_k(c, K_N, K_T)
    X = np.zeros((len(c), 3, 3))  # -[r]×
    r = c.branch
    X[:, 0, 1] = r[:, 2]
    X[:, 0, 2] = -r[:, 1]
    X[:, 1, 0] = -r[:, 2]
    X[:, 1, 2] = r[:, 0]
    X[:, 2, 0] = r[:, 1]
    X[:, 2, 1] = -r[:, 0]
    L = np.einsum("mai,mab,mbj->ij", A, k, A)
    M = np.einsum("mai,mab,mbj->ij", A, k, X)
    N = np.einsum("mai,mab,mbj->ij", X, k, X)
    return (L - M @ np.linalg.pinv(N, rcond=1e-12) @ M.T) / volume
