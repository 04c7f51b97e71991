"""Exact elastic moduli of a packing from its contact stiffness matrix (§II B–C, §IV–V, App. A–D).

Conventions (the paper's, §II B)
--------------------------------
* Degrees of freedom of the backbone grains: the periodic displacements ũ_i and
  the rotations written as lengths, ``w_i = R_i Δθ_i`` (so that every column of
  the rigidity matrix has the dimension of a length); plus the six components of
  the homogeneous cell strain in Voigt order ``(11, 22, 33, 23, 13, 12)`` with
  *engineering* shears ``γ_23 = 2 ε_23`` etc.  Strains and stresses are positive
  in compression, ``u_i = ũ_i - ε·r_i`` (§II B).
* Relative displacement of contact c = (i, j), eq. (8): with the lever arms
  ``l_i = R_i d/(R_i+R_j)``, ``l_j = R_j d/(R_i+R_j)`` (they sum to the centre
  distance d, as in the DEM kernel, so a rigid rotation of a pair produces no
  relative motion)::

      δu_c = ũ_i - ũ_j + ε·r_ij - n × (l_i Δθ_i + l_j Δθ_j)            (eqs. 8–9)

  δu_c·n is the increment of the overlap h; the increment of the force that i
  exerts on j is ``Δf_c = 𝒦_c δu_c`` with ``𝒦_c = K_N nn + K_T (1 - nn)`` (eq. 6).
* K = ᵀG 𝒦 G (eq. 14); the load conjugate to the strains is ΩΔσ (eq. 10) with
  Δσ in Voigt order, so the compliance S maps Voigt stresses to Voigt
  (engineering) strains and ``C = S⁻¹``; for an isotropic medium
  ``C11 = B + 4G/3``, ``C12 = B - 2G/3``, ``C44 = G``.

Moduli are obtained from the Schur complement of the grain block (equivalent to
solving (13) with unit stress loads ΩΔσ on the strain rows)::

    Ω C = K_εε - K_εu K_uu⁻¹ K_uε,    S = C⁻¹,

evaluated in the variational ("energy") form, which is accurate to second order
in the solver error (App. D).  The grain block is factorised once by CHOLMOD
(scikit-sparse, METIS ordering) when it is importable; above ``AMG_MIN_DOF``
reduced DOFs (n ≳ 10 000), where the factor's dense periodic separator makes it
cost ∝ ndof², it is solved by conjugate gradients preconditioned with algebraic
multigrid on the grains' rigid-body modes (:mod:`beadpack.multigrid`, pyamg).
Without the extras, a block-Jacobi preconditioned conjugate gradient.

Null space (§II C, App. B).  Rattlers (fewer than 2 force-carrying contacts, 4
without friction, found iteratively) are removed.  What remains singular: the 3
global translations, and one floppy mode per 2-contact grain, the rigid rotation
about the line through its two contact points (a pure spin when the contacts
are diametrically opposite); in frictionless (A00) mode all rotations are
dropped.  Two interchangeable treatments (``null_space=``):

* ``"eliminate"``: pin the translations of one grain and drop, for each
  2-contact grain, the direction of its floppy mode (orthonormal local basis);
* ``"penalty"``: keep every DOF, tie one (other) grain to the lab frame by a
  spring and add a spring along each floppy mode.

(In frictionless mode the rotations are not degrees of freedom in either method.)

The strain loads are orthogonal to these modes, so both give the same moduli to
round-off (tested).  Any other mechanism of the backbone is detected by a
randomised consistency solve and raises :class:`SingularBackbone` naming the
grains it involves.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .analysis import rattlers
from .errors import NotEquilibrated, ParameterError, SingularBackbone, check_range
from .multigrid import HAVE_PYAMG, AMGPreconditioner, _Csr, rigid_body_modes
from .state import Contacts, Packing

try:  # optional fast path
    from sksparse.cholmod import CholmodError as _CholmodError
    from sksparse.cholmod import analyze as _cholmod_analyze

    HAVE_CHOLMOD = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_CHOLMOD = False
    _CholmodError = Exception
    _cholmod_analyze = None

__all__ = [
    "HAVE_CHOLMOD",
    "HAVE_PYAMG",
    "VOIGT_LABELS",
    "ModuliResult",
    "Spectrum",
    "StiffnessSystem",
    "assemble",
    "contact_stiffness_blocks",
    "equilibrium_imbalance",
    "moduli",
    "rigidity_matrix",
    "rotate_voigt_stiffness",
    "spectrum",
    "strain_map",
]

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


def _lever_arms(c: Contacts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = np.linalg.norm(c.branch, axis=1)
    s = c.r_i + c.r_j
    return d, c.r_i * d / s, c.r_j * d / s


def _tangent_frame(normal: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit t1 along T (any tangent direction where T = 0) and t2 = n × t1."""
    tn = np.linalg.norm(T, axis=1)
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    alt = np.cross(normal, helper)
    alt /= np.linalg.norm(alt, axis=1)[:, None]
    t1 = np.where((tn > 0)[:, None], T / np.where(tn > 0, tn, 1.0)[:, None], alt)
    t2 = np.cross(normal, t1)
    return t1, t2


def rigidity_matrix(
    c: Contacts, grain_index: np.ndarray, n_grains: int, rotations: bool = True
) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rigidity matrix of eqs. (7)–(9), split as ``(G_u, G_ε)``.

    ``grain_index[g]`` is the local index (0..n_grains-1) of grain g; every
    contact must join two indexed grains.  Columns of ``G_u``: ``6p..6p+2`` the
    displacement ũ of local grain p, ``6p+3..6p+5`` its rotation ``R Δθ``
    (``3p..3p+2`` and no rotations when ``rotations=False``).  ``G_ε`` is the
    dense (3m, 6) strain block.  Rows ``3c..3c+2``: global components of δu_c.
    Built from concatenated COO arrays, no loop over contacts.
    """
    m = len(c)
    pi = grain_index[c.i]
    pj = grain_index[c.j]
    if m and (pi.min() < 0 or pj.min() < 0):
        raise ParameterError("rigidity_matrix: a contact touches a grain without index (rattler?)")
    nd = 6 if rotations else 3
    rows3 = 3 * np.arange(m)[:, None] + np.arange(3)[None, :]  # (m, 3)
    rows, cols, vals = (
        [rows3.ravel(), rows3.ravel()],
        [
            (nd * pi[:, None] + np.arange(3)).ravel(),
            (nd * pj[:, None] + np.arange(3)).ravel(),
        ],
        [np.ones(3 * m), -np.ones(3 * m)],
    )
    if rotations:
        d, li, lj = _lever_arms(c)
        X = _cross_matrix(c.normal)  # δu ∋ -(l/R) [n]× w
        for p, lev, rad in ((pi, li, c.r_i), (pj, lj, c.r_j)):
            blk = -(lev / rad)[:, None, None] * X
            rr = np.broadcast_to(rows3[:, :, None], blk.shape)
            cc = np.broadcast_to((nd * p[:, None] + 3 + np.arange(3))[:, None, :], blk.shape)
            nz = blk != 0.0
            rows.append(rr[nz])
            cols.append(cc[nz])
            vals.append(blk[nz])
    G_u = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * m, nd * n_grains)
    )
    G_e = strain_map(c.branch).reshape(3 * m, 6)
    return G_u, G_e


# ---------------------------------------------------------------------------
# contact stiffness (eq. 6 and App. A)
# ---------------------------------------------------------------------------


def contact_stiffness_blocks(
    c: Contacts,
    mu: float,
    *,
    frictionless: bool = False,
    slip: bool = False,
    slip_form: str = "mu",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Symmetric contact blocks 𝒦_c (m, 3, 3) in the global frame, and the K_N, K_T used.

    ``K_N nn + K_T (1 - nn)`` (eq. 6).  ``frictionless``: K_T = 0 (A00).
    ``slip``: the slip-reduced tangential stiffness of eq. (A3) in both tangential
    directions, as the paper's own check does.  The printed form reads
    ``K_T (1 - |T|/N)^(1/3)``; dimensionally and physically (Mindlin–Deresiewicz:
    the stiffness vanishes when |T| reaches μN) the ratio should be ``|T|/(μN)``,
    so ``slip_form="mu"`` (default) uses ``(1 - |T|/(μN))^(1/3)`` and
    ``slip_form="printed"`` the printed one.
    """
    KN = np.asarray(c.K_N, float)
    KT = np.zeros_like(KN) if frictionless else np.asarray(c.K_T, float).copy()
    if slip and not frictionless:
        tn = np.linalg.norm(c.T, axis=1)
        if slip_form == "mu":
            ratio = np.zeros_like(tn) if (math.isinf(mu) or mu == 0.0) else tn / (mu * c.N)
        elif slip_form == "printed":
            ratio = tn / c.N
        else:
            raise ParameterError(f"slip_form = {slip_form!r} is not one of ['mu', 'printed']")
        KT = KT * np.clip(1.0 - ratio, 0.0, 1.0) ** (1.0 / 3.0)
    nn = c.normal[:, :, None] * c.normal[:, None, :]
    k = KN[:, None, None] * nn + KT[:, None, None] * (np.eye(3)[None] - nn)
    return k, KN, KT


def _block_diag(blocks: np.ndarray) -> sp.csr_matrix:
    m = blocks.shape[0]
    r = 3 * np.arange(m)[:, None, None] + np.arange(3)[None, :, None]
    cc = 3 * np.arange(m)[:, None, None] + np.arange(3)[None, None, :]
    r = np.broadcast_to(r, blocks.shape).ravel()
    cc = np.broadcast_to(cc, blocks.shape).ravel()
    return sp.csr_matrix((blocks.ravel(), (r, cc)), shape=(3 * m, 3 * m))


# ---------------------------------------------------------------------------
# geometric stiffness (App. B)
# ---------------------------------------------------------------------------


def _geometric_blocks(c: Contacts, grain_index, n_grains, rotations, volume):
    """Geometric stiffness K⁽²⁾ (App. B), derived here for spheres.

    It is the first-order change of the generalized load ᵀG·f at fixed contact
    force *state*, the force being carried by the contact frame exactly as in the
    DEM kernel: N along the new normal, T kept in the new tangent plane with its
    magnitude and turned about n by the mean spin of the pair.  With
    ``Δr = ũ_j - ũ_i - ε·r``, ``δn = (1 - nn)Δr/d`` and ``s = Δθ_i + Δθ_j``::

        δf   = (N/d)(1 - nn)Δr - n (T·Δr)/d + ½ (s·n) n×T
        load on ũ_i: +δf, on ũ_j: -δf
        load on Δθ_i: l_i [ (n·Δr/d) n×T + ((1-nn)Δr/d)×f + n×δf ]   (same with l_j)
        load on ε:    Aᵀ(r) δf + Aᵀ(Δr) f        (Δ of Ωσ = Σ f⊗r, eq. 10)

    The strain rows therefore carry Δ(Ωσ), so C from ``geometric=True`` relates
    Δ(Ωσ)/Ω to ε; the App. C corrections B + P/3, G − P are reported separately.
    Returned as a sparse matrix on the full (grain + 6 strain) DOF vector.  Not
    symmetric when T ≠ 0 (App. B).
    """
    m = len(c)
    nd = 6 if rotations else 3
    ndof = nd * n_grains
    d, li, lj = _lever_arms(c)
    n_ = c.normal
    T = c.T if rotations else np.zeros_like(c.T)
    f = c.N[:, None] * n_ + T
    eye = np.eye(3)[None]
    nn = n_[:, :, None] * n_[:, None, :]
    Pn = eye - nn
    J = (c.N / d)[:, None, None] * Pn - n_[:, :, None] * T[:, None, :] / d[:, None, None]  # δf = J Δr + Q s
    nxT = np.cross(n_, T)
    Q = 0.5 * nxT[:, :, None] * n_[:, None, :]
    Xn = _cross_matrix(n_)
    Xf = _cross_matrix(f)
    # load on θ per unit lever: H_r Δr + H_s s
    H_r = (
        (nxT[:, :, None] * n_[:, None, :]) / d[:, None, None]
        - np.einsum("mab,mbc->mac", Xf, Pn) / d[:, None, None]
        + np.einsum("mab,mbc->mac", Xn, J)
    )
    H_s = np.einsum("mab,mbc->mac", Xn, Q)
    A = strain_map(c.branch)  # (m, 3, 6)
    # V(f) Δr = Aᵀ(Δr) f  (6 x 3)
    V = np.zeros((m, 6, 3))
    V[:, 0, 0] = f[:, 0]
    V[:, 1, 1] = f[:, 1]
    V[:, 2, 2] = f[:, 2]
    V[:, 3, 1] = 0.5 * f[:, 2]
    V[:, 3, 2] = 0.5 * f[:, 1]
    V[:, 4, 0] = 0.5 * f[:, 2]
    V[:, 4, 2] = 0.5 * f[:, 0]
    V[:, 5, 0] = 0.5 * f[:, 1]
    V[:, 5, 1] = 0.5 * f[:, 0]
    At = np.transpose(A, (0, 2, 1))
    E_r = np.einsum("mab,mbc->mac", At, J) + V  # strain-row load per Δr
    E_s = np.einsum("mab,mbc->mac", At, Q)
    pi = grain_index[c.i]
    pj = grain_index[c.j]
    # input columns: Δr = u_j - u_i - A ε ; s = (w_i/R_i + w_j/R_j)
    ui = nd * pi[:, None] + np.arange(3)
    uj = nd * pj[:, None] + np.arange(3)
    wi = nd * pi[:, None] + 3 + np.arange(3)
    wj = nd * pj[:, None] + 3 + np.arange(3)
    eps_cols = ndof + np.arange(6)
    rows, cols, vals = [], [], []

    def put(R, C, M):
        rows.append(np.broadcast_to(R[:, :, None], M.shape).ravel())
        cols.append(np.broadcast_to(C[:, None, :], M.shape).ravel())
        vals.append(M.ravel())

    # generalized load on (u_i, u_j, w_i, w_j, ε) as operators (on Δr, on s); the load
    # conjugate to w = R θ is the torque divided by R
    er = np.broadcast_to(eps_cols, (m, 6))
    outs = [(ui, J, Q), (uj, -J, -Q), (er, E_r, E_s)]
    if rotations:
        outs.append((wi, (li / c.r_i)[:, None, None] * H_r, (li / c.r_i)[:, None, None] * H_s))
        outs.append((wj, (lj / c.r_j)[:, None, None] * H_r, (lj / c.r_j)[:, None, None] * H_s))
    for R, Mr, Ms in outs:
        put(R, uj, Mr)
        put(R, ui, -Mr)
        put(R, er, -np.einsum("mab,mbc->mac", Mr, A))
        if rotations:
            put(R, wi, Ms / c.r_i[:, None, None])
            put(R, wj, Ms / c.r_j[:, None, None])
    K2 = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(ndof + 6, ndof + 6))
    return K2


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


# ---------------------------------------------------------------------------
# null-space removal
# ---------------------------------------------------------------------------


@dataclass
class _Reduced:
    Q: sp.csr_matrix  # (ndof, n_red): U_full = Q U_red
    K: sp.csr_matrix  # reduced grain block
    K_ue: np.ndarray
    K_eu: np.ndarray
    groups: np.ndarray  # local grain of each reduced DOF (block-Jacobi)
    pinned: int
    method: str
    K_pre: sp.csr_matrix | None = None  # reduced K⁽¹⁾ (symmetric PD) when K has a geometric part


def _householder_complements(modes: np.ndarray) -> np.ndarray:
    """(f, 6, 5) orthonormal bases of the complements of unit 6-vectors (vectorised Householder)."""
    f = modes.shape[0]
    e1 = np.zeros((f, 6))
    e1[:, 0] = 1.0
    sgn = np.where(modes[:, 0] >= 0, 1.0, -1.0)
    v = modes + sgn[:, None] * e1
    v /= np.linalg.norm(v, axis=1)[:, None]
    H = np.eye(6)[None] - 2.0 * v[:, :, None] * v[:, None, :]  # H e1 = -sgn * mode
    return H[:, :, 1:]


def _pick_pinned(sysm: StiffnessSystem, avoid: int = -1) -> int:
    c = sysm.contacts
    gi, gj = sysm.grain_index[c.i], sysm.grain_index[c.j]
    cnt = np.bincount(gi, minlength=sysm.n_backbone) + np.bincount(gj, minlength=sysm.n_backbone)
    if avoid >= 0:
        cnt = cnt.copy()
        cnt[avoid] = -1
    return int(np.argmax(cnt))


def _reduce(sysm: StiffnessSystem, method: str) -> _Reduced:
    nd, ndof = sysm.nd, sysm.ndof
    if method == "eliminate":
        p0 = _pick_pinned(sysm)
        keep = np.ones(ndof, bool)
        keep[nd * p0 : nd * p0 + 3] = False
        # ordinary DOFs: identity columns
        plain = keep.copy()
        fl_dofs = (nd * sysm.floppy_grain[:, None] + np.arange(nd)).ravel()
        plain[fl_dofs] = False
        plain_idx = np.flatnonzero(plain)
        rows = [plain_idx]
        cols = [np.arange(plain_idx.size)]
        vals = [np.ones(plain_idx.size)]
        groups = [plain_idx // nd]
        if sysm.floppy_grain.size:
            B = _householder_complements(sysm.floppy_mode)  # (f, 6, 5)
            f = B.shape[0]
            base = plain_idx.size + 5 * np.arange(f)
            r = (nd * sysm.floppy_grain[:, None, None] + np.arange(6)[None, :, None]) * np.ones((1, 1, 5), np.int64)
            cc = (base[:, None, None] + np.arange(5)[None, None, :]) * np.ones((1, 6, 1), np.int64)
            rows.append(r.ravel())
            cols.append(cc.ravel())
            vals.append(B.ravel())
            groups.append(np.repeat(sysm.floppy_grain, 5))
        nred = plain_idx.size + 5 * sysm.floppy_grain.size
        Q = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(ndof, nred))
        K = (Q.T @ sysm.K_uu @ Q).tocsr()
        if sysm.symmetric:
            K = (0.5 * (K + K.T)).tocsr()
        pre = None if sysm.K1_uu is None else (Q.T @ sysm.K1_uu @ Q).tocsr()
        red = _Reduced(Q, K, np.asarray(Q.T @ sysm.K_ue), np.asarray(sysm.K_eu @ Q), np.concatenate(groups), p0, method)
        red.K_pre = pre
        return red
    if method == "penalty":
        kbar = sysm.mean_KN if sysm.mean_KN > 0 else 1.0
        p0 = _pick_pinned(sysm, avoid=_pick_pinned(sysm))
        rows, cols, vals = [], [], []
        tr = nd * p0 + np.arange(3)
        rows.append(tr)
        cols.append(tr)
        vals.append(np.full(3, kbar))
        if sysm.floppy_grain.size:
            mm = kbar * sysm.floppy_mode[:, :, None] * sysm.floppy_mode[:, None, :]
            idx = nd * sysm.floppy_grain[:, None] + np.arange(6)
            rows.append(np.broadcast_to(idx[:, :, None], mm.shape).ravel())
            cols.append(np.broadcast_to(idx[:, None, :], mm.shape).ravel())
            vals.append(mm.ravel())
        P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(ndof, ndof))
        Q = sp.identity(ndof, format="csr")
        pre = None if sysm.K1_uu is None else (sysm.K1_uu + P).tocsr()
        red = _Reduced(
            Q, (sysm.K_uu + P).tocsr(), sysm.K_ue.copy(), sysm.K_eu.copy(), np.arange(ndof) // nd, p0, method
        )
        red.K_pre = pre
        return red
    raise ParameterError(f"null_space = {method!r} is not one of ['eliminate', 'penalty']")


# ---------------------------------------------------------------------------
# linear solvers
# ---------------------------------------------------------------------------


class _Solver:
    name = "?"
    info: dict

    def solve(self, B: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class _CholmodSolver(_Solver):
    name = "cholmod"

    def __init__(self, K: sp.csr_matrix, groups: np.ndarray, beta: float = 0.0, shift_on_failure: float = 0.0):
        t = time.perf_counter()
        A = sp.csc_matrix(K)
        # one symbolic analysis, kept for a shifted retry
        self.f = _cholmod_analyze(A, mode="supernodal", ordering_method="metis")
        self.failure: _FactorFailure | None = None
        try:
            # supernodal LLᵀ fails on a matrix that is not positive definite (simplicial LDLᵀ would not)
            self.f.cholesky_inplace(A, beta=beta)
        except _CholmodError as exc:  # not positive definite: remember where (original DOF order)
            col = getattr(exc, "column", None)
            if col is not None:
                try:
                    col = int(self.f.P()[col])
                except Exception:  # pragma: no cover - defensive
                    col = None
            self.failure = _FactorFailure(str(exc), None if col is None else int(col))
            if not shift_on_failure:
                raise self.failure from exc
            self.f.cholesky_inplace(A, beta=shift_on_failure)
        self.info = {"factor_s": time.perf_counter() - t}

    def solve(self, B):
        return self.f(B)


class _Refined(_Solver):
    """A factor of K + βI used on the range of a singular K, with iterative refinement (β ≪ the soft modes)."""

    def __init__(self, inner: _Solver, K: sp.csr_matrix, steps: int = 6):
        self.inner, self.K, self.steps = inner, K, steps
        self.name = inner.name + "+shift"
        self.info = dict(inner.info)

    def solve(self, B):
        X = self.inner.solve(B)
        last = np.inf
        for _ in range(self.steps):
            R = B - self.K @ X
            rn = float(np.linalg.norm(R))
            if rn <= 1e-15 * float(np.linalg.norm(B)) or rn > 0.1 * last:
                break  # at round-off, or no longer contracting
            last = rn
            X = X + self.inner.solve(R)
        return X


class _FactorFailure(Exception):
    def __init__(self, msg, column):
        super().__init__(msg)
        self.column = column


class _BlockCG(_Solver):
    """Conjugate gradient on several right-hand sides in lockstep, block-Jacobi preconditioned.

    One sparse product with all right-hand sides per iteration.  ``rtol`` 1e-9 on
    the relative residual is ample: C is evaluated in the variational form, whose
    error is quadratic in the solve error (≈1e-14 relative on n = 4000).
    """

    name = "cg"

    def __init__(self, K: sp.csr_matrix, groups: np.ndarray, rtol: float = 1e-9, maxiter: int | None = None,
                 preconditioner=None, name: str = "cg"):  # fmt: skip
        self.K = K.tocsr()
        self.rtol = rtol
        self.maxiter = maxiter or max(2000, 4 * K.shape[0])
        self.name = name
        self.info = {"iterations": []}
        if preconditioner is None:
            Mj = _block_jacobi(self.K, groups)
            self.M = lambda R: Mj @ R
            self.Kmul = lambda P: self.K @ P
        else:
            Kc = _Csr(self.K)  # threaded product, all right-hand sides in one pass
            self.M, self.Kmul = preconditioner, lambda P: Kc @ P
            self.info.update({k: v for k, v in preconditioner.info.items()})

    def solve(self, B):
        B = np.asarray(B, float)
        vec = B.ndim == 1
        if vec:
            B = B[:, None]
        M = self.M
        X = np.zeros_like(B)
        R = B.copy()
        bn = np.linalg.norm(B, axis=0)
        bn[bn == 0] = 1.0
        Z = M(R)
        P = Z.copy()
        rz = np.einsum("ij,ij->j", R, Z)
        it = 0
        while it < self.maxiter:
            it += 1
            KP = self.Kmul(P)
            pkp = np.einsum("ij,ij->j", P, KP)
            alpha = np.where(pkp > 0, rz / np.where(pkp > 0, pkp, 1.0), 0.0)
            X += alpha * P
            R -= alpha * KP
            rn = np.linalg.norm(R, axis=0) / bn
            if rn.max() <= self.rtol:
                break
            Z = M(R)
            rz_new = np.einsum("ij,ij->j", R, Z)
            beta = np.where(rz > 0, rz_new / np.where(rz > 0, rz, 1.0), 0.0)
            P = Z + beta * P
            rz = rz_new
        if rn.max() > self.rtol:
            warnings.warn(
                f"CG did not converge in {self.maxiter} iterations (relative residual {rn.max():.2e})",
                RuntimeWarning,
                stacklevel=3,
            )
        self.info["iterations"].append(it)
        return X[:, 0] if vec else X


def _block_jacobi(K: sp.csr_matrix, groups: np.ndarray) -> sp.csr_matrix:
    """Inverse of the per-grain diagonal blocks of K (≤ 6×6), as a sparse matrix."""
    n = K.shape[0]
    coo = K.tocoo()
    same = groups[coo.row] == groups[coo.col]
    r, cidx, v = coo.row[same], coo.col[same], coo.data[same]
    # position of each DOF inside its group
    order = np.argsort(groups, kind="stable")
    g_sorted = groups[order]
    starts = np.searchsorted(g_sorted, g_sorted, side="left")
    local = np.empty(n, np.int64)
    local[order] = np.arange(n) - starts
    ng = int(groups.max()) + 1 if n else 0
    size = np.bincount(groups, minlength=ng)
    bs = int(size.max()) if n else 1
    D = np.zeros((ng, bs, bs))
    np.add.at(D, (groups[r], local[r], local[cidx]), v)
    pad = np.arange(bs)[None, :] >= size[:, None]
    D[pad[:, :, None] & np.eye(bs, dtype=bool)[None]] = 1.0
    diag = np.einsum("gii->gi", D)
    bad = np.abs(diag) == 0
    D[bad[:, :, None] & np.eye(bs, dtype=bool)[None]] = 1.0
    Dinv = np.linalg.inv(D)
    # back to global DOF indices
    dof_of = -np.ones((ng, bs), np.int64)
    dof_of[groups, local] = np.arange(n)
    valid = dof_of >= 0
    rr = np.broadcast_to(dof_of[:, :, None], Dinv.shape)
    cc = np.broadcast_to(dof_of[:, None, :], Dinv.shape)
    mask = valid[:, :, None] & valid[:, None, :]
    return sp.csr_matrix((Dinv[mask], (rr[mask], cc[mask])), shape=(n, n))


class _GMRESSolver(_Solver):
    """Non-symmetric grain block (geometric stiffness): GMRES preconditioned by the constitutive block K⁽¹⁾."""

    def __init__(self, K: sp.csr_matrix, groups: np.ndarray, base: str, pre: sp.csr_matrix, rtol: float = 1e-12,
                 near_null=None):  # fmt: skip
        self.K = K.tocsr()
        self.inner = _make_solver(pre, groups, base, near_null=near_null)
        self.name = f"gmres+{self.inner.name}"
        self.rtol = rtol
        self.info = {"inner": self.inner.info}

    def solve(self, B):
        B = np.asarray(B, float)
        vec = B.ndim == 1
        B2 = B[:, None] if vec else B
        n = self.K.shape[0]
        Mop = spla.LinearOperator((n, n), matvec=lambda x: self.inner.solve(x))
        X = np.zeros_like(B2)
        for k in range(B2.shape[1]):
            x, info = spla.gmres(self.K, B2[:, k], M=Mop, rtol=self.rtol, atol=0.0, restart=50, maxiter=50)
            if info != 0:
                warnings.warn(f"GMRES did not converge (info={info})", RuntimeWarning, stacklevel=3)
            X[:, k] = x
        return X[:, 0] if vec else X


SOLVERS = ("auto", "cholmod", "cg", "amg")


def _near_null(packing: Packing, sysm: StiffnessSystem, red: _Reduced) -> np.ndarray:
    """Rigid-body motions of the backbone in the reduced DOFs (the AMG coarse spaces)."""
    b = sysm.backbone
    return np.asarray(red.Q.T @ rigid_body_modes(packing.pos[b], packing.radius[b], sysm.rotations))


#: reduced DOFs above which "auto" prefers AMG-preconditioned CG to the Cholesky factor
#: (the factor's cost grows as ndof², the AMG solve's as ndof: measured 1.0 s against
#: 1.4 s at n = 4000, 41 s against ≈ 10 s at n = 32 000)
AMG_MIN_DOF = 60_000
#: relative residual of the AMG-preconditioned CG: C is variational (error quadratic in the
#: solve error).  Measured on the n = 32 000 C state against CHOLMOD: C to 9e-12 of its largest
#: entry, Δ² to 2.5e-7 (1e-7: 4e-13 and 1e-8, for 30 % more iterations)
AMG_RTOL = 1e-6


def _make_solver(K: sp.csr_matrix, groups: np.ndarray, solver: str, near_null=None, shift: float = 0.0) -> _Solver:
    """``near_null``: a function giving the rigid-body modes, called only when AMG is chosen."""
    if solver == "auto":
        big = K.shape[0] >= AMG_MIN_DOF and HAVE_PYAMG and near_null is not None
        solver = "amg" if big else ("cholmod" if HAVE_CHOLMOD else ("amg" if HAVE_PYAMG and near_null is not None
                                                                    else "cg"))  # fmt: skip
    if solver == "cholmod":
        if not HAVE_CHOLMOD:
            raise ParameterError("solver = 'cholmod' needs scikit-sparse (pip install 'scikit-sparse<0.5')")
        return _CholmodSolver(K, groups, shift_on_failure=shift)
    if solver == "cg":
        return _BlockCG(K, groups)
    if solver == "amg":
        if not HAVE_PYAMG:
            raise ParameterError("solver = 'amg' needs pyamg (pip install 'beadpack[fast]')")
        if near_null is None:
            raise ParameterError("solver = 'amg' needs the rigid-body modes of the grains (near_null)")
        pre = AMGPreconditioner(K, near_null(), groups)
        return _BlockCG(K, groups, rtol=AMG_RTOL, maxiter=3000, preconditioner=pre, name="amg-cg")
    raise ParameterError(f"solver = {solver!r} is not one of ['auto', 'cholmod', 'cg', 'amg']")


# ---------------------------------------------------------------------------
# equilibrium check
# ---------------------------------------------------------------------------


def equilibrium_imbalance(packing: Packing, contacts: Contacts | None = None, rattler_mask=None) -> dict:
    """Measured imbalance of a state (§II; paper I criteria).

    ``force``: max |net force| on a non-rattler / mean contact force |f|;
    ``torque``: max |net torque| / (mean radius × mean |f|);
    ``stress_anisotropy``: max |σ_ab − P δ_ab| / P (information: an anisotropic
    state may be perfectly equilibrated).
    """
    c = packing.contacts() if contacts is None else contacts
    n = packing.n
    if rattler_mask is None:
        rattler_mask = rattlers(c, n, frictional=True)
    f = c.force
    F = np.zeros((n, 3))
    Tq = np.zeros((n, 3))
    d = np.linalg.norm(c.branch, axis=1)
    li = c.r_i * d / (c.r_i + c.r_j)
    lj = c.r_j * d / (c.r_i + c.r_j)
    nxT = np.cross(c.normal, c.T)
    for a in range(3):
        F[:, a] = np.bincount(c.j, f[:, a], n) - np.bincount(c.i, f[:, a], n)
        Tq[:, a] = -np.bincount(c.i, li * nxT[:, a], n) - np.bincount(c.j, lj * nxT[:, a], n)
    fmean = float(np.linalg.norm(f, axis=1).mean()) if len(c) else 0.0
    live = ~rattler_mask
    out = {"force": 0.0, "torque": 0.0, "stress_anisotropy": 0.0, "mean_force": fmean}
    if fmean > 0 and live.any():
        out["force"] = float(np.linalg.norm(F[live], axis=1).max() / fmean)
        out["torque"] = float(np.linalg.norm(Tq[live], axis=1).max() / (packing.radius.mean() * fmean))
    s = np.einsum("ka,kb->ab", f, c.branch) / packing.volume
    P = float(np.trace(s) / 3.0)
    if P > 0:
        out["stress_anisotropy"] = float(np.abs(s - P * np.eye(3)).max() / P)
    out["pressure"] = P
    return out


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


# ---------------------------------------------------------------------------
# the moduli
# ---------------------------------------------------------------------------


@dataclass
class ModuliResult:
    """Elastic moduli of one state; see :func:`moduli` for every field (``to_dict`` gives the JSON keys)."""

    C: np.ndarray
    S: np.ndarray
    B: float
    G: float
    E: float
    nu: float
    B_apparent: float
    G_apparent: float
    per_direction: dict
    estimates: dict
    Delta2_iso: float
    Delta2_dev: float
    Delta2_shear: float
    VP: float
    VS: float
    b_r: float
    g_r: float
    g_a: float
    n_backbone: int
    n_floppy: int
    n_contacts: int
    solver: str
    seconds: float
    pressure: float
    kappa: float
    phi: float
    imbalance: dict
    options: dict
    receding_corrections: dict | None = None
    sliding: dict | None = None
    extra: dict = field(default_factory=dict)
    displacements: np.ndarray | None = None  # (6, n, 3) ũ per unit Voigt stress, rattlers 0

    def to_dict(self) -> dict:
        """JSON-ready dict with the documented keys (see :func:`moduli`)."""
        e = self.estimates
        d = {
            "B": self.B,
            "G": self.G,
            "E": self.E,
            "nu": self.nu,
            "C": self.C.tolist(),
            "S": self.S.tolist(),
            "B_apparent": self.B_apparent,
            "G_apparent": self.G_apparent,
            "B_e": e["B_e"],
            "G_e": e["G_e"],
            "nu_e": e["nu_e"],
            "nu_e_consistent": e["nu_e_consistent"],
            "B_voigt": e["B_voigt"],
            "G_voigt": e["G_voigt"],
            "B_reuss": e["B_reuss"],
            "B_voigt_spin": e["B_voigt_spin"],
            "G_voigt_spin": e["G_voigt_spin"],
            "B_voigt_iso": e["B_voigt_iso"],
            "G_voigt_iso": e["G_voigt_iso"],
            "B_reuss_paper": e["B_reuss_paper"],
            "B_lrj": e["B_lrj"],
            "G_lrj": e["G_lrj"],
            "B_lrj_printed": e["B_lrj_printed"],
            "G_lrj_printed": e["G_lrj_printed"],
            "g_a": self.g_a,
            "Delta2_iso": self.Delta2_iso,
            "Delta2_dev": self.Delta2_dev,
            "Delta2_shear": self.Delta2_shear,
            "VP": self.VP,
            "VS": self.VS,
            "b_r": self.b_r,
            "g_r": self.g_r,
            "n_backbone": self.n_backbone,
            "n_floppy": self.n_floppy,
            "n_contacts": self.n_contacts,
            "solver": self.solver,
            "seconds": self.seconds,
            "pressure": self.pressure,
            "kappa": self.kappa,
            "phi": self.phi,
            "z": e["z"],
            "z_star": e["z_star"],
            "x0": e["x0"],
            "Z_1_3": e["Z_1_3"],
            "Z_tilde_5_3": e["Z_tilde_5_3"],
            "imbalance": self.imbalance,
            "options": self.options,
        }
        d.update({k: _jsonable(v) for k, v in self.per_direction.items()})
        if self.receding_corrections is not None:
            d["receding_corrections"] = self.receding_corrections
        if self.sliding is not None:
            d["sliding"] = self.sliding
        d.update({k: _jsonable(v) for k, v in self.extra.items()})
        return d


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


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


def _mechanism_check(K, solver: _Solver, X_test: np.ndarray, z: np.ndarray, sysm, red: _Reduced, kbar: float,
                     loads: np.ndarray | None = None, found: list | None = None):  # fmt: skip
    """Raise SingularBackbone if K (reduced) has a null vector that the loads see: K⁻¹(K z) must give back z.

    A null vector m orthogonal to every load column (|mᵀ K_ue| at round-off) cannot change C:
    it is a mechanism that no strain excites, e.g. the sideways rolling of a straight chain of
    two 2-contact grains.  With ``loads`` and ``found`` given, such a vector (unit norm) is
    appended to ``found`` instead of raising, and the caller projects it out of its fields.
    """
    dz = X_test - z
    if found:
        Mf = np.column_stack(found)
        dz = dz - Mf @ (Mf.T @ dz)
    rel = np.linalg.norm(dz) / np.linalg.norm(z)
    if rel < 1e-4:
        return rel
    # confirm with the Rayleigh quotient: a real mechanism has ~zero energy
    Kd = K @ dz
    rq = float(dz @ Kd) / (float(dz @ dz) * kbar)
    # an exact null vector sits at round-off level; the softest modes of real packings are
    # many orders above (≳ 1e-8 <K_N>, notes §5.3)
    if rq > 1e-10:
        return rel  # inaccurate solve of a soft but stable network
    why = f"randomised solve off by {rel:.1e}, Rayleigh quotient {rq:.1e} <K_N>"
    if loads is not None and found is not None:
        m = dz / np.linalg.norm(dz)
        coupling = _load_coupling(m, loads)
        if coupling >= 1e-8:
            m = _purify(K, solver, m, found, kbar)
            coupling = _load_coupling(m, loads)
        if coupling < 1e-8:
            found.append(m)
            return rel
        why += f", coupling to the loads {coupling:.1e}"
    _raise_mechanism(red.Q @ dz, sysm, why)
    return rel


def _collect_unloaded(K, slv: _Solver, sysm, red: _Reduced, kbar: float, loads: np.ndarray, found: list, rng,
                      block: int = 8, max_vectors: int = 512) -> None:  # fmt: skip
    """Complete ``found`` to the whole null space that the loads do not see (blocks of randomised solves).

    Each round solves K X = K Z for ``block`` random columns; what X − Z keeps outside the known
    vectors spans further null vectors.  Each is checked as in :func:`_mechanism_check`.
    """
    nz = K.shape[0]
    while len(found) < max_vectors:
        Z = rng.standard_normal((nz, block))
        D = slv.solve(K @ Z) - Z
        Mf = np.column_stack(found)
        D -= Mf @ (Mf.T @ D)
        # the left singular vectors are orthonormal and orthogonal to ``found`` already
        U, sv, _ = np.linalg.svd(D, full_matrices=False)
        new = 0
        for u, sval in zip(U.T, sv, strict=True):
            if sval < 1e-4 * math.sqrt(nz):
                break
            rq = float(u @ (K @ u)) / kbar
            if rq > 1e-10:
                continue  # an inaccurate solve of a soft, stable direction
            coupling = _load_coupling(u, loads)
            if coupling >= 1e-8:
                u = _purify(K, slv, u, found, kbar)
                coupling = _load_coupling(u, loads)
            if coupling >= 1e-8:
                _raise_mechanism(red.Q @ u, sysm, f"Rayleigh quotient {rq:.1e} <K_N>, coupling to the loads "
                                 f"{coupling:.1e}")  # fmt: skip
            found.append(u)
            new += 1
        if new == 0:
            return


def _purify(K, slv: _Solver, m: np.ndarray, found: list, kbar: float) -> np.ndarray:
    """Unit null-space part of a unit near-null vector: m − K⁺(K m), orthogonal to ``found``.

    An iterative solve leaves its error (tiny, but in soft directions that the loads do
    see) in m ∝ X − z; one more solve removes that range component to second order.
    """
    r = K @ m
    if np.linalg.norm(r) <= 1e-13 * kbar:
        return m  # null to round-off already
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        v = m - slv.solve(r)
    if found:
        Mf = np.column_stack(found)
        v = v - Mf @ (Mf.T @ v)
    nv = np.linalg.norm(v)
    return v / nv if np.isfinite(nv) and nv > 0.5 else m


def _load_coupling(m: np.ndarray, loads: np.ndarray) -> float:
    """Largest |mᵀ b| / ‖b‖ over the load columns b, for a unit vector m."""
    return float((np.abs(m @ loads) / np.maximum(np.linalg.norm(loads, axis=0), 1e-300)).max())


def _raise_mechanism(v_full: np.ndarray, sysm: StiffnessSystem, why: str):
    nd = sysm.nd
    amp = np.linalg.norm(v_full.reshape(-1, nd), axis=1)
    top = np.argsort(amp)[::-1][:8]
    top = top[amp[top] > 0.05 * amp.max()] if amp.max() > 0 else top
    grains = sysm.backbone[top].tolist()
    raise SingularBackbone(
        "the backbone has a mechanism that is not a known floppy mode (" + why + "); "
        f"largest amplitudes on grains {grains}"
    )


def _remove_null(u_full: np.ndarray, sysm: StiffnessSystem) -> np.ndarray:
    """Orthogonal projection of grain fields (ndof, k) onto the complement of the null space.

    The null space is spanned by the 3 uniform translations and the floppy modes;
    they are not mutually orthogonal (a floppy mode moves its grain's centre), so
    the projection solves the small normal equations of that basis exactly.
    """
    nd = sysm.nd
    nb = sysm.n_backbone
    U = u_full.reshape(nb, nd, -1)
    k = U.shape[2]
    g = sysm.floppy_grain
    m6 = sysm.floppy_mode  # (f, 6), unit
    f = g.size
    # Nᵀ x: translations (3, k) then floppy modes (f, k)
    ntf = np.einsum("fa,fak->fk", m6, U[g, :6, :]) if f else np.zeros((0, k))
    ntx = np.concatenate([U[:, :3, :].sum(axis=0), ntf], axis=0)
    NtN = np.zeros((3 + f, 3 + f))
    NtN[:3, :3] = nb * np.eye(3)
    if f:
        NtN[:3, 3:] = m6[:, :3].T
        NtN[3:, :3] = m6[:, :3]
        NtN[3:, 3:] = np.eye(f)
    coef = np.linalg.solve(NtN, ntx)  # (3 + f, k)
    out = U.copy()
    out[:, :3, :] -= coef[None, :3, :]
    if f:
        out[g, :6, :] -= m6[:, :, None] * coef[3:, None, :]
    return out.reshape(nb * nd, k)


def _delta2(fields: np.ndarray, eps: np.ndarray, sysm: StiffnessSystem, diameter: float) -> float:
    """Eq. (28): Σ|ũ_i|²/(n* ‖ε‖²), ũ in units of the diameter a; ‖ε‖² = Σ_ab ε_ab² (tensor)."""
    nb, nd = sysm.n_backbone, sysm.nd
    U = fields.reshape(nb, nd)[:, :3]
    e2 = float(np.sum(eps[:3] ** 2) + 0.5 * np.sum(eps[3:] ** 2))  # γ = 2ε: 2 ε_ab² = γ²/2
    return float(np.sum(U**2) / (nb * e2 * diameter**2))


def moduli(
    packing: Packing,
    *,
    frictionless: bool = False,
    receding: bool = False,
    slip: bool = False,
    slip_form: str = "mu",
    sliding: bool = False,
    geometric: bool = False,
    strict: bool = False,
    solver: str = "auto",
    null_space: str = "eliminate",
    eq_tol: float = 1e-3,
    keep_fields: bool = False,
    seed: int = 0,
) -> ModuliResult:
    """Exact elastic moduli of an equilibrated packing from its stiffness matrix (§II C, §IV A).

    Options: ``frictionless`` (A00: K_T = 0, rotations dropped, rattlers < 4
    contacts), ``receding`` (first-order directional corrections of App. A,
    eqs. A1–A2, reported as relative changes of the compliance), ``slip`` (K_T' of
    eq. A3, see :func:`contact_stiffness_blocks` for ``slip_form``), ``sliding``
    (the loading block K^L of eq. A4 for contacts with |T| ≥ μN (1 − 10⁻⁶), with a
    per-load-case active set; direction dependent), ``geometric`` (add K⁽²⁾ of
    App. B, see :func:`_geometric_blocks`), ``strict`` (raise
    :class:`NotEquilibrated` instead of warning when ``max |net force|`` or
    ``max |net torque|`` exceed ``eq_tol`` × the mean contact force),
    ``solver`` (``"auto"``, ``"cholmod"``, ``"cg"``, ``"amg"``; auto takes CHOLMOD
    below :data:`AMG_MIN_DOF` reduced DOFs and AMG-preconditioned CG above, when
    the extras are installed, else block-Jacobi CG), ``null_space``
    (``"eliminate"`` or ``"penalty"``).

    Keys of :meth:`ModuliResult.to_dict` (SI units; moduli in Pa):

    * ``C``, ``S``: 6×6 stiffness and compliance, Voigt order 11,22,33,23,13,12,
      engineering shear strains (C44 = G for an isotropic medium), stresses and
      strains positive in compression.  ``C = S⁻¹``.
    * ``B``, ``G``, ``E``, ``nu``: the paper's set-up (§II C): diagonal stress
      increments on the rectangular cell (no shear strain), with S₃ = (C₃ₓ₃)⁻¹:
      ``B`` = 1/Σ_ab S₃,ab (isotropic increment; the modulus bounded by eqs. 26–27),
      ``G`` = mean over pairs of 1/(S₃,aa + S₃,bb − 2S₃,ab) (deviatoric increments
      (q, −q, 0), eq. D4), ``E`` = 9BG/(3B+G), ``nu`` = (3B−2G)/(6B+2G) (eq. 22).
      ``E_paper``/``nu_paper`` average ε_a = σ_a/E*, ε_b = −ν*σ_a/E* over directions.
    * ``B_cell6``, ``G_cell6``: the same from the full 6×6 S (a cell also free to
      shear): 1/Σ_{a,b≤3} S_ab and 15/[4(S11+S22+S33) − 4(S12+S13+S23) + 3(S44+S55+S66)].
      They differ from B, G when a finite sample's residual shear stresses
      couple normal and shear strains (strongest in near-isostatic A00 packings).
    * ``B_apparent`` = B + P/3 and ``G_apparent`` = G − P (App. C), P the pressure of the state.
    * ``E_alpha`` (3): 1/S_aa; ``nu_alpha_beta`` (3×3): −S_ab/S_aa; ``G_dev_pairs``:
      1/(S_aa+S_bb−2S_ab) for pairs 12, 23, 13 (eq. D4); ``G_shear``: 1/S44..1/S66;
      ``C_prime_pairs``: (C_aa+C_bb−2C_ab)/4; ``C44_66``; ``isotropy_defect`` =
      |⟨C44⟩ − ⟨C'⟩|/⟨C44⟩.  ``E_paper``, ``nu_paper``, ``B_paper``, ``G_paper``:
      the paper's reading with diagonal stresses only (cell not sheared).
      ``B_C``, ``G_C``: Voigt projections of C (strain-controlled).
    * Estimates from the same contacts (see :mod:`beadpack.estimates`): ``B_e``,
      ``G_e``, ``nu_e`` (eqs. 23–24); ``B_voigt``, ``G_voigt`` (affine, exact
      contact sums, upper bounds); ``B_voigt_iso``, ``G_voigt_iso`` = B^e Z(1/3),
      G^e Z(1/3) (eq. 26); ``B_reuss`` (eq. 27 from exact sums, lower bound);
      ``B_reuss_paper`` (eq. 27 with the printed Z̃(5/3) of eq. 18);
      ``B_voigt_spin``, ``G_voigt_spin`` (optimal uniform spin, D7–D8);
      ``B_lrj``, ``G_lrj`` (App. E, eq. E1; ``*_printed``: the formula as printed, see
      :func:`beadpack.estimates.lrj`); ``g_a`` (eq. 29); ``z``, ``z_star``,
      ``x0``, ``Z_1_3``, ``Z_tilde_5_3``.
    * ``Delta2_iso``, ``Delta2_dev`` (eq. 28, ũ in units of a²; deviatoric: mean
      over the three (q,−q,0) stress increments), ``Delta2_shear`` (pure shear stresses).
    * ``VP``, ``VS``: wave speeds (§VI) with ρ = Φρ_s (m/s); ``b_r``, ``g_r`` (eq. 25).
    * ``n_backbone`` (non-rattlers), ``n_floppy`` (floppy modes removed: one per
      2-contact grain; in A00 mode the 3n' rotations; plus any null vector that
      no load excites, found by the randomised check and projected out), ``n_contacts``,
      ``solver``, ``seconds`` (wall time of this call), ``pressure`` (Pa),
      ``kappa``, ``phi``, ``imbalance`` (see :func:`equilibrium_imbalance`),
      ``options``.
    * ``receding_corrections`` (with ``receding``): relative change of σ̂·S·σ̂ for
      the load directions ±uniaxial (mean of the 3 axes), ±isotropic,
      ±deviatoric (q,−q,0) and ±shear.
    * ``sliding`` (with ``sliding``): number of sliding contacts and of those
      loading in each of the 6 load cases.
    """
    from . import estimates as est

    t0 = time.perf_counter()
    if packing.n < 2:
        raise ParameterError(f"packing has {packing.n} grains; at least 2 are needed")
    if solver not in SOLVERS:
        raise ParameterError(f"solver = {solver!r} is not one of {list(SOLVERS)}")
    c_all = packing.contacts()
    ratt = rattlers(c_all, packing.n, frictional=not frictionless)
    imb = equilibrium_imbalance(packing, c_all, ratt)
    if imb["force"] > eq_tol or imb["torque"] > eq_tol:
        msg = (
            f"state is not equilibrated: max net force {imb['force']:.2e} and max net torque "
            f"{imb['torque']:.2e} of the mean contact force (tolerance eq_tol = {eq_tol:g}); "
            f"stress anisotropy {imb['stress_anisotropy']:.2e}"
        )
        if strict:
            raise NotEquilibrated(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    if (~ratt).sum() < 2:
        raise SingularBackbone(f"no backbone: {int((~ratt).sum())} non-rattler grains")
    sysm = assemble(
        packing,
        frictionless=frictionless,
        slip=slip,
        slip_form=slip_form,
        geometric=geometric,
        rattler_mask=ratt,
        contacts=c_all,
    )
    red = _reduce(sysm, null_space)
    kbar = sysm.mean_KN
    if sysm.symmetric:
        rigid = lambda: _near_null(packing, sysm, red)  # noqa: E731 - evaluated only if AMG is chosen
        slv = _make_solver(red.K, red.groups, solver, near_null=rigid, shift=1e-12 * kbar)
        exc = getattr(slv, "failure", None)
        if exc is not None:
            # a null vector: the factor was redone with a tiny shift, so that the randomised solve below
            # exposes the mode (and the grains it moves); if it finds none, name the failing pivot's grain
            z = np.random.default_rng(seed).standard_normal(red.K.shape[0])
            probe: list = []
            _mechanism_check(red.K, slv, slv.solve(red.K @ z), z, sysm, red, kbar, red.K_ue, probe)
            if not probe:
                v = np.zeros(sysm.ndof)
                if exc.column is not None and exc.column < red.Q.shape[1]:
                    v = np.asarray(red.Q[:, exc.column].todense()).ravel()
                _raise_mechanism(v, sysm, f"Cholesky factorisation failed: {exc}")
            # only mechanisms that no load excites: the shifted factor, refined on the range of K
            slv = _Refined(slv, red.K)
    else:
        slv = _GMRESSolver(red.K, red.groups, solver, red.K_pre, near_null=lambda: _near_null(packing, sysm, red))
    rng = np.random.default_rng(seed)
    z = rng.standard_normal(red.K.shape[0])
    rhs = np.column_stack([red.K_ue, red.K @ z])
    sol = slv.solve(rhs)
    X = sol[:, :6]
    unloaded: list = []  # null vectors that no load excites (see _mechanism_check)
    loads = red.K_ue if sysm.symmetric else None
    _mechanism_check(red.K, slv, sol[:, 6], z, sysm, red, kbar, loads, unloaded)
    if unloaded:
        _collect_unloaded(red.K, slv, sysm, red, kbar, loads, unloaded, rng)
        Mu = np.column_stack(unloaded)  # orthonormal (see _collect_unloaded)
        X = X - Mu @ (Mu.T @ X)
        warnings.warn(
            f"the backbone has {len(unloaded)} mechanism(s) besides the known floppy modes, orthogonal to every "
            "load (a straight chain of 2-contact grains, say): they cannot change C and were projected out "
            "of the displacement fields",
            RuntimeWarning,
            stacklevel=2,
        )
    vol = sysm.volume
    if sysm.symmetric:
        # energy form: exact to second order in the error of X (App. D)
        C_om = sysm.K_ee - red.K_ue.T @ X - X.T @ red.K_ue + X.T @ (red.K @ X)
        C_om = 0.5 * (C_om + C_om.T)
    else:
        C_om = sysm.K_ee - red.K_eu @ X
    C = C_om / vol
    ev = np.linalg.eigvalsh(0.5 * (C + C.T))
    scale = max(float(np.abs(np.diag(C)).max()), 1e-300)
    if not sysm.symmetric and ev.min() < -1e-10 * scale:
        # with K⁽²⁾ the tangent Δ(Ωσ)/Ω vs ε is not an energy Hessian; a negative
        # eigenvalue means the state is unstable under that stress control, not a bug
        warnings.warn(
            f"with geometric stiffness the tangent stiffness has a negative eigenvalue {ev.min():.3e} Pa",
            RuntimeWarning,
            stacklevel=2,
        )
    elif abs(ev).min() <= 1e-10 * scale or (sysm.symmetric and ev.min() <= 1e-10 * scale):
        w, vecs = np.linalg.eigh(0.5 * (C + C.T))
        mode = vecs[:, 0]
        lab = ", ".join(f"{VOIGT_LABELS[k]}:{mode[k]:+.2f}" for k in range(6))
        raise SingularBackbone(
            f"macroscopic mechanism: the stiffness tensor has eigenvalue {w[0]:.3e} Pa "
            f"(largest {w[-1]:.3e} Pa) along the strain mode [{lab}] (Voigt, engineering shears)"
        )
    S = np.linalg.inv(C)
    sliding_info = None
    if sliding:
        C, S, sliding_info = _sliding_moduli(sysm, red, slv, X, C_om, packing.law.mu)
    # The paper's moduli (§II C): diagonal stress increments on the rectangular cell,
    # no shear strain (eq. 22 from the averaged E*, ν*).  These are the ones bounded
    # by eqs. (26)-(27).  The cell free to shear (full 6×6 S) is reported apart.
    paper = _paper_style(C)
    S3_3 = np.linalg.inv(C[:3, :3])
    B = 1.0 / float(S3_3.sum())
    G = float(np.mean([1.0 / (S3_3[a, a] + S3_3[b, b] - 2.0 * S3_3[a, b]) for a, b in ((0, 1), (1, 2), (0, 2))]))
    E = 9.0 * B * G / (3.0 * B + G)
    nu = (3.0 * B - 2.0 * G) / (6.0 * B + 2.0 * G)
    B6 = 1.0 / float(S[:3, :3].sum())
    G6 = 15.0 / float(4.0 * np.trace(S[:3, :3]) - 4.0 * (S[0, 1] + S[0, 2] + S[1, 2]) + 3.0 * np.trace(S[3:, 3:]))
    S3 = np.zeros((6, 6))
    S3[:3, :3] = S3_3
    P = imb["pressure"]
    mat = packing.material
    stats = est.state_statistics(packing, frictional=not frictionless, contacts=c_all, rattler_mask=ratt)
    estd = est.estimates(
        packing,
        frictionless=frictionless,
        slip=slip,
        slip_form=slip_form,
        stats=stats,
        contacts=c_all,
        rattler_mask=ratt,
    ).to_dict()
    # fluctuations (eq. 28): ũ = -X ε for a strain ε; remove the null-space components
    U_full = _remove_null(-(red.Q @ X), sysm)  # (ndof, 6) per unit Voigt strain
    d2 = {}
    for name, sig in (
        ("iso", [np.array([1.0, 1.0, 1.0, 0, 0, 0])]),
        ("dev", [np.array(v, float) for v in ([1, -1, 0, 0, 0, 0], [0, 1, -1, 0, 0, 0], [1, 0, -1, 0, 0, 0])]),
        ("shear", [np.eye(6)[k] for k in (3, 4, 5)]),
    ):
        vals = []
        for s in sig:
            # diagonal stresses act on the rectangular cell (no shear strain), as in the paper
            eps = (S3 if name != "shear" else S) @ s
            vals.append(_delta2(U_full @ eps, eps, sysm, packing.diameter))
        d2[name] = float(np.mean(vals))
    VP, VS = est.wave_speeds(B, G, packing.phi, mat.rho)
    b_r, g_r = est.reduced_moduli(B, G, P, mat) if P > 0 else (math.nan, math.nan)
    g_a = est.g_a(G, stats.z, P, stats.Z_1_3, stats.x0, packing.phi, mat) if (P > 0 and stats.z > 0) else math.nan
    per = _per_direction(C, S)
    per.update(paper)
    per["B_cell6"], per["G_cell6"] = B6, G6
    Bc, Gc = est.voigt_average(C)
    per["B_C"], per["G_C"] = Bc, Gc
    rec = None
    if receding:
        rec = _receding_corrections(sysm, red, slv, X, C_om, packing)
    fields_out = None
    if keep_fields:
        fields_out = np.zeros((6, packing.n, 3))
        Us = (U_full @ S).reshape(sysm.n_backbone, sysm.nd, 6)[:, :3, :]
        fields_out[:, sysm.backbone, :] = np.transpose(Us, (2, 0, 1))
    n_floppy = int(sysm.floppy_grain.size) if sysm.rotations else 3 * sysm.n_backbone
    n_floppy += len(unloaded)
    solver_name = slv.name
    return ModuliResult(
        C=C,
        S=S,
        B=B,
        G=G,
        E=E,
        nu=nu,
        B_apparent=B + P / 3.0,
        G_apparent=G - P,
        per_direction=per,
        estimates=estd,
        Delta2_iso=d2["iso"],
        Delta2_dev=d2["dev"],
        Delta2_shear=d2["shear"],
        VP=VP,
        VS=VS,
        b_r=b_r,
        g_r=g_r,
        g_a=g_a,
        n_backbone=sysm.n_backbone,
        n_floppy=n_floppy,
        n_contacts=len(sysm.contacts),
        solver=solver_name,
        seconds=time.perf_counter() - t0,
        pressure=P,
        kappa=mat.kappa(P) if P > 0 else math.inf,
        phi=packing.phi,
        imbalance=imb,
        options={
            "frictionless": frictionless,
            "receding": receding,
            "slip": slip,
            "slip_form": slip_form,
            "sliding": sliding,
            "geometric": geometric,
            "null_space": null_space,
        },
        receding_corrections=rec,
        sliding=sliding_info,
        extra={"solver_info": {k: v for k, v in slv.info.items() if k != "inner"}},
        displacements=fields_out,
    )


# ---------------------------------------------------------------------------
# full (grain + strain) system: block elimination with the grain factor
# ---------------------------------------------------------------------------


class _FullSolve:
    """Solve the reduced full system [[K, K_ue],[K_eu, K_ee]] x = b with the grain-block solver."""

    def __init__(self, sysm, red, slv, X, C_om):
        self.red, self.slv, self.X = red, slv, X
        self.Cinv = np.linalg.inv(C_om)
        self.sysm = sysm
        self.nr = red.K.shape[0]

    def __call__(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        vec = b.ndim == 1
        if vec:
            b = b[:, None]
        bu, be = b[: self.nr], b[self.nr :]
        y = self.slv.solve(bu)
        y = y[:, None] if y.ndim == 1 else y
        xe = self.Cinv @ (be - self.red.K_eu @ y)
        xu = y - self.X @ xe
        x = np.vstack([xu, xe])
        return x[:, 0] if vec else x

    def contact_disp(self, x: np.ndarray) -> np.ndarray:
        """δu (m, 3, k) of the reduced full vectors x (n_red + 6, k)."""
        xu = self.red.Q @ x[: self.nr]
        g = self.sysm.G_u @ xu + self.sysm.G_e @ x[self.nr :]
        return g.reshape(-1, 3, x.shape[1])

    def load_of_forces(self, df: np.ndarray) -> np.ndarray:
        """ᵀG Δf on the reduced full DOFs for contact force vectors df (m, 3, k)."""
        k = df.shape[2]
        flat = df.reshape(-1, k)
        fu = self.red.Q.T @ (self.sysm.G_u.T @ flat)
        fe = self.sysm.G_e.T @ flat
        return np.vstack([np.asarray(fu), fe])


def _load_directions() -> dict:
    e = np.eye(6)
    dev = np.array([1.0, -1.0, 0, 0, 0, 0]) / math.sqrt(2)
    iso = np.array([1.0, 1.0, 1.0, 0, 0, 0]) / math.sqrt(3)
    out = {}
    for sgn, tag in ((1.0, "+"), (-1.0, "-")):
        for a in range(3):
            out[f"uniaxial_{a + 1}{tag}"] = sgn * e[a]
        out[f"isotropic{tag}"] = sgn * iso
        out[f"deviatoric{tag}"] = sgn * dev
        out[f"shear_23{tag}"] = sgn * e[3]
    return out


def _receding_corrections(sysm, red, slv, X, C_om, packing) -> dict:
    """App. A, eq. (A2): ΔU = −K⁻¹ ΔK U⁽⁰⁾ with the A1 block on contacts whose overlap decreases.

    Returns the relative change of the compliance σ̂·S·σ̂ per load direction.
    """
    fs = _FullSolve(sysm, red, slv, X, C_om)
    c = sysm.contacts
    t1, _ = _tangent_frame(c.normal, c.T)
    coef = np.linalg.norm(c.T, axis=1) / (3.0 * c.N) * sysm.K_N  # A1 off-diagonal term
    dirs = _load_directions()
    names = list(dirs)
    Sig = np.column_stack([dirs[k] for k in names])
    b = np.vstack([np.zeros((fs.nr, Sig.shape[1])), sysm.volume * Sig])
    U0 = fs(b)
    g = fs.contact_disp(U0)  # (m, 3, k)
    gn = np.einsum("ma,mak->mk", c.normal, g)
    rec = gn < 0.0  # the overlap decreases: receding contact
    df = t1[:, :, None] * (coef[:, None] * gn * rec)[:, None, :]
    dU = -fs(fs.load_of_forces(df))
    out = {}
    for k, name in enumerate(names):
        base = float(Sig[:, k] @ U0[fs.nr :, k])
        out[name] = float(Sig[:, k] @ dU[fs.nr :, k]) / base
    # summaries
    for tag in ("+", "-"):
        out[f"uniaxial{tag}"] = float(np.mean([out[f"uniaxial_{a}{tag}"] for a in (1, 2, 3)]))
    out["n_receding_isotropic-"] = int(rec[:, names.index("isotropic-")].sum())
    out["max_abs"] = float(max(abs(v) for k, v in out.items() if not k.startswith("n_")))
    return out


def _sliding_moduli(sysm, red, slv, X, C_om, mu, tol=1e-6, max_iter=30):
    """Moduli with the loading block K^L (eq. A4) on contacts at the Coulomb limit.

    K^L − K^E is of rank one per sliding contact (ΔT along T̂ becomes μΔN), so the
    modified system is solved exactly with the Sherman–Morrison–Woodbury formula
    on top of the symmetric factor.  The loading/unloading choice (the condition
    under eq. A4) is made per load case by an active-set iteration.  The
    resulting S is direction dependent and need not be symmetric.
    """
    c = sysm.contacts
    if math.isinf(mu) or mu == 0.0:
        idx = np.zeros(0, np.int64)
    else:
        idx = np.flatnonzero(np.linalg.norm(c.T, axis=1) >= mu * c.N * (1.0 - tol))
    C = C_om / sysm.volume
    info = {"n_sliding": int(idx.size), "n_loading": [0] * 6}
    if idx.size == 0:
        return C, np.linalg.inv(C), info
    fs = _FullSolve(sysm, red, slv, X, C_om)
    t1, _ = _tangent_frame(c.normal, c.T)
    m = len(c)
    s = idx.size
    # a_c = ᵀG (t̂ at c), b_c = ᵀG (μ K_N n − K_T t̂ at c):  ΔK = Σ a_c b_cᵀ
    ea = np.zeros((m, 3, s))
    eb = np.zeros((m, 3, s))
    ea[idx, :, np.arange(s)] = t1[idx]
    eb[idx, :, np.arange(s)] = mu * sysm.K_N[idx, None] * c.normal[idx] - sysm.K_T[idx, None] * t1[idx]
    Aw = fs.load_of_forces(ea)
    Bw = fs.load_of_forces(eb)
    KA = fs(Aw)
    S_cols = np.zeros((6, 6))
    for k in range(6):
        b = np.zeros(fs.nr + 6)
        b[fs.nr + k] = sysm.volume
        y = fs(b)
        active = np.ones(s, bool)
        for _ in range(max_iter):
            a_idx = np.flatnonzero(active)
            if a_idx.size:
                Msm = np.eye(a_idx.size) + Bw[:, a_idx].T @ KA[:, a_idx]
                x = y - KA[:, a_idx] @ np.linalg.solve(Msm, Bw[:, a_idx].T @ y)
            else:
                x = y
            g = fs.contact_disp(x[:, None])[:, :, 0]
            gn = np.einsum("ma,ma->m", c.normal[idx], g[idx])
            gt = np.einsum("ma,ma->m", t1[idx], g[idx])
            new = sysm.K_T[idx] * gt - mu * sysm.K_N[idx] * gn > 0.0
            if np.array_equal(new, active):
                break
            active = new
        info["n_loading"][k] = int(active.sum())
        S_cols[:, k] = x[fs.nr :]
    S = S_cols
    return np.linalg.inv(S), S, info


# ---------------------------------------------------------------------------
# vibrational density of states
# ---------------------------------------------------------------------------


@dataclass
class Spectrum:
    """Vibrational spectrum of the backbone stiffness matrix.

    ``omega``: bin centres of the angular frequency in units of sqrt(⟨K_N⟩/m)
    (``masses="unit"``: unit masses in the (ũ, RΔθ) variables, i.e. M = 1);
    ``dos``: D(ω) normalised to 1 over the non-null modes; ``eigenvalues``
    (dense method only) in units of ⟨K_N⟩; ``n_soft``: modes with
    λ < ``threshold`` ⟨K_N⟩ besides the known null modes (estimated by
    integration of the KPM density for ``method="kpm"``); ``n_null``: the known
    null modes (3 translations + floppy modes); ``method``.
    """

    omega: np.ndarray
    dos: np.ndarray
    eigenvalues: np.ndarray | None
    n_soft: float
    n_null: int
    threshold: float
    method: str
    lambda_max: float


def spectrum(
    packing: Packing,
    *,
    frictionless: bool = False,
    method: str = "auto",
    masses: str = "unit",
    threshold: float = 1e-3,
    n_bins: int = 100,
    n_moments: int = 400,
    n_vectors: int = 10,
    dense_max: int = 4000,
    seed: int = 0,
) -> Spectrum:
    """Density of vibrational states of K (§V B): dense ``eigvalsh`` for small systems, else KPM.

    Kernel polynomial method: Chebyshev moments of the rescaled matrix with
    ``n_vectors`` random ±1 vectors and Jackson damping (Weisse et al., RMP 78,
    275, 2006); D(ω) = 2ω ρ(ω²).  ``masses="physical"`` uses M = diag(m, m, m,
    I/R², I/R², I/R²) with I = (2/5) m R² instead of unit masses.
    """
    check_range("threshold", threshold, 0.0, math.inf, low_open=True)
    sysm = assemble(packing, frictionless=frictionless)
    K = sysm.K_uu
    nd, nb = sysm.nd, sysm.n_backbone
    kbar = sysm.mean_KN
    if masses == "physical":
        mass = packing.mass[sysm.backbone]
        minv = np.repeat(mass, nd).reshape(nb, nd)
        if nd == 6:
            minv[:, 3:] *= 0.4
        minv = 1.0 / minv.ravel()
        m0 = float(mass.mean())
        Dm = sp.diags(np.sqrt(minv * m0))
        K = (Dm @ K @ Dm).tocsr()
    elif masses != "unit":
        raise ParameterError(f"masses = {masses!r} is not one of ['unit', 'physical']")
    A = K / kbar
    N = A.shape[0]
    n_null = 3 + int(sysm.floppy_grain.size)
    if method == "auto":
        method = "dense" if N <= dense_max else "kpm"
    if method == "dense":
        lam = np.linalg.eigvalsh(A.toarray())
        lam_sorted = np.sort(lam)
        live = lam_sorted[n_null:]
        lmax = float(lam_sorted[-1])
        w = np.sqrt(np.clip(live, 0.0, None))
        hist, edges = np.histogram(w, bins=n_bins, range=(0.0, math.sqrt(max(lmax, 1e-300)) * 1.0001))
        dos = hist / (live.size * np.diff(edges))
        n_soft = float(np.sum(live < threshold))
        return Spectrum(0.5 * (edges[1:] + edges[:-1]), dos, lam_sorted, n_soft, n_null, threshold, "dense", lmax)
    if method != "kpm":
        raise ParameterError(f"method = {method!r} is not one of ['auto', 'dense', 'kpm']")
    lmax = float(spla.eigsh(A, k=1, which="LA", tol=1e-4, return_eigenvectors=False)[0]) * 1.01
    a_s = 0.5 * lmax
    rng = np.random.default_rng(seed)
    R = rng.choice([-1.0, 1.0], size=(N, n_vectors))

    def op(V):
        return (A @ V - a_s * V) / a_s

    nm = int(n_moments)
    mu_k = np.zeros(nm)
    T0 = R
    T1 = op(R)
    mu_k[0] = np.sum(R * T0)
    mu_k[1] = np.sum(R * T1)
    # doubling trick: μ_2k = 2<T_k|T_k> − μ_0, μ_2k+1 = 2<T_k+1|T_k> − μ_1
    for k in range(1, nm // 2):
        if 2 * k < nm:
            mu_k[2 * k] = 2.0 * np.sum(T1 * T1) - mu_k[0]
        T2 = 2.0 * op(T1) - T0
        if 2 * k + 1 < nm:
            mu_k[2 * k + 1] = 2.0 * np.sum(T2 * T1) - mu_k[1]
        T0, T1 = T1, T2
    mu_k /= N * n_vectors
    kk = np.arange(nm)
    g = ((nm - kk + 1) * np.cos(np.pi * kk / (nm + 1)) + np.sin(np.pi * kk / (nm + 1)) / np.tan(np.pi / (nm + 1))) / (
        nm + 1
    )
    # density in λ on a fine grid of x = cos θ (Chebyshev nodes avoid the end points)
    ngrid = 4 * nm
    th = np.pi * (np.arange(ngrid) + 0.5) / ngrid
    x = np.cos(th)
    Tk = np.cos(np.outer(kk, th))
    rho_x = (g[0] * mu_k[0] + 2.0 * (g[1:, None] * mu_k[1:, None] * Tk[1:]).sum(axis=0)) / (np.pi * np.sqrt(1 - x**2))
    lam = a_s * (x + 1.0)
    rho_l = np.clip(rho_x / a_s, 0.0, None)
    order = np.argsort(lam)
    lam, rho_l = lam[order], rho_l[order]
    # remove the null modes' weight (fraction n_null/N at λ = 0)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho_l[1:] + rho_l[:-1]) * np.diff(lam))])
    n_below = float(np.interp(threshold, lam, cum) * N)
    n_soft = max(n_below - n_null, 0.0)
    w_edges = np.linspace(0.0, math.sqrt(lmax), n_bins + 1)
    wc = 0.5 * (w_edges[1:] + w_edges[:-1])
    dos = 2.0 * wc * np.interp(wc**2, lam, rho_l)
    tot = np.sum(dos * np.diff(w_edges))
    if tot > 0:
        dos /= tot
    return Spectrum(wc, dos, None, n_soft, n_null, threshold, "kpm", lmax)
