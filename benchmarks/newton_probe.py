"""Is a frictionless state that the minimiser cannot finish near a minimum?  A damped Newton probe (issue #17).

Starting from STATE (a frictionless packing, e.g. the end of an A0 finish that did not converge), it takes
Levenberg–Marquardt steps on the grain positions at a fixed cell: ``(H + λ I) Δx = F`` with H the exact
Hessian of the Hertz energy at the current contacts, each 3 × 3 block
``K_N n nᵀ − (N/d)(I − n nᵀ)`` (checked against a central difference of the forces first), a step
accepted when the energy falls (then λ/3), refused otherwise (then 10 λ). Near a minimum such steps converge
in a few iterations; a state on a rearrangement path keeps losing energy while its contacts change.

    python benchmarks/newton_probe.py STATE [--iterations 25] [--pressure 10kPa]

A diagnostic: it does not change the package's finish, and it writes nothing.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl


def energy_and_forces(p):
    """Contacts, net forces and Hertz energy Σ (2/5) N h of the current positions."""
    from beadpack.engine.equilibrium import net_forces

    c = p.contacts(include_zero_force=True)
    force, _ = net_forces(p, c)
    return c, force, float(np.sum(0.4 * c.N * c.overlap))


def hessian(c, n: int) -> sp.csc_matrix:
    """The Hessian of the Hertz energy in the grain positions at the contacts ``c`` (3n × 3n)."""
    nn = c.normal
    d = np.linalg.norm(c.branch, axis=1)
    outer = nn[:, :, None] * nn[:, None, :]
    blk = c.K_N[:, None, None] * outer - (c.N / d)[:, None, None] * (np.eye(3)[None] - outer)
    axes = np.arange(3)
    rows, cols, vals = [], [], []
    for u, w, sign in ((c.i, c.i, 1.0), (c.j, c.j, 1.0), (c.i, c.j, -1.0), (c.j, c.i, -1.0)):
        rows.append(np.broadcast_to(3 * u[:, None, None] + axes[None, :, None], blk.shape).ravel())
        cols.append(np.broadcast_to(3 * w[:, None, None] + axes[None, None, :], blk.shape).ravel())
        vals.append((sign * blk).ravel())
    return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("state")
    ap.add_argument("--iterations", type=int, default=25)
    ap.add_argument("--pressure", default="10kPa", help="the unit of the force column, a²P")
    args = ap.parse_args()

    import beadpack as bp
    from beadpack.core.units import parse_pressure

    p = bp.load(args.state)
    pressure = parse_pressure(args.pressure, "--pressure")
    a, n = p.diameter, p.n
    unit = a * a * pressure
    c, force, energy = energy_and_forces(p)
    h = hessian(c, n)
    v = np.random.default_rng(0).normal(size=3 * n) * 1e-9 * a
    pos0 = p.pos.copy()
    p.pos[:] = np.mod(pos0 + v.reshape(n, 3), p.L)
    f_plus = energy_and_forces(p)[1]
    p.pos[:] = np.mod(pos0 - v.reshape(n, 3), p.L)
    f_minus = energy_and_forces(p)[1]
    p.pos[:] = pos0
    hv = h @ v
    fd_error = np.abs(-(f_plus - f_minus).ravel() / 2 - hv).max() / np.abs(hv).max()
    print(f"Hessian against a central difference of the forces: {fd_error:.1e}")
    f_max = np.linalg.norm(force, axis=1).max() / unit
    print(f"start: max |F|/a²P {f_max:.3e}, energy {energy:.10e} J, contacts {len(c)}")
    lam = 1e-3 * float(np.median(c.K_N))
    for it in range(args.iterations):
        t = time.perf_counter()
        h = hessian(c, n)
        g = -force.ravel()
        pos0 = p.pos.copy()
        accepted = False
        while lam < 1e3 * float(np.median(c.K_N)):
            dx = -spl.splu((h + lam * sp.identity(3 * n)).tocsc()).solve(g)
            p.pos[:] = np.mod(pos0 + dx.reshape(n, 3), p.L)
            c2, f2, e2 = energy_and_forces(p)
            if e2 < energy and g @ dx < 0.0:
                accepted = True
                lam /= 3.0
                break
            lam *= 10.0
            p.pos[:] = pos0
        if not accepted:
            print(f"{it}: no step lowers the energy")
            break
        c, force, energy = c2, f2, e2
        print(f"{it}: lambda/K_N {lam / float(np.median(c.K_N)):.1e}, max |F|/a²P "
              f"{np.linalg.norm(force, axis=1).max() / unit:.3e}, energy {energy:.10e} J, contacts {len(c)}, "
              f"{time.perf_counter() - t:.1f} s", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
