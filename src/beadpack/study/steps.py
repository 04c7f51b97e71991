"""TODO docstring (campaign)."""

from __future__ import annotations

import datetime as _dt
import hashlib
import inspect
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from beadpack.core.errors import BeadpackError
from beadpack.experiments.triaxial_output import write_outputs
from beadpack.study.spec import _FALLBACK, _STATE_KINDS, CampaignError, _protocol_function, _resolve, _triaxial_function

_CODE: str | None = None


# ---------------------------------------------------------------------------
# one step (runs in a worker)
# ---------------------------------------------------------------------------


def _limit_threads() -> int | None:
    """One numba thread for this step (the pool already uses every core); returns the previous count.

    Only ``numba.set_num_threads`` is used: changing ``NUMBA_NUM_THREADS`` in the
    environment of a process whose numba threads are running makes numba refuse
    to reload its configuration.
    """
    try:
        import numba

        prev = numba.get_num_threads()
        numba.set_num_threads(1)
        return prev
    except (ImportError, ValueError):  # pragma: no cover - numba is a dependency
        return None


def _worker_init() -> None:
    _limit_threads()


def _call_with_supported(fn: Callable, *args, **kw):
    """Call ``fn`` with the keyword arguments it accepts (the lead's protocols may take fewer)."""
    params = inspect.signature(fn).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        kw = {k: v for k, v in kw.items() if k in params}
    return fn(*args, **kw)


def _report_dict(rep: Any) -> dict | None:
    if rep is None:
        return None
    if hasattr(rep, "to_dict"):
        return rep.to_dict()
    return dict(rep) if isinstance(rep, dict) else {"value": str(rep)}


def _prepare(task: dict):
    """Preparation: ``protocols.prepare(series, n, pressure, seed=...)`` or the fallback recipes."""
    from beadpack.engine.contact_law import ContactLaw
    from beadpack.protocols.gas import compress_gas
    from beadpack.protocols.stages import GAS_INERTIA

    spec, po = task["spec"], task["spec"]["protocol"]
    series, P = task["series"], task["P_target"]
    prepare = _resolve(po["prepare"]) if po.get("prepare") else _protocol_function("prepare")
    if prepare is not None:
        out = _call_with_supported(
            prepare, series, spec["n"], P, seed=task["seed"], inertia=po["inertia"], gas_inertia=po["gas_inertia"],
            cundall=po["cundall"], max_steps=po["max_steps"], phi0=po["phi0"],
        )  # fmt: skip
        p, rep = out if isinstance(out, tuple) else (out, None)
        if rep is None and p.meta.get("stages"):
            rep = p.meta["stages"][-1]  # the last stage's report (StageReport.to_dict) as logged by protocols
        how = po.get("prepare") or "protocols.prepare"
    else:
        mu0, mu1 = _FALLBACK[series]
        p, rep = compress_gas(
            spec["n"], P, seed=task["seed"], mu=mu0, phi0=po["phi0"], inertia=po["gas_inertia"] or GAS_INERTIA,
            cundall=po["cundall"], max_steps=po["max_steps"],
        )  # fmt: skip
        if mu1 != mu0:
            p.law = ContactLaw(mu=mu1, zeta=p.law.zeta)
        how = f"fallback compress_gas(mu={mu0}) then mu={mu1}"
    p.meta["series"] = series
    return p, {"method": how, "report": _report_dict(rep)}


def _compress(p, task: dict) -> dict:
    """Pressure level: ``protocols.compress_to(p, P)`` or the fallback isotropic equilibration."""
    from beadpack.engine.cell import CellControl
    from beadpack.protocols.stages import equilibrate

    po, P = task["spec"]["protocol"], task["P_target"]
    compress_to = _protocol_function("compress_to")
    if compress_to is not None:
        rep = _call_with_supported(
            compress_to, p, P, inertia=po["inertia"], cundall=po["cundall"], max_steps=po["max_steps"]
        )
        if isinstance(rep, tuple):
            rep = rep[-1]
        how = "protocols.compress_to"
    else:
        rep = equilibrate(
            p, CellControl.isotropic(P, inertia=po["inertia"]), name=f"level P={P:g}", cundall=po["cundall"],
            max_steps=po["max_steps"],
        )  # fmt: skip
        how = "fallback equilibrate(isotropic)"
    return {"method": how, "report": _report_dict(rep)}


def _measure(p, task: dict, out_dir: Path) -> dict:
    kind, spec = task["kind"], task["spec"]
    if kind == "analyse":
        from beadpack.structure.microstructure import analyse

        return analyse(p, series=task["series"])
    if kind in ("moduli", "moduli_frictionless"):
        from beadpack.elastic.moduli import moduli

        opts = dict(spec["measure"]["moduli"]["options"])
        return moduli(p, frictionless=(kind == "moduli_frictionless"), **opts).to_dict()
    if kind == "triaxial":
        fn = _triaxial_function()
        if fn is None:
            raise CampaignError("beadpack.triaxial is not importable in this worker")
        opts = dict(spec["measure"]["triaxial"]["options"])
        tdir = out_dir / "triaxial" / f"{task['series']}_s{task['sample']:02d}_L{task['level']:02d}"
        tdir.mkdir(parents=True, exist_ok=True)
        res = _call_with_supported(fn, p.copy(), out_dir=tdir, **opts)

        if not isinstance(res, dict):
            write_outputs(res, tdir)  # the triaxial module's own table, record and figure
        return _report_dict(res) or {}
    raise CampaignError(f"unknown step kind {kind!r}")  # pragma: no cover


def _execute_step(task: dict, out_dir: Path) -> dict:
    """Do one step's work; returns its record (without writing it)."""
    from beadpack.io.hdf5 import load_packing, save_packing

    kind = task["kind"]
    rec: dict[str, Any] = {k: task[k] for k in ("id", "kind", "series", "sample", "seed", "level", "P_target")}
    rec["branch"] = task["branch"]
    if kind == "prep":
        p, info = _prepare(task)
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
                    rec["result"] = None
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
    global _CODE
    if _CODE is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for f in sorted(root.rglob("*.py")):
            h.update(str(f.relative_to(root)).encode() + b"\0" + f.read_bytes())
        _CODE = h.hexdigest()
    return _CODE


def _run_step(task: dict, out_dir: str) -> dict:
    """Worker entry point: run one step, checkpoint it (state, then record), return the record."""
    from beadpack.io.atomic import atomic_write_json

    prev = _limit_threads()
    out = Path(out_dir)
    t0 = time.perf_counter()
    try:
        rec = _execute_step(task, out)
    finally:
        if prev is not None:
            import numba

            numba.set_num_threads(prev)
    rec["seconds"] = time.perf_counter() - t0
    rec["host"] = os.uname().nodename if hasattr(os, "uname") else ""
    rec["code"] = code_fingerprint()
    rec["finished"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    path = out / task["record"]
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, rec)
    return rec
