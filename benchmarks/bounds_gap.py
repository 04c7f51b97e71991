"""Issue #14, item 4: where the Voigt–Reuss gap of B comes from (Fig. 4), from a campaign's tables.

B^Voigt/B^Reuss = Z(1/3) Z̃(5/3) (eqs. 26–27), so the gap factors into the width of the normal-force
distribution, Z(1/3) Z(5/3), and the tangential forces' share, Z̃(5/3)/Z(5/3).  Prints, per series and
first-compression level, the gap, the two factors and the bound computed from the contact sum against
B^e/Z̃(5/3), as means over samples.

    python benchmarks/bounds_gap.py docs/reproduction [--series A C D]
"""

from __future__ import annotations

import argparse

from beadpack.study.report import read_tables


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tables", help="a folder of campaign tables (results.csv or results.parquet)")
    ap.add_argument("--series", nargs="+", default=["A", "C", "D"])
    args = ap.parse_args()
    t = read_tables(args.tables)["results"]
    t = t[(t["variant"] == "standard") & (t["branch"] == "up") & t["series"].isin(args.series)].copy()
    d = t.assign(
        gap=t["B_voigt"] / t["B_reuss"],
        normal=t["Z_1_3"] * t["Z_5_3"],
        tangential=t["Zt_5_3"] / t["Z_5_3"],
        reuss_sum_over_stats=t["B_reuss"] * t["Zt_5_3"] / t["B_e"],
    )
    cols = ["gap", "normal", "tangential", "Z_1_3", "Z_5_3", "Z_2", "mean_mobilization", "reuss_sum_over_stats"]
    m = d.groupby(["series", "P_target"])[cols].mean()
    m.insert(0, "samples", d.groupby(["series", "P_target"])["sample"].nunique())
    m["normal_share"] = (m["normal"] - 1.0) / (m["gap"] - 1.0)
    print(m.to_string(float_format=lambda x: f"{x:.4f}"))


if __name__ == "__main__":
    main()
