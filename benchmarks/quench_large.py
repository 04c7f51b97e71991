"""A large, real packing for the moduli benchmark in minutes: random grains quenched by FIRE (issue #17, item 5).

Equal spheres are placed at random (uniform, overlapping) in a cubic cell at solid fraction ``--phi``
(default 0.66, above random close packing), and the frictionless Hertz energy is minimised at fixed
volume by FIRE (Bitzek et al., PRL 97, 170201, 2006), the soft-sphere quench of O'Hern et al.
(PRE 68, 011306, 2003), until every net force is below ``--ftol`` times the mean contact force. Friction
is then set to μ = 0.3 with every tangential force zero: a frictional equilibrium, whose pressure the
solid fraction sets (about 23 MPa at Φ = 0.66, within the paper's 1 kPa–100 MPa). It is not one of the
paper's protocols, and not a tiling: every grain is independent. The MD route (``prepare_large.py``)
takes hours at n = 100 000 on this machine; this takes minutes.

The FIRE loop is the one of :func:`beadpack.protocols.lattice.relaxed_random` (same parameters, unit
masses, lengths in diameters, forces in Ẽa²), with numba kernels over a full (both-way) neighbour list in
place of the numpy sums, so that it scales to 10⁵ grains.

FIRE alone stalls at n = 10⁵: its one global power test lets some region oscillate at all times, and
max |F|/⟨N⟩ wanders between 0.02 and 0.5 for over 150 000 steps (Φ 0.66 and 0.69). ``--polish-after K``
hands over to L-BFGS (scipy) on the same energy after K FIRE steps. At n = 4000, Φ 0.70 that reaches 1e-4
in 2000 FIRE steps and 1564 L-BFGS iterations (3588 force evaluations), against 9700 FIRE steps alone.

    python benchmarks/quench_large.py --n 100000 --phi 0.70 --seed 1 --polish-after 5000 -o A_100000.h5
    /usr/bin/time -v beadpack moduli A_100000.h5 --json
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import time
from pathlib import Path

import numba as nb
import numpy as np

from beadpack.core.material import GLASS
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.geometry import min_image
from beadpack.engine.hertz import hertz_energy_from_force_1, hertz_force_1
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.state import Packing
from beadpack.io.hdf5 import save_packing
from beadpack.protocols.gas import DEFAULT_DIAMETER, spatial_order
from beadpack.structure.microstructure import analyse


# no numba cache here: the tests load this file under another module name, which a cached entry would not find
@nb.njit(parallel=True, fastmath=True)
def _grain_forces(x, L, start, nbr, r_star, force):
    """Net Hertz force on each grain (units Ẽa², lengths in a; equal spheres of diameter 1), gathered over a
    full neighbour list, so that every grain writes only its own row; returns Σ N over the contacts, counted
    twice, the count, twice, and the Hertz energy Σ (2/5) N h, counted twice."""
    n = x.shape[0]
    n_sum = 0.0
    n_count = 0
    energy = 0.0
    for i in nb.prange(n):
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for k in range(start[i], start[i + 1]):
            j = nbr[k]
            dx = min_image(x[j, 0] - x[i, 0], L[0])
            dy = min_image(x[j, 1] - x[i, 1], L[1])
            dz = min_image(x[j, 2] - x[i, 2], L[2])
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < 1.0:
                d = math.sqrt(d2)
                f = hertz_force_1(1.0 - d, r_star, 1.0)
                s = f / max(d, 1e-12)
                fx -= s * dx
                fy -= s * dy
                fz -= s * dz
                n_sum += f
                n_count += 1
                energy += hertz_energy_from_force_1(f, 1.0 - d)
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
    return n_sum, n_count, energy


@nb.njit(parallel=True, fastmath=True)
def _powers(force, v):
    """F·v, |F|², |v|² and max |F_i|²."""
    pw = 0.0
    f2 = 0.0
    v2 = 0.0
    fmax = 0.0
    for i in nb.prange(force.shape[0]):
        a = force[i, 0] * force[i, 0] + force[i, 1] * force[i, 1] + force[i, 2] * force[i, 2]
        pw += force[i, 0] * v[i, 0] + force[i, 1] * v[i, 1] + force[i, 2] * v[i, 2]
        f2 += a
        v2 += v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
        fmax = max(fmax, a)
    return pw, f2, v2, fmax


@nb.njit(parallel=True, fastmath=True)
def _fire_move(x, v, force, mix, keep, dt, ref):
    """v ← keep·v + mix·F, then v += F dt, x += v dt (semi-implicit Euler, unit masses); returns the largest
    coordinate displacement since the list was built at ``ref``."""
    dmax = 0.0
    for i in nb.prange(x.shape[0]):
        for c in range(3):
            vi = keep * v[i, c] + mix * force[i, c] + force[i, c] * dt
            v[i, c] = vi
            xi = x[i, c] + vi * dt
            x[i, c] = xi
            dmax = max(dmax, abs(xi - ref[i, c]))
    return dmax


def _full_list(x, L, skin):
    """Both-way neighbour list in CSR form (start, nbr), pairs closer than 1 + skin."""
    n = x.shape[0]
    pi, pj = build_pairs(np.mod(x, L), np.full(n, 0.5), L, skin)
    i = np.concatenate([pi, pj]).astype(np.int64)
    j = np.concatenate([pj, pi]).astype(np.int64)
    o = np.argsort(i, kind="stable")
    start = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=start[1:])
    return start, j[o]


def fire_quench(x, L, *, ftol=1e-4, max_steps=500_000, skin=0.3, report_every=0):
    """FIRE on the frictionless Hertz energy of equal spheres at fixed cell (lengths in diameters); in place.

    The parameters are those of :func:`beadpack.protocols.lattice._fire`: dt₀ = 0.05, dt_max = 20 dt₀,
    α₀ = 0.1, f_α = 0.99, f_inc = 1.1, f_dec = 0.5, N_min = 5. Stops once max |F| < ftol ⟨N⟩ (checked every
    step, at no cost). Returns the step count, the rebuild count and the final ratio max |F| / ⟨N⟩;
    ``report_every`` > 0 prints the ratio every that many steps.
    """
    v = np.zeros_like(x)
    force = np.zeros_like(x)
    dt0 = 0.05
    dt, dt_max, alpha, n_pos = dt0, 20 * dt0, 0.1, 0
    start, nbr = _full_list(x, L, skin)
    ref = x.copy()
    rebuilds = 0
    ratio = math.inf
    step = 0
    while step < max_steps:
        step += 1
        n_sum, n_count, _ = _grain_forces(x, L, start, nbr, 0.25, force)
        pw, f2, v2, fmax = _powers(force, v)
        ratio = math.sqrt(fmax) / (n_sum / n_count) if n_count else math.inf
        if ratio < ftol:
            break
        if report_every and step % report_every == 0:
            print(f"step {step}: max |F| / <N> = {ratio:.3e}, {rebuilds} rebuilds", flush=True)
        if pw > 0:
            mix = alpha * math.sqrt(v2 / f2) if f2 > 0 else 0.0
            keep = 1.0 - alpha
            n_pos += 1
            if n_pos > 5:
                dt = min(1.1 * dt, dt_max)
                alpha *= 0.99
        else:
            keep, mix = 0.0, 0.0
            dt *= 0.5
            alpha = 0.1
            n_pos = 0
        # a pair's distance changes by at most 2√3 times the largest coordinate displacement
        if _fire_move(x, v, force, mix, keep, dt, ref) > skin / (2.0 * math.sqrt(3.0)):
            np.mod(x, L, out=x)
            start, nbr = _full_list(x, L, skin)
            ref = x.copy()
            rebuilds += 1
    return step, rebuilds, ratio


def lbfgs_polish(x, L, *, ftol=1e-4, max_iter=20_000, skin=0.3, report_every=0):
    """Finish the minimisation of :func:`fire_quench` by L-BFGS (scipy) on the same energy; in place.

    FIRE's single global power test stalls at n = 10⁵ (some region always oscillates, so max |F| wanders
    between 10⁻² and 10⁻¹ of ⟨N⟩); a quasi-Newton step does not have that failure. The neighbour list is
    rebuilt whenever a trial point has moved more than the skin allows, so every energy is exact. Returns
    the iteration count, the evaluation count and the final ratio max |F| / ⟨N⟩; with ``report_every`` K > 0
    the ratio is printed every K iterations (at n = 10⁵ the finish takes about 20 000).
    """
    from scipy.optimize import minimize

    n = x.shape[0]
    force = np.zeros_like(x)
    lists = {"ref": x.copy(), "csr": _full_list(x, L, skin)}
    last = {"ratio": math.inf, "evals": 0}

    def energy_and_gradient(flat):
        y = flat.reshape(n, 3)
        if np.abs(y - lists["ref"]).max() > skin / (2.0 * math.sqrt(3.0)):
            lists["ref"], lists["csr"] = y.copy(), _full_list(np.mod(y, L), L, skin)
        start, nbr = lists["csr"]
        n_sum, n_count, energy = _grain_forces(y, L, start, nbr, 0.25, force)
        last["evals"] += 1
        last["ratio"] = float(np.sqrt((force**2).sum(axis=1).max()) / (n_sum / n_count)) if n_count else math.inf
        last["mean"] = n_sum / max(n_count, 1)
        return 0.5 * energy, -force.ravel().copy()

    iterations = 0
    done = {"nit": 0}

    def progress(_xk):
        done["nit"] += 1
        if report_every > 0 and done["nit"] % report_every == 0:
            print(f"L-BFGS iteration {done['nit']}: max |F| / <N> = {last['ratio']:.3e}", flush=True)

    energy_and_gradient(x.ravel())
    # scipy's gtol bounds the largest gradient component, the criterion the largest per-grain |F| (up to √3
    # larger) relative to a ⟨N⟩ that drifts a little: so half the target, and a restart if that fell short
    for _ in range(3):
        res = minimize(energy_and_gradient, x.ravel().copy(), jac=True, method="L-BFGS-B",
                       options={"maxiter": max_iter - iterations, "maxcor": 20, "gtol": 0.5 * ftol * last["mean"],
                                "ftol": 0.0, "maxfun": 4 * max_iter}, callback=progress)  # fmt: skip
        x[:] = res.x.reshape(n, 3)
        iterations += int(res.nit)
        energy_and_gradient(x.ravel())
        if last["ratio"] < ftol or iterations >= max_iter:
            break
    return iterations, last["evals"], last["ratio"]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--phi", type=float, default=0.66)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mu", type=float, default=0.3, help="friction switched on at the minimum (T = 0)")
    ap.add_argument("--ftol", type=float, default=1e-4, help="max |net force| / mean contact force")
    ap.add_argument("--max-steps", type=int, default=500_000, help="then stop and save (converged: false)")
    ap.add_argument("--report-every", type=int, default=10_000, help="print the ratio every K steps (0: never)")
    ap.add_argument(
        "--polish-after",
        type=int,
        default=0,
        metavar="K",
        help="hand over to L-BFGS after K FIRE steps if not converged (0: FIRE only)",
    )
    ap.add_argument("-o", "--output", required=True)
    args = ap.parse_args(argv)
    out = Path(args.output)
    if out.exists():
        raise SystemExit(f"error: --output {out} exists; remove it first")
    if not 0.64 < args.phi < 0.75:
        raise SystemExit(f"error: --phi = {args.phi} must lie in (0.64, 0.75), above jamming")
    a = DEFAULT_DIAMETER
    n = args.n
    L1 = (n * math.pi / 6.0 / args.phi) ** (1.0 / 3.0)  # cell side in diameters
    L = np.full(3, L1)
    x = np.random.default_rng(args.seed).random((n, 3)) * L
    x = np.ascontiguousarray(x[spatial_order(x, L, 1.0)])  # neighbours near in memory: a faster list and kernel
    t = time.perf_counter()
    fire_cap = args.polish_after if args.polish_after > 0 else args.max_steps
    steps, rebuilds, ratio = fire_quench(x, L, ftol=args.ftol, max_steps=fire_cap, report_every=args.report_every)
    lbfgs_iters = lbfgs_evals = 0
    if args.polish_after > 0 and ratio >= args.ftol:
        print(f"FIRE: {steps} steps, max |F| / <N> = {ratio:.3e}; L-BFGS from here", flush=True)
        lbfgs_iters, lbfgs_evals, ratio = lbfgs_polish(
            x, L, ftol=args.ftol, max_iter=args.max_steps, report_every=args.report_every
        )
    seconds = time.perf_counter() - t
    p = Packing(pos=np.mod(x, L) * a, radius=np.full(n, 0.5 * a), L=L * a, material=GLASS,
                law=ContactLaw(mu=args.mu, zeta=0.0), seed=args.seed)  # fmt: skip
    skin = 0.05 * a
    p.pair_i, p.pair_j = build_pairs(p.pos, p.radius, p.L, skin)
    p.skin = skin
    p.tangential = np.zeros((p.pair_i.shape[0], 3))
    b = p.branch_vectors(p.pair_i.astype(np.int64), p.pair_j.astype(np.int64))
    p.h_prev = np.maximum(a - np.linalg.norm(b, axis=1), 0.0)
    p.nbr_pos, p.nbr_L = p.pos.copy(), p.L.copy()
    st = analyse(p)
    info = {"n": n, "phi": args.phi, "seed": args.seed, "mu": args.mu, "ftol": args.ftol, "fire_steps": steps,
            "lbfgs_iterations": lbfgs_iters, "lbfgs_evaluations": lbfgs_evals,
            "rebuilds": rebuilds, "force_over_mean": ratio, "converged": bool(ratio < args.ftol),
            "seconds": seconds, "threads": nb.get_num_threads(), "pressure": p.pressure(),
            "z_star": st["z_star"], "x0": st["x0"],
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}  # fmt: skip
    p.meta["protocol"] = [{"step": "quench_large", **info}]
    save_packing(p, out, extra={"benchmark": "quench_large", **info})
    print(json.dumps(info))


if __name__ == "__main__":
    main()
