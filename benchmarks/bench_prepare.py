"""Preparation cost and state of each series (issue 3, acceptance items 1 and 4).

Prepares ``--samples`` samples of each requested series at ``--n`` grains by the
paper's protocols (beadpack.protocols.prepare), reports wall time, time steps
and the state variables (mean ± s.d. over samples) beside the paper's targets,
and saves every state under ``--out``, with B and G of the stiffness matrix.  ``--gas-finish both`` prepares
each seed with the frictionless gas finished by MD (the default recipe) and by the minimiser
(``PrepareOptions.gas_finish``), for the validation of issue #17.  ``--compare`` also prepares the same
seeds with the paper-faithful dynamics (viscous damping only) and prints both
statistics side by side.  ``--dt-fraction F`` is an experiment, not an option of the recipes: it replaces
the default time-step fraction of every Simulation (``engine/dynamics.DEFAULT_DT_FRACTION``, 0.04) for the run.

    python benchmarks/bench_prepare.py --series A D --n 4000 --samples 3
    python benchmarks/bench_prepare.py --series A --n 4000 --samples 3 --dt-fraction 0.08
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from beadpack.elastic.moduli import moduli
from beadpack.io.hdf5 import save_packing
from beadpack.protocols.series import prepare
from beadpack.structure.microstructure import analyse

TARGETS = {
    "A": "Φ 0.634–0.640, z* 5.9–6.15, x0 ≤ 3 %",
    "A0": "close to A",
    "B": "Φ ≥ 0.005 below A, z* 5.6–6.0",
    "C": "Φ within 0.006 of A, z 3.9–4.3, x0 ≥ 10 % and > D's",
    "D": "(1 kPa) Φ 0.585–0.600, z* 4.3–4.7, x0 ≥ 8 %",
    "Z": "(1 kPa) x0 ≥ 0.15, x2 ≥ 0.05, H/[6n(1−x0)] ≤ 0.06",
}
KEYS = ("phi", "z", "z_star", "x0", "x2", "H_per_dof", "Q6")


#: the rounds of a frictionless finish (protocols.stages._minimise_and_check): a round that stops short is retried,
#: after a creep of the gas when all rounds failed (its report says whether the criteria held when it stopped)
RETRIED = ("enthalpy minimisation", "equilibrate mu=0", "creep gas")


def _converged(stages: list[dict]) -> bool:
    """Every stage met its criteria, but for the retried rounds of a frictionless finish, of which the last counts."""
    last_round = max((k for k, s in enumerate(stages) if s["name"] in RETRIED), default=-1)
    return all(s["converged"] for k, s in enumerate(stages)
               if "agitation" not in s["name"] and (s["name"] not in RETRIED or k == last_round))  # fmt: skip


def run_one(series, n, seed, pressure, cundall, out, gas_finish="md"):
    t0 = time.perf_counter()
    p = prepare(series, n, pressure, seed=seed, cundall=cundall, gas_finish=gas_finish)
    wall = time.perf_counter() - t0
    rec = analyse(p, series=series)
    steps = sum(s["steps"] for s in p.meta["stages"])
    imax = max(s["inertia_max"] for s in p.meta["stages"])
    conv = _converged(p.meta["stages"])
    tag = ("faithful" if cundall == 0 else "fast") + ("" if gas_finish == "md" else f"-{gas_finish}")
    if out:
        save_packing(p, Path(out) / f"{series}_{n}_{seed}_{tag}.h5")
    from beadpack.engine.dynamics import Simulation

    row = {"series": series, "seed": seed, "mode": tag, "seconds": wall, "steps": steps,
           "dt_fraction": Simulation.__init__.__kwdefaults__["dt_fraction"],
           "inertia_max": imax,
           "converged": conv, **{k: rec[k] for k in KEYS}, "pressure": rec["pressure"]}  # fmt: skip
    m = moduli(p)
    row["B"], row["G"] = m.B, m.G
    print(json.dumps(row), flush=True)
    return row


def summarise(rows):
    out = {}
    for k in KEYS + ("B", "G", "seconds", "steps"):
        v = np.array([r[k] for r in rows if r[k] is not None], dtype=float)
        out[k] = (float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--series", nargs="+", default=["A", "A0", "B", "C", "D", "Z"])
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--samples", type=int, default=3)
    ap.add_argument("--seed0", type=int, default=1)
    ap.add_argument("--pressure", type=float, default=None, help="override the series' preparation pressure")
    ap.add_argument("--compare", action="store_true", help="also run the paper-faithful path")
    ap.add_argument("--out", default="results/prepare")
    ap.add_argument("--gas-finish", choices=["md", "minimise", "both"], default="md",
                    help="how a frictionless gas ends (PrepareOptions.gas_finish); both: each seed both ways")
    ap.add_argument("--dt-fraction", type=float, default=None,
                    help="an experiment: the default dt_fraction of every Simulation (0.04), in (0, 0.5]")
    args = ap.parse_args()
    if args.dt_fraction is not None:
        if not 0.0 < args.dt_fraction <= 0.5:
            raise SystemExit(f"--dt-fraction = {args.dt_fraction}: must be in (0, 0.5]")
        from beadpack.engine.dynamics import Simulation

        Simulation.__init__.__kwdefaults__["dt_fraction"] = args.dt_fraction
    Path(args.out).mkdir(parents=True, exist_ok=True)
    from beadpack.protocols.stages import FAST_CUNDALL

    table = {}
    for s in args.series:
        finishes = ["md", "minimise"] if args.gas_finish == "both" else [args.gas_finish]
        if s not in ("A", "A0", "C"):  # gas_finish applies to the frictionless gases only
            finishes = ["md"]
        for mode, cund in [("fast", FAST_CUNDALL)] + ([("faithful", 0.0)] if args.compare else []):
            for fin in finishes:
                rows = [run_one(s, args.n, args.seed0 + k, args.pressure, cund, args.out, fin)
                        for k in range(args.samples)]  # fmt: skip
                table[(s, mode if fin == "md" else f"{mode}-{fin}")] = summarise(rows)
    print()
    print(f"n = {args.n}, {args.samples} samples per series (mean ± s.d.)")
    for (s, mode), st in table.items():
        cells = ", ".join(f"{k} {m:.4g}±{sd:.2g}" for k, (m, sd) in st.items())
        print(f"{s:>3} [{mode}] {cells}   target: {TARGETS[s]}")


if __name__ == "__main__":
    main()
