"""Stress-path programmes of a campaign (``[[measure.path]]``): spec, steps, resume, the paths table, figures.

The physics fixture is the 32-grain FCC lattice of test_campaign, built in equilibrium at the level's pressure.
Its stops are checked against the level's own moduli record: the first stop (q/p = 0) is the level's state, so
its 6×6 C is the level's C; the next one lies on the linear response of that C (ε₁ = S₁₁ q to Hertz order).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from beadpack.experiments import path as path_module
from beadpack.experiments.path import PathOptions
from beadpack.study import steps as steps_module
from beadpack.study.figures import make_figures
from beadpack.study.figures_paths import path_figures
from beadpack.study.plan import build_plan
from beadpack.study.runner import run_campaign
from beadpack.study.spec import SpecError, load_spec, parse_spec, path_option_keys, spec_hash
from beadpack.study.steps import _execute_step

P0 = 1e6


def fcc_prepare(series: str, n: int, pressure: float, *, seed: int = 0):
    """Test recipe: a 32-grain FCC lattice (μ = ∞) in equilibrium at ``pressure``."""
    from beadpack.protocols.lattice import fcc

    p = fcc(2, pressure, mu=math.inf)  # no sliding: compress_to needs no release_sliding, the steps are fast
    p.seed = seed
    return p


SPEC = """
name = "paths"
output = "{out}"
n = 32
samples = 2
seeds = [1, 2]
series = ["A"]
[pressure]
levels = [1e6, 2e6]
prep = 1e6
[measure]
analyse = true
moduli = true
[[measure.path]]
name = "qp"
at = [1e6]
stops = [0.0, 0.05, 0.1]
[[measure.path]]
name = "strain"
at = ["2MPa"]
path = "triaxial"
stop_kind = "strain"
stops = [0.0, 2e-4]
max_strain = 0.01
[protocol]
prepare = "test_campaign_paths:fcc_prepare"
"""
QP_STOPS = (0.0, 0.05, 0.1)
N_STOPS = 2 * (3 + 2)  # samples x (qp + strain stops)


def write_spec(tmp: Path, out: Path) -> Path:
    f = tmp / "spec.toml"
    f.write_text(SPEC.format(out=out))
    return f


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run: (result dict, results table, paths table)."""
    tmp = tmp_path_factory.mktemp("ref")
    res = run_campaign(write_spec(tmp, tmp / "out"), workers=0, progress=False)
    out = Path(res["output"])
    return res, pd.read_parquet(res["results"]), pd.read_parquet(out / "paths.parquet")


# ---------------------------------------------------------------------------
# the spec
# ---------------------------------------------------------------------------

BASE = {"n": 32, "samples": 1, "series": ["A", "D"], "pressure": {"levels": [1e5, 2e5]}}


def _with(**prog) -> dict:
    return {**BASE, "measure": {"path": [{"name": "tx", "at": [1e5], **prog}]}}


@pytest.mark.parametrize(
    "data, words",
    [
        (_with(name="Bad Name"), ["measure.path[0].name = 'Bad Name'", "lower-case identifier"]),
        (
            {**BASE, "measure": {"path": [{"name": "tx", "at": [1e5]}, {"name": "tx", "at": [1e5]}]}},
            ["measure.path[1].name = 'tx' repeats"],
        ),  # fmt: skip
        (_with(colour=1), ["unknown key 'colour' in table measure.path.tx", "stop_kind"]),
        (_with(kind="k0"), ["unknown key 'kind' in table measure.path.tx", "path"]),
        (_with(path="spiral"), ["measure.path.tx.path = 'spiral' is not one of triaxial, k0, proportional"]),
        (_with(stops=[0.1, 0.5], stop_kind="strain"), ["measure.path.tx.stops[1] = 0.5 is outside", "[0, 0.2]"]),
        (_with(stops=[0.1, 3.5]), ["measure.path.tx.stops[1] = 3.5 is outside the reachable range [0, 3)"]),
        (_with(stops=[0.4, 0.2]), ["measure.path.tx.stops[1] = 0.2 must exceed stops[0] = 0.4"]),
        (_with(stops=["1%"]), ["measure.path.tx.stops[0] = '1%' is not a number"]),
        (_with(stops=0.2), ["measure.path.tx.stops = 0.2 must be a non-empty list"]),
        (_with(max_strain=0.5), ["measure.path.tx.max_strain = 0.5 is outside the allowed range (0, 0.2]"]),
        (_with(inertia="fast"), ["measure.path.tx.inertia = 'fast' is not a number"]),
        (_with(stop_inertia=1e-2), ["measure.path.tx.stop_inertia = 0.01 is outside the allowed range (0, 0.001]"]),
        (_with(relax_max_steps=2.5), ["measure.path.tx.relax_max_steps = 2.5 must be an integer"]),
        (_with(ratios=[1, 1, 1], path="proportional"), ["measure.path.tx.ratios", "must grow"]),
        (_with(at=[3e5]), ["measure.path.tx.at[0] = 300000 Pa is not one of the pressure levels", "100000, 200000"]),
        (_with(at=[1e5], branch="down"), ["measure.path.tx.at[0] = 100000 Pa", "on the 'down' branch"]),
        (_with(at=None), ["measure.path.tx.at = None must be a non-empty list of pressure levels"]),
        (_with(at=["10 parsecs"]), ["measure.path.tx.at[0] = '10 parsecs'", "unit"]),
        (_with(branch="sideways"), ["measure.path.tx.branch = 'sideways' must be one of"]),
        (_with(series=["B"]), ["measure.path.tx.series = ['B'] must be a list of distinct series"]),
        ({**BASE, "measure": {"path": []}}, ["measure.path = [] must be a list of tables"]),
        ({**BASE, "measure": {"path": [5]}}, ["measure.path[0] = 5 must be a table"]),
    ],
)
def test_spec_errors_are_one_line_naming_the_key(data, words):
    with pytest.raises(SpecError) as ei:
        parse_spec(data, source="bad.toml")
    msg = str(ei.value)
    assert len(msg.splitlines()) == 1 and msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg, msg


def test_spec_keys_are_the_path_options():
    """Every PathOptions field is a spec key (``kind`` as ``path``, the CLI's name): none is silently unknown."""
    fields = {f.name for f in dataclasses.fields(PathOptions)}
    assert set(path_option_keys()) == (fields - {"kind"}) | {"path"}


def test_programmes_make_steps_and_keep_old_hashes():
    spec = parse_spec({
        **BASE, "pressure": {"levels": [1e5, 2e5, 1e5]},
        "measure": {"path": [
            {"name": "tx", "at": [1e5], "stops": [0.1, 0.2]},
            {"name": "oedo", "series": ["D"], "at": [2e5], "path": "k0", "stops": [0.1], "branch": "both"},
            {"name": "back", "at": ["100kPa"], "branch": "down", "stop_kind": "strain", "stops": [0.01]},
        ]},
    })  # fmt: skip
    kinds = {(t["series"], t["level"], t["kind"]) for t in build_plan(spec) if t["kind"].startswith("path_")}
    assert kinds == {("A", 1, "path_tx"), ("D", 1, "path_tx"), ("D", 2, "path_oedo"), ("A", 3, "path_back"),
                     ("D", 3, "path_back")}  # fmt: skip
    prog = spec.path_programme("path_oedo")
    assert prog["options"] == {"kind": "k0", "stops": [0.1]} and prog["series"] == ["D"]
    assert PathOptions(**prog["options"]).kind == "k0"
    # no programme: the hash is that of the spec before [[measure.path]] existed (the key is left out)
    plain = parse_spec(BASE)
    assert plain.measure["path"] is None
    with_path = parse_spec(_with(stops=[0.1]))
    assert spec_hash(with_path) != spec_hash(plain)
    assert spec_hash(parse_spec(_with(stops=[0.2]))) != spec_hash(with_path)


def test_example_spec():
    spec = load_spec(Path(__file__).resolve().parents[1] / "examples" / "anisotropy.toml")
    assert spec.series == ("A", "D") and spec.samples == 3 and spec.n == 4000
    assert spec.levels("A")[-1] == (1e5, "up") and spec.levels("D")[0] == (1e3, "up")
    opts = PathOptions(**spec.path_programme("path_triaxial")["options"])
    assert opts.kind == "triaxial" and opts.stop_kind == "strain" and len(opts.stops) == 8
    assert opts.stops[-1] == opts.max_strain == 0.2
    paths = [t for t in build_plan(spec) if t["kind"] == "path_triaxial"]
    assert len(paths) == 6 and {t["P_target"] for t in paths} == {1e5}


# ---------------------------------------------------------------------------
# a tiny campaign
# ---------------------------------------------------------------------------


def test_paths_table_and_physics(reference):
    res, results, paths = reference
    out = Path(res["output"])
    assert len(paths) == N_STOPS and (out / "paths.csv").is_file()
    for col in ("series", "programme", "sample", "seed", "level", "P_target", "stop", "q_over_p", "eps1", "eps_v",
                "p", "q", "C_11", "C_44", "C_12", "C_66", "C11", "C33", "C44", "C66", "C13", "G_hh", "G_hv",
                "G_hh_over_G_hv", "fabric_anisotropy", "fabric_axial", "z_star", "x0", "inertia_max_way",
                "inertia_max_near"):  # fmt: skip
        assert col in paths.columns, col
    assert not [c for c in paths.columns if "seconds" in c]
    assert list(paths.programme.unique()) == ["qp", "strain"]
    assert (paths.converged).all()
    std = results[results.variant == "standard"].set_index(["sample", "level"])
    voigt = [f"C_{a}{b}" for a in range(1, 7) for b in range(1, 7)]
    for (prog, sample, level), d in paths.groupby(["programme", "sample", "level"]):
        d = d.sort_values("stop")
        # the path starts at its level and goes one way: q/p and ε₁ grow from stop to stop
        assert (d.level == (1 if prog == "qp" else 2)).all() and d.stop.tolist() == list(range(len(d)))
        assert np.all(np.diff(d.q_over_p) > 0) and np.all(np.diff(d.eps1) > 0)
        first = d.iloc[0]
        # the first stop (q/p = 0, ε₁ = 0) is the level's own state, relaxed again at its own pressure: its C is
        # the level's moduli C, to the stress criterion of equilibrium (1e-4 P; C ∝ P^(1/3))
        C0 = std.loc[(sample, level), voigt].to_numpy(float)
        assert np.allclose(first[voigt].to_numpy(float), C0, rtol=1e-4, atol=1e-9 * np.abs(C0).max())
        assert abs(first.eps1) < 1e-6 and abs(first.q_over_p) < 1e-4 and first.p == pytest.approx(level * P0, rel=1e-4)
        # TI fit about axis 1: the axial stiffness is invariant under rotations about that axis (C33 = C_11),
        # and G_hv is the mean of the two shears in planes that contain it
        assert np.allclose(d.C33, d.C_11, rtol=1e-12)
        assert np.allclose(d.G_hv, 0.5 * (d.C_55 + d.C_66), rtol=1e-12)
        assert np.allclose(d.z_star, 12.0) and np.allclose(d.x0, 0.0)
        if prog == "qp":
            # each q/p stop is held at its target; at small q the strain is the linear response of the level's C
            assert np.allclose(d.q_over_p, QP_STOPS, atol=1e-3)
            S = np.linalg.inv(C0.reshape(6, 6))
            second = d.iloc[1]
            assert second.eps1 == pytest.approx(S[0, 0] * second.q, rel=0.02)
            assert second.eps_v == pytest.approx(S[:3, 0].sum() * second.q, rel=0.03)


def test_path_step_record_and_level_state(reference):
    res, _, paths = reference
    out = Path(res["output"])
    rec = json.loads((out / "steps" / "A" / "s01" / "L01_path_qp.json").read_text())
    assert "error" not in rec and rec["kind"] == "path_qp"
    assert rec["result"]["folder"] == "paths/qp/A_s01_L01"
    stops = rec["result"]["stops"]
    assert [s["index"] for s in stops] == [0, 1, 2] and len(stops[0]["C"]) == 6
    folder = out / rec["result"]["folder"]
    assert len(pd.read_csv(folder / "path.csv")) == 3 and (folder / stops[-1]["state"]).is_file()
    # the path only reads its level's state: the state is not rewritten after its pressure step's record
    state = out / "states" / "A" / "s01" / "L01.h5"
    assert state.stat().st_mtime_ns <= (out / "steps" / "A" / "s01" / "L01_pressure.json").stat().st_mtime_ns
    assert set(paths.folder) == {f"paths/{p}/A_s0{s}_L0{lv}" for p, lv in (("qp", 1), ("strain", 2)) for s in (1, 2)}


class _Killed(BaseException):
    """Stands for SIGKILL: not an Exception, so nothing catches it."""


def test_killed_path_step_resumes_after_its_last_stop(reference, tmp_path, monkeypatch):
    """A path killed after its first stop, its campaign moved to another folder (as an archive resumed
    elsewhere): the rerun runs only its remaining stops, and no finished step; the table equals that of an
    uninterrupted run."""
    _, _, ref_paths = reference
    out = tmp_path / "out"
    spec = write_spec(tmp_path, out)
    real_stop, real_step = path_module._stop, _execute_step
    stops: list[float] = []
    calls: list[str] = []

    def dying_stop(path, p, target, lam):
        if len(stops) == 1:
            raise _Killed()
        stops.append(target)
        return real_stop(path, p, target, lam)

    def counting(task, out_dir):
        calls.append(task["id"])
        return real_step(task, out_dir)

    monkeypatch.setattr(path_module, "_stop", dying_stop)
    monkeypatch.setattr(steps_module, "_execute_step", counting)
    with pytest.raises(_Killed):
        run_campaign(spec, workers=0, progress=False)
    killed = "A/s01/L01_path_qp"
    assert calls[-1] == killed and not (out / "steps" / "A" / "s01" / "L01_path_qp.json").exists()
    folder = out / "paths" / "qp" / "A_s01_L01"
    first = (folder / "stop_00.json").read_bytes()
    assert len(pd.read_csv(folder / "path.csv")) == 1
    finished = set(calls[:-1])
    stops.clear()
    calls.clear()

    def counting_stop(path, p, target, lam):
        stops.append(target)
        return real_stop(path, p, target, lam)

    monkeypatch.setattr(path_module, "_stop", counting_stop)
    moved = tmp_path / "moved"
    out.rename(moved)
    folder = moved / folder.relative_to(out)
    (tmp_path / "moved.toml").write_text(SPEC.format(out=moved))
    res = run_campaign(tmp_path / "moved.toml", workers=0, progress=False)
    assert not set(calls) & finished and calls[0] == killed
    assert stops[:2] == list(QP_STOPS[1:])  # the killed path went on from its stop 1
    assert len(stops) == N_STOPS - 1  # every stop once over both runs
    assert (folder / "stop_00.json").read_bytes() == first
    pd.testing.assert_frame_equal(pd.read_parquet(Path(res["output"]) / "paths.parquet"), ref_paths)


def test_failed_path_is_data_with_its_finished_stops(tmp_path, monkeypatch):
    """A path that fails (a BeadpackError) mid-way: the step is done, with its error and the stops before it."""
    from beadpack.experiments.path import PathNotReached

    real_stop = path_module._stop
    n = []

    def failing(path, p, target, lam):
        n.append(target)
        if target == 0.1:
            raise PathNotReached("the stop q/p = 0.1 was not reached")
        return real_stop(path, p, target, lam)

    monkeypatch.setattr(path_module, "_stop", failing)
    text = SPEC.replace("samples = 2", "samples = 1").replace("seeds = [1, 2]", "seeds = [1]")
    f = tmp_path / "spec.toml"
    f.write_text(text.format(out=tmp_path / "out"))
    res = run_campaign(f, workers=0, progress=False)
    paths = pd.read_csv(Path(res["output"]) / "paths.csv")
    qp = paths[paths.programme == "qp"]
    assert qp.stop.tolist() == [0, 1] and qp.path_error.str.contains("PathNotReached").all()
    assert paths[paths.programme == "strain"].path_error.isna().all()
    log = (Path(res["output"]) / "campaign.log").read_text()
    assert "DONE(measurement failed) A/s01/L01_path_qp" in log


# ---------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------


def _synthetic_paths() -> pd.DataFrame:
    rows = []
    for series in ("A", "D"):
        for sample, last in ((1, 0.75), (2, 0.85)):
            for k, eps in enumerate((0.0, 0.01, 0.05, 0.2)):
                qp = 0.8 * eps / (eps + 0.01)
                rows.append({
                    "series": series, "programme": "triaxial", "sample": sample, "seed": sample, "level": 3,
                    "branch": "up", "P_target": 1e5, "n": 4000, "stop": k, "q_over_p": qp, "eps1": eps,
                    "eps_v": 0.01 * eps - eps**2, "C11": 3e8 - 1e8 * qp, "C33": 3e8 + 1e8 * qp, "C44": 1.2e8,
                    "C66": 1.2e8 * (1 - 0.2 * qp), "C13": 1e8, "G_hh_over_G_hv": 1.0 + (last - 1.0) * k / 3,
                    "fabric_axial": 0.1 * qp, "fabric_anisotropy": 0.12 * qp, "z_star": 6.0 - 2 * qp,
                    "x0": 0.02 + 0.05 * qp,
                })  # fmt: skip
    return pd.DataFrame(rows)


def test_path_figures_from_a_synthetic_table(tmp_path):
    df = _synthetic_paths()
    rep = path_figures(df, tmp_path / "figs", formats=("png",))
    assert set(rep) == {"path_triaxial_A", "path_triaxial_D"}
    for r in rep.values():
        (png,) = r["files"]
        assert Path(png).is_file() and Path(png).stat().st_size > 10_000
    # the thick line is the mean over samples: G_hh/G_hv at the last stop is (0.75 + 0.85)/2
    assert any("1.000 at the first stop, 0.800 at the last" in n for n in rep["path_triaxial_A"]["notes"])
    rep = path_figures(df.drop(columns=["eps1"]), tmp_path / "none", formats=("png",))
    assert all("missing column(s) eps1" in r["skipped"] for r in rep.values())


def test_make_figures_draws_paths_when_the_folder_has_a_paths_table(tmp_path):
    res = tmp_path / "campaign"
    res.mkdir()
    pd.DataFrame({"series": ["A"], "variant": ["standard"], "sample": [1], "level": [1], "branch": ["up"],
                  "P_target": [1e5], "pressure": [1e5]}).to_parquet(res / "results.parquet")  # fmt: skip
    rep = make_figures(res, formats=("png",), only=["paths"])
    assert not [k for k in rep if k.startswith("path_")]  # no paths table: nothing new
    df = _synthetic_paths()
    df[df.series == "D"].to_csv(res / "paths.csv", index=False)  # read with read_table, as any side table
    rep = make_figures(res, formats=("png",), only=["paths"])
    assert [k for k in rep if k.startswith("path_")] == ["path_triaxial_D"] and rep["path_triaxial_D"]["files"]
    assert (res / "figures" / "path_triaxial_D.png").is_file()
    assert "path_triaxial_D" in (res / "figures" / "README.md").read_text()


def test_archive_drops_finished_path_states_and_keeps_the_table(reference, tmp_path):
    """An archive of a finished campaign holds no stop state of a finished path, and its paths table, rebuilt
    from the archive's records alone, equals the campaign's."""
    import shutil

    from beadpack.study.archive import archive_campaign
    from beadpack.study.tables import write_tables

    res, _, ref_paths = reference
    src = tmp_path / "src"
    shutil.copytree(res["output"], src)
    assert list((src / "paths").rglob("stop_*.h5"))
    dest = tmp_path / "archive"
    info = archive_campaign(src, dest)
    assert info["done"] == info["steps"] and info["states_kept"] == 0
    assert not list(dest.rglob("*.h5"))
    assert list((dest / "paths").rglob("stop_*.json")) and (dest / "paths.parquet").is_file()
    (dest / "paths.parquet").unlink()
    write_tables(dest)
    pd.testing.assert_frame_equal(pd.read_parquet(dest / "paths.parquet"), ref_paths)
