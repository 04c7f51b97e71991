"""Assembly of the stiffness matrix K = ᵀG 𝒦 G (eq. 14) on the backbone of a state, split into blocks.

:func:`assemble` takes the backbone of a :class:`~beadpack.engine.network.ContactNetwork`
(rattlers removed) and returns a :class:`StiffnessSystem`: the grain block K_uu, the grain–strain
blocks K_ue, K_eu and the strain block K_ee (the load conjugate to the strains is ΩΔσ, eq. 10),
the factors G and 𝒦, and the floppy modes of the divalent grains (one rigid rotation each about
the line through its two contact points, App. B), which :mod:`beadpack.elastic.nullspace` removes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from beadpack.core.errors import ParameterError
from beadpack.elastic.geometric import _geometric_blocks
from beadpack.elastic.options import StiffnessModel
from beadpack.elastic.stiffness import _block_diag, contact_stiffness_blocks, rigidity_matrix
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
    G_u, G_e = rigidity_matrix(c, gidx, backbone.size, rotations=rotations)
    k, KN, KT = contact_stiffness_blocks(c, packing.law.mu, model)
    kd = _block_diag(k)
    kG = kd @ G_u
    K_uu = (G_u.T @ kG).tocsr()
    K_uu = (0.5 * (K_uu + K_uu.T)).tocsr()  # exact symmetry for the Cholesky factor
    kGe = kd @ G_e
    K_ue = np.asarray(G_u.T @ kGe)
    K_ee = G_e.T @ kGe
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
