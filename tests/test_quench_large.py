"""benchmarks/quench_large.py, the large real packing of the moduli benchmark (issue #17, item 5)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from beadpack.elastic.moduli import equilibrium_imbalance
from beadpack.io.hdf5 import load_packing

ROOT = Path(__file__).resolve().parents[1]


def _quench_large():
    spec = importlib.util.spec_from_file_location("quench_large", ROOT / "benchmarks" / "quench_large.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_quenched_packing_is_in_force_balance_by_the_engine_s_own_contacts(tmp_path):
    out = tmp_path / "q.h5"
    _quench_large().main(["--n", "300", "--phi", "0.68", "--seed", "3", "--ftol", "1e-5", "-o", str(out)])
    p = load_packing(out)
    assert p.n == 300
    assert p.phi == pytest.approx(0.68, rel=1e-12)
    assert p.law.mu == 0.3
    assert not np.any(p.tangential)
    # the balance is measured by the engine's contacts and net forces, not by the quench's kernel
    imb = equilibrium_imbalance(p)
    assert imb["force"] < 2e-5
    assert imb["pressure"] > 0.0
    assert imb["stress_anisotropy"] < 0.2


def test_a_solid_fraction_below_jamming_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit, match="--phi = 0.6 must lie in"):
        _quench_large().main(["--n", "100", "--phi", "0.6", "-o", str(tmp_path / "q.h5")])
    assert not (tmp_path / "q.h5").exists()


def test_the_l_bfgs_finish_reaches_the_same_force_balance(tmp_path, capsys):
    out = tmp_path / "q.h5"
    mod = _quench_large()
    mod.main(["--n", "300", "--phi", "0.70", "--seed", "2", "--ftol", "1e-5", "--polish-after", "100",
              "--report-every", "10", "-o", str(out)])  # fmt: skip
    imb = equilibrium_imbalance(load_packing(out))
    assert imb["force"] < 2e-5
    # the finish reports its progress as FIRE does (an n = 10⁵ finish is 20 000 silent iterations otherwise)
    assert "L-BFGS iteration 10: max |F| / <N> = " in capsys.readouterr().out


def test_the_energy_of_the_kernel_is_the_potential_of_its_forces():
    # F = −∇E by central differences: the energy L-BFGS minimises is the one whose forces FIRE follows
    mod = _quench_large()
    rng = np.random.default_rng(0)
    L = np.full(3, 4.0)
    x = rng.random((60, 3)) * L
    start, nbr = mod._full_list(x, L, 0.3)
    force = np.zeros_like(x)
    mod._grain_forces(x, L, start, nbr, 0.25, force)
    eps = 1e-6
    for i, c in [(0, 0), (7, 1), (31, 2)]:
        e = []
        for s in (eps, -eps):
            y = x.copy()
            y[i, c] += s
            e.append(0.5 * mod._grain_forces(y, L, start, nbr, 0.25, np.zeros_like(x))[2])
        assert -(e[0] - e[1]) / (2 * eps) == pytest.approx(force[i, c], rel=1e-6, abs=1e-9)
