"""Issue #17, items 1 and 2: which equilibrium criterion ends each stage, traced every 500 steps.

Runs ``prepare(SERIES, n, seed)``, or with ``--state FILE --pressure P`` one pressure step of a cycle
(``compress_to`` with the campaign's I = 1e-4 and Cundall 0.7), with the stages' progress lines logged at every
criteria check (500 steps).  Prints, per stage, its steps and, for each criterion (force, torque, stress,
kinetic), the last packing step at which it failed and the share of the stage's checks it failed.
``--cell-damping`` replaces ζ_c of every isotropic cell (default 1, critical), and ``--release-rounds`` and
``--release-max-steps`` the ``rounds`` (6) and ``max_steps`` (100 000) of the pressure step's
``release_sliding``: experiments, not options of the recipes.  The state's Φ, z*, x₀, B and G are printed after.

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/criteria_trace.py --series A --n 1000 --seed 1
    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/criteria_trace.py --series A --n 1000 --seed 1 \\
        --cell-damping 0.3
    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/criteria_trace.py \\
        --state RESULTS/states/A/s01/L16.h5 --pressure 10kPa

``--cycle`` (with ``--state``, the prepared state) runs instead the campaign's whole cycle, half-decades from
the state's pressure to 100 MPa and back, and prints each level's steps and state (Φ, z*, x₀, B, G), to set
against the campaign's own ``results.csv``.
"""

from __future__ import annotations

import argparse
import logging
import math
import re
import time

import beadpack.engine.cell as cell
import beadpack.protocols.compression as compression
import beadpack.protocols.stages as stages
from beadpack.core.units import parse_pressure
from beadpack.elastic.moduli import moduli
from beadpack.io.hdf5 import load_packing
from beadpack.protocols.series import prepare
from beadpack.structure.microstructure import analyse

LINE = re.compile(r"\[(?P<stage>[^\]]+)\] step (?P<step>\d+): .*?(?P<ok>not equilibrated|equilibrated): (?P<rest>.*)")
CRIT = re.compile(r"(force|torque|stress|kinetic) \S+ \((\S+)x tol\)")


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__()
        self.rows: list[tuple[str, int, dict]] = []

    def emit(self, record: logging.LogRecord) -> None:
        m = LINE.match(record.getMessage())
        if m:
            ratios = {k: float(v) for k, v in CRIT.findall(m["rest"])}
            self.rows.append((m["stage"], int(m["step"]), ratios))


def run_cycle(p, what: str) -> None:
    """The campaign's cycle (half-decades to 100 MPa and back), one line per level."""
    p0 = float(round(p.pressure()))
    k_top = round(2 * math.log10(1e8 / p0))
    levels = [p0 * 10 ** (k / 2) for k in [*range(1, k_top + 1), *range(k_top - 1, -1, -1)]]
    print(what)
    total, t0 = 0, time.perf_counter()
    for lvl, P in enumerate(levels, start=1):
        n0 = len(p.meta.get("stages", []))
        compression.compress_to(p, P, inertia=1e-4, cundall=0.7, max_steps=5_000_000)
        steps = sum(int(s["steps"]) for s in p.meta["stages"][n0:])
        total += steps
        a, m = analyse(p), moduli(p)
        print(f"  L{lvl:02d} P {P:10.4g} Pa: {steps:>7} steps; Φ {p.phi:.4f}, z* {a['z_star']:.3f}, "
              f"x0 {a['x0']:.4f}, B {m.B:.4g} Pa, G {m.G:.4g} Pa", flush=True)  # fmt: skip
    print(f"  total {total} steps, {time.perf_counter() - t0:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--series", default="A")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cell-damping", type=float, default=None)
    ap.add_argument("--release-rounds", type=int, default=None)
    ap.add_argument("--release-max-steps", type=int, default=None)
    ap.add_argument("--state", help="a saved state: trace one pressure step from it instead of a preparation")
    ap.add_argument("--pressure", help="the pressure step's target (with --state)")
    ap.add_argument("--cycle", action="store_true", help="the whole cycle from --state (to 100 MPa and back)")
    args = ap.parse_args()
    if args.cell_damping is not None:
        iso = cell.CellControl.isotropic.__func__

        def damped(cls, pressure, inertia=1e-4, **kw):
            kw.setdefault("cell_damping", args.cell_damping)
            return iso(cls, pressure, inertia, **kw)

        cell.CellControl.isotropic = classmethod(damped)
    release = {k: v for k, v in (("rounds", args.release_rounds), ("max_steps", args.release_max_steps)) if v}
    if release:
        original = compression.release_sliding

        def release_sliding(p, pressure, **kw):
            return original(p, pressure, **{**kw, **release})

        compression.release_sliding = release_sliding
    stages.PROGRESS_SECONDS = 0.0  # a progress line at every criteria check
    col = _Collect()
    log = logging.getLogger("beadpack")
    log.setLevel(logging.INFO)
    log.addHandler(col)
    damping = args.cell_damping if args.cell_damping is not None else "default (1)"
    t = time.perf_counter()
    if args.state and args.cycle:
        run_cycle(load_packing(args.state), what=f"{args.state}, release {release or 'default'}")
        return
    if args.state:
        if not args.pressure:
            raise SystemExit("error: --state needs --pressure")
        p = load_packing(args.state)
        n_before = len(p.meta.get("stages", []))
        compression.compress_to(p, parse_pressure(args.pressure), inertia=1e-4, cundall=0.7, max_steps=5_000_000)
        stage_list = p.meta["stages"][n_before:]
        what = f"{args.state} to {args.pressure}"
    else:
        p = prepare(args.series, n=args.n, seed=args.seed)
        stage_list = p.meta["stages"]
        what = f"series {args.series}, n = {args.n}, seed {args.seed}"
    print(f"{what}, cell damping {damping}, release {release or 'default'}: {time.perf_counter() - t:.0f} s")
    pending = list(col.rows)
    for s in stage_list:
        # a stage's checks are the next ones logged under its name, one per 500 steps (rounds share a name)
        k = max(-(-int(s["steps"]) // 500), 1)
        rows = [r for r in pending if r[0] == s["name"]][:k]
        pending = [r for r in pending if not any(r is x for x in rows)]
        parts = []
        for k in ("force", "torque", "stress", "kinetic"):
            fails = [step for _, step, ratio in rows if ratio.get(k, 0.0) > 1.0]
            if fails:
                share = 100 * len(fails) / len(rows)
                parts.append(f"{k} last failed at packing step {fails[-1]} ({share:.0f} % of checks)")
        print(f"  {s['name']:<28} {s['steps']:>8} steps, converged {s['converged']}; " + ("; ".join(parts) or "—"))
    print(f"  total {sum(int(s['steps']) for s in stage_list)} steps")
    a, m = analyse(p), moduli(p)
    print(f"  state: Φ {p.phi:.4f}, z* {a['z_star']:.3f}, x0 {a['x0']:.4f}, B {m.B:.4g} Pa, G {m.G:.4g} Pa")


if __name__ == "__main__":
    main()
