"""Pressures typed by people (beadpack.core.units): numbers and unit strings, one clear error otherwise."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from beadpack.core.errors import ParameterError
from beadpack.core.units import PRESSURE_UNITS, parse_pressure, parse_quantity


@pytest.mark.parametrize(
    "value,expected",
    [
        (1e4, 1e4),
        (10000, 1e4),
        ("1e4", 1e4),
        ("10kPa", 1e4),
        ("10 kPa", 1e4),
        (" 10 kPa ", 1e4),
        ("1 MPa", 1e6),
        ("1MPa", 1e6),
        ("100 Pa", 100.0),
        ("2.5GPa", 2.5e9),
        (".5kPa", 500.0),
        ("1bar", 1e5),
        ("1 atm", 101325.0),
        ("-5", -5.0),  # the sign is the caller's range check
        ("+3e-2 MPa", 3e4),
    ],
)
def test_accepted(value, expected):
    assert parse_pressure(value) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize(
    "value,fragment",
    [
        ("10 parsecs", "unknown unit 'parsecs' (use Pa, kPa, MPa or GPa)"),
        ("abc", "not a number"),
        ("nan", "finite"),
        ("inf", "finite"),
        ("-Infinity", "finite"),
        ("", "empty"),
        ("   ", "empty"),
        ("1e999", "too large"),
        ("10 kpa", "unknown unit 'kpa'"),  # prefixes are case-sensitive
        ("10 Mpa", "unknown unit 'Mpa'"),
        ("1e5e3", "unknown unit"),
        ("0x10", "unknown unit"),
        (float("nan"), "finite"),
        (float("inf"), "finite"),
        (10**400, "too large"),
        (True, "not a number"),
        (None, "not a number"),
        ([1e4], "not a number"),
    ],
)
def test_refused_with_one_line(value, fragment):
    with pytest.raises(ParameterError) as info:
        parse_pressure(value, "p_max")
    msg = str(info.value)
    assert msg.startswith("p_max = ") and fragment in msg and "\n" not in msg


def test_message_of_the_brief():
    with pytest.raises(ParameterError) as info:
        parse_pressure("10 parsecs")
    assert str(info.value) == "pressure = '10 parsecs': unknown unit 'parsecs' (use Pa, kPa, MPa or GPa)"


def test_numpy_scalars():
    np = pytest.importorskip("numpy")
    assert parse_pressure(np.float64(3.5)) == 3.5
    assert parse_pressure(np.int64(7)) == 7.0
    with pytest.raises(ParameterError):
        parse_pressure(np.float64("nan"))


def test_general_quantity():
    assert parse_quantity("3 mm", "m", "diameter", {"m": 1.0, "mm": 1e-3}) == pytest.approx(3e-3)
    assert parse_quantity(2, "m", "diameter") == 2.0
    with pytest.raises(ParameterError, match=r"diameter = '3 km': unknown unit 'km' \(use m, mm\)"):
        parse_quantity("3 km", "m", "diameter", {"m": 1.0, "mm": 1e-3})


# ---- properties ----

CASES = {"any": 0, "roundtrip": 0}


@settings(max_examples=600, deadline=None)
@given(
    st.one_of(
        st.text(),
        st.text(alphabet="0123456789.eE+- kMGPabtrm\t\n", max_size=16),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(),
        st.booleans(),
        st.none(),
        st.lists(st.floats(), max_size=2),
        st.builds(
            lambda x, u, sp: f"{x!r}{sp}{u}",
            st.floats(),
            st.sampled_from([*PRESSURE_UNITS, "pa", "kpa", ""]),
            st.sampled_from(["", " ", "  "]),
        ),  # fmt: skip
    )
)
def test_any_value_gives_a_float_or_a_parameter_error(value):
    CASES["any"] += 1
    try:
        v = parse_pressure(value, "pressure")
    except ParameterError as exc:
        msg = str(exc)
        assert msg.startswith("pressure = ") and "\n" not in msg
        return
    assert isinstance(v, float) and math.isfinite(v)


@settings(max_examples=400, deadline=None)
@given(
    st.floats(min_value=-1e290, max_value=1e290, allow_nan=False, allow_infinity=False),
    st.sampled_from(sorted(PRESSURE_UNITS)),
    st.sampled_from(["", " "]),
)
def test_formatted_values_round_trip(x, unit, space):
    CASES["roundtrip"] += 1
    text = f"{x!r}{space}{unit}"
    assert parse_pressure(text) == pytest.approx(x * PRESSURE_UNITS[unit], rel=1e-12, abs=0.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(min_value=-1e290, max_value=1e290, allow_nan=False, allow_infinity=False))
def test_g_format_in_kpa_round_trips(x):
    """The brief's check: ``f"{x:g} kPa"`` → 1e3·x within 1e-12 relative (of the value as formatted)."""
    text = f"{x:g} kPa"
    assert parse_pressure(text) == pytest.approx(1e3 * float(f"{x:g}"), rel=1e-12, abs=0.0)


def test_report_case_counts():
    # hypothesis ran the property tests above in this process (run with -s to see the counts)
    print(f"\nunits: {CASES['any']} arbitrary values, {CASES['roundtrip']} round trips")
