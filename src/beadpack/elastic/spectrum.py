"""Vibrational density of states of the backbone stiffness matrix (§V B): dense eigenvalues or kernel polynomials.

The soft modes of poorly coordinated networks show here as an excess of low frequencies; the
known null modes (3 translations, the floppy rotations of divalent grains) are counted apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_range
from beadpack.elastic.assembly import assemble
from beadpack.elastic.options import StiffnessModel
from beadpack.engine.network import ContactNetwork
from beadpack.engine.state import Packing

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
    model: StiffnessModel | None = None,
    *,
    network: ContactNetwork | None = None,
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
    I/R², I/R², I/R²) with I = (2/5) m R² instead of unit masses.  ``model`` (default
    ``StiffnessModel()``) and ``network`` are those of :func:`~beadpack.elastic.assembly.assemble`.
    """
    check_range("threshold", threshold, 0.0, math.inf, low_open=True)
    sysm = assemble(packing, model, network=network)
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
