"""Engine speed: beadpack against LAMMPS ``gran/hertz/history`` on the same dense state.

Builds (or loads from the cache) a dense n = 4000 frictional packing with
Φ ≈ 0.64 and z ≥ 6 on the backbone (a frictionless compression to 2 MPa, far
from jamming so it converges quickly, then μ = 0.3), exports it as a LAMMPS data
file, and times the same number of steps of both engines on 1 and 2 cores, with
the same time step and skin, in interleaved rounds (beadpack then LAMMPS, on 1
core and on 2).  Prints µs per particle-step (medians) and the ratio
beadpack / LAMMPS as the median of the rounds' ratios (below 1 means beadpack is
faster).

    python benchmarks/bench_engine.py [--n 4000] [--steps 2000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

CACHE = HERE / ".cache"


def build_state(n: int, path: Path) -> None:
    from beadpack.engine.contact_law import ContactLaw
    from beadpack.io.hdf5 import save_packing
    from beadpack.protocols.gas import granular_gas, jam
    from beadpack.structure.microstructure import analyse

    path.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    # a timing state needs density and contacts, not a converged equilibrium
    p = granular_gas(n, 0.45, seed=7, law=ContactLaw(mu=0.0))
    rep = jam(p, 2e6, minimize=False, max_steps=40_000)
    p.law = ContactLaw(mu=0.3)
    rec = analyse(p)
    print(
        f"built state: n = {n}, phi = {rec['phi']:.4f}, z* = {rec['z_star']:.3f}, x0 = {rec['x0']:.3f}, "
        f"{rep.steps} steps, {time.perf_counter() - t0:.1f} s, converged = {rep.converged}",
        flush=True,
    )
    save_packing(p, path, extra={"benchmark": "bench_engine", "n": n})


def thread_env(extra: dict | None = None, threads: int = 2) -> dict:
    """This environment with ``threads`` numba/OpenMP threads and ``extra``, without the wait policy or spin
    count that this process's beadpack import may have set (libgomp lets a spin count override a policy)."""
    env = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    env.update(extra or {}, OMP_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads))
    return env


def time_beadpack(state: Path, steps: int, threads: int, repeats: int, env: dict | None = None) -> dict:
    """Run the timing in a subprocess so the thread count is set before numba starts.

    ``env``: extra environment variables; ``OMP_WAIT_POLICY = "UNSET"`` removes the variable after beadpack's
    import, so that libgomp applies its own default (with ``GOMP_SPINCOUNT``, if given; ``core/threads.py``).
    """
    code = f"""
import json, os, time, numba
import beadpack
if os.environ.get("OMP_WAIT_POLICY") == "UNSET":
    del os.environ["OMP_WAIT_POLICY"]
numba.set_num_threads({threads})
from beadpack.io.hdf5 import load_packing
from beadpack.engine.dynamics import Simulation
from beadpack.engine.cell import CellControl
p = load_packing({str(state)!r})
sim = Simulation(p, CellControl.fixed(), cundall=0.0, refresh_every=1000)
sim.run(300)  # compile and warm up
out = []
for _ in range({repeats}):
    t = time.perf_counter(); sim.run({steps}); out.append(time.perf_counter() - t)
c = p.contacts()
print(json.dumps({{"seconds": out, "n": p.n, "pairs": int(p.pair_i.size), "contacts": len(c),
                  "dt": p.dt, "skin": p.skin, "rebuilds": sim.rebuilds, "layer": numba.threading_layer(),
                  "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
                  "gomp_spincount": os.environ.get("GOMP_SPINCOUNT")}}))
"""
    full = dict(os.environ, NUMBA_NUM_THREADS=str(max(threads, 1)), **(env or {}))
    if env and "OMP_WAIT_POLICY" in env and "GOMP_SPINCOUNT" not in env:
        # a spin count inherited from this process's beadpack import would override the policy in libgomp
        full.pop("GOMP_SPINCOUNT", None)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full, check=True)
    d = json.loads(r.stdout.strip().splitlines()[-1])
    d["us_all"] = [s / (d["n"] * steps) * 1e6 for s in d["seconds"]]
    d["us_median"] = statistics.median(d["us_all"])
    return d


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=4000)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5, help="paired rounds (beadpack, then LAMMPS)")
    ap.add_argument("--rebuild", action="store_true", help="rebuild the cached packing")
    args = ap.parse_args()

    CACHE.mkdir(exist_ok=True)
    state = CACHE / f"dense_{args.n}.h5"
    if args.rebuild or not state.exists():
        build_state(args.n, state)

    from beadpack.io.hdf5 import load_packing
    from beadpack.io.lammps import export_lammps_data
    from beadpack.structure.microstructure import analyse

    p = load_packing(state)
    rec = analyse(p)
    print(f"state: n = {p.n}, phi = {rec['phi']:.4f}, z* (backbone) = {rec['z_star']:.3f}, x0 = {rec['x0']:.3f}")

    import lammps_peer

    info = lammps_peer.find_lammps(install=os.geteuid() == 0 if hasattr(os, "geteuid") else False)
    if info is None:
        print("LAMMPS with pair_style gran/hertz/history not found: skipping the peer (apt-get install lammps)")
    # Paired, interleaved runs: this machine's speed drifts by ±15 % from minute to minute, so each
    # round times beadpack and LAMMPS back to back, and the ratio is the median of the rounds' ratios.
    ours: dict[int, list] = {1: [], 2: []}
    peer: dict[int, list] = {1: [], 2: []}
    meta = None
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "state.data"
        export_lammps_data(p, data)
        for r in range(args.repeats):
            for k in (1, 2):
                d = time_beadpack(state, args.steps, k, 1)
                meta = meta or d
                ours[k].append(d["us_all"][0])
                if info is not None:
                    lm = lammps_peer.time_lammps(
                        data, nprocs=(k,), repeats=1, nsteps=args.steps, dt=d["dt"], skin=d["skin"],
                        mu=p.law.mu, zeta=p.law.zeta, E=p.material.E, nu=p.material.nu, lammps=info,
                    )  # fmt: skip
                    peer[k].append(lm[k]["us_all"][0])
                print(f"round {r + 1}, {k} core(s): beadpack {ours[k][-1]:.3f}"
                      + (f", LAMMPS {peer[k][-1]:.3f} us/particle-step" if peer[k] else ""), flush=True)  # fmt: skip
    print(f"dt = {meta['dt']:.3e} s, skin = {meta['skin']:.3e} m, Verlet pairs = {meta['pairs']}, "
          f"contacts = {meta['contacts']}")  # fmt: skip
    if info is not None:
        print(f"LAMMPS {info.get('version')}: {info.get('binary')}")

    print()
    head = f"{'cores':>5} {'beadpack us/particle-step':>27} {'LAMMPS us/particle-step':>25}"
    print(f"{head} {'ratio (median of rounds)':>25}")
    zc = 2 * meta["contacts"] / p.n
    result = {"n": p.n, "phi": rec["phi"], "z_star": rec["z_star"], "contacts_per_particle": zc,
              "rounds": args.repeats}  # fmt: skip
    for k in (1, 2):
        b = statistics.median(ours[k])
        lm = statistics.median(peer[k]) if peer[k] else float("nan")
        ratios = [x / y for x, y in zip(ours[k], peer[k], strict=True)] if peer[k] else [float("nan")]
        ratio = statistics.median(ratios)
        print(f"{k:>5} {b:>27.3f} {lm:>25.3f} {ratio:>25.2f}   (rounds: {', '.join(f'{x:.2f}' for x in ratios)})")
        result[f"beadpack_us_{k}"] = b
        result[f"lammps_us_{k}"] = lm
        result[f"ratio_{k}"] = ratio
        result[f"ratios_{k}"] = ratios
    print(f"contacts per particle: {result['contacts_per_particle']:.2f}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
