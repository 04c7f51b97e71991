"""State files checked for sense: the one validator (beadpack.io.validate), hostile HDF5 states and LAMMPS
data files (property-based, hypothesis), exporters' output rules and stale temporaries."""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import tempfile
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from beadpack.core.errors import BeadpackError, ParameterError, StateFileError
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.state import Packing
from beadpack.io.atomic import remove_stale_temporaries, temporary_path
from beadpack.io.convert import export_packing, load_any
from beadpack.io.gsd import export_gsd
from beadpack.io.hdf5 import load_packing, read_metadata, save_packing
from beadpack.io.lammps import export_lammps_data, import_lammps_data
from beadpack.io.validate import BOX_SLACK, validate_state
from beadpack.io.vtk import export_vtk

FLOAT_FIELDS = ("pos", "radius", "L", "vel", "omega", "L_dot", "force", "torque", "nbr_pos", "nbr_L", "tangential",
                "h_prev", "cell_gain")  # fmt: skip
PAIR_FIELDS = ("pair_i", "pair_j")
SCALARS = ("dt", "time", "skin", "step", "seed")
#: pid that no process has (above any Linux pid_max)
DEAD_PID = 999_999_999


def random_packing(seed: int, n: int, m_frac: float, specials: bool = True) -> Packing:
    """A valid packing with every field set: random box, radii below L/4, wrapped positions, a random
    pair list (unique pairs, either order) with a random history, and IEEE specials in the free fields."""
    rng = np.random.default_rng(seed)
    L = rng.uniform(2e-2, 1e-1, 3)
    radius = rng.uniform(0.2, 1.0, n) * L.min() / 4.001  # Φ stays above MIN_SOLID_FRACTION
    pos = rng.uniform(0.0, 1.0, (n, 3)) * L
    allp = np.array([(i, j) for i in range(n) for j in range(i + 1, n)], np.int32)
    m = int(round(m_frac * len(allp)))
    pick = allp[rng.permutation(len(allp))[:m]]
    swap = rng.uniform(size=m) < 0.5
    pick[swap] = pick[swap][:, ::-1]
    p = Packing(pos=pos, radius=radius, L=L, law=ContactLaw(mu=float(rng.choice([0.0, 0.3, math.inf]))), seed=seed)
    p.pair_i, p.pair_j = np.ascontiguousarray(pick[:, 0]), np.ascontiguousarray(pick[:, 1])
    p.tangential = rng.normal(size=(m, 3))
    p.h_prev = rng.normal(scale=1e-6, size=m)
    p.vel, p.omega, p.force, p.torque = (rng.normal(size=(n, 3)) for _ in range(4))
    p.L_dot = rng.normal(size=3)
    p.nbr_pos = pos + rng.normal(scale=1e-6, size=pos.shape)
    p.nbr_L = L * (1 + 1e-7)
    p.cell_gain = np.concatenate([rng.uniform(1, 2, 6), [math.inf]])
    p.skin, p.dt, p.time, p.step = float(0.01 * L.min()), 1e-8, float(rng.uniform()), int(rng.integers(0, 2**40))
    p.meta = {"protocol": "fuzz", "x": [1.0, math.inf]}
    if specials and n:
        # bits that a float round trip must keep: -0.0, the smallest subnormal, the largest double
        p.vel[0] = [-0.0, 5e-324, 1.7976931348623157e308]
    return p


def assert_identical(a: Packing, b: Packing) -> None:
    for fld in dataclasses.fields(Packing):
        va, vb = getattr(a, fld.name), getattr(b, fld.name)
        if isinstance(va, np.ndarray):
            assert isinstance(vb, np.ndarray) and va.dtype == vb.dtype and va.shape == vb.shape, fld.name
            assert va.tobytes() == vb.tobytes(), fld.name
        else:
            assert type(va) is type(vb) and va == vb, fld.name


def assert_sensible(p: Packing) -> None:
    """What validate_state promises of the packing it returns."""
    for name in FLOAT_FIELDS:
        v = getattr(p, name)
        if v is None:
            continue
        assert v.dtype == np.float64 and v.flags.c_contiguous, name
        assert np.isfinite(v if name != "cell_gain" else v[:6]).all(), name
    assert (p.radius > 0).all() and (p.L > 4 * p.radius.max()).all()
    assert (p.pos >= -BOX_SLACK * p.L).all() and (p.pos <= (1 + BOX_SLACK) * p.L).all()
    if p.pair_i is not None and p.pair_i.size:
        assert p.pair_i.dtype.kind in "iu" and p.pair_i.shape == p.pair_j.shape == p.h_prev.shape
        assert ((0 <= p.pair_i) & (p.pair_i < p.n) & (0 <= p.pair_j) & (p.pair_j < p.n)).all()
        assert (p.pair_i != p.pair_j).all()
        key = np.minimum(p.pair_i, p.pair_j).astype(np.int64) * p.n + np.maximum(p.pair_i, p.pair_j)
        assert np.unique(key).size == key.size
    assert math.isfinite(p.dt) and p.dt >= 0


# --------------------------------------------------------------------------- strategies

BAD_FLOATS = (math.nan, math.inf, -math.inf, -1.0, 0.0, -1e-300, 1e308, -1e308)
BAD_SCALARS = (math.nan, math.inf, -math.inf, -1, -1.5, 1.5, 2**70, "x", None, True, np.float64(3.0), np.int64(-2))


def _entry(rng, a):
    return tuple(int(rng.integers(0, s)) for s in a.shape) if a.size else None


def mutate(p: Packing, ops: list[tuple[str, str, int]]) -> Packing:
    """Apply hostile changes to ``p`` (bypassing Packing.__post_init__, as a loaded file does).

    An op that cannot be applied to what an earlier op left (e.g. a NaN entry in a list of strings) is skipped.
    """
    for op in ops:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            try:
                _mutate_one(p, *op)
            except (ValueError, TypeError, OverflowError, IndexError):
                pass
    return p


def _mutate_one(p: Packing, field: str, kind: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    value = getattr(p, field)
    if field in SCALARS:
        setattr(p, field, BAD_SCALARS[seed % len(BAD_SCALARS)])
        return
    if kind == "none":
        setattr(p, field, None)
        return
    if kind == "junk":
        setattr(p, field, ["a", 1, None, {"x": 1}, "text", [[1, 2], [3]], b"\x00\xff"][seed % 7])
        return
    if not isinstance(value, np.ndarray):
        return
    a = value
    if kind == "entry" and a.size:
        k = _entry(rng, a)
        if field in PAIR_FIELDS:
            n = p.radius.shape[0] if isinstance(p.radius, np.ndarray) and p.radius.ndim else 2
            other = p.pair_j if field == "pair_i" else p.pair_i
            choices = [-1, n, n + 5, 2**31 - 1]
            if isinstance(other, np.ndarray) and other.shape == a.shape:
                choices.append(int(other[k]))  # a grain paired with itself
                if a.size > 1:
                    choices.append(int(a[(k[0] + 1) % a.shape[0]]))  # may duplicate a pair
            a = a.astype(np.int64)
            a[k] = choices[seed % len(choices)]
        else:
            a = a.astype(np.float64)
            a[k] = BAD_FLOATS[seed % len(BAD_FLOATS)]
        setattr(p, field, a)
    elif kind == "dtype":
        dt = ("int64", "float32", "float16", "U8", "S8", "object", "complex128", "bool", "uint8", ">f8")[seed % 10]
        setattr(p, field, a.astype(dt))
    elif kind == "shape":
        shapes = [a[..., :-1] if a.ndim else a, a[:-1] if a.ndim else a, np.concatenate([a, a[:1]]) if a.ndim else a,
                  a.reshape(-1), a.T, np.float64(1.0), a[None]]  # fmt: skip
        setattr(p, field, shapes[seed % len(shapes)])


FIELDS = FLOAT_FIELDS + PAIR_FIELDS + SCALARS
MUTATIONS = ("entry", "dtype", "shape", "none", "junk")
ops_strategy = st.lists(
    st.tuples(st.sampled_from(FIELDS), st.sampled_from(MUTATIONS), st.integers(0, 2**16)), min_size=0, max_size=3
)
packing_args = st.tuples(st.integers(0, 2**32 - 1), st.integers(2, 9), st.floats(0.0, 1.0))


# --------------------------------------------------------------------------- (a) the state validator


@settings(max_examples=600, deadline=None)
@given(args=packing_args, ops=ops_strategy)
def test_validator_accepts_or_refuses_cleanly(args, ops):
    p = mutate(random_packing(*args), ops)
    try:
        q = validate_state(p, "gen.h5")
    except BeadpackError as exc:
        msg = str(exc)
        assert msg.startswith("gen.h5: ") or msg.startswith("packing must be"), msg
        assert "\n" not in msg
        event("refused")
        return
    event("accepted")
    assert_sensible(q)


@settings(max_examples=150, deadline=None)
@given(args=packing_args, field=st.sampled_from(("pos", "vel", "omega", "force", "torque", "tangential", "h_prev")),
       which=st.lists(st.integers(0, 2**16), min_size=1, max_size=4), bad=st.sampled_from(BAD_FLOATS[:3]))  # fmt: skip
def test_first_non_finite_entry_is_named(args, field, which, bad):
    p = random_packing(*args)
    a = getattr(p, field).copy()
    if not a.size:
        return
    flat = sorted({w % a.size for w in which})
    a.reshape(-1)[flat] = bad
    setattr(p, field, a)
    idx = np.unravel_index(flat[0], a.shape)
    want = f"gen.h5: {field}[{', '.join(map(str, idx))}] = {bad!r} is not finite"
    with pytest.raises(StateFileError) as info:
        validate_state(p, "gen.h5")
    assert str(info.value) == want


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(args=packing_args)
def test_valid_random_packing_round_trips_bit_for_bit(args):
    p = random_packing(*args)
    assert validate_state(p, "gen") is p  # valid float64 input: nothing to convert, the same object
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.h5"
        save_packing(p, path)
        q = load_packing(path)
        assert_identical(p, q)
        # loading validates, and what it returns saves again unchanged
        save_packing(q, Path(tmp) / "t.h5")
        assert_identical(p, load_packing(Path(tmp) / "t.h5"))


FILE_MUTATIONS = ("entry", "dtype", "shape", "delete", "attr", "scalar", "bytes")


def _mutate_file(path: Path, kind: str, field: str, seed: int) -> None:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        _mutate_file_quietly(path, kind, field, seed)


def _mutate_file_quietly(path: Path, kind: str, field: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    if kind == "bytes":
        raw = bytearray(path.read_bytes())
        for _ in range(1 + seed % 4):
            raw[int(rng.integers(0, len(raw)))] ^= int(rng.integers(1, 256))
        path.write_bytes(bytes(raw))
        return
    with h5py.File(path, "r+") as f:
        arrays = f["arrays"]
        if kind == "scalar":
            name = SCALARS[seed % len(SCALARS)]
            bad = (np.float64(math.nan), np.float64(-1.0), "x", np.int64(-3), np.float64(math.inf), np.float64(2.5))
            f["scalars"].attrs[name] = bad[seed % len(bad)]
            return
        if kind == "attr":
            key = ("format_version", "fields", "n", "json:meta", "extra")[seed % 5]
            f.attrs[key] = ["{", "[1, 2]", np.int64(-1), '{"pos": "bogus"}', np.float64(math.nan)][seed % 5]
            return
        if field not in arrays:
            return
        old = arrays[field][()]
        if kind == "delete":
            del arrays[field]
            return
        if kind == "entry":
            new = np.array(old)
            if new.size:
                new = new.astype(np.int64 if field in PAIR_FIELDS else np.float64)
                vals = [-1, int(f["arrays"]["radius"].shape[0])] if field in PAIR_FIELDS else list(BAD_FLOATS)
                new.reshape(-1)[int(rng.integers(0, new.size))] = vals[seed % len(vals)]
        elif kind == "dtype":
            dt = ("int64", "float32", "S8", "complex128", "bool", ">f8", "uint16")[seed % 7]
            new = np.asarray(old).astype(dt)
        else:  # shape
            new = [old[..., :1], old[:-1], np.zeros((2, 2, 2)), np.float64(1.0)][seed % 4]
        del arrays[field]
        arrays.create_dataset(field, data=new)


_STATE_BYTES: dict[int, bytes] = {}


def state_bytes(k: int) -> bytes:
    """The bytes of a saved valid state, one of a few sizes (saved once: a save fsyncs, a copy does not)."""
    if k not in _STATE_BYTES:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "s.h5"
            save_packing(random_packing(100 + k, 2 + 2 * k, [0.0, 0.3, 1.0][k % 3]), path)
            _STATE_BYTES[k] = path.read_bytes()
    return _STATE_BYTES[k]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(base=st.integers(0, 5), kind=st.sampled_from(FILE_MUTATIONS), field=st.sampled_from(FLOAT_FIELDS + PAIR_FIELDS),
       seed=st.integers(0, 2**16))  # fmt: skip
def test_hostile_state_file_loads_or_refuses_cleanly(base, kind, field, seed):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.h5"
        path.write_bytes(state_bytes(base))
        _mutate_file(path, kind, field, seed)
        for read in (load_packing, read_metadata):
            try:
                got = read(path)
            except BeadpackError as exc:
                assert "s.h5" in str(exc) and "\n" not in str(exc)
                event(f"{read.__name__}: refused")
                continue
            event(f"{read.__name__}: accepted")
            if read is load_packing:
                assert_sensible(got)


def test_foreign_float32_file_is_converted(tmp_path):
    p = random_packing(1, 5, 0.5, specials=False)
    path = tmp_path / "s.h5"
    save_packing(p, path)
    with h5py.File(path, "r+") as f:
        for name in ("pos", "vel"):
            v = f["arrays"][name][()].astype(np.float32)
            del f["arrays"][name]
            f["arrays"].create_dataset(name, data=v)
    q = load_packing(path)
    assert q.pos.dtype == np.float64 and q.vel.dtype == np.float64 and q.pos.flags.c_contiguous
    assert np.array_equal(q.pos, p.pos.astype(np.float32).astype(np.float64))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("pos", lambda p: np.full_like(p.pos, 1000.0) * p.L, r"pos\[0, 0\] = .* is outside the box"),
        ("radius", lambda p: -p.radius, r"radius\[0\] = -.* must be positive"),
        ("radius", lambda p: np.zeros_like(p.radius), r"radius\[0\] = 0.0 must be positive"),
        ("L", lambda p: np.array([-1.0, 1, 1]) * p.L, r"L\[0\] = -.* must be positive"),
        ("L", lambda p: np.full(3, 3.9 * p.radius.max()), r"L\[0\] = .* too small: .* 4 × the largest radius"),
        ("pos", lambda p: p.pos.astype("S8"), r"pos has dtype \|S8 \(byte strings\)"),
        ("pos", lambda p: p.pos[:, :2], r"pos has shape \(6, 2\), expected \(6, 3\)"),
        ("pair_i", lambda p: p.pair_i.astype(np.float64), r"pair_i has dtype float64 .* must be integers"),
        ("pair_j", lambda p: np.r_[6, p.pair_j[1:]], r"pair_j\[0\] = 6 is outside the grain indices \[0, n = 6\)"),
        ("pair_j", lambda p: np.r_[p.pair_i[0], p.pair_j[1:]], r"pair_i\[0\] = pair_j\[0\] = \d+: a grain cannot"),
        ("pair_j", None, r"pair 8 \(pair_i\[8\], pair_j\[8\]\) = \(\d+, \d+\) repeats pair 0"),
        ("h_prev", lambda p: p.h_prev[:-1], r"h_prev has shape \(8,\), expected \(9,\)"),
        ("nbr_pos", lambda p: None, None),
        ("cell_gain", lambda p: None, None),
        ("tangential", lambda p: None, r"tangential is missing \(None\); every Packing has it"),
        ("tangential", lambda p: p.tangential[1:], r"tangential has shape \(8, 3\), expected \(9, 3\): the contact"),
        ("dt", lambda p: -1e-8, r"dt = -1e-08 must be >= 0 \(0 means \"not chosen yet\"\)"),
        ("dt", lambda p: math.nan, r"dt = nan is not finite"),
        ("step", lambda p: 1.5, r"step = 1.5 must be an integer"),
        ("radius", lambda p: p.radius[:1], r"n = 1 is outside the allowed range \[2, "),
    ],
)
def test_validator_messages(field, value, match):
    p = random_packing(3, 6, 0.6)
    if value is None:
        p.pair_i = np.r_[p.pair_i[:-1], p.pair_j[0]]  # the last pair is the first, reversed
        p.pair_j = np.r_[p.pair_j[:-1], p.pair_i[0]]
    else:
        setattr(p, field, value(p))
    if match is None:  # allowed: "not set yet"
        assert validate_state(p, "s.h5") is p
        return
    with pytest.raises(StateFileError, match=r"^s\.h5: " + match):
        validate_state(p, "s.h5")


def test_zero_dt_and_wrapping_round_off_are_valid():
    p = random_packing(4, 5, 0.5)
    p.dt = 0.0
    p.pos[0] = p.L  # x - L floor(x / L) can round up to L
    p.pos[1] = -1e-3 * BOX_SLACK * p.L
    assert validate_state(p, "s") is p


def test_validator_does_not_modify_its_input():
    p = random_packing(5, 4, 0.5, specials=False)
    p.vel = p.vel.astype(np.float32)
    q = validate_state(p, "s")
    assert p.vel.dtype == np.float32 and q.vel.dtype == np.float64 and q is not p


def test_golden_states_are_valid():
    for f in sorted((Path(__file__).parent / "golden").glob("state_*.h5")):
        assert_sensible(load_packing(f))


# --------------------------------------------------------------------------- (b) the LAMMPS importer

_BASE: dict[str, str] = {}


def base_data() -> str:
    """A valid data file written by export_lammps_data (velocities included), built once."""
    if "text" not in _BASE:
        p = random_packing(11, 8, 0.3, specials=False)
        with tempfile.TemporaryDirectory() as tmp:
            _BASE["text"] = export_lammps_data(p, Path(tmp) / "base.data").read_text()
    return _BASE["text"]


TOKENS = ("nan", "inf", "-inf", "-1", "0", "1e308", "-1e308", "1e400", "300.0", "garbage", "1_0", "٣", "#", "Atoms")
LAMMPS_OPS = ("token", "truncate", "bytes", "duplicate", "remove", "swap")


def mutate_data(text: str, ops: list[tuple[str, int, int]]) -> bytes:
    lines = text.split("\n")
    data = None
    for kind, a, b in ops:
        if data is not None and kind != "bytes":
            continue  # bytes were spliced in: later line edits would hide them
        if kind == "token":
            k = a % len(lines)
            toks = lines[k].split()
            if toks:
                toks[b % len(toks)] = TOKENS[(a // len(lines) + b) % len(TOKENS)]
                lines[k] = " ".join(toks)
        elif kind == "duplicate":
            k = a % len(lines)
            lines.insert(k, lines[k])
        elif kind == "remove" and len(lines) > 1:
            del lines[a % len(lines)]
        elif kind == "swap":
            i, j = a % len(lines), b % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "truncate":
            raw = "\n".join(lines).encode()
            data = raw[: a % (len(raw) + 1)]
        elif kind == "bytes":
            raw = data if data is not None else "\n".join(lines).encode()
            k = a % (len(raw) + 1)
            data = raw[:k] + bytes([b % 256, (b * 7) % 256, (b * 13) % 256])[: 1 + a % 3] + raw[k:]
    return data if data is not None else "\n".join(lines).encode()


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=st.lists(st.tuples(st.sampled_from(LAMMPS_OPS), st.integers(0, 2**20), st.integers(0, 2**20)),
                    min_size=1, max_size=3))  # fmt: skip
def test_hostile_lammps_file_imports_or_refuses_cleanly(ops):
    raw = mutate_data(base_data(), ops)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "in.data"
        path.write_bytes(raw)
        try:
            p = import_lammps_data(path)
        except BeadpackError as exc:
            assert "in.data" in str(exc) and "\n" not in str(exc), str(exc)
            event("refused")
            return
    event("accepted")
    assert_sensible(p)
    assert p.n >= 2


def _edit_row(text: str, section: str, col: int, value: str) -> str:
    """Replace column ``col`` of the first row of ``section``."""
    lines = text.split("\n")
    k = next(i for i, ln in enumerate(lines) if ln.split("#")[0].strip() == section) + 2
    toks = lines[k].split()
    toks[col] = value
    lines[k] = " ".join(toks)
    return "\n".join(lines)


def _set_line(text: str, k: int, value: str) -> str:
    lines = text.split("\n")
    lines[k] = value
    return "\n".join(lines)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda t: _set_line(t, 2, "300.0 atoms"), r"in\.data:3: header '300\.0 atoms'"),
        (lambda t: _set_line(t, 2, "100000000000000 atoms"), r"atoms = 100000000000000 would need"),
        (lambda t: _set_line(t, 2, "1 atoms"), r"atoms = 1 is outside the allowed range"),
        (lambda t: _edit_row(t, "Atoms", 4, "nan"), r"in\.data:\d+: Atoms, atom-ID 1: x = nan is not finite"),
        (lambda t: _edit_row(t, "Atoms", 5, "inf"), r"atom-ID 1: y = inf is not finite"),
        (lambda t: _edit_row(t, "Atoms", 2, "-0.001"), r"atom-ID 1: diameter = -0\.001 must be positive"),
        (lambda t: _edit_row(t, "Atoms", 0, "300.0"), r"Atoms, atom-ID = '300\.0' is not an integer"),
        (lambda t: _edit_row(t, "Velocities", 1, "nan"), r"Velocities, atom-ID 1: vx = nan is not finite"),
        (lambda t: t.split("Atoms # sphere")[0], r"no Atoms section"),
        (lambda t: t[: len(t) // 2], r"in\.data(:\d+)?: .*truncated file\?"),
        (lambda t: _set_line(t, 5, "0 0 xlo xhi"), r"box xlo xhi = 0 0: the box length xhi - xlo must be positive"),
        (lambda t: _set_line(t, 5, "0 -1 xlo xhi"), r"box xlo xhi = 0 -1"),
        (lambda t: _set_line(t, 5, "0 0.001 xlo xhi"), r"in\.data: L\[0\] = 0\.001 is too small"),
        (lambda t: _set_line(t, 3, "1.5 atom types"), r"the number of atom types must be one whole number"),
    ],
)
def test_lammps_messages(tmp_path, edit, match):
    f = tmp_path / "in.data"
    f.write_text(edit(base_data()))
    with pytest.raises(BeadpackError, match=match):
        import_lammps_data(f)


def test_lammps_non_utf8_and_huge_box(tmp_path):
    text = base_data()
    first, _, rest = text.encode().partition(b"\n")
    f = tmp_path / "in.data"
    f.write_bytes(first + b" (caf\xe9)\n" + rest)
    with pytest.raises(StateFileError, match=r"in\.data:1: not UTF-8 text \(byte 0xe9"):
        import_lammps_data(f)
    # a 1e6 m box of mm beads (Φ ~ 1e-20) is a unit mistake, refused before any neighbour grid is built
    lines = text.split("\n")
    for k in (5, 6, 7):
        lines[k] = "0 1000000 " + " ".join(lines[k].split()[2:])
    f.write_text("\n".join(lines))
    with pytest.raises(StateFileError, match=r"in\.data: L = \[1000000\.0, .* is far too large .* Φ = .* < 1e-06"):
        import_lammps_data(f)


# --------------------------------------------------------------------------- exporters


@pytest.mark.parametrize("fmt", ["hdf5", "lammps-data", "vtk"])
def test_export_refuses_overwrite_and_source(tmp_path, fmt):
    p = random_packing(6, 6, 0.5)
    src = tmp_path / "s.h5"
    save_packing(p, src, extra={"keep": 1})
    q = load_packing(src)
    out = tmp_path / ("o.data" if fmt == "lammps-data" else "o")
    first = export_packing(q, out, fmt, source=src)
    before = {f: f.read_bytes() for f in first}
    with pytest.raises(ParameterError, match=r"exists; refusing to overwrite it \(use --force"):
        export_packing(q, out, fmt, source=src)
    assert {f: f.read_bytes() for f in first} == before
    assert export_packing(q, out, fmt, force=True, source=src) == first
    with pytest.raises(ParameterError, match="is the input file itself"):
        export_packing(q, src, "hdf5", force=True, source=src)
    assert read_metadata(src)["extra"] == {"keep": 1}  # the source and its provenance survive


def test_export_checks_before_writing(tmp_path):
    p = random_packing(7, 5, 0.5)
    with pytest.raises(ParameterError, match="does not exist"):
        export_packing(p, tmp_path / "missing" / "x.data", "lammps-data")
    bad = p.copy()
    bad.pos[2, 1] = math.nan
    for fmt, name in (("hdf5", "x.h5"), ("lammps-data", "x.data"), ("vtk", "x")):
        with pytest.raises(StateFileError, match=r"pos\[2, 1\] = nan is not finite"):
            export_packing(bad, tmp_path / name, fmt)
    with pytest.raises(StateFileError, match=r"pos\[2, 1\] = nan"):
        save_packing(bad, tmp_path / "direct.h5")
    with pytest.raises(ParameterError, match="format = 'xyz'"):
        export_packing(p, tmp_path / "x.xyz", "xyz")
    assert os.listdir(tmp_path) == []


def test_export_gsd_without_gsd_names_the_package(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "gsd", None)
    monkeypatch.setitem(sys.modules, "gsd.hoomd", None)
    with pytest.raises(ParameterError, match=r"'gsd' package.*pip install 'beadpack\[export\]'"):
        export_packing(random_packing(8, 4, 0.5), tmp_path / "x.gsd", "gsd")
    with pytest.raises(ParameterError, match="gsd"):
        export_gsd(random_packing(8, 4, 0.5), tmp_path / "x.gsd")
    assert os.listdir(tmp_path) == []


def test_direct_exporters_refuse_overwrite(tmp_path):
    p = random_packing(9, 5, 0.5)
    export_lammps_data(p, tmp_path / "a.data")
    with pytest.raises(ParameterError, match="exists"):
        export_lammps_data(p, tmp_path / "a.data")
    export_vtk(p, tmp_path / "v")
    with pytest.raises(ParameterError, match="v_grains.vtk exists"):
        export_vtk(p, tmp_path / "v")
    export_vtk(p, tmp_path / "v", force=True)
    assert load_any(tmp_path / "a.data").n == p.n


# --------------------------------------------------------------------------- stale temporaries


def test_remove_stale_temporaries(tmp_path):
    (tmp_path / "sub" / "deep").mkdir(parents=True)
    dead = [tmp_path / f"a.h5.tmp-{DEAD_PID}-0123abcd", tmp_path / "sub" / "deep" / f"b.json.tmp-{DEAD_PID}-ffffffff"]
    live = tmp_path / f"c.h5.tmp-{os.getpid()}-00000000"  # a write in progress here
    keep = [tmp_path / "notes.tmp-draft", tmp_path / "x.tmp-12-zz", tmp_path / "state.h5", live]
    for f in dead + keep:
        f.write_text("x")
    (tmp_path / f"dir.tmp-{DEAD_PID}-00000000").mkdir()  # not a file: left alone
    assert temporary_path(tmp_path / "q.h5").name.startswith(f"q.h5.tmp-{os.getpid()}-")
    assert remove_stale_temporaries(tmp_path, recursive=False) == 1
    assert not dead[0].exists() and dead[1].exists()
    assert remove_stale_temporaries(tmp_path) == 1
    assert not dead[1].exists() and all(f.exists() for f in keep)
    assert (tmp_path / f"dir.tmp-{DEAD_PID}-00000000").is_dir()
    assert remove_stale_temporaries(tmp_path / "absent") == 0
