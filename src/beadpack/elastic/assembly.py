"""Assembly of the stiffness matrix K = ᵀG 𝒦 G (eq. 14) on the backbone of a state, split into blocks.

:func:`assemble` takes the backbone of a :class:`~beadpack.engine.network.ContactNetwork`
(rattlers removed) and returns a :class:`StiffnessSystem`: the grain block K_uu, the grain–strain
blocks K_ue, K_eu and the strain block K_ee (the load conjugate to the strains is ΩΔσ, eq. 10),
the factors G and 𝒦, and the floppy modes of the divalent grains (one rigid rotation each about
the line through its two contact points, App. B), which :mod:`beadpack.elastic.nullspace` removes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import scipy.sparse as sp

from beadpack.core.errors import ParameterError
from beadpack.elastic.geometric import _geometric_blocks
from beadpack.elastic.options import StiffnessModel
from beadpack.elastic.stiffness import (
    _contact_grains,
    contact_stiffness_blocks,
    rigidity_blocks,
    rigidity_from_blocks,
    strain_map,
)
from beadpack.engine.geometry import lever_arms
from beadpack.engine.network import ContactNetwork, network_of
from beadpack.engine.state import Contacts, Packing

# ---------------------------------------------------------------------------
# the assembled system
# ---------------------------------------------------------------------------


@dataclass
class StiffnessSystem:
    """Stiffness matrix of the backbone of one packing, before null-space removal."""

    n: int  # grains in the packing
    backbone: np.ndarray  # packing indices of the backbone grains
    grain_index: np.ndarray  # packing index -> local index (-1 for rattlers)
    contacts: Contacts  # backbone contacts
    rotations: bool
    volume: float
    G_u: sp.csr_matrix
    G_e: np.ndarray
    k_blocks: np.ndarray  # (m, 3, 3) symmetric contact stiffnesses
    K_N: np.ndarray
    K_T: np.ndarray
    K_uu: sp.csr_matrix
    K_ue: np.ndarray  # (ndof, 6)
    K_eu: np.ndarray  # (6, ndof)
    K_ee: np.ndarray  # (6, 6)
    floppy_grain: np.ndarray  # local indices of 2-contact grains
    floppy_mode: np.ndarray  # (f, 6) unit vectors in that grain's (u, w) DOFs
    symmetric: bool = True
    K2: sp.csr_matrix | None = None
    K1_uu: sp.csr_matrix | None = None  # constitutive grain block alone (preconditioner when K2 is added)

    @property
    def nd(self) -> int:
        return 6 if self.rotations else 3

    @property
    def ndof(self) -> int:
        return self.nd * self.backbone.shape[0]

    @property
    def n_backbone(self) -> int:
        return int(self.backbone.shape[0])

    @property
    def mean_KN(self) -> float:
        return float(self.K_N.mean()) if self.K_N.size else 0.0


def _floppy_modes(net: ContactNetwork):
    """One floppy mode per 2-contact grain: rigid rotation about the line through its contact points.

    Returns the local indices of the divalent grains and the unit modes (f, 6) in their (ũ, R Δθ) DOFs.
    """
    c, grain_index = net.backbone, net.grain_index
    gi = grain_index[c.i]
    gj = grain_index[c.j]
    two = grain_index[net.divalent]
    if two.size == 0:
        return two, np.zeros((0, 6))
    d, li, lj = lever_arms(c)
    # contact points relative to the centre, for each (grain, contact) incidence
    g_all = np.concatenate([gi, gj])
    cp_all = np.concatenate([li[:, None] * c.normal, -lj[:, None] * c.normal])
    rad = np.concatenate([c.r_i, c.r_j])
    sel = np.isin(g_all, two)
    g_s, cp_s, rad_s = g_all[sel], cp_all[sel], rad[sel]
    order = np.argsort(g_s, kind="stable")
    g_s, cp_s, rad_s = g_s[order], cp_s[order], rad_s[order]
    c1, c2 = cp_s[0::2], cp_s[1::2]
    t = c2 - c1
    t /= np.linalg.norm(t, axis=1)[:, None]
    u = np.cross(c1, t)  # v(c1) = u + t × c1 = 0
    mode = np.concatenate([u, rad_s[0::2, None] * t], axis=1)
    mode /= np.linalg.norm(mode, axis=1)[:, None]
    return g_s[0::2], mode


@nb.njit(cache=True)
def _add_contact_blocks(A_i, A_j, k, slots, data):  # pragma: no cover - compiled
    """data[slots[c]] += the blocks (i, i), (j, j), (i, j), (j, i) of A_cᵀ 𝒦_c A_c, contact by contact.

    ``slots[c]`` = (ii, jj, lo-hi, hi-lo): the (min, max) grain block gets M or Mᵀ (M = A_iᵀ 𝒦 A_j) and the
    (max, min) block its exact transpose, in contact order, so K equals Kᵀ bit for bit; the diagonal blocks
    get symmetrised terms.  A grain touching its own image (lo-hi = hi-lo) gets M + Mᵀ once.
    """
    m, _, nd = A_i.shape
    kA_i = np.empty((3, nd))
    kA_j = np.empty((3, nd))
    for c in range(m):
        for r in range(3):
            for q in range(nd):
                si = 0.0
                sj = 0.0
                for t in range(3):
                    si += k[c, r, t] * A_i[c, t, q]
                    sj += k[c, r, t] * A_j[c, t, q]
                kA_i[r, q] = si
                kA_j[r, q] = sj
        ii, jj, up, lo = slots[c, 0], slots[c, 1], slots[c, 2], slots[c, 3]
        for p in range(nd):
            for q in range(p, nd):
                xi = 0.0
                yi = 0.0
                xj = 0.0
                yj = 0.0
                for r in range(3):
                    xi += A_i[c, r, p] * kA_i[r, q]
                    yi += A_i[c, r, q] * kA_i[r, p]
                    xj += A_j[c, r, p] * kA_j[r, q]
                    yj += A_j[c, r, q] * kA_j[r, p]
                vi = 0.5 * (xi + yi)
                vj = 0.5 * (xj + yj)
                data[ii, p, q] += vi
                data[jj, p, q] += vj
                if q != p:
                    data[ii, q, p] += vi
                    data[jj, q, p] += vj
        for p in range(nd):
            for q in range(nd):
                x = 0.0  # M[p, q] = (A_iᵀ 𝒦 A_j)[p, q]
                for r in range(3):
                    x += A_i[c, r, p] * kA_j[r, q]
                if up == lo:
                    data[up, p, q] += x
                    data[up, q, p] += x
                elif ii < jj:  # slots follow the sorted keys: ii < jj exactly when grain i < grain j
                    data[up, p, q] += x
                    data[lo, q, p] += x
                else:
                    data[up, q, p] += x
                    data[lo, p, q] += x


def _galerkin(
    A_i: np.ndarray, A_j: np.ndarray, k: np.ndarray, pi: np.ndarray, pj: np.ndarray, n_grains: int
) -> sp.csr_matrix:
    """K_uu = Σ_c A_cᵀ 𝒦_c A_c (eq. 14) from the contacts' (m, 3, nd) rigidity blocks, exactly symmetric.

    The block pattern (one block per grain and per pair of touching grains) is found once by sorting the
    block keys; :func:`_add_contact_blocks` sums the contacts into it.  This replaces the sparse products
    and transposes of ᵀG 𝒦 G (3× faster at n = 4000) and needs no symmetrisation afterwards.
    """
    m, _, nd = A_i.shape
    lo, hi = np.minimum(pi, pj).astype(np.int64), np.maximum(pi, pj).astype(np.int64)
    key = np.concatenate([pi * n_grains + pi, pj * n_grains + pj, lo * n_grains + hi, hi * n_grains + lo])
    ukey, slot = np.unique(key, return_inverse=True)
    slots = np.ascontiguousarray(slot.reshape(4, m).T)
    data = np.zeros((ukey.size, nd, nd))
    _add_contact_blocks(A_i, A_j, k, slots, data)
    brow, bcol = ukey // n_grains, ukey % n_grains
    indptr = np.r_[0, np.cumsum(np.bincount(brow, minlength=n_grains))]
    K = sp.bsr_matrix((data, bcol, indptr), shape=(nd * n_grains, nd * n_grains)).tocsr()
    K.eliminate_zeros()
    return K


def assemble(
    packing: Packing, model: StiffnessModel | None = None, *, network: ContactNetwork | None = None
) -> StiffnessSystem:
    """Assemble K = ᵀG 𝒦 G (eq. 14) on the backbone of ``packing`` (rattlers removed).

    ``model`` (default :class:`StiffnessModel()`): frictionless, slip, slip_form and geometric
    are used here (receding and sliding act on the solution, in :func:`beadpack.elastic.moduli.moduli`).
    ``network``: the state's :class:`ContactNetwork` with the rattler rule of the model
    (``frictional = not model.frictionless``); built here if not given.
    """
    model = StiffnessModel() if model is None else model
    if not isinstance(model, StiffnessModel):
        raise ParameterError(f"model = {model!r} is not a StiffnessModel")
    net = network_of(packing, network, frictional=model.frictional)
    n = packing.n
    c = net.backbone
    backbone = net.grains
    gidx = net.grain_index
    rotations = not model.frictionless
    k, KN, KT = contact_stiffness_blocks(c, packing.law.mu, model)
    pi, pj = _contact_grains(c, gidx, "assemble")
    A_i, A_j = rigidity_blocks(c, rotations)
    G_u = rigidity_from_blocks(A_i, A_j, pi, pj, backbone.size)  # G of eqs. (7)–(9)
    A_e = strain_map(c.branch)
    G_e = A_e.reshape(3 * len(c), 6)
    K_uu = _galerkin(A_i, A_j, k, pi, pj, backbone.size)
    kA_e = k @ A_e
    K_ue = np.asarray(G_u.T @ kA_e.reshape(3 * len(c), 6))
    K_ee = np.einsum("mri,mrj->ij", A_e, kA_e)
    K_ee = 0.5 * (K_ee + K_ee.T)
    if rotations:
        fg, fm = _floppy_modes(net)
    else:
        fg, fm = np.zeros(0, np.int64), np.zeros((0, 6))
    sysm = StiffnessSystem(
        n=n,
        backbone=backbone,
        grain_index=gidx,
        contacts=c,
        rotations=rotations,
        volume=packing.volume,
        G_u=G_u,
        G_e=G_e,
        k_blocks=k,
        K_N=KN,
        K_T=KT,
        K_uu=K_uu,
        K_ue=K_ue,
        K_eu=K_ue.T.copy(),
        K_ee=K_ee,
        floppy_grain=fg,
        floppy_mode=fm,
    )
    if model.geometric:
        K2 = _geometric_blocks(c, gidx, backbone.size, rotations, packing.volume)
        nd = sysm.ndof
        sysm.K2 = K2
        sysm.K1_uu = K_uu
        sysm.K_uu = (K_uu + K2[:nd, :nd]).tocsr()
        sysm.K_ue = K_ue + K2[:nd, nd:].toarray()
        sysm.K_eu = sysm.K_eu + K2[nd:, :nd].toarray()
        sysm.K_ee = K_ee + K2[nd:, nd:].toarray()
        sysm.symmetric = False
    return sysm
