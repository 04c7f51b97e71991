"""How the density of series D responds to the gas-compression knobs (issue 3, item 1).

D is a granular gas compressed directly with μ = 0.3 (§III).  Each row changes one knob
from the default recipe (gas inertia number 1e-2, initial Φ0 0.45, gas r.m.s. velocity
0.1 √(a P0/ρ), normal damping ζ = 0.98 during assembly) and prints Φ, z, z*, x0 and x2
after the full recipe (equilibration with Cundall damping, then release_sliding).

    NUMBA_NUM_THREADS=1 python benchmarks/d_density_sensitivity.py [--n 1000] [--pressure 1e3] [--seed 1]
        [--variant JSON]
"""

from __future__ import annotations

import argparse
import json
import time

from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.protocols.gas import gas_velocity, granular_gas
from beadpack.protocols.sliding import release_sliding
from beadpack.protocols.stages import FAST_CUNDALL, GAS_INERTIA, QUASISTATIC_INERTIA, equilibrate
from beadpack.structure.microstructure import analyse

VARIANTS = [
    {},
    {"inertia": 1e-3},
    {"inertia": 1e-1},
    {"velocity": 3.0},
    {"phi0": 0.30},
    {"zeta": 0.05},
    {"velocity": 0.0},
    {"phi0": 0.55},
    # an agitated, nearly elastic gas compressed slowly: only the three together densify
    {"velocity": 3.0, "zeta": 0.05},
    {"velocity": 3.0, "inertia": 1e-3},
    {"zeta": 0.05, "inertia": 1e-3},
    {"velocity": 3.0, "zeta": 0.05, "inertia": 1e-3},
]


def run(n: int, pressure: float, seed: int, inertia=GAS_INERTIA, velocity=0.1, phi0=0.45, zeta=0.98) -> dict:
    t0 = time.perf_counter()
    v = gas_velocity(velocity)  # in units of √(P_v/ρ), P_v = 1 Pa
    p = granular_gas(n, phi0, seed=seed, law=ContactLaw(mu=0.3, zeta=zeta), velocity=v)
    loose = EquilibriumCriteria().scaled(100.0)
    equilibrate(p, CellControl.isotropic(pressure, inertia=inertia), name="gas", cundall=0.0,
                   max_steps=3_000_000, criteria=loose)  # fmt: skip
    p.law = ContactLaw(mu=0.3)
    equilibrate(p, CellControl.isotropic(pressure, inertia=QUASISTATIC_INERTIA), name="equilibrate",
                   cundall=FAST_CUNDALL, max_steps=3_000_000)  # fmt: skip
    release_sliding(p, pressure, seed=seed)
    r = analyse(p, series="D")
    keys = ("phi", "z", "z_star", "x0", "x2")
    return {"seconds": round(time.perf_counter() - t0, 1), **{k: round(r[k], 4) for k in keys}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--pressure", type=float, default=1e3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument(
        "--variant",
        type=json.loads,
        default=None,
        help='run only this change, as JSON, e.g. \'{"velocity": 3.0, "zeta": 0.05, "inertia": 1e-3}\'',
    )
    args = ap.parse_args()
    for kw in VARIANTS if args.variant is None else [args.variant]:
        row = {"change": kw or "default", **run(args.n, args.pressure, args.seed, **kw)}
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
