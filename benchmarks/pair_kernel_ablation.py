"""Where the frictional pair kernel's time goes: the engine's chunk against copies with one part cut (#17, item 3).

Each variant is the engine's own ``_contact_law`` and ``_accumulate_chunk`` (read from
``engine/pair_kernel.py``) with one text substitution, compiled in a scratch module. The ablations give wrong
forces on purpose: they say what a part costs, not a faster law. The trajectory is driven by the engine's
kernel; at every step each variant runs on copies of the history, so all see the same states, and the timings
are interleaved step by step. The error column is each variant's largest force or history difference to the
engine's, relative (0 for a copy that compiles to the same arithmetic).

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/pair_kernel_ablation.py [--steps 1500]

It uses the dense n = 4000 state of ``bench_engine.py`` (built there if missing).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

#: name -> (old text, new text) substitutions in the copied kernel source; "copy" is the unchanged copy
VARIANTS: dict[str, list[tuple[str, str]]] = {
    "copy": [],
    "no spin rotation of T": [
        ("                c *= s\n                sn *= s\n", "                c = s\n                sn = 0.0\n"),
    ],
    "no projection of T": [
        ("                tx -= tn * nx\n                ty -= tn * ny\n                tz -= tn * nz\n", ""),
        ("                x = tn * tn / t2\n", "                x = 0.0\n"),
    ],
    "no Elata-Berryman factor": [("                if h < hp:\n                    s *= math.sqrt(h / hp)\n", "")],
    "no damping square root": [("math.sqrt(mi * mj / (mi + mj) * kn)", "kn")],
    "no torque sums": [
        ("        acc[a, 3] -= li * qx\n        acc[a, 4] -= li * qy\n        acc[a, 5] -= li * qz\n", ""),
        ("        acc[q, 3] -= lj * qx\n        acc[q, 4] -= lj * qy\n        acc[q, 5] -= lj * qz\n", ""),
    ],
    "no history stores": [("        tang[k, 0] = tx\n        tang[k, 1] = ty\n        tang[k, 2] = tz\n", "")],
    "no 1/(R_i+R_j), m* divisions (equal grains only)": [
        ("    irs = 1.0 / rs\n", "    irs = 0.5 / ri\n"),
        ("math.sqrt(mi * mj / (mi + mj) * kn)", "math.sqrt(0.5 * mi * kn)"),
    ],
}

HEADER = """import math
import numba as nb
import numpy as np
from beadpack.engine.geometry import min_image
from beadpack.engine.hertz import hertz_force_from_stiffness_1, hertz_stiffness_1
"""

FOOTER = """
@nb.njit(parallel=True)
def accumulate(grains, pairs, L, strain_rate, law, dt, buf):
    e = (strain_rate[0], strain_rate[1], strain_rate[2])
    for c in nb.prange(pairs.bounds.shape[0] - 1):
        _accumulate_chunk(c, grains, pairs, L, e, law, dt, buf)
"""


def kernel_source() -> str:
    """The engine's law and frictional chunk, as text, with the cache off."""
    import beadpack.engine.pair_kernel as pk

    src = Path(pk.__file__).read_text()

    def start(name: str) -> int:
        """Where the decorator of function ``name`` begins."""
        head = src.index(f"\ndef {name}(")
        return src[:head].rindex("@nb.njit")

    law = src[start("_cross") : start("_frictionless_law")]
    chunk = src[start("_pair_at") : start("_accumulate_chunk_frictionless")]
    return (HEADER + law + chunk + FOOTER).replace("cache=True", "cache=False")


def variant_module(name: str, subs: list[tuple[str, str]], folder: Path, index: int):
    text = kernel_source()
    for old, new in subs:
        if old not in text:
            raise SystemExit(f"variant {name!r}: the kernel no longer contains {old.strip()!r}; update VARIANTS")
        text = text.replace(old, new)
    path = folder / f"ablation_{index}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1500)
    ap.add_argument("--n", type=int, default=4000)
    args = ap.parse_args()

    import bench_engine
    from beadpack.engine.cell import CellControl
    from beadpack.engine.dynamics import Simulation, StepParams, integrate_particles
    from beadpack.engine.pair_kernel import Buffers, contact_params, pair_forces_accumulate
    from beadpack.io.hdf5 import load_packing

    state = bench_engine.CACHE / f"dense_{args.n}.h5"
    if not state.exists():
        bench_engine.CACHE.mkdir(exist_ok=True)
        bench_engine.build_state(args.n, state)
    p = load_packing(state)
    sim = Simulation(p, CellControl.fixed(), cundall=0.0, refresh_every=1000)
    sim.run(300)
    law = contact_params(p.material, p.law)
    grains, pairs, buf = sim._grains(), sim._pairs(), sim._buf
    rate, L, dt = np.zeros(3), p.L.copy(), float(p.dt)
    step = StepParams(dt, 0.0, sim._rmax)
    vbuf = Buffers(np.zeros_like(buf.acc), buf.virial.copy(), buf.h_max.copy(), buf.kin.copy(), buf.disp_max.copy(),
                   buf.grain_bounds)  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        mods = {name: variant_module(name, subs, Path(tmp), k) for k, (name, subs) in enumerate(VARIANTS.items())}
        for mod in mods.values():  # compile
            mod.accumulate(grains, pairs._replace(tang=pairs.tang.copy(), h_prev=pairs.h_prev.copy()), L, rate, law,
                           dt, vbuf)  # fmt: skip
        times: dict[str, list[int]] = {name: [] for name in [*mods, "engine"]}
        errors = dict.fromkeys(mods, 0.0)
        for s in range(args.steps):
            tang0, h0 = pairs.tang.copy(), pairs.h_prev.copy()
            results = {}
            for name, mod in mods.items():
                pv = pairs._replace(tang=tang0.copy(), h_prev=h0.copy())
                vbuf.acc[:] = 0.0
                t = time.perf_counter_ns()
                mod.accumulate(grains, pv, L, rate, law, dt, vbuf)
                times[name].append(time.perf_counter_ns() - t)
                if s % 100 == 0:
                    results[name] = (vbuf.acc.copy(), pv.tang.copy())
            t = time.perf_counter_ns()
            pair_forces_accumulate(grains, pairs, L, rate, law, dt, buf)
            times["engine"].append(time.perf_counter_ns() - t)
            for name, (acc, tang) in results.items():
                e_acc = np.abs(acc - buf.acc).max() / np.abs(buf.acc).max()
                e_t = np.abs(tang - pairs.tang).max() / max(np.abs(pairs.tang).max(), 1e-300)
                errors[name] = max(errors[name], e_acc, e_t)
            integrate_particles(grains, buf, L, L, pairs, step)
    skip = min(200, args.steps // 4)
    contacts = int((pairs.h_prev > 0).sum())
    base = np.min(np.array(times["engine"][skip:])) / 1e3
    print(f"n = {p.n}, pairs = {pairs.i.size}, contacts = {contacts}, {args.steps} steps, 1 thread unless set")
    print(f"{'variant':50s} {'min us':>8s} {'median us':>10s} {'min - engine':>13s} {'error':>9s}")
    for name, v in times.items():
        v = np.array(v[skip:]) / 1e3
        print(f"{name:50s} {v.min():8.1f} {np.median(v):10.1f} {v.min() - base:13.1f} {errors.get(name, 0.0):9.1e}")


if __name__ == "__main__":
    main()
