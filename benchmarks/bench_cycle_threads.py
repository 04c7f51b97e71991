"""A whole pressure cycle on 2 threads with beadpack's thread default against the passive wait policy of before
2026-12-25 (issue #17, item 2): steps, seconds, and whether the two cycles are identical.

The default cycle of ``beadpack cycle`` (half-decades from the state's pressure to 100 MPa and back) is run in
a fresh process per configuration, one after the other, on a quiet machine.  Both use the same 2 chunks, so
their steps and states must be bit for bit the same: the script compares every row of the two
``results.csv`` (all but the wall time) and every dataset of the last level's state file.

    python benchmarks/bench_cycle_threads.py campaigns/paper/states/A/s04/L00_prep.h5 -o /tmp/cycles
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import h5py
import numpy as np

import bench_engine  # noqa: E402

CONFIGS = {
    "default (short spin, adaptive)": {},
    "OMP_WAIT_POLICY=PASSIVE (before)": {"OMP_WAIT_POLICY": "PASSIVE", "BEADPACK_ADAPTIVE_THREADS": "0"},
}


def _datasets(g: h5py.Group, prefix: str = "") -> dict[str, np.ndarray]:
    out = {}
    for k, v in g.items():
        if isinstance(v, h5py.Dataset):
            out[prefix + k] = v[()]
        else:
            out |= _datasets(v, prefix + k + "/")
    return out


def run_cycle(state: Path, out: Path, env: dict) -> tuple[list[dict], float]:
    """``beadpack cycle STATE -o OUT`` in a fresh process under ``env``: its results rows and its wall time (s)."""
    beadpack = Path(sys.executable).with_name("beadpack")
    t0 = time.perf_counter()
    subprocess.run([str(beadpack), "cycle", str(state), "-o", str(out), "-q"], env=env, check=True)
    wall = time.perf_counter() - t0
    with open(out / "results.csv") as f:
        return list(csv.DictReader(f)), wall


def print_cycles(rows: dict[str, list[dict]], walls: dict[str, float], label: str) -> None:
    """One line per cycle: levels, steps, seconds inside the levels and wall time."""
    width = max(len(label), *(len(k) for k in rows))
    print(f"{label:<{width}} {'levels':>6} {'steps':>8} {'level seconds':>14} {'wall s':>8}")
    for name, r in rows.items():
        steps = sum(int(x["steps"]) for x in r)
        secs = sum(float(x["seconds"]) for x in r)
        print(f"{name:<{width}} {len(r):>6} {steps:>8} {secs:>14.1f} {walls[name]:>8.1f}")


def cycles_identical(dir_a: Path, rows_a: list[dict], dir_b: Path, rows_b: list[dict]) -> bool:
    """Whether two cycles are bit for bit the same: every results row but the wall time, and every dataset of
    the last level's state file; prints the verdict."""
    same_rows = len(rows_a) == len(rows_b) and all(
        {k: v for k, v in x.items() if k != "seconds"} == {k: v for k, v in y.items() if k != "seconds"}
        for x, y in zip(rows_a, rows_b, strict=True)
    )
    last = rows_a[-1]["state"]
    with h5py.File(dir_a / last) as fa, h5py.File(dir_b / last) as fb:
        da, db = _datasets(fa), _datasets(fb)
    same_state = da.keys() == db.keys() and all(np.array_equal(da[k], db[k]) for k in da)
    print(f"results rows identical (all but the wall time): {same_rows}; last state {last}: "
          f"{len(da)} datasets, identical: {same_state}")  # fmt: skip
    return same_rows and same_state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path)
    ap.add_argument("-o", "--output", type=Path, required=True, help="a new folder for the two cycles")
    args = ap.parse_args()
    if not args.state.is_file():
        raise SystemExit(f"state = {str(args.state)!r} is not a file")
    if args.output.exists():
        raise SystemExit(f"--output = {str(args.output)!r} exists; give a new folder")
    args.output.mkdir(parents=True)
    rows, walls = {}, {}
    for k, (name, extra) in enumerate(CONFIGS.items()):
        rows[name], walls[name] = run_cycle(args.state, args.output / f"cycle_{k}", bench_engine.thread_env(extra))
    a, b = rows
    print_cycles(rows, walls, "configuration")
    print(f"ratio (default / before), wall: {walls[a] / walls[b]:.2f}")
    if not cycles_identical(args.output / "cycle_0", rows[a], args.output / "cycle_1", rows[b]):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
