"""Dynamics: energy conservation, exact restart, determinism, blow-up diagnostics."""

import numpy as np
import pytest

from beadpack.core.errors import NumericalBlowUp, ParameterError
from beadpack.engine.cell import CellControl
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.dynamics import Simulation
from beadpack.io.hdf5 import load_packing, save_packing
from beadpack.protocols.gas import granular_gas


def dense_gas(mu, n=500, seed=3):
    return granular_gas(n, 0.5, seed=seed, law=ContactLaw(mu=mu, zeta=0.0), velocity=0.05)


def energy_series(p, blocks=100, per=100):
    sim = Simulation(p, CellControl.fixed())
    e0 = sim.energies()["total"]
    es = []
    for _ in range(blocks):
        sim.run(per)
        es.append(sim.energies()["total"])
    return e0, np.array(es), sim


@pytest.fixture(scope="module")
def frictionless_energy():
    return energy_series(dense_gas(0.0))


def test_frictionless_undamped_energy_is_conserved(frictionless_energy):
    e0, es, sim = frictionless_energy
    assert sim.p.step == 10_000
    assert sim.rebuilds > 0  # the list was rebuilt during the run: history and list survive it
    drift = abs(es[-1] - e0) / e0
    assert drift < 1e-4
    assert np.abs(es - e0).max() / e0 < 1e-4


def test_friction_never_creates_energy(frictionless_energy):
    e0_ref, es_ref, _ = frictionless_energy
    fluct = np.abs(es_ref - e0_ref).max() / e0_ref  # the integrator's own fluctuation level
    e0, es, sim = energy_series(dense_gas(0.3))
    assert np.all(es <= e0 * (1 + fluct))
    # sliding dissipates: the energy must actually decrease (the test can fail)
    assert es[-1] < e0 * (1 - 10 * fluct)


def test_infinite_friction_elastic_tangential_energy():
    e0, es, _ = energy_series(dense_gas(np.inf), blocks=30)
    # no sliding and no damping: only rescaling on unloading removes energy
    assert np.all(es <= e0 * (1 + 1e-4))


def run_copy(p, steps):
    q = p.copy()
    Simulation(q, CellControl.isotropic(1e4, inertia=1e-2), cundall=0.2).run(steps)
    return q


def test_exact_restart_from_file(tmp_path):
    p = granular_gas(300, 0.5, seed=11, law=ContactLaw(mu=0.3))
    sim = Simulation(p, CellControl.isotropic(1e4, inertia=1e-2), cundall=0.2)
    sim.run(700)
    save_packing(p, tmp_path / "k.h5")
    sim.run(900)
    q = load_packing(tmp_path / "k.h5")
    Simulation(q, CellControl.isotropic(1e4, inertia=1e-2), cundall=0.2).run(900)
    assert q.step == p.step
    for name in ("pos", "vel", "omega", "L", "L_dot", "tangential", "h_prev", "force", "torque"):
        np.testing.assert_array_equal(getattr(q, name), getattr(p, name), err_msg=name)
    assert q.time == p.time and q.dt == p.dt
    assert np.abs(p.tangential).max() > 0  # the history actually mattered


def test_same_seed_same_result():
    a = granular_gas(200, 0.5, seed=5, law=ContactLaw(mu=0.3))
    b = granular_gas(200, 0.5, seed=5, law=ContactLaw(mu=0.3))
    np.testing.assert_array_equal(a.pos, b.pos)
    qa, qb = run_copy(a, 500), run_copy(b, 500)
    np.testing.assert_array_equal(qa.pos, qb.pos)
    c = granular_gas(200, 0.5, seed=6, law=ContactLaw(mu=0.3))
    assert not np.array_equal(c.pos, a.pos)


def test_blow_up_is_diagnosed():
    p = granular_gas(100, 0.5, seed=2, law=ContactLaw(mu=0.3))
    sim = Simulation(p, CellControl.fixed(), dt=1e-2, check_every=10)  # absurd step
    with pytest.raises(NumericalBlowUp, match="dt"):
        sim.run(200)


def test_bad_simulation_parameters():
    p = granular_gas(20, 0.3, seed=1)
    with pytest.raises(ParameterError, match="dt"):
        Simulation(p, dt=-1.0)
    with pytest.raises(ParameterError, match="pressure"):
        CellControl.isotropic(0.0)
    with pytest.raises(ParameterError, match="pressure"):
        CellControl.isotropic(-5.0)
    with pytest.raises(ParameterError, match="n"):
        granular_gas(1)
    with pytest.raises(ParameterError, match="inertia"):
        CellControl.isotropic(1e4, inertia=0.0)
