"""TODO docstring (elasticity)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from beadpack.elastic.geometric import _geometric_blocks
from beadpack.elastic.stiffness import _block_diag, _lever_arms, contact_stiffness_blocks, rigidity_matrix
from beadpack.engine.network import rattlers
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


def _floppy_modes(c: Contacts, grain_index: np.ndarray, n_grains: int):
    """One floppy mode per 2-contact grain: rigid rotation about the line through its contact points."""
    gi = grain_index[c.i]
    gj = grain_index[c.j]
    count = np.bincount(gi, minlength=n_grains) + np.bincount(gj, minlength=n_grains)
    two = np.flatnonzero(count == 2)
    if two.size == 0:
        return two, np.zeros((0, 6))
    d, li, lj = _lever_arms(c)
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


def assemble(
    packing: Packing,
    *,
    frictionless: bool = False,
    slip: bool = False,
    slip_form: str = "mu",
    geometric: bool = False,
    rattler_mask: np.ndarray | None = None,
    contacts: Contacts | None = None,
) -> StiffnessSystem:
    """Assemble K = ᵀG 𝒦 G (eq. 14) on the backbone of ``packing`` (rattlers removed)."""
    c_all = packing.contacts() if contacts is None else contacts
    n = packing.n
    ratt = rattlers(c_all, n, frictional=not frictionless) if rattler_mask is None else rattler_mask
    keep = ~ratt[c_all.i] & ~ratt[c_all.j]
    c = c_all.subset(keep)
    backbone = np.flatnonzero(~ratt)
    gidx = -np.ones(n, np.int64)
    gidx[backbone] = np.arange(backbone.size)
    rotations = not frictionless
    G_u, G_e = rigidity_matrix(c, gidx, backbone.size, rotations=rotations)
    k, KN, KT = contact_stiffness_blocks(c, packing.law.mu, frictionless=frictionless, slip=slip, slip_form=slip_form)
    kd = _block_diag(k)
    kG = kd @ G_u
    K_uu = (G_u.T @ kG).tocsr()
    K_uu = (0.5 * (K_uu + K_uu.T)).tocsr()  # exact symmetry for the Cholesky factor
    kGe = kd @ G_e
    K_ue = np.asarray(G_u.T @ kGe)
    K_ee = G_e.T @ kGe
    K_ee = 0.5 * (K_ee + K_ee.T)
    if rotations:
        fg, fm = _floppy_modes(c, gidx, backbone.size)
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
    if geometric:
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
