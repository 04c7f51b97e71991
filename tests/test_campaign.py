"""Campaign spec, runner, checkpoints and resume (beadpack.campaign).

The physics fixture is an FCC lattice built *at* the target pressure
(beadpack.lattice.fcc): it is in exact equilibrium, its response is affine, so
the bulk modulus in the tidy table must equal its Voigt estimate, and the steps
are fast.  It is plugged in through the spec key ``protocol.prepare``.
"""

from __future__ import annotations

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

from beadpack.study import steps as steps_module
from beadpack.study.runner import run_campaign
from beadpack.study.spec import CampaignError, SpecError, load_spec, parse_spec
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
        ({"pressure": {"levels": [1e5, -3.0]}}, ["pressure.levels[1] = -3.0", "positive"]),
        ({"pressure": {"levels": []}}, ["pressure.levels"]),
        ({"pressure": {"preset": "spiral"}}, ["unknown pressure preset 'spiral'", "cycle"]),
        ({"pressure": {"preset": "cycle", "speed": 2}}, ["unknown key 'speed' in table pressure"]),
        ({"pressure": {"preset": "cycle", "levels": [1e5]}}, ["exactly one of"]),
        ({"seeds": [1, 2]}, ["seeds has 2 entries but samples = 1"]),
        ({"measure": {"moduli": {"colour": 1}}}, ["unknown key 'colour' in table measure.moduli"]),
        ({"measure": {"moduli": {"slip": "yes"}}}, ["measure.moduli.slip"]),
        ({"protocol": {"cundall": 1.5}}, ["protocol.cundall = 1.5"]),
        ({"protocol": {"prepare": "nosuchmodule_xyz:f"}}, ["protocol.prepare", "cannot be imported"]),
    ],
)
def test_spec_errors_are_one_clear_line(change, words):
    data = {**BASE, **change}
    with pytest.raises(SpecError) as ei:
        parse_spec(data, source="bad.toml")
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(tmp_path / "nope.toml")
    f = tmp_path / "broken.toml"
    f.write_text("n = [1,\n")
    with pytest.raises(SpecError, match="not valid TOML"):
        load_spec(f)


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
