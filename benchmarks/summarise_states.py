"""Issue 3, items 1 and 2 on saved states: the state variables by series, mean ± s.d., and equilibrium.

For every ``.h5`` state given (files or folders), ``analyse`` gives Φ, z, z*, x₀, x₂ and H/[6n(1−x₀)];
the engine's criteria (``equilibrium_report``, at the state's own pressure) say whether it is
equilibrated, and ``n_sliding`` counts contacts exactly at ‖T‖ = μN.  States are grouped by series and
rounded pressure, and each group is printed as mean ± s.d. with its sample count.

    python benchmarks/summarise_states.py results/prep4000 results/prepZ
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path

import numpy as np

from beadpack.engine.cell import CellControl
from beadpack.engine.equilibrium import equilibrium_report
from beadpack.io.hdf5 import load_packing
from beadpack.structure.microstructure import analyse

KEYS = ("phi", "z", "z_star", "x0", "x2", "H_per_dof", "mobilized_fraction")


def one(path: Path) -> dict:
    p = load_packing(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = analyse(p, series=p.meta.get("series"))
        eq = equilibrium_report(p, CellControl.isotropic(r["pressure"]))
    vals = {k: (math.nan if r[k] is None else float(r[k])) for k in KEYS}
    return {"state": path.name, "series": r.get("series"), "n": p.n, "pressure": r["pressure"],
            "equilibrated": bool(eq.ok), "ratios": {k: float(v) for k, v in eq.ratios.items()},
            "n_sliding": int(r["n_sliding"]), **vals}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--pattern", default="*.h5")
    args = ap.parse_args()
    files: list[Path] = []
    for a in map(Path, args.paths):
        files += sorted(a.glob(args.pattern)) if a.is_dir() else [a]
    rows = [one(f) for f in files]
    for r in rows:
        print(json.dumps(r), flush=True)
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r["series"], r["n"], float(f"{r['pressure']:.2g}")), []).append(r)
    print("\nmean ± s.d. by series, n and pressure (samples; equilibrated; states with a contact at μN):")
    for (s, n, P), rs in sorted(groups.items(), key=lambda kv: (str(kv[0][0]), kv[0][2])):
        cells = []
        for k in KEYS:
            v = np.array([r[k] for r in rs], float)
            cells.append(f"{k} {v.mean():.4f}±{(v.std(ddof=1) if v.size > 1 else 0.0):.4f}")
        eq = sum(r["equilibrated"] for r in rs)
        sl = sum(r["n_sliding"] > 0 for r in rs)
        print(f"  {s} n={n} P={P:g} Pa ({len(rs)}; {eq}/{len(rs)}; {sl}): " + ", ".join(cells))


if __name__ == "__main__":
    main()
