"""A whole pressure cycle on 2 threads, this tree against an earlier one (issue #17, item 2): steps, seconds, and
whether the two cycles are identical.

The default cycle of ``beadpack cycle`` (half-decades from the state's pressure to 100 MPa and back) is run in a
fresh process per tree, one after the other (``--order``), on a quiet machine.  The earlier tree is a source
folder put first on ``PYTHONPATH`` (``git archive COMMIT src | tar -x -C DIR`` gives ``DIR/src``); its numba
cache is warmed first, outside the timing, by a moduli call and a 500-step run on the same state.  When the change
between the trees keeps the arithmetic, the steps and states must be bit for bit the same: the script compares
every row of the two ``results.csv`` (all but the wall time) and every dataset of the last level's state file,
and exits non-zero if they differ (``--allow-different`` for a change that is meant to alter the path).

    mkdir -p /tmp/before && git archive b8b5a4b src | tar -x -C /tmp/before
    python benchmarks/bench_cycle.py campaigns/paper/states/A/s04/L00_prep.h5 --before /tmp/before/src -o /tmp/cyc
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import h5py
import numpy as np

import bench_engine  # noqa: E402
from bench_cycle_threads import _datasets  # noqa: E402

WARM = (
    "import sys, beadpack as bp; from beadpack.elastic.moduli import moduli; "
    "from beadpack.engine.dynamics import Simulation; from beadpack.engine.cell import CellControl; "
    "p = bp.load(sys.argv[1]); moduli(p); Simulation(p, CellControl.isotropic(p.pressure()), cundall=0.7).run(500)"
)


def _env(src: Path | None) -> dict:
    env = bench_engine.thread_env()
    env.pop("PYTHONPATH", None)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    return env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path)
    ap.add_argument("--before", type=Path, required=True, help="the earlier tree's src folder")
    ap.add_argument("-o", "--output", type=Path, required=True, help="a new folder for the two cycles")
    ap.add_argument("--order", choices=["before-first", "after-first"], default="before-first")
    ap.add_argument("--allow-different", action="store_true", help="do not fail when the cycles differ")
    args = ap.parse_args()
    if not args.state.is_file():
        raise SystemExit(f"state = {str(args.state)!r} is not a file")
    if not (args.before / "beadpack" / "__init__.py").is_file():
        raise SystemExit(f"--before = {str(args.before)!r} has no beadpack/__init__.py: give the tree's src folder")
    if args.output.exists():
        raise SystemExit(f"--output = {str(args.output)!r} exists; give a new folder")
    args.output.mkdir(parents=True)
    load0 = os.getloadavg()[0]
    beadpack = Path(sys.executable).with_name("beadpack")
    trees = {"before": args.before.resolve(), "after": None}
    order = ["before", "after"] if args.order == "before-first" else ["after", "before"]
    for name in order:  # warm each tree's numba cache outside the timing
        subprocess.run([sys.executable, "-c", WARM, str(args.state)], env=_env(trees[name]), check=True)
    rows, walls = {}, {}
    for name in order:
        out = args.output / name
        t0 = time.perf_counter()
        subprocess.run([str(beadpack), "cycle", str(args.state), "-o", str(out), "-q"], env=_env(trees[name]),
                       check=True)  # fmt: skip
        walls[name] = time.perf_counter() - t0
        with open(out / "results.csv") as f:
            rows[name] = list(csv.DictReader(f))
    print(f"order: {' then '.join(order)}; 1-min load average at the start: {load0:.2f}")
    print(f"{'tree':<8} {'levels':>6} {'steps':>8} {'level seconds':>14} {'wall s':>8}")
    for name in ("before", "after"):
        r = rows[name]
        steps = sum(int(x["steps"]) for x in r)
        secs = sum(float(x["seconds"]) for x in r)
        print(f"{name:<8} {len(r):>6} {steps:>8} {secs:>14.1f} {walls[name]:>8.1f}")
    print(f"ratio (after / before), wall: {walls['after'] / walls['before']:.2f}")
    ra, rb = rows["before"], rows["after"]
    same_rows = len(ra) == len(rb) and all(
        {k: v for k, v in x.items() if k != "seconds"} == {k: v for k, v in y.items() if k != "seconds"}
        for x, y in zip(ra, rb, strict=True)
    )
    last = ra[-1]["state"]
    with h5py.File(args.output / "before" / last) as fa, h5py.File(args.output / "after" / last) as fb:
        da, db = _datasets(fa), _datasets(fb)
    same_state = da.keys() == db.keys() and all(np.array_equal(da[k], db[k]) for k in da)
    print(f"results rows identical (all but the wall time): {same_rows}; last state {last}: "
          f"{len(da)} datasets, identical: {same_state}")  # fmt: skip
    if not (same_rows and same_state) and not args.allow_different:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
