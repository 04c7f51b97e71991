"""Voigt (affine) upper bounds of the moduli (§IV B, eq. 26; App. D, eqs. D6–D8, D11).

* :func:`voigt_isotropic`: B^Voigt = B^e Z(1/3), G^Voigt = G^e Z(1/3) (eq. 26, isotropic, |r| = a);
* :func:`affine_stiffness`: the affine stiffness tensor (1/Ω) Σ_c Aᵀ 𝒦 A by exact contact sums
  (all six strains), an upper bound of the strain-controlled C;
* :func:`spin_voigt_stiffness`: the same with the optimal uniform spin (D6–D8), a tighter bound;
* :func:`voigt_average`: the isotropic Voigt projection (B, G) of a 6×6 stiffness.

The contact stiffnesses 𝒦 and the strain map A are those of the stiffness matrix
(:mod:`beadpack.elastic.stiffness`).  Polydisperse: the contact sums (``affine_stiffness``,
``spin_voigt_stiffness``) use each contact's branch vector and stiffness and hold for any radii;
``voigt_isotropic`` (eq. 26) is monodisperse only.
"""

from __future__ import annotations

import numpy as np

from beadpack.core.material import GLASS, Material
from beadpack.elastic.effective_medium import effective_medium
from beadpack.elastic.stiffness import _cross_matrix, contact_blocks, strain_map
from beadpack.engine.state import Contacts


def voigt_isotropic(z: float, phi: float, pressure: float, Z_1_3: float, material: Material = GLASS) -> tuple:
    """Eq. (26): B^Voigt = B^e Z(1/3), G^Voigt = G^e Z(1/3) (isotropic, |r| = a): monodisperse only."""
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


def _contact_sum(A: np.ndarray, k: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Σ_m A_mᵀ k_m B_m for stacks A (m, 3, i), k (m, 3, 3), B (m, 3, j): two pairwise contractions, since a
    three-operand einsum loops over all five indices at once (about 10× slower at n = 4000)."""
    kB = np.matmul(k, B)
    return np.tensordot(A, kB, axes=([0, 1], [0, 1]))


def affine_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt (affine) stiffness tensor, 6×6: (1/Ω) Σ_c Aᵀ 𝒦 A (App. D, matrix L of eq. D11, all 6 strains)."""
    A = strain_map(c.branch)
    k = contact_blocks(c.normal, K_N, K_T)
    return _contact_sum(A, k, A) / volume


def spin_voigt_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt estimate with the optimal uniform spin, eqs. (D6)–(D8): L − M N⁻¹ ᵀM, from the contact sums.

    Trial field: affine displacements plus the same rotation ω for every grain;
    the relative displacement of the contact points is then ε·r − r × ω (lever
    arms summing to |r|).  N is singular without tangential stiffness; its
    pseudo-inverse is used (then M = 0).
    """
    A = strain_map(c.branch)
    k = contact_blocks(c.normal, K_N, K_T)
    X = -_cross_matrix(c.branch)  # -[r]×: the relative motion −r × ω
    kA, kX = np.matmul(k, A), np.matmul(k, X)
    L = np.tensordot(A, kA, axes=([0, 1], [0, 1]))
    M = np.tensordot(A, kX, axes=([0, 1], [0, 1]))
    N = np.tensordot(X, kX, axes=([0, 1], [0, 1]))
    return (L - M @ np.linalg.pinv(N, rcond=1e-12) @ M.T) / volume
