"""Property tests of the campaign spec parser (hypothesis): whatever a spec holds, reading it gives a
:class:`CampaignSpec` or one :class:`BeadpackError` line, never another exception.

Three sources of input: spec dicts (a valid spec whose real keys are replaced, at random, by values of
wrong types, NaN/inf, huge integers, negative numbers, unit strings and nested garbage), TOML text
written from such dicts or mutated, and arbitrary text and bytes in a spec file.
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from beadpack.core.errors import BeadpackError
from beadpack.study.spec import CampaignSpec, load_spec, parse_spec

VALID = {
    "name": "fuzz", "n": 40, "samples": 2, "seeds": [1, 2], "series": ["A0", "D"],
    "pressure": {"preset": "cycle", "start": "10kPa", "peak": 1e6, "per_decade": 2, "prep": 1e4},
    "measure": {"analyse": True, "moduli": {"frictionless_series": ["A0"], "model": {"receding": False},
                                           "solver": {"method": "auto", "seed": 0}, "criteria": {"force_tol": 1e-3},
                                           "strict": False},
                "triaxial": {"enabled": False, "max_strain": 1e-3}},
    "protocol": {"inertia": 1e-4, "cundall": 0.7, "max_steps": 100000, "gas_inertia": 1e-2, "phi0": 0.45,
                 "require_equilibrium": False, "diameter": 1e-3, "material": {"E": "70GPa", "nu": 0.3, "rho": 2500}},
}  # fmt: skip

#: every key path of the format (docs/campaigns.md), the per-series path and the option tables included
KEY_PATHS = [
    ("name",), ("description",), ("output",), ("n",), ("samples",), ("seeds",), ("series",), ("pressure",),
    ("measure",), ("protocol",), ("colour",),
    *[("pressure", k) for k in ("preset", "levels", "start", "peak", "per_decade", "prep", "series", "speed")],
    *[("pressure", "series", "D", k) for k in ("preset", "levels", "start", "peak", "per_decade", "prep")],
    ("pressure", "series", "Q"),
    *[("measure", k) for k in ("analyse", "moduli", "triaxial")],
    *[("measure", "moduli", k) for k in ("enabled", "frictionless_series", "model", "solver", "criteria", "strict",
                                         "eq_tol", "slip")],
    *[("measure", "moduli", "model", k) for k in ("receding", "slip", "slip_form", "sliding", "geometric",
                                                  "frictionless")],
    *[("measure", "moduli", "solver", k) for k in ("method", "null_space", "seed")],
    *[("measure", "moduli", "criteria", k) for k in ("force_tol", "torque_tol", "stress_tol")],
    *[("measure", "triaxial", k) for k in ("enabled", "at", "max_strain", "inertia", "n_points", "first_strain",
                                           "unload_at", "isotropic", "window", "tolerance", "fit_max_strain",
                                           "initial_network_strain", "moduli", "out_dir")],
    *[("protocol", k) for k in ("inertia", "cundall", "max_steps", "gas_inertia", "phi0", "require_equilibrium",
                                "diameter", "material", "prepare")],
    *[("protocol", "material", k) for k in ("E", "nu", "rho", "G")],
]  # fmt: skip

UNIT_STRINGS = [
    "10kPa",
    "1 MPa",
    "2.5GPa",
    "1e5",
    "-3kPa",
    "0 Pa",
    "1e999 Pa",
    "10 parsecs",
    "kPa",
    "",
    " ",
    "nan",
    "inf",
    "prep",
    "cycle",
    "compression",
    "A0",
    "D",
    "Z",
    "auto",
    "mu",
    "1_000",
    "10 kpa",
    "\n",
    "\x00",
]
#: values of protocol.prepare: it is imported, so only names that are safe to import
PREPARE_REFS = [
    "",
    ":",
    "a:",
    ":b",
    "nosuch_module_xyz:f",
    "math:pi",
    "math:sqrt",
    "json:dumps",
    "beadpack.protocols.series:prepare",
    "beadpack.protocols.series:SERIES",
    "os.path:join",
    5,
    None,
]
SAFE_KEYS = st.text(max_size=8).filter(lambda k: k != "prepare")

scalars = st.one_of(
    st.none(), st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30), st.sampled_from([0, -1, 1, 2, 3, 2**31, 2**63, 10**400]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -0.0]),
    st.text(max_size=12), st.sampled_from(UNIT_STRINGS),
)  # fmt: skip
garbage = st.recursive(
    scalars, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(SAFE_KEYS, inner, max_size=4), max_leaves=12
)


def _set(d: dict, path: tuple, value) -> None:
    for k in path[:-1]:
        nxt = d.get(k)
        if not isinstance(nxt, dict):
            nxt = {}
            d[k] = nxt
        d = nxt
    d[path[-1]] = value


#: values that some keys accept, so that the accepting path is exercised too
PLAUSIBLE = st.sampled_from([True, False, 0, 1, 2, 3, 40, 1e-3, 0.3, 1e4, 1e5, "10kPa", "1 MPa", "cycle", "compression",
                             "prep", "auto", "cg", "mu", [1e4, 1e5], ["10kPa", 2e5, 1e4], ["A0"], ["D"], ["A0", "D"],
                             [1, 2], {}, {"preset": "compression"}, {"levels": [1e5]}])  # fmt: skip


@st.composite
def spec_dicts(draw):
    d = json.loads(json.dumps(VALID))
    for path in draw(st.lists(st.sampled_from(KEY_PATHS), max_size=6, unique=True)):
        if path == ("protocol", "prepare"):
            value = draw(st.sampled_from(PREPARE_REFS))
        else:
            # a copy: the sampled values are shared objects, and a spec must not contain itself
            value = copy.deepcopy(draw(garbage | PLAUSIBLE))
            if path == ("protocol",) and isinstance(value, dict):
                value.pop("prepare", None)
        if draw(st.booleans()) and len(path) > 1 and draw(st.booleans()):
            parent = d
            for k in path[:-1]:
                parent = parent.get(k) if isinstance(parent, dict) else None
            if isinstance(parent, dict):
                parent.pop(path[-1], None)  # a missing key
                continue
        _set(d, path, value)
    return d


def _check(result_or_exc) -> None:
    event("refused" if isinstance(result_or_exc, BaseException) else "accepted")
    if isinstance(result_or_exc, BaseException):
        assert isinstance(result_or_exc, BeadpackError), repr(result_or_exc)
        msg = str(result_or_exc)
        assert msg and len(msg.splitlines()) == 1, msg
    else:
        assert isinstance(result_or_exc, CampaignSpec)


def _parse(data):
    try:
        return parse_spec(data, source="fuzz.toml")
    except Exception as exc:  # noqa: BLE001 - the property is about which exceptions
        return exc


def _load(path: Path):
    try:
        return load_spec(path)
    except Exception as exc:  # noqa: BLE001
        return exc


# -- TOML text from a dict ---------------------------------------------------


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v if x is not None) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}" for k, x in v.items() if x is not None) + "}"
    return '"none"'


def _toml(d: dict) -> str:
    return "\n".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in d.items() if v is not None) + "\n"


TOML_LITERALS = ["inf", "-inf", "nan", "+nan", "1e999", "-0", "0x1F", "1_000", "1979-05-27T07:32:00Z", "07:32:00",
                 "1979-05-27", '"10kPa"', "[1,", "{", "}", "[[x]]", "[pressure]", "'''", '"\\u00e9"', "true", "= 3",
                 "9" * 5000]  # fmt: skip

_DIR = Path(tempfile.mkdtemp(prefix="spec_fuzz-"))


@pytest.fixture(scope="module", autouse=True)
def _remove_the_files():
    yield
    shutil.rmtree(_DIR, ignore_errors=True)


FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@settings(FUZZ, max_examples=400)
@given(spec_dicts())
def test_spec_dicts_parse_or_refuse_in_one_line(data):
    _check(_parse(data))


@settings(FUZZ, max_examples=200)
@given(garbage)
def test_anything_as_a_spec_is_refused_in_one_line(data):
    _check(_parse(data))


@settings(FUZZ, max_examples=150)
@given(spec_dicts())
def test_toml_files_of_spec_dicts(data):
    f = _DIR / "dict.toml"
    f.write_text(_toml(data), encoding="utf-8")
    _check(_load(f))


@settings(FUZZ, max_examples=300)
@given(st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(TOML_LITERALS)), min_size=1, max_size=4))
def test_mutated_toml_files(edits):
    text = _toml(VALID)
    for pos, lit in edits:
        k = pos % (len(text) + 1)
        text = text[:k] + lit + text[k:]
    f = _DIR / "mutated.toml"
    f.write_text(text, encoding="utf-8")
    _check(_load(f))


@settings(FUZZ, max_examples=300)
@given(st.text(max_size=400))
def test_any_text_as_a_spec_file(text):
    f = _DIR / "text.toml"
    f.write_text(text, encoding="utf-8")
    _check(_load(f))


@settings(FUZZ, max_examples=200)
@given(st.binary(max_size=400))
def test_any_bytes_as_a_spec_file(raw):
    f = _DIR / "bytes.toml"
    f.write_bytes(raw)
    _check(_load(f))


def test_the_valid_spec_is_valid():
    """The fuzz starts from a valid spec, so its cases that change nothing test the accepting path."""
    spec = parse_spec(json.loads(json.dumps(VALID)), source="fuzz.toml")
    assert spec.protocol["material"] == {"E": 70e9, "nu": 0.3, "rho": 2500.0}
    f = _DIR / "valid.toml"
    f.write_text(_toml(VALID), encoding="utf-8")
    assert load_spec(f).to_dict() == spec.to_dict()
