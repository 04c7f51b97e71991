"""Is C's late ε_v threshold (issue #14, item 4; Fig. 12) made by its recipe? One recipe setting at a time.

C is an equilibrated A packing dilated, agitated and recompressed with μ = 0.3 (:class:`CRecipe`, a
[choice]: paper I's recipe is recalled, not known). For each variant, the same seeds are prepared at 10 kPa
and tested in small-strain triaxial compression to ε₁ = 1e-4 (as ``threshold_causes.py``). It prints the
state (Φ, z*, x₀) and the two 5 % thresholds, ε₁^elas (q against E* ε₁) and ε_v^elas (ε_v against
(1 − 2ν*) ε₁), with their ratio: the paper has ε_v first (ratio below 1), the campaign's C has it later.

    NUMBA_NUM_THREADS=1 python benchmarks/c_recipe_variants.py --n 1000 --seeds 1 2 [--variants default ...]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from beadpack.experiments.triaxial import triaxial_test
from beadpack.protocols.series import PrepareOptions, prepare
from beadpack.protocols.vibration import CRecipe
from beadpack.structure.microstructure import analyse

MAX_STRAIN = 1e-4
PRESSURE = 1e4
#: name -> the one recipe field changed from CRecipe()'s
VARIANTS = {
    "default": {},
    "recompression I 1e-4": {"inertia": 1e-4},
    "dilation 0.002": {"dilation": 0.002},
    "agitation 10 tau": {"duration": 10.0},
    "agitation mu 0": {"mu_agitation": 0.0},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args()
    rows = []
    print(f"C, n = {args.n}, {PRESSURE:g} Pa, triaxial to eps1 = {MAX_STRAIN:g}")
    print(f"  {'variant':<22} {'seed':>4} {'phi':>6} {'z*':>5} {'x0':>6} {'eps1_elas':>10} {'epsv_elas':>10} "
          f"{'ratio':>6} {'q/P':>7} {'s':>5}")  # fmt: skip
    for name in args.variants:
        for seed in args.seeds:
            t0 = time.perf_counter()
            opts = PrepareOptions(c_recipe=CRecipe(**VARIANTS[name]))
            p = prepare("C", args.n, PRESSURE, seed=seed, options=opts)
            st = analyse(p)
            rec = triaxial_test(p.copy(), max_strain=MAX_STRAIN)
            wall = time.perf_counter() - t0
            ratio = rec.epsv_elas / rec.eps1_elas
            state = f"{st['phi']:>6.4f} {st['z_star']:>5.2f} {st['x0']:>6.3f}"
            print(f"  {name:<22} {seed:>4d} {state} {rec.eps1_elas:>10.3e} {rec.epsv_elas:>10.3e} {ratio:>6.2f} "
                  f"{rec.q_elas_over_P:>7.4f} {wall:>5.0f}", flush=True)  # fmt: skip
            rows.append({"variant": name, "seed": seed, "n": args.n, "phi": st["phi"], "z_star": st["z_star"],
                         "x0": st["x0"], "eps1_elas": rec.eps1_elas, "epsv_elas": rec.epsv_elas, "ratio": ratio,
                         "q_elas_over_P": rec.q_elas_over_P, "seconds": wall})  # fmt: skip
    for name in args.variants:
        r = [x["ratio"] for x in rows if x["variant"] == name]
        print(f"  {name:<22} ratio eps_v/eps1: mean {np.mean(r):.2f} over {len(r)} seeds")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
