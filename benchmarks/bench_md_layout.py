"""Per-step MD time of two source trees, run alternately: the kernel layout must not make a step slower.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_md_layout.py --old /tmp/before/src --new src

Each measurement is a fresh subprocess with one numba thread and the tree on ``PYTHONPATH``: it loads the
state (``/work/scratch/A4000.h5`` if it exists, else ``tests/golden/state_A.h5``), runs it under twice its
pressure with Cundall damping 0.7 (the golden MD run), compiles and warms up for ``--warmup`` steps, then
times ``--repeats`` runs of ``--steps`` steps.  Old and new alternate ``--rounds`` times, so that a change
in the machine's load hits both.  Reported: the best and the median per-step time of each tree (ms), and
new/old.  A tree is recognised by its module names (``beadpack.engine.dynamics`` after the re-layout,
``beadpack.dynamics`` before it).  Timings are wall-clock on a possibly shared machine: say so.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
STATES = (Path("/work/scratch/A4000.h5"), ROOT / "tests" / "golden" / "state_A.h5")

CODE = """
import json, sys, time
import numba
numba.set_num_threads(1)
try:
    from beadpack.engine.cell import CellControl
    from beadpack.engine.dynamics import Simulation
    from beadpack.io.hdf5 import load_packing
except ImportError:  # the tree before the re-layout
    from beadpack.cell import CellControl
    from beadpack.dynamics import Simulation
    from beadpack.io import load_packing
state, warmup, steps, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
p = load_packing(state)
sim = Simulation(p, CellControl.isotropic(2.0 * p.pressure(), inertia=1e-3), cundall=0.7)
sim.run(warmup)
out = []
for _ in range(repeats):
    t = time.perf_counter()
    sim.run(steps)
    out.append((time.perf_counter() - t) / steps)
print(json.dumps({"per_step": out, "n": p.n, "pairs": int(p.pair_i.size), "rebuilds": sim.rebuilds}))
"""


def measure(tree: Path, state: Path, warmup: int, steps: int, repeats: int, cache: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1", NUMBA_CACHE_DIR=str(cache))
    res = subprocess.run([sys.executable, "-c", CODE, str(state), str(warmup), str(steps), str(repeats)],
                         env=env, capture_output=True, text=True, check=False)  # fmt: skip
    if res.returncode != 0:
        raise SystemExit(f"timing run in {tree} failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", type=Path, default=Path("/tmp/before/src"), help="source folder of the old tree")
    ap.add_argument("--new", type=Path, default=ROOT / "src", help="source folder of the new tree")
    ap.add_argument("--state", type=Path, default=None, help="state file (default: A4000.h5, else state_A.h5)")
    ap.add_argument("--warmup", type=int, default=300)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/bench_md_layout_cache"))
    args = ap.parse_args()
    state = args.state or next(s for s in STATES if s.exists())
    trees = {"old": args.old.resolve(), "new": args.new.resolve()}
    times: dict[str, list[float]] = {k: [] for k in trees}
    info = {}
    for r in range(args.rounds):
        for name, tree in trees.items():
            res = measure(tree, state, args.warmup, args.steps, args.repeats, args.cache / name)
            times[name] += res["per_step"]
            info[name] = {k: res[k] for k in ("n", "pairs", "rebuilds")}
            print(f"round {r + 1} {name}: best {1e3 * min(res['per_step']):.3f} ms/step", flush=True)
    out = {"state": str(state), "steps": args.steps, "repeats": args.repeats, "rounds": args.rounds, "threads": 1}
    for name in trees:
        out[name] = {"tree": str(trees[name]), "best_ms": 1e3 * min(times[name]),
                     "median_ms": 1e3 * statistics.median(times[name]), **info[name]}  # fmt: skip
    out["new_over_old_best"] = out["new"]["best_ms"] / out["old"]["best_ms"]
    out["new_over_old_median"] = out["new"]["median_ms"] / out["old"]["median_ms"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
