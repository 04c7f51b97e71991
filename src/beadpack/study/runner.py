"""Campaigns: series × samples × pressure levels as resumable task chains (the paper's study, §III–VI).

A campaign is described once in a TOML file (:func:`beadpack.study.spec.load_spec`, format in
``docs/campaigns.md``) and run by :func:`run_campaign`.  Every sample's path is a
chain of steps (:func:`beadpack.study.plan.build_plan`)::

    L00_prep → L01_pressure → L01_analyse, L01_moduli[, L01_moduli_frictionless, L01_triaxial]
             → L02_pressure → ...

A measurement step only reads its level's state, so it runs beside the next
pressure step.  Steps run in a local process pool (one worker per core,
numba limited to one thread each), in-process (``workers=0``), or on a
dask.distributed cluster (``scheduler="tcp://HOST:PORT"``); see
:mod:`beadpack.study.executors` (pool workers die with this process).  Each finished step
is checkpointed atomically: the state (HDF5, :func:`beadpack.io.hdf5.save_packing`)
first, then the step record (JSON), which marks the step done.  A rerun of the
same spec skips every step with a record (:func:`beadpack.study.archive.done_steps`; a state
that no unfinished step reads may be gone, as in an archive,
:func:`~beadpack.study.archive.archive_campaign`); a changed spec is refused unless
``new_output=True``.  One run at a time holds an output folder (a lock on
``campaign.lock``), and each run first removes the temporary files that killed writers left
anywhere in it.  The results are one tidy table (a row per sample, level and
moduli variant) and a summary (mean and s.d. over samples), as Parquet and CSV
(:mod:`beadpack.study.tables`).

Everything a run logs goes to ``OUTPUT/campaign.log`` and to the ``beadpack.study.runner``
logger (INFO).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import os
import time
import traceback
import warnings
from pathlib import Path
from typing import Any

from beadpack.core.errors import ParameterError
from beadpack.core.validate import check_grain_count, check_output_path
from beadpack.study.archive import done_steps
from beadpack.study.executors import _make_executor, check_executor_options, oversubscription
from beadpack.study.plan import _sample_dir, build_plan, submission_order
from beadpack.study.spec import _STATE_KINDS, CampaignError, CampaignSpec, read_spec, spec_hash
from beadpack.study.steps import _run_step, code_fingerprint
from beadpack.study.tables import write_tables

logger = logging.getLogger(__name__)

# ---------------------------------------------------------------------------
# output folder, log, resume
# ---------------------------------------------------------------------------


class _Log:
    """Appends stamped lines to ``campaign.log`` and logs them (INFO, WARNING for ``WARNING …``)."""

    def __init__(self, path: Path):
        self.path = path

    def __call__(self, msg: str) -> None:
        stamp = _dt.datetime.now().isoformat(timespec="seconds")
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(f"{stamp} {msg}\n")
        logger.log(logging.WARNING if msg.startswith(("WARNING", "FAIL")) else logging.INFO, "%s", msg)


def _is_campaign_folder(folder: Path) -> bool:
    return (folder / "campaign.json").is_file()


def _read_meta(out: Path) -> dict:
    try:
        meta = json.loads((out / "campaign.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CampaignError(
            f"output folder {out}: campaign.json cannot be read ({exc}); choose another output"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != "beadpack-campaign":
        raise CampaignError(f"output folder {out}: campaign.json is not a beadpack campaign; choose another output")
    return meta


def _next_free(folder: Path) -> Path:
    k = 2
    while (folder.parent / f"{folder.name}-{k}").exists():
        k += 1
    return folder.parent / f"{folder.name}-{k}"


def _open_output(spec: CampaignSpec, h: str, new_output: bool, spec_text: str | None) -> tuple[Path, bool]:
    """The output folder: created, or an existing one of the same spec (resume). Returns (folder, resumed)."""
    from beadpack.core.version import __version__
    from beadpack.io.atomic import atomic_write_json, atomic_write_text

    out = spec.output_path.resolve()
    if out.exists() and not out.is_dir():
        raise CampaignError(f"output {out} exists and is not a folder")
    occupied = out.is_dir() and any(out.iterdir())
    if occupied and new_output:
        out = _next_free(out)
        occupied = False
    if occupied:
        if not _is_campaign_folder(out):
            raise CampaignError(f"output folder {out} is not empty and holds no campaign; choose another output")
        old = _read_meta(out)
        if old.get("hash") != h:
            raise CampaignError(
                f"output folder {out} holds a campaign with a different spec (hash {str(old.get('hash', '?'))[:12]} "
                f"≠ {h[:12]}); rerun with --new-output to write to a new folder"
            )
        return out, True
    out.mkdir(parents=True, exist_ok=True)
    if spec_text is not None:
        atomic_write_text(out / "spec.toml", spec_text)
    meta = {
        "format": "beadpack-campaign", "version": 1, "hash": h, "spec": spec.to_dict(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"), "beadpack_version": __version__,
        "code": code_fingerprint(), "source": spec.source,
    }  # fmt: skip
    atomic_write_json(out / "campaign.json", meta)
    return out, False


class _FolderLock:
    """An exclusive lock on ``OUTPUT/campaign.lock`` for one run (released when the process dies)."""

    def __init__(self, out: Path):
        self.path = out / "campaign.lock"
        self._fd: int | None = None

    def __enter__(self) -> _FolderLock:
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise CampaignError(
                f"output folder {self.path.parent} is in use by another run of this campaign; wait for it to end "
                "(or kill it) and rerun to resume"
            ) from None
        except OSError as exc:  # a file system without locks: run unlocked, and say so
            logger.warning("cannot lock %s (%s): make sure no other run uses this folder", self.path, exc)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock
            self._fd = None


def _clean_stale(out: Path) -> int:
    """Remove the temporary files (``*.tmp-*``) that writers killed mid-write left anywhere in the
    output folder (states, steps, triaxial outputs, tables, campaign.json); returns how many."""
    from beadpack.io.atomic import remove_stale_temporaries

    return remove_stale_temporaries(out, recursive=True)


def _fmt_record(rec: dict) -> str:
    s = f"{rec['seconds']:.1f} s"
    if rec["kind"] in _STATE_KINDS:
        rep = (rec.get("report") or {}) if isinstance(rec.get("report"), dict) else {}
        eq = rep.get("equilibrium") or {}
        parts = [s, f"P_target={rec['P_target']:.4g} Pa", f"phi={rec.get('phi', float('nan')):.4f}"]
        if rep:
            parts.append(f"steps={rep.get('steps')} converged={rep.get('converged')}")
            if rep.get("inertia_max") is not None:
                parts.append(f"I_max={rep['inertia_max']:.2e}")
        if eq:
            parts.append(
                "eq: " + " ".join(f"{k}={eq[k]:.2e}" for k in ("force", "torque", "stress", "kinetic") if k in eq)
            )
            if "pressure" in eq:
                parts.append(f"P={eq['pressure']:.4g} Pa")
        parts.append(rec.get("method", ""))
        return " ".join(parts)
    res = rec.get("result") or {}
    parts = [s]
    for k in ("z_star", "x0", "B", "G", "nu"):
        if isinstance(res.get(k), int | float):
            parts.append(f"{k}={res[k]:.4g}")
    if isinstance(res.get("stops"), list) and res["stops"]:  # a stress path: its stops and the last one's state
        last = res["stops"][-1]
        parts.append(f"stops={len(res['stops'])}")
        for k in ("eps1", "q_over_p", "eps_v", "G_hh_over_G_hv"):
            if isinstance(last.get(k), int | float):
                parts.append(f"last {k}={last[k]:.4g}")
    if rec.get("error"):
        parts.append(f"ERROR {rec['error']}")
    if rec.get("warnings"):
        parts.append(f"warnings: {'; '.join(rec['warnings'])[:300]}")
    return " ".join(parts)


# ---------------------------------------------------------------------------
# the runner
# ---------------------------------------------------------------------------


def run_campaign(
    spec_path: str | os.PathLike | CampaignSpec,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    new_output: bool = False,
    progress: bool = True,
    output: str | os.PathLike | None = None,
    scheduler_timeout: float = 10.0,
) -> dict:
    """Run (or resume) a campaign; returns a summary dict.

    ``workers``: local pool size (default: the usable cores; 0 = run in this
    process).  ``scheduler``: ``tcp://HOST:PORT`` of a dask.distributed scheduler
    (the output folder must be visible to every worker at the same path).
    ``new_output``: write to a new folder (``OUTPUT-2``, ...) instead of refusing
    when the output folder holds a different spec.  ``output`` overrides the
    spec's folder.  Raises :class:`SpecError`, :class:`~beadpack.core.errors.ParameterError`
    or :class:`CampaignError` before anything is written when the spec, the options, the
    output folder or the scheduler is bad.  Memory: the local pool holds up to ``workers``
    packings of ``n`` grains at once, so ``n`` is checked against this machine's memory with
    ``workers`` copies.

    The returned dict: ``output`` (folder), ``resumed``, ``steps`` (total),
    ``skipped``, ``ran``, ``failed``, ``seconds``, ``results`` / ``summary``
    (Parquet paths), ``rows``, ``backend``.
    """
    t_start = time.perf_counter()
    spec_text = None
    if isinstance(spec_path, CampaignSpec):
        spec = spec_path
    else:
        spec, spec_text = read_spec(spec_path)
    if output is not None:
        try:
            spec = dataclasses.replace(spec, output=str(Path(output).expanduser().resolve()))
        except (OSError, RuntimeError, ValueError) as exc:
            raise ParameterError(f"output = {output} cannot be used ({exc})") from None
    pool = check_executor_options(scheduler, workers, scheduler_timeout)
    if pool:  # each local worker holds one packing at a time
        try:
            check_grain_count("n", spec.n, copies=pool)
        except ParameterError as exc:
            raise CampaignError(f"{spec.source}: {exc} (with {pool} local worker(s), a packing each)") from None
    check_output_path(spec.output_path, kind="dir", resume=True, parents=True, name="output")
    h = spec_hash(spec)
    plan = build_plan(spec)
    ex = _make_executor(scheduler, workers, scheduler_timeout)  # fails before anything is written
    busy = oversubscription(pool) if pool else None
    if busy:
        warnings.warn(busy, RuntimeWarning, stacklevel=2)
    try:
        out, resumed = _open_output(spec, h, new_output, spec_text)
        with _FolderLock(out):
            stats, n_skip = _run_locked(ex, spec, h, plan, out, resumed, progress)
    except BaseException:  # KeyboardInterrupt, a failed open: no step is left running
        ex.close(cancel=True)
        raise
    ex.close()
    if stats["failed"]:
        first = stats["failed"][0]
        _Log(out / "campaign.log")(f"END with {len(stats['failed'])} failed step(s)")
        raise CampaignError(
            f"{len(stats['failed'])} step(s) failed, first {first[0]}: {first[1]}; finished steps are checkpointed "
            f"in {out}: rerun the same command to resume (log: {out / 'campaign.log'})"
        )
    tables = write_tables(out, spec, plan)
    secs = time.perf_counter() - t_start
    _Log(out / "campaign.log")(f"END all {len(plan)} steps done ({n_skip} skipped, {stats['ran']} run) in "
                               f"{secs:.1f} s; {tables['rows']} table rows")  # fmt: skip
    return {
        "output": str(out), "resumed": resumed, "steps": len(plan), "skipped": n_skip, "ran": stats["ran"],
        "failed": 0, "seconds": secs, "backend": ex.label, **tables,
    }  # fmt: skip


def _run_locked(ex, spec: CampaignSpec, h: str, plan: list[dict], out: Path, resumed: bool,
                progress: bool) -> tuple[dict, int]:  # fmt: skip
    """The part of a run that holds the folder's lock: clean, log the start, skip what is done, drive."""
    log = _Log(out / "campaign.log")
    stale = _clean_stale(out)
    head = f"START campaign {spec.name!r} hash {h[:12]} ({len(plan)} steps) on {ex.label}"
    head += " (resume)" if resumed else ""
    log(head + (f"; removed {stale} stale temporary file(s)" if stale else ""))
    old_code = _read_meta(out).get("code")
    if resumed and old_code and old_code != code_fingerprint():
        msg = (
            f"beadpack's code changed since this campaign started ({str(old_code)[:12]} -> "
            f"{code_fingerprint()[:12]}): new steps use the new code; each step record keeps its code hash"
        )
        log("WARNING " + msg)
        warnings.warn(msg, stacklevel=3)
    done = done_steps(out, plan)
    for t in plan:
        if t["id"] in done:
            log(f"SKIP {t['id']} (done)")
    if resumed:
        log(_resume_line(spec, plan, done))
    n_skip = len(done)  # before _drive adds the steps it runs
    return _drive(ex, plan, done, out, log, spec, progress), n_skip


def _resume_line(spec: CampaignSpec, plan: list[dict], done: set) -> str:
    """``RESUME 14 of 26 steps done; A0: 4 of 6 pressure levels (s01 after level 3, s02 after level 1)``.

    A chain is done up to its first unfinished pressure level; the counts come from the records.
    """
    chains: dict[tuple[str, int], list[dict]] = {}
    for t in plan:
        if t["kind"] in ("prep", "pressure"):  # a sample's chain; its shared gas step is counted in the steps
            chains.setdefault((t["series"], t["sample"]), []).append(t)
    parts = []
    for s in spec.series:
        per_sample, n_done, n_all = [], 0, 0
        for k in range(1, spec.samples + 1):
            prep, *levels = chains[(s, k)]
            last = None if prep["id"] not in done else 0
            for t in levels:
                if last is None or t["id"] not in done:
                    break
                last = t["level"]
            n_done += sum(t["id"] in done for t in levels)
            n_all += len(levels)
            where = "from the start" if last is None else f"after level {last}" if last else "after the preparation"
            per_sample.append(f"s{k:02d} {where}")
        parts.append(f"{s}: {n_done} of {n_all} pressure levels ({', '.join(per_sample)})")
    return f"RESUME {len(done)} of {len(plan)} steps done; " + "; ".join(parts)


def _drive(ex, plan: list[dict], done: set, out: Path, log: _Log, spec: CampaignSpec, progress: bool) -> dict:
    """Submit every ready step, keep up to the executor's slots busy, until all are done or blocked."""
    from contextlib import nullcontext

    pending = submission_order(plan, done)
    running: dict[Any, dict] = {}
    failed: list[tuple[str, str]] = []
    dead: set[str] = set()
    ran = 0
    bars = _Bars(spec, plan, done) if progress else None
    ctx = bars.live if bars is not None else nullcontext()
    limit = max(ex.slots, 1) * 2  # keep the queue a little ahead of the workers
    with ctx:
        while pending or running:
            # submit ready steps in submission order (sample-major, the longest chains first)
            still = []
            for t in pending:
                if any(n in dead for n in t["needs"]):
                    dead.add(t["id"])
                    log(f"BLOCKED {t['id']} (an earlier step failed)")
                    continue
                if len(running) < limit and all(n in done for n in t["needs"]):
                    running[ex.submit(_run_step, t, str(out))] = t
                    if bars:
                        bars.started(t)
                else:
                    still.append(t)
            pending = still
            if not running:
                break
            finished = [f for f in running if f.done()]
            if not finished:
                time.sleep(0.1)
                if bars:
                    bars.refresh()
                continue
            for f in finished:
                t = running.pop(f)
                exc = f.exception()
                if exc is not None:
                    msg = f"{type(exc).__name__}: {exc}"
                    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
                    log(f"FAIL {t['id']} {msg}\n{tb}")
                    failed.append((t["id"], msg))
                    dead.add(t["id"])
                    continue
                rec = f.result()
                done.add(t["id"])
                ran += 1
                tag = "DONE" if not rec.get("error") else "DONE(measurement failed)"
                rep = rec.get("report") if isinstance(rec.get("report"), dict) else {}
                if rec["kind"] in _STATE_KINDS and rep and rep.get("converged") is False:
                    tag = "DONE(NOT EQUILIBRATED)"
                    if spec.protocol["require_equilibrium"]:
                        failed.append((t["id"], "not equilibrated (protocol.require_equilibrium = true)"))
                        dead.add(t["id"])
                        done.discard(t["id"])
                        (out / t["record"]).unlink(missing_ok=True)  # not done: a rerun retries it
                log(f"{tag} {t['id']} {_fmt_record(rec)}")
                if bars:
                    bars.finished(t)
    return {"ran": ran, "failed": failed}


class _Bars:
    """Rich progress: all steps (with ETA), samples finished, levels finished per series."""

    def __init__(self, spec: CampaignSpec, plan: list[dict], done: set):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("{task.description:<22}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TextColumn("eta"), TimeRemainingColumn(), transient=False, console=Console(stderr=True),
        )  # fmt: skip
        self.live = self.progress
        self.left: dict[str, int] = {}
        for t in plan:
            key = _sample_dir(t["series"], t["sample"])
            self.left[key] = self.left.get(key, 0) + (t["id"] not in done)
        n_samples = len(self.left)
        self.all = self.progress.add_task("steps", total=len(plan), completed=len(done))
        self.samples = self.progress.add_task(
            "samples", total=n_samples, completed=sum(1 for v in self.left.values() if v == 0)
        )
        self.series = {}
        for s in spec.series:
            lv = [t for t in plan if t["series"] == s and t["kind"] == "pressure"]
            self.series[s] = self.progress.add_task(
                f"series {s}: levels", total=len(lv), completed=sum(t["id"] in done for t in lv)
            )

    def started(self, t: dict) -> None:
        pass

    def refresh(self) -> None:
        self.progress.refresh()

    def finished(self, t: dict) -> None:
        self.progress.advance(self.all)
        if t["kind"] == "pressure":
            self.progress.advance(self.series[t["series"]])
        key = _sample_dir(t["series"], t["sample"])
        self.left[key] -= 1
        if self.left[key] == 0:
            self.progress.advance(self.samples)
