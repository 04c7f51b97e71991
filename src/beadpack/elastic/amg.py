"""Algebraic multigrid preconditioner for the grain stiffness block K (eq. 14).

Large packings (n ≳ 10 000), and well-coordinated ones from n ≈ 3000 (z* ≥ 5.5,
:func:`beadpack.elastic.solvers.choose_method`), make the sparse Cholesky factor of K expensive: the
periodic cell's top separator couples thousands of DOFs densely (measured for
n = 32 000: 2.2e12 flops, 41 s on one core).  Smoothed-aggregation AMG
(pyamg, Vaněk–Mandel–Brezina) builds a hierarchy whose coarse spaces contain
the rigid-body motions of grain clusters (3 translations, 3 rotations with
the grains' own rotations following, Δθ_i = ω), the near-null space of a
contact network.  pyamg does the setup; the V-cycle here runs all
right-hand sides at once (one pass over each matrix for every load case), with
symmetric multicolour Gauss–Seidel smoothing (parallel over the grains of one
colour; serial on levels under :data:`PARALLEL_MIN_ROWS` rows), so that it is a symmetric positive
preconditioner for the block CG of :mod:`beadpack.elastic.solvers`.  Up to :data:`WIDTH` right-hand sides
are held in registers (:func:`padded`).
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np
import scipy.sparse as sp

try:  # optional extra: pip install "beadpack[fast]"
    import pyamg

    HAVE_PYAMG = True
except ImportError:  # pragma: no cover - depends on the environment
    pyamg = None
    HAVE_PYAMG = False


#: the kernels below keep WIDTH right-hand sides in registers; :func:`padded` widens fewer to WIDTH zero-padded
#: columns.  Eight doubles are one cache line per gathered row of X: the six load cases and the mechanism probe of
#: ``moduli`` (7 columns) ran 1.6× slower through the generic loop (n = 4000, 2 threads).
WIDTH = 8


#: levels with fewer rows are smoothed by the serial Gauss–Seidel sweep even when numba has several threads
PARALLEL_MIN_ROWS = 10_000


def padded(B: np.ndarray) -> np.ndarray:
    """B (n, k) as a C-contiguous (n, WIDTH) array with zero columns after the k given, when k < WIDTH."""
    B = np.ascontiguousarray(B, dtype=np.float64)
    if B.ndim != 2 or B.shape[1] >= WIDTH:
        return B
    out = np.zeros((B.shape[0], WIDTH))
    out[:, : B.shape[1]] = B
    return out


@nb.njit(cache=True, inline="always")
def _row_times8(indptr, indices, data, X, i, s):  # pragma: no cover - compiled
    """The tuple s (8 values) minus row i of A times X (n, 8), accumulated in registers."""
    s0, s1, s2, s3, s4, s5, s6, s7 = s
    for p in range(indptr[i], indptr[i + 1]):
        a = data[p]
        j = indices[p]
        s0 -= a * X[j, 0]
        s1 -= a * X[j, 1]
        s2 -= a * X[j, 2]
        s3 -= a * X[j, 3]
        s4 -= a * X[j, 4]
        s5 -= a * X[j, 5]
        s6 -= a * X[j, 6]
        s7 -= a * X[j, 7]
    return s0, s1, s2, s3, s4, s5, s6, s7


@nb.njit(cache=True, parallel=True)
def _spmm(indptr, indices, data, X, out):  # pragma: no cover - compiled
    """out = A X for CSR A and a row-major dense X (n, k)."""
    n, k = out.shape
    for i in nb.prange(n):
        if k == WIDTH:
            s = _row_times8(indptr, indices, data, X, i, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            for c in range(WIDTH):
                out[i, c] = -s[c]
            continue
        for c in range(k):
            out[i, c] = 0.0
        for p in range(indptr[i], indptr[i + 1]):
            a = data[p]
            j = indices[p]
            for c in range(k):
                out[i, c] += a * X[j, c]


@nb.njit(cache=True, inline="always")
def _relax_row(indptr, indices, data, inv_diag, X, B, i, acc):  # pragma: no cover - compiled
    """Gauss–Seidel update of row i for every right-hand side (``acc``: scratch of length k ≠ WIDTH)."""
    k = X.shape[1]
    d = inv_diag[i]
    if k == WIDTH:
        s = _row_times8(
            indptr, indices, data, X, i, (B[i, 0], B[i, 1], B[i, 2], B[i, 3], B[i, 4], B[i, 5], B[i, 6], B[i, 7])
        )
        for c in range(WIDTH):
            X[i, c] += s[c] * d
        return
    for c in range(k):
        acc[c] = B[i, c]
    for p in range(indptr[i], indptr[i + 1]):
        a = data[p]
        j = indices[p]
        for c in range(k):
            acc[c] -= a * X[j, c]
    for c in range(k):
        X[i, c] += acc[c] * d


@nb.njit(cache=True, parallel=True)
def _gauss_seidel(indptr, indices, data, inv_diag, X, B, rows, group_ptr, colour_ptr, forward):  # pragma: no cover
    """One multicolour block Gauss–Seidel sweep on A X = B, in place.

    ``rows`` lists the rows by colour, then group (a grain's DOFs); ``group_ptr`` and
    ``colour_ptr`` delimit the groups and the colours.  Groups of one colour share no
    matrix entry, so they are relaxed in parallel; the backward sweep is the exact
    reverse of the forward one, which makes the pair symmetric.
    """
    k = X.shape[1]
    ncol = colour_ptr.size - 1
    for cc in range(ncol):
        col = cc if forward else ncol - 1 - cc
        for g in nb.prange(colour_ptr[col], colour_ptr[col + 1]):
            acc = np.empty(k, X.dtype)
            m = group_ptr[g + 1] - group_ptr[g]
            for tt in range(m):
                i = rows[group_ptr[g] + tt] if forward else rows[group_ptr[g + 1] - 1 - tt]
                _relax_row(indptr, indices, data, inv_diag, X, B, i, acc)


@nb.njit(cache=True)
def _gauss_seidel_natural(indptr, indices, data, inv_diag, X, B, forward):  # pragma: no cover - compiled
    """One Gauss–Seidel sweep on A X = B, in place, rows in order (forward) or reversed."""
    n, k = X.shape
    acc = np.empty(k, X.dtype)
    for t in range(n):
        _relax_row(indptr, indices, data, inv_diag, X, B, t if forward else n - 1 - t, acc)


@nb.njit(cache=True)
def _greedy_colouring(indptr, indices):  # pragma: no cover - compiled
    """Smallest free colour for each vertex of a symmetric graph, in vertex order."""
    n = indptr.size - 1
    colour = -np.ones(n, np.int64)
    mark = -np.ones(n + 1, np.int64)
    for v in range(n):
        for p in range(indptr[v], indptr[v + 1]):
            u = indices[p]
            if colour[u] >= 0:
                mark[colour[u]] = v
        c = 0
        while mark[c] == v:
            c += 1
        colour[v] = c
    return colour


def colour_groups(A: sp.csr_matrix, groups: np.ndarray | None = None):
    """(rows, group_ptr, colour_ptr) of a multicolour ordering of A's rows by ``groups``."""
    n = A.shape[0]
    groups = np.arange(n) if groups is None else np.asarray(groups, np.int64)
    ng = int(groups.max()) + 1 if n else 0
    S = sp.csr_matrix((np.ones(n), (groups, np.arange(n))), shape=(ng, n))
    pattern = sp.csr_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)
    Gg = (S @ pattern @ S.T).tocsr()
    colour = _greedy_colouring(Gg.indptr.astype(np.int64), Gg.indices.astype(np.int64))
    g_order = np.lexsort((np.arange(ng), colour))
    rank = np.empty(ng, np.int64)
    rank[g_order] = np.arange(ng)
    rows = np.lexsort((np.arange(n), rank[groups])).astype(np.int64)
    size = np.bincount(groups, minlength=ng)[g_order]
    group_ptr = np.concatenate([[0], np.cumsum(size)]).astype(np.int64)
    ncol = int(colour.max()) + 1 if ng else 0
    colour_ptr = np.searchsorted(colour[g_order], np.arange(ncol + 1)).astype(np.int64)
    return rows, group_ptr, colour_ptr


class _Csr:
    """A CSR matrix split into the arrays the kernels take."""

    def __init__(self, A: sp.spmatrix):
        A = sp.csr_matrix(A)
        A.sort_indices()
        self.shape = A.shape
        self.indptr = A.indptr.astype(np.int64)
        self.indices = A.indices.astype(np.int32 if A.shape[1] < 2**31 else np.int64)
        self.data = A.data.astype(np.float64)

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        X = np.ascontiguousarray(X, dtype=np.float64)
        out = np.empty((self.shape[0], X.shape[1]))
        _spmm(self.indptr, self.indices, self.data, X, out)
        return out


def rigid_body_modes(pos: np.ndarray, radius: np.ndarray, rotations: bool) -> np.ndarray:
    """(nd·n, 6) rigid motions of the grains: translations, then rotations ω about the centroid.

    A rotation moves grain i by ω × (r_i − r̄) and turns it by ω; the rotation DOF is
    R_i Δθ_i (a length), as in :func:`beadpack.elastic.stiffness.rigidity_matrix`.  Columns are
    scaled to the mean radius so that all six have comparable norms.
    """
    n = pos.shape[0]
    nd = 6 if rotations else 3
    a = float(np.mean(radius)) if n else 1.0
    r = pos - pos.mean(axis=0)
    B = np.zeros((n, nd, 6))
    for ax in range(3):
        w = np.zeros(3)
        w[ax] = 1.0
        B[:, ax, ax] = 1.0
        B[:, :3, 3 + ax] = np.cross(w[None, :], r) / a
        if rotations:
            B[:, 3:, 3 + ax] = radius[:, None] * w[None, :] / a
    return B.reshape(n * nd, 6)


class AMGPreconditioner:
    """Symmetric V-cycle of a smoothed-aggregation hierarchy, for many right-hand sides at once.

    ``K`` symmetric positive semi-definite (its null vectors, if any, must lie in the
    span of ``near_null`` or be orthogonal to the right-hand sides), ``near_null``
    (ndof, m) the rigid-body modes.  The coarsest level is solved with a
    pseudo-inverse, so exact null vectors there are harmless.
    """

    def __init__(
        self,
        K: sp.csr_matrix,
        near_null: np.ndarray,
        groups: np.ndarray | None = None,
        *,
        max_coarse: int = 100,
        sweeps: int = 2,
        colouring: bool | None = None,
        parallel_min_rows: int = PARALLEL_MIN_ROWS,
        **amg_options,
    ):
        if not HAVE_PYAMG:
            raise ImportError("the AMG solver needs pyamg (pip install 'beadpack[fast]')")
        t = time.perf_counter()
        ml = pyamg.smoothed_aggregation_solver(
            sp.csr_matrix(K),
            B=np.asarray(near_null, float),
            symmetry="symmetric",
            max_coarse=max_coarse,
            **({"strength": ("symmetric", {"theta": 0.0}), "smooth": None} | amg_options),  # fmt: skip
            keep=False,
            coarse_solver="jacobi",  # unused: the cycle below has its own coarse solve
        )
        self.sweeps = sweeps
        # one thread: natural row order (better locality); several: multicolour, parallel
        self.colouring = nb.get_num_threads() > 1 if colouring is None else bool(colouring)
        self.A, self.P, self.R, self.inv_diag, self.order = [], [], [], [], []
        for li, lev in enumerate(ml.levels[:-1]):
            A = _Csr(lev.A)
            # the fine level relaxes a grain's DOFs together, coarser levels one DOF at a time
            if self.colouring:
                # a small level is relaxed serially, in row order: its colours (60 for the 2184 DOFs of level 1 at
                # n = 4000) would each cost a parallel region for little work
                parallel = lev.A.shape[0] >= parallel_min_rows
                self.order.append(
                    colour_groups(sp.csr_matrix(lev.A), groups if li == 0 else None) if parallel else None
                )
            d = sp.csr_matrix(lev.A).diagonal()
            self.A.append(A)
            self.inv_diag.append(np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0))
            self.P.append(_Csr(lev.P))
            self.R.append(_Csr(sp.csr_matrix(lev.P).T))
        Ac = sp.csr_matrix(ml.levels[-1].A).toarray()
        self.coarse = np.linalg.pinv(0.5 * (Ac + Ac.T), hermitian=True)
        self.info = {
            "setup_s": time.perf_counter() - t,
            "colours": [None if o is None else int(o[2].size - 1) for o in self.order] if self.colouring else None,
            "levels": [int(lv.A.shape[0]) for lv in ml.levels],
            "operator_complexity": float(ml.operator_complexity()),
        }

    def _smooth(self, level: int, X: np.ndarray, B: np.ndarray, forward: bool) -> None:
        A = self.A[level]
        if self.colouring and self.order[level] is not None:
            rows, gp, cp = self.order[level]
            _gauss_seidel(A.indptr, A.indices, A.data, self.inv_diag[level], X, B, rows, gp, cp, forward)
        else:
            _gauss_seidel_natural(A.indptr, A.indices, A.data, self.inv_diag[level], X, B, forward)

    def _cycle(self, level: int, B: np.ndarray) -> np.ndarray:
        if level == len(self.A):
            return self.coarse @ B
        A = self.A[level]
        X = np.zeros_like(B)
        for _ in range(self.sweeps):
            self._smooth(level, X, B, True)
        Rr = self.R[level] @ (B - A @ X)
        X += self.P[level] @ self._cycle(level + 1, Rr)
        for _ in range(self.sweeps):
            self._smooth(level, X, B, False)
        return X

    def __call__(self, B: np.ndarray) -> np.ndarray:
        B = np.ascontiguousarray(B, dtype=np.float64)
        vec = B.ndim == 1
        X = self._cycle(0, B[:, None] if vec else B)
        return X[:, 0] if vec else X
