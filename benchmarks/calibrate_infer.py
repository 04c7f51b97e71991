"""Issue 6, item 5: `beadpack infer` on held-out samples of a campaign, and the shipped calibration.

Leave-one-series-out (issue #14): for each series, fit on the others and infer z* of its states as a
preparation the fit has not seen (the interval then carries the scatter between preparations).
Leave-one-sample-out: for each sample number, fit the calibration on the other samples (every series and
level, standard moduli) and infer z* of the held-out states from their B, G and P (and Φ, or not).  Prints
the coverage of the reported 90 % interval and the mean error.  ``--write`` then fits on the whole table and
writes ``src/beadpack/data/calibration_default.json`` with its provenance.

    python benchmarks/calibrate_infer.py results/figures [--write]
"""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np

from beadpack.study.infer import cross_validate, fit_calibration, save_calibration, series_coverage
from beadpack.study.tables import read_results

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent / "src" / "beadpack" / "data" / "calibration_default.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", help="campaign output folder")
    ap.add_argument("--write", action="store_true", help=f"write {DEFAULT.name}")
    args = ap.parse_args()
    df = read_results(args.results)
    d = df[df["variant"] == "standard"] if "variant" in df.columns else df
    d = d[np.isfinite(d[["B", "G", "z_star", "phi", "pressure"]].astype(float)).all(axis=1)]
    cv, cv_series = {}, {}
    for use_phi in (True, False):
        # leave one protocol out: train without a series, test on it (its preparation unknown to the fit)
        rs = cross_validate(d, fold="series", use_phi=use_phi)
        cv_series[use_phi] = rs
        count = {s: sum(r["series"] == s for r in rs["rows"]) for s in series_coverage(rs)}
        print(f"leave one series out, Φ {'given' if use_phi else 'not given'}: {rs['n']} states, 90 % coverage "
              f"{100 * rs['coverage']:.1f} %, mean |error| {rs['mean_abs_error']:.3f}; per series: "
              + ", ".join(f"{s} {100 * c:.0f} % of {count[s]}" for s, c in series_coverage(rs).items()))  # fmt: skip
    for use_phi in (True, False):
        r = cross_validate(d, fold="sample", use_phi=use_phi)
        cv[use_phi] = r
        print(f"leave one sample out, Φ {'given' if use_phi else 'not given'}: {r['n']} states, "
              f"90 % interval holds the true z* for {100 * r['coverage']:.1f} %, within 1 s.d. "
              f"{100 * r['within_sd']:.1f} %, mean |error| {r['mean_abs_error']:.3f}")  # fmt: skip
        by = {}
        for row in r["rows"]:
            by.setdefault(row["series"], []).append(row["z_lo"] <= row["z_true"] <= row["z_hi"])
        print("  per series: " + ", ".join(f"{s} {100 * np.mean(v):.0f} % of {len(v)}" for s, v in sorted(by.items())))
    if args.write:
        spec = (Path(args.results) / "spec.toml").read_text()
        sp = tomllib.loads(spec)
        prov = {
            "campaign": f"{sp.get('name')}: {sp.get('description')} (examples/{sp.get('name')}.toml)",
            "n": [int(sp["n"])],
            "series": sorted(d["series"].unique().tolist()),
            "samples": int(d["sample"].nunique()),
            "rows": int(len(d)),
            "pressures_Pa": [float(d["pressure"].min()), float(d["pressure"].max())],
            "cross_validation": {
                "fold": "sample, leave one out",
                "n": cv[True]["n"],
                "coverage_90_with_phi": cv[True]["coverage"],
                "coverage_90_without_phi": cv[False]["coverage"],
                "within_1sd_with_phi": cv[True]["within_sd"],
                "mean_abs_error_z_star_with_phi": cv[True]["mean_abs_error"],
                "mean_abs_error_z_star_without_phi": cv[False]["mean_abs_error"],
                "series_out_coverage_90_with_phi": cv_series[True]["coverage"],
                "series_out_coverage_90_without_phi": cv_series[False]["coverage"],
                # read by infer_z: the series it names when the preparation is unknown
                "series_out_coverage_90_by_series_with_phi": series_coverage(cv_series[True]),
                "series_out_coverage_90_by_series_without_phi": series_coverage(cv_series[False]),
            },  # fmt: skip
            "made_by": "benchmarks/calibrate_infer.py --write",
        }
        cal = fit_calibration(d, provenance=prov)
        save_calibration(cal, DEFAULT)
        print(f"wrote {DEFAULT}")
        print(json.dumps(prov, indent=1))


if __name__ == "__main__":
    main()
