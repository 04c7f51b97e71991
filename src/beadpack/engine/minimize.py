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
import warnings
from dataclasses import asdict, dataclass

import numba as nb
import numpy as np
from scipy.optimize import line_search

from beadpack.core.validate import check_int, check_range
from beadpack.engine.geometry import min_image, pair_sums
from beadpack.engine.hertz import hertz_force_1
from beadpack.engine.neighbours import build_pairs, remap_history
from beadpack.engine.state import Packing


@nb.njit(cache=True)
def _hertz_pairs(pos, radius, L, pair_i, pair_j, e_tilde, out):
    """Per-pair Hertz energy, force on j, and diagonal virial; frictionless.

    Serial: between two evaluations the serial L-BFGS recursion lets the threads sleep, and waking them made a
    parallel loop cost 0.85 ms an evaluation against 0.19 ms serial (n = 4000, 2 threads, docs/protocols.md).
    """
    m = pair_i.shape[0]
    for k in range(m):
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


@nb.njit(cache=True)
def _unpack_positions(x, scale, L, pos):
    """Grain positions ``(x[:3n] reshaped · scale) mod L`` into ``pos`` (n, 3), in one pass."""
    n = pos.shape[0]
    for i in range(n):
        for a in range(3):
            pos[i, a] = (x[3 * i + a] * scale[a]) % L[a]


@nb.njit(cache=True)
def _max_drift(pos, L, ref_pos, ref_L):
    """Largest non-affine displacement ``|minimum_image(pos/L − ref_pos/ref_L, 1) · L|`` since the list build."""
    n = pos.shape[0]
    worst = 0.0
    for i in range(n):
        s = 0.0
        for a in range(3):
            d = min_image(pos[i, a] / L[a] - ref_pos[i, a] / ref_L[a], 1.0) * L[a]  # reduced: |·| < 1
            s += d * d
        if s > worst:
            worst = s
    return math.sqrt(worst)


@nb.njit(cache=True)
def _energy_gradient(out, f, scale, vol, pressure, g):
    """Enthalpy and its gradient (module docstring's variables) from the per-pair table ``out`` of
    :func:`_hertz_pairs` and the net forces ``f`` (n, 3); ``g`` (3n + 3) is written."""
    n = f.shape[0]
    energy = 0.0
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    for k in range(out.shape[0]):
        energy += out[k, 0]
        v0 += out[k, 4]
        v1 += out[k, 5]
        v2 += out[k, 6]
    for i in range(n):
        for a in range(3):
            g[3 * i + a] = -f[i, a] * scale[a]
    # dH/d(n ln L_a) = (Ω (P − σ_aa)) / n
    g[3 * n] = (vol * pressure - v0) / n
    g[3 * n + 1] = (vol * pressure - v1) / n
    g[3 * n + 2] = (vol * pressure - v2) / n
    return energy + pressure * vol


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
        self.pos = np.empty((p.n, 3))
        self._build(p.pos, p.L)

    def _build(self, pos, L):
        self.pi, self.pj = build_pairs(pos, self.p.radius, L, self.skin)
        self.ref_pos = pos.copy()
        self.ref_L = L.copy()
        self.out = np.zeros((self.pi.shape[0], 7))

    def _positions(self, x, pos):
        """The cell lengths and grain positions (into ``pos``) of the variables ``x``; returns ``(L, scale)``."""
        L = np.exp(x[3 * self.n :] / self.n)
        # reduced coordinates: the grains follow the cell affinely
        scale = self.a * L / self.L_ref
        _unpack_positions(x, scale, L, pos)
        return L, scale

    def unpack(self, x):
        pos = np.empty((self.n, 3))
        return pos, self._positions(x, pos)[0]

    def __call__(self, x):
        self.evals += 1
        n = self.n
        pos = self.pos
        L, scale = self._positions(x, pos)
        # rebuild when a grain may have crossed the skin (non-affine motion + strain)
        dmax = _max_drift(pos, L, self.ref_pos, self.ref_L)
        strain = float(np.abs(L / self.ref_L - 1).max())
        if 2 * dmax + 2 * strain * (self.a + self.skin) > self.skin:
            self._build(pos, L)
        _hertz_pairs(pos, self.p.radius, L, self.pi, self.pj, self.et, self.out)
        f = pair_sums(self.pi, self.pj, self.out[:, 1:4], n)
        g = np.empty(3 * n + 3)
        energy = _energy_gradient(self.out, f, scale, float(L[0] * L[1] * L[2]), self.P, g)
        return energy, g


@nb.njit(cache=True)
def _lbfgs_direction(g, S, Y, rho, newest, count, gamma, d):
    """The L-BFGS search direction ``d = −H g`` by the two-loop recursion (Nocedal & Wright, Alg. 7.4) over the
    ``count`` newest pairs ``(S[k], Y[k])`` of the ring buffer (``newest`` its last row), ``H₀ = gamma I``.

    Each update of ``d`` also forms the next pair's dot product with it (the same sums in the same order), so
    that ``d`` is swept once per pair, not twice: the recursion is bound by reading the buffers.
    """
    m, N = S.shape
    alpha = np.zeros(m)
    for c in range(N):
        d[c] = -g[c]
    if count == 0:
        return
    k = newest
    s = 0.0
    for c in range(N):
        s += S[k, c] * d[c]
    for t in range(count):
        k = (newest - t) % m
        a = rho[k] * s
        alpha[k] = a
        s = 0.0
        if t + 1 < count:
            k1 = (newest - t - 1) % m
            for c in range(N):
                d[c] -= a * Y[k, c]
                s += S[k1, c] * d[c]
        else:
            k1 = (newest - count + 1) % m  # the oldest pair opens the second loop
            for c in range(N):
                d[c] = (d[c] - a * Y[k, c]) * gamma
                s += Y[k1, c] * d[c]
    for t in range(count - 1, -1, -1):
        k = (newest - t) % m
        w = alpha[k] - rho[k] * s
        s = 0.0
        if t > 0:
            k1 = (newest - t + 1) % m
            for c in range(N):
                d[c] += w * S[k, c]
                s += Y[k1, c] * d[c]
        else:
            for c in range(N):
                d[c] += w * S[k, c]


class _Cached:
    """``fun(x) → (f, g)`` as the separate ``f`` and ``g`` that :func:`scipy.optimize.line_search` calls,
    each point evaluated once."""

    def __init__(self, fun):
        self.fun = fun
        self.x = None
        self.f = 0.0
        self.g = None

    def __call__(self, x):
        if self.x is None or not np.array_equal(x, self.x):
            self.f, self.g = self.fun(x)
            self.x = x.copy()
        return self.f, self.g


def _lbfgs(fun, x0: np.ndarray, gtol: float, max_iter: int, max_eval: int, memory: int = 20,
           first_step: float = 1e-4):  # fmt: skip
    """Unconstrained L-BFGS until ``max|∇f| ≤ gtol``; returns ``(x, g, iterations, success, message)``.

    The quasi-Newton update of scipy's L-BFGS-B without bounds (the same ``memory`` pairs, ``H₀ = (s·y)/(y·y)``,
    an update skipped when ``s·y`` is not positive) and :func:`scipy.optimize.line_search` (strong Wolfe) for the
    step.  The first step, and the first after a restart, goes along −∇f and moves no variable by more than
    ``first_step`` (in diameters for a grain); the line search lengthens it as far as the Wolfe conditions allow.
    A failed line search clears the memory and restarts along −∇f.  ``fun(x) → (f, ∇f)`` counts its calls in
    ``fun.evals``, which ``max_eval`` bounds.  L-BFGS-B's compact form and Cauchy point cost about 2 ms an
    iteration at n = 4000, twice the energy evaluation; the two-loop recursion costs about 0.36 ms
    (docs/protocols.md, "The minimiser's own L-BFGS").
    """
    cached = _Cached(fun)
    x = np.array(x0, dtype=float)
    f, g = cached(x)
    N = x.shape[0]
    S = np.zeros((memory, N))
    Y = np.zeros((memory, N))
    rho = np.zeros(memory)
    newest, count, gamma = memory - 1, 0, 1.0
    d = np.empty(N)
    restarted = False
    for it in range(max_iter):
        if float(np.abs(g).max()) <= gtol:
            return x, g, it, True, "CONVERGENCE: max |gradient| <= gtol"
        if fun.evals >= max_eval:
            return x, g, it, False, "STOP: TOTAL NO. OF F,G EVALUATIONS EXCEEDS LIMIT"
        if count:
            _lbfgs_direction(g, S, Y, rho, newest, count, gamma, d)
        else:
            # a first step that moves nothing by more than first_step; the line search lengthens it
            np.multiply(g, -first_step / float(np.abs(g).max()), out=d)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "The line search algorithm")  # a failure returns None
            alpha = line_search(lambda z: cached(z)[0], lambda z: cached(z)[1], x, d, g, f, c1=1e-4, c2=0.9)[0]
        if alpha is None:
            if restarted or not count:
                return x, g, it, False, "ABNORMAL: the line search failed along the steepest descent"
            count, restarted = 0, True  # forget the curvature pairs, restart along −∇f
            continue
        restarted = False
        x_new = x + alpha * d
        f_new, g_new = cached(x_new)
        s = x_new - x
        y = g_new - g
        sy = float(s @ y)
        if sy > 0.0:
            newest = (newest + 1) % memory
            S[newest] = s
            Y[newest] = y
            rho[newest] = 1.0 / sy
            count = min(count + 1, memory)
            gamma = sy / float(y @ y)
        x, f, g = x_new, f_new, g_new
    if float(np.abs(g).max()) <= gtol:
        return x, g, max_iter, True, "CONVERGENCE: max |gradient| <= gtol"
    return x, g, max_iter, False, "STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT"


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
    x, jac, nit, success, message = _lbfgs(fun, x0, gtol, max_iter, 2 * max_iter)
    pos, L = fun.unpack(x)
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
    g = np.abs(jac)
    return MinimizeReport(
        iterations=int(nit),
        evaluations=int(fun.evals),
        success=bool(success),
        message=message,
        max_grad_force=float(g[: 3 * n].max()) / (a * a * pressure * a),
        max_grad_cell=float(g[3 * n :].max()) * n / (pressure * float(np.prod(p.L))),
    )
