"""Finish a saved jammed frictionless gas by the enthalpy minimiser, then switch friction on (issue #17, item 5).

This is the step of series A that follows the gas with ``gas_finish = "minimise"``
(:func:`beadpack.protocols.gas.jam`). A saved gas, such as a campaign's checkpoint
(``partial/A/s01/L00_prep.h5``), is relaxed by L-BFGS to an enthalpy minimum under P. Friction is then set to
μ = 0.3 with every tangential force zero, which is the state A's "friction on" stage starts from. The recipe's
MD checks are left out: this makes a large, real packing for the moduli benchmark in minutes, not a campaign
state. The output records the minimiser's report, the seconds and the peak RSS.

    python benchmarks/finish_gas.py RESULTS/partial/A/s01/L00_prep.h5 --pressure 1MPa -o A_100000.h5
    /usr/bin/time -v beadpack moduli A_100000.h5 --json
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

import numba
import numpy as np

from beadpack.core.units import parse_pressure
from beadpack.engine.cell import CellControl
from beadpack.engine.equilibrium import equilibrium_report
from beadpack.engine.minimize import minimize_enthalpy
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.compression import set_friction
from beadpack.structure.microstructure import analyse


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("gas", help="a saved frictionless packing near jamming")
    ap.add_argument("--pressure", required=True)
    ap.add_argument("--mu", type=float, default=0.3, help="friction switched on after the minimum (T = 0)")
    ap.add_argument("--max-iter", type=int, default=50_000)
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args()
    out = Path(args.output)
    if out.exists():
        raise SystemExit(f"error: --output {out} exists; remove it first")
    P = parse_pressure(args.pressure)
    p = load_packing(args.gas)
    if p.law.mu != 0.0:
        raise SystemExit(f"error: gas {args.gas} has mu = {p.law.mu}, not a frictionless gas")
    t = time.perf_counter()
    rep = minimize_enthalpy(p, P, max_iter=args.max_iter)
    seconds = time.perf_counter() - t
    set_friction(p, args.mu)
    p.tangential[:] = 0.0
    st = analyse(p)
    criteria = equilibrium_report(p, CellControl.isotropic(P)).ratios  # each criterion / its tolerance
    info = {"n": p.n, "pressure": P, "seconds": seconds, "threads": numba.get_num_threads(), "minimiser": rep.to_dict(),
            "mu": args.mu, "phi": st["phi"], "z_star": st["z_star"], "x0": st["x0"], "criteria_over_tol": criteria,
            "mean_pressure": float(np.trace(p.stress()) / 3.0), "source": str(args.gas),
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}  # fmt: skip
    flat = {k: v for k, v in info.items() if not isinstance(v, dict)}
    save_packing(p, out, extra={"benchmark": "finish_gas", **flat})
    print(json.dumps(info))


if __name__ == "__main__":
    main()
