"""The moduli call on 2 threads, quiet and beside one CPU-bound process, with beadpack's thread default (a short
libgomp spin) and with ``OMP_WAIT_POLICY=PASSIVE`` (issue #17, item 4; docs/model.md).

Each call runs in a fresh process (one warm-up call, then the timed one), and the rounds interleave the two
configurations and the two conditions:

    python benchmarks/bench_moduli_threads.py campaigns/paper/states/A/s04/L00_prep.h5 [--rounds 3]

Run it on a machine with nothing else running: the script provides the load itself.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_engine  # noqa: E402

CONFIGS = {"default (short spin)": {}, "OMP_WAIT_POLICY=PASSIVE": {"OMP_WAIT_POLICY": "PASSIVE"}}

CODE = """
import sys, time
from beadpack.elastic.moduli import moduli
from beadpack.io.hdf5 import load_packing
p = load_packing(sys.argv[1])
moduli(p)
t = time.perf_counter()
moduli(p)
print(time.perf_counter() - t)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    if not args.state.is_file():
        raise SystemExit(f"state = {str(args.state)!r} is not a file")
    if args.rounds < 1:
        raise SystemExit(f"--rounds = {args.rounds} must be at least 1")
    times: dict[tuple[str, str], list[float]] = {(c, q): [] for c in CONFIGS for q in ("quiet", "loaded")}
    for _ in range(args.rounds):
        for cond in ("quiet", "loaded"):
            busy = None
            if cond == "loaded":
                busy = subprocess.Popen([sys.executable, "-c", "while True:\n    pass"], start_new_session=True)
            try:
                for name, extra in CONFIGS.items():
                    env = bench_engine.thread_env(extra)
                    out = subprocess.run([sys.executable, "-c", CODE, str(args.state)], env=env, capture_output=True,
                                         text=True, check=True)  # fmt: skip
                    times[(name, cond)].append(float(out.stdout.strip().splitlines()[-1]))
            finally:
                if busy is not None:
                    busy.kill()
                    busy.wait()
    print(f"{'configuration':<26} {'quiet s':>8} {'loaded s':>9} {'loaded/quiet':>13}")
    for name in CONFIGS:
        q, lo = statistics.median(times[(name, "quiet")]), statistics.median(times[(name, "loaded")])
        print(f"{name:<26} {q:>8.2f} {lo:>9.2f} {lo / q:>13.2f}   (quiet {times[(name, 'quiet')]}, "
              f"loaded {times[(name, 'loaded')]})")  # fmt: skip


if __name__ == "__main__":
    main()
