"""Fill-reducing orderings of the stiffness matrix (issue #17): METIS and NESDIS on the DOF graph against
METIS on the grain graph (``beadpack.elastic.solvers.group_ordering``, the default), and a geometric nested
dissection of the grains (periodic coordinate bisection: a periodic axis is cut by two planes, a half-cell apart,
at the best of six shifts; the separator is the one-sided layer of grains with a neighbour across the cut).

For each state: nnz(L), the factor's flop proxy Σ_j c_j² (c_j: nonzeros of column j of L; independent of
the machine's load) and the CPU time of the ordering plus the symbolic analysis (min of ``--repeat``).

    OMP_NUM_THREADS=1 python benchmarks/bench_ordering.py STATE.h5 [STATE.h5 ...]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import scipy.sparse as sp

from beadpack.elastic.assembly import assemble
from beadpack.elastic.solvers import HAVE_CHOLMOD, group_ordering
from beadpack.io.hdf5 import load_packing


def _factor_stats(analyse, *args):
    best = np.inf
    for _ in range(ARGS.repeat):
        t = time.process_time()
        fac, Ap = analyse(*args)
        best = min(best, time.process_time() - t)
    fac.cholesky_inplace(Ap)
    L = fac.L().tocsc()
    c = np.diff(L.indptr).astype(float)
    return L.nnz, float((c * c).sum()), best


def _dof_graph(analyze, A, ordering):
    return analyze(A, mode="supernodal", ordering_method=ordering), A


def _grain_graph(analyze, A, groups):
    perm = group_ordering(A, groups)
    Ap = A[perm][:, perm].tocsc()
    return analyze(Ap, mode="supernodal", ordering_method="natural"), Ap


def geometric_order(G: sp.csr_matrix, x: np.ndarray, L: np.ndarray, leaf: int = 32) -> np.ndarray:
    """Grain order of a recursive coordinate bisection, each separator after the two halves it splits."""

    def separator(idx, side):
        sub = G[idx][:, idx]
        across_b = sub @ (~side).astype(float) > 0
        across_a = sub @ side.astype(float) > 0
        sep_a, sep_b = side & across_b, ~side & across_a
        return sep_a if sep_a.sum() <= sep_b.sum() else sep_b

    def order(idx, periodic):
        if len(idx) <= leaf:
            return list(idx)
        sub = x[idx]
        ext = np.array([L[a] if periodic[a] else np.ptp(sub[:, a]) for a in range(3)])
        best = None
        for a in np.argsort(-ext)[:2]:
            if periodic[a]:
                cuts = [(((sub[:, a] / L[a] - s) % 1.0) < 0.5, ((sub[:, a] / L[a] - s) % 1.0) * L[a])
                        for s in np.linspace(0.0, 0.5, 6, endpoint=False)]  # fmt: skip
            else:
                cuts = [(sub[:, a] < np.median(sub[:, a]), None)]
            for side, unwrapped in cuts:
                sep = separator(idx, side)
                if best is None or sep.sum() < best[0].sum():
                    best = (sep, side, a, unwrapped)
        sep, side, a, unwrapped = best
        if unwrapped is not None:  # the cut axis is no longer periodic: its coordinate is unwrapped
            x[idx, a] = unwrapped
        rest = list(periodic)
        rest[a] = False
        return order(idx[side & ~sep], rest) + order(idx[~side & ~sep], rest) + list(idx[sep])

    x = x.copy()
    return np.array(order(np.arange(G.shape[0]), [True, True, True]))


def _geometric(analyze, A, groups, G, x, L):
    rank = np.empty(G.shape[0], dtype=np.int64)
    rank[geometric_order(G, x, L)] = np.arange(G.shape[0])
    perm = np.argsort(rank[groups], kind="stable")
    Ap = A[perm][:, perm].tocsc()
    return analyze(Ap, mode="supernodal", ordering_method="natural"), Ap


def main() -> None:
    from sksparse.cholmod import analyze

    for f in ARGS.states:
        p = load_packing(f)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sysm = assemble(p)
            K = sp.csc_matrix(sysm.K_uu)
        n = K.shape[0]
        A = (K + sp.identity(n, format="csc") * (abs(K.diagonal()).mean() * 1e-10)).tocsc()
        groups = np.arange(n) // 6
        rows = {}
        for o in ("metis", "nesdis"):
            rows[f"DOF graph, {o}"] = _factor_stats(_dof_graph, analyze, A, o)
        rows["grain graph, metis (default)"] = _factor_stats(_grain_graph, analyze, A, groups)
        ng = len(sysm.backbone)
        S = sp.csr_matrix((np.ones(n), (np.arange(n), groups)), shape=(n, ng))
        G = (S.T @ abs(A) @ S).tocsr()
        G.setdiag(0)
        G.eliminate_zeros()
        x = p.pos[sysm.backbone] % p.L
        rows["grains, geometric bisection"] = _factor_stats(_geometric, analyze, A, groups, G, x, p.L)
        ref = rows["DOF graph, metis"]
        print(f"{f}: {n} DOFs, nnz(K) = {A.nnz}")
        for name, (nnz, flops, sec) in rows.items():
            print(
                f"  {name:30s} nnz(L) {nnz / 1e6:6.2f} M ({nnz / ref[0]:.3f})  flops {flops / 1e9:6.2f} G "
                f"({flops / ref[1]:.3f})  order+analyse {sec:.3f} s CPU ({sec / ref[2]:.2f})"
            )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("states", nargs="+")
    ap.add_argument("--repeat", type=int, default=3)
    ARGS = ap.parse_args()
    if not HAVE_CHOLMOD:
        raise SystemExit("error: CHOLMOD (scikit-sparse) is not installed: pip install -e '.[fast]'")
    main()
