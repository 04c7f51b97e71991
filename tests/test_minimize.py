"""The enthalpy minimiser's L-BFGS (engine/minimize.py) against functions whose minimum is known exactly."""

from __future__ import annotations

import numpy as np

from beadpack.engine.minimize import _lbfgs, _lbfgs_direction


class _Counted:
    """``x → (f, ∇f)`` with the evaluation counter that ``_lbfgs`` reads."""

    def __init__(self, fg):
        self.fg = fg
        self.evals = 0

    def __call__(self, x):
        self.evals += 1
        return self.fg(x)


def test_two_loop_direction_is_the_bfgs_inverse_hessian_product():
    """The two-loop recursion gives −H g, H the BFGS updates of H₀ = γ I by the stored pairs, oldest first, formed
    densely: one pair, and a full ring buffer whose newest row is not the last (the wrap-around)."""
    rng = np.random.default_rng(0)
    N, m = 9, 4
    for count, newest in [(1, 2), (4, 1), (3, 0)]:
        g = rng.standard_normal(N)
        S = np.zeros((m, N))
        Y = np.zeros((m, N))
        rho = np.zeros(m)
        gamma = 0.7
        H = gamma * np.eye(N)
        for t in range(count - 1, -1, -1):  # oldest first
            k = (newest - t) % m
            s = rng.standard_normal(N)
            y = s + 0.3 * rng.standard_normal(N)  # s·y > 0
            S[k], Y[k], rho[k] = s, y, 1 / (s @ y)
            V = np.eye(N) - rho[k] * np.outer(y, s)
            H = V.T @ H @ V + rho[k] * np.outer(s, s)
        d = np.empty(N)
        _lbfgs_direction(g, S, Y, rho, newest, count, gamma, d)
        assert np.allclose(d, -H @ g, rtol=1e-10, atol=1e-12 * np.abs(H @ g).max())


def test_lbfgs_finds_the_minimum_of_an_ill_conditioned_quadratic():
    """f = ½ (x − c)ᵀ A (x − c), condition number 1e4: x → c, to the accuracy that the gradient tolerance implies."""
    rng = np.random.default_rng(1)
    N = 200
    q, _ = np.linalg.qr(rng.standard_normal((N, N)))
    lam = np.logspace(0, 4, N)
    A = (q * lam) @ q.T
    c = rng.standard_normal(N)
    fun = _Counted(lambda x: (0.5 * (x - c) @ A @ (x - c), A @ (x - c)))
    gtol = 1e-8
    x, g, nit, ok, msg = _lbfgs(fun, np.zeros(N), gtol, 5000, 10_000)
    assert ok, msg
    assert np.abs(g).max() <= gtol
    assert np.allclose(g, A @ (x - c), rtol=0, atol=1e-15 * np.abs(A).max() * np.abs(c).max() * N)
    # |x − c| ≤ |g| / λ_min, with λ_min = 1
    assert np.linalg.norm(x - c) <= np.linalg.norm(g) * 1.0001


def test_lbfgs_finds_the_rosenbrock_minimum():
    """The Rosenbrock valley (minimum at 1, …, 1), far from quadratic: the line search's and the update's test."""

    def fg(x):
        f = np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
        g = np.zeros_like(x)
        g[:-1] = -400 * x[:-1] * (x[1:] - x[:-1] ** 2) - 2 * (1 - x[:-1])
        g[1:] += 200 * (x[1:] - x[:-1] ** 2)
        return f, g

    fun = _Counted(fg)
    x, g, nit, ok, msg = _lbfgs(fun, np.full(10, -1.2), 1e-9, 5000, 10_000, first_step=0.1)
    assert ok, msg
    assert np.allclose(x, 1.0, rtol=0, atol=1e-8)
    assert fun.evals <= 2 * nit + 20  # the line search mostly takes its first trial


def test_lbfgs_reports_the_iteration_limit():
    """Stopped by max_iter, it says so and does not claim success."""
    fun = _Counted(lambda x: (float(np.sum(np.logspace(0, 6, x.size) * x**2)), 2 * np.logspace(0, 6, x.size) * x))
    x, g, nit, ok, msg = _lbfgs(fun, np.ones(50), 1e-12, 3, 100)
    assert (nit, ok) == (3, False)
    assert "ITERATIONS" in msg
