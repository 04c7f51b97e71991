"""Command-line interface: the demo, analyse, export/import round trip, and clean errors."""

import json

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
