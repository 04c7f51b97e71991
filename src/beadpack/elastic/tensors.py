"""Voigt-notation tensors: rotation of a 6×6 stiffness, and the per-direction readings of C and S (§II C, eq. D4).

Voigt order 11, 22, 33, 23, 13, 12 with engineering shear strains (C44 = G for an isotropic medium).
"""

from __future__ import annotations

import numpy as np

from beadpack.elastic.stiffness import _VOIGT_PAIRS

# ---------------------------------------------------------------------------
# Voigt-notation helpers
# ---------------------------------------------------------------------------


def _bond_matrix(R: np.ndarray) -> np.ndarray:
    """6×6 matrix M with C' = M C Mᵀ for stresses/stiffness in Voigt notation under rotation R."""
    M = np.zeros((6, 6))
    for I, (i, j) in enumerate(_VOIGT_PAIRS):
        for J, (k, l) in enumerate(_VOIGT_PAIRS):
            if J < 3:
                M[I, J] = R[i, k] * R[j, l]
            else:
                M[I, J] = R[i, k] * R[j, l] + R[i, l] * R[j, k]
    return M


def rotate_voigt_stiffness(C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stiffness (Voigt, engineering shears) of the medium rotated by the orthogonal matrix R."""
    M = _bond_matrix(np.asarray(R, float))
    return M @ C @ M.T


def _per_direction(C: np.ndarray, S: np.ndarray) -> dict:
    pairs = ((0, 1), (1, 2), (0, 2))
    E_a = 1.0 / np.diag(S)[:3]
    nu_ab = np.full((3, 3), np.nan)
    for a in range(3):
        for b in range(3):
            if a != b:
                nu_ab[a, b] = -S[a, b] / S[a, a]  # lateral strain b under uniaxial stress a
    G_dev = np.array([1.0 / (S[a, a] + S[b, b] - 2.0 * S[a, b]) for a, b in pairs])  # eq. D4
    G_shear_S = 1.0 / np.diag(S)[3:]
    C_prime = np.array([(C[a, a] + C[b, b] - 2.0 * C[a, b]) / 4.0 for a, b in pairs])
    C44 = np.diag(C)[3:].copy()
    iso = float(abs(C44.mean() - C_prime.mean()) / C44.mean())
    return {
        "E_alpha": E_a,
        "nu_alpha_beta": nu_ab,
        "G_dev_pairs": G_dev,  # deviatoric stress tests (q, -q, 0): pairs 12, 23, 13
        "G_shear": G_shear_S,  # 1/S44, 1/S55, 1/S66
        "C_prime_pairs": C_prime,  # (C_aa + C_bb - 2 C_ab)/4, pairs 12, 23, 13
        "C44_66": C44,
        "isotropy_defect": iso,
    }


def _paper_style(C: np.ndarray) -> dict:
    """The paper's own reading (§II C): diagonal stresses only, no shear of the cell."""
    S3 = np.linalg.inv(C[:3, :3])
    E = float(np.mean(1.0 / np.diag(S3)))
    nus = [-S3[a, b] / S3[a, a] for a in range(3) for b in range(3) if a != b]
    nu = float(np.mean(nus))
    return {
        "E_paper": E,
        "nu_paper": nu,
        "B_paper": E / (3.0 * (1.0 - 2.0 * nu)),
        "G_paper": E / (2.0 * (1.0 + nu)),
    }
