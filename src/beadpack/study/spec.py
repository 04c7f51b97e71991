"""Campaign specs: the TOML file, its complete validation, and the normalised spec that names a campaign.

A spec (the keys are in ``docs/campaigns.md``) gives the series, the samples and the pressure
path of a campaign, what is measured at each level, and the options of the preparation and of
the pressure steps.  :func:`load_spec` and :func:`parse_spec` check every key before anything is
written: its type, its range, and that it reaches a parameter of the function it is meant for.
A bad key is refused with one :class:`SpecError` line that names the file, the key, the value and
what is allowed.

* Numbers go through :mod:`beadpack.core.validate` (``check_range``, ``check_int``,
  ``check_seed``, ``check_grain_count``); a TOML string is never taken for a number.
* Pressures go through :func:`beadpack.core.units.parse_pressure`, so ``"10kPa"`` works.
* The moduli options are built here into the options objects of
  :func:`beadpack.elastic.moduli.moduli` (:class:`~beadpack.elastic.options.StiffnessModel`,
  :class:`~beadpack.elastic.options.SolverOptions`, the equilibrium criteria), so a bad one fails
  before the preparation runs, not after.
* A protocol key reaches ``prepare`` and/or ``compress_to`` as the keyword argument of the same
  name; a key that a function cannot take (a user recipe without ``inertia``, say) is refused.

:func:`spec_hash` names the results: the SHA-256 of what decides them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import inspect
import math
import os
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from beadpack.core.errors import BeadpackError, ParameterError
from beadpack.core.units import parse_pressure
from beadpack.core.validate import (
    SEED_MAX,
    check_bool,
    check_grain_count,
    check_input_file,
    check_int,
    check_range,
    check_seed,
    show,
)
from beadpack.protocols.series import SERIES, SHARED_GAS

#: series recipes of the paper (§III), :data:`beadpack.protocols.series.SERIES`
KNOWN_SERIES = tuple(SERIES)
PRESETS = ("cycle", "compression")
#: step kinds that make a state: a sample's shared jammed gas, its preparation, its pressure levels
_STATE_KINDS = ("gas", "prep", "pressure")
#: columns of the tidy table that identify a row
KEY_COLUMNS = ("series", "variant", "sample", "seed", "level", "branch", "P_target", "n")
#: most steps a campaign may have (each step is a task dict in memory and a record on disk)
MAX_STEPS = 100_000
#: most engine steps per stage (``protocol.max_steps``)
MAX_ENGINE_STEPS = 10**9
#: the built-in preparation, used unless ``protocol.prepare`` names another
DEFAULT_PREPARE = "beadpack.protocols.series:prepare"
#: the pressure steps' function
COMPRESS_TO = "beadpack.protocols.compression:compress_to"
#: protocol keys and the functions they reach, as the keyword argument of the same name
PROTOCOL_TARGETS = {
    "inertia": ("prepare", "compress_to"),
    "cundall": ("prepare", "compress_to"),
    "max_steps": ("prepare", "compress_to"),
    "gas_inertia": ("prepare",),
    "phi0": ("prepare",),
    "diameter": ("prepare",),
    "material": ("prepare",),
    "psd": ("prepare",),
    "gas_finish": ("prepare",),
    "mass_floor": ("prepare",),
}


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
        return float(SERIES[series]["pressure"])

    def levels(self, series: str) -> list[tuple[float, str]]:
        """Pressure levels ``(P, branch)`` of one series, branch ``"up"`` or ``"down"``."""
        pr = self._path(series)
        if pr.get("levels") is not None:
            lv = [float(v) for v in pr["levels"]]
            top = max(range(len(lv)), key=lambda k: lv[k])
            return [(v, "up" if k <= top else "down") for k, v in enumerate(lv)]
        p0 = self._start(series)
        peak = float(pr["peak"])
        per = int(pr["per_decade"])
        k_max = int(math.floor(per * math.log10(peak / p0) + 1e-9))
        up = [_round_sig(p0 * 10.0 ** (k / per)) for k in range(k_max + 1)]
        if up[-1] < peak * (1 - 1e-9):
            up.append(peak)
        out = [(v, "up") for v in up]
        if pr["preset"] == "cycle":
            out += [(v, "down") for v in reversed(up[:-1])]
        return out

    def _start(self, series: str) -> float:
        start = self._path(series)["start"]
        return self.prep_pressure(series) if start == "prep" else float(start)

    def measurements(self, series: str, pressure: float, branch: str) -> list[str]:
        """The measurement step kinds at one level of a series (in plan order)."""
        kinds = ["analyse"] if self.measure["analyse"] else []
        mo, tr = self.measure["moduli"], self.measure["triaxial"]
        if mo is not None:
            kinds.append("moduli")
            if series in mo["frictionless_series"]:
                kinds.append("moduli_frictionless")
        for prog in tr or ():
            if prog["series"] is not None and series not in prog["series"]:
                continue
            if prog.get("branch", "both") not in ("both", branch):
                continue
            at = prog["at"]
            if (at is None and branch != "down") or (at is not None and any(_same_level(pressure, q) for q in at)):
                kinds.append(triaxial_kind(prog))
        for prog in self.measure.get("path") or ():
            if prog["series"] is not None and series not in prog["series"]:
                continue
            if prog["branch"] in ("both", branch) and any(_same_level(pressure, q) for q in prog["at"]):
                kinds.append(path_kind(prog))
        return kinds

    def triaxial_programme(self, kind: str) -> dict:
        """The triaxial programme (``name``, ``series``, ``at``, ``options``) a step kind runs."""
        for prog in self.measure["triaxial"] or ():
            if triaxial_kind(prog) == kind:
                return prog
        raise CampaignError(f"no triaxial programme makes step kind {kind!r}")

    def path_programme(self, kind: str) -> dict:
        """The stress-path programme (``name``, ``series``, ``at``, ``branch``, ``options``) a step kind runs."""
        for prog in self.measure.get("path") or ():
            if path_kind(prog) == kind:
                return prog
        raise CampaignError(f"no stress-path programme makes step kind {kind!r}")

    def shared_gas(self, series: str) -> tuple | None:
        """The group of series that share a jammed gas with ``series`` in this campaign, as a key, or None.

        With the built-in preparation, A, A0 and C of one seed start from the same jammed gas
        (:data:`beadpack.protocols.series.SHARED_GAS`) when they are prepared at the same pressure: the plan
        computes it once per sample, in a ``gas`` step, and their preparations start from it.  None when
        the series shares it with no other series of the campaign.
        """
        if self.protocol.get("prepare") not in (None, DEFAULT_PREPARE) or series not in SHARED_GAS:
            return None
        key = (SHARED_GAS[series], self.prep_pressure(series))
        mates = [s for s in self.series if s in SHARED_GAS and (SHARED_GAS[s], self.prep_pressure(s)) == key]
        return key if len(mates) > 1 else None

    def step_count(self) -> int:
        """Number of steps of the campaign (what :func:`beadpack.study.plan.build_plan` makes)."""
        per_sample = sum(1 + sum(1 + len(self.measurements(s, P, b)) for P, b in self.levels(s)) for s in self.series)
        gas = len({self.shared_gas(s) for s in self.series} - {None})
        return self.samples * (per_sample + gas)


def triaxial_kind(programme: dict) -> str:
    """Step kind of a triaxial programme: ``triaxial`` (a single ``[measure.triaxial]`` table) or
    ``triaxial_NAME`` (one of the named ``[[measure.triaxial]]`` programmes)."""
    return f"triaxial_{programme['name']}" if programme["name"] else "triaxial"


def path_kind(programme: dict) -> str:
    """Step kind of a stress-path programme (``[[measure.path]]``): ``path_NAME``."""
    return f"path_{programme['name']}"


def is_path_kind(kind: str) -> bool:
    """Whether a step kind runs a stress-path programme."""
    return kind.startswith("path_")


def _round_sig(x: float) -> float:
    # half-decade levels 10^(k/2) p0 printed and hashed the same on every platform
    return float(f"{x:.12g}")


def _same_level(p: float, q: float) -> bool:
    return abs(p - q) <= 1e-6 * q


# ---------------------------------------------------------------------------
# the functions the keys reach (shared by the validation and the steps)
# ---------------------------------------------------------------------------


_REF = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*:[A-Za-z_]\w*")


def resolve_function(ref: str) -> Callable:
    """The function named ``"package.module:function"`` (imported); :class:`ParameterError` if it is none."""
    if not isinstance(ref, str) or not _REF.fullmatch(ref):
        raise ParameterError(f"{show(ref)} does not name a function as 'package.module:function'")
    mod, _, name = ref.partition(":")
    try:
        fn = getattr(importlib.import_module(mod), name)
    except Exception as exc:  # noqa: BLE001 - importing user code can raise anything; one clear line
        raise ParameterError(f"{show(ref)} cannot be imported ({type(exc).__name__}: {exc})") from None
    if not callable(fn):
        raise ParameterError(f"{show(ref)} is not callable")
    return fn


def protocol_kwargs(protocol: dict, target: str) -> dict:
    """Keyword arguments that the spec's protocol keys give to ``target`` (``"prepare"`` or
    ``"compress_to"``): every key that names it and is set (unset keys leave the function's default).

    ``material`` (stored as its fields) is given as a :class:`~beadpack.core.material.Material`.
    """
    from beadpack.core.material import Material

    kw = {k: protocol[k] for k, ts in PROTOCOL_TARGETS.items() if target in ts and protocol.get(k) is not None}
    if "material" in kw:
        kw["material"] = Material(**kw["material"])
    return kw


def moduli_kwargs(options: dict, *, frictionless: bool) -> dict:
    """Keyword arguments of :func:`beadpack.elastic.moduli.moduli` for the normalised
    ``[measure.moduli]`` options, with the variant's ``frictionless``."""
    from beadpack.elastic.moduli import MODULI_CRITERIA
    from beadpack.elastic.options import SolverOptions, StiffnessModel

    return {
        "model": StiffnessModel(frictionless=frictionless, **options["model"]),
        "solver": SolverOptions(**options["solver"]),
        "criteria": dataclasses.replace(MODULI_CRITERIA, **options["criteria"]),
        "strict": options["strict"],
    }


# ---------------------------------------------------------------------------
# checks: one line, prefixed with the spec's source
# ---------------------------------------------------------------------------


def _one_line(text: str) -> str:
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _err(src: str, msg: str) -> SpecError:
    return SpecError(_one_line(f"{src}: {msg}"))


def _check(src: str, fn: Callable, *args, **kw):
    """``fn(*args, **kw)`` (a :mod:`beadpack.core.validate` check); its error prefixed with ``src``."""
    try:
        return fn(*args, **kw)
    except ParameterError as exc:
        raise _err(src, str(exc)) from None


def _check_keys(src: str, where: str, d: dict, allowed) -> None:
    for k in d:
        if k not in allowed:
            raise _err(src, f"unknown key {show(str(k))} in {where} (allowed: {', '.join(sorted(allowed))})")


def _span(low: float, high: float, low_open: bool, high_open: bool) -> str:
    lb = "(" if low_open or low == -math.inf else "["
    hb = ")" if high_open or high == math.inf else "]"
    return f"{lb}{low:g}, {high:g}{hb}"


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _number(src: str, key: str, v: Any, low: float = -math.inf, high: float = math.inf, *,
            low_open: bool = False, high_open: bool = False) -> float:  # fmt: skip
    if not _is_number(v):
        raise _err(src, f"{key} = {show(v)} is not a number (allowed range {_span(low, high, low_open, high_open)})")
    return _check(src, check_range, key, v, low, high, low_open=low_open, high_open=high_open)


def _integer(src: str, key: str, v: Any, low: int | None = None, high: int | None = None) -> int:
    if not _is_number(v):
        lo, hi = "-inf" if low is None else low, "inf" if high is None else high
        raise _err(src, f"{key} = {show(v)} must be an integer (allowed range [{lo}, {hi}])")
    if (isinstance(v, int) or math.isfinite(v)) and abs(v) >= 2**63:  # a short message, not 300 digits
        lo, hi = "-inf" if low is None else low, 2**63 - 1 if high is None else high
        digits = int(abs(v).bit_length() * math.log10(2)) + 1 if isinstance(v, int) else 0
        shown = f"{v:.3g}" if isinstance(v, float) else f"an integer of about {digits} digits"
        raise _err(src, f"{key} = {shown} is outside the allowed range [{lo}, {hi}]")
    return _check(src, check_int, key, v, low, high)


def _pressure(src: str, key: str, v: Any) -> float:
    if not (_is_number(v) or isinstance(v, str)):
        raise _err(src, f"{key} = {show(v)} is not a pressure (a number of Pa, or a string such as '10kPa')")
    p = _check(src, parse_pressure, v, key)
    if not p > 0:
        raise _err(src, f"{key} = {show(v)} must be a positive pressure (allowed range (0, inf) Pa)")
    return p


def _bool(src: str, key: str, v: Any) -> bool:
    return _check(src, check_bool, key, v)


def _table(src: str, key: str, v: Any) -> dict:
    if not isinstance(v, dict):
        raise _err(src, f"{key} = {show(v)} must be a table")
    return v


def _keyword_parameters(fn: Callable) -> tuple[set, bool]:
    """Names ``fn`` takes by keyword, and whether it takes any keyword (``**kw``)."""
    params = inspect.signature(fn).parameters.values()
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return names, any(p.kind is p.VAR_KEYWORD for p in params)


# ---------------------------------------------------------------------------
# parse_spec
# ---------------------------------------------------------------------------

_TOP_KEYS = {"name", "description", "output", "n", "samples", "seeds", "series", "pressure", "measure", "protocol"}
_PRESSURE_KEYS = {"preset", "levels", "start", "peak", "per_decade", "prep", "series"}
_MEASURE_KEYS = {"analyse", "moduli", "triaxial", "path"}
_PROTOCOL_KEYS = set(PROTOCOL_TARGETS) | {"require_equilibrium", "prepare"}
_MODULI_KEYS = {"enabled", "frictionless_series", "model", "solver", "criteria", "strict"}
#: criteria of the moduli's equilibrium check (the other two do not apply: see moduli())
_MODULI_CRITERIA_KEYS = ("force_tol", "torque_tol")


def parse_spec(data: dict, *, source: str = "<spec>", base_dir: str | os.PathLike = ".") -> CampaignSpec:
    """Validate a spec given as a dict (the parsed TOML); raises :class:`SpecError` with one line.

    Every key is checked here, the measurement and protocol options included, so a spec that
    passes runs its steps with the values it states (or is refused for a reason that is not in
    the spec: a failed step, a full disk).
    """
    src = _one_line(str(source))
    if not isinstance(data, dict):
        raise _err(src, "the spec must be a TOML table")
    _check_keys(src, "the top level", data, _TOP_KEYS)
    for req in ("n", "samples", "series", "pressure"):
        if req not in data:
            raise _err(src, f"missing key '{req}'")
    name = data.get("name", Path(src).stem if src != "<spec>" else "campaign")
    if (not isinstance(name, str) or not name.strip() or name in (".", "..") or any(c in name for c in "/\\")
            or not name.isprintable()):  # fmt: skip
        raise _err(src, f"name = {show(name)} must be a non-empty string of printable characters without slashes")
    output = data.get("output", f"results/{name}")
    if not isinstance(output, str) or not output.strip() or not output.isprintable():
        raise _err(src, f"output = {show(output)} must be a folder path (printable characters)")
    try:
        Path(output).expanduser()
    except RuntimeError as exc:  # ~user that does not exist
        raise _err(src, f"output = {show(output)} cannot be expanded ({exc})") from None
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise _err(src, f"description = {show(desc)} must be a string")

    n = _integer(src, "n", data["n"], 2)
    n = _check(src, check_grain_count, "n", n)
    samples = _integer(src, "samples", data["samples"], 1, MAX_STEPS)
    seeds = _parse_seeds(src, data.get("seeds", 1), samples)
    series = _parse_series(src, data["series"])

    pr = _parse_pressure(src, data["pressure"], "pressure")
    by = pr.pop("series", None)
    by = {} if by is None else _table(src, "pressure.series", by)
    pr["series"] = {}
    for s_name, sub in by.items():
        if s_name not in series:
            raise _err(src, f"pressure.series.{s_name}: {show(s_name)} is not one of the campaign's series {series}")
        pr["series"][s_name] = _parse_pressure(src, sub, f"pressure.series.{s_name}", nested=True)

    me = _table(src, "measure", data.get("measure", {}))
    _check_keys(src, "table measure", me, _MEASURE_KEYS)
    measure: dict[str, Any] = {"analyse": _bool(src, "measure.analyse", me.get("analyse", True))}
    measure["moduli"] = _parse_moduli(src, me.get("moduli", True), series)
    measure["triaxial"] = _parse_triaxial_programmes(src, me.get("triaxial", False), series)
    measure["path"] = _parse_path_programmes(src, me.get("path"), series)

    protocol = _parse_protocol(src, data.get("protocol", {}), series, n)

    spec = CampaignSpec(
        name=name, output=output, n=n, samples=samples, seeds=seeds, series=tuple(series), pressure=pr,
        measure=measure, protocol=protocol, description=desc, source=src, base_dir=str(base_dir),
    )  # fmt: skip
    for s in spec.series:
        where = f"pressure.series.{s}" if s in pr["series"] else "pressure"
        path = spec._path(s)
        if path.get("levels") is None and spec._start(s) > path["peak"]:
            start = path["start"]
            what = f"the preparation pressure {spec.prep_pressure(s):g} Pa of series {s}" if start == "prep" else ""
            raise _err(src, f"{where}.peak = {path['peak']:g} Pa is below {where}.start = "
                            f"{what or f'{start:g} Pa'}; the peak must be at least the start")  # fmt: skip
    for prog in measure["triaxial"] or ():
        where = f"measure.triaxial.{prog['name']}" if prog["name"] else "measure.triaxial"
        own = prog["series"] if prog["series"] is not None else spec.series
        all_p = {p for s in own for p, _ in spec.levels(s)}
        for p in prog["at"] or ():
            if not any(_same_level(p, q) for q in all_p):
                raise _err(src, f"{where}.at = {p:g} Pa is not one of the pressure levels of series {list(own)}")
    for prog in measure["path"] or ():
        own = prog["series"] if prog["series"] is not None else spec.series
        on_branch = {p for s in own for p, b in spec.levels(s) if prog["branch"] in ("both", b)}
        for k, p in enumerate(prog["at"]):
            if not any(_same_level(p, q) for q in on_branch):
                branch = "" if prog["branch"] == "both" else f" on the {prog['branch']!r} branch"
                raise _err(src, f"measure.path.{prog['name']}.at[{k}] = {p:g} Pa is not one of the pressure levels"
                                f"{branch} of series {list(own)} (levels: "
                                f"{', '.join(f'{q:g}' for q in sorted(on_branch))} Pa)")  # fmt: skip
    steps = spec.step_count()
    if steps > MAX_STEPS:
        raise _err(src, f"the campaign would have {steps} steps (samples = {samples}, {len(series)} series and their "
                        f"pressure levels); the allowed range is [1, {MAX_STEPS}]")  # fmt: skip
    return spec


def _parse_seeds(src: str, raw: Any, samples: int) -> tuple[int, ...]:
    if isinstance(raw, list):
        seeds = tuple(_check(src, check_seed, f"seeds[{k}]", _typed_int(src, f"seeds[{k}]", s)) for k, s in
                      enumerate(raw))  # fmt: skip
        if len(seeds) != samples:
            raise _err(src, f"seeds has {len(seeds)} entries but samples = {samples}")
        if len(set(seeds)) != len(seeds):
            raise _err(src, f"seeds = {list(seeds)} repeats a seed")
        return seeds
    s0 = _integer(src, "seeds", raw, 0, SEED_MAX - samples + 1)
    return tuple(range(s0, s0 + samples))


def _typed_int(src: str, key: str, v: Any) -> Any:
    if not _is_number(v):
        raise _err(src, f"{key} = {show(v)} must be an integer")
    return v


def _parse_series(src: str, series: Any) -> list[str]:
    if isinstance(series, str):
        series = [series]
    if not isinstance(series, list) or not series:
        raise _err(src, f"series = {show(series)} must be a non-empty list of {', '.join(KNOWN_SERIES)}")
    for s in series:
        if not isinstance(s, str) or s not in KNOWN_SERIES:
            raise _err(src, f"unknown series {show(s)} (allowed: {', '.join(KNOWN_SERIES)})")
    if len(set(series)) != len(series):
        raise _err(src, f"series = {series} repeats a series")
    return list(series)


def _parse_pressure(src: str, pr: Any, where: str, nested: bool = False) -> dict:
    if isinstance(pr, str | list):
        pr = {"preset": pr} if isinstance(pr, str) else {"levels": pr}
    if not isinstance(pr, dict):
        raise _err(src, f"{where} = {show(pr)} must be a table, a preset name or a list of pressures (Pa)")
    _check_keys(src, f"table {where}", pr, _PRESSURE_KEYS - {"series"} if nested else _PRESSURE_KEYS)
    pr = dict(pr)
    if ("preset" in pr) == ("levels" in pr):
        raise _err(src, f"table {where} needs exactly one of 'preset' (cycle, compression) or 'levels' (list of Pa)")
    if "levels" in pr:
        lv = pr["levels"]
        if not isinstance(lv, list) or not lv:
            raise _err(src, f"{where}.levels = {show(lv)} must be a non-empty list of pressures (Pa)")
        if len(lv) > MAX_STEPS:
            raise _err(src, f"{where}.levels has {len(lv)} levels; the allowed range is [1, {MAX_STEPS}]")
        pr["levels"] = [_pressure(src, f"{where}.levels[{k}]", v) for k, v in enumerate(lv)]
        for k in ("start", "peak", "per_decade"):
            if k in pr:
                raise _err(src, f"{where}.{k} only applies to a preset, not to an explicit 'levels' list")
    else:
        if not isinstance(pr["preset"], str) or pr["preset"] not in PRESETS:
            raise _err(src, f"unknown pressure preset {show(pr['preset'])} (allowed: {', '.join(PRESETS)})")
        start = pr.get("start", "prep")
        pr["start"] = start if start == "prep" else _pressure(src, f"{where}.start", start)
        pr["peak"] = _pressure(src, f"{where}.peak", pr.get("peak", 1e8))
        pr["per_decade"] = _integer(src, f"{where}.per_decade", pr.get("per_decade", 2), 1, 20)
    pr["prep"] = None if pr.get("prep") is None else _pressure(src, f"{where}.prep", pr["prep"])
    return pr


def _parse_moduli(src: str, mo: Any, series: list) -> dict | None:
    """``[measure.moduli]``: ``model``, ``solver``, ``criteria`` tables, ``strict``, built into the
    options objects of :func:`~beadpack.elastic.moduli.moduli` now, so a bad value fails here."""
    from beadpack.elastic.moduli import MODULI_CRITERIA
    from beadpack.elastic.options import SolverOptions, StiffnessModel

    if isinstance(mo, bool):
        mo = {"enabled": mo}
    if not isinstance(mo, dict):
        raise _err(src, f"measure.moduli = {show(mo)} must be true, false or a table of moduli options")
    _check_keys(src, "table measure.moduli", mo, _MODULI_KEYS)
    if not _bool(src, "measure.moduli.enabled", mo.get("enabled", True)):
        return None
    fs = mo.get("frictionless_series", ["A0"] if "A0" in series else [])
    if not isinstance(fs, list) or any(not isinstance(s, str) for s in fs):
        raise _err(src, f"measure.moduli.frictionless_series = {show(fs)} must be a list of series names")
    for s in fs:
        if s not in series:
            raise _err(src, f"measure.moduli.frictionless_series: {show(s)} is not one of the campaign's series "
                            f"{series}")  # fmt: skip
    if len(set(fs)) != len(fs):
        raise _err(src, f"measure.moduli.frictionless_series = {fs} repeats a series")
    model = _options(src, "measure.moduli.model", mo.get("model", {}), StiffnessModel, exclude={"frictionless"})
    solver = _options(src, "measure.moduli.solver", mo.get("solver", {}), SolverOptions)
    crit = _table(src, "measure.moduli.criteria", mo.get("criteria", {}))
    _check_keys(src, "table measure.moduli.criteria", crit, _MODULI_CRITERIA_KEYS)
    crit = {k: _number(src, f"measure.moduli.criteria.{k}", v, 0.0, math.inf, low_open=True) for k, v in crit.items()}
    _check(src, dataclasses.replace, MODULI_CRITERIA, **crit)
    options = {"model": model, "solver": solver, "criteria": crit,
               "strict": _bool(src, "measure.moduli.strict", mo.get("strict", False))}  # fmt: skip
    _check(src, moduli_kwargs, options, frictionless=True)
    return {"options": options, "frictionless_series": fs}


def _options(src: str, where: str, given: Any, cls: type, exclude: set = frozenset()) -> dict:
    """The keys of table ``where``, checked by building ``cls`` (an options dataclass) from them.

    Returns the given keys with the values ``cls`` normalised them to.  The error of a bad
    field names the spec key (``where.field``) instead of the class.
    """
    given = _table(src, where, given)
    fields = {f.name for f in dataclasses.fields(cls)} - set(exclude)
    _check_keys(src, f"table {where}", given, fields)
    for k, v in given.items():
        if isinstance(v, dict | list):
            raise _err(src, f"{where}.{k} = {show(v)} must be a single value")
        try:
            cls(**{k: v})
        except ParameterError as exc:
            raise _err(src, str(exc).replace(f"{cls.__name__}.{k}", f"{where}.{k}", 1)) from None
    obj = _check(src, cls, **given)
    return {k: getattr(obj, k) for k in given}


# -- triaxial ------------------------------------------------------------------

#: the keyword options of :func:`beadpack.experiments.triaxial.triaxial_test` a spec may set, and their checks
#: (``moduli`` is left out: the test computes E*, ν* of the state itself).  ``test_campaign`` checks that
#: these are exactly the function's options, so a new option cannot be silently unknown here.
_TRIAXIAL_NUMBERS = {
    # key: (low, high, low_open, high_open); ranges as triaxial_test checks them
    "max_strain": (0.0, 0.1, True, False),
    "inertia": (0.0, 0.1, True, False),
    "first_strain": (0.0, 0.1, True, True),
    "growth_time": (0.0, math.inf, True, False),
    "cell_inertia": (0.0, math.inf, True, False),
    "settle_time": (0.0, math.inf, False, False),
    "window": (0.0, 0.5, True, True),
    "fit_max_strain": (0.0, math.inf, True, False),
    "initial_network_strain": (0.0, 0.1, True, False),
    "tolerance": (0.0, 1.0, True, True),
    "isotropic_inertia": (0.0, math.inf, True, False),
}
_TRIAXIAL_FLAGS = ("initial_contacts_only", "isotropic", "refuse_unequilibrated", "sliding_moduli", "refine_start")
TRIAXIAL_OPTIONS = (*_TRIAXIAL_NUMBERS, *_TRIAXIAL_FLAGS, "n_points", "unload_at")


_PROGRAMME_NAME = re.compile(r"[a-z][a-z0-9_]{0,39}")


def _programme_scope(src: str, where: str, own: Any, branch: Any, series: list) -> tuple[list | None, str]:
    """A named programme's ``series`` (None: all; else distinct series of the campaign, in campaign order)
    and ``branch`` (``up``, ``down`` or ``both``), checked; shared by the triaxial and the path programmes."""
    if own is not None:
        if not isinstance(own, list) or not own or any(s not in series for s in own) or len(set(own)) < len(own):
            raise _err(src, f"{where}.series = {show(own)} must be a list of distinct series of the campaign "
                            f"{series}")  # fmt: skip
        own = [s for s in series if s in own]
    if branch not in ("up", "down", "both"):
        raise _err(src, f"{where}.branch = {show(branch)} must be one of 'up', 'down', 'both'")
    return own, branch


def _parse_triaxial_programmes(src: str, tr: Any, series: list) -> list[dict] | None:
    """``[measure.triaxial]`` (one programme, step kind ``triaxial``) or ``[[measure.triaxial]]`` (named
    programmes, each with its own ``series``, ``at``, ``branch`` (``up``, the default, ``down`` or
    ``both``) and options: step kinds ``triaxial_NAME``)."""
    if not isinstance(tr, list):
        prog = _parse_triaxial(src, tr)
        return None if prog is None else [{"name": "", "series": None, **prog}]
    if not tr:
        raise _err(src, "measure.triaxial = [] must name at least one programme")
    progs: list[dict] = []
    for k, item in enumerate(tr):
        if not isinstance(item, dict):
            raise _err(src, f"measure.triaxial[{k}] = {show(item)} must be a table of triaxial options")
        item = dict(item)
        name = item.pop("name", None)
        if not isinstance(name, str) or not _PROGRAMME_NAME.fullmatch(name):
            raise _err(src, f"measure.triaxial[{k}].name = {show(name)} must be a lower-case identifier "
                            "(a-z, 0-9, _; at most 40 characters)")  # fmt: skip
        if any(p["name"] == name for p in progs):
            raise _err(src, f"measure.triaxial[{k}].name = {name!r} repeats a programme name")
        where = f"measure.triaxial.{name}"
        own, branch = _programme_scope(src, where, item.pop("series", None), item.pop("branch", "up"), series)
        prog = _parse_triaxial(src, item, where)
        if prog is not None:
            progs.append({"name": name, "series": own, "branch": branch, **prog})
    return progs or None


def _parse_triaxial(src: str, tr: Any, where: str = "measure.triaxial") -> dict | None:
    if isinstance(tr, bool):
        tr = {"enabled": tr}
    if not isinstance(tr, dict):
        raise _err(src, f"{where} = {show(tr)} must be true, false or a table of triaxial options")
    _check_keys(src, f"table {where}", tr, {*TRIAXIAL_OPTIONS, "at", "enabled"})
    tr = dict(tr)
    if not _bool(src, f"{where}.enabled", tr.pop("enabled", True)):
        return None
    at = tr.pop("at", None)
    if at is not None:
        if not isinstance(at, list) or not at:
            raise _err(src, f"{where}.at = {show(at)} must be a non-empty list of pressure levels (Pa)")
        at = [_pressure(src, f"{where}.at[{k}]", v) for k, v in enumerate(at)]
    opts: dict[str, Any] = {}
    for k, v in tr.items():
        key = f"{where}.{k}"
        if k in _TRIAXIAL_FLAGS:
            opts[k] = _bool(src, key, v)
        elif k == "n_points":
            opts[k] = _integer(src, key, v, 3, 10**6)
        elif k == "unload_at":
            if not isinstance(v, list):
                raise _err(src, f"{key} = {show(v)} must be a list of axial strains")
            opts[k] = [_number(src, f"{key}[{j}]", u, 0.0, 0.1, low_open=True) for j, u in enumerate(v)]
        else:
            lo, hi, lo_open, hi_open = _TRIAXIAL_NUMBERS[k]
            opts[k] = _number(src, key, v, lo, hi, low_open=lo_open, high_open=hi_open)
    # the ranges that depend on another option (defaults from the function's signature)
    from beadpack.experiments.triaxial import triaxial_test

    defaults = {k: p.default for k, p in inspect.signature(triaxial_test).parameters.items()}
    eff = {**defaults, **opts}
    first, top = eff["first_strain"], eff["max_strain"]
    if not first < top:
        raise _err(src, f"{where}.first_strain = {first:g} must be below measure.triaxial.max_strain = "
                        f"{top:g} (allowed range (0, {top:g}))")  # fmt: skip
    if eff["fit_max_strain"] < first:
        raise _err(src, f"{where}.fit_max_strain = {eff['fit_max_strain']:g} is below first_strain = "
                        f"{first:g} (allowed range [{first:g}, inf))")  # fmt: skip
    for u in opts.get("unload_at", ()):
        if not first <= u <= top:
            raise _err(src, f"{where}.unload_at = {u:g} is outside the allowed range [{first:g}, {top:g}] "
                            "(first_strain, max_strain)")  # fmt: skip
    if opts.get("initial_network_strain") is not None and opts["initial_network_strain"] < first:
        raise _err(src, f"{where}.initial_network_strain = {opts['initial_network_strain']:g} is outside "
                        f"the allowed range [{first:g}, 0.1]")  # fmt: skip
    return {"options": opts, "at": at}


# -- stress paths ----------------------------------------------------------------

#: spec keys of a ``[[measure.path]]`` programme that are not options of the path
_PATH_PROGRAMME_KEYS = ("name", "series", "at", "branch")
#: spec key -> :class:`~beadpack.experiments.path.PathOptions` field, where they differ (``path`` is the
#: CLI's ``--path``, the field ``kind``)
_PATH_FIELD = {"path": "kind"}


def path_option_keys() -> tuple[str, ...]:
    """The option keys of a ``[[measure.path]]`` table: the fields of ``PathOptions`` (``kind`` as ``path``)."""
    from beadpack.experiments.path import PathOptions

    back = {v: k for k, v in _PATH_FIELD.items()}
    return tuple(back.get(f.name, f.name) for f in dataclasses.fields(PathOptions))


def _path_value(src: str, key: str, field: str, v: Any) -> Any:
    """The type of one path option (its range is checked by ``PathOptions``): TOML strings are no numbers."""
    if field in ("kind", "stop_kind"):
        if not isinstance(v, str):
            raise _err(src, f"{key} = {show(v)} must be a string")
        return v
    if field in ("stops", "ratios"):
        if not isinstance(v, list) or not v:
            what = "increasing numbers" if field == "stops" else "three numbers (Δσ₁, Δσ₂, Δσ₃)"
            raise _err(src, f"{key} = {show(v)} must be a non-empty list of {what}")
        return [_number(src, f"{key}[{j}]", x) for j, x in enumerate(v)]
    if field == "relax_max_steps":
        return _integer(src, key, v, 1, MAX_ENGINE_STEPS)
    return _number(src, key, v)


def _parse_path_programmes(src: str, raw: Any, series: list) -> list[dict] | None:
    """``[[measure.path]]``: named stress-path programmes (:func:`beadpack.experiments.path.run_path`), each with
    ``name``, ``series`` (default: all), ``at`` (levels, required), ``branch`` (``up``, the default, ``down`` or
    ``both``) and the options of ``PathOptions``, checked by building it: step kinds ``path_NAME``."""
    from beadpack.experiments.path import PathOptions

    if raw is None:
        return None
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise _err(src, f"measure.path = {show(raw)} must be a list of tables ([[measure.path]], each with a name)")
    allowed = {*_PATH_PROGRAMME_KEYS, *path_option_keys()}
    progs: list[dict] = []
    for k, item in enumerate(raw):
        if not isinstance(item, dict):
            raise _err(src, f"measure.path[{k}] = {show(item)} must be a table of path options")
        name = item.get("name")
        if not isinstance(name, str) or not _PROGRAMME_NAME.fullmatch(name):
            raise _err(src, f"measure.path[{k}].name = {show(name)} must be a lower-case identifier "
                            "(a-z, 0-9, _; at most 40 characters)")  # fmt: skip
        if any(p["name"] == name for p in progs):
            raise _err(src, f"measure.path[{k}].name = {name!r} repeats a programme name")
        where = f"measure.path.{name}"
        _check_keys(src, f"table {where}", item, allowed)
        own, branch = _programme_scope(src, where, item.get("series"), item.get("branch", "up"), series)
        at = item.get("at")
        if not isinstance(at, list) or not at:
            raise _err(src, f"{where}.at = {show(at)} must be a non-empty list of pressure levels (Pa), "
                            "each one of the series' levels")  # fmt: skip
        at = [_pressure(src, f"{where}.at[{j}]", v) for j, v in enumerate(at)]
        given = {}
        for key, v in item.items():
            if key in _PATH_PROGRAMME_KEYS:
                continue
            field = _PATH_FIELD.get(key, key)
            given[field] = _path_value(src, f"{where}.{key}", field, v)
        try:
            opts = PathOptions(**given)
        except ParameterError as exc:  # its message starts with the option's name: the CLI's, as the spec's
            raise _err(src, f"{where}.{exc}") from None
        full = opts.to_dict()
        progs.append({"name": name, "series": own, "at": at, "branch": branch,
                      "options": {f: full[f] for f in given}})  # fmt: skip
    return progs


# -- protocol ------------------------------------------------------------------


def _parse_protocol(src: str, po: Any, series: list, n: int) -> dict:
    po = _table(src, "protocol", po)
    _check_keys(src, "table protocol", po, _PROTOCOL_KEYS)
    protocol: dict[str, Any] = {k: None for k in PROTOCOL_TARGETS}
    checks = {
        "inertia": lambda k, v: _number(src, k, v, 0.0, 1.0, low_open=True),
        "cundall": lambda k, v: _number(src, k, v, 0.0, 1.0, high_open=True),
        "max_steps": lambda k, v: _integer(src, k, v, 1, MAX_ENGINE_STEPS),
        "gas_inertia": lambda k, v: _number(src, k, v, 0.0, 1.0, low_open=True),
        "phi0": lambda k, v: _number(src, k, v, 0.0, 0.55, low_open=True, high_open=True),
    }
    checks["diameter"] = lambda k, v: _number(src, k, v, 0.0, 1.0, low_open=True)
    checks["material"] = lambda k, v: _material(src, k, v)
    checks["psd"] = lambda k, v: _psd(src, k, v)
    checks["gas_finish"] = lambda k, v: _choice(src, k, v, ("md", "minimise"))
    checks["mass_floor"] = lambda k, v: _number(src, k, v, 0.0, 1.0)
    for k in PROTOCOL_TARGETS:
        if k in po:
            protocol[k] = checks[k](f"protocol.{k}", po[k])
    protocol["require_equilibrium"] = _bool(src, "protocol.require_equilibrium", po.get("require_equilibrium", False))
    ref = po.get("prepare")
    if ref is not None:
        try:
            resolve_function(ref)
        except ParameterError as exc:
            raise _err(src, f"protocol.prepare = {exc}") from None
    protocol["prepare"] = ref
    # every key set reaches its function, or the spec is refused
    kwargs = protocol_kwargs(protocol, "prepare")
    if ref is None:  # the built-in recipe: its options object checks the keys together
        from beadpack.protocols.series import PrepareOptions

        fields = {f.name for f in dataclasses.fields(PrepareOptions)}
        for k, v in kwargs.items():
            if k not in fields:  # pragma: no cover - test_campaign checks PROTOCOL_TARGETS against the fields
                raise _err(src, f"protocol.{k} = {show(v)} cannot be applied: PrepareOptions has no field '{k}'")
        _check(src, PrepareOptions, **kwargs)
    else:
        _check_callable(src, "protocol.prepare", ref, resolve_function(ref), kwargs, (series[0], n, 1e4), "prepare")
    _check_callable(src, "compress_to", COMPRESS_TO, resolve_function(COMPRESS_TO),
                    protocol_kwargs(protocol, "compress_to"), (None, 1e4), "compress_to")  # fmt: skip
    return protocol


def _choice(src: str, key: str, v: Any, choices: tuple[str, ...]) -> str:
    if v not in choices:
        raise _err(src, f"{key} = {show(v)} must be one of {', '.join(repr(c) for c in choices)}")
    return v


def _psd(src: str, key: str, v: Any) -> str:
    """``protocol.psd``: a grain-size distribution in the string form of
    :func:`beadpack.core.psd.parse_psd`, checked (a sieve file read, relative to the spec's folder) when the
    spec is read; kept as its string form, a sieve file by its absolute path."""
    from beadpack.core.psd import parse_psd

    if not isinstance(v, str):
        raise _err(src, f"{key} = {show(v)} must be a string such as 'bi:ratio=2,fraction=0.5' (docs/psd.md)")
    base = Path(src).parent if src != "<spec>" else None
    try:
        psd = parse_psd(v, base_dir=base)
    except ParameterError as exc:
        raise _err(src, f"{key}: {exc}") from None
    if psd.kind == "sieve":
        return f"sieve:{Path(psd.source).resolve()}"
    return psd.text()


def _check_callable(src: str, what: str, ref: str, fn: Callable, kwargs: dict, args: tuple, target: str) -> None:
    """Refuse the spec unless ``fn(*args, seed=..., **kwargs)`` binds: each protocol key must reach a parameter."""
    names, var_kw = _keyword_parameters(fn)
    for k, v in kwargs.items():
        if k not in names and not var_kw:
            raise _err(src, f"protocol.{k} = {show(v)} cannot be applied: {ref} has no parameter '{k}' "
                            f"(it takes: {', '.join(sorted(names)) or 'none'})")  # fmt: skip
    extra = {"seed": 0} if target == "prepare" else {}
    try:
        inspect.signature(fn).bind(*args, **extra, **kwargs)
    except TypeError as exc:
        form = "f(series, n, pressure, seed=...)" if target == "prepare" else "f(packing, pressure)"
        raise _err(src, f"{what} = {show(ref)} cannot be called as {form} ({exc})") from None


def _material(src: str, key: str, v: Any) -> dict:
    """``[protocol.material]``: the fields of :class:`~beadpack.core.material.Material` (E and rho in SI;
    E may be a string with a unit, ``"70GPa"``), checked by building it."""
    from beadpack.core.material import Material

    v = _table(src, key, v)
    _check_keys(src, f"table {key}", v, {f.name for f in dataclasses.fields(Material)})
    given = {}
    for k, x in v.items():
        given[k] = _pressure(src, f"{key}.{k}", x) if k == "E" else _number(src, f"{key}.{k}", x)
        try:
            Material(**{k: given[k]})
        except ParameterError as exc:
            raise _err(src, f"{key}.{exc}") from None
    m = _check(src, Material, **given)
    return {k: getattr(m, k) for k in given}


# ---------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------


def read_spec(path: str | os.PathLike) -> tuple[CampaignSpec, str]:
    """Read and validate a TOML campaign spec; returns the spec and the file's text.

    Relative ``output`` paths are relative to the working folder.  A missing or unreadable file,
    bytes that are not UTF-8 and text that is not TOML are one :class:`SpecError` line each.
    """
    src = _one_line(os.fsdecode(os.fspath(path))) if isinstance(path, str | os.PathLike) else show(path)
    try:
        p = check_input_file(path, name="spec")
    except ParameterError as exc:
        raise SpecError(_one_line(str(exc))) from None
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise _err(src, f"cannot be read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _err(src, f"is not UTF-8 text (byte {exc.start}: {raw[exc.start:exc.start + 1]!r}); "
                        "a spec is a TOML file") from None  # fmt: skip
    try:
        data = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer literal too long for int()
        raise _err(src, f"not valid TOML ({exc})") from None
    except RecursionError:
        raise _err(src, "not valid TOML (nested too deeply)") from None
    return parse_spec(data, source=src, base_dir=Path.cwd()), text


def load_spec(path: str | os.PathLike) -> CampaignSpec:
    """Read and validate a TOML campaign spec (see :func:`read_spec`)."""
    return read_spec(path)[0]


def spec_hash(spec: CampaignSpec) -> str:
    """SHA-256 of the normalised spec, output folder and name excluded (what decides the results)."""
    from beadpack.core.records import to_json

    d = spec.to_dict()
    for k in ("output", "name", "description"):
        d.pop(k)
    # keys added to the spec after a campaign started are hashed only when set, so that the campaign
    # (whose spec could not set them) still resumes with the newer code
    for table, key in _KEYS_HASHED_WHEN_SET:
        if d.get(table, {}).get(key) is None:
            d.get(table, {}).pop(key, None)
    return hashlib.sha256(to_json(d).encode()).hexdigest()


#: (table, key) of spec keys newer than the hash: left out of it while unset (``protocol.psd``, issue #15)
_KEYS_HASHED_WHEN_SET = (("protocol", "psd"), ("protocol", "gas_finish"), ("protocol", "mass_floor"),
                         ("measure", "path"))  # fmt: skip
