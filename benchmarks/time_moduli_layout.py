"""Time ``moduli()`` (CHOLMOD) on an earlier tree and on this one, alternating.

    python benchmarks/time_moduli_layout.py [--state /work/scratch/A4000.h5] [--before /tmp/before/src]
                                            [--repeat 3] [--threads 1] [--solver cholmod]

Each repetition starts one fresh subprocess per tree, old first then new, with
``OMP_NUM_THREADS`` and ``NUMBA_NUM_THREADS`` set to ``--threads`` and ``PYTHONPATH`` set to that tree's ``src``.
Besides the whole call it prints the part outside the CHOLMOD solver's construction (``solver_info['factor_s']``:
ordering, permutation and factorisation), where the factor's own run-to-run spread does not reach.
A subprocess loads the state, makes one untimed warm-up call (lazy imports, first-touch
allocations), then times one call: wall time and CPU time of the process.  Prints both medians
per tree and the ratios new/old.  Run it on a quiet machine; CPU time is the steadier figure
when other jobs share the cores.  Without ``--state`` (and the default file missing) it times a
diluted FCC stand-in of n = 4000 (``bench_moduli.diluted_fcc``); a ``--state`` that is not a file is refused.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
NEW_SRC = HERE.parent / "src"
DEFAULT_STATE = Path("/work/scratch/A4000.h5")
DEFAULT_BEFORE = Path("/tmp/before/src")


def _packing(state: str | None):
    if state:
        try:
            from beadpack.io.hdf5 import load_packing
        except ImportError:  # the tree before the redesign
            from beadpack.io import load_packing
        return load_packing(state)
    sys.path.insert(0, str(HERE))
    from bench_moduli import diluted_fcc

    return diluted_fcc(4000)


def _call(method: str = "cholmod"):
    """One moduli call with ``method`` (CHOLMOD by default), in whichever layout is importable."""
    try:
        from beadpack.elastic.moduli import moduli
        from beadpack.elastic.options import SolverOptions

        return lambda p: moduli(p, solver=SolverOptions(method=method))
    except ImportError:  # the tree before the redesign
        from beadpack.elasticity import moduli

        return lambda p: moduli(p, solver=method)


def worker(state: str | None, method: str = "cholmod", warmup: bool = True) -> dict:
    import resource
    import time

    import beadpack

    p = _packing(state)
    run = _call(method)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        if warmup:
            run(p)  # warm-up
        w0, c0 = time.perf_counter(), time.process_time()
        res = run(p)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    factor = float(getattr(res, "solver_info", {}).get("factor_s", float("nan")))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # peak resident set, MB
    return {"wall": wall, "cpu": cpu, "rest": wall - factor, "rss_mb": rss, "solver": res.solver, "B": float(res.B),
            "n": p.n,
            "beadpack": str(Path(beadpack.__file__).resolve())}  # fmt: skip


def _spawn(src: Path, state: str | None, threads: int = 1, method: str = "cholmod", warmup: bool = True) -> dict:
    k = str(threads)
    env = dict(os.environ, PYTHONPATH=str(src), OMP_NUM_THREADS=k, NUMBA_NUM_THREADS=k,
               OPENBLAS_NUM_THREADS=k, MKL_NUM_THREADS=k)  # fmt: skip
    env.setdefault("NUMBA_CACHE_DIR", str(Path("/tmp") / ("numba_cache_" + str(src).strip("/").replace("/", "_"))))
    cmd = [sys.executable, __file__, "--worker", "--solver", method] + (["--state", state] if state else [])
    cmd += [] if warmup else ["--no-warmup"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"worker with PYTHONPATH={src} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--state", default=str(DEFAULT_STATE))
    ap.add_argument("--before", type=Path, default=DEFAULT_BEFORE)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--solver", default="cholmod", choices=["cholmod", "amg", "cg", "auto"])
    ap.add_argument("--no-warmup", action="store_true", help="time the first call (large states; numba's cache warm)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.repeat < 1 or args.threads < 1:
        ap.error(f"--repeat {args.repeat} and --threads {args.threads} must be at least 1")
    if not args.worker and not (args.before / "beadpack").is_dir():
        ap.error(f"--before {args.before} has no beadpack package (give an earlier tree's src)")
    if args.state != str(DEFAULT_STATE) and not Path(args.state).is_file():
        ap.error(f"--state {args.state} is not a file (only the default state falls back to the FCC stand-in)")
    state = args.state if args.state and Path(args.state).exists() else None
    if args.worker:
        print(json.dumps(worker(state, args.solver, warmup=not args.no_warmup)))
        return 0
    what = state or "diluted FCC stand-in, n = 4000"
    print(f"state: {what}; solver {args.solver}, {args.threads} thread(s); {args.repeat} alternating runs")
    runs: dict[str, list[dict]] = {"old": [], "new": []}
    for k in range(args.repeat):
        for tag, src in (("old", args.before), ("new", NEW_SRC)):
            r = _spawn(src, state, args.threads, args.solver, warmup=not args.no_warmup)
            runs[tag].append(r)
            print(f"  run {k + 1} {tag}: wall {r['wall']:.3f} s, cpu {r['cpu']:.3f} s, outside the factor "
                  f"{r['rest']:.3f} s, peak RSS {r['rss_mb']:.0f} MB ({r['solver']}, n = {r['n']}, "
                  f"B = {r['B']:.6e} Pa, {r['beadpack']})")  # fmt: skip
    med = {tag: {m: statistics.median(r[m] for r in rs) for m in ("wall", "cpu", "rest")} for tag, rs in runs.items()}
    for tag in ("old", "new"):
        print(f"median {tag}: wall {med[tag]['wall']:.3f} s, cpu {med[tag]['cpu']:.3f} s, "
              f"outside the factor {med[tag]['rest']:.3f} s")  # fmt: skip
    print(f"ratio new/old: wall {med['new']['wall'] / med['old']['wall']:.3f}, "
          f"cpu {med['new']['cpu'] / med['old']['cpu']:.3f}, outside the factor "
          f"{med['new']['rest'] / med['old']['rest']:.3f}")  # fmt: skip
    if runs["old"][0]["B"] != runs["new"][0]["B"]:
        print(f"note: B differs: old {runs['old'][0]['B']!r}, new {runs['new'][0]['B']!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
