"""The time loop's pair kernel alone, this tree against an earlier one (issue #17): µs per call on a saved state.

Each round runs one fresh process per tree, the earlier tree first. A process loads the state, builds a
``Simulation`` (1 thread unless ``NUMBA_NUM_THREADS`` says otherwise), runs 100 steps, and then times
``pair_forces_accumulate`` on that state, 7 times 300 calls after 50 warm-up calls. The script prints each
process's minimum and median, then the ratio of the two trees' best minima. The earlier tree is a source folder
put first on ``PYTHONPATH`` (``git archive COMMIT src | tar -x -C DIR`` gives ``DIR/src``).

    mkdir -p /tmp/before && git archive abd6745 src | tar -x -C /tmp/before
    NUMBA_NUM_THREADS=1 python benchmarks/bench_pair_kernel.py gas_0600000.h5 --before /tmp/before/src --rounds 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

TIME = """
import sys, time
import numpy as np
import beadpack as bp
from beadpack.engine.cell import CellControl
from beadpack.engine.dynamics import Simulation
from beadpack.engine.pair_kernel import contact_params, pair_forces_accumulate
p = bp.load(sys.argv[1])
sim = Simulation(p, CellControl.isotropic(max(p.pressure(), 1.0), inertia=0.01))
sim.run(100)
g, pl, buf = sim._grains(), sim._pairs(), sim._buf
law = contact_params(p.material, p.law)
rate = np.zeros(3)
def once():
    buf.acc[:] = 0.0
    pair_forces_accumulate(g, pl, p.L, rate, law, p.dt, buf)
for _ in range(50):
    once()
ts = []
for _ in range(7):
    t = time.perf_counter()
    for _ in range(300):
        once()
    ts.append((time.perf_counter() - t) / 300 * 1e6)
print(min(ts), float(np.median(ts)), len(p.contacts()), p.law.mu)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path)
    ap.add_argument("--before", type=Path, required=True, help="the earlier tree's src folder")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    if not args.state.is_file():
        raise SystemExit(f"state = {str(args.state)!r} is not a file")
    if not (args.before / "beadpack" / "__init__.py").is_file():
        raise SystemExit(f"--before = {str(args.before)!r} has no beadpack/__init__.py: give the tree's src folder")
    if args.rounds < 1:
        raise SystemExit(f"--rounds = {args.rounds}: must be at least 1")
    best = {"before": float("inf"), "after": float("inf")}
    for r in range(args.rounds):
        for name, src in (("before", args.before.resolve()), ("after", None)):
            env = dict(os.environ)
            env.pop("PYTHONPATH", None)
            if src is not None:
                env["PYTHONPATH"] = str(src)
            out = subprocess.run([sys.executable, "-c", TIME, str(args.state)], env=env, check=True,
                                 capture_output=True, text=True).stdout.split()  # fmt: skip
            tmin, tmed, nc, mu = float(out[0]), float(out[1]), int(out[2]), float(out[3])
            best[name] = min(best[name], tmin)
            print(f"round {r + 1} {name:>6}: min {tmin:.0f} µs, median {tmed:.0f} µs ({nc} contacts, μ = {mu:g})",
                  flush=True)  # fmt: skip
    print(f"best minima: before {best['before']:.0f} µs, after {best['after']:.0f} µs; "
          f"ratio {best['after'] / best['before']:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
