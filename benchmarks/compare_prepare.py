"""Two runs of ``bench_prepare.py`` side by side (issue #17, item 1): per seed, the steps, seconds and state, and
per series the mean change of each statistic in units of the first run's sample-to-sample standard deviation.

``bench_prepare.py`` prints one JSON row per sample; save each run's output and give the two files:

    python benchmarks/bench_prepare.py --series A --n 4000 --samples 3 > after.log     # this tree
    PYTHONPATH=/tmp/before/src python benchmarks/bench_prepare.py --series A --n 4000 --samples 3 > before.log
    python benchmarks/compare_prepare.py before.log after.log
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

STATS = ("phi", "z_star", "x0", "B", "G")
FORMAT = {"phi": "{:.4f}", "z_star": "{:.3f}", "x0": "{:.2%}", "B": "{:.2f}", "G": "{:.2f}"}


def rows(path: Path) -> dict[tuple[str, int], dict]:
    """The JSON rows of a ``bench_prepare.py`` log, by (series, seed); B and G in MPa."""
    out = {}
    for line in path.read_text().splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            r["B"], r["G"] = r["B"] / 1e6, r["G"] / 1e6
            out[(r["series"], int(r["seed"]))] = r
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    args = ap.parse_args()
    for p in (args.before, args.after):
        if not p.is_file():
            raise SystemExit(f"log = {str(p)!r} is not a file")
    before, after = rows(args.before), rows(args.after)
    common = sorted(set(before) & set(after))
    if not common:
        raise SystemExit("the two logs share no (series, seed)")
    print("| series | seed | steps, before → after | seconds | ms/step | " + " | ".join(STATS) + " |")
    print("|---" * (5 + len(STATS)) + "|")
    for key in common:
        b, a = before[key], after[key]
        cells = [f"{b['steps']:,} → {a['steps']:,}".replace(",", " "), f"{b['seconds']:.1f} → {a['seconds']:.1f}",
                 f"{b['seconds'] / b['steps'] * 1e3:.3f} → {a['seconds'] / a['steps'] * 1e3:.3f}"]  # fmt: skip
        cells += [f"{FORMAT[k].format(b[k])} → {FORMAT[k].format(a[k])}" for k in STATS]
        print(f"| {key[0]} | {key[1]} | " + " | ".join(cells) + " |")
    print()
    for series in sorted({k[0] for k in common}):
        keys = [k for k in common if k[0] == series]
        parts = []
        for s in STATS:
            vb = np.array([before[k][s] for k in keys])
            va = np.array([after[k][s] for k in keys])
            sd = vb.std(ddof=1) if len(keys) > 1 else float("nan")
            parts.append(f"{s} {va.mean() - vb.mean():+.4g} ({(va.mean() - vb.mean()) / sd:+.1f} s.d.)")
        slow_b = max(before[k]["seconds"] for k in keys)
        slow_a = max(after[k]["seconds"] for k in keys)
        print(f"{series} ({len(keys)} seeds): mean change " + ", ".join(parts)
              + f"; slowest seed {slow_b:.1f} → {slow_a:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
