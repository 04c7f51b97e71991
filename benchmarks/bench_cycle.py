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
import os
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_engine  # noqa: E402
from bench_cycle_threads import cycles_identical, print_cycles, run_cycle  # noqa: E402

WARM = (
    "import sys, beadpack as bp; from beadpack.elastic.moduli import moduli; "
    "from beadpack.engine.dynamics import Simulation; from beadpack.engine.cell import CellControl; "
    "p = bp.load(sys.argv[1]); moduli(p); Simulation(p, CellControl.isotropic(p.pressure()), cundall=0.7).run(500)"
)


def tree_env(src: Path | None) -> dict:
    """The thread environment of the benchmarks, with ``src`` (None: this tree) first on ``PYTHONPATH``."""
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
    trees = {"before": args.before.resolve(), "after": None}
    order = ["before", "after"] if args.order == "before-first" else ["after", "before"]
    for name in order:  # warm each tree's numba cache outside the timing
        subprocess.run([sys.executable, "-c", WARM, str(args.state)], env=tree_env(trees[name]), check=True)
    rows, walls = {}, {}
    for name in order:
        rows[name], walls[name] = run_cycle(args.state, args.output / name, tree_env(trees[name]))
    print(f"order: {' then '.join(order)}; 1-min load average at the start: {load0:.2f}")
    print_cycles({k: rows[k] for k in ("before", "after")}, walls, "tree")
    print(f"ratio (after / before), wall: {walls['after'] / walls['before']:.2f}")
    same = cycles_identical(args.output / "before", rows["before"], args.output / "after", rows["after"])
    if not same and not args.allow_different:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
