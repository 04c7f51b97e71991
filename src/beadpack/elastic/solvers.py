"""Linear solvers for the reduced grain block K of eq. (13), several right-hand sides at once.

* ``"cholmod"``: supernodal Cholesky factor, METIS ordering of the grains (scikit-sparse, optional), exact to
  round-off; a failed factor (a null vector) is redone with a tiny shift and refined (:class:`_Refined`);
* ``"cg"``: conjugate gradient on all right-hand sides in lockstep, block-Jacobi (per-grain 6×6)
  preconditioned, relative residual 1e-9;
* ``"amg"``: the same CG preconditioned by an algebraic-multigrid V-cycle on the grains'
  rigid-body modes (:mod:`beadpack.elastic.amg`, pyamg, optional), relative residual
  :data:`AMG_RTOL` = 1e-6;
* a non-symmetric block (geometric stiffness, App. B): GMRES preconditioned by one of the above
  on the constitutive block K⁽¹⁾.

``"auto"`` (:func:`choose_method`) takes the most accurate solver that is fast at the size:
CHOLMOD below :data:`AMG_MIN_DOF` reduced DOFs when it is installed; without CHOLMOD the
block-Jacobi CG below :data:`AMG_MIN_DOF` (1e-9 against AMG-CG's 1e-6); above it AMG-CG when
pyamg is installed (the factor's cost grows as ndof², the AMG solve's as ndof), else CHOLMOD, else CG.
The moduli are evaluated in the variational form, whose error is quadratic in the solve error (App. D).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from beadpack.core.errors import ParameterError
from beadpack.elastic.amg import HAVE_PYAMG, AMGPreconditioner, _Csr, padded
from beadpack.elastic.options import SOLVER_METHODS

try:  # optional fast path
    from sksparse.cholmod import CholmodError as _CholmodError
    from sksparse.cholmod import analyze as _cholmod_analyze

    HAVE_CHOLMOD = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_CHOLMOD = False
    _CholmodError = Exception
    _cholmod_analyze = None


#: words of a BLAS library's path that mark an optimised implementation
_FAST_BLAS = ("openblas", "mkl", "blis", "atlas", "accelerate")
_BLAS_CHECKED = False


def cholmod_blas() -> str | None:
    """The BLAS that CHOLMOD runs on, read from this process's mapped libraries (Linux), or None if unknown.

    CHOLMOD links the system ``libblas.so.3`` (not numpy's bundled OpenBLAS).  On Debian and Ubuntu that
    is the reference BLAS unless an optimised one is installed (``apt-get install libopenblas0-pthread``);
    a supernodal factor on the reference BLAS is about 10× slower (issue #17: 21.8 s against 2.35 s for
    an n = 4000 packing).  Returns ``"reference"``, the optimised library's name, or None.
    """
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            paths = {line.split()[-1] for line in fh if "libblas.so" in line or "libopenblas" in line}
    except OSError:  # not Linux
        return None
    for path in sorted(paths):
        low = path.lower()
        for name in _FAST_BLAS:
            if name in low:
                return name
    return "reference" if any("libblas.so" in p for p in paths) else None


def _warn_slow_blas() -> None:
    """Warn once per process when CHOLMOD runs on the reference BLAS."""
    global _BLAS_CHECKED
    if _BLAS_CHECKED:
        return
    _BLAS_CHECKED = True
    if cholmod_blas() == "reference":
        warnings.warn(
            "CHOLMOD runs on the reference BLAS, about 10x slower than an optimised one: install OpenBLAS "
            "(Debian/Ubuntu: apt-get install libopenblas0-pthread; see the README)",
            RuntimeWarning,
            stacklevel=3,
        )


# ---------------------------------------------------------------------------
# linear solvers
# ---------------------------------------------------------------------------


class _Solver:
    name = "?"
    info: dict

    def solve(self, B: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


def group_ordering(K: sp.spmatrix, groups: np.ndarray) -> np.ndarray:
    """A fill-reducing DOF permutation from METIS on the graph of the DOF groups (the grains).

    The grain graph has 1/6 of the DOFs and 1/36 of the entries, so CHOLMOD's METIS orders it about 5× faster
    than the DOF graph, for the same fill to ±5 % (benchmarks/bench_ordering.py); each grain's DOFs stay
    together, in their own order.
    """
    n = K.shape[0]
    groups = np.asarray(groups, dtype=np.int64)
    ng = int(groups.max()) + 1 if n else 0
    # the grain graph from one DOF row per grain (a contact couples every DOF of a grain to its neighbour's,
    # so one row sees all the neighbours): 1/6 of the work of the full product Sᵀ|K|S, the same graph
    first = np.full(ng, n, dtype=np.int64)
    np.minimum.at(first, groups, np.arange(n))
    has = np.flatnonzero(first < n)  # a group may have no DOF left (a pinned grain without rotations)
    R = sp.csr_matrix(K)[first[has]]
    G = sp.csr_matrix((np.ones(R.nnz), (np.repeat(has, np.diff(R.indptr)), groups[R.indices])), (ng, ng))
    G = G + G.T
    G.data[:] = 1.0
    G = (G + sp.identity(ng, format="csr") * float(ng)).tocsc()  # a definite matrix of the same pattern
    order = _cholmod_analyze(G, mode="simplicial", ordering_method="metis").P()
    rank = np.empty(ng, dtype=np.int64)
    rank[order] = np.arange(ng)
    return np.argsort(rank[groups], kind="stable")


class _CholmodSolver(_Solver):
    name = "cholmod"

    def __init__(self, K: sp.csr_matrix, groups: np.ndarray, beta: float = 0.0, shift_on_failure: float = 0.0):
        _warn_slow_blas()
        t = time.perf_counter()
        # the DOFs in the order of the grain graph's METIS ordering (group_ordering), factorised as they come
        self.perm = group_ordering(K, groups)
        A = sp.csr_matrix(K)[self.perm][:, self.perm]
        # K is exactly symmetric (assembly and null-space reduction make it so), so its CSR arrays are its CSC
        A = sp.csc_matrix((A.data, A.indices, A.indptr), shape=A.shape)
        # one symbolic analysis, kept for a shifted retry
        self.f = _cholmod_analyze(A, mode="supernodal", ordering_method="natural")
        self.failure: _FactorFailure | None = None
        try:
            # supernodal LLᵀ fails on a matrix that is not positive definite (simplicial LDLᵀ would not)
            self.f.cholesky_inplace(A, beta=beta)
        except _CholmodError as exc:  # not positive definite: remember where (original DOF order)
            col = getattr(exc, "column", None)
            if col is not None:
                try:
                    col = int(self.perm[int(self.f.P()[col])])
                except Exception:  # pragma: no cover - defensive
                    col = None
            self.failure = _FactorFailure(str(exc), None if col is None else int(col))
            if not shift_on_failure:
                raise self.failure from exc
            self.f.cholesky_inplace(A, beta=shift_on_failure)
        self.info = {"factor_s": time.perf_counter() - t}

    def solve(self, B):
        B = np.asarray(B)
        x = np.empty_like(B, dtype=np.float64)
        x[self.perm] = self.f(B[self.perm])
        return x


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
        self.padded = preconditioner is not None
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
        k = B.shape[1]
        if self.padded:
            B = padded(B)  # zero columns up to the AMG kernels' register width; they stay zero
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
        X = X[:, :k]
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
                 near_null=None, shift: float = 0.0):  # fmt: skip
        self.K = K.tocsr()
        # K⁽¹⁾ may hold a floppy mode that K⁽²⁾ stiffens (seen: D, n = 4000, 10 MPa): a preconditioner need not be
        # exact, so a singular one is factorised with the same tiny shift as the symmetric path's retry
        self.inner = _make_solver(pre, groups, base, near_null=near_null, shift=shift)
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


SOLVERS = SOLVER_METHODS


#: reduced DOFs above which "auto" prefers AMG-preconditioned CG to the Cholesky factor
#: (the factor's cost grows as ndof², the AMG solve's as ndof: measured 1.0 s against
#: 1.4 s at n = 4000, 41 s against ≈ 10 s at n = 32 000)
AMG_MIN_DOF = 60_000
#: from this many reduced DOFs, "auto" already prefers AMG-CG on a well-coordinated backbone (z* ≥
#: :data:`AMG_DENSE_Z_STAR`), whose Cholesky factor is the densest.  Measured at n = 4000, 2 threads, 2026-12-25
#: (benchmarks/README.md): A, A0, B at 10 kPa (z* 6.04, 6.08, 5.80) 0.58–0.85 s with AMG-CG against 0.74–1.34 s
#: with CHOLMOD; a quench at 3.2 MPa (z* 6.56) 0.82 against 1.27 s; but a loose D state (z* 4.59, 89 floppy
#: grains) takes 77 CG iterations, 2.2 s, against CHOLMOD's 0.66 s; at n = 1600 (z* 6) CHOLMOD is faster
AMG_DENSE_MIN_DOF = 18_000
AMG_DENSE_Z_STAR = 5.5
#: relative residual of the AMG-preconditioned CG: C is variational (error quadratic in the
#: solve error).  Measured on the n = 32 000 C state against CHOLMOD: C to 9e-12 of its largest
#: entry, Δ² to 2.5e-7 (1e-7: 4e-13 and 1e-8, for 30 % more iterations)
AMG_RTOL = 1e-6


def choose_method(ndof: int, *, amg_possible: bool = True, z_star: float | None = None) -> str:
    """The solver ``"auto"`` takes for a reduced grain block of ``ndof`` DOFs, given the installed extras.

    ``"amg"`` (AMG-preconditioned CG) when pyamg is installed and ``amg_possible`` (the rigid-body modes are
    known), from :data:`AMG_MIN_DOF` up, or from :data:`AMG_DENSE_MIN_DOF` up when the backbone's coordination
    ``z_star`` is at least :data:`AMG_DENSE_Z_STAR`; otherwise ``"cholmod"`` when scikit-sparse is installed,
    else ``"cg"`` (block-Jacobi CG to 1e-9, more accurate than AMG-CG's 1e-6 and fast enough at that size).
    """
    dense = z_star is not None and z_star >= AMG_DENSE_Z_STAR and ndof >= AMG_DENSE_MIN_DOF
    if (ndof >= AMG_MIN_DOF or dense) and HAVE_PYAMG and amg_possible:
        return "amg"
    return "cholmod" if HAVE_CHOLMOD else "cg"


def _make_solver(
    K: sp.csr_matrix, groups: np.ndarray, solver: str, near_null=None, shift: float = 0.0, z_star: float | None = None
) -> _Solver:
    """``near_null``: a function giving the rigid-body modes, called only when AMG is chosen; ``z_star``: the
    backbone's coordination, for ``"auto"`` (:func:`choose_method`)."""
    if solver == "auto":
        solver = choose_method(K.shape[0], amg_possible=near_null is not None, z_star=z_star)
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
