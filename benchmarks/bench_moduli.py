"""Time all load cases and every estimate (``beadpack.elastic.moduli.moduli``) on n = 4000 and n = 32000.

State: an FCC lattice at P whose grains are shrunk by random amounts, which
opens part of the contacts ("random bond dilution", mean backbone coordination
≈ 7 by default).  It is not equilibrated (the warning is silenced): it only
stands in for the size and sparsity of a real packing, as in the notes
(numerics §5.3).  Optionally ``--state FILE.pkl`` times a pickled Packing.

Usage::

    python benchmarks/bench_moduli.py [--sizes 4000 32000] [--solvers auto cg] [--repeat 3]
    python benchmarks/bench_moduli.py --state results/prep4000/C_4000_1_10kPa.h5 --replicate 2  # n = 32000
    python benchmarks/bench_moduli.py --state campaigns/paper/states/A/s04/L00_prep.h5 --replicate 3 \
        --save-state A_108000.h5   # then: /usr/bin/time -v beadpack moduli A_108000.h5 --json

Prints, for each size and solver, the median wall time of ``moduli()`` (all six
load cases, Δ², estimates) and its CPU time (the honest figure on a shared
machine), the solver actually used, N_f and nnz(K), and the peak resident memory.  With the system OpenBLAS
behind CHOLMOD, set ``OMP_NUM_THREADS=1`` when other jobs share the cores.
"""

from __future__ import annotations

import argparse
import pickle
import resource
import statistics
import time
import warnings

import numpy as np

from beadpack.elastic.assembly import assemble
from beadpack.elastic.moduli import moduli
from beadpack.elastic.options import SolverOptions
from beadpack.elastic.solvers import HAVE_CHOLMOD
from beadpack.protocols.lattice import fcc


def diluted_fcc(n: int, pressure: float = 1e6, z_target: float = 7.0, seed: int = 0):
    """FCC of ``n`` = 4 k³ grains with random radius reductions opening contacts down to z ≈ z_target."""
    k = round((n / 4) ** (1 / 3))
    p = fcc(k, pressure)
    h = p.meta["overlap"]
    rng = np.random.default_rng(seed)
    # a contact opens when δ_i + δ_j > h; with δ ~ U(0, s h) tune s to z_target on a trial draw
    u = rng.uniform(0.0, 1.0, p.n)
    c = p.contacts()
    lo, hi = 0.5, 4.0
    for _ in range(40):
        s = 0.5 * (lo + hi)
        keep = (u[c.i] + u[c.j]) * s * h < h
        z = 2.0 * keep.sum() / p.n
        lo, hi = (s, hi) if z > z_target else (lo, s)
    p.radius = p.radius - s * h * u  # the overlap of (i, j) loses (u_i + u_j) s h
    return p


def replicate(p, k: int = 2):
    """The periodic packing tiled k×k×k times: n k³ grains in the same state (forces, history).

    A periodic equilibrium tiled by its own period is an equilibrium of the larger cell, with the
    same contact network statistics, so it stands in for a real packing k³ times larger.
    """
    from beadpack.engine.neighbours import build_pairs
    from beadpack.engine.state import Packing

    n = p.n
    shifts = np.array([[a, b, c] for a in range(k) for b in range(k) for c in range(k)], float) * p.L
    pos = np.concatenate([p.pos + s for s in shifts])
    q = Packing(pos=pos, radius=np.tile(p.radius, k**3), L=p.L * k, material=p.material, law=p.law, seed=p.seed)
    q.meta = dict(p.meta)
    skin = p.skin if p.skin > 0 else 0.1 * p.diameter
    ni, nj = build_pairs(q.pos, q.radius, q.L, skin)
    # history: the original pair (i mod n, j mod n), with the sign of T flipped if the order flipped
    keys0 = p.pair_i.astype(np.int64) * n + p.pair_j.astype(np.int64)
    o = np.argsort(keys0)
    keys0 = keys0[o]
    a, b = ni.astype(np.int64) % n, nj.astype(np.int64) % n
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    idx = np.clip(np.searchsorted(keys0, lo * n + hi), 0, keys0.size - 1)
    found = keys0[idx] == lo * n + hi
    src = o[idx]
    sign = np.where(a <= b, 1.0, -1.0)[:, None]
    q.pair_i, q.pair_j = ni, nj
    q.tangential = np.where(found[:, None], p.tangential[src] * sign, 0.0)
    q.h_prev = np.where(found, p.h_prev[src], 0.0)
    q.skin = skin
    return q


def run(p, solver: str, repeat: int):
    times, cpu = [], []
    res = None
    for _ in range(repeat):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t, c = time.perf_counter(), time.process_time()
            res = moduli(p, solver=SolverOptions(method=solver))
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
    return statistics.median(times), min(times), statistics.median(cpu), res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4000, 32000])
    ap.add_argument("--solvers", nargs="+", default=["auto", "cg"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--z", type=float, default=7.0)
    ap.add_argument("--state", default=None, help="state (.h5 or pickle) to time instead of the lattice")
    ap.add_argument("--replicate", type=int, default=1, help="tile the --state k×k×k times (n k³ grains)")
    ap.add_argument(
        "--save-state",
        default=None,
        metavar="OUT.h5",
        help="write the tiled state (for `/usr/bin/time -v beadpack moduli OUT.h5`) and stop",
    )
    args = ap.parse_args(argv)
    if args.save_state:  # refused before any work: a tiling is minutes of it at k = 3
        from pathlib import Path

        if Path(args.save_state).exists():
            raise SystemExit(f"error: --save-state {args.save_state} exists; remove it first")
        if not (args.state and args.state.endswith(".h5")) or args.replicate < 2:
            raise SystemExit(f"error: --save-state needs an .h5 --state and --replicate >= 2 (got --state "
                             f"{args.state}, --replicate {args.replicate})")  # fmt: skip
    print(f"CHOLMOD available: {HAVE_CHOLMOD}")
    states = []
    if args.state:
        if args.state.endswith(".h5"):
            from beadpack.io.hdf5 import load_packing

            p0 = load_packing(args.state)
            if args.replicate > 1:
                q = replicate(p0, args.replicate)
                if args.save_state:
                    from beadpack.io.hdf5 import save_packing

                    save_packing(q, args.save_state, extra={"tiled_from": args.state, "replicate": args.replicate})
                    print(f"wrote {args.save_state}: n = {q.n}, tiled {args.replicate}^3 from {args.state}")
                    return
                states.append((f"{args.state} tiled {args.replicate}^3", q))
            else:
                states.append(("file", p0))
        else:
            with open(args.state, "rb") as fh:
                states.append(("file", pickle.load(fh)))
    else:
        for n in args.sizes:
            states.append((f"diluted fcc n={n}", diluted_fcc(n, z_target=args.z)))
    for label, p in states:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = time.perf_counter()
            s = assemble(p)
            ta = time.perf_counter() - t
        zst = 2 * len(s.contacts) / max(s.n_backbone, 1)
        print(
            f"{label}: n={p.n} backbone={s.n_backbone} z*={zst:.2f} 2-contact={s.floppy_grain.size} "
            f"N_f={s.ndof + 6} nnz(K)={s.K_uu.nnz} assembly={ta:.2f}s"
        )
        for solver in args.solvers:
            if solver == "cholmod" and not HAVE_CHOLMOD:
                continue
            rep = args.repeat if p.n <= 8000 else 1
            med, best, cpu, res = run(p, solver, rep)
            print(
                f"  solver={res.solver:8s} median={med:.2f}s best={best:.2f}s cpu={cpu:.2f}s (x{rep})  "
                f"B={res.B:.4e} G={res.G:.4e} Pa  info={res.solver_info}"
            )
            # the process's peak resident memory so far (Linux: KiB), state and solver included
            print(f"  peak RSS so far: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
