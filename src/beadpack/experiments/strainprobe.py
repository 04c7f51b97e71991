"""Stress response to a small strain step, measured with the DEM engine.

The check of issue 4 (acceptance 2) and of §VII: the stiffness-matrix moduli
must predict the stress change that the MD engine produces when a small strain
is applied quasistatically with the contact network fixed.  The strain is
applied through the cell (so that the tangential springs integrate it like any
other motion), then the grains relax at fixed cell until the force and torque
criteria hold, with only the initial contacts active and no sliding (μ = ∞):
that is exactly the problem the stiffness matrix linearises.  Steps of ``+Δε``
and ``−Δε`` are averaged, which removes the second-order (Hertz) curvature.

Both functions are measurements: they work on a copy and leave the packing unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from beadpack.core.errors import NotEquilibrated, ParameterError
from beadpack.core.validate import check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.state import Packing

#: Voigt order of the strain components (engineering shears)
VOIGT = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))


def _voigt_stress(s: np.ndarray) -> np.ndarray:
    return np.array([s[a, b] for a, b in VOIGT])


def strain_step_response(
    p: Packing,
    strain: np.ndarray,
    *,
    ramp_steps: int = 200,
    max_steps: int = 400_000,
    force_tol: float = 1e-6,
    cundall: float = 0.7,
) -> np.ndarray:
    """Stress change (Voigt, Pa) after a diagonal strain step ``strain`` (3,), contacts fixed, μ = ∞."""
    strain = np.asarray(strain, dtype=float)
    if strain.shape != (3,) or not np.all(np.abs(strain) < 1.0):
        raise ParameterError(f"strain = {strain.tolist()} must be 3 finite numbers in (-1, 1)")
    ramp_steps = check_int("ramp_steps", ramp_steps, 1)
    max_steps = check_int("max_steps", max_steps, 1)
    check_range("force_tol", force_tol, 0.0, math.inf, low_open=True)
    check_range("cundall", cundall, 0.0, 1.0, high_open=True)
    q = p.copy()
    q.law = ContactLaw(mu=math.inf, zeta=q.law.zeta)
    q.vel[:] = 0.0
    q.omega[:] = 0.0
    q.L_dot[:] = 0.0
    c = q.contacts()
    s0 = q.stress(kinetic=False)
    # The force tolerance decides the accuracy of the stress.  The kinetic one is 100 times below
    # the engine's default but not lower: a 2-contact grain can keep a free, undamped swing (the
    # floppy mode that the stiffness matrix removes), which carries no force.
    crit = EquilibriumCriteria(force_tol=force_tol, torque_tol=force_tol, stress_tol=1.0, kinetic_tol=1e-10)
    ctl = CellControl(("strain_rate",) * 3, np.zeros(3), np.zeros(3), 1.0)
    dt = q.dt
    sim = Simulation(q, ctl, cundall=cundall, criteria=crit, only_contacts=(c.i, c.j), dt=dt)
    # ε = -ΔL/L reached exactly after ramp_steps steps of L <- L (1 - rate dt)
    rate = (1.0 - (1.0 - strain) ** (1.0 / ramp_steps)) / dt
    ctl.strain_rate[:] = rate
    sim.run(ramp_steps)
    ctl.strain_rate[:] = 0.0
    q.L_dot[:] = 0.0
    rep = sim.relax(max_steps, equilibrium_every=200)
    if not rep.converged:
        raise NotEquilibrated(
            f"strain step {strain.tolist()}: no equilibrium after {rep.steps} steps ({rep.equilibrium})"
        )
    return _voigt_stress(q.stress(kinetic=False) - s0)


def probe_stiffness(
    p: Packing,
    amplitude: float | None = None,
    *,
    directions: tuple[int, ...] = (0, 1, 2),
    **kw,
) -> dict:
    """Columns of C measured by ±strain steps along the given axes (central differences).

    ``amplitude`` defaults to 1 % of the mean overlap over the diameter (the
    Hertz law is non-linear on the scale of h).  Returns the measured columns
    ``C_meas[:, d]`` (Voigt, Pa) for each probed axis d.
    """
    c = p.contacts()
    if amplitude is None:
        amplitude = 0.01 * float(np.mean(c.overlap)) / p.diameter
    check_range("amplitude", amplitude, 0.0, 0.01, low_open=True)
    for k, d in enumerate(directions):
        check_int(f"directions[{k}]", d, 0, 2)
    cols = {}
    for d in directions:
        e = np.zeros(3)
        e[d] = amplitude
        plus = strain_step_response(p, e, **kw)
        minus = strain_step_response(p, -e, **kw)
        cols[d] = (plus - minus) / (2.0 * amplitude)
    return {"amplitude": amplitude, "columns": cols}
