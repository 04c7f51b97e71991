"""The one place for input validation (beadpack.core.validate): any value gives a number or a ParameterError."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from beadpack.core.errors import ParameterError
from beadpack.core.validate import (
    SEED_MAX,
    check_grain_count,
    check_input_file,
    check_int,
    check_output_path,
    check_range,
    check_seed,
    machine_memory,
    show,
)

ANY = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.text(max_size=12),
    st.text(alphabet="0123456789.eE+-_ infa", max_size=10),
    st.booleans(),
    st.none(),
    st.lists(st.integers(), max_size=2),
    st.builds(np.float64, st.floats()),
    st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
)


def _one_line(exc: ParameterError, name: str) -> None:
    msg = str(exc)
    assert msg.startswith(f"{name} = ") and "\n" not in msg
    assert "np.float64" not in msg and "PosixPath" not in msg


@settings(max_examples=500, deadline=None)
@given(ANY, st.floats(-10, 10), st.floats(0, 20), st.booleans(), st.booleans(), st.booleans())
def test_check_range_any_value(value, low, width, low_open, high_open, allow_inf):
    high = low + width
    try:
        v = check_range("x", value, low, high, low_open=low_open, high_open=high_open, allow_inf=allow_inf)
    except ParameterError as exc:
        _one_line(exc, "x")
        return
    assert isinstance(v, float) and not math.isnan(v)
    assert (low < v if low_open else low <= v) and (v < high if high_open else v <= high)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_check_range_refuses_non_finite_unless_allowed(x):
    try:
        v = check_range("mu", x, 0.0, math.inf)
    except ParameterError:
        assert not (math.isfinite(x) and x >= 0)
        return
    assert math.isfinite(v) and v >= 0
    if x == math.inf:
        assert check_range("mu", x, 0.0, math.inf, allow_inf=True) == math.inf


@settings(max_examples=500, deadline=None)
@given(ANY, st.one_of(st.none(), st.integers(-100, 100)), st.one_of(st.none(), st.integers(-100, 100)))
def test_check_int_any_value(value, low, high):
    try:
        v = check_int("n", value, low, high)
    except ParameterError as exc:
        _one_line(exc, "n")
        return
    assert type(v) is int
    assert (low is None or v >= low) and (high is None or v <= high)


@pytest.mark.parametrize("value,expected", [(3, 3), (3.0, 3), ("12", 12), (" 7 ", 7), ("1e3", 1000),
                                            (np.int64(5), 5), (np.float64(4.0), 4)])  # fmt: skip
def test_check_int_accepts(value, expected):
    assert check_int("n", value) == expected


@pytest.mark.parametrize("value", [True, 4.5, "4.5", "abc", math.nan, math.inf, "inf", None, [3]])
def test_check_int_refuses(value):
    with pytest.raises(ParameterError, match="n = .* must be an integer"):
        check_int("n", value)


def test_seed_bounds():
    assert check_seed("seed", 0) == 0 and check_seed("seed", SEED_MAX) == SEED_MAX
    for bad in (-1, SEED_MAX + 1, 1.5, "x"):
        with pytest.raises(ParameterError, match="seed = "):
            check_seed("seed", bad)


def test_grain_count_names_the_memory_estimate():
    if not machine_memory():
        pytest.skip("machine memory unknown")
    with pytest.raises(
        ParameterError, match=r"n = 1000000000000 would need about .* GiB of memory.*allowed range is \[2, "
    ):
        check_grain_count("n", 10**12)
    for bad in (0, 1, -5):
        with pytest.raises(ParameterError, match=rf"n = {bad} is outside the allowed range \[2, inf\]"):
            check_grain_count("n", bad)
    assert check_grain_count("n", 1000) == 1000


def test_messages_show_values_not_reprs():
    with pytest.raises(ParameterError) as info:
        check_range("pressure", np.float64(-3.0), 0.0, math.inf, low_open=True)
    assert str(info.value) == "pressure = -3.0 is outside the allowed range (0, inf)"
    assert show(Path("a/b.h5")) == "a/b.h5" and show("x") == "'x'" and show(np.float64(2.5)) == "2.5"


# ---- output paths ----


def test_output_file_rules(tmp_path):
    f = tmp_path / "x.h5"
    assert check_output_path(f) == f  # new file in an existing folder
    deep = tmp_path / "new" / "deep" / "x.h5"
    with pytest.raises(ParameterError, match=r"the folder .*deep does not exist \(create it first\)"):
        check_output_path(deep)  # a mistyped folder is refused, not created...
    assert check_output_path(deep, parents=True) == deep  # ... unless the command makes it
    with pytest.raises(ParameterError, match="does not exist"):
        check_output_path(tmp_path / "new" / "run", kind="dir")
    assert check_output_path(tmp_path / "new" / "run", kind="dir", parents=True) == tmp_path / "new" / "run"
    assert not (tmp_path / "new").exists()  # checking creates nothing
    f.write_text("precious")
    with pytest.raises(ParameterError, match=r"x\.h5 exists; refusing to overwrite it \(use --force"):
        check_output_path(f)
    assert check_output_path(f, force=True) == f
    with pytest.raises(ParameterError, match="is a folder; a file path is needed"):
        check_output_path(tmp_path)
    with pytest.raises(ParameterError, match="is the input file itself"):
        check_output_path(f, force=True, inputs=[tmp_path / "." / "x.h5"])
    assert f.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]  # no probe file left


def test_output_parent_is_a_file(tmp_path):
    (tmp_path / "afile.txt").write_text("a file\n")
    with pytest.raises(ParameterError, match=r"afile\.txt is a file, not a folder"):
        check_output_path(tmp_path / "afile.txt" / "x.h5")
    with pytest.raises(ParameterError, match=r"afile\.txt is a file, not a folder"):
        check_output_path(tmp_path / "afile.txt" / "out", kind="dir")
    with pytest.raises(ParameterError, match="is a file; a folder path is needed"):
        check_output_path(tmp_path / "afile.txt", kind="dir", resume=True)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_output_under_proc_is_refused_even_for_root():
    for kind in ("file", "dir"):
        with pytest.raises(ParameterError, match="cannot be written"):
            check_output_path("/proc/beadpack_test/out", kind=kind)


def test_output_folder_rules(tmp_path):
    d = tmp_path / "run"
    assert check_output_path(d, kind="dir") == d
    d.mkdir()
    assert check_output_path(d, kind="dir") == d  # empty: fine
    (d / "a.txt").write_text("x")
    with pytest.raises(ParameterError, match="exists and is not empty"):
        check_output_path(d, kind="dir")
    assert check_output_path(d, kind="dir", resume=True) == d
    assert check_output_path(d, kind="dir", force=True) == d


@pytest.mark.parametrize("bad", ["", "   ", "a\x00b", 3, None])
def test_output_not_a_path(bad):
    with pytest.raises(ParameterError, match="output = "):
        check_output_path(bad)


def test_input_file(tmp_path):
    with pytest.raises(ParameterError, match=r"data = .*nothere\.data does not exist"):
        check_input_file(tmp_path / "nothere.data", name="data")
    with pytest.raises(ParameterError, match="is a folder, not a file"):
        check_input_file(tmp_path, name="data")
    (tmp_path / "ok.data").write_text("x")
    assert check_input_file(tmp_path / "ok.data") == tmp_path / "ok.data"


NAMES = st.text(alphabet=st.characters(codec="utf-8", exclude_characters="/\x00"), min_size=1, max_size=12)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(st.one_of(NAMES, st.sampled_from(["..", ".", "afile.txt", "adir", "x.h5"])), min_size=1, max_size=4),
    st.sampled_from(["file", "dir"]),
    st.booleans(),
    st.booleans(),
)
def test_check_output_path_any_path(tmp_path, parts, kind, force, resume):
    root = tmp_path / "box"
    root.mkdir(exist_ok=True)
    (root / "afile.txt").write_text("a file\n")
    (root / "adir").mkdir(exist_ok=True)
    (root / "x.h5").write_text("state\n")
    before = sorted(str(p.relative_to(root)) for p in root.rglob("*"))
    path = root.joinpath(*parts)
    try:
        got = check_output_path(path, kind=kind, force=force, resume=resume)
    except ParameterError as exc:
        _one_line(exc, "output")
    else:
        assert got == Path(path)
        if got.exists():
            assert got.is_dir() if kind == "dir" else got.is_file()
            if kind == "file":
                assert force
    after = sorted(str(p.relative_to(root)) for p in root.rglob("*"))
    assert after == before  # a check never writes
