"""Fill-reducing orderings of the stiffness matrix (issue #17): METIS and NESDIS on the DOF graph against
METIS on the grain graph (``beadpack.elastic.solvers.group_ordering``, the default).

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


def main() -> None:
    from sksparse.cholmod import analyze

    for f in ARGS.states:
        p = load_packing(f)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            K = sp.csc_matrix(assemble(p).K_uu)
        n = K.shape[0]
        A = (K + sp.identity(n, format="csc") * (abs(K.diagonal()).mean() * 1e-10)).tocsc()
        groups = np.arange(n) // 6
        rows = {}
        for o in ("metis", "nesdis"):
            rows[f"DOF graph, {o}"] = _factor_stats(_dof_graph, analyze, A, o)
        rows["grain graph, metis (default)"] = _factor_stats(_grain_graph, analyze, A, groups)
        ref = rows["DOF graph, metis"]
        print(f"{f}: {n} DOFs, nnz(K) = {A.nnz}")
        for name, (nnz, flops, sec) in rows.items():
            print(f"  {name:30s} nnz(L) {nnz / 1e6:6.2f} M ({nnz / ref[0]:.3f})  flops {flops / 1e9:6.2f} G "
                  f"({flops / ref[1]:.3f})  order+analyse {sec:.3f} s CPU ({sec / ref[2]:.2f})")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("states", nargs="+")
    ap.add_argument("--repeat", type=int, default=3)
    ARGS = ap.parse_args()
    if not HAVE_CHOLMOD:
        raise SystemExit("error: CHOLMOD (scikit-sparse) is not installed: pip install -e '.[fast]'")
    main()
