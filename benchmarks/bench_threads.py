"""Threads on a busy machine: the MD step on 2 threads, quiet and beside one CPU-bound process (issue #17).

For each configuration of numba's threading (layer, OpenMP wait policy) and for LAMMPS
``mpirun -np 2``, it times the same steps of the same dense n = 4000 state (the cache of
``bench_engine.py``), once on a quiet machine and once while one other CPU-bound process runs (a
Python busy loop, started and killed by this script). Rounds are interleaved: each round times
every configuration quiet, then every configuration loaded, in an order rotated from round to round.
The figure is the loaded/quiet ratio of each configuration (the median over rounds), and beadpack's ratio over LAMMPS's.

    python benchmarks/bench_threads.py [--steps 1000] [--rounds 3]

Run it on a machine with nothing else running: the script provides the load itself.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

#: numba threading configurations: name -> environment
#: (``OMP_WAIT_POLICY`` = "UNSET": removed after beadpack's import, so libgomp applies its own default,
#: which spins 300 000 rounds, or ``GOMP_SPINCOUNT`` rounds where given; ``BEADPACK_ADAPTIVE_THREADS`` = "0":
#: no fallback to one thread on a busy machine). The default (core/threads.py)
#: spins 10 000 rounds and runs a simulation's chunks on one thread while another process holds a core.
CONFIGS = {
    "default (spin 10k, adaptive)": {"NUMBA_THREADING_LAYER": "omp"},
    "omp, passive": {"NUMBA_THREADING_LAYER": "omp", "OMP_WAIT_POLICY": "PASSIVE", "BEADPACK_ADAPTIVE_THREADS": "0"},
    "omp, libgomp's default": {
        "NUMBA_THREADING_LAYER": "omp",
        "OMP_WAIT_POLICY": "UNSET",
        "BEADPACK_ADAPTIVE_THREADS": "0",
    },
    "omp, spin 1k then sleep": {
        "NUMBA_THREADING_LAYER": "omp",
        "GOMP_SPINCOUNT": "1000",
        "BEADPACK_ADAPTIVE_THREADS": "0",
    },
    "omp, spin 3k then sleep": {
        "NUMBA_THREADING_LAYER": "omp",
        "GOMP_SPINCOUNT": "3000",
        "BEADPACK_ADAPTIVE_THREADS": "0",
    },
    "omp, spin 10k, not adaptive": {"NUMBA_THREADING_LAYER": "omp", "BEADPACK_ADAPTIVE_THREADS": "0"},
    "omp, spin 30k then sleep": {
        "NUMBA_THREADING_LAYER": "omp",
        "GOMP_SPINCOUNT": "30000",
        "BEADPACK_ADAPTIVE_THREADS": "0",
    },
    "omp, spin 100k then sleep": {
        "NUMBA_THREADING_LAYER": "omp",
        "GOMP_SPINCOUNT": "100000",
        "BEADPACK_ADAPTIVE_THREADS": "0",
    },
    "workqueue": {"NUMBA_THREADING_LAYER": "workqueue"},
}


def busy_process() -> subprocess.Popen:
    """One CPU-bound process (a pure-Python loop), the load of the 'loaded' runs."""
    return subprocess.Popen([sys.executable, "-c", "while True:\n    pass"], start_new_session=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--configs", nargs="+", metavar="NAME", help="a subset of the configurations (default: all)")
    args = ap.parse_args()
    configs = CONFIGS
    if args.configs:
        unknown = [k for k in args.configs if k not in CONFIGS]
        if unknown:
            raise SystemExit(f"--configs: unknown {unknown!r}; choose from {list(CONFIGS)!r}")
        configs = {k: CONFIGS[k] for k in args.configs}

    import bench_engine
    import lammps_peer
    from beadpack.io.hdf5 import load_packing
    from beadpack.io.lammps import export_lammps_data

    state = bench_engine.CACHE / "dense_4000.h5"
    if not state.exists():
        bench_engine.build_state(4000, state)
    p = load_packing(state)
    info = lammps_peer.find_lammps()
    names = list(configs) + (["LAMMPS mpirun -np 2"] if info is not None else [])
    times: dict[str, dict[str, list[float]]] = {k: {"quiet": [], "loaded": []} for k in names}
    layers = {}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "state.data"
        export_lammps_data(p, data)
        meta = bench_engine.time_beadpack(state, 100, 2, 1)
        for r in range(args.rounds):
            for cond in ("quiet", "loaded"):
                load = busy_process() if cond == "loaded" else None
                try:
                    # rotated each round, so that no configuration always runs first after a phase change
                    items = list(configs.items())
                    for name, env in items[r % len(items) :] + items[: r % len(items)]:
                        d = bench_engine.time_beadpack(state, args.steps, 2, 1, env=env)
                        layers[name] = (
                            f"{d['layer']}, OMP_WAIT_POLICY={d['omp_wait_policy']}, "
                            f"GOMP_SPINCOUNT={d['gomp_spincount']}"
                        )
                        times[name][cond].append(d["us_all"][0])
                    if info is not None:
                        lm = lammps_peer.time_lammps(
                            data, nprocs=(2,), repeats=1, nsteps=args.steps, dt=meta["dt"], skin=meta["skin"],
                            mu=p.law.mu, zeta=p.law.zeta, E=p.material.E, nu=p.material.nu, lammps=info,
                        )  # fmt: skip
                        times["LAMMPS mpirun -np 2"][cond].append(lm[2]["us_all"][0])
                finally:
                    if load is not None:
                        load.kill()
                        load.wait()
            cells = [f"{k} {times[k]['quiet'][-1]:.3f}/{times[k]['loaded'][-1]:.3f}" for k in names]
            print(f"round {r + 1} (quiet/loaded us per particle-step): " + "; ".join(cells), flush=True)
    print()
    print(f"{'configuration':<24} {'quiet us/p-step':>16} {'loaded':>10} {'loaded/quiet':>13}  rounds")
    result = {"steps": args.steps, "rounds": args.rounds, "n": p.n, "cpus": os.cpu_count(), "configs": {}}
    for k in names:
        q, lo = times[k]["quiet"], times[k]["loaded"]
        ratios = [b / a for a, b in zip(q, lo, strict=True)]
        med = statistics.median(ratios)
        print(f"{k:<24} {statistics.median(q):>16.3f} {statistics.median(lo):>10.3f} {med:>13.2f}  "
              + ", ".join(f"{x:.2f}" for x in ratios))  # fmt: skip
        result["configs"][k] = {"quiet_us": q, "loaded_us": lo, "slowdown": med, "layer": layers.get(k)}
    if info is not None:
        lam = result["configs"]["LAMMPS mpirun -np 2"]["slowdown"]
        print()
        for k in configs:
            s = result["configs"][k]["slowdown"]
            print(f"{k:<24} slowdown relative to LAMMPS's: {s / lam:.2f} (target <= 1.5)")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
