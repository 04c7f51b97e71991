"""Issue 5, item 2 at n = 4000: ε₁^elas of C at five pressures, 10 kPa–1 MPa, and Fig. 13.

Each given C state at 10 kPa (e.g. from ``prepare_moduli_4000.py --series C``) is compressed level by
level with ``compress_to`` (31.6 kPa, 100 kPa, 316 kPa, 1 MPa; each level ends with ``release_sliding``),
and a triaxial test (``triaxial_test``) is run on every level.  Levels are cached next to ``--out``, so a
rerun continues.  Prints ε₁^elas (against E* of the stiffness matrix), q_elas/P and E_init/E* per level,
the fitted exponent per sample and over all samples, and writes Fig. 13.

    NUMBA_NUM_THREADS=2 python benchmarks/thresholds_c4000.py results/prep4000/C_4000_1_10kPa.h5
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from pathlib import Path

from beadpack.experiments.triaxial import triaxial_test
from beadpack.experiments.triaxial_curves import fit_power_law
from beadpack.experiments.triaxial_output import plot_thresholds
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.compression import compress_to

LEVELS = [10e3, 31.6228e3, 100e3, 316.228e3, 1e6]


def run(state: Path, out: Path) -> list[dict]:
    rows = []
    p = load_packing(state)
    for P in LEVELS:
        lvl = out / f"{state.stem.replace('_10kPa', '')}_{P:.0f}Pa.h5"
        res = lvl.with_suffix(".json")
        if res.exists():
            rows.append(json.loads(res.read_text()))
            p = load_packing(lvl)
            continue
        t0 = time.perf_counter()
        if P > LEVELS[0]:
            compress_to(p, P)
        save_packing(p, lvl)
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = triaxial_test(p, max_strain=3e-4 if P < 1e5 else 1e-3)
        d = r.to_dict()
        row = {"state": lvl.name, "pressure": d["pressure"], "eps1_elas": d["eps1_elas"],
               "q_elas_over_P": d["q_elas_over_P"], "E_init_over_E": d["E_init_slope"] / d["E_matrix"],
               "mobilized_fraction": d["mobilized_fraction"], "compress_s": round(t1 - t0, 1),
               "test_s": round(time.perf_counter() - t1, 1)}  # fmt: skip
        res.write_text(json.dumps(row))
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("states", nargs="+")
    ap.add_argument("--out", default="results/thresholds4000")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    every = []
    for s in args.states:
        rows = run(Path(s), out)
        every += rows
        e = [r["eps1_elas"] for r in rows]
        ok = all(x is not None and 1e-6 <= x <= 1e-3 for x in e)
        rising = all(a is not None and b is not None and b > a for a, b in zip(e, e[1:], strict=False))
        expo = fit_power_law([r["pressure"] for r in rows], e)[0] if all(x is not None for x in e) else math.nan
        print(f"{Path(s).name}: eps1_elas " + ", ".join(f"{x:.3g}" if x else "None" for x in e)
              + f"; in [1e-6, 1e-3]: {ok}; rising: {rising}; exponent {expo:.3f}")  # fmt: skip
    good = [r for r in every if r["eps1_elas"]]
    if len(good) >= 2:
        expo = fit_power_law([r["pressure"] for r in good], [r["eps1_elas"] for r in good])[0]
        print(f"all samples: exponent {expo:.3f} (paper ≈ 2/3)")
    fits = plot_thresholds({"C": every}, out / "fig13_eps1_elas_C_n4000.png")
    print("Fig. 13:", out / "fig13_eps1_elas_C_n4000.png", fits)


if __name__ == "__main__":
    main()
