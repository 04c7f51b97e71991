"""The final settling of frictional states: no contact is left exactly at the Coulomb limit (§II C, App. A).

:func:`release_sliding` agitates gently and relaxes with viscous damping only; :func:`unload_sliding`, its
last resort, unloads the few contacts still at ‖T‖ = μN elastically.  Both change the packing in place
and return a :class:`~beadpack.protocols.stages.StageReport` (docs/protocols.md).
"""

from __future__ import annotations

import math
import time

import numpy as np

from beadpack.core.validate import check_int, check_range
from beadpack.engine.cell import CellControl
from beadpack.engine.equilibrium import equilibrium_report
from beadpack.engine.hertz import hertz_force
from beadpack.engine.network import SLIDING_RTOL, rattlers, sliding_count
from beadpack.engine.state import Packing
from beadpack.protocols.stages import FAST_CUNDALL, QUASISTATIC_INERTIA, StageReport, _log_stage, equilibrate


def release_sliding(p: Packing, pressure: float, *, amplitude: float = 1e-3, seed: int = 0,
                    max_steps: int = 100_000, rounds: int = 6,
                    inertia: float = QUASISTATIC_INERTIA) -> StageReport:  # fmt: skip
    """Final paper-faithful settling (in place): contacts held exactly at the Coulomb limit are released.

    Cundall's local damping creeps monotonically into equilibrium and leaves
    contacts exactly at ‖T‖ = μN, which well-equilibrated MD states never have
    (§II C, App. A).  A gentle random agitation (r.m.s. ``amplitude``·√(P/ρ), far
    below any rearrangement) followed by relaxation with viscous damping only lets
    those contacts unload elastically; repeated up to ``rounds`` times while any
    contact is still at the limit.  A round whose viscous relaxation has not met the
    criteria after ``max_steps`` ends with a quench (velocities set to zero) and a second
    viscous relaxation.  The cell is stress controlled at ``pressure`` with inertia number ``inertia``.
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("amplitude", amplitude, 0.0, math.inf)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    max_steps = check_int("max_steps", max_steps, 1)
    rounds = check_int("rounds", rounds, 1, 100)
    rng = np.random.default_rng([seed, 0x51])
    v = amplitude * math.sqrt(pressure / p.material.rho)
    rep = None
    for k in range(rounds):
        # each round agitates half as hard: a strong kick sets new contacts sliding
        kick = rng.normal(0.0, v * 0.5**k, p.vel.shape)
        # Only the backbone is agitated, and rattlers start at rest: a rattler set spinning in its
        # cage keeps hitting its neighbours, which then never settle under viscous damping alone
        # (seen: n = 300, kinetic energy held at 1.5 times the criterion for 400 000 steps).
        ratt = rattlers(p.contacts(), p.n, frictional=p.law.mu > 0)
        kick[ratt] = 0.0
        p.vel[ratt] = 0.0
        p.omega[ratt] = 0.0
        p.vel += kick
        ctl = CellControl.isotropic(pressure, inertia=inertia)
        r = equilibrate(p, ctl, name="release sliding contacts", cundall=0.0, max_steps=max_steps,
                        equilibrium_every=500, min_steps=5000)  # fmt: skip
        rep = r if rep is None else rep.then(r)
        if not r.converged:
            # Viscous normal damping does not reach the tangential modes, so a last bit of kinetic
            # energy can linger (seen: 1.1e-8 P a³ against 1e-8 after 400 000 steps, with forces
            # at 1e-6 a²P).  It is quenched: velocities and spins set to zero, then the same
            # viscous relaxation.  (Local damping would remove it too, but its slow creep brings
            # contacts back to the Coulomb limit: seen, 14 of them in a D state of 300 grains.)
            p.vel[:] = 0.0
            p.omega[:] = 0.0
            p.L_dot[:] = 0.0
            r = equilibrate(p, ctl, name="quench", cundall=0.0, max_steps=max_steps, equilibrium_every=500)
            rep = rep.then(r)
        if sliding_count(p.contacts(), p.law.mu) == 0:
            break
    if not rep.converged:
        # the viscous relaxation stalled even after a quench (seen once: a C state decompressed to
        # 31.6 kPa, force 1.2 times the criterion after 200 000 steps); local damping settles it, and
        # the contacts its creep brings to the Coulomb limit are unloaded below
        rep = rep.then(equilibrate(p, ctl, name="settle after release", cundall=FAST_CUNDALL, max_steps=max_steps,
                                   equilibrium_every=500))  # fmt: skip
    if sliding_count(p.contacts(), p.law.mu) > 0:
        rep = rep.then(unload_sliding(p, pressure, max_steps=max_steps, inertia=inertia))
    return rep


#: relative unloading of the tangential force of contacts still at the Coulomb limit
UNLOAD_FRACTION = 1e-5


def unload_sliding(p: Packing, pressure: float, *, fraction: float = UNLOAD_FRACTION,
                   max_steps: int = 100_000, rounds: int = 4,
                   inertia: float = QUASISTATIC_INERTIA) -> StageReport:  # fmt: skip
    """Last resort of :func:`release_sliding` (in place): unload the few contacts still at ‖T‖ = μN.

    Each such T is brought to (1 − ``fraction``) μN, an elastic tangential unloading of
    ``fraction``·μN/K_T (≈ 1e-11 a at 10 kPa).  It unbalances a grain by
    ``fraction``·μN, 20 times below the force criterion (1e-4 a²P) for forces up to
    6 times the mean, plus, for a T that the last position update left slightly above
    μN (its N fell after the cap), that excess.  The equilibrium criteria are then
    measured; if they fail, a viscous relaxation follows, and the contacts that it set
    sliding are unloaded in turn (at most ``rounds`` times).  Measured: it leaves 0
    contacts at the limit where six rounds of agitation left 2–18 (n = 4000 B, C and D
    states, and the last level of an A cycle), with no relaxation needed.  Relaxations run under
    ``pressure`` at inertia number ``inertia``.
    """
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    check_range("fraction", fraction, 0.0, 1e-3, low_open=True)
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    max_steps = check_int("max_steps", max_steps, 1)
    rounds = check_int("rounds", rounds, 1, 100)
    t0 = time.perf_counter()
    mu = p.law.mu
    if not (0.0 < mu < math.inf) or p.pair_i.size == 0:
        return StageReport("unload sliding contacts", 0, 0.0, True, 0.0)
    ctl = CellControl.isotropic(pressure, inertia=inertia)
    rep = None
    for _ in range(rounds):
        i, j = p.pair_i.astype(np.int64), p.pair_j.astype(np.int64)
        h = p.pair_geometry()[2]
        rstar = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])
        N = np.where(h > 0, hertz_force(np.maximum(h, 0.0), rstar, p.material.E_tilde), 0.0)
        t = np.linalg.norm(p.tangential, axis=1)
        at_limit = (h > 0) & (N > 0) & (t >= mu * N * (1.0 - SLIDING_RTOL))
        if rep is not None and not at_limit.any():
            break
        # T is brought to (1 − fraction) μN; a T left above μN by the last position update
        # (the normal force fell after the Coulomb cap was applied) is first brought back to the cone
        scale = (1.0 - fraction) * mu * N[at_limit] / t[at_limit]
        p.tangential[at_limit] *= np.minimum(scale, 1.0)[:, None]
        eq = equilibrium_report(p, ctl)
        r = StageReport(f"unload sliding contacts ({int(at_limit.sum())})", 0, time.perf_counter() - t0, eq.ok, 0.0,
                        eq.to_dict())  # fmt: skip
        _log_stage(p, r)
        rep = r if rep is None else rep.then(r)
        if eq.ok:
            break
        # a larger imbalance (a T well past μN): relax, then unload what that relaxation set sliding
        rep = rep.then(equilibrate(p, ctl, name="relax after unloading", cundall=0.0, max_steps=max_steps,
                                   equilibrium_every=500))  # fmt: skip
        t0 = time.perf_counter()
    return rep
