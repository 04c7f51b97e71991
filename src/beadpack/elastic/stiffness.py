"""The two factors of K = ᵀG 𝒦 G (eq. 14): the rigidity matrix G and the contact stiffnesses 𝒦.

* :func:`rigidity_matrix`: G of eqs. (7)–(9), the relative displacement δu_c of every contact
  from the grain displacements ũ, rotations R Δθ and the cell strain (Voigt, engineering shears;
  :func:`strain_map` is its strain block ε·r_c), with the lever arms of
  :func:`beadpack.engine.geometry.lever_arms`; per contact, :func:`rigidity_blocks`;
* :func:`contact_stiffness_blocks`: 𝒦_c = K_N nn + K_T (1 − nn) (eq. 6), K_N and K_T from the
  Hertz–Mindlin law of the contacts (eqs. 3–4, :mod:`beadpack.engine.hertz`), with the variants
  of a :class:`~beadpack.elastic.options.StiffnessModel` (A00: K_T = 0; eq. A3: slip).

:mod:`beadpack.elastic.assembly` multiplies them.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from beadpack.core.errors import ParameterError
from beadpack.elastic.options import StiffnessModel
from beadpack.engine.geometry import lever_arms
from beadpack.engine.state import Contacts

VOIGT_LABELS = ("11", "22", "33", "23", "13", "12")
_VOIGT_PAIRS = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


# ---------------------------------------------------------------------------
# geometry of the contacts
# ---------------------------------------------------------------------------


def strain_map(branch: np.ndarray) -> np.ndarray:
    """A_c (m, 3, 6): the affine part ε·r_c of eq. (8) for a Voigt strain vector (engineering shears)."""
    m = branch.shape[0]
    A = np.zeros((m, 3, 6))
    r1, r2, r3 = branch[:, 0], branch[:, 1], branch[:, 2]
    A[:, 0, 0] = r1
    A[:, 1, 1] = r2
    A[:, 2, 2] = r3
    A[:, 1, 3] = 0.5 * r3
    A[:, 2, 3] = 0.5 * r2
    A[:, 0, 4] = 0.5 * r3
    A[:, 2, 4] = 0.5 * r1
    A[:, 0, 5] = 0.5 * r2
    A[:, 1, 5] = 0.5 * r1
    return A


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """[v]× (m, 3, 3) with [v]× w = v × w."""
    m = v.shape[0]
    X = np.zeros((m, 3, 3))
    X[:, 0, 1] = -v[:, 2]
    X[:, 0, 2] = v[:, 1]
    X[:, 1, 0] = v[:, 2]
    X[:, 1, 2] = -v[:, 0]
    X[:, 2, 0] = -v[:, 1]
    X[:, 2, 1] = v[:, 0]
    return X


def _tangent_frame(normal: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit t1 along T (any tangent direction where T = 0) and t2 = n × t1."""
    tn = np.linalg.norm(T, axis=1)
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    alt = np.cross(normal, helper)
    alt /= np.linalg.norm(alt, axis=1)[:, None]
    t1 = np.where((tn > 0)[:, None], T / np.where(tn > 0, tn, 1.0)[:, None], alt)
    t2 = np.cross(normal, t1)
    return t1, t2


def rigidity_blocks(c: Contacts, rotations: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The two (m, 3, nd) blocks A_i, A_j of each contact's row of G (eqs. 7–9).

    δu_c = A_i (ũ_i, R_iΔθ_i) + A_j (ũ_j, R_jΔθ_j), with ``A_i = [1, −(l_i/R_i)[n]×]`` and
    ``A_j = [−1, −(l_j/R_j)[n]×]``, the lever arms from :func:`beadpack.engine.geometry.lever_arms`;
    nd = 6, or 3 (translations only) without rotations.
    """
    m = len(c)
    nd = 6 if rotations else 3
    A_i = np.zeros((m, 3, nd))
    A_j = np.zeros((m, 3, nd))
    A_i[:, :, :3] = np.eye(3)
    A_j[:, :, :3] = -np.eye(3)
    if rotations:
        d, li, lj = lever_arms(c)
        X = _cross_matrix(c.normal)  # δu ∋ -(l/R) [n]× w
        A_i[:, :, 3:] = -(li / c.r_i)[:, None, None] * X
        A_j[:, :, 3:] = -(lj / c.r_j)[:, None, None] * X
    return A_i, A_j


def _contact_grains(c: Contacts, grain_index: np.ndarray, fn: str) -> tuple[np.ndarray, np.ndarray]:
    pi = grain_index[c.i]
    pj = grain_index[c.j]
    if len(c) and (pi.min() < 0 or pj.min() < 0):
        raise ParameterError(f"{fn}: a contact touches a grain without index (rattler?)")
    return pi, pj


def rigidity_matrix(
    c: Contacts, grain_index: np.ndarray, n_grains: int, rotations: bool = True
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rigidity matrix of eqs. (7)–(9), split as ``(G_u, G_ε)``.

    ``grain_index[g]`` is the local index (0..n_grains-1) of grain g; every
    contact must join two indexed grains.  Columns of ``G_u``: ``6p..6p+2`` the
    displacement ũ of local grain p, ``6p+3..6p+5`` its rotation ``R Δθ``
    (``3p..3p+2`` and no rotations when ``rotations=False``).  ``G_ε`` is the
    dense (3m, 6) strain block.  Rows ``3c..3c+2``: global components of δu_c.
    Built from the blocks of :func:`rigidity_blocks` (exact zeros dropped), no loop over contacts.
    """
    pi, pj = _contact_grains(c, grain_index, "rigidity_matrix")
    G_u = rigidity_from_blocks(*rigidity_blocks(c, rotations), pi, pj, n_grains)
    G_e = strain_map(c.branch).reshape(3 * len(c), 6)
    return G_u, G_e


def rigidity_from_blocks(
    A_i: np.ndarray, A_j: np.ndarray, pi: np.ndarray, pj: np.ndarray, n_grains: int
) -> sp.csr_matrix:
    """G_u (3m, nd n_grains) from the blocks of :func:`rigidity_blocks` and the contacts' local grains."""
    m, _, nd = A_i.shape
    rows = np.broadcast_to((3 * np.arange(m)[:, None] + np.arange(3))[:, :, None], A_i.shape)
    cols = [np.broadcast_to((nd * p[:, None] + np.arange(nd))[:, None, :], A_i.shape) for p in (pi, pj)]
    r = np.concatenate([rows.ravel(), rows.ravel()])
    cc = np.concatenate([x.ravel() for x in cols])
    v = np.concatenate([A_i.ravel(), A_j.ravel()])
    nz = v != 0.0
    return sp.csr_matrix((v[nz], (r[nz], cc[nz])), shape=(3 * m, nd * n_grains))


# ---------------------------------------------------------------------------
# contact stiffness (eq. 6 and App. A)
# ---------------------------------------------------------------------------


def contact_stiffness_blocks(
    c: Contacts, mu: float, model: StiffnessModel | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Symmetric contact blocks 𝒦_c (m, 3, 3) in the global frame, and the K_N, K_T used.

    ``K_N nn + K_T (1 - nn)`` (eq. 6), K_N and K_T those of the contacts (Hertz–Mindlin, eqs. 3–4).
    ``model.frictionless``: K_T = 0 (A00).  ``model.slip``: the slip-reduced tangential stiffness
    of eq. (A3) in both tangential directions, as the paper's own check does.  The printed form
    reads ``K_T (1 - |T|/N)^(1/3)``; dimensionally and physically (Mindlin–Deresiewicz: the
    stiffness vanishes when |T| reaches μN) the ratio should be ``|T|/(μN)``, so
    ``slip_form="mu"`` (default) uses ``(1 - |T|/(μN))^(1/3)`` and ``slip_form="printed"`` the
    printed one.
    """
    model = StiffnessModel() if model is None else model
    if not isinstance(model, StiffnessModel):
        raise ParameterError(f"model = {model!r} is not a StiffnessModel")
    KN = np.asarray(c.K_N, float)
    KT = np.zeros_like(KN) if model.frictionless else np.asarray(c.K_T, float).copy()
    if model.slip and not model.frictionless:
        tn = np.linalg.norm(c.T, axis=1)
        if model.slip_form == "mu":
            ratio = np.zeros_like(tn) if (math.isinf(mu) or mu == 0.0) else tn / (mu * c.N)
        else:  # "printed" (StiffnessModel validates the form)
            ratio = tn / c.N
        KT = KT * np.clip(1.0 - ratio, 0.0, 1.0) ** (1.0 / 3.0)
    return contact_blocks(c.normal, KN, KT), KN, KT


def contact_blocks(normal: np.ndarray, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """𝒦_c = K_N nn + K_T (1 − nn) (eq. 6), (m, 3, 3), for given normal and tangential stiffnesses."""
    nn = normal[:, :, None] * normal[:, None, :]
    return K_N[:, None, None] * nn + K_T[:, None, None] * (np.eye(3)[None] - nn)


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    m = blocks.shape[0]
    r = 3 * np.arange(m)[:, None, None] + np.arange(3)[None, :, None]
    cc = 3 * np.arange(m)[:, None, None] + np.arange(3)[None, None, :]
    r = np.broadcast_to(r, blocks.shape).ravel()
    cc = np.broadcast_to(cc, blocks.shape).ravel()
    return sp.csr_matrix((blocks.ravel(), (r, cc)), shape=(3 * m, 3 * m))
