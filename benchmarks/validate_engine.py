"""Stress control and mixed control of the engine (issue 2, acceptance item 4).

1. A 1000-bead frictional (μ = 0.3) packing is assembled by direct compression
   of a gas and held at Σ = 10 kPa until the equilibrium criteria hold; prints
   max |σ_αα − Σ|/Σ and the force and torque figures.
2. From that state, ε̇₁ is imposed (I = 1e-4) with σ₂ = σ₃ = P under stress
   control; prints the largest lateral stress error while ε₁ grows to 1e-4.

    python benchmarks/validate_engine.py [--n 1000] [--pressure 1e4]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from beadpack.core.material import strain_rate_for_inertia
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.gas import granular_gas, jam

CACHE = Path(__file__).resolve().parent / ".cache"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--pressure", type=float, default=1e4)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    CACHE.mkdir(exist_ok=True)
    path = CACHE / f"frictional_{args.n}_{args.pressure:g}_{args.seed}.h5"
    out = {"n": args.n, "pressure": args.pressure}
    if path.exists():
        p = load_packing(path)
    else:
        t0 = time.perf_counter()
        p = granular_gas(args.n, 0.45, seed=args.seed, law=ContactLaw(mu=0.3))
        rep = jam(p, args.pressure)
        out.update(prepare_steps=rep.steps, prepare_seconds=time.perf_counter() - t0, converged=rep.converged)
        save_packing(p, path)
    ctl = CellControl.isotropic(args.pressure)
    eq = Simulation(p.copy(), ctl).equilibrium()
    s = np.diag(p.stress())
    out["stress_error_max"] = float(np.max(np.abs(s - args.pressure)) / args.pressure)
    out["equilibrium"] = eq.to_dict()
    print(f"isotropic: {eq}")
    print(f"  max |σ_aa - Σ|/Σ = {out['stress_error_max']:.2e}, Φ = {p.phi:.4f}")

    # mixed control: ε̇1 imposed, σ2 = σ3 = P.  Started abruptly, the lateral cells lag for a moment;
    # ramped over a few inertial times τ_i = sqrt(m/(aP)), as a triaxial test starts, they do not.
    out["mixed"] = []
    tau_i = math.sqrt(float(p.mass.mean()) / (p.diameter * args.pressure))
    for inertia, ramp in ((1e-4, 0.0), (1e-4, 2.0), (1e-4, 5.0), (1e-5, 0.0)):
        q = p.copy()
        rate = strain_rate_for_inertia(inertia, float(q.mass.mean()), q.diameter, args.pressure)
        ctl = CellControl.triaxial(0.0, args.pressure, inertia=inertia)
        sim = Simulation(q, ctl, cundall=0.0, refresh_every=50)
        L0 = q.L.copy()
        worst = 0.0
        eps1 = 0.0
        t = 0.0
        t0 = time.perf_counter()
        while eps1 < 1e-4:
            ctl.strain_rate[0] = rate * (1.0 if ramp == 0 else min(t / (ramp * tau_i), 1.0))
            sim.run(100)
            t += 100 * q.dt
            eps1 = float(1.0 - q.L[0] / L0[0])
            sd = np.diag(q.stress())
            worst = max(worst, float(np.max(np.abs(sd[1:] - args.pressure)) / args.pressure))
        rec = {
            "inertia": inertia, "ramp_tau_i": ramp, "eps1": eps1, "lateral_error_max": worst,
            "q_over_p": float((sd[0] - sd[1]) / args.pressure), "steps": q.step - p.step,
            "seconds": time.perf_counter() - t0,
        }  # fmt: skip
        out["mixed"].append(rec)
        start = "abrupt start" if ramp == 0 else f"rate ramped over {ramp:g} τ_i"
        print(f"mixed control at I = {inertia:g} ({start}): eps1 = {eps1:.2e}, max lateral |σ - P|/P = "
              f"{worst:.2e}, q/P = {rec['q_over_p']:.3e}")  # fmt: skip
    print(json.dumps(out, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))


if __name__ == "__main__":
    main()
