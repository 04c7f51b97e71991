"""Figures behind issue 2, acceptance items 2–3: two-sphere objectivity and energy conservation.

    python benchmarks/validate_contact_energy.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from beadpack.engine.cell import CellControl  # noqa: E402
from beadpack.engine.contact_law import ContactLaw  # noqa: E402
from beadpack.engine.dynamics import Simulation  # noqa: E402
from beadpack.protocols.gas import granular_gas  # noqa: E402
from test_contact import rotation_error  # noqa: E402


def energy(mu: float) -> dict:
    p = granular_gas(500, 0.5, seed=3, law=ContactLaw(mu=mu, zeta=0.0), velocity=0.05)
    sim = Simulation(p, CellControl.fixed())
    e0 = sim.energies()["total"]
    es = []
    for _ in range(100):
        sim.run(100)
        es.append(sim.energies()["total"])
    es = np.array(es)
    return {"mu": mu, "steps": p.step, "drift": float((es[-1] - e0) / e0), "max_dev": float(np.abs(es - e0).max() / e0),
            "max_rise": float((es.max() - e0) / e0)}  # fmt: skip


def main() -> None:
    out = {
        "rotation_error_z": rotation_error([0, 0, 1])[0],
        "rotation_error_oblique": rotation_error([0.3, -0.5, 0.8])[0],
    }
    out["energy_frictionless"] = energy(0.0)
    out["energy_frictional"] = energy(0.3)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
