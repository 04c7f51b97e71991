"""Issue 6, item 4: the paper's statements, checked on a campaign's results table.

Prints, from the standard moduli on the loading branch (level means over samples):
* the exponent of G ∝ P^k and B ∝ P^k per series (the paper: G rises faster in C and D than in A);
* ν* at the lowest and the highest pressure per series (the paper: ν* falls with P);
* the fraction of states with B_reuss ≤ B ≤ B_voigt (every state, both branches);
* the zero of the linear fit of g_a against z* for the A00 rows (the paper: 5.994 ± 0.008), as Fig. 8 draws it.

    python benchmarks/check_figures.py results/figures
"""

from __future__ import annotations

import argparse

import numpy as np

from beadpack.study.figures import fit_zero
from beadpack.study.tables import read_results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results")
    args = ap.parse_args()
    df = read_results(args.results)
    std = df[df["variant"] == "standard"]
    up = std[std["branch"] != "down"]
    print(f"{len(df)} rows, {df['series'].nunique()} series, {df['sample'].nunique()} samples")
    print(f"{'series':>6} {'G ~ P^k':>8} {'B ~ P^k':>8} {'nu(Pmin)':>9} {'nu(Pmax)':>9} {'Pmin':>9} {'Pmax':>9}")
    for s, d in up.groupby("series"):
        m = d.groupby("P_target")[["G", "B", "nu"]].mean().sort_index()
        m = m[np.isfinite(m).all(axis=1)]
        if len(m) < 2:
            continue
        # the exponent over the first decade above the preparation pressure, where the paper quotes it
        low = m[m.index <= 10.0 * m.index.min() * 1.01]
        kg = np.polyfit(np.log(low.index), np.log(low["G"]), 1)[0]
        kb = np.polyfit(np.log(low.index), np.log(low["B"]), 1)[0]
        print(f"{s:>6} {kg:>8.3f} {kb:>8.3f} {m['nu'].iloc[0]:>9.3f} {m['nu'].iloc[-1]:>9.3f} "
              f"{m.index.min():>9.3g} {m.index.max():>9.3g}")  # fmt: skip
    ok = std[np.isfinite(std[["B", "B_reuss", "B_voigt"]]).all(axis=1)]
    inside = (ok["B_reuss"] <= ok["B"]) & (ok["B"] <= ok["B_voigt"])
    print(f"B_reuss <= B <= B_voigt on {int(inside.sum())} of {len(ok)} states")
    fr = df[(df["variant"] == "frictionless") & (df["branch"] != "down")]
    if len(fr):
        m = fr.groupby(["series", "P_target"])[["g_a", "z_star"]].mean().sort_values("z_star")
        z, g = m["z_star"].to_numpy()[:6], m["g_a"].to_numpy()[:6]
        f = fit_zero(z, g)
        print(f"A00: g_a = 0 at z* = {f['x0']:.3f} ± {f['x0_sd']:.3f} (fit through the {f['n']} lowest-z* levels;"
              " paper 5.994 ± 0.008)")  # fmt: skip


if __name__ == "__main__":
    main()
