"""Issue #17, item 2: does a cycle run with fewer release rounds make the same states? Per level, in s.d. units.

``criteria_trace.py --state RESULTS/states/A/s0K/L01.h5 --cycle --release-rounds 2`` replays a campaign
sample's whole cycle with a changed ``release_sliding``; its output has one line per level (steps, Φ, z*,
x₀, B, G). This compares those lines with the campaign's own rows of the same sample (``results.csv`` of
its tables), level by level: the steps saved, and each state quantity's difference in units of the
sample-to-sample standard deviation of the campaign at that level (the issue's criterion: within 1 s.d.).

    python benchmarks/release_rounds_check.py docs/reproduction --series A --trace 1=s1.txt 2=s2.txt 3=s3.txt
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pandas as pd

LEVEL = re.compile(
    r"L(?P<level>\d+) P\s+(?P<P>\S+) Pa:\s+(?P<steps>\d+) steps; Φ (?P<phi>\S+), z\* (?P<z_star>\S+), "
    r"x0 (?P<x0>\S+), B (?P<B>\S+) Pa, G (?P<G>\S+) Pa"
)
QUANTITIES = ("phi", "z_star", "x0", "B", "G")


def read_trace(path: str) -> pd.DataFrame:
    """The level lines of one ``criteria_trace.py --cycle`` output."""
    rows = [m.groupdict() for m in map(LEVEL.search, Path(path).read_text(encoding="utf-8").splitlines()) if m]
    if not rows:
        raise SystemExit(f"error: --trace {path} has no level lines of criteria_trace.py --cycle")
    d = pd.DataFrame(rows)
    return d.astype({"level": int, "steps": int, **{q: float for q in ("P", *QUANTITIES)}})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tables", help="a campaign's tables folder (results.csv)")
    ap.add_argument("--series", default="A")
    ap.add_argument("--trace", nargs="+", required=True, help="SAMPLE=FILE, one per replayed sample")
    ap.add_argument("--start-level", type=int, default=1,
                    help="campaign level of the replay's start state (its line k is level start + k)")  # fmt: skip
    args = ap.parse_args()
    res = pd.read_csv(Path(args.tables) / "results.csv")
    res = res[(res.series == args.series) & (res.variant == "standard")]
    sd = res.groupby("level")[list(QUANTITIES)].std()
    worst_all = {q: 0.0 for q in QUANTITIES}
    for item in args.trace:
        sample, _, path = item.partition("=")
        if not (sample.isdigit() and path):
            raise SystemExit(f"error: --trace {item!r} must be SAMPLE=FILE, SAMPLE a sample number")
        new = read_trace(path)
        new["level"] += args.start_level
        new = new.set_index("level")
        if not np.allclose(new.P, res[res["sample"] == int(sample)].set_index("level").P_target.loc[new.index],
                           rtol=1e-3):  # fmt: skip
            raise SystemExit(f"error: --trace {path}: its pressures are not the campaign's at those levels")
        old = res[res["sample"] == int(sample)].set_index("level").loc[new.index]
        saved = 1.0 - new.steps.sum() / old.eq_steps.sum()
        print(f"{args.series} sample {sample}: {int(old.eq_steps.sum())} -> {int(new.steps.sum())} steps over "
              f"levels {new.index.min()}-{new.index.max()} ({-100 * saved:+.1f} %)")  # fmt: skip
        z = (new[list(QUANTITIES)] - old[list(QUANTITIES)]) / sd.loc[new.index]
        for q in QUANTITIES:
            k = int(np.nanargmax(np.abs(z[q].to_numpy())))
            lev = z.index[k]
            rel = new[q].iloc[k] / old[q].iloc[k] - 1.0
            worst_all[q] = max(worst_all[q], abs(float(z[q].iloc[k])))
            beyond = int((np.abs(z[q]) > 1).sum())
            print(f"  {q:<7} worst at L{lev:02d} (P = {new.P.iloc[k]:.3g} Pa): {float(z[q].iloc[k]):+.2f} s.d. "
                  f"({100 * rel:+.2f} %); {beyond} of {len(z)} levels beyond 1 s.d.")  # fmt: skip
    print("worst over the samples, in s.d.: " + ", ".join(f"{q} {v:.2f}" for q, v in worst_all.items()))


if __name__ == "__main__":
    main()
