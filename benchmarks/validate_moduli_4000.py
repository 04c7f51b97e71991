"""Issue 4, items 3-5 on real packings: bounds, the paper's moduli ratios, isotropy and the cost.

For every state given (or every ``*_10kPa.h5`` in ``--states``): B/B_e, B_voigt/B_e, B_reuss/B_e (Fig. 4),
whether B_reuss ≤ B ≤ B_voigt, G_voigt/G and G_lrj/G (Fig. 6), ν*, the isotropy defect
|⟨C44⟩ − ⟨(C_aa + C_bb − 2 C_ab)/4⟩| / ⟨C44⟩ of ``moduli``, and the wall time of ``moduli`` (all six
load cases and every estimate) with its solver.  A0 states are also computed as A00 (no tangential
stiffness), and their B and G compared.

    OMP_NUM_THREADS=1 python benchmarks/validate_moduli_4000.py --states results/prep4000
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from beadpack.elastic.moduli import moduli
from beadpack.elastic.options import StiffnessModel
from beadpack.io.hdf5 import load_packing


def one(path: Path, frictionless: bool = False) -> dict:
    p = load_packing(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        m = moduli(p, StiffnessModel(frictionless=frictionless))
        wall = time.perf_counter() - t
    d = m.to_dict()
    return {
        "state": path.name + (" (A00)" if frictionless else ""),
        "series": p.meta.get("series"),
        "n": p.n,
        "P": d["pressure"],
        "z_star": d["z_star"],
        "B": d["B"],
        "G": d["G"],
        "nu": d["nu"],
        "B_over_Be": d["B"] / d["B_e"],
        "Bvoigt_over_Be": d["B_voigt"] / d["B_e"],
        "Breuss_over_Be": d["B_reuss"] / d["B_e"],
        "bounds_hold": bool(d["B_reuss"] <= d["B"] <= d["B_voigt"]),
        "Gvoigt_over_G": d["G_voigt"] / d["G"],
        "Glrj_over_G": d["G_lrj"] / d["G"],
        "lrj_closer": bool(abs(d["G_lrj"] / d["G"] - 1) < abs(d["G_voigt"] / d["G"] - 1)),
        "isotropy_defect": d["isotropy_defect"],
        "seconds": wall,
        "solver": d["solver"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*")
    ap.add_argument("--states", default=None, help="folder of *_10kPa.h5 states")
    args = ap.parse_args()
    paths = [Path(x) for x in args.paths]
    if args.states:
        paths += sorted(Path(args.states).glob("*_10kPa.h5"))
    rows = []
    for f in paths:
        rows.append(one(f))
        if rows[-1]["series"] == "A0":
            rows.append(one(f, frictionless=True))
    keys = ("z_star", "nu", "B_over_Be", "Bvoigt_over_Be", "Breuss_over_Be", "Gvoigt_over_G", "Glrj_over_G",
            "isotropy_defect", "seconds")  # fmt: skip
    print(f"{'state':<26}" + "".join(f"{k:>16}" for k in keys) + f"{'bounds':>8}{'LRJ<V':>7}  solver")
    for r in rows:
        print(f"{r['state']:<26}" + "".join(f"{r[k]:>16.4g}" for k in keys)
              + f"{str(r['bounds_hold']):>8}{str(r['lrj_closer']):>7}  {r['solver']}")  # fmt: skip
    # A00 against A0, state by state (each A0 row is followed by its A00 row)
    pairs = [(r, rows[k + 1]) for k, r in enumerate(rows[:-1]) if r["series"] == "A0" and "(A00)" not in r["state"]]
    for a0, a00 in pairs:
        print(f"A00 against A0 ({a0['state']}): B ratio {a00['B'] / a0['B']:.3f}, G ratio {a00['G'] / a0['G']:.4f}")
    print("\nmean ± s.d. over the states of each series (n_states):")
    groups: dict[str, list] = {}
    for r in rows:
        groups.setdefault(r["series"] + (" (A00)" if "(A00)" in r["state"] else ""), []).append(r)
    for name, rs in groups.items():
        cells = []
        for k in keys:
            v = np.array([r[k] for r in rs], float)
            sd = v.std(ddof=1) if v.size > 1 else 0.0
            cells.append(f"{k} {v.mean():.4g}±{sd:.2g}")
        ok = all(r["bounds_hold"] for r in rs), all(r["lrj_closer"] for r in rs)
        print(f"  {name} ({len(rs)}): " + ", ".join(cells) + f"; bounds hold {ok[0]}, LRJ closer {ok[1]}")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
