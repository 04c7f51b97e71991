"""The MD step of a frictionless gas stage (issue #17, item 1), this tree against an earlier one.

The gas stages of A, A0 and C run the contact law with μ = 0, which has a pair kernel of its own since
2026-12-25 (``engine/pair_kernel._accumulate_chunk_frictionless``: no torques, spin terms or history).  This
script continues a saved gas under its own stress control (``Packing.integrator``) for ``--steps`` steps, in a
fresh process per tree and round, alternating the trees, and prints the milliseconds per step of each run, the
medians and their ratio.  Each process first runs 1000 steps outside the timing (compilation, caches).  The
earlier tree is a source folder put first on ``PYTHONPATH`` (``git archive COMMIT src | tar -x -C DIR`` gives
``DIR/src``).  Run it on a quiet machine.

    python benchmarks/gas_end_snapshots.py --n 4000 --seed 1 --every 50000 -o GAS   # or any saved A gas
    python benchmarks/bench_gas_step.py GAS/gas_0500000.h5 --before /tmp/before/src --rounds 3 --steps 20000
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_cycle import tree_env  # noqa: E402

CHILD = r"""
import json, sys, time
import beadpack as bp
from beadpack.engine.cell import CellControl
p = bp.load(sys.argv[1])
steps = int(sys.argv[2])
if p.law.mu != 0.0:
    raise SystemExit(f"state = {sys.argv[1]!r} has mu = {p.law.mu}: give a frictionless gas")
c = p.integrator["control"]
ctl = CellControl.isotropic(c["stress"][0], inertia=c["inertia"], cell_damping=c["cell_damping"])
sim = bp.Simulation(p, ctl)
sim.run(1000)
t = time.perf_counter()
sim.run(steps)
dt = time.perf_counter() - t
print(json.dumps({"ms_per_step": dt / steps * 1e3, "threads": sim.nchunk, "rebuilds": sim.rebuilds,
                  "version": bp.__version__, "src": bp.__file__}))
"""


def run(state: Path, steps: int, src: Path | None) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(state), str(steps)], env=tree_env(src),
                         capture_output=True, text=True, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state", type=Path, help="a saved frictionless gas (its integrator record holds the control)")
    ap.add_argument("--before", type=Path, required=True, help="the earlier tree's src folder")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20000)
    args = ap.parse_args()
    if not args.state.is_file():
        raise SystemExit(f"state = {str(args.state)!r} is not a file")
    if not (args.before / "beadpack" / "__init__.py").is_file():
        raise SystemExit(f"--before = {str(args.before)!r} has no beadpack/__init__.py: give the tree's src folder")
    if args.rounds < 1 or args.steps < 1:
        raise SystemExit(f"--rounds = {args.rounds}, --steps = {args.steps}: both must be at least 1")
    print(f"load average at start {os.getloadavg()[0]:.2f}; 2 threads (bench_engine.thread_env)")
    times: dict[str, list[float]] = {"after": [], "before": []}
    for k in range(args.rounds):
        for name, src in [("after", None), ("before", args.before.resolve())][:: 1 if k % 2 == 0 else -1]:
            r = run(args.state, args.steps, src)
            times[name].append(r["ms_per_step"])
            print(f"round {k + 1} {name:>6}: {r['ms_per_step']:.4f} ms/step, {r['threads']} threads, "
                  f"{r['rebuilds']} rebuilds ({r['src']})", flush=True)  # fmt: skip
    med = {k: float(np.median(v)) for k, v in times.items()}
    for k, v in times.items():
        print(f"{k:>6}: median {med[k]:.4f} ms/step ({min(v):.4f}–{max(v):.4f})")
    print(f"ratio after/before (medians): {med['after'] / med['before']:.3f}")


if __name__ == "__main__":
    main()
