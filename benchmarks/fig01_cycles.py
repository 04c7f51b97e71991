"""Fig. 1 of the paper (Φ, z*, x₀ against P over the pressure cycle) from ``beadpack cycle`` folders (issue 3, item 3).

Each folder holds one cycle's ``results.csv`` and ``cycle.json`` (its source state).  The source state is
analysed and put first (the cycle's start at its own pressure), levels up to the largest pressure are the
"up" branch and the rest "down".  Prints the start/end Φ and z* of each cycle and writes ``fig01.png``.

    python benchmarks/fig01_cycles.py results/cycleA4000 results/cycleD4000 --out docs/figures/cycles_n4000
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from beadpack.io.hdf5 import load_packing
from beadpack.structure.microstructure import analyse
from beadpack.study.figures import make_figures


def cycle_table(folder: Path) -> pd.DataFrame:
    rows = pd.read_csv(folder / "results.csv")
    src = load_packing(json.loads((folder / "cycle.json").read_text())["source"])
    r = analyse(src, series=str(rows["series"].iloc[0]))
    start = {k: r[k] for k in ("phi", "z_star", "x0", "z", "pressure") if k in r}
    start.update({"series": rows["series"].iloc[0], "seed": rows["seed"].iloc[0], "level": -1})
    df = pd.concat([pd.DataFrame([start]), rows], ignore_index=True)
    top = int(df["pressure"].idxmax())
    df["branch"] = ["up" if k <= top else "down" for k in range(len(df))]
    df["level"] = range(len(df))
    df["variant"] = "standard"
    return df


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    tables = [cycle_table(Path(f)) for f in args.folders]
    for t in tables:
        a, b = t.iloc[0], t.iloc[-1]
        top = t.loc[t["pressure"].idxmax()]
        print(json.dumps({"series": a["series"], "levels": len(t) - 1, "phi_start": round(a["phi"], 4),
                          "phi_end": round(b["phi"], 4), "dphi": round(b["phi"] - a["phi"], 4),
                          "z_star_start": round(a["z_star"], 3), "z_star_top": round(top["z_star"], 3),
                          "z_star_end": round(b["z_star"], 3), "z_star_drop": round(a["z_star"] - b["z_star"], 3),
                          "x0_end": round(b["x0"], 4)}))  # fmt: skip
    rep = make_figures(pd.concat(tables, ignore_index=True), args.out, formats=("png",), only=["fig01"])
    print(json.dumps(rep.get("fig01")))


if __name__ == "__main__":
    main()
