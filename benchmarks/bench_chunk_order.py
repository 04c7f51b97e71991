"""A stored pair list in another run's chunk order, against the same list put in this run's (issue #17, item 3).

Loads the dense n = 4000 state of ``bench_engine.py`` (saved by a one-thread run, so its list is in a
one-block traversal order) twice on 2 threads: once as a Simulation makes it now (the list put in its own
chunk order, ``neighbours.reorder_for_blocks``) and once with that step switched off (the old behaviour:
the first of two chunks holds most of the contacts). It times 200-step blocks of the two, interleaved and
in alternating order, before either list is rebuilt, and prints the median of the blocks' time ratios and
the largest position difference between the two runs (round-off: the pairs are summed in another order).

    NUMBA_NUM_THREADS=2 python benchmarks/bench_chunk_order.py [--blocks 9]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--blocks", type=int, default=9)
    ap.add_argument("--steps", type=int, default=200, help="steps per block")
    args = ap.parse_args()

    import numba

    import beadpack.engine.dynamics as dyn
    import bench_engine
    from beadpack.engine.cell import CellControl
    from beadpack.engine.pair_kernel import chunk_bounds
    from beadpack.io.hdf5 import load_packing

    numba.set_num_threads(2)
    state = bench_engine.CACHE / "dense_4000.h5"
    if not state.exists():
        bench_engine.CACHE.mkdir(exist_ok=True)
        bench_engine.build_state(4000, state)
    sims = {"own order": dyn.Simulation(load_packing(state), CellControl.fixed(), refresh_every=1000)}
    keep = dyn.fits_blocks
    dyn.fits_blocks = lambda *args: True  # the behaviour before: the stored order is kept
    try:
        sims["stored order"] = dyn.Simulation(load_packing(state), CellControl.fixed(), refresh_every=1000)
    finally:
        dyn.fits_blocks = keep
    for name, sim in sims.items():
        p = sim.p
        b = chunk_bounds(p.pair_i.size, sim.nchunk)
        share = [int((p.h_prev[lo:hi] > 0).sum()) for lo, hi in zip(b[:-1], b[1:], strict=True)]
        print(f"{name}: {sim.nchunk} chunks, contacts per chunk {share}")
        sim.run(args.steps)  # warm up
    times: dict[str, list[float]] = {name: [] for name in sims}
    names = list(sims)
    for r in range(args.blocks):
        for name in names if r % 2 == 0 else names[::-1]:
            t = time.perf_counter()
            sims[name].run(args.steps)
            times[name].append((time.perf_counter() - t) / args.steps / sims[name].p.n * 1e6)
    for name in names:
        print(f"{name}: " + " ".join(f"{x:.3f}" for x in times[name]) + f" us/particle-step, rebuilds "
              f"{sims[name].rebuilds}")  # fmt: skip
    ratio = np.median(np.array(times["own order"]) / np.array(times["stored order"]))
    diff = np.abs(sims["own order"].p.pos - sims["stored order"].p.pos).max() / sims["own order"].p.diameter
    print(f"median time ratio, own / stored order: {ratio:.2f}; largest position difference {diff:.1e} a")


if __name__ == "__main__":
    main()
