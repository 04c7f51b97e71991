"""Enthalpy minimisation of frictionless packings under isotropic stress.

Without friction the equilibrium states under a prescribed stress P are the
local minima of the enthalpy ``H = Σ_c (2/5) N_c h_c + P Ω`` (Hertz energy plus
the work of the applied stress) with respect to the grain positions and the
three cell lengths.  After the dynamic (MD) compression of a gas has jammed the
grains, a quasi-Newton minimisation (L-BFGS) reaches the equilibrium criteria
in a small fraction of the MD steps near jamming; the structure is the one that
the compression made, only the last creep is skipped.  Used by the frictionless
stages of series A, A0 and C (docs/model.md, "fast path").

Variables are scaled so that one criterion threshold means the same gradient
everywhere: reduced grain coordinates times L_ref/a (about the position in
diameters), and ``n ln L_α`` for the cell, so that a gradient component of ``g`` is a force of ``g / a`` on a grain or
a stress error of ``g a² / (Ω / n)`` on the cell.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba as nb
import numpy as np
from scipy.optimize import minimize

from beadpack.core.validate import check_int, check_range
from beadpack.engine.geometry import min_image, minimum_image, pair_sums
from beadpack.engine.hertz import hertz_force_1
from beadpack.engine.neighbours import build_pairs, remap_history
from beadpack.engine.state import Packing


@nb.njit(cache=True, parallel=True)
def _hertz_pairs(pos, radius, L, pair_i, pair_j, e_tilde, out):
    """Per-pair Hertz energy, force on j, and diagonal virial; frictionless."""
    m = pair_i.shape[0]
    for k in nb.prange(m):
        i = pair_i[k]
        j = pair_j[k]
        dx = min_image(pos[j, 0] - pos[i, 0], L[0])
        dy = min_image(pos[j, 1] - pos[i, 1], L[1])
        dz = min_image(pos[j, 2] - pos[i, 2], L[2])
        rs = radius[i] + radius[j]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rs * rs:
            for c in range(7):
                out[k, c] = 0.0
            continue
        d = math.sqrt(d2)
        h = rs - d
        nf = hertz_force_1(h, radius[i] * radius[j] / rs, e_tilde)
        out[k, 0] = 0.4 * nf * h
        s = nf / d
        out[k, 1] = s * dx
        out[k, 2] = s * dy
        out[k, 3] = s * dz
        out[k, 4] = s * dx * dx
        out[k, 5] = s * dy * dy
        out[k, 6] = s * dz * dz


class _Enthalpy:
    def __init__(self, p: Packing, pressure: float, skin: float):
        self.p = p
        self.P = pressure
        self.skin = skin
        self.a = p.diameter
        self.n = p.n
        self.et = p.material.E_tilde
        self.evals = 0
        self.L_ref = p.L.copy()
        self._build(p.pos, p.L)

    def _build(self, pos, L):
        self.pi, self.pj = build_pairs(pos, self.p.radius, L, self.skin)
        self.ref_pos = pos.copy()
        self.ref_L = L.copy()
        self.out = np.zeros((self.pi.shape[0], 7))

    def unpack(self, x):
        n = self.n
        L = np.exp(x[3 * n :] / n)
        # reduced coordinates: the grains follow the cell affinely
        pos = (x[: 3 * n].reshape(n, 3) * (self.a * L / self.L_ref)) % L
        return pos, L

    def __call__(self, x):
        self.evals += 1
        pos, L = self.unpack(x)
        # rebuild when a grain may have crossed the skin (non-affine motion + strain)
        ds = minimum_image(pos / L - self.ref_pos / self.ref_L, 1.0)
        dmax = float(np.sqrt(((ds * L) ** 2).sum(axis=1).max()))
        strain = float(np.abs(L / self.ref_L - 1).max())
        if 2 * dmax + 2 * strain * (self.a + self.skin) > self.skin:
            self._build(pos, L)
        _hertz_pairs(pos, self.p.radius, L, self.pi, self.pj, self.et, self.out)
        vol = float(np.prod(L))
        energy = float(self.out[:, 0].sum()) + self.P * vol
        f = pair_sums(self.pi, self.pj, self.out[:, 1:4], self.n)
        virial = self.out[:, 4:7].sum(axis=0)
        g = np.empty(3 * self.n + 3)
        g[: 3 * self.n] = (-f * (self.a * L / self.L_ref)).ravel()
        # dH/d(n ln L_a) = (Ω (P − σ_aa)) / n
        g[3 * self.n :] = (vol * self.P - virial) / self.n
        return energy, g


@dataclass
class MinimizeReport:
    """What :func:`minimize_enthalpy` did: L-BFGS iterations and energy evaluations, whether it met its
    gradient tolerance, its message, and the largest remaining gradients in the units of the equilibrium
    criteria (force / (a²P), cell stress error / P)."""

    iterations: int
    evaluations: int
    success: bool
    message: str
    max_grad_force: float
    max_grad_cell: float

    def to_dict(self) -> dict:
        return asdict(self)


def minimize_enthalpy(
    p: Packing,
    pressure: float,
    *,
    force_tol: float = 1e-4,
    stress_tol: float = 1e-4,
    max_iter: int = 20_000,
    skin: float | None = None,
) -> MinimizeReport:
    """Relax a frictionless packing (in place) to an enthalpy minimum under isotropic ``pressure``.

    Stops when every net force is below ``0.5 force_tol · a²P`` and every
    diagonal stress within ``0.5 stress_tol · P`` of the target (half the
    equilibrium criteria, for margin).  Velocities and spins are zeroed and the
    Verlet list is rebuilt (tangential history is kept for the surviving pairs).
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("force_tol", force_tol, 0.0, math.inf, low_open=True)
    check_range("stress_tol", stress_tol, 0.0, math.inf, low_open=True)
    check_int("max_iter", max_iter, 1)
    skin = 0.1 * p.diameter if skin is None else check_range("skin", skin, 0.0, math.inf, low_open=True)
    fun = _Enthalpy(p, pressure, skin)
    n = p.n
    a = p.diameter
    x0 = np.concatenate([(p.pos / a).ravel(), n * np.log(p.L)])
    # gradient thresholds equivalent to the criteria (module docstring)
    g_force = 0.5 * force_tol * a * a * pressure * a
    g_cell = 0.5 * stress_tol * pressure * float(np.prod(p.L)) / n
    gtol = min(g_force, g_cell)
    res = minimize(
        fun, x0, jac=True, method="L-BFGS-B",
        options={"maxiter": max_iter, "maxfun": 2 * max_iter, "gtol": gtol, "ftol": 0.0, "maxcor": 20},
    )  # fmt: skip
    pos, L = fun.unpack(res.x)
    old_i, old_j, old_t, old_h = p.pair_i, p.pair_j, p.tangential, p.h_prev
    p.pos = np.ascontiguousarray(pos)
    p.L = L
    p.vel[:] = 0.0
    p.omega[:] = 0.0
    p.L_dot[:] = 0.0
    ni, nj = build_pairs(p.pos, p.radius, p.L, p.skin if p.skin > 0 else skin)
    t, h = remap_history(old_i, old_j, old_t, old_h, ni, nj, n)
    p.pair_i, p.pair_j, p.tangential, p.h_prev = ni, nj, t, h
    # the stored overlaps are the current ones, so that nothing looks like unloading
    p.h_prev = np.maximum(p.pair_geometry()[2], 0.0)
    p.nbr_pos = p.pos.copy()
    p.nbr_L = p.L.copy()
    p.skin = p.skin if p.skin > 0 else skin
    p.integrator = None  # the cell moved: the next Simulation re-evaluates its parameters
    p.cell_gain = None
    g = np.abs(res.jac)
    return MinimizeReport(
        iterations=int(res.nit),
        evaluations=int(fun.evals),
        success=bool(res.success),
        message=str(res.message),
        max_grad_force=float(g[: 3 * n].max()) / (a * a * pressure * a),
        max_grad_cell=float(g[3 * n :].max()) * n / (pressure * float(np.prod(p.L))),
    )
