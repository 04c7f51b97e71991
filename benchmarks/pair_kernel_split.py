"""Issue #17, item 3: the pair kernel split into gather / law / scatter passes, against the engine's kernel.

The idea was that a law pass over contiguous per-pair arrays, free of branches, lets LLVM vectorise the
square roots and divisions that bound the kernel (benchmarks/README.md, "Where the MD step goes").  The
script checks that the split gives the engine's forces (relative difference of the force and torque sums,
the tangential history and the overlaps), prints whether LLVM vectorised the law pass (packed ``vsqrtpd``
against scalar ``vsqrtsd`` in its machine code) and times both, 1 thread, best of 5 rounds of 300 calls:

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/pair_kernel_split.py [--remarks]

``--remarks`` prints LLVM's loop-vectoriser remarks (why a loop was not vectorised).  The state is
``bench_engine.py``'s dense n = 4000 state (built there if missing), after 300 steps.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import llvmlite.binding as llvm

if "--remarks" in sys.argv:  # before numba compiles anything, and with a fresh cache so that it does
    import os
    import tempfile

    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()
    llvm.set_option("", "--pass-remarks-missed=loop-vectorize")
    llvm.set_option("", "--pass-remarks-analysis=loop-vectorize")

import numba as nb  # noqa: E402
import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from beadpack.engine.dynamics import Simulation  # noqa: E402
from beadpack.engine.pair_kernel import (  # noqa: E402
    Buffers,
    _cross,
    chunk_bounds,
    contact_params,
    pair_forces_accumulate,
)
from beadpack.io.hdf5 import load_packing  # noqa: E402


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def gather(pi, pj, pos, vel, omega, G):
    """Rows of G: the position, velocity and spin differences of each pair, and both spins (12 rows)."""
    for k in range(pi.shape[0]):
        i = np.uint64(pi[k])
        j = np.uint64(pj[k])
        for a in range(3):
            G[a, k] = pos[j, a] - pos[i, a]
            G[3 + a, k] = vel[j, a] - vel[i, a]
            G[6 + a, k] = omega[i, a]
            G[9 + a, k] = omega[j, a]


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def law_pass(G, C, T, hprev, TO, HO, active, L, e, law, dt, O):
    """The engine's contact law with selects for branches; C rows: R_i+R_j, R*, m*, R_i/(R_i+R_j), R_j/(...).

    Writes the new history to TO, HO (separate from T, hprev: in place, LLVM finds a loop-carried
    dependence) and per pair the force and the two torques to O; returns the virial sums.
    """
    Lx, Ly, Lz = L
    ex, ey, ez = e
    e_tilde, alpha_t, mu, zeta = law
    v0 = 0.0
    v1 = 0.0
    v2 = 0.0
    fric = 1.0 if mu != 0.0 else 0.0
    cap = mu > 0.0
    for k in range(G.shape[1]):
        dx = G[0, k]
        dy = G[1, k]
        dz = G[2, k]
        dx = dx - Lx if dx > 0.5 * Lx else (dx + Lx if dx < -0.5 * Lx else dx)
        dy = dy - Ly if dy > 0.5 * Ly else (dy + Ly if dy < -0.5 * Ly else dy)
        dz = dz - Lz if dz > 0.5 * Lz else (dz + Lz if dz < -0.5 * Lz else dz)
        d2 = dx * dx + dy * dy + dz * dz
        rs = C[0, k]
        touch = (d2 < rs * rs) and (active[k] != 0)
        d = math.sqrt(d2)
        inv = 1.0 / d
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        h = rs - d
        hpos = h if touch else 0.0
        kn = e_tilde * math.sqrt(C[1, k] * hpos)
        n_el = (2.0 / 3.0) * kn * hpos
        li = C[3, k] * d
        lj = C[4, k] * d
        wix, wiy, wiz = G[6, k], G[7, k], G[8, k]
        wjx, wjy, wjz = G[9, k], G[10, k], G[11, k]
        cix, ciy, ciz = _cross(wix, wiy, wiz, nx, ny, nz)
        cjx, cjy, cjz = _cross(wjx, wjy, wjz, nx, ny, nz)
        vx = G[3, k] - ex * dx - lj * cjx - li * cix
        vy = G[4, k] - ey * dy - lj * cjy - li * ciy
        vz = G[5, k] - ez * dz - lj * cjz - li * ciz
        vn = vx * nx + vy * ny + vz * nz
        n_tot = n_el - zeta * 2.0 * math.sqrt(C[2, k] * kn) * vn
        n_tot = n_tot if n_tot > 0.0 else 0.0
        hp = hprev[k]
        old = touch and hp > 0.0
        tx = T[0, k] if old else 0.0
        ty = T[1, k] if old else 0.0
        tz = T[2, k] if old else 0.0
        t2 = tx * tx + ty * ty + tz * tz
        tn = tx * nx + ty * ny + tz * nz
        tx -= tn * nx
        ty -= tn * ny
        tz -= tn * nz
        x = tn * tn / t2 if t2 > 0.0 else 0.0
        s = math.sqrt(1.0 / (1.0 - x)) if x < 1.0 else 1.0
        s = s * math.sqrt(h / hp) if (old and h < hp) else s
        th = 0.5 * ((wix + wjx) * nx + (wiy + wjy) * ny + (wiz + wjz) * nz) * dt
        t2h = th * th
        c = (1.0 - 0.5 * t2h * (1.0 - t2h / 12.0)) * s
        sn = th * (1.0 - t2h / 6.0 * (1.0 - t2h / 20.0)) * s
        qx, qy, qz = _cross(nx, ny, nz, tx, ty, tz)
        tx = tx * c + qx * sn
        ty = ty * c + qy * sn
        tz = tz * c + qz * sn
        kdt = alpha_t * kn * dt
        tx -= kdt * (vx - vn * nx)
        ty -= kdt * (vy - vn * ny)
        tz -= kdt * (vz - vn * nz)
        tmax = mu * n_el
        t2 = tx * tx + ty * ty + tz * tz
        sc = (tmax / math.sqrt(t2) if (cap and t2 > tmax * tmax) else 1.0) * fric
        tx *= sc
        ty *= sc
        tz *= sc
        qx, qy, qz = _cross(nx, ny, nz, tx, ty, tz)
        w = 1.0 if touch else 0.0
        fx = (n_tot * nx + tx) * w
        fy = (n_tot * ny + ty) * w
        fz = (n_tot * nz + tz) * w
        TO[0, k] = tx * w
        TO[1, k] = ty * w
        TO[2, k] = tz * w
        HO[k] = hpos
        O[0, k] = fx
        O[1, k] = fy
        O[2, k] = fz
        O[3, k] = qx * w * li
        O[4, k] = qy * w * li
        O[5, k] = qz * w * li
        O[6, k] = qx * w * lj
        O[7, k] = qy * w * lj
        O[8, k] = qz * w * lj
        v0 += fx * dx
        v1 += fy * dy
        v2 += fz * dz
    return v0, v1, v2


@nb.njit(cache=True, fastmath=True, error_model="numpy")
def scatter(pi, pj, O, acc):
    """Forces and torques of the pairs summed per grain (the engine's sign conventions)."""
    for k in range(pi.shape[0]):
        a = np.uint64(pi[k])
        q = np.uint64(pj[k])
        for c in range(3):
            acc[a, c] -= O[c, k]
            acc[q, c] += O[c, k]
            acc[a, 3 + c] -= O[3 + c, k]
            acc[q, 3 + c] -= O[6 + c, k]


def best_time(f, reps: int = 300) -> float:
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(reps):
            f()
        best = min(best, (time.perf_counter() - t) / reps)
    return best


def main() -> None:
    import bench_engine

    state = bench_engine.CACHE / "dense_4000.h5"
    if not state.exists():
        bench_engine.build_state(4000, state)
    p = load_packing(state)
    sim = Simulation(p)
    sim.run(300)
    grains, pairs = sim._grains(), sim._pairs()
    law = contact_params(p.material, p.law)
    m, n = len(pairs.i), p.n
    L, rate = p.L.copy(), -p.L_dot / p.L
    ref_pairs = pairs._replace(bounds=chunk_bounds(m, 1), tang=pairs.tang.copy(), h_prev=pairs.h_prev.copy())
    buf = Buffers(np.zeros((n, 6)), np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)), np.zeros(1), chunk_bounds(n, 1))
    ri, rj = p.radius[pairs.i], p.radius[pairs.j]
    mi, mj = sim._mass[pairs.i], sim._mass[pairs.j]
    rs = ri + rj
    C = np.ascontiguousarray(np.stack([rs, ri * rj / rs, mi * mj / (mi + mj), ri / rs, rj / rs]))
    T, hp = np.ascontiguousarray(pairs.tang.T), pairs.h_prev.copy()
    TO, HO = np.zeros_like(T), np.zeros_like(hp)
    G, O, acc = np.zeros((12, m)), np.zeros((9, m)), np.zeros((n, 6))
    Lt, et = (L[0], L[1], L[2]), (rate[0], rate[1], rate[2])

    def engine():
        buf.acc[:] = 0.0
        pair_forces_accumulate(grains, ref_pairs, L, rate, law, p.dt, buf)

    def split():
        acc[:] = 0.0
        gather(pairs.i, pairs.j, p.pos, p.vel, p.omega, G)
        v = law_pass(G, C, T, hp, TO, HO, pairs.active, Lt, et, law, p.dt, O)
        scatter(pairs.i, pairs.j, O, acc)
        return v

    engine()
    v = split()
    scale = np.abs(buf.acc).max()
    print(f"state: n = {n}, {m} Verlet pairs, {int((HO > 0).sum())} contacts")
    print(f"split against engine: force/torque sums {np.abs(buf.acc - acc).max() / scale:.1e} (relative to the "
          f"largest), tangential history {np.abs(ref_pairs.tang - TO.T).max() / np.abs(ref_pairs.tang).max():.1e}, "
          f"overlaps {np.abs(ref_pairs.h_prev - HO).max():.1e} m, "
          f"virial {np.max(np.abs(np.array(v) / buf.virial[0] - 1)):.1e}")  # fmt: skip
    asm = next(iter(law_pass.inspect_asm().values()))
    print(
        f"law pass machine code: {asm.count('vsqrtpd')} packed vsqrtpd, {asm.count('vsqrtsd')} scalar vsqrtsd "
        f"({'vectorised' if asm.count('vsqrtpd') else 'not vectorised'})"
    )
    for _ in range(2):
        te, ts = best_time(engine), best_time(split)
        tg = best_time(lambda: gather(pairs.i, pairs.j, p.pos, p.vel, p.omega, G))
        tl = best_time(lambda: law_pass(G, C, T, hp, TO, HO, pairs.active, Lt, et, law, p.dt, O))
        tsc = best_time(lambda: scatter(pairs.i, pairs.j, O, acc))
        print(
            f"engine kernel {te * 1e6:.0f} µs; split {ts * 1e6:.0f} µs (gather {tg * 1e6:.0f}, law {tl * 1e6:.0f}, "
            f"scatter {tsc * 1e6:.0f}); split/engine {ts / te:.2f}"
        )


if __name__ == "__main__":
    main()
