"""Fig. 1 (Φ, z*, x0 against P over the pressure cycle) from `beadpack cycle` output folders.

    python benchmarks/cycle_fig1.py A=cycleA/ D=cycleD/ -o fig1/

Each folder holds the ``results.csv`` of one cycle and ``cycle.json`` (its source
state, analysed as the first row).  Prints the acceptance figures of issue 3 item 3
(z* rise, Φ return, A's z* drop) and writes the figure through
``beadpack.plots.make_figures``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

from beadpack.io.hdf5 import load_packing
from beadpack.structure.microstructure import analyse
from beadpack.study.figures import make_figures


def table(series: str, folder: Path) -> pd.DataFrame:
    rows = pd.read_csv(folder / "results.csv")
    spec = json.loads((folder / "cycle.json").read_text())
    first = analyse(load_packing(spec["source"]))
    p0 = first["pressure"]
    peak = int(np.argmax(rows["target_pressure"].to_numpy()))
    rows["branch"] = ["up" if k <= peak else "down" for k in range(len(rows))]
    start = {k: first[k] for k in ("phi", "z", "z_star", "x0", "pressure")}
    start.update(branch="up", level=-1, target_pressure=p0)
    d = pd.concat([pd.DataFrame([start]), rows], ignore_index=True)
    d["pressure"] = d["target_pressure"]
    d["series"] = series
    d["sample"] = 0
    return d


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("cycles", nargs="+", help="SERIES=FOLDER")
    ap.add_argument("-o", "--out", default="results/fig1")
    args = ap.parse_args()
    frames = []
    for item in args.cycles:
        s, f = item.split("=", 1)
        d = table(s, Path(f))
        frames.append(d)
        zs = d["z_star"].to_numpy()
        up = d[d["branch"] == "up"]
        print(
            f"{s}: z* {zs[0]:.3f} -> {up['z_star'].max():.3f} at {up['pressure'].max():.3g} Pa -> {zs[-1]:.3f} "
            f"(drop {zs[0] - zs[-1]:.3f}); Φ {d['phi'].iloc[0]:.4f} -> {d['phi'].max():.4f} -> "
            f"{d['phi'].iloc[-1]:.4f} "
            f"(return {abs(d['phi'].iloc[-1] - d['phi'].iloc[0]):.4f}); "
            f"x0 {d['x0'].iloc[0]:.3f} -> {d['x0'].iloc[-1]:.3f}"
        )
    df = pd.concat(frames, ignore_index=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "cycle_table.csv", index=False)
    rep = make_figures(df, out)
    print(json.dumps({k: v for k, v in rep.items() if k == "fig01"}, default=str))


if __name__ == "__main__":
    main()
