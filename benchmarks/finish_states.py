"""Bring states saved before ``unload_sliding`` existed to what the current pipeline gives (issue 3, item 2).

``release_sliding`` now ends with :func:`beadpack.protocols.unload_sliding` whenever its rounds of
agitation leave contacts at ‖T‖ = μN.  Everything before that step is unchanged, so applying it to a
state saved by the older code gives exactly the state that the current ``prepare``/``compress_to`` would
save.  Each state of ``paths`` is loaded, finished, and written under ``--out`` with the same name
(the input is never overwritten); a JSON line reports the contacts at the limit before and after, the
equilibrium ratios after, and the relaxation steps (0 when the criteria still hold).

    python benchmarks/finish_states.py results/prep4000 --pattern "*kPa.h5" --out results/prep4000_finished
"""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path

from beadpack.engine.cell import CellControl
from beadpack.engine.equilibrium import equilibrium_report
from beadpack.engine.network import sliding_count
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.sliding import unload_sliding


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="+")
    ap.add_argument("--pattern", default="*.h5")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    for a in map(Path, args.paths):
        files += sorted(a.glob(args.pattern)) if a.is_dir() else [a]
    for f in files:
        dest = out / f.name
        if dest.resolve() == f.resolve():
            raise SystemExit(f"--out {out} holds the input {f}: choose another folder")
        p = load_packing(f)
        # the stress target of the run that made the state: the integrator's record (or, in states saved
        # before it existed, meta["_cell_control"])
        ctl = (p.integrator or {}).get("control") or p.meta.get("_cell_control") or []
        ctl = dict(ast.literal_eval(ctl) if isinstance(ctl, str) else ctl)
        pressure = float(ctl["stress"][0]) if "stress" in ctl else float(p.stress().trace() / 3.0)
        before = sliding_count(p.contacts(), p.law.mu)
        steps = 0
        if before:
            steps = unload_sliding(p, pressure).steps
        eq = equilibrium_report(p, CellControl.isotropic(pressure))
        save_packing(p, dest)
        row = {
            "state": f.name,
            "at_limit_before": before,
            "at_limit_after": sliding_count(p.contacts(), p.law.mu),
            "relax_steps": steps,
            "equilibrated": eq.ok,
            "ratios": {k: round(v, 3) for k, v in eq.ratios.items()},
        }
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
