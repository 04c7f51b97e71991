"""Command-line interface: the demo, analyse, export/import round trip, and clean errors (one line, exit 2)."""

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from beadpack.cli import app
from beadpack.io.hdf5 import load_packing

runner = CliRunner()


@pytest.fixture(scope="module")
def demo_state(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo.h5"
    r = runner.invoke(app, ["demo", "--n", "150", "--pressure", "1e5", "--seed", "3", "-o", str(out), "--no-campaign"])
    assert r.exit_code == 0, r.output
    return out


def test_demo_reaches_equilibrium(demo_state):
    p = load_packing(demo_state)
    s = np.diag(p.stress())
    assert np.all(np.abs(s - 1e5) / 1e5 < 1e-4)
    assert p.meta["stages"][-1]["converged"]


def test_analyse_json_keys(demo_state):
    r = runner.invoke(app, ["analyse", str(demo_state), "--json"])
    assert r.exit_code == 0, r.output
    rec = json.loads(r.stdout)
    for k in ("phi", "z", "z_star", "x0", "x2", "z_2star", "H", "H_per_dof", "Z_1_3", "Z_5_3", "Zt_5_3",
              "mobilized_fraction", "pressure", "kappa", "n", "series", "seed"):  # fmt: skip
        assert k in rec
    assert abs(rec["pressure"] - 1e5) / 1e5 < 1e-4
    assert rec["n"] == 150


def test_export_import_round_trip(demo_state, tmp_path):
    data = tmp_path / "s.data"
    r = runner.invoke(app, ["export", str(demo_state), "--format", "lammps-data", "-o", str(data)])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["import", str(data), "-o", str(tmp_path / "back.h5")])
    assert r.exit_code == 0, r.output
    a, b = load_packing(demo_state), load_packing(tmp_path / "back.h5")
    np.testing.assert_allclose(b.pos, a.pos, rtol=0, atol=1e-15 * a.L.max())
    np.testing.assert_array_equal(b.radius, a.radius)
    # importing again onto an existing file is refused, and the file is kept
    before = (tmp_path / "back.h5").read_bytes()
    r = runner.invoke(app, ["import", str(data), "-o", str(tmp_path / "back.h5")])
    assert r.exit_code != 0 and "exists" in r.output
    assert (tmp_path / "back.h5").read_bytes() == before


def test_errors_are_one_clear_line(tmp_path):
    bad = tmp_path / "foreign.h5"
    bad.write_bytes(b"not an hdf5 file at all")
    r = runner.invoke(app, ["analyse", str(bad)])
    assert r.exit_code == 2
    assert "error" in r.output and "foreign.h5" in r.output
    r = runner.invoke(app, ["demo", "--n", "1"])
    assert r.exit_code == 2 and "n = 1" in r.output
    r = runner.invoke(app, ["demo", "--n", "50", "--pressure", "-3"])
    assert r.exit_code == 2 and "pressure" in r.output


def test_triaxial_json_keys(demo_state):
    r = runner.invoke(app, ["triaxial", str(demo_state), "--json", "--max-strain", "1e-5"])
    assert r.exit_code == 0, r.output
    rec = json.loads(r.stdout)
    for k in ("E_init_slope", "E_matrix", "nu_init_slope", "nu_matrix", "eps1_elas", "q_elas_over_P", "epsv_elas",
              "peak_q_over_p_initial_network", "recoverable_fraction", "inertia_number_max"):  # fmt: skip
        assert k in rec
    # a D-like state (μ = 0.3 assembly) has mobilized contacts that slide at once: the
    # slope is at most E* (the physics of eq. 31 is tested in test_triaxial.py)
    assert 0.3 < rec["E_init_slope"] / rec["E_matrix"] < 1.05
    r = runner.invoke(app, ["triaxial", str(demo_state), "--max-strain", "-1"])
    assert r.exit_code == 2 and "max_strain" in r.output


# ---------------------------------------------------------------------------
# bad input: one line, exit code 2, no traceback, nothing written (no MD is run)
# ---------------------------------------------------------------------------

GOLDEN_A = Path(__file__).resolve().parent / "golden" / "state_A.h5"
SPEC = """name = "t"
output = "camp"
n = 32
samples = 1
seeds = 3
series = ["A"]

[pressure]
levels = [1e4]
prep = 1e4

[measure]
analyse = true
moduli = false
"""


@pytest.fixture(scope="module")
def lammps_data(tmp_path_factory):
    from beadpack.io.convert import export_packing

    out = tmp_path_factory.mktemp("lmp") / "base.data"
    export_packing(load_packing(GOLDEN_A), out, "lammps-data")
    return out


@pytest.fixture
def workdir(tmp_path, monkeypatch, lammps_data):
    """A folder with base.h5 (a valid state, n = 200), base.data, afile.txt, adir/, notcamp/, spec.toml."""
    shutil.copy2(GOLDEN_A, tmp_path / "base.h5")
    shutil.copy2(lammps_data, tmp_path / "base.data")
    (tmp_path / "afile.txt").write_text("a file\n")
    (tmp_path / "existing.data").write_text("precious, not a LAMMPS file\n")
    (tmp_path / "existing.h5").write_text("precious\n")
    (tmp_path / "notes.h5").write_text("these are notes, not HDF5\n")
    (tmp_path / "empty.h5").write_bytes(b"")
    (tmp_path / "adir").mkdir()
    (tmp_path / "notcamp").mkdir()
    (tmp_path / "notcamp" / "readme.txt").write_text("not a campaign\n")
    (tmp_path / "spec.toml").write_text(SPEC)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def snapshot(folder: Path) -> dict:
    # (.numba_cache: NUMBA_CACHE_DIR may be relative, and numba makes it where the first import runs)
    return {
        str(p.relative_to(folder)): (p.is_dir(), p.read_bytes() if p.is_file() else b"")
        for p in folder.rglob("*")
        if not str(p.relative_to(folder)).startswith(".numba_cache")
    }


PREP = ["prepare", "--series", "A", "--n", "32", "-o", "x.h5"]
BAD = {
    # ranges and units
    "prepare-p-inf": ([*PREP, "-p", "inf"], "pressure"),
    "prepare-p-nan": ([*PREP, "-p", "nan"], "pressure"),
    "prepare-p-neg": ([*PREP, "-p", "-5"], "pressure"),
    "prepare-p-parsecs": ([*PREP, "-p", "10 parsecs"], "unknown unit 'parsecs'"),
    "prepare-p-1e999": ([*PREP, "-p", "1e999"], "pressure"),
    "prepare-seed-neg": ([*PREP, "--seed", "-1"], "seed = -1"),
    "prepare-seed-big": ([*PREP, "--seed", str(2**32)], "seed = 4294967296"),
    "prepare-n-1e9": (["prepare", "--series", "A", "--n", "1000000000", "-o", "x.h5"], "GiB of memory"),
    "prepare-n-0": (["prepare", "--series", "A", "--n", "0", "-o", "x.h5"], "n = 0"),
    "prepare-n-1": (["prepare", "--series", "A", "--n", "1", "-o", "x.h5"], "n = 1"),
    "prepare-n-float": (["prepare", "--series", "A", "--n", "4.5", "-o", "x.h5"], "--n"),
    "prepare-series": (["prepare", "--series", "Q", "--n", "32", "-o", "x.h5"], "series = 'Q'"),
    "prepare-unknown-option": ([*PREP, "--bogus"], "--bogus"),
    "demo-seed-neg": (["demo", "--seed", "-1", "--no-campaign", "-o", "d.h5"], "seed"),
    "compress-inertia-inf": (["compress", "base.h5", "-p", "12kPa", "--inertia", "inf", "-o", "c.h5"], "inertia"),
    "compress-p-abc": (["compress", "base.h5", "-p", "abc", "-o", "c.h5"], "pressure = 'abc'"),
    "cycle-p-max-inf": (["cycle", "base.h5", "--p-max", "inf", "-o", "cyc"], "p_max"),
    "cycle-levels-typo": (["cycle", "base.h5", "--levels", "12000,1.5e4x", "-o", "cyc"], "levels[1]"),
    "cycle-levels-inf": (["cycle", "base.h5", "--levels", "12000,inf", "-o", "cyc"], "levels[1]"),
    "cycle-levels-empty-item": (["cycle", "base.h5", "--levels", "1e4,,2e4", "-o", "cyc"], "levels"),
    "cycle-levels-zero": (["cycle", "base.h5", "--levels", "0", "-o", "cyc"], "levels[0]"),
    "triaxial-strain-neg": (["triaxial", "base.h5", "--max-strain", "-1"], "max_strain"),
    "triaxial-strain-inf": (["triaxial", "base.h5", "--max-strain", "inf"], "max_strain"),
    "triaxial-unload-x": (["triaxial", "base.h5", "--max-strain", "1e-4", "--unload-at", "x"], "unload_at[0]"),
    "import-mu-neg": (["import", "base.data", "-o", "i.h5", "--mu", "-1"], "mu = -1"),
    "campaign-workers-neg": (["campaign", "spec.toml", "--workers", "-1"], "workers = -1"),
    "infer-vp-neg": (["infer", "--pressure", "1e5", "--vp", "-300", "--vs", "200"], "vp"),
    "infer-vp-nan": (["infer", "--pressure", "1e5", "--vp", "nan", "--vs", "200"], "vp"),
    "infer-p-unit": (["infer", "--pressure", "1e5 parsecs", "--vp", "300", "--vs", "200"], "pressure"),
    "infer-bulk-abc": (["infer", "--pressure", "100kPa", "--bulk", "abc", "--shear", "1MPa"], "bulk"),
    "export-format": (["export", "base.h5", "-f", "xyz", "-o", "x.xyz"], "format = 'xyz'"),
    # output paths, checked before any work
    "prepare-out-parent-file": ([*PREP[:-1], "afile.txt/x.h5"], "afile.txt is a file"),
    "prepare-out-proc": ([*PREP[:-1], "/proc/beadpack_test/x.h5"], "/proc"),
    "prepare-out-is-dir": ([*PREP[:-1], "adir"], "adir is a folder"),
    "prepare-out-exists": ([*PREP[:-1], "existing.h5"], "--force"),
    "prepare-out-missing-dir": ([*PREP[:-1], "nodir/x.h5"], "nodir does not exist"),
    "compress-out-missing-dir": (["compress", "base.h5", "-p", "12000", "-o", "nodir/x.h5"], "nodir"),
    "import-out-missing-dir": (["import", "base.data", "-o", "nodir/x.h5"], "nodir"),
    "cycle-out-missing-parent": (["cycle", "base.h5", "--levels", "12000", "-o", "nodir/cyc"], "nodir"),
    "compress-out-parent-file": (["compress", "base.h5", "-p", "12000", "-o", "afile.txt/x.h5"], "afile.txt"),
    "compress-out-is-input": (["compress", "base.h5", "-p", "12000", "-o", "base.h5", "--force"], "input file"),
    "cycle-out-proc": (["cycle", "base.h5", "--levels", "12000", "-o", "/proc/beadpack_test/out"], "/proc"),
    "cycle-out-parent-file": (["cycle", "base.h5", "--levels", "12000", "-o", "afile.txt/out"], "afile.txt"),
    "cycle-out-is-file": (["cycle", "base.h5", "--levels", "12000", "-o", "afile.txt"], "afile.txt is a file"),
    "cycle-out-foreign": (["cycle", "base.h5", "--levels", "12000", "-o", "notcamp"], "holds no cycle"),
    "triaxial-out-proc": (["triaxial", "base.h5", "--max-strain", "1e-4", "-o", "/proc/beadpack_test/o"], "/proc"),
    "triaxial-out-is-file": (["triaxial", "base.h5", "--max-strain", "1e-4", "-o", "afile.txt"], "afile.txt"),
    "export-out-parent-file": (["export", "base.h5", "-o", "afile.txt/x.data"], "afile.txt"),
    "export-out-is-dir": (["export", "base.h5", "-o", "adir"], "adir is a folder"),
    "export-onto-source": (["export", "base.h5", "-f", "hdf5", "-o", "base.h5"], "input file"),
    "export-onto-source-force": (["export", "base.h5", "-f", "hdf5", "-o", "base.h5", "--force"], "input file"),
    "export-existing": (["export", "base.h5", "-o", "existing.data"], "existing.data exists"),
    "import-existing": (["import", "base.data", "-o", "existing.h5"], "existing.h5 exists"),
    "import-out-parent-file": (["import", "base.data", "-o", "afile.txt/x.h5"], "afile.txt"),
    "import-onto-source": (["import", "base.data", "-o", "base.data", "--force"], "input file"),
    "campaign-out-proc": (["campaign", "spec.toml", "--workers", "0", "-o", "/proc/beadpack_test/o"], "/proc"),
    "campaign-out-is-file": (["campaign", "spec.toml", "--workers", "0", "-o", "afile.txt"], "afile.txt"),
    "figures-not-campaign": (["figures", "notcamp"], "notcamp"),
    "figures-empty-folder": (["figures", "adir"], "adir"),
    # input files
    "analyse-missing": (["analyse", "nothere.h5"], "nothere.h5"),
    "moduli-not-hdf5": (["moduli", "notes.h5"], "notes.h5"),
    "moduli-empty": (["moduli", "empty.h5"], "empty.h5"),
    "analyse-folder": (["analyse", "adir"], "adir"),
    "info-missing": (["info", "nothere.h5"], "nothere.h5"),
    "compress-missing": (["compress", "nothere.h5", "-p", "12000", "-o", "c.h5"], "nothere.h5"),
    "cycle-missing": (["cycle", "nothere.h5", "--levels", "12000", "-o", "cyc"], "nothere.h5"),
    "export-missing": (["export", "nothere.h5", "-o", "n.data"], "nothere.h5"),
    "import-missing": (["import", "nothere.data"], "nothere.data"),
    "campaign-missing": (["campaign", "nothere.toml"], "nothere.toml"),
    "infer-calibration-missing": (
        ["infer", "-p", "1e5", "--vp", "300", "--vs", "200", "--calibration", "no.json"],
        "no.json",
    ),  # fmt: skip
}


@pytest.mark.parametrize("args,fragment", list(BAD.values()), ids=list(BAD))
def test_bad_input_is_one_line_and_writes_nothing(workdir, args, fragment):
    before = snapshot(workdir)
    r = runner.invoke(app, args)
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == 2, r.output
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error: ") and fragment in lines[0], lines[0]
    assert "Traceback" not in r.output and "PosixPath" not in r.output
    assert r.stdout.strip() == ""  # errors go to stderr
    assert snapshot(workdir) == before
    assert not Path("/proc/beadpack_test").exists()


def test_version():
    from beadpack.core.version import __version__

    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and r.stdout.strip() == f"beadpack {__version__}"


def test_debug_shows_the_error_itself(workdir):
    from beadpack.core.errors import StateFileError

    r = runner.invoke(app, ["analyse", "nothere.h5"])
    assert r.exit_code == 2 and r.exception is None or isinstance(r.exception, SystemExit)
    r = runner.invoke(app, ["--debug", "analyse", "nothere.h5"])
    assert r.exit_code != 0 and isinstance(r.exception, StateFileError)


def test_debug_prints_a_traceback_in_a_real_process(tmp_path):
    env = {**os.environ, "NO_COLOR": "1", "COLUMNS": "200"}
    cmd = [sys.executable, "-m", "beadpack.cli"]
    r = subprocess.run([*cmd, "analyse", str(tmp_path / "nothere.h5")], capture_output=True, text=True, env=env,
                       timeout=300)  # fmt: skip
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert [ln for ln in r.stderr.splitlines() if ln.strip()] == [
        f"error: state file {tmp_path / 'nothere.h5'} does not exist"
    ]
    r = subprocess.run([*cmd, "--debug", "analyse", str(tmp_path / "nothere.h5")], capture_output=True, text=True,
                       env=env, timeout=300)  # fmt: skip
    assert r.returncode != 0 and "Traceback" in r.stderr and "StateFileError" in r.stderr


def test_force_overwrites_and_paths_are_text(workdir):
    before = (workdir / "existing.data").read_text()
    r = runner.invoke(app, ["export", "base.h5", "-o", "existing.data"])
    assert r.exit_code == 2 and (workdir / "existing.data").read_text() == before
    r = runner.invoke(app, ["export", "base.h5", "-o", "existing.data", "--force"])
    assert r.exit_code == 0, r.output
    assert (workdir / "existing.data").read_text() != before
    assert r.output.strip() == "wrote existing.data"
    r = runner.invoke(app, ["export", "base.h5", "-f", "vtk", "-o", "v"])
    assert r.exit_code == 0, r.output
    assert r.output.strip() == "wrote v_grains.vtk, v_contacts.vtk"
    r = runner.invoke(app, ["export", "base.h5", "-f", "vtk", "-o", "v"])  # either file existing refuses
    assert r.exit_code == 2 and "v_grains.vtk exists" in r.output
    r = runner.invoke(app, ["import", "existing.data", "-o", "back.h5"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["import", "existing.data", "-o", "back.h5", "--force"])
    assert r.exit_code == 0, r.output
    np.testing.assert_array_equal(load_packing(workdir / "back.h5").radius, load_packing(GOLDEN_A).radius)


def test_quiet_silences_info(workdir):
    r = runner.invoke(app, ["export", "base.h5", "-o", "q.data", "--quiet"])
    assert r.exit_code == 0 and r.output.strip() == ""
    r = runner.invoke(app, ["-q", "export", "base.h5", "-o", "q2.data"])
    assert r.exit_code == 0 and r.output.strip() == ""


def test_units_on_pressure_options():
    base = ["infer", "--vp", "300", "--vs", "200"]
    a = runner.invoke(app, [*base, "--pressure", "1e5"])
    b = runner.invoke(app, [*base, "--pressure", "100kPa"])
    c = runner.invoke(app, [*base, "-p", "0.1 MPa"])
    assert a.exit_code == b.exit_code == c.exit_code == 0, a.output + b.output + c.output
    ra, rb, rc = (json.loads(x.stdout) for x in (a, b, c))
    assert ra["z_star"] == rb["z_star"] == rc["z_star"]
    d = runner.invoke(app, ["infer", "-p", "100kPa", "--bulk", "150MPa", "--shear", "90 MPa"])
    e = runner.invoke(app, ["infer", "-p", "1e5", "--bulk", "1.5e8", "--shear", "9e7"])
    assert d.exit_code == e.exit_code == 0, d.output + e.output
    assert json.loads(d.stdout)["z_star"] == json.loads(e.stdout)["z_star"]


def test_warnings_and_os_errors_are_one_line(capsys):
    import warnings

    import typer

    from beadpack import cli

    with cli._session():
        warnings.warn_explicit("overflow encountered in multiply", RuntimeWarning, "kernel.py", 12)
        logging.getLogger("beadpack.test").info("a progress line")
    err = capsys.readouterr().err
    assert err.splitlines() == ["warning: RuntimeWarning: overflow encountered in multiply", "a progress line"]
    for exc, want in (
        (PermissionError(13, "Permission denied", "/x/y.h5"), "error: Permission denied: /x/y.h5"),
        (OSError(28, "No space left on device"), "error: No space left on device"),
        (IsADirectoryError(21, "Is a directory", "adir"), "error: Is a directory: adir"),
    ):
        with pytest.raises(typer.Exit) as info, cli._session():
            raise exc
        assert info.value.exit_code == 2
        assert capsys.readouterr().err.splitlines() == [want]
    with pytest.raises(typer.Exit) as info, cli._session():
        raise ValueError(f"bad {Path('a/b.h5')!r}\nsecond line")
    assert info.value.exit_code == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("error: internal error: ValueError: bad a/b.h5; second line") and "--debug" in line


# ---------------------------------------------------------------------------
# cycle: checks before cycle.json, resume count, start over, stale temporaries
# (compress_to is replaced by a stub: these are tests of the bookkeeping, not of the physics)
# ---------------------------------------------------------------------------


@pytest.fixture
def fake_compress(monkeypatch):
    import types

    import beadpack.protocols.cycle as cyc

    calls = []

    def compress_to(p, pressure, **kw):
        calls.append(pressure)
        p.meta["fake_pressure"] = pressure
        return types.SimpleNamespace(steps=10, seconds=0.01, converged=True, inertia_max=1e-5)

    monkeypatch.setattr(cyc, "compress_to", compress_to)
    return calls


def test_cycle_bad_levels_write_nothing_then_rerun_works(workdir, fake_compress):
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "12000,1.5e4x", "-o", "cyc"])
    assert r.exit_code == 2 and "levels[1]" in r.output and not (workdir / "cyc").exists()
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "12000,15kPa", "-o", "cyc"])
    assert r.exit_code == 0, r.output
    assert fake_compress == [12000.0, 15000.0]
    assert "level 1: 15000 Pa" in r.output and "2 levels in" in r.output
    spec = json.loads((workdir / "cyc" / "cycle.json").read_text())
    assert spec["levels"] == [12000.0, 15000.0]


def test_cycle_resume_counts_finished_levels(workdir, fake_compress):
    from beadpack.protocols.cycle import run_cycle

    run_cycle("base.h5", [12000.0], "cyc", analyse_each=False)  # level 0 finished...
    spec = json.loads((workdir / "cyc" / "cycle.json").read_text())
    spec["levels"] = [12000.0, 15000.0]  # ... of a cycle of two levels (as if killed after level 0)
    (workdir / "cyc" / "cycle.json").write_text(json.dumps(spec))
    dead_pid = 2**22 + 1  # above Linux's largest pid_max: no such process
    (workdir / "cyc" / f"results.csv.tmp-{dead_pid}-0123abcd").write_text("half written")
    fake_compress.clear()
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "12000,15000", "-o", "cyc"])
    assert r.exit_code == 0, r.output
    assert "resuming after level 0 (12000 Pa): 1 of 2 levels done" in r.output
    assert "removed the stale temporary file" in r.output
    assert fake_compress == [15000.0]
    assert not list((workdir / "cyc").glob("*.tmp-*"))
    # a rerun of the finished cycle computes nothing
    fake_compress.clear()
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "12000,15000", "-o", "cyc"])
    assert r.exit_code == 0 and fake_compress == []
    # other levels in a folder with finished levels: refused, unless --force (start over)
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "2e4", "-o", "cyc"])
    assert r.exit_code == 2 and "another run" in r.output and "--force" in r.output
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "2e4", "-o", "cyc", "--force"])
    assert r.exit_code == 0, r.output
    assert fake_compress == [20000.0]
    assert sorted(p.name for p in (workdir / "cyc").glob("level_*")) == ["level_00_20000Pa.h5"]


def test_cycle_without_finished_level_starts_over(workdir, fake_compress):
    (workdir / "cyc").mkdir()
    (workdir / "cyc" / "cycle.json").write_text(json.dumps({"source": "elsewhere.h5", "levels": [1.0]}))
    r = runner.invoke(app, ["cycle", "base.h5", "--levels", "12000", "-o", "cyc"])
    assert r.exit_code == 0, r.output
    assert json.loads((workdir / "cyc" / "cycle.json").read_text())["levels"] == [12000.0]


def test_figures_refuse_a_foreign_table_and_redraw_only_with_force(tmp_path):
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "results.csv").write_text("a,b\n1,2\n")
    r = runner.invoke(app, ["figures", str(camp)])
    assert r.exit_code == 2 and "not a campaign table" in r.output and not (camp / "figures").exists()
    rows = ["series,variant,branch,level,sample,pressure,phi,z,z_star,x0"]
    for k, P in enumerate((1e4, 1e5, 1e6)):
        for s in (1, 2):
            rows.append(f"A,standard,up,{k},{s},{P},{0.63 + 0.001 * k},{6.0 + 0.1 * k},{5.8 + 0.1 * k},0.02")
    (camp / "results.csv").write_text("\n".join(rows) + "\n")
    r = runner.invoke(app, ["figures", str(camp)])
    assert r.exit_code == 0, r.output
    json.loads(r.stdout)  # the report, as JSON on stdout
    assert (camp / "figures" / "index.json").exists()
    r = runner.invoke(app, ["figures", str(camp)])
    assert r.exit_code == 2 and "holds figures already" in r.output and "--force" in r.output
    r = runner.invoke(app, ["figures", str(camp), "--force", "-q"])
    assert r.exit_code == 0, r.output
