"""Is C's late ε_v threshold (issue #14, item 4; Fig. 12) made by its recipe? One recipe setting at a time.

C is an equilibrated A packing dilated, agitated and recompressed with μ = 0.3 (:class:`CRecipe`, a
[choice]: paper I's recipe is recalled, not known). For each variant, the same seeds are prepared at 10 kPa
and tested in small-strain triaxial compression to ε₁ = 1e-4 (as ``threshold_causes.py``). It prints the
state (Φ, z*, x₀) and the two 5 % thresholds, ε₁^elas (q against E* ε₁) and ε_v^elas (ε_v against
(1 − 2ν*) ε₁), with their ratio: the paper has ε_v first (ratio below 1), the campaign's C has it later.

Beyond the recipe's own fields, it tests what C inherits from A (its gas jammed by the minimiser or 10x
more slowly), viscous-only final settling, and a vibration of three taps instead of one. Each row gives
the prepared state's friction mobilization, ⟨|T|/(μN)⟩ and the fraction of contacts above 0.9 μN; the
variant "tangential forces reset" keeps the default C's network but zeroes its tangential forces and
equilibrates it again, which tests whether the mobilization sets the order of the two thresholds.

    NUMBA_NUM_THREADS=1 python benchmarks/c_recipe_variants.py --n 1000 --seeds 1 2 [--variants default ...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from beadpack.engine.cell import CellControl
from beadpack.engine.network import ContactNetwork, mobilized_fraction
from beadpack.engine.state import Packing
from beadpack.experiments.triaxial import triaxial_test
from beadpack.io.hdf5 import save_packing
from beadpack.protocols.series import PrepareOptions, prepare
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.stages import GAS_INERTIA, equilibrate
from beadpack.protocols.vibration import CRecipe, vibrate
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
#: name -> the one PrepareOptions field changed: what C inherits (A's gas and its settling), and the
#: damping of every final equilibration (0: viscous only, the paper's dynamics throughout)
OPTION_VARIANTS = {
    "A gas by minimiser": {"gas_finish": "minimise"},
    "A gas 10x slower": {"gas_inertia": GAS_INERTIA / 10},
    "settle viscous only": {"cundall": 0.0},
}
#: name -> number of dilate-agitate-recompress cycles (a vibration of repeated taps, not one)
TAP_VARIANTS = {"3 taps": 3}
#: the default C with its tangential forces set to zero, then equilibrated again under P with μ = 0.3: does
#: C's mobilized friction come back (the network needs it), or can the same network carry P with less?
RESET_VARIANTS = {"tangential forces reset"}
ALL_VARIANTS = [*VARIANTS, *OPTION_VARIANTS, *TAP_VARIANTS, *RESET_VARIANTS]


def prepare_variant(name: str, n: int, seed: int) -> Packing:
    """C at PRESSURE for one variant: a recipe field, a preparation option, repeated taps, or reset forces."""
    opts = PrepareOptions(c_recipe=CRecipe(**VARIANTS.get(name, {})), **OPTION_VARIANTS.get(name, {}))
    p = prepare("C", n, PRESSURE, seed=seed, options=opts)
    taps = TAP_VARIANTS.get(name, 1)
    for tap in range(1, taps):
        vibrate(p, PRESSURE, opts.c_recipe, seed=1000 * tap + seed, cundall=opts.cundall, inertia=opts.inertia)
    if name in RESET_VARIANTS:
        p.tangential[:] = 0.0
        equilibrate(p, CellControl.isotropic(PRESSURE, inertia=opts.inertia), name="tangential reset",
                    cundall=opts.cundall, max_steps=opts.max_steps)  # fmt: skip
    if taps > 1 or name in RESET_VARIANTS:  # as prepare() ends every C: contacts at the Coulomb limit released
        release_sliding(p, PRESSURE, seed=seed, inertia=opts.inertia)
    return p


def mobilization_stats(st: dict, net: ContactNetwork, mu: float) -> dict:
    """⟨|T|/(μN)⟩ and the fractions of force-carrying contacts above 0.9 and 0.99 of the Coulomb limit, from the
    state's analysis ``st`` and its contact network ``net`` (built once, shared with the analysis)."""
    return {"mean_mobilization": st["mean_mobilization"], "above_0.9": mobilized_fraction(net.backbone, mu, 0.9),
            "above_0.99": st["mobilized_fraction"]}  # fmt: skip


def summary(rows: list[dict]) -> None:
    """The mean threshold ratio per variant, and how the thresholds follow the friction mobilization."""
    for name in dict.fromkeys(r["variant"] for r in rows):
        r = [x["ratio"] for x in rows if x["variant"] == name]
        print(f"  {name:<22} ratio eps_v/eps1: mean {np.mean(r):.2f} over {len(r)} seeds")
    frac = [r["above_0.9"] for r in rows]
    for key in ("eps1_elas", "q_elas_over_P", "ratio"):
        rho, pval = spearmanr(frac, [r[key] for r in rows], nan_policy="omit")
        print(f"  Spearman rank correlation of {key} with the fraction above 0.9 mu N: {rho:+.2f} "
              f"(p = {pval:.1e}, {len(rows)} states)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=ALL_VARIANTS)
    ap.add_argument("--save", help="folder to save each prepared state in (VARIANT_sSEED.h5)")
    ap.add_argument("--rows", help="summarise the JSON rows (last line) of an earlier run's output instead")
    args = ap.parse_args()
    if args.rows:
        summary(json.loads(Path(args.rows).read_text(encoding="utf-8").strip().splitlines()[-1]))
        return
    rows = []
    print(f"C, n = {args.n}, {PRESSURE:g} Pa, triaxial to eps1 = {MAX_STRAIN:g}")
    print(f"  {'variant':<22} {'seed':>4} {'phi':>6} {'z*':>5} {'x0':>6} {'eps1_elas':>10} {'epsv_elas':>10} "
          f"{'ratio':>6} {'q/P':>7} {'<mob>':>6} {'>0.9':>6} {'s':>5}")  # fmt: skip
    for name in args.variants:
        for seed in args.seeds:
            t0 = time.perf_counter()
            p = prepare_variant(name, args.n, seed)
            net = ContactNetwork.of(p)
            st = analyse(p, network=net)
            mob = mobilization_stats(st, net, p.law.mu)
            if args.save:
                Path(args.save).mkdir(parents=True, exist_ok=True)
                save_packing(p, Path(args.save) / f"{name.replace(' ', '_')}_s{seed}.h5")
            rec = triaxial_test(p.copy(), max_strain=MAX_STRAIN)
            wall = time.perf_counter() - t0
            ratio = rec.epsv_elas / rec.eps1_elas
            state = f"{st['phi']:>6.4f} {st['z_star']:>5.2f} {st['x0']:>6.3f}"
            print(f"  {name:<22} {seed:>4d} {state} {rec.eps1_elas:>10.3e} {rec.epsv_elas:>10.3e} {ratio:>6.2f} "
                  f"{rec.q_elas_over_P:>7.4f} {mob['mean_mobilization']:>6.3f} {mob['above_0.9']:>6.3f} "
                  f"{wall:>5.0f}", flush=True)  # fmt: skip
            rows.append({"variant": name, "seed": seed, "n": args.n, "phi": st["phi"], "z_star": st["z_star"],
                         "x0": st["x0"], "eps1_elas": rec.eps1_elas, "epsv_elas": rec.epsv_elas, "ratio": ratio,
                         "q_elas_over_P": rec.q_elas_over_P, **mob, "seconds": wall})  # fmt: skip
    summary(rows)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
