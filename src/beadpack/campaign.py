"""Campaigns: series × samples × pressure levels as resumable task chains (the paper's study, §III–VI).

A campaign is described once in a TOML file (:func:`load_spec`, format in
``docs/campaigns.md``) and run by :func:`run_campaign`.  Every sample's path is a
chain of steps::

    L00_prep → L01_pressure → L01_analyse, L01_moduli[, L01_moduli_frictionless, L01_triaxial]
             → L02_pressure → ...

A measurement step only reads its level's state, so it runs beside the next
pressure step.  Steps run in a local process pool (one worker per core,
numba limited to one thread each), in-process (``workers=0``), or on a
dask.distributed cluster (``scheduler="tcp://HOST:PORT"``).  Each finished step
is checkpointed atomically: the state (HDF5, :func:`beadpack.io.save_packing`)
first, then the step record (JSON), which marks the step done.  A rerun of the
same spec skips every step with a record; a changed spec is refused unless
``new_output=True``.  The results are one tidy table (a row per sample, level and
moduli variant) and a summary (mean and s.d. over samples), as Parquet and CSV.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import inspect
import json
import math
import os
import time
import tomllib
import traceback
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .errors import BeadpackError, ParameterError

__all__ = [
    "CampaignError",
    "CampaignSpec",
    "KNOWN_SERIES",
    "SpecError",
    "build_plan",
    "load_spec",
    "parse_spec",
    "read_results",
    "run_campaign",
    "spec_hash",
    "summarise",
    "summary_markdown",
]

#: series recipes of the paper (§III); C needs ``beadpack.protocols.prepare``
KNOWN_SERIES = ("A", "A0", "B", "C", "D", "Z")
#: fallback recipes (assembly friction, friction afterwards) while protocols.prepare is missing
_FALLBACK = {
    "A": (0.0, 0.3),
    "A0": (0.0, 0.0),
    "B": (0.02, 0.3),
    "D": (0.3, 0.3),
    "Z": (math.inf, math.inf),
}
#: preparation pressures when protocols.SERIES does not give one (§III: 10 kPa, D and Z 1 kPa)
_DEFAULT_PREP = {"A": 10e3, "A0": 10e3, "B": 10e3, "C": 10e3, "D": 1e3, "Z": 1e3}
PRESETS = ("cycle", "compression")
MEASURE_KINDS = ("analyse", "moduli", "moduli_frictionless", "triaxial")
_STATE_KINDS = ("prep", "pressure")
#: columns of the tidy table that identify a row
KEY_COLUMNS = ("series", "variant", "sample", "seed", "level", "branch", "P_target", "n")


class SpecError(ParameterError):
    """A campaign spec is invalid; the message names the file, the key and what is allowed."""


class CampaignError(BeadpackError):
    """A campaign cannot start (scheduler, output folder) or some of its steps failed."""


# ---------------------------------------------------------------------------
# the spec
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (see ``docs/campaigns.md`` for the TOML keys)."""

    name: str
    output: str
    n: int
    samples: int
    seeds: tuple[int, ...]
    series: tuple[str, ...]
    pressure: dict
    measure: dict
    protocol: dict
    description: str = ""
    source: str = "<spec>"
    base_dir: str = "."

    def to_dict(self) -> dict:
        """The normalised spec (what the hash covers, plus ``output``)."""
        d = dataclasses.asdict(self)
        for k in ("source", "base_dir"):
            d.pop(k)
        d["seeds"] = list(self.seeds)
        d["series"] = list(self.series)
        return d

    @classmethod
    def from_dict(cls, d: dict, **kw) -> CampaignSpec:
        """Rebuild a spec from :meth:`to_dict` (already validated, e.g. from ``campaign.json``)."""
        d = dict(d)
        d["seeds"] = tuple(d["seeds"])
        d["series"] = tuple(d["series"])
        return cls(**d, **kw)

    @property
    def output_path(self) -> Path:
        p = Path(self.output).expanduser()
        return p if p.is_absolute() else Path(self.base_dir) / p

    def _path(self, series: str) -> dict:
        return (self.pressure.get("series") or {}).get(series) or self.pressure

    def prep_pressure(self, series: str) -> float:
        """Preparation pressure of a series: ``prep`` of its path, else the series recipe's."""
        for pr in (self._path(series), self.pressure):
            if pr.get("prep") is not None:
                return float(pr["prep"])
        return _recipe_pressure(series)

    def levels(self, series: str) -> list[tuple[float, str]]:
        """Pressure levels ``(P, branch)`` of one series, branch ``"up"`` or ``"down"``."""
        pr = self._path(series)
        if pr.get("levels") is not None:
            lv = [float(v) for v in pr["levels"]]
            top = max(range(len(lv)), key=lambda k: lv[k])
            return [(v, "up" if k <= top else "down") for k, v in enumerate(lv)]
        start = pr.get("start", "prep")
        p0 = self.prep_pressure(series) if start == "prep" else float(start)
        peak = float(pr.get("peak", 1e8))
        per = int(pr.get("per_decade", 2))
        k_max = int(math.floor(per * math.log10(peak / p0) + 1e-9))
        up = [_round_sig(p0 * 10.0 ** (k / per)) for k in range(k_max + 1)]
        if up[-1] < peak * (1 - 1e-9):
            up.append(peak)
        out = [(v, "up") for v in up]
        if pr.get("preset") == "cycle":
            out += [(v, "down") for v in reversed(up[:-1])]
        return out


def _round_sig(x: float) -> float:
    # half-decade levels 10^(k/2) p0 printed and hashed the same on every platform
    return float(f"{x:.12g}")


def _recipe_pressure(series: str) -> float:
    from . import protocols

    rec = getattr(protocols, "SERIES", {}).get(series)
    if isinstance(rec, dict) and rec.get("pressure"):
        return float(rec["pressure"])
    return _DEFAULT_PREP[series]


_TOP_KEYS = {"name", "description", "output", "n", "samples", "seeds", "series", "pressure", "measure", "protocol"}
_PRESSURE_KEYS = {"preset", "levels", "start", "peak", "per_decade", "prep", "series"}
_MEASURE_KEYS = {"analyse", "moduli", "triaxial"}
_PROTOCOL_KEYS = {"inertia", "cundall", "max_steps", "gas_inertia", "phi0", "require_equilibrium", "prepare"}
_MODULI_EXTRA = {"frictionless_series", "enabled"}
_TRIAXIAL_EXTRA = {"at", "enabled"}


def _err(src: str, msg: str) -> SpecError:
    return SpecError(f"{src}: {msg}")


def _check_keys(src: str, where: str, d: dict, allowed: set) -> None:
    for k in d:
        if k not in allowed:
            raise _err(src, f"unknown key '{k}' in {where} (allowed: {', '.join(sorted(allowed))})")


def _as_int(src: str, key: str, v: Any, low: int, high: float = math.inf) -> int:
    if isinstance(v, bool) or not isinstance(v, int | float) or int(v) != v:
        raise _err(src, f"{key} = {v!r} must be an integer")
    if not low <= v <= high:
        hi = "inf)" if math.isinf(high) else f"{int(high)}]"
        raise _err(src, f"{key} = {v!r} is outside the allowed range [{low}, {hi}")
    return int(v)


def _as_pressure(src: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise _err(src, f"{key} = {v!r} must be a positive, finite pressure in Pa")
    return float(v)


def _as_bool(src: str, key: str, v: Any) -> bool:
    if not isinstance(v, bool):
        raise _err(src, f"{key} = {v!r} must be true or false")
    return v


def _option_names(fn: Callable) -> set:
    sig = inspect.signature(fn)
    return {k for k, p in list(sig.parameters.items())[1:] if p.kind is not p.VAR_POSITIONAL}


def _triaxial_function() -> Callable | None:
    """The triaxial test of ``beadpack.triaxial`` (another module), if it is there."""
    try:
        from . import triaxial
    except ImportError:
        return None
    for name in ("triaxial_test", "run_triaxial", "triaxial"):
        fn = getattr(triaxial, name, None)
        if callable(fn):
            return fn
    return None


def _protocol_function(name: str) -> Callable | None:
    from . import protocols

    fn = getattr(protocols, name, None)
    return fn if callable(fn) else None


def _resolve(ref: str) -> Callable:
    import importlib

    mod, _, name = ref.partition(":")
    fn = getattr(importlib.import_module(mod), name)
    if not callable(fn):
        raise AttributeError(f"{ref} is not callable")
    return fn


def parse_spec(data: dict, *, source: str = "<spec>", base_dir: str | os.PathLike = ".") -> CampaignSpec:
    """Validate a spec given as a dict (the parsed TOML); raises :class:`SpecError` with one line."""
    src = source
    if not isinstance(data, dict):
        raise _err(src, "the spec must be a TOML table")
    _check_keys(src, "the top level", data, _TOP_KEYS)
    for req in ("n", "samples", "series", "pressure"):
        if req not in data:
            raise _err(src, f"missing key '{req}'")
    name = data.get("name", Path(src).stem if src != "<spec>" else "campaign")
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        raise _err(src, f"name = {name!r} must be a non-empty string without slashes")
    output = data.get("output", f"results/{name}")
    if not isinstance(output, str) or not output:
        raise _err(src, f"output = {output!r} must be a folder path")
    n = _as_int(src, "n", data["n"], 2)
    samples = _as_int(src, "samples", data["samples"], 1)
    seeds_raw = data.get("seeds", 1)
    if isinstance(seeds_raw, list):
        seeds = tuple(_as_int(src, "seeds[]", s, 0) for s in seeds_raw)
        if len(seeds) != samples:
            raise _err(src, f"seeds has {len(seeds)} entries but samples = {samples}")
        if len(set(seeds)) != len(seeds):
            raise _err(src, f"seeds = {list(seeds)} repeats a seed")
    else:
        s0 = _as_int(src, "seeds", seeds_raw, 0)
        seeds = tuple(range(s0, s0 + samples))
    series = data["series"]
    if isinstance(series, str):
        series = [series]
    if not isinstance(series, list) or not series:
        raise _err(src, f"series = {series!r} must be a non-empty list of {', '.join(KNOWN_SERIES)}")
    for s in series:
        if s not in KNOWN_SERIES:
            raise _err(src, f"unknown series {s!r} (allowed: {', '.join(KNOWN_SERIES)})")
    if len(set(series)) != len(series):
        raise _err(src, f"series = {series} repeats a series")
    po_raw = data.get("protocol", {})
    if _protocol_function("prepare") is None and not (isinstance(po_raw, dict) and po_raw.get("prepare")):
        for s in series:
            if s not in _FALLBACK:
                raise _err(src, f"series {s!r} needs beadpack.protocols.prepare, which this beadpack lacks")

    # pressure path (and per-series paths under pressure.series.NAME)
    pr = _parse_pressure(src, data["pressure"], "pressure")
    by = pr.pop("series", None) or {}
    if not isinstance(by, dict):
        raise _err(src, "pressure.series must be a table of per-series pressure paths")
    pr["series"] = {}
    for s_name, sub in by.items():
        if s_name not in series:
            raise _err(src, f"pressure.series.{s_name}: {s_name!r} is not one of the campaign's series {series}")
        pr["series"][s_name] = _parse_pressure(src, sub, f"pressure.series.{s_name}", nested=True)

    # measurements
    me = data.get("measure", {"analyse": True, "moduli": True})
    if not isinstance(me, dict):
        raise _err(src, "measure must be a table")
    _check_keys(src, "table measure", me, _MEASURE_KEYS)
    measure: dict[str, Any] = {"analyse": _as_bool(src, "measure.analyse", me.get("analyse", True))}
    measure["moduli"] = _parse_moduli(src, me.get("moduli", True), series)
    measure["triaxial"] = _parse_triaxial(src, me.get("triaxial", False))

    # protocol knobs
    po = data.get("protocol", {})
    if not isinstance(po, dict):
        raise _err(src, "protocol must be a table")
    _check_keys(src, "table protocol", po, _PROTOCOL_KEYS)
    protocol = {
        "inertia": _positive(src, "protocol.inertia", po.get("inertia", 1e-4)),
        "cundall": _fraction(src, "protocol.cundall", po.get("cundall", 0.7)),
        "max_steps": _as_int(src, "protocol.max_steps", po.get("max_steps", 2_000_000), 1),
        # None: each series' own gas stage (protocols.SERIES)
        "gas_inertia": None
        if po.get("gas_inertia") is None
        else _positive(src, "protocol.gas_inertia", po["gas_inertia"]),
        "phi0": _positive(src, "protocol.phi0", po.get("phi0", 0.45)),
        "require_equilibrium": _as_bool(src, "protocol.require_equilibrium", po.get("require_equilibrium", False)),
    }
    prep = po.get("prepare")
    if prep is not None:
        if not isinstance(prep, str) or prep.count(":") != 1:
            raise _err(src, f"protocol.prepare = {prep!r} must name a function as 'module:function'")
        try:
            _resolve(prep)
        except (ImportError, AttributeError) as exc:
            raise _err(src, f"protocol.prepare = {prep!r} cannot be imported ({exc})") from None
        protocol["prepare"] = prep
    if protocol["phi0"] >= 0.55:
        raise _err(src, f"protocol.phi0 = {protocol['phi0']!r} is outside the allowed range (0, 0.55)")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, "description must be a string")
    spec = CampaignSpec(
        name=name, output=output, n=n, samples=samples, seeds=seeds, series=tuple(series), pressure=pr,
        measure=measure, protocol=protocol, description=desc, source=src, base_dir=str(base_dir),
    )  # fmt: skip
    for s in spec.series:
        if not spec.levels(s):
            raise _err(src, f"the pressure path of series {s} is empty")
    tri_at = measure["triaxial"]["at"] if measure["triaxial"] else None
    if tri_at:
        all_p = {p for s in spec.series for p, _ in spec.levels(s)}
        for p in tri_at:
            if not any(abs(p - q) <= 1e-6 * q for q in all_p):
                raise _err(src, f"measure.triaxial.at = {p:g} Pa is not one of the pressure levels")
    return spec


def _parse_pressure(src: str, pr: Any, where: str, nested: bool = False) -> dict:
    if isinstance(pr, str | list):
        pr = {"preset": pr} if isinstance(pr, str) else {"levels": pr}
    if not isinstance(pr, dict):
        raise _err(src, f"{where} must be a table, a preset name or a list of pressures (Pa)")
    _check_keys(src, f"table {where}", pr, _PRESSURE_KEYS - {"series"} if nested else _PRESSURE_KEYS)
    pr = dict(pr)
    if ("preset" in pr) == ("levels" in pr):
        raise _err(src, f"table {where} needs exactly one of 'preset' (cycle, compression) or 'levels' (list of Pa)")
    if "levels" in pr:
        lv = pr["levels"]
        if not isinstance(lv, list) or not lv:
            raise _err(src, f"{where}.levels = {lv!r} must be a non-empty list of pressures (Pa)")
        pr["levels"] = [_as_pressure(src, f"{where}.levels[{k}]", v) for k, v in enumerate(lv)]
        for k in ("start", "peak", "per_decade"):
            if k in pr:
                raise _err(src, f"{where}.{k} only applies to a preset, not to an explicit 'levels' list")
    else:
        if pr["preset"] not in PRESETS:
            raise _err(src, f"unknown pressure preset {pr['preset']!r} (allowed: {', '.join(PRESETS)})")
        start = pr.get("start", "prep")
        pr["start"] = start if start == "prep" else _as_pressure(src, f"{where}.start", start)
        pr["peak"] = _as_pressure(src, f"{where}.peak", pr.get("peak", 1e8))
        pr["per_decade"] = _as_int(src, f"{where}.per_decade", pr.get("per_decade", 2), 1, 20)
    pr["prep"] = None if pr.get("prep") is None else _as_pressure(src, f"{where}.prep", pr["prep"])
    return pr


def _positive(src: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise _err(src, f"{key} = {v!r} must be a positive number")
    return float(v)


def _fraction(src: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not 0.0 <= v < 1.0:
        raise _err(src, f"{key} = {v!r} is outside the allowed range [0, 1)")
    return float(v)


def _parse_moduli(src: str, mo: Any, series: list) -> dict | None:
    from .elasticity import moduli

    if isinstance(mo, bool):
        mo = {"enabled": mo}
    if not isinstance(mo, dict):
        raise _err(src, "measure.moduli must be true, false or a table of moduli() options")
    allowed = (_option_names(moduli) - {"keep_fields", "frictionless"}) | _MODULI_EXTRA
    _check_keys(src, "table measure.moduli", mo, allowed)
    mo = dict(mo)
    if not _as_bool(src, "measure.moduli.enabled", mo.pop("enabled", True)):
        return None
    fs = mo.pop("frictionless_series", ["A0"])
    if not isinstance(fs, list) or any(s not in KNOWN_SERIES for s in fs):
        raise _err(src, f"measure.moduli.frictionless_series = {fs!r} must list series of {', '.join(KNOWN_SERIES)}")
    defaults = {k: p.default for k, p in inspect.signature(moduli).parameters.items()}
    for k, v in mo.items():
        d = defaults.get(k)
        if isinstance(d, bool) and not isinstance(v, bool):
            raise _err(src, f"measure.moduli.{k} = {v!r} must be true or false")
        if isinstance(d, str) and not isinstance(v, str):
            raise _err(src, f"measure.moduli.{k} = {v!r} must be a string")
    return {"options": mo, "frictionless_series": [s for s in fs if s in series]}


def _parse_triaxial(src: str, tr: Any) -> dict | None:
    if isinstance(tr, bool):
        tr = {"enabled": tr}
    if not isinstance(tr, dict):
        raise _err(src, "measure.triaxial must be true, false or a table of triaxial options")
    tr = dict(tr)
    if not _as_bool(src, "measure.triaxial.enabled", tr.pop("enabled", True)):
        return None
    fn = _triaxial_function()
    if fn is None:
        raise _err(src, "measure.triaxial needs beadpack.triaxial (triaxial_test), which this beadpack lacks")
    at = tr.pop("at", None)
    if at is not None:
        if not isinstance(at, list) or not at:
            raise _err(src, "measure.triaxial.at must be a list of pressure levels (Pa)")
        at = [_as_pressure(src, "measure.triaxial.at[]", v) for v in at]
    names = _option_names(fn)
    has_var_kw = any(p.kind is p.VAR_KEYWORD for p in inspect.signature(fn).parameters.values())
    if not has_var_kw:
        _check_keys(src, "table measure.triaxial", tr, (names - {"out_dir"}) | _TRIAXIAL_EXTRA)
    return {"options": tr, "at": at}


def load_spec(path: str | os.PathLike) -> CampaignSpec:
    """Read and validate a TOML campaign spec; relative ``output`` paths are relative to the working folder."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"{path}: no such spec file")
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML ({exc})") from None
    return parse_spec(data, source=str(path), base_dir=Path.cwd())


def spec_hash(spec: CampaignSpec) -> str:
    """SHA-256 of the normalised spec, output folder and name excluded (what decides the results)."""
    from .io import to_json

    d = spec.to_dict()
    for k in ("output", "name", "description"):
        d.pop(k)
    return hashlib.sha256(to_json(d).encode()).hexdigest()


# ---------------------------------------------------------------------------
# the plan: every sample's chain of steps
# ---------------------------------------------------------------------------


def _sample_dir(series: str, sample: int) -> str:
    return f"{series}/s{sample:02d}"


def build_plan(spec: CampaignSpec) -> list[dict]:
    """Every step of the campaign, in submission order; each a JSON-able task dict.

    Keys: ``id`` (``SERIES/sNN/LNN_kind``), ``kind``, ``series``, ``sample``,
    ``seed``, ``level`` (0 for the preparation), ``P_target``, ``branch``,
    ``needs`` (ids), ``state_in`` / ``state_out`` / ``record`` (paths relative to
    the output folder), ``spec`` (the normalised spec).
    """
    plan: list[dict] = []
    sd = spec.to_dict()
    mo = spec.measure["moduli"]
    tr = spec.measure["triaxial"]
    for series in spec.series:
        for k, seed in enumerate(spec.seeds, start=1):
            base = _sample_dir(series, k)
            ctx = {"series": series, "sample": k, "seed": seed, "spec": sd}

            def step(kind, level, needs, P, branch, state_in=None, state_out=None, _b=base, _c=ctx) -> str:
                sid = f"{_b}/L{level:02d}_{kind}"
                plan.append({
                    "id": sid, "kind": kind, **_c, "level": level, "P_target": P, "branch": branch, "needs": needs,
                    "state_in": state_in, "state_out": state_out, "record": f"steps/{_b}/L{level:02d}_{kind}.json",
                })  # fmt: skip
                return sid

            p0 = spec.prep_pressure(series)
            prev = step("prep", 0, [], p0, "prep", None, f"states/{base}/L00_prep.h5")
            prev_state = f"states/{base}/L00_prep.h5"
            for lev, (P, branch) in enumerate(spec.levels(series), start=1):
                st = f"states/{base}/L{lev:02d}.h5"
                prev = step("pressure", lev, [prev], P, branch, prev_state, st)
                prev_state = st
                if spec.measure["analyse"]:
                    step("analyse", lev, [prev], P, branch, st)
                if mo is not None:
                    step("moduli", lev, [prev], P, branch, st)
                    if series in mo["frictionless_series"]:
                        step("moduli_frictionless", lev, [prev], P, branch, st)
                if tr is not None and (tr["at"] is None or any(abs(P - q) <= 1e-6 * q for q in tr["at"])):
                    if branch != "down" or tr["at"] is not None:
                        step("triaxial", lev, [prev], P, branch, st)
    return plan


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
    from .contact import ContactLaw
    from .protocols import GAS_INERTIA, compress_gas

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
    from .cell import CellControl
    from .protocols import equilibrate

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
        from .analysis import analyse

        return analyse(p, series=task["series"])
    if kind in ("moduli", "moduli_frictionless"):
        from .elasticity import moduli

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
        from . import triaxial

        writer = getattr(triaxial, "write_outputs", None)
        if callable(writer) and not isinstance(res, dict):
            writer(res, tdir)  # the triaxial module's own table, record and figure
        return _report_dict(res) or {}
    raise CampaignError(f"unknown step kind {kind!r}")  # pragma: no cover


def _execute_step(task: dict, out_dir: Path) -> dict:
    """Do one step's work; returns its record (without writing it)."""
    from .io import load_packing, save_packing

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


_CODE: str | None = None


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
    from .io import atomic_write_json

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


# ---------------------------------------------------------------------------
# executors: in-process, local process pool, dask.distributed
# ---------------------------------------------------------------------------


class _SerialExecutor:
    label = "in-process"
    slots = 1

    def submit(self, fn, *args):
        from concurrent.futures import Future

        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 - reported by the runner
            f.set_exception(exc)
        return f

    def close(self, cancel: bool = False) -> None:
        pass


class _PoolExecutor:
    def __init__(self, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawn: a clean interpreter per worker (forking a process whose numba or
        # progress threads are running is unsafe)
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                         initializer=_worker_init)  # fmt: skip
        self.slots = workers
        self.label = f"local process pool, {workers} worker(s)"

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def close(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _DaskExecutor:
    def __init__(self, address: str, timeout: float):
        try:
            from distributed import Client
        except ImportError:
            raise CampaignError(
                "--scheduler needs dask.distributed: install it with  pip install 'beadpack[dask]'"
            ) from None
        try:
            self._client = Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is one clear error
            raise CampaignError(f"cannot reach the Dask scheduler at {address} ({type(exc).__name__}: {exc})") from None
        try:
            self._client.wait_for_workers(1, timeout=timeout)
        except Exception:  # noqa: BLE001
            self._client.close()
            raise CampaignError(f"the Dask scheduler at {address} has no workers (waited {timeout:g} s)") from None
        nw = len(self._client.scheduler_info().get("workers", {}))
        threads = sum(self._client.nthreads().values())
        self.slots = max(1, threads)
        self.label = f"dask scheduler {address}, {nw} worker(s), {threads} thread(s)"

    def submit(self, fn, *args):
        return self._client.submit(fn, *args, pure=False)

    def close(self, cancel: bool = False) -> None:
        self._client.close()


def _make_executor(scheduler: str | None, workers: int | None, timeout: float):
    if scheduler:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise CampaignError(f"scheduler = {scheduler!r} must be an address like tcp://HOST:PORT")
        return _DaskExecutor(scheduler, timeout)
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ParameterError(f"workers = {workers!r} must be an integer >= 0 (0 = in-process)")
    return _SerialExecutor() if workers == 0 else _PoolExecutor(workers)


# ---------------------------------------------------------------------------
# output folder, log, resume
# ---------------------------------------------------------------------------


class _Log:
    def __init__(self, path: Path):
        self.path = path

    def __call__(self, msg: str) -> None:
        stamp = _dt.datetime.now().isoformat(timespec="seconds")
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(f"{stamp} {msg}\n")


def _is_campaign_folder(folder: Path) -> bool:
    return (folder / "campaign.json").is_file()


def _next_free(folder: Path) -> Path:
    k = 2
    while (folder.parent / f"{folder.name}-{k}").exists():
        k += 1
    return folder.parent / f"{folder.name}-{k}"


def _open_output(spec: CampaignSpec, h: str, new_output: bool, spec_text: str | None) -> tuple[Path, bool]:
    """The output folder: created, or an existing one of the same spec (resume). Returns (folder, resumed)."""
    from . import __version__
    from .io import atomic_write_json, atomic_write_text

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
        old = json.loads((out / "campaign.json").read_text())
        if old.get("hash") != h:
            raise CampaignError(
                f"output folder {out} holds a campaign with a different spec (hash {old.get('hash', '?')[:12]} "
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


def _clean_stale(out: Path) -> int:
    # temporary files of writers killed mid-write (beadpack.io.temporary_path)
    k = 0
    for sub in ("states", "steps"):
        for f in (out / sub).rglob("*.tmp-*") if (out / sub).is_dir() else ():
            f.unlink(missing_ok=True)
            k += 1
    return k


def _step_done(out: Path, task: dict) -> bool:
    rec = out / task["record"]
    if not rec.is_file():
        return False
    if task["state_out"] and not (out / task["state_out"]).is_file():
        return False
    try:
        json.loads(rec.read_text())
    except (OSError, ValueError):
        return False
    return True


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
    spec's folder.  Raises :class:`SpecError` or :class:`CampaignError` before
    anything is written when the spec or the scheduler is bad.

    The returned dict: ``output`` (folder), ``resumed``, ``steps`` (total),
    ``skipped``, ``ran``, ``failed``, ``seconds``, ``results`` / ``summary``
    (Parquet paths), ``rows``, ``backend``.
    """
    t_start = time.perf_counter()
    spec_text = None
    if isinstance(spec_path, CampaignSpec):
        spec = spec_path
    else:
        spec = load_spec(spec_path)
        spec_text = Path(spec_path).read_text()
    if output is not None:
        spec = dataclasses.replace(spec, output=str(Path(output).resolve()))
    h = spec_hash(spec)
    plan = build_plan(spec)
    ex = _make_executor(scheduler, workers, scheduler_timeout)  # fails before anything is written
    try:
        out, resumed = _open_output(spec, h, new_output, spec_text)
        log = _Log(out / "campaign.log")
        stale = _clean_stale(out)
        head = f"START campaign {spec.name!r} hash {h[:12]} ({len(plan)} steps) on {ex.label}"
        head += " (resume)" if resumed else ""
        log(head + (f"; removed {stale} stale temporary file(s)" if stale else ""))
        old_code = json.loads((out / "campaign.json").read_text()).get("code")
        if resumed and old_code and old_code != code_fingerprint():
            msg = (
                f"beadpack's code changed since this campaign started ({old_code[:12]} -> "
                f"{code_fingerprint()[:12]}): new steps use the new code; each step record keeps its code hash"
            )
            log("WARNING " + msg)
            warnings.warn(msg, stacklevel=2)
        done = {t["id"] for t in plan if _step_done(out, t)}
        n_skip = len(done)
        for t in plan:
            if t["id"] in done:
                log(f"SKIP {t['id']} (done)")
        stats = _drive(ex, plan, done, out, log, spec, progress)
    except KeyboardInterrupt:
        ex.close(cancel=True)
        raise
    else:
        ex.close()
    if stats["failed"]:
        first = stats["failed"][0]
        log(f"END with {len(stats['failed'])} failed step(s)")
        raise CampaignError(
            f"{len(stats['failed'])} step(s) failed, first {first[0]}: {first[1]}; finished steps are checkpointed "
            f"in {out}: rerun the same command to resume (log: {out / 'campaign.log'})"
        )
    tables = write_tables(out, spec, plan)
    secs = time.perf_counter() - t_start
    log(f"END all {len(plan)} steps done ({n_skip} skipped, {stats['ran']} run) in {secs:.1f} s; "
        f"{tables['rows']} table rows")  # fmt: skip
    return {
        "output": str(out), "resumed": resumed, "steps": len(plan), "skipped": n_skip, "ran": stats["ran"],
        "failed": 0, "seconds": secs, "backend": ex.label, **tables,
    }  # fmt: skip


def _drive(ex, plan: list[dict], done: set, out: Path, log: _Log, spec: CampaignSpec, progress: bool) -> dict:
    """Submit every ready step, keep up to the executor's slots busy, until all are done or blocked."""
    from contextlib import nullcontext

    pending = [t for t in plan if t["id"] not in done]
    running: dict[Any, dict] = {}
    failed: list[tuple[str, str]] = []
    dead: set[str] = set()
    ran = 0
    bars = _Bars(spec, plan, done) if progress else None
    ctx = bars.live if bars is not None else nullcontext()
    limit = max(ex.slots, 1) * 2  # keep the queue a little ahead of the workers
    with ctx:
        while pending or running:
            # submit ready steps in plan order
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


# ---------------------------------------------------------------------------
# results: tidy table and summary
# ---------------------------------------------------------------------------

#: keys dropped from the tables: wall-clock times differ between identical runs
_VOLATILE = {"seconds", "wall_time"}
#: 1-D lists up to this length become indexed columns; longer ones a JSON string
_MAX_EXPAND = 16


def _is_volatile(key: str) -> bool:
    # wall-clock times (moduli "seconds", solver "factor_s", triaxial "wall_time")
    return (
        key in _VOLATILE
        or key.endswith(("_seconds", "wall_time"))
        or (key.startswith(("solver_info_", "triax_solver_info_")) and key.endswith("_s"))
    )


def flatten(d: dict, prefix: str = "") -> dict:
    """Flatten a record for a table: dicts recurse (``a_b``), 3×3 → ``k_11``…``k_33``,
    6×6 → ``k_11``…``k_66`` (Voigt), short 1-D lists → ``k_0``…, long lists → JSON text,
    ``None`` → NaN."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if _is_volatile(k) or _is_volatile(key):
            continue
        if isinstance(v, dict):
            out.update(flatten(v, key + "_"))
        elif isinstance(v, list | tuple):
            if v and all(isinstance(r, list | tuple) for r in v):
                if all(len(r) == len(v) for r in v) and len(v) in (3, 6):
                    for a, row in enumerate(v):
                        for b, x in enumerate(row):
                            out[f"{key}_{a + 1}{b + 1}"] = _scalar(x)
                else:
                    out[key] = json.dumps(v)
            elif len(v) <= _MAX_EXPAND and all(not isinstance(x, list | tuple | dict) for x in v):
                for a, x in enumerate(v):
                    out[f"{key}_{a}"] = _scalar(x)
            else:
                out[key] = json.dumps(v)
        else:
            out[key] = _scalar(v)
    return out


def _scalar(x: Any) -> Any:
    if x is None:
        return math.nan
    if isinstance(x, bool | int | float | str):
        return x
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def _collect_rows(out: Path, plan: list[dict]) -> list[dict]:
    recs = {}
    for t in plan:
        f = out / t["record"]
        if f.is_file():
            recs[t["id"]] = json.loads(f.read_text())
    rows = []
    for t in plan:
        if t["kind"] != "pressure" or t["id"] not in recs:
            continue
        base = t["id"].rsplit("/", 1)[0] + f"/L{t['level']:02d}_"
        prec = recs[t["id"]]
        key = {
            "series": t["series"], "variant": "standard", "sample": t["sample"], "seed": t["seed"],
            "level": t["level"], "branch": t["branch"], "P_target": t["P_target"], "n": t["spec"]["n"],
        }  # fmt: skip
        rep = prec.get("report") or {}
        eq = rep.get("equilibrium") or {}
        common = {
            "eq_converged": rep.get("converged", math.nan), "eq_steps": rep.get("steps", math.nan),
            "eq_inertia_max": rep.get("inertia_max", math.nan),
        }  # fmt: skip
        for k in ("force", "torque", "stress", "kinetic", "ok"):
            common[f"eq_{k}"] = eq.get(k, math.nan)
        ana = recs.get(base + "analyse", {}).get("result") or {}
        common.update(flatten(ana))
        tri = recs.get(base + "triaxial")
        if tri is not None:
            common.update(flatten(tri.get("result") or {}, "triax_"))
        for kind, variant in (("moduli", "standard"), ("moduli_frictionless", "frictionless")):
            mrec = recs.get(base + kind)
            if mrec is None:
                if kind == "moduli":
                    rows.append({**key, **common})
                continue
            mod = flatten(mrec.get("result") or {})
            row = {**key, "variant": variant, **common}
            for k, v in mod.items():
                if k in ana and k not in key:
                    row[f"analysis_{k}"] = row.pop(k)  # the moduli value (its rattler rule) wins
                row[k] = v
            if mrec.get("error"):
                row["moduli_error"] = mrec["error"]
            rows.append(row)
    return rows


def summarise(df):
    """Mean and s.d. over samples per (series, variant, branch, level): columns ``X_mean``, ``X_sd``."""
    import pandas as pd

    if df.empty:
        return pd.DataFrame()
    keys = ["series", "variant", "branch", "level", "P_target", "n"]
    num = [c for c in df.columns if c not in KEY_COLUMNS and pd.api.types.is_numeric_dtype(df[c])
           and not pd.api.types.is_bool_dtype(df[c])]  # fmt: skip
    g = df.groupby(keys, sort=False, dropna=False)
    mean = g[num].mean().add_suffix("_mean")
    sd = g[num].std(ddof=1).add_suffix("_sd")
    cnt = g.size().rename("n_samples")
    res = pd.concat([cnt, mean, sd], axis=1)
    order = ["n_samples"] + [c for pair in zip(mean.columns, sd.columns, strict=True) for c in pair]
    return res[order].reset_index()


def write_tables(out: Path, spec: CampaignSpec | None = None, plan: list[dict] | None = None) -> dict:
    """Build and write ``results.{parquet,csv}`` and ``summary.{parquet,csv}`` from the step records."""
    import pandas as pd

    from .io import atomic_write

    if plan is None:
        if spec is None:
            spec = CampaignSpec.from_dict(json.loads((out / "campaign.json").read_text())["spec"])
        plan = build_plan(spec)
    rows = _collect_rows(out, plan)
    df = pd.DataFrame(rows)
    if not df.empty:
        order = ["series", "variant", "sample", "level"]
        rank = {"series": {s: k for k, s in enumerate(dict.fromkeys(t["series"] for t in plan))},
                "variant": {"standard": 0, "frictionless": 1}}  # fmt: skip
        df = df.sort_values(order, key=lambda c: c.map(rank[c.name]) if c.name in rank else c, kind="stable")
        df = df.reset_index(drop=True)
    summ = summarise(df)
    paths = {}
    for name, table in (("results", df), ("summary", summ)):
        pq = out / f"{name}.parquet"
        atomic_write(pq, lambda tmp, t=table: t.to_parquet(tmp, index=False))
        atomic_write(out / f"{name}.csv", lambda tmp, t=table: t.to_csv(tmp, index=False))
        paths[name] = str(pq)
    return {"results": paths["results"], "summary": paths["summary"], "rows": len(df)}


def read_results(results: str | os.PathLike):
    """The tidy table of a campaign folder (or of a ``.parquet`` / ``.csv`` file) as a DataFrame."""
    import pandas as pd

    p = Path(results)
    if p.is_dir():
        for name in ("results.parquet", "results.csv"):
            if (p / name).is_file():
                p = p / name
                break
        else:
            raise ParameterError(f"results = {str(results)!r}: no results.parquet or results.csv in that folder")
    if not p.is_file():
        raise ParameterError(f"results = {str(results)!r} is not a file or a campaign folder")
    return pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)


#: columns of :func:`summary_markdown` by default: (column, header, format)
REPORT_COLUMNS = (
    ("phi", "Φ", ".4f"), ("z_star", "z*", ".3f"), ("x0", "x₀", ".3f"), ("B", "B (MPa)", ".1f"),
    ("G", "G (MPa)", ".1f"), ("nu", "ν*", ".3f"), ("VP", "V_P (m/s)", ".0f"), ("VS", "V_S (m/s)", ".0f"),
)  # fmt: skip


def summary_markdown(results, columns=REPORT_COLUMNS) -> str:
    """A Markdown table of the summary, mean ± s.d. per series, variant and level (for reports)."""
    import pandas as pd

    p = Path(results)
    summ = pd.read_parquet(p / "summary.parquet") if p.is_dir() else pd.read_parquet(p)
    cols = [c for c in columns if f"{c[0]}_mean" in summ.columns]
    head = ["series", "variant", "branch", "P (Pa)", "samples"] + [c[1] for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in summ.iterrows():
        cells = [str(r["series"]), str(r["variant"]), str(r["branch"]), f"{r['P_target']:.3g}", str(r["n_samples"])]
        for c, _, fmt in cols:
            scale = 1e-6 if c in ("B", "G", "E") else 1.0
            m, sd = r[f"{c}_mean"] * scale, r[f"{c}_sd"] * scale
            cells.append(format(m, fmt) + ("" if not np.isfinite(sd) else f" ± {format(sd, fmt)}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m beadpack.campaign SPEC [--scheduler URL] [--workers N] [--new-output]``."""
    import argparse
    import sys

    ap = argparse.ArgumentParser(prog="python -m beadpack.campaign")
    ap.add_argument("spec")
    ap.add_argument("--scheduler")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--new-output", action="store_true")
    ap.add_argument("--output")
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    try:
        res = run_campaign(a.spec, scheduler=a.scheduler, workers=a.workers, new_output=a.new_output,
                           progress=not a.no_progress, output=a.output)  # fmt: skip
    except BeadpackError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in res.items()}, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
