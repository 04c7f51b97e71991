"""One step of a campaign, as a worker runs it: the preparation, a pressure level or a measurement.

:func:`_run_step` is the entry point the executors submit (a plain function of a JSON-able task
dict and the output folder, so it pickles to a process pool or a Dask worker).  It does the
step's work (:func:`_execute_step`) and checkpoints it atomically: for the preparation and the
pressure steps the state first (``states/…/LNN.h5``), then the record (``steps/…/LNN_kind.json``),
which marks the step done.  The spec's keys reach the functions as keyword arguments exactly
(:func:`beadpack.study.spec.protocol_kwargs`, :func:`beadpack.study.spec.moduli_kwargs`): nothing
is filtered here, a key that cannot be applied was refused when the spec was read.

Each step runs numba on one thread (the pool already gives every core a worker).  A failed
measurement (a :class:`~beadpack.core.errors.BeadpackError` of the moduli, the triaxial test or a
stress path) is recorded as data, with its error, and the chain goes on; any other failure fails the
step.  A stress-path step (``path_NAME``) runs :func:`beadpack.experiments.path.run_path` on its level's
state into ``paths/NAME/SERIES_sNN_LNN/``; a rerun of a killed one resumes after its last finished stop.
"""

from __future__ import annotations

import datetime as _dt
import os
import time
import warnings
from pathlib import Path
from typing import Any

from beadpack.core.errors import BeadpackError
from beadpack.core.threads import at_most_threads
from beadpack.core.version import sources_digest
from beadpack.study.spec import (
    _STATE_KINDS,
    COMPRESS_TO,
    DEFAULT_PREPARE,
    CampaignError,
    is_path_kind,
    moduli_kwargs,
    path_kind,
    protocol_kwargs,
    resolve_function,
    triaxial_kind,
)


def _report_dict(rep: Any) -> dict | None:
    if rep is None:
        return None
    if hasattr(rep, "to_dict"):
        return rep.to_dict()
    return dict(rep) if isinstance(rep, dict) else {"value": str(rep)}


#: seconds between two partial states of a long step (the gas compression): what a kill loses at most
PARTIAL_SECONDS = 300.0


def partial_path(task: dict) -> str:
    """Where a long step keeps its partial state, relative to the output folder: ``partial/SERIES/sNN/...h5``."""
    return f"partial/{task['id']}.h5"


def _jammed_gas(task: dict, out_dir: Path):
    """A sample's shared jammed gas (:func:`beadpack.protocols.series.jammed_gas`, the protocol keys of
    ``prepare``), from which the preparations of A, A0 and C of that sample start.

    Every :data:`PARTIAL_SECONDS` the compression saves a partial state (:func:`partial_path`, atomic); a
    rerun of a killed step continues from it, to the same state bit for bit, and the finished step
    removes it."""
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.protocols.series import jammed_gas

    spec, po = task["spec"], task["spec"]["protocol"]
    kwargs = protocol_kwargs(po, "prepare")
    part = out_dir / partial_path(task)
    resume = load_packing(part) if part.is_file() else None
    last = [time.perf_counter()]

    def snapshot(q) -> None:
        if time.perf_counter() - last[0] >= PARTIAL_SECONDS:
            part.parent.mkdir(parents=True, exist_ok=True)
            save_packing(q, part)
            last[0] = time.perf_counter()

    p = jammed_gas(task["series"], spec["n"], task["P_target"], seed=task["seed"], snapshot=snapshot,
                   resume=resume, **kwargs)  # fmt: skip
    stages = p.meta.get("stages") or []
    return p, {"method": "beadpack.protocols.series:jammed_gas", "options": kwargs,
               "report": stages[-1] if stages else None, "continued_from": resume is not None,
               "steps_total": sum(int(s.get("steps", 0)) for s in stages)}  # fmt: skip


def _checkpointed_gas(task: dict, out_dir: Path):
    """(gas, continued from a partial state): the jammed gas of an A, A0 or C preparation that shares it
    with no other step, computed inside the step with partial states (as in a ``gas`` step); None where
    the preparation has no such stage (other series, or a spec's own ``protocol.prepare``).

    The preparation then starts from it (``prepare(gas=)``), which gives the same state bit for bit as
    a preparation from scratch (tests/test_protocols.py), so a killed A preparation of a campaign
    without A0 or C resumes after its last partial state instead of from the start."""
    from beadpack.protocols.series import SHARED_GAS

    ref = task["spec"]["protocol"].get("prepare") or DEFAULT_PREPARE
    if task["state_in"] or ref != DEFAULT_PREPARE or task["series"] not in SHARED_GAS:
        return None, False
    gas, info = _jammed_gas(task, out_dir)
    return gas, info["continued_from"]


def _prepare(task: dict, gas=None, *, own_gas: bool = False):
    """Preparation: ``prepare(series, n, pressure, seed=..., **protocol keys)``, the built-in
    :func:`beadpack.protocols.series.prepare` (from the sample's jammed ``gas`` when the plan shares one)
    or the spec's ``protocol.prepare``.  ``own_gas``: ``gas`` was computed by this step
    (:func:`_checkpointed_gas`), so its stages count in this step's cost."""
    from beadpack.engine.state import Packing

    spec, po = task["spec"], task["spec"]["protocol"]
    ref = po.get("prepare") or DEFAULT_PREPARE
    prepare = resolve_function(ref)
    kwargs = protocol_kwargs(po, "prepare")
    if gas is not None:
        kwargs = {**kwargs, "gas": gas}
    p = prepare(task["series"], spec["n"], task["P_target"], seed=task["seed"], **kwargs)
    kwargs.pop("gas", None)
    gas_stages = len(gas.meta.get("stages") or []) if gas is not None and not own_gas else 0
    if not isinstance(p, Packing):
        raise CampaignError(f"protocol.prepare = {ref!r} returned a {type(p).__name__}, not a Packing")
    stages = p.meta.get("stages") or []
    p.meta["series"] = task["series"]
    own = stages[gas_stages:]  # the stages of the shared gas are counted in its own step
    return p, {
        "method": ref, "options": kwargs, "parameters": p.meta.get("prepare"),
        # the last stage's report (StageReport.to_dict, as the protocols log it) and the cost of all stages
        "report": stages[-1] if stages else None, "steps_total": sum(int(s.get("steps", 0)) for s in own),
        "gas": task["state_in"],
    }  # fmt: skip


def _compress(p, task: dict) -> dict:
    """Pressure level: ``compress_to(p, P, **protocol keys)`` (quasistatic change, then equilibrium)."""
    po = task["spec"]["protocol"]
    kwargs = protocol_kwargs(po, "compress_to")
    rep = resolve_function(COMPRESS_TO)(p, task["P_target"], **kwargs)
    return {"method": COMPRESS_TO, "options": kwargs, "report": _report_dict(rep)}


def _measure(p, task: dict, out_dir: Path) -> dict:
    kind, spec = task["kind"], task["spec"]
    if kind == "analyse":
        from beadpack.structure.microstructure import analyse

        return analyse(p, series=task["series"])
    if kind in ("moduli", "moduli_frictionless"):
        from beadpack.elastic.moduli import moduli

        kw = moduli_kwargs(spec["measure"]["moduli"]["options"], frictionless=(kind == "moduli_frictionless"))
        return moduli(p, **kw).to_dict()
    if kind.startswith("triaxial"):
        from beadpack.experiments.triaxial import triaxial_test
        from beadpack.experiments.triaxial_output import write_outputs

        prog = next(g for g in spec["measure"]["triaxial"] if triaxial_kind(g) == kind)
        tdir = out_dir / "triaxial" / prog["name"] / f"{task['series']}_s{task['sample']:02d}_L{task['level']:02d}"
        res = triaxial_test(p, **dict(prog["options"]))
        write_outputs(res, tdir)  # the triaxial module's own table, record and figure
        return res.to_dict()
    if is_path_kind(kind):
        from beadpack.experiments.path import PathOptions, run_path

        prog = next(g for g in spec["measure"].get("path") or () if path_kind(g) == kind)
        # the level's state is only read; run_path resumes in its folder after the last finished stop
        folder = out_dir / path_folder(task)
        folder.parent.mkdir(parents=True, exist_ok=True)  # run_path makes the folder, not its parents
        run_path(out_dir / task["state_in"], folder, PathOptions(**prog["options"]))
        return path_result(out_dir, task)
    raise CampaignError(f"unknown step kind {kind!r}")  # pragma: no cover


def path_folder(task: dict) -> str:
    """The folder of a stress-path step, relative to the output folder: ``paths/NAME/SERIES_sNN_LNN``."""
    name = task["kind"].removeprefix("path_")
    return f"paths/{name}/{task['series']}_s{task['sample']:02d}_L{task['level']:02d}"


def path_result(out_dir: Path, task: dict) -> dict:
    """The record of a stress-path step: its folder and its finished stops, in order.

    Each stop is the row of ``path.csv`` (:meth:`~beadpack.experiments.path.PathStop.to_row`) with the 6×6
    ``C``, the ``fabric`` and the analysis's ``z_star`` and ``x0``, read from ``stop_KK.json``; the stops
    finished before a failure are kept.
    """
    import dataclasses
    import itertools
    import json

    from beadpack.experiments.path import PathStop

    folder = path_folder(task)
    where = Path(out_dir) / folder
    fields = {f.name for f in dataclasses.fields(PathStop)}
    stops = []
    for k in itertools.count():
        try:
            rec = json.loads((where / f"stop_{k:02d}.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            break
        if not isinstance(rec, dict) or not (where / str(rec.get("state"))).is_file():
            break
        stop = PathStop(**{key: v for key, v in rec.items() if key in fields})
        ana = rec.get("analysis") or {}
        stops.append({**stop.to_row(), "C": stop.C, "fabric": stop.fabric, "z_star": ana.get("z_star"),
                      "x0": ana.get("x0")})  # fmt: skip
    return {"folder": folder, "stops": stops}


def _execute_step(task: dict, out_dir: Path) -> dict:
    """Do one step's work; returns its record (without writing it)."""
    from beadpack.io.hdf5 import load_packing, save_packing

    kind = task["kind"]
    rec: dict[str, Any] = {k: task[k] for k in ("id", "kind", "series", "sample", "seed", "level", "P_target")}
    rec["branch"] = task["branch"]
    if kind == "gas":
        p, info = _jammed_gas(task, out_dir)
        rec.update(info)
    elif kind == "prep":
        if task["state_in"]:
            p, info = _prepare(task, load_packing(out_dir / task["state_in"]))
        else:
            gas, continued = _checkpointed_gas(task, out_dir)
            p, info = _prepare(task, gas, own_gas=gas is not None)
            if gas is not None:
                info["continued_from"] = continued
        rec.update(info)
    else:
        p = load_packing(out_dir / task["state_in"])
        if kind == "pressure":
            rec.update(_compress(p, task))
        else:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    rec["result"] = _measure(p, task, out_dir)
                except BeadpackError as exc:  # a failed measurement is data, not a dead chain
                    rec["result"] = path_result(out_dir, task) if is_path_kind(kind) else None
                    rec["error"] = f"{type(exc).__name__}: {exc}"
            rec["warnings"] = [str(w.message) for w in caught]
    if kind in _STATE_KINDS:
        (out_dir / task["state_out"]).parent.mkdir(parents=True, exist_ok=True)
        p.meta["campaign_step"] = task["id"]
        p.meta["campaign_pressure"] = task["P_target"]
        save_packing(p, out_dir / task["state_out"], extra={"campaign_step": task["id"], "P_target": task["P_target"]})
        rec["state"] = task["state_out"]
        rec["phi"] = float(p.phi)
    return rec


def code_fingerprint() -> str:
    """SHA-256 of beadpack's Python sources: which engine computed a step (kept in every record)."""
    return sources_digest()


def _run_step(task: dict, out_dir: str) -> dict:
    """Worker entry point: run one step, checkpoint it (state, then record), return the record."""
    from beadpack.io.atomic import atomic_write_json

    out = Path(out_dir)
    t0 = time.perf_counter()
    with at_most_threads(1):  # one numba thread per step: the pool already uses every core
        rec = _execute_step(task, out)
    rec["seconds"] = time.perf_counter() - t0
    rec["host"] = os.uname().nodename if hasattr(os, "uname") else ""
    rec["code"] = code_fingerprint()
    rec["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    path = out / task["record"]
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, rec)
    (out / partial_path(task)).unlink(missing_ok=True)  # the step is done: its partial state is spent
    return rec
