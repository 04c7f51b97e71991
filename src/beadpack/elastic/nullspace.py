"""The null space of the grain block (§II C, App. B): its removal, and the detection of any other mechanism.

* :func:`_reduce`: ``"eliminate"`` (pin one grain's translations, drop each floppy mode's
  direction with an orthonormal local basis) or ``"penalty"`` (springs on a grain and along
  each floppy mode); both give the same moduli to round-off;
* :func:`_mechanism_check`, :func:`_collect_unloaded`: a randomised solve (K⁻¹K z must return z)
  exposes any further null vector; one that no load excites is collected and projected out,
  one that a load sees raises :class:`~beadpack.core.errors.SingularBackbone` naming its grains;
* :func:`_remove_null`: projection of displacement fields off the translations and floppy modes
  (for Δ², eq. 28); :func:`_near_null`: the rigid-body modes, the AMG coarse spaces.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from beadpack.core.errors import ParameterError, SingularBackbone
from beadpack.elastic.amg import rigid_body_modes
from beadpack.elastic.assembly import StiffnessSystem
from beadpack.elastic.solvers import _Solver
from beadpack.engine.state import Packing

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


def _congruence(
    K: sp.csr_matrix, plain: np.ndarray, fl: np.ndarray, Bf: sp.csr_matrix | None, symmetric: bool
) -> sp.csr_matrix:
    """Qᵀ K Q for Q = [identity columns at the DOFs ``plain`` | Bf on the floppy DOFs ``fl``], by blocks.

    The plain block is a submatrix of K, exact (and exactly symmetric when K is).  For a symmetric K the
    floppy rows are computed from the few rows ``fl`` and mirrored, and their own block is symmetrised, so the
    result is symmetric bit for bit; no product touches the whole of K.
    """
    K_pp = K[plain][:, plain]
    if Bf is None:
        return K_pp.tocsr()
    K_f = K[fl]
    K_fp = Bf.T @ K_f[:, plain]
    K_ff = Bf.T @ (K_f[:, fl] @ Bf)
    if symmetric:
        K_pf = K_fp.T
        K_ff = 0.5 * (K_ff + K_ff.T)
    else:
        K_pf = K[plain][:, fl] @ Bf
    return sp.vstack([sp.hstack([K_pp, K_pf], format="csr"), sp.hstack([K_fp, K_ff], format="csr")], format="csr")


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
        groups = [plain_idx // nd]
        # U_full = Q U_red: identity columns for the plain DOFs, then each floppy grain's 5-vector basis
        E = sp.csr_matrix((np.ones(plain_idx.size), (plain_idx, np.arange(plain_idx.size))), (ndof, plain_idx.size))
        Q, Bf = E, None
        if sysm.floppy_grain.size:
            B = _householder_complements(sysm.floppy_mode)  # (f, 6, 5)
            f = B.shape[0]
            r = (6 * np.arange(f)[:, None, None] + np.arange(6)[None, :, None]) * np.ones((1, 1, 5), np.int64)
            cc = (5 * np.arange(f)[:, None, None] + np.arange(5)[None, None, :]) * np.ones((1, 6, 1), np.int64)
            Bf = sp.csr_matrix((B.ravel(), (r.ravel(), cc.ravel())), shape=(6 * f, 5 * f))  # on the DOFs fl_dofs
            F = sp.csr_matrix((np.ones(6 * f), (fl_dofs, np.arange(6 * f))), (ndof, 6 * f))
            Q = sp.hstack([E, F @ Bf], format="csr")
            groups.append(np.repeat(sysm.floppy_grain, 5))
        K = _congruence(sysm.K_uu, plain_idx, fl_dofs, Bf, sysm.symmetric)
        pre = None if sysm.K1_uu is None else _congruence(sysm.K1_uu, plain_idx, fl_dofs, Bf, True)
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


def _near_null(packing: Packing, sysm: StiffnessSystem, red: _Reduced) -> np.ndarray:
    """Rigid-body motions of the backbone in the reduced DOFs (the AMG coarse spaces)."""
    b = sysm.backbone
    return np.asarray(red.Q.T @ rigid_body_modes(packing.pos[b], packing.radius[b], sysm.rotations))


def _mechanism_check(K, solver: _Solver, X_test: np.ndarray, z: np.ndarray, sysm, red: _Reduced, kbar: float,
                     loads: np.ndarray | None = None, found: list | None = None, *,
                     floor: np.ndarray | None = None):  # fmt: skip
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
        coupling = _load_coupling(m, loads, floor)
        if coupling >= 1e-8:
            m = _purify(K, solver, m, found, kbar)
            coupling = _load_coupling(m, loads, floor)
        if coupling < 1e-8:
            found.append(m)
            return rel
        why += f", coupling to the loads {coupling:.1e}"
    _raise_mechanism(red.Q @ dz, sysm, why)
    return rel


def _collect_unloaded(K, slv: _Solver, sysm, red: _Reduced, kbar: float, loads: np.ndarray, found: list, rng,
                      block: int = 8, max_vectors: int = 512, *, floor: np.ndarray | None = None) -> None:  # fmt: skip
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
            coupling = _load_coupling(u, loads, floor)
            if coupling >= 1e-8:
                u = _purify(K, slv, u, found, kbar)
                coupling = _load_coupling(u, loads, floor)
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


def _load_coupling(m: np.ndarray, loads: np.ndarray, floor: np.ndarray | None = None) -> float:
    """Largest |mᵀ b| / max(‖b‖, floor) over the load columns b, for a unit vector m.

    ``floor`` (one per column) is the size of the contact force increments of a unit strain
    (:func:`load_floor`).  In a packing where every grain is a centre of symmetry the net load
    columns cancel to round-off, and dividing by their own norm would make a load-free mechanism
    (the counter-rotation of two sublattices) look coupled.
    """
    den = np.linalg.norm(loads, axis=0)
    if floor is not None:
        den = np.maximum(den, floor)
    return float((np.abs(m @ loads) / np.maximum(den, 1e-300)).max())


def load_floor(sysm: StiffnessSystem) -> np.ndarray:
    """Norm of the contact force increments of each unit strain, before they are summed onto the grains."""
    m = sysm.k_blocks.shape[0]
    F = np.einsum("mij,mjk->mik", sysm.k_blocks, np.asarray(sysm.G_e).reshape(m, 3, -1))
    return np.linalg.norm(F.reshape(3 * m, -1), axis=0)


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
