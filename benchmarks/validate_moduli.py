"""Stiffness-matrix moduli against the DEM engine (issue 4, acceptance item 2).

For a state file (or a freshly prepared frictional packing), applies ±Δε strain
steps with the MD engine (contacts fixed, no sliding, relaxation to 1e-6 of the
force criterion), and compares the measured stress changes with the columns of
the 6×6 stiffness C from ``beadpack.elasticity.moduli``.

    python benchmarks/validate_moduli.py [STATE.h5] [--n 1000 --pressure 1e4]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from beadpack.elastic.moduli import moduli
from beadpack.experiments.strainprobe import probe_stiffness
from beadpack.io.hdf5 import load_packing
from beadpack.protocols.gas import compress_gas


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("state", nargs="?")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--pressure", type=float, default=1e5)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    if args.state:
        p = load_packing(args.state)
        src = args.state
    else:
        p = compress_gas(args.n, args.pressure, seed=args.seed, mu=0.3)
        src = f"compress_gas(n={args.n}, P={args.pressure:g}, mu=0.3), converged={p.meta['stages'][-1]['converged']}"
    t0 = time.perf_counter()
    res = moduli(p)
    C = np.asarray(res.C)
    t1 = time.perf_counter()
    probe = probe_stiffness(p)
    t2 = time.perf_counter()
    out = {"state": src, "n": p.n, "amplitude": probe["amplitude"], "moduli_seconds": t1 - t0,
           "probe_seconds": t2 - t1, "errors": {}}  # fmt: skip
    for d, col in probe["columns"].items():
        err = float(np.linalg.norm(col - C[:, d]) / np.linalg.norm(C[:, d]))
        out["errors"][f"column_{d + 1}"] = err
        print(f"C[:, {d + 1}] matrix {np.array2string(C[:, d] / 1e6, precision=3)} MPa")
        print(f"C[:, {d + 1}] DEM    {np.array2string(col / 1e6, precision=3)} MPa   relative error {err:.2e}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
