"""Pressure cycles with resumable, per-level outputs (paper II): ``beadpack cycle STATE -o DIR``."""

from __future__ import annotations

import logging
import math

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_output_path, check_range
from beadpack.io.atomic import remove_stale_temporaries
from beadpack.protocols.compression import compress_to
from beadpack.protocols.stages import FAST_CUNDALL, QUASISTATIC_INERTIA

log = logging.getLogger(__name__)

#: the files of a cycle folder besides the level states
SPEC_NAME = "cycle.json"
RESULTS_NAME = "results.csv"
LEVEL_GLOB = "level_*Pa.h5"


def _read_spec(spec_file):
    """The spec stored in ``cycle.json``, or None if it is missing or unreadable."""
    import json

    try:
        old = json.loads(spec_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return old if isinstance(old, dict) else None


def _finished_rows(done_file) -> list[dict]:
    import pandas as pd

    if not done_file.is_file():
        return []
    try:
        return pd.read_csv(done_file).to_dict("records")
    except (OSError, ValueError):  # empty or damaged: no finished level to trust
        return []


def run_cycle(
    state_path,
    levels: list[float],
    out_dir,
    *,
    inertia: float = QUASISTATIC_INERTIA,
    cundall: float = FAST_CUNDALL,
    analyse_each: bool = True,
    force: bool = False,
) -> list[dict]:
    """Quasistatic path through ``levels`` (Pa) from the state in ``state_path``.

    Each level is saved as ``out_dir/level_KK_<P>.h5`` and as a row of
    ``out_dir/results.csv`` (one row per level with the analysis record, the wall
    time, steps and the inertia number reached).  A killed run, restarted with
    the same arguments, resumes after the last saved level.  A folder that holds
    finished levels of another run (other source state or other levels) is refused
    unless ``force`` (then that run's levels and table are removed and the cycle
    starts over); a folder whose ``cycle.json`` has no finished level yet is simply
    started over.  A non-empty folder that holds no cycle is refused unless ``force``.

    Everything is checked before anything is written: the levels, ``inertia`` and
    ``cundall``, the source state (it is loaded) and the output folder.  Progress
    goes to the ``beadpack.protocols.cycle`` logger (INFO).
    """
    from pathlib import Path

    import pandas as pd

    from beadpack.core.errors import StateFileError
    from beadpack.io.atomic import atomic_write_json, atomic_write_text
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.structure.microstructure import analyse

    # ---- checks, before anything is written ----
    try:
        levels = list(levels)
    except TypeError:
        raise ParameterError(f"levels = {levels} must be a list of pressures") from None
    if not levels:
        raise ParameterError("levels = [] must hold at least one pressure")
    for k, lv in enumerate(levels):
        check_range(f"levels[{k}]", lv, 0.0, math.inf, low_open=True)
    levels = [float(x) for x in levels]
    check_range("inertia", inertia, 0.0, math.inf, low_open=True)
    check_range("cundall", cundall, 0.0, 1.0, high_open=True)
    source = load_packing(state_path)  # a missing, foreign or damaged state fails here
    out = check_output_path(out_dir, kind="dir", resume=True, force=force, name="output")
    spec = {"source": str(Path(state_path).resolve()), "levels": levels, "inertia": inertia, "cundall": cundall}
    spec_file = out / SPEC_NAME
    done_file = out / RESULTS_NAME
    rows: list[dict] = []
    start_over = False
    if out.is_dir():
        old = _read_spec(spec_file) if spec_file.exists() else None
        rows = _finished_rows(done_file) if old is not None else []
        if old is None and any(f for f in out.iterdir() if ".tmp-" not in f.name):
            if not force:
                what = "a damaged cycle.json" if spec_file.exists() else "no cycle (no cycle.json)"
                raise ParameterError(
                    f"output = {out} is not empty and holds {what}; choose another folder (or use --force)"
                )
            start_over = True
        elif old is not None and old != spec:
            if rows and not force:
                src = old.get("source", "?")
                n_old = len(old.get("levels", ())) if isinstance(old.get("levels"), list) else "?"
                raise StateFileError(
                    f"{out} holds the levels of another run ({src}, {n_old} levels, {len(rows)} finished); "
                    "choose another output folder (or use --force to start over)"
                )
            start_over = True
        if start_over:
            rows = []

    # ---- writing starts here ----
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out, recursive=False)
    if start_over:
        for f in (done_file, *out.glob(LEVEL_GLOB)):
            f.unlink(missing_ok=True)
        log.info("starting over in %s (it held another cycle with no level to keep)", out)
    if not spec_file.exists() or start_over or _read_spec(spec_file) != spec:
        atomic_write_json(spec_file, spec)
    p = source
    if rows:
        last = rows[-1]
        p = load_packing(out / last["state"])
        log.info("resuming after level %s (%g Pa): %d of %d levels done", last["level"], last["target_pressure"],
                 len(rows), len(levels))  # fmt: skip
    for k in range(len(rows), len(levels)):
        lv = levels[k]
        rep = compress_to(p, lv, inertia=inertia, cundall=cundall)
        name = f"level_{k:02d}_{lv:.6g}Pa.h5"
        save_packing(p, out / name, extra={"cycle": spec, "level": k})
        row = {"level": k, "target_pressure": lv, "state": name, "steps": rep.steps, "seconds": rep.seconds,
               "converged": rep.converged, "inertia_max": rep.inertia_max}  # fmt: skip
        if analyse_each:
            rec = analyse(p)
            row.update({kk: v for kk, v in rec.items() if isinstance(v, (int, float, str)) or v is None})
        rows.append(row)
        atomic_write_text(done_file, pd.DataFrame(rows).to_csv(index=False))
        log.info("level %d: %g Pa, %d steps, %.1f s, converged %s", k, lv, rep.steps, rep.seconds, rep.converged)
    return rows
