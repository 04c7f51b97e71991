"""Why C's ε_v leaves the linear range after q, where the paper finds it first (issue #14, §VII, Fig. 12).

For each state given, it runs the small-strain triaxial test (to ε₁ = 1e-4) with the default settings and
with one setting changed at a time: the inertia-number cap (1e-4 → 2.5e-5), the loading rate (``growth_time``
1 → 4, i.e. four times slower), the strain resolution (10 → 20 recorded points per decade) and the first
recorded strain (1e-7 → 1e-8). For each run it prints the two 5 % thresholds, ε₁^elas (q against E* ε₁) and
ε_v^elas (ε_v against (1 − 2ν*) ε₁), and their ratio. On the default run it also recomputes the thresholds
with other references: the slopes through the origin of the first six recorded points instead of E* and ν*
(simpler than the test's own step-7 fit), and, for ε_v, the elastic volumetric strain of the current stress,
(1 − 2ν*) q/E*. The variant "no sliding (mu inf)" loads the same state with μ = ∞: what nonlinearity is
left then is the contact network's own, not Coulomb sliding. The "lateral cell inertia" variants make the
stress-controlled lateral axes 100 and 1000 times heavier (`cell_inertia` 1 → 1e-2, 1e-3), so that they lag.

    NUMBA_NUM_THREADS=1 python benchmarks/threshold_causes.py STATE.h5 [STATE.h5 ...]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from beadpack.engine.network import ContactNetwork, mobilization, mobilized_fraction
from beadpack.experiments.triaxial import triaxial_test
from beadpack.experiments.triaxial_curves import elastic_threshold
from beadpack.io.hdf5 import load_packing
from beadpack.protocols.compression import set_friction

MAX_STRAIN = 1e-4
#: name -> the one setting changed from the default
VARIANTS = {
    "default": {},
    "inertia cap 2.5e-5": {"inertia": 2.5e-5},
    "4x slower loading": {"growth_time": 4.0},
    "20 points per decade": {"n_points": 61},
    "first strain 1e-8": {"first_strain": 1e-8},
    "no sliding (mu inf)": {},
    "lateral cell inertia 1e-2": {"cell_inertia": 1e-2},
    "lateral cell inertia 1e-3": {"cell_inertia": 1e-3},
}
#: variants that change the state's contact law, not the test: with μ = ∞ no contact can slide, so what
#: is left of the nonlinearity is the network's own (contacts opening and closing, rearrangement)
FRICTION = {"no sliding (mu inf)": math.inf}


def _own_slope(x: np.ndarray, y: np.ndarray, k: int = 6) -> float:
    """Least-squares slope through the origin of the first ``k`` points."""
    return float(y[:k] @ x[:k] / (x[:k] @ x[:k]))


def definitions(rec) -> dict:
    """ε_v^elas by four definitions, from the loading table of one run."""
    t = rec.table
    e1, q, ev = t["eps1"].to_numpy(), t["q"].to_numpy(), t["eps_v"].to_numpy()
    E, nu = rec.E_matrix, rec.nu_matrix
    out = {
        "eps1_elas (E*)": elastic_threshold(e1, q, E * e1)[0],
        "eps1_elas (own slope)": elastic_threshold(e1, q, _own_slope(e1, q) * e1)[0],
        "epsv_elas (nu*)": elastic_threshold(e1, ev, (1 - 2 * nu) * e1)[0],
        "epsv_elas (own slope)": elastic_threshold(e1, ev, _own_slope(e1, ev) * e1)[0],
        "epsv_elas (stress: (1-2nu*) q/E*)": elastic_threshold(e1, ev, (1 - 2 * nu) * q / E)[0],
    }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("states", nargs="+")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = ap.parse_args()
    rows = []
    for path in args.states:
        p0 = load_packing(path)
        P = float(np.trace(p0.stress()) / 3.0)
        back = ContactNetwork.of(p0).backbone
        mob, above = mobilization(back, p0.law.mu), mobilized_fraction(back, p0.law.mu, 0.9)
        print(f"\n{path}: n = {p0.n}, P = {P:.4g} Pa, friction mobilization <|T|/(mu N)> = {mob.mean():.3f}, "
              f"{above:.2%} of the contacts above 0.9 mu N")  # fmt: skip
        head = f"  {'variant':<22} {'eps1_elas':>10} {'epsv_elas':>10} {'ratio':>6}"
        print(f"{head} {'E_init/E*':>9} {'nu_init':>7} {'steps':>7} {'s':>5}")
        for name in args.variants:
            t0 = time.perf_counter()
            p = p0.copy()
            if name in FRICTION:
                set_friction(p, FRICTION[name])
            rec = triaxial_test(p, max_strain=MAX_STRAIN, **VARIANTS[name])
            wall = time.perf_counter() - t0
            ratio = rec.epsv_elas / rec.eps1_elas
            e_init = rec.E_init_slope / rec.E_matrix
            print(f"  {name:<22} {rec.eps1_elas:>10.3e} {rec.epsv_elas:>10.3e} {ratio:>6.2f} "
                  f"{e_init:>9.4f} {rec.nu_init_slope:>7.3f} {rec.steps:>7d} {wall:>5.0f}", flush=True)  # fmt: skip
            row = {"state": path, "P": P, "variant": name, "eps1_elas": rec.eps1_elas, "epsv_elas": rec.epsv_elas,
                   "mobilized_fraction": rec.mobilized_fraction, "steps": rec.steps, "seconds": wall}  # fmt: skip
            if name == "default":
                row["definitions"] = definitions(rec)
                for k, v in row["definitions"].items():
                    print(f"      {k:<36} {v:.3e}")
                print(f"      contacts with |T| > 0.99 mu N: {rec.mobilized_fraction:.4%}")
            rows.append(row)
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
