"""The MD step of a small packing on 1 and on 2 numba threads (issue #17; `SERIAL_BELOW` in engine/dynamics.py).

    OMP_NUM_THREADS=1 python benchmarks/bench_small_threads.py tests/golden/state_A.h5 --steps 3000
    OMP_NUM_THREADS=1 python benchmarks/bench_small_threads.py campaigns/paper/states/A/s04/L00_prep.h5 --steps 1000

Each round builds a fresh :class:`Simulation` on the saved state (fixed cell, no damping) and times
``--steps`` steps after 200 warm-up steps. "2 threads, forced" sets ``SERIAL_BELOW = 0``, so that the
kernels run on 2 threads whatever the size (the behaviour before the threshold); "default" is what a
user gets now. Rounds are interleaved. Run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numba as nb

from beadpack.engine import dynamics
from beadpack.engine.cell import CellControl
from beadpack.io.hdf5 import load_packing


def time_step(path: str, steps: int, threads: int, serial_below: int) -> tuple[int, float]:
    """(n, µs per step) of a fresh simulation of the state at ``path`` on ``threads`` threads."""
    p = load_packing(path)
    nb.set_num_threads(threads)
    saved = dynamics.SERIAL_BELOW
    dynamics.SERIAL_BELOW = serial_below
    try:
        sim = dynamics.Simulation(p, CellControl.fixed(), cundall=0.0, refresh_every=1000)
    finally:
        dynamics.SERIAL_BELOW = saved
    sim.run(200)
    t = time.perf_counter()
    sim.run(steps)
    return p.n, (time.perf_counter() - t) / steps * 1e6


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state")
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    if not Path(args.state).is_file():
        raise SystemExit(f"error: state {args.state} is not a file")
    if args.steps < 1 or args.rounds < 1:
        raise SystemExit(f"error: --steps = {args.steps} and --rounds = {args.rounds} must both be >= 1")
    cases = [("1 thread", 1, dynamics.SERIAL_BELOW), ("2 threads, forced", 2, 0),
             ("2 threads, default", 2, dynamics.SERIAL_BELOW)]  # fmt: skip
    for k in range(args.rounds):
        for label, threads, below in cases:
            n, us = time_step(args.state, args.steps, threads, below)
            print(f"round {k + 1}, n = {n}, {label}: {us:.1f} µs per step, {us / n:.3f} µs per particle-step")
    print(f"SERIAL_BELOW = {dynamics.SERIAL_BELOW}")


if __name__ == "__main__":
    main()
