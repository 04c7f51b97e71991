"""Issue #17, item 1: could A's frictionless gas stage stop earlier?  Snapshots of the gas stage, each finished as A.

Runs the A gas stage (``jammed_gas("A", n, seed)``, the recipe's frictionless compression until the criteria hold
within a factor 100) and saves the partial gas every ``--every`` steps.  Each snapshot, and the jammed gas, is then
finished by ``prepare("A", gas=...)`` (friction on at μ = 0.3, equilibrium with Cundall damping 0.7 at I = 1e-4,
then the release of sliding contacts), and the finished state's Φ, z*, x₀, B and G are printed.  If a
snapshot taken well before the end gave the same state, the gas stage could end there.

    python benchmarks/gas_end_snapshots.py --n 4000 --seed 1 --every 150000 -o /tmp/gas_end
    python benchmarks/gas_end_snapshots.py --finish /tmp/gas_end/gas_0450000.h5 ...   # finish saved snapshots only
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from beadpack.elastic.moduli import moduli
from beadpack.engine.state import Packing
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.series import jammed_gas, prepare
from beadpack.structure.microstructure import analyse


def finish_as_a(gas: Packing) -> str:
    """The rest of ``prepare("A")`` from a (partial) jammed gas, by ``prepare(..., gas=...)`` itself; one line on
    the finished state."""
    g = gas.copy()
    part = g.meta.pop("jammed_gas_partial", None)
    if part is not None:  # a snapshot: the recipe of the gas it is part of
        g.meta["jammed_gas"] = {k: v for k, v in part.items() if k != "steps"}
    rec = g.meta["jammed_gas"]
    p = prepare("A", rec["n"], rec["pressure"], seed=rec["seed"], gas=g)
    a, m = analyse(p), moduli(p)
    return (f"gas steps {g.step:>8} (gas Φ {g.phi:.4f}): finish {p.step - g.step:>7} steps; Φ {p.phi:.4f}, "
            f"z* {a['z_star']:.3f}, x0 {a['x0']:.4f}, B {m.B / 1e6:.2f} MPa, G {m.G / 1e6:.2f} MPa")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--every", type=int, default=150_000, help="gas steps between two snapshots (a multiple of 500)")
    ap.add_argument("-o", "--output", type=Path, help="a new folder for the snapshots")
    ap.add_argument("--finish", type=Path, nargs="+", help="only finish these saved snapshots")
    args = ap.parse_args()
    if args.finish:
        for f in args.finish:
            if not f.is_file():
                raise SystemExit(f"--finish = {str(f)!r} is not a file")
        for f in args.finish:
            print(finish_as_a(load_packing(f)), flush=True)
        return
    if args.every < 500 or args.every % 500:
        raise SystemExit(f"--every = {args.every}: must be a positive multiple of 500 (the criteria are checked "
                         "every 500 steps)")  # fmt: skip
    if args.output is None or args.output.exists():
        raise SystemExit(f"--output = {args.output!r}: give a new folder")
    args.output.mkdir(parents=True)
    snaps: list[Path] = []

    def snapshot(q: Packing) -> None:
        steps = int(q.meta["jammed_gas_partial"]["steps"])
        if steps % args.every == 0:
            f = args.output / f"gas_{steps:07d}.h5"
            save_packing(q, f)
            snaps.append(f)

    t0 = time.perf_counter()
    gas = jammed_gas("A", args.n, seed=args.seed, snapshot=snapshot)
    print(f"A gas, n = {args.n}, seed {args.seed}: {gas.step} steps, {time.perf_counter() - t0:.0f} s; "
          f"{len(snaps)} snapshots in {args.output}", flush=True)  # fmt: skip
    for f in snaps:
        print(finish_as_a(load_packing(f)), flush=True)
    print(finish_as_a(gas) + "  (the jammed gas: the recipe's A)", flush=True)


if __name__ == "__main__":
    main()
