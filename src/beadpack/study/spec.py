"""TODO docstring (campaign)."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import os
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from beadpack.core.errors import BeadpackError, ParameterError
from beadpack.experiments.triaxial import triaxial_test
from beadpack.protocols.compression import compress_to
from beadpack.protocols.series import SERIES, prepare

#: series recipes of the paper (§III); C needs ``beadpack.protocols.prepare``
KNOWN_SERIES = ("A", "A0", "B", "C", "D", "Z")
#: fallback recipes (assembly friction, friction afterwards) while prepare is missing
_FALLBACK = {
    "A": (0.0, 0.3),
    "A0": (0.0, 0.0),
    "B": (0.02, 0.3),
    "D": (0.3, 0.3),
    "Z": (math.inf, math.inf),
}
#: preparation pressures when SERIES does not give one (§III: 10 kPa, D and Z 1 kPa)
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
    return float(SERIES[series]["pressure"])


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


def _triaxial_function() -> Callable:
    return triaxial_test


def _protocol_function(name: str) -> Callable:
    return {"prepare": prepare, "compress_to": compress_to}[name]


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
        # None: each series' own gas stage (SERIES)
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
    from beadpack.elastic.moduli import moduli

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
    from beadpack.core.records import to_json

    d = spec.to_dict()
    for k in ("output", "name", "description"):
        d.pop(k)
    return hashlib.sha256(to_json(d).encode()).hexdigest()
