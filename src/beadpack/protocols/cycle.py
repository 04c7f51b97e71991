"""TODO docstring (protocols)."""

from __future__ import annotations

import math

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_range
from beadpack.protocols.compression import compress_to
from beadpack.protocols.stages import FAST_CUNDALL, QUASISTATIC_INERTIA

# ---------------------------------------------------------------------------
# pressure cycles with resumable, per-level outputs
# ---------------------------------------------------------------------------


def run_cycle(
    state_path,
    levels: list[float],
    out_dir,
    *,
    inertia: float = QUASISTATIC_INERTIA,
    cundall: float = FAST_CUNDALL,
    progress: bool = False,
    analyse_each: bool = True,
) -> list[dict]:
    """Quasistatic path through ``levels`` (Pa) from the state in ``state_path``.

    Each level is saved as ``out_dir/level_KK_<P>.h5`` and as a row of
    ``out_dir/results.csv`` (one row per level with the analysis record, the wall
    time, steps and the inertia number reached).  A killed run, restarted with
    the same arguments, resumes after the last saved level.  A folder that holds
    the levels of another run (other source state or other levels) is refused.
    """
    import json
    from pathlib import Path

    import pandas as pd

    from beadpack.core.errors import StateFileError
    from beadpack.io.atomic import atomic_write_json, atomic_write_text
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.structure.microstructure import analyse

    if not levels:
        raise ParameterError("levels = [] must hold at least one pressure")
    for k, lv in enumerate(levels):
        check_range(f"levels[{k}]", lv, 0.0, math.inf, low_open=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    spec = {"source": str(Path(state_path).resolve()), "levels": [float(x) for x in levels], "inertia": inertia,
            "cundall": cundall}  # fmt: skip
    spec_file = out / "cycle.json"
    if spec_file.exists():
        old = json.loads(spec_file.read_text())
        if old != spec:
            raise StateFileError(
                f"{out} holds the levels of another run ({old['source']}, {len(old['levels'])} levels); "
                "choose another output folder"
            )
    else:
        atomic_write_json(spec_file, spec)
    rows: list[dict] = []
    done_file = out / "results.csv"
    if done_file.exists():
        rows = pd.read_csv(done_file).to_dict("records")
    p = None
    if rows:
        last = rows[-1]
        p = load_packing(out / last["state"])
        if progress:
            print(f"resuming after level {len(rows)} ({last['target_pressure']:g} Pa)", flush=True)
    else:
        p = load_packing(state_path)
    for k in range(len(rows), len(levels)):
        lv = levels[k]
        rep = compress_to(p, lv, inertia=inertia, cundall=cundall, progress=progress)
        name = f"level_{k:02d}_{lv:.6g}Pa.h5"
        save_packing(p, out / name, extra={"cycle": spec, "level": k})
        row = {"level": k, "target_pressure": lv, "state": name, "steps": rep.steps, "seconds": rep.seconds,
               "converged": rep.converged, "inertia_max": rep.inertia_max}  # fmt: skip
        if analyse_each:
            rec = analyse(p)
            row.update({kk: v for kk, v in rec.items() if isinstance(v, (int, float, str)) or v is None})
        rows.append(row)
        atomic_write_text(done_file, pd.DataFrame(rows).to_csv(index=False))
        if progress:
            print(f"level {k}: {lv:g} Pa, {rep.steps} steps, {rep.seconds:.1f} s, converged {rep.converged}",
                  flush=True)  # fmt: skip
    return rows
