"""The frictionless finish of A0 (issue #17, item 1), this tree against an earlier one: seconds, L-BFGS iterations
and the state statistics.

A0's preparation is the shared frictionless gas (as A's, ``jammed_gas``), then the enthalpy minimiser and an MD
check of at most 50 000 steps, repeated while the check fails (``protocols.stages._minimise_and_check``).  This
script runs that finish, ``prepare("A0", gas=...)``, from saved jammed gases, in a fresh process per tree and gas,
one after the other, on a quiet machine.  The earlier tree is a source folder put first on ``PYTHONPATH``
(``git archive COMMIT src | tar -x -C DIR`` gives ``DIR/src``); each tree's numba cache is warmed first by the
finish of the first gas, outside the timing.  It prints each finish's stages, its Φ, z*, x₀, B and G, and, over the
gases, the mean change of each statistic against the earlier tree's sample-to-sample standard deviation.

    python -c "import sys, beadpack as bp; from beadpack.protocols.series import jammed_gas; \\
        bp.save(jammed_gas('A0', 4000, 1e4, seed=int(sys.argv[1])), sys.argv[2])" 1 /tmp/gas_s1.h5   # seeds 1, 2, 3
    mkdir -p /tmp/before && git archive 13f49d5 src | tar -x -C /tmp/before
    python benchmarks/bench_minimise.py /tmp/gas_s1.h5 /tmp/gas_s2.h5 /tmp/gas_s3.h5 --before /tmp/before/src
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

FINISH = """
import json, sys, time
import beadpack as bp
from beadpack.elastic.moduli import moduli
from beadpack.structure.microstructure import analyse
g = bp.load(sys.argv[1])
rec = g.meta["jammed_gas"]
t = time.perf_counter()
p = bp.prepare("A0", rec["n"], rec["pressure"], seed=rec["seed"], gas=g)
seconds = time.perf_counter() - t
a, m = analyse(p), moduli(p)
stages = [[s["name"], s["steps"], s["seconds"], s["converged"]] for s in p.meta["stages"][1:]]
print(json.dumps({"seed": rec["seed"], "seconds": seconds, "stages": stages, "phi": p.phi, "z_star": a["z_star"],
                  "x0": a["x0"], "B": m.B, "G": m.G}))
"""
STATS = ("phi", "z_star", "x0", "B", "G")


def finish(gas: Path, src: Path | None) -> dict:
    """``prepare("A0", gas=...)`` in a fresh process of the tree ``src`` (None: this one); its JSON line."""
    out = subprocess.run([sys.executable, "-c", FINISH, str(gas)], env=tree_env(src), check=True, capture_output=True,
                         text=True).stdout  # fmt: skip
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("gas", type=Path, nargs="+", help="jammed gases of A0 (jammed_gas('A0', ...)), one per seed")
    ap.add_argument("--before", type=Path, required=True, help="the earlier tree's src folder")
    args = ap.parse_args()
    for g in args.gas:
        if not g.is_file():
            raise SystemExit(f"gas = {str(g)!r} is not a file")
    if not (args.before / "beadpack" / "__init__.py").is_file():
        raise SystemExit(f"--before = {str(args.before)!r} has no beadpack/__init__.py: give the tree's src folder")
    trees = {"before": args.before.resolve(), "after": None}
    print(f"1-min load average at the start: {os.getloadavg()[0]:.2f}", flush=True)
    for src in trees.values():  # warm the numba caches
        finish(args.gas[0], src)
    res: dict[str, list[dict]] = {k: [] for k in trees}
    for g in args.gas:
        for name, src in trees.items():
            r = finish(g, src)
            res[name].append(r)
            st = "; ".join(f"{s[0].replace('enthalpy minimisation', 'L-BFGS').replace('equilibrate mu=0', 'MD')} "
                           f"{s[1]} in {s[2]:.1f} s" for s in r["stages"])  # fmt: skip
            print(f"seed {r['seed']} {name:>6}: {r['seconds']:6.1f} s | Φ {r['phi']:.5f} z* {r['z_star']:.4f} "
                  f"x0 {r['x0']:.5f} B {r['B'] / 1e6:.2f} MPa G {r['G'] / 1e6:.2f} MPa | {st}", flush=True)  # fmt: skip
    tb = [r["seconds"] for r in res["before"]]
    ta = [r["seconds"] for r in res["after"]]
    print(f"finish seconds, before: {' / '.join(f'{t:.1f}' for t in tb)}; after: {' / '.join(f'{t:.1f}' for t in ta)}"
          f"; ratio of the sums {sum(ta) / sum(tb):.2f}")  # fmt: skip
    for k in STATS:
        b = np.array([r[k] for r in res["before"]])
        a = np.array([r[k] for r in res["after"]])
        sd = float(b.std(ddof=1)) if b.size > 1 else float("nan")
        verdict = "within 1 s.d." if abs(a.mean() - b.mean()) <= sd else "OUTSIDE 1 s.d."
        print(f"{k:>7}: mean before {b.mean():.6g}, after {a.mean():.6g}, change {a.mean() - b.mean():+.3g}, "
              f"s.d. before {sd:.3g}: {verdict}")  # fmt: skip


if __name__ == "__main__":
    main()
