"""Campaign spec, runner, checkpoints and resume (beadpack.campaign).

The physics fixture is an FCC lattice built *at* the target pressure
(beadpack.lattice.fcc): it is in exact equilibrium, its response is affine, so
the bulk modulus in the tidy table must equal its Voigt estimate, and the steps
are fast.  It is plugged in through the spec key ``protocol.prepare``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from beadpack.core.errors import ParameterError
from beadpack.elastic.moduli import MODULI_CRITERIA
from beadpack.study import steps as steps_module
from beadpack.study.runner import run_campaign
from beadpack.study.spec import (
    PROTOCOL_TARGETS,
    TRIAXIAL_OPTIONS,
    CampaignError,
    SpecError,
    load_spec,
    moduli_kwargs,
    parse_spec,
    protocol_kwargs,
)
from beadpack.study.steps import _execute_step, code_fingerprint
from beadpack.study.tables import flatten, summary_markdown

HERE = Path(__file__).resolve().parent


def fcc_prepare(series: str, n: int, pressure: float, *, seed: int = 0):
    """Test recipe: a 32-grain FCC lattice in equilibrium at ``pressure`` (frictionless for A0)."""
    from beadpack.protocols.lattice import fcc

    if n != 32:
        raise ValueError("fcc_prepare makes 32 grains")
    p = fcc(2, pressure, mu=0.0 if series == "A0" else 0.3)
    p.seed = seed
    return p


def no_seed_prepare(series: str, n: int, pressure: float):
    """A recipe that cannot take the seed: refused when the spec is read."""
    raise AssertionError("never called")


SPEC = """
name = "t"
output = "{out}"
n = 32
samples = 2
seeds = [3, 4]
series = ["A0"]
[pressure]
levels = [1e6, 2e6, 1e6]
prep = 1e6
[measure]
analyse = true
[measure.moduli]
frictionless_series = ["A0"]
[protocol]
prepare = "test_campaign:fcc_prepare"
"""


def write_spec(tmp: Path, out: Path, text: str = SPEC, name: str = "spec.toml") -> Path:
    f = tmp / name
    f.write_text(text.format(out=out))
    return f


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run: (spec file, result dict, tidy table)."""
    tmp = tmp_path_factory.mktemp("ref")
    spec = write_spec(tmp, tmp / "out")
    res = run_campaign(spec, workers=0, progress=False)
    return spec, res, pd.read_parquet(res["results"])


# ---------------------------------------------------------------------------
# spec validation
# ---------------------------------------------------------------------------

BASE = {"n": 32, "samples": 1, "series": ["D"], "pressure": {"levels": [1e5]}}


@pytest.mark.parametrize(
    "change, words",
    [
        ({"colour": "red"}, ["unknown key 'colour'", "allowed"]),
        ({"n": -5}, ["n = -5", "allowed range"]),
        ({"n": 2.5}, ["n = 2.5", "integer"]),
        ({"samples": 0}, ["samples = 0"]),
        ({"series": ["A", "Q"]}, ["unknown series 'Q'", "A0"]),
        ({"series": []}, ["series"]),
        ({"pressure": {"levels": [1e5, -3.0]}}, ["pressure.levels[1] = -3.0", "positive", "allowed range"]),
        ({"pressure": {"levels": ["10 parsecs"]}}, ["pressure.levels[0] = '10 parsecs'", "unknown unit"]),
        ({"pressure": {"levels": [float("nan")]}}, ["pressure.levels[0] = nan"]),
        ({"pressure": {"levels": [True]}}, ["pressure.levels[0] = True", "not a pressure"]),
        ({"pressure": {"preset": "cycle", "start": 1e6, "peak": 1e5}}, ["pressure.peak = 100000 Pa is below", "start"]),
        ({"pressure": {"preset": "compression", "peak": "100Pa"}}, ["preparation pressure 1000 Pa of series D"]),
        ({"pressure": {"preset": "cycle", "per_decade": float("inf")}}, ["pressure.per_decade = inf", "[1, 20]"]),
        ({"n": float("inf")}, ["n = inf", "integer", "allowed range"]),
        ({"n": float("nan")}, ["n = nan", "integer"]),
        ({"n": 1e300}, ["n = 1e+300", "allowed range"]),
        ({"n": 10**400}, ["n = an integer of about 401 digits", "allowed range"]),
        ({"n": 10**12}, ["n = 1000000000000 would need about", "GiB", "allowed range"]),
        ({"n": "32"}, ["n = '32' must be an integer"]),
        ({"samples": 100000000}, ["samples = 100000000", "allowed range [1, 100000]"]),
        ({"samples": float("-inf")}, ["samples = -inf"]),
        ({"samples": 30000, "pressure": {"preset": "cycle"}}, ["would have", "steps", "[1, 100000]"]),
        ({"seeds": 2**40}, ["seeds = 1099511627776", "allowed range"]),
        ({"seeds": [float("inf")]}, ["seeds[0] = inf"]),
        ({"name": "a/b"}, ["name = 'a/b'", "slashes"]),
        ({"output": ""}, ["output = ''"]),
        ({"output": "x\x00y"}, ["output = 'x\\x00y'"]),
        ({"pressure": {"levels": []}}, ["pressure.levels"]),
        ({"pressure": {"preset": "spiral"}}, ["unknown pressure preset 'spiral'", "cycle"]),
        ({"pressure": {"preset": "cycle", "speed": 2}}, ["unknown key 'speed' in table pressure"]),
        ({"pressure": {"preset": "cycle", "levels": [1e5]}}, ["exactly one of"]),
        ({"seeds": [1, 2]}, ["seeds has 2 entries but samples = 1"]),
        ({"measure": {"moduli": {"colour": 1}}}, ["unknown key 'colour' in table measure.moduli"]),
        ({"measure": {"moduli": {"slip": True}}}, ["unknown key 'slip' in table measure.moduli", "model"]),
        ({"measure": {"moduli": {"model": {"slip": "yes"}}}}, ["measure.moduli.model.slip = 'yes'", "true or false"]),
        ({"measure": {"moduli": {"model": {"frictionless": True}}}}, ["unknown key 'frictionless'"]),
        ({"measure": {"moduli": {"model": {"slip_form": "odd"}}}}, ["measure.moduli.model.slip_form = 'odd'", "mu"]),
        ({"measure": {"moduli": {"solver": {"method": "magic"}}}}, ["measure.moduli.solver.method = 'magic'", "cg"]),
        ({"measure": {"moduli": {"solver": {"seed": -1}}}}, ["measure.moduli.solver.seed = -1", "allowed range"]),
        ({"measure": {"moduli": {"eq_tol": "big"}}}, ["unknown key 'eq_tol' in table measure.moduli", "criteria"]),
        ({"measure": {"moduli": {"criteria": {"force_tol": "big"}}}}, ["measure.moduli.criteria.force_tol = 'big'"]),
        ({"measure": {"moduli": {"criteria": {"force_tol": 0}}}}, ["force_tol = 0", "allowed range (0, inf)"]),
        ({"measure": {"moduli": {"criteria": {"stress_tol": 1e-3}}}}, ["unknown key 'stress_tol'", "torque_tol"]),
        ({"measure": {"moduli": {"strict": 1}}}, ["measure.moduli.strict = 1", "true or false"]),
        ({"measure": {"moduli": {"frictionless_series": ["A0"]}}}, ["frictionless_series: 'A0' is not one of"]),
        ({"measure": {"moduli": {"frictionless_series": "A0"}}}, ["frictionless_series = 'A0'", "list"]),
        ({"measure": {"analyse": "yes"}}, ["measure.analyse = 'yes'", "true or false"]),
        ({"measure": {"triaxial": {"max_strain": "x"}}}, ["measure.triaxial.max_strain = 'x'", "(0, 0.1]"]),
        ({"measure": {"triaxial": {"first_strain": 1e-2}}}, ["first_strain = 0.01 must be below", "max_strain"]),
        ({"measure": {"triaxial": {"n_points": 2.5}}}, ["measure.triaxial.n_points = 2.5", "integer"]),
        ({"measure": {"triaxial": {"unload_at": [0.5]}}}, ["measure.triaxial.unload_at[0] = 0.5"]),
        ({"measure": {"triaxial": {"moduli": [1e9, 0.2]}}}, ["unknown key 'moduli' in table measure.triaxial"]),
        ({"measure": {"triaxial": {"out_dir": "x"}}}, ["unknown key 'out_dir'"]),
        (
            {"measure": {"triaxial": {"at": [2e5]}}},
            ["measure.triaxial.at = 200000 Pa is not one of the pressure levels"],
        ),
        ({"measure": {"triaxial": [{"name": "Bad Name"}]}}, ["measure.triaxial[0].name = 'Bad Name'", "identifier"]),
        ({"measure": {"triaxial": [{"name": "t"}, {"name": "t"}]}}, ["measure.triaxial[1].name = 't' repeats"]),
        ({"measure": {"triaxial": [{"name": "t", "series": ["A"]}]}}, ["measure.triaxial.t.series = ['A']"]),
        ({"measure": {"triaxial": [{"name": "t", "branch": "sideways"}]}}, ["measure.triaxial.t.branch = 'sideways'"]),
        ({"measure": {"triaxial": [{"name": "t", "max_strain": 2.0}]}}, ["measure.triaxial.t.max_strain = 2.0"]),
        ({"measure": {"triaxial": [{"name": "t", "at": [3e5]}]}}, ["measure.triaxial.t.at = 300000 Pa is not one"]),
        ({"measure": {"triaxial": []}}, ["measure.triaxial = [] must name at least one programme"]),
        ({"measure": {"triaxial": [5]}}, ["measure.triaxial[0] = 5 must be a table"]),
        ({"protocol": {"cundall": 1.5}}, ["protocol.cundall = 1.5", "[0, 1)"]),
        ({"protocol": {"inertia": float("inf")}}, ["protocol.inertia = inf", "finite"]),
        ({"protocol": {"max_steps": float("nan")}}, ["protocol.max_steps = nan", "integer"]),
        ({"protocol": {"max_steps": 1e300}}, ["protocol.max_steps = 1e+300", "[1, 1000000000]"]),
        ({"protocol": {"phi0": 0.6}}, ["protocol.phi0 = 0.6", "(0, 0.55)"]),
        ({"protocol": {"diameter": -1e-3}}, ["protocol.diameter = -0.001"]),
        ({"protocol": {"material": {"nu": 0.7}}}, ["protocol.material.nu = 0.7", "allowed range"]),
        ({"protocol": {"material": {"E": "70 parsecs"}}}, ["protocol.material.E = '70 parsecs'", "unit"]),
        ({"protocol": {"material": {"colour": 1}}}, ["unknown key 'colour' in table protocol.material"]),
        ({"protocol": {"require_equilibrium": "no"}}, ["protocol.require_equilibrium = 'no'"]),
        ({"protocol": {"prepare": "nosuchmodule_xyz:f"}}, ["protocol.prepare", "cannot be imported"]),
        ({"protocol": {"prepare": ":"}}, ["protocol.prepare = ':'", "'package.module:function'"]),
        ({"protocol": {"prepare": 5}}, ["protocol.prepare = 5", "'package.module:function'"]),
        ({"protocol": {"prepare": "math:pi"}}, ["protocol.prepare = 'math:pi' is not callable"]),
        (
            {"protocol": {"prepare": "test_campaign:fcc_prepare", "inertia": 1e-3}},
            ["protocol.inertia = 0.001 cannot be applied", "test_campaign:fcc_prepare has no parameter 'inertia'"],
        ),
        ({"protocol": {"prepare": "test_campaign:no_seed_prepare"}}, ["cannot be called as f(series, n, pressure"]),
    ],
)
def test_spec_errors_are_one_clear_line(change, words):
    data = {**BASE, **change}
    with pytest.raises(SpecError) as ei:
        parse_spec(data, source="bad.toml")
    msg = str(ei.value)
    assert len(msg.splitlines()) == 1 and msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg


def test_named_triaxial_programmes():
    """Each programme runs on its series, at its levels, on its branch, as its own step kind."""
    from beadpack.study.plan import build_plan, submission_order

    spec = parse_spec({
        **BASE, "series": ["A", "D"], "pressure": {"levels": [1e4, 1e5, 1e4]},
        "measure": {"triaxial": [
            {"name": "thresholds", "at": [1e4, 1e5], "max_strain": 1e-4},
            {"name": "unloading", "series": ["D"], "at": [1e5], "unload_at": [1e-5], "max_strain": 1e-4},
            {"name": "down", "series": ["A"], "at": [1e4], "branch": "down"},
        ]},
    })  # fmt: skip
    kinds = {(t["series"], t["level"], t["kind"]) for t in build_plan(spec) if t["kind"].startswith("triaxial")}
    assert kinds == {("A", 1, "triaxial_thresholds"), ("A", 2, "triaxial_thresholds"),
                     ("D", 1, "triaxial_thresholds"), ("D", 2, "triaxial_thresholds"),
                     ("D", 2, "triaxial_unloading"), ("A", 3, "triaxial_down")}  # fmt: skip
    assert spec.triaxial_programme("triaxial_unloading")["options"] == {"unload_at": [1e-5], "max_strain": 1e-4}
    # sample-major order: the first sample of every series before any second one
    two = parse_spec({**BASE, "series": ["A", "D"], "samples": 2})
    order = [(t["sample"], t["series"]) for t in build_plan(two) if t["kind"] == "prep"]
    assert order == [(1, "A"), (1, "D"), (2, "A"), (2, "D")]
    # the runner submits the series with the most steps left first, still sample by sample
    plan = build_plan(two)
    done = {t["id"] for t in plan if t["series"] == "A" and t["sample"] == 1 and t["level"] == 0}
    first = [(t["sample"], t["series"]) for t in submission_order(plan, done)]
    assert first[0] == (1, "D") and first.index((1, "A")) > first.index((1, "D"))  # plan order has A first
    assert first.index((2, "A")) > max(k for k, s in enumerate(first) if s[0] == 1)
    assert [t["id"] for t in submission_order(plan, set())][0] == plan[0]["id"]  # a tie keeps the plan order


def test_units_and_normalised_values():
    spec = parse_spec({
        **BASE, "seeds": 7.0, "pressure": {"levels": ["10kPa", "1 MPa", 2e5], "prep": "1e4 Pa"},
        "measure": {"moduli": {"model": {"receding": True}, "solver": {"method": "cg", "seed": 3.0},
                               "criteria": {"force_tol": 2e-3}}},
        "protocol": {"inertia": 1e-3, "max_steps": 1e4, "material": {"E": "70GPa", "nu": 0.25}},
    })  # fmt: skip
    assert spec.levels("D") == [(1e4, "up"), (1e6, "up"), (2e5, "down")] and spec.prep_pressure("D") == 1e4
    assert spec.seeds == (7,) and isinstance(spec.protocol["max_steps"], int)
    assert spec.protocol["material"] == {"E": 70e9, "nu": 0.25}
    mo = spec.measure["moduli"]["options"]
    assert mo == {"model": {"receding": True}, "solver": {"method": "cg", "seed": 3}, "criteria": {"force_tol": 2e-3},
                  "strict": False}  # fmt: skip
    # the options reach moduli() as its options objects, and the protocol keys reach prepare / compress_to
    kw = moduli_kwargs(mo, frictionless=True)
    assert kw["model"].frictionless and kw["model"].receding and kw["solver"].method == "cg"
    assert kw["criteria"].force_tol == 2e-3 and kw["criteria"].torque_tol == MODULI_CRITERIA.torque_tol
    pk = protocol_kwargs(spec.protocol, "prepare")
    assert pk["material"].E == 70e9 and pk["inertia"] == 1e-3 and "cundall" not in pk
    assert protocol_kwargs(spec.protocol, "compress_to") == {"inertia": 1e-3, "max_steps": 10000}


def test_spec_keys_are_the_functions_parameters():
    """Every protocol key is a field of PrepareOptions (or a compress_to parameter), and the triaxial
    keys are exactly triaxial_test's options: a new option cannot be silently unknown to the spec."""
    import dataclasses
    import inspect

    from beadpack.experiments.triaxial import triaxial_test
    from beadpack.protocols.compression import compress_to
    from beadpack.protocols.series import PrepareOptions

    fields = {f.name for f in dataclasses.fields(PrepareOptions)}
    comp = set(inspect.signature(compress_to).parameters)
    for key, targets in PROTOCOL_TARGETS.items():
        assert ("prepare" not in targets) or key in fields, key
        assert ("compress_to" not in targets) or key in comp, key
    tri = {k for k, p in inspect.signature(triaxial_test).parameters.items() if p.kind is p.KEYWORD_ONLY}
    assert set(TRIAXIAL_OPTIONS) == tri - {"moduli"}


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(SpecError, match="nope.toml does not exist"):
        load_spec(tmp_path / "nope.toml")
    with pytest.raises(SpecError, match="is a folder"):
        load_spec(tmp_path)
    f = tmp_path / "broken.toml"
    for text in ("n = [1,\n", "n = 1\nn = 2\n", "[a]\nb = 1\n[a]\n", "x = " + "[" * 5000 + "]" * 5000):
        f.write_text(text)
        with pytest.raises(SpecError, match="not valid TOML") as ei:
            load_spec(f)
        assert len(str(ei.value).splitlines()) == 1
    f.write_bytes(b'n = 32\nname = "caf\xe9"\n')  # Latin-1, not UTF-8
    with pytest.raises(SpecError, match=r"broken.toml: is not UTF-8 text \(byte 18"):
        load_spec(f)


def test_bad_spec_writes_nothing(tmp_path):
    """A measurement option that used to fail only after the preparation is refused before any write."""
    out = tmp_path / "out"
    bad = SPEC.replace("[measure.moduli]", '[measure.moduli]\ncriteria = {{force_tol = "big"}}')
    with pytest.raises(SpecError, match="measure.moduli.criteria.force_tol = 'big'"):
        run_campaign(write_spec(tmp_path, out, bad), workers=0, progress=False)
    assert not out.exists()
    with pytest.raises(ParameterError, match=r"workers = -1 is outside the allowed range \[0, 4096\]"):
        run_campaign(write_spec(tmp_path, out), workers=-1, progress=False)
    with pytest.raises(ParameterError, match="workers = '2' must be an integer"):
        run_campaign(write_spec(tmp_path, out), workers="2", progress=False)
    big = SPEC.replace("n = 32", "n = 1000000")  # fits once, not 1000 times (4 TB)
    with pytest.raises(CampaignError, match=r"n = 1000000 would need .*\(with 1000 local worker"):
        run_campaign(write_spec(tmp_path, out, big), workers=1000, progress=False)
    assert not out.exists()
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ParameterError, match="is a file; a folder path is needed"):
        run_campaign(write_spec(tmp_path, tmp_path / "afile"), workers=0, progress=False)


def test_cycle_preset_is_half_decades_up_and_back():
    spec = parse_spec({**BASE, "series": ["D", "A"], "pressure": {"preset": "cycle", "start": 1e3}})
    lv = spec.levels("D")
    up = [p for p, b in lv if b == "up"]
    down = [p for p, b in lv if b == "down"]
    assert len(up) == 11 and len(down) == 10
    assert up[0] == pytest.approx(1e3) and up[-1] == pytest.approx(1e8)
    assert np.allclose(np.diff(np.log10(up)), 0.5)
    assert down == up[-2::-1]
    # from the preparation pressure of each series (D 1 kPa, A 10 kPa) by default
    spec2 = parse_spec({**BASE, "series": ["D", "A"], "pressure": {"preset": "compression"}})
    assert spec2.levels("D")[0][0] == pytest.approx(1e3) and len(spec2.levels("D")) == 11
    assert spec2.levels("A")[0][0] == pytest.approx(1e4) and len(spec2.levels("A")) == 9


def test_examples_are_valid():
    root = HERE.parent / "examples"
    paper = load_spec(root / "paper.toml")
    assert set(paper.series) == {"A", "A0", "B", "C", "D", "Z"} and paper.samples == 5
    assert max(p for p, _ in paper.levels("A")) == pytest.approx(1e8)
    quick = load_spec(root / "quick.toml")
    assert len(quick.series) == 2 and quick.samples == 2
    large = load_spec(root / "large.toml")  # #17: one packing of 100 000 beads, prepared where the gas jams fast
    assert large.n == 100_000 and large.prep_pressure("A") == pytest.approx(1e6)
    assert large.protocol["gas_finish"] == "minimise"


def test_cli_style_exit_on_bad_spec(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('n = -1\nsamples = 1\nseries = ["D"]\npressure = [1e5]\noutput = "%s"\n' % (tmp_path / "o"))
    r = subprocess.run([sys.executable, "-m", "beadpack.cli", "campaign", str(spec), "--no-progress"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "n = -1" in lines[0]
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------------
# scheduler errors: one clear error, nothing written
# ---------------------------------------------------------------------------


def test_unreachable_scheduler_writes_nothing(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    t0 = time.perf_counter()
    with pytest.raises(CampaignError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_campaign(spec, scheduler="tcp://127.0.0.1:9", scheduler_timeout=1.0, progress=False)
    assert time.perf_counter() - t0 < 30
    assert not out.exists()


def test_missing_dask_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    out = tmp_path / "out"
    with pytest.raises(CampaignError, match=r"pip install 'beadpack\[dask\]'"):
        run_campaign(write_spec(tmp_path, out), scheduler="tcp://127.0.0.1:8786", progress=False)
    assert not out.exists()


# ---------------------------------------------------------------------------
# a tiny campaign: physics in the table, resume, spec change
# ---------------------------------------------------------------------------


def test_tiny_campaign_table(reference):
    _, res, df = reference
    out = Path(res["output"])
    assert res["steps"] == 2 * (1 + 3 * 4) and res["ran"] == res["steps"] and res["skipped"] == 0
    assert len(df) == 2 * 3 * 2  # samples x levels x (standard, frictionless)
    std = df[df.variant == "standard"]
    # stress control reached each target (stress criterion 1e-4 P)
    assert np.allclose(std["pressure"], std["P_target"], rtol=2e-4)
    # a Bravais lattice responds affinely: B equals its Voigt estimate (§IV B)
    assert np.allclose(df["B"], df["B_voigt"], rtol=1e-8)
    assert (std["z_star"] == 12.0).all()
    # eq. (22) and eq. (25) hold row by row
    nu = (3 * std.B - 2 * std.G) / (6 * std.B + 2 * std.G)
    assert np.allclose(std.nu, nu, rtol=1e-10)
    from beadpack.core.material import GLASS

    assert np.allclose(std.b_r, std.B / (GLASS.E_tilde ** (2 / 3) * std.pressure ** (1 / 3)), rtol=1e-6)
    # Hertz: moduli grow as P^(1/3) at fixed structure; the P path 1 -> 2 -> 1 MPa returns to the start
    s1 = std[std.level == 1].set_index("sample")
    s2 = std[std.level == 2].set_index("sample")
    s3 = std[std.level == 3].set_index("sample")
    assert np.allclose(s2.B / s1.B, 2 ** (1 / 3), rtol=1e-3)
    assert np.allclose(s3.B, s1.B, rtol=1e-4)
    assert list(std.branch) == ["up", "up", "down"] * 2
    # frictionless moduli (A00) are softer in shear than with tangential elasticity (Fig. 7)
    fr = df[df.variant == "frictionless"]
    assert (fr.G.values < std.G.values).all()
    # the summary has mean and s.d. over the two samples
    summ = pd.read_parquet(res["summary"])
    assert set(summ.n_samples) == {2}
    assert {"B_mean", "B_sd", "z_star_mean"} <= set(summ.columns)
    assert (out / "results.csv").is_file() and (out / "summary.csv").is_file()
    assert (out / "states" / "A0" / "s01" / "L03.h5").is_file()
    md = summary_markdown(out).splitlines()
    assert md[0].startswith("| series | variant |") and len(md) == 2 + len(summ)
    # no wall-clock columns: identical runs give identical tables
    assert not [c for c in df.columns if c.endswith(("seconds", "_s", "wall_time"))]


class _Killed(BaseException):
    """Stands for SIGKILL: not an Exception, so nothing catches it."""


def test_kill_and_resume_recomputes_nothing(reference, tmp_path, monkeypatch):
    _, ref, ref_df = reference
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    real = _execute_step
    calls: list[str] = []
    k = 7

    def dying(task, out_dir):
        if len(calls) == k:
            raise _Killed()
        calls.append(task["id"])
        return real(task, out_dir)

    monkeypatch.setattr(steps_module, "_execute_step", dying)
    with pytest.raises(_Killed):
        run_campaign(spec, workers=0, progress=False)
    first = list(calls)
    assert len(first) == k
    calls.clear()

    def counting(task, out_dir):
        calls.append(task["id"])
        return real(task, out_dir)

    monkeypatch.setattr(steps_module, "_execute_step", counting)
    res = run_campaign(spec, workers=0, progress=False)
    assert res["resumed"] and res["skipped"] == k and res["ran"] == ref["steps"] - k
    assert not set(calls) & set(first), "a finished step was recomputed"
    log = (out / "campaign.log").read_text()
    for sid in first:
        assert f"SKIP {sid} (done)" in log
    # the resume line counts what is really done: steps, and pressure levels per series
    n_levels = sum(sid.endswith("_pressure") for sid in first)
    assert f"RESUME {k} of {ref['steps']} steps done; A0: {n_levels} of 6 pressure levels (s01 after level" in log
    pd.testing.assert_frame_equal(pd.read_parquet(res["results"]), ref_df)
    # a third run does nothing
    calls.clear()
    res3 = run_campaign(spec, workers=0, progress=False)
    assert calls == [] and res3["skipped"] == ref["steps"]
    # every record names the code that computed it; a resume under other code says so
    rec = json.loads((out / "steps" / "A0" / "s01" / "L01_moduli.json").read_text())
    assert rec["code"] == code_fingerprint()
    meta = json.loads((out / "campaign.json").read_text())
    (out / "campaign.json").write_text(json.dumps({**meta, "code": "0" * 64}))
    with pytest.warns(UserWarning, match="code changed since this campaign started"):
        run_campaign(spec, workers=0, progress=False)
    assert "WARNING beadpack's code changed" in (out / "campaign.log").read_text()


def test_failing_step_is_reported_and_resumable(tmp_path, monkeypatch):
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    real = _execute_step

    def bad(task, out_dir):
        if task["id"] == "A0/s01/L02_pressure":
            raise RuntimeError("boom")
        return real(task, out_dir)

    monkeypatch.setattr(steps_module, "_execute_step", bad)
    with pytest.raises(CampaignError, match=r"1 step\(s\) failed, first A0/s01/L02_pressure: RuntimeError: boom"):
        run_campaign(spec, workers=0, progress=False)
    log = (out / "campaign.log").read_text()
    assert "FAIL A0/s01/L02_pressure" in log and "BLOCKED A0/s01/L03_pressure" in log
    assert (out / "steps" / "A0" / "s02" / "L03_moduli.json").is_file()  # the other chain finished
    monkeypatch.setattr(steps_module, "_execute_step", real)
    res = run_campaign(spec, workers=0, progress=False)
    assert res["rows"] == 12


def test_changed_spec_is_refused_unless_new_output(reference, tmp_path):
    spec, res, _ = reference
    out = Path(res["output"])
    changed = tmp_path / "changed.toml"
    changed.write_text(spec.read_text().replace("levels = [1e6, 2e6, 1e6]", "levels = [1e6, 3e6]"))
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(CampaignError, match="different spec.*--new-output"):
        run_campaign(changed, workers=0, progress=False)
    assert sorted(p.name for p in out.iterdir()) == before
    new = run_campaign(changed, workers=0, progress=False, new_output=True)
    assert new["output"] == str(out) + "-2" and new["rows"] == 2 * 2 * 2


def test_local_process_pool_equals_in_process(reference, tmp_path, monkeypatch):
    _, ref, ref_df = reference
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]))
    res = run_campaign(write_spec(tmp_path, tmp_path / "out"), workers=2, progress=True)
    assert res["backend"].startswith("local process pool, 2")
    pd.testing.assert_frame_equal(pd.read_parquet(res["results"]), ref_df)


def test_dask_local_cluster_equals_in_process(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    _, ref, ref_df = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as lc:
        res = run_campaign(write_spec(tmp_path, tmp_path / "out"), scheduler=lc.scheduler_address,
                           progress=False)  # fmt: skip
    assert res["backend"].startswith("dask scheduler")
    pd.testing.assert_frame_equal(pd.read_parquet(res["results"]), ref_df)


@pytest.mark.slow
def test_sigkill_and_resume_subprocess(reference, tmp_path):
    """A real SIGKILL of the whole campaign (main process and pool workers) in the middle, then a rerun."""
    _, ref, ref_df = reference
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "beadpack.cli", "campaign", str(spec), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            n_done = len(list((out / "steps").rglob("*.json"))) if (out / "steps").is_dir() else 0
            if n_done >= 8:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    done_before = {p.relative_to(out) for p in (out / "steps").rglob("*.json")}
    assert 8 <= len(done_before) < ref["steps"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout.strip().splitlines()[-1])
    assert res["skipped"] >= len(done_before)
    log = (out / "campaign.log").read_text()
    assert log.count("SKIP ") >= len(done_before)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), ref_df)


def _session_processes(sid: int) -> list[tuple[int, int, str]]:
    """(pid, ppid, state) of the live (non-zombie) processes of session ``sid``."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            rest = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if int(rest[3]) == sid and rest[0] != "Z":
            found.append((int(d.name), int(rest[1]), rest[0]))
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_parent_kill_leaves_no_worker(reference, tmp_path):
    """SIGKILL of the campaign's process alone (not its group): the pool workers die with it, write
    nothing more, and a rerun finishes with the table of an uninterrupted run."""
    _, ref, ref_df = reference
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "beadpack.cli", "campaign", str(spec), "--workers", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None:
            if (out / "steps").is_dir() and len(list((out / "steps").rglob("*.json"))) >= 4:
                break
            time.sleep(0.05)
        workers = [p for p in _session_processes(proc.pid) if p[1] == proc.pid]
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert len(workers) >= 2, "the pool had not started"
    after_kill = sorted(str(p.relative_to(out)) for p in (out / "steps").rglob("*.json"))
    deadline = time.time() + 30
    while _session_processes(proc.pid) and time.time() < deadline:
        time.sleep(0.1)
    assert _session_processes(proc.pid) == []
    assert sorted(str(p.relative_to(out)) for p in (out / "steps").rglob("*.json")) == after_kill
    assert len(after_kill) < ref["steps"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"RESUME {len(after_kill)} of {ref['steps']} steps done" in (out / "campaign.log").read_text()
    pd.testing.assert_frame_equal(pd.read_parquet(out / "results.parquet"), ref_df)


def _copy_campaign(reference, tmp_path) -> tuple[Path, Path]:
    """A copy of the reference campaign folder and a spec that points to it (a rerun skips every step)."""
    import shutil

    _, res, _ = reference
    out = tmp_path / "out"
    shutil.copytree(res["output"], out)
    return write_spec(tmp_path, out), out


def test_stale_temporaries_are_removed_from_every_folder(reference, tmp_path):
    spec, out = _copy_campaign(reference, tmp_path)
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()  # a writer that died: its pid is free
    dead, alive = child.pid, os.getpid()
    places = ["campaign.json", "results.csv", "states/A0/s01/L02.h5", "steps/A0/s02/L01_moduli.json",
              "triaxial/A0_s01_L01/triaxial.csv"]  # fmt: skip
    stale = []
    for rel in places:
        f = out / f"{rel}.tmp-{dead}-0123abcd"
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(b"partial")
        stale.append(f)
    live = out / f"results.csv.tmp-{alive}-89abcdef"  # a write in progress (this process) is left alone
    live.write_bytes(b"writing")
    res = run_campaign(spec, workers=0, progress=False)
    assert res["ran"] == 0
    assert not [f for f in stale if f.exists()] and live.exists()
    assert f"removed {len(stale)} stale temporary file(s)" in (out / "campaign.log").read_text()


def test_one_run_at_a_time_per_folder(reference, tmp_path):
    import fcntl

    spec, out = _copy_campaign(reference, tmp_path)
    with open(out / "campaign.lock", "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(CampaignError, match="is in use by another run of this campaign"):
            run_campaign(spec, workers=0, progress=False)
    assert run_campaign(spec, workers=0, progress=False)["ran"] == 0  # the lock is released with its holder


ZSPEC = """
name = "z"
output = "{out}"
n = 60
samples = 1
seeds = [1]
series = ["Z"]
[pressure]
levels = ["1kPa"]
[measure]
analyse = false
moduli = false
[protocol]
max_steps = 2000
inertia = INERTIA
"""


def test_protocol_inertia_changes_the_preparation(tmp_path):
    """protocol.inertia reaches prepare (it used to be dropped): two specs that differ only in it give
    different preparations, each recording the inertia it was given."""
    from beadpack.io.hdf5 import load_packing

    preps = {}
    for inertia in ("1e-4", "1e-2"):
        out = tmp_path / f"out{inertia}"
        spec = write_spec(tmp_path, out, ZSPEC.replace("INERTIA", inertia), name=f"z{inertia}.toml")
        run_campaign(spec, workers=0, progress=False)
        rec = json.loads((out / "steps" / "Z" / "s01" / "L00_prep.json").read_text())
        assert rec["options"] == {"inertia": float(inertia), "max_steps": 2000}
        assert rec["parameters"]["inertia"] == float(inertia) and rec["parameters"]["max_steps"] == 2000
        lev = json.loads((out / "steps" / "Z" / "s01" / "L01_pressure.json").read_text())
        assert lev["options"] == {"inertia": float(inertia), "max_steps": 2000}
        preps[inertia] = load_packing(out / "states" / "Z" / "s01" / "L00_prep.h5")
    assert not np.array_equal(preps["1e-4"].pos, preps["1e-2"].pos)


def test_flatten_rules():
    flat = flatten({
        "a": 1, "m": [[1, 2, 3], [4, 5, 6], [7, 8, 9]], "v": [1.0, 2.0], "long": list(range(40)),
        "d": {"x": None, "seconds": 3.0}, "seconds": 1.0, "solver_info": {"factor_s": 0.1, "iterations": 4},
    })  # fmt: skip
    assert flat["a"] == 1 and flat["m_23"] == 6 and flat["v_1"] == 2.0
    assert json.loads(flat["long"]) == list(range(40))
    assert math.isnan(flat["d_x"])
    assert "seconds" not in flat and "d_seconds" not in flat and "solver_info_factor_s" not in flat
    assert flat["solver_info_iterations"] == 4


def test_oversubscription_is_named(monkeypatch):
    """More workers than cores, or a busy machine, gets a warning line (numba threads stall on shared cores)."""
    from beadpack.study import executors

    monkeypatch.setattr(executors, "default_workers", lambda: 2)
    monkeypatch.setattr(executors.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert "3 workers on 2 usable core(s)" in executors.oversubscription(3)
    assert executors.oversubscription(2) is None
    monkeypatch.setattr(executors.os, "getloadavg", lambda: (2.0, 2.0, 2.0))
    assert "the machine is busy (load average 2.0 on 2 core(s))" in executors.oversubscription(1)


def test_paper_campaign_hash_is_stable():
    """The n = 4000 reproduction campaign resumes across sessions only if its spec hash does not change when
    the spec grammar grows (a key added later is hashed only when set)."""
    from beadpack.study.spec import spec_hash

    root = Path(__file__).resolve().parents[1]
    running = "ad73dfba16aae233cbb4889ce528a144cf5fcaa0c774a31d00032e0ea223b3e2"  # /work/campaign_results/paper
    assert spec_hash(load_spec(root / "examples" / "paper.toml")) == running


def test_archive_keeps_only_needed_states_and_resumes(reference, tmp_path, monkeypatch):
    """A campaign stopped mid-way, archived (records and tables, but only the states an unfinished step reads),
    then resumed from the archive: nothing with a record reruns, and the table equals the uninterrupted run's."""
    from beadpack.study.archive import archive_campaign, done_steps, needed_states
    from beadpack.study.plan import build_plan

    _, ref, ref_df = reference
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    real = _execute_step
    calls: list[str] = []
    k = 9  # sample 1 through its level 2, part of the way

    def dying(task, out_dir):
        if len(calls) == k:
            raise _Killed()
        calls.append(task["id"])
        return real(task, out_dir)

    monkeypatch.setattr(steps_module, "_execute_step", dying)
    with pytest.raises(_Killed):
        run_campaign(spec, workers=0, progress=False)
    plan = build_plan(load_spec(spec))
    assert done_steps(out, plan) == set(calls)
    keep = needed_states(out, plan)
    # the states of the chain tips stay; an interior state every reader of which has run is dropped
    states = {t["state_out"] for t in plan if t["state_out"] and t["id"] in calls}
    assert keep and keep < states
    dest = tmp_path / "archive"
    res = archive_campaign(out, dest)
    assert res["states_kept"] == len(keep) and res["states_dropped"] == len(states - keep)
    held = {p.relative_to(dest).as_posix() for p in (dest / "states").rglob("*.h5")}
    assert held == keep
    assert not (dest / "campaign.lock").exists()
    with pytest.raises(ParameterError, match="exists; use --force"):
        archive_campaign(out, dest)
    # resuming from the archive reruns nothing that has a record
    assert done_steps(dest, plan) == set(calls)
    ran: list[str] = []

    def counting(task, out_dir):
        ran.append(task["id"])
        return real(task, out_dir)

    monkeypatch.setattr(steps_module, "_execute_step", counting)
    spec2 = write_spec(tmp_path, dest, name="spec2.toml")
    res2 = run_campaign(spec2, workers=0, progress=False)
    assert not set(ran) & set(calls) and len(ran) == ref["steps"] - k
    pd.testing.assert_frame_equal(pd.read_parquet(res2["results"]), ref_df)


def test_missing_needed_state_reruns_its_step(reference, tmp_path):
    """A state that an unfinished step reads, lost: its step is not done, so the resume remakes it."""
    from beadpack.study.archive import done_steps
    from beadpack.study.plan import build_plan

    spec, out = _copy_campaign(reference, tmp_path)
    plan = build_plan(load_spec(spec))
    assert done_steps(out, plan) == {t["id"] for t in plan}
    (out / "steps" / "A0" / "s02" / "L03_moduli.json").unlink()
    (out / "states" / "A0" / "s02" / "L03.h5").unlink()
    done = done_steps(out, plan)
    assert {t["id"] for t in plan} - done == {"A0/s02/L03_pressure", "A0/s02/L03_moduli"}
    (out / "states" / "A0" / "s02" / "L01.h5").unlink()  # not read by any unfinished step
    assert done_steps(out, plan) == done
    (out / "states" / "A0" / "s02" / "L02.h5").unlink()  # read by the rerun of L03_pressure: up the chain
    assert {t["id"] for t in plan} - done_steps(out, plan) == {
        "A0/s02/L01_pressure",
        "A0/s02/L02_pressure",
        "A0/s02/L03_pressure",
        "A0/s02/L03_moduli",
    }


def test_a_sample_shares_one_jammed_gas_among_a_a0_and_c():
    """The paper's plan computes the jammed gas of A, A0 and C once per sample (a gas step of A), and their
    preparations start from it; B, D and Z keep their own gas; step_count counts the gas steps."""
    from beadpack.study.plan import build_plan

    root = Path(__file__).resolve().parents[1]
    spec = load_spec(root / "examples" / "paper.toml")
    plan = build_plan(spec)
    assert len(plan) == spec.step_count()
    gas = [t for t in plan if t["kind"] == "gas"]
    assert [t["id"] for t in gas] == [f"A/s{k:02d}/L00_gas" for k in range(1, spec.samples + 1)]
    by_id = {t["id"]: t for t in plan}
    for k in range(1, spec.samples + 1):
        for s in ("A", "A0", "C"):
            prep = by_id[f"{s}/s{k:02d}/L00_prep"]
            assert prep["needs"] == [f"A/s{k:02d}/L00_gas"] and prep["state_in"] == f"states/A/s{k:02d}/L00_gas.h5"
        for s in ("B", "D", "Z"):
            prep = by_id[f"{s}/s{k:02d}/L00_prep"]
            assert prep["needs"] == [] and prep["state_in"] is None
    # one series alone, or another pressure for one of them: nothing to share
    one = parse_spec({"n": 32, "samples": 1, "series": ["A", "D"], "pressure": {"levels": [1e5]}})
    assert not [t for t in build_plan(one) if t["kind"] == "gas"]
    apart = parse_spec(
        {
            "n": 32,
            "samples": 1,
            "series": ["A", "A0"],
            "pressure": {"levels": [1e5], "series": {"A0": {"levels": [1e5], "prep": 2e4}}},
        }
    )
    assert not [t for t in build_plan(apart) if t["kind"] == "gas"]


@contextlib.contextmanager
def _one_numba_thread():
    import numba

    prev = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(prev)


def test_campaign_with_a_shared_gas_equals_own_preparations(tmp_path):
    """A tiny real campaign of A and A0 (one gas step for both): each preparation is prepare() from the gas
    step's state, bit for bit (which equals the series' own full preparation: tests/test_protocols.py), and the
    gas step's record counts its steps, the preparations' records only their own."""
    from beadpack.io.hdf5 import load_packing
    from beadpack.protocols.series import prepare

    spec = tmp_path / "s.toml"
    spec.write_text(
        f'n = 48\nsamples = 1\nseeds = [2]\nseries = ["A", "A0"]\noutput = "{tmp_path / "out"}"\n'
        "[pressure]\nlevels = [1e4]\n[measure]\nanalyse = false\nmoduli = false\n"
    )
    res = run_campaign(spec, workers=0, progress=False)
    out = Path(res["output"])
    assert res["steps"] == 5 and (out / "steps" / "A" / "s01" / "L00_gas.json").is_file()
    gas = load_packing(out / "states" / "A" / "s01" / "L00_gas.h5")
    gas_steps = json.loads((out / "steps" / "A" / "s01" / "L00_gas.json").read_text())["steps_total"]
    assert gas_steps == gas.meta["stages"][-1]["steps"] > 0
    for s in ("A", "A0"):
        with _one_numba_thread():  # as a campaign step runs (MD is deterministic for a thread count)
            ref = prepare(s, 48, 1e4, seed=2, gas=gas)
        got = load_packing(out / "states" / s / "s01" / "L00_prep.h5")
        assert np.array_equal(got.pos, ref.pos) and np.array_equal(got.L, ref.L), s
        rec = json.loads((out / "steps" / s / "s01" / "L00_prep.json").read_text())
        own = sum(st["steps"] for st in ref.meta["stages"][len(gas.meta["stages"]) :])
        assert rec["gas"] == "states/A/s01/L00_gas.h5" and rec["steps_total"] == own, s


def _dying_gas(monkeypatch, series_module):
    """(the real jammed_gas, the steps of its snapshots, a jammed_gas killed after its second snapshot);
    partial states are saved at every snapshot."""
    monkeypatch.setattr(steps_module, "PARTIAL_SECONDS", 0.0)
    real = series_module.jammed_gas
    seen: list[int] = []

    def dying(*args, snapshot=None, **kw):
        def snap(q):
            snapshot(q)
            seen.append(q.meta["jammed_gas_partial"]["steps"])
            if len(seen) == 2:
                raise _Killed()

        return real(*args, snapshot=snap if kw.get("resume") is None else snapshot, **kw)

    return real, seen, dying


def test_killed_gas_step_continues_from_its_partial_state(tmp_path, monkeypatch):
    """The campaign's gas step saves partial states; killed after one, the rerun continues from it and the
    campaign ends with the states of an uninterrupted run; the finished step leaves no partial state."""
    from beadpack.io.hdf5 import load_packing
    from beadpack.protocols import series as series_module

    real, seen, dying = _dying_gas(monkeypatch, series_module)

    spec = tmp_path / "s.toml"
    spec.write_text(
        f'n = 48\nsamples = 1\nseeds = [2]\nseries = ["A", "A0"]\noutput = "{tmp_path / "out"}"\n'
        "[pressure]\nlevels = [1e4]\n[measure]\nanalyse = false\nmoduli = false\n"
    )
    monkeypatch.setattr(series_module, "jammed_gas", dying)
    with pytest.raises(_Killed):
        run_campaign(spec, workers=0, progress=False)
    out = tmp_path / "out"
    part = out / "partial" / "A" / "s01" / "L00_gas.h5"
    assert part.is_file() and load_packing(part).meta["jammed_gas_partial"]["steps"] == seen[-1]
    run_campaign(spec, workers=0, progress=False)
    rec = json.loads((out / "steps" / "A" / "s01" / "L00_gas.json").read_text())
    assert rec["continued_from"] is True and not part.exists()
    with _one_numba_thread():  # as a campaign step runs (MD is deterministic for a thread count)
        ref = real("A", 48, 1e4, seed=2)  # the uninterrupted gas
    got = load_packing(out / "states" / "A" / "s01" / "L00_gas.h5")
    assert np.array_equal(got.pos, ref.pos) and np.array_equal(got.L, ref.L) and got.step == ref.step


def test_protocol_gas_finish_is_checked_and_hashed_only_when_set():
    from beadpack.study.spec import spec_hash

    base = {"n": 32, "samples": 1, "series": ["A"], "pressure": {"levels": [1e4]}}
    with pytest.raises(SpecError, match="protocol.gas_finish = 'fast' must be one of 'md', 'minimise'"):
        parse_spec({**base, "protocol": {"gas_finish": "fast"}})
    plain, md = parse_spec(base), parse_spec({**base, "protocol": {"gas_finish": "md"}})
    fast = parse_spec({**base, "protocol": {"gas_finish": "minimise"}})
    assert spec_hash(plain) != spec_hash(fast) and spec_hash(md) != spec_hash(fast)
    assert protocol_kwargs(fast.protocol, "prepare") == {"gas_finish": "minimise"}


def test_killed_unshared_preparation_continues_from_its_partial_state(tmp_path, monkeypatch):
    """An A preparation with no A0 or C beside it has no gas step: its gas stage saves partial states inside
    the prep step.  Killed after one, the rerun continues from it; the state equals prepare() from scratch
    (bit for bit), the record counts every stage, and the finished step leaves no partial state."""
    from beadpack.io.hdf5 import load_packing
    from beadpack.protocols import series as series_module
    from beadpack.protocols.series import prepare

    real, seen, dying = _dying_gas(monkeypatch, series_module)

    spec = tmp_path / "s.toml"
    spec.write_text(
        f'n = 48\nsamples = 1\nseeds = [2]\nseries = ["A", "D"]\noutput = "{tmp_path / "out"}"\n'
        "[pressure]\nlevels = [1e4]\n[measure]\nanalyse = false\nmoduli = false\n"
    )
    monkeypatch.setattr(series_module, "jammed_gas", dying)
    with pytest.raises(_Killed):
        run_campaign(spec, workers=0, progress=False)
    out = tmp_path / "out"
    part = out / "partial" / "A" / "s01" / "L00_prep.h5"
    assert part.is_file() and load_packing(part).meta["jammed_gas_partial"]["steps"] == seen[-1]
    run_campaign(spec, workers=0, progress=False)
    rec = json.loads((out / "steps" / "A" / "s01" / "L00_prep.json").read_text())
    assert rec["continued_from"] is True and not part.exists()
    with _one_numba_thread():  # as a campaign step runs (MD is deterministic for a thread count)
        ref = prepare("A", 48, 1e4, seed=2)  # the uninterrupted preparation
    got = load_packing(out / "states" / "A" / "s01" / "L00_prep.h5")
    assert np.array_equal(got.pos, ref.pos) and np.array_equal(got.L, ref.L) and got.step == ref.step
    assert rec["steps_total"] == sum(st["steps"] for st in ref.meta["stages"])
    d = json.loads((out / "steps" / "D" / "s01" / "L00_prep.json").read_text())
    assert "continued_from" not in d  # D has no gas stage of this kind
