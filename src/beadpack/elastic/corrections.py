"""Corrections of App. A on the solved system: receding contacts (eqs. A1–A2) and sliding contacts (eq. A4).

Both reuse the grain-block solver through :class:`_FullSolve` (block elimination of the
grain + strain system): the receding block is a first-order correction per load direction, the
sliding block a rank-one change per contact at the Coulomb limit, solved exactly
(Sherman–Morrison–Woodbury) with a per-load-case active set.
"""

from __future__ import annotations

import math

import numpy as np

from beadpack.elastic.stiffness import _tangent_frame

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
