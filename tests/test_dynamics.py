"""Dynamics: energy conservation, exact restart, determinism, blow-up diagnostics."""

from pathlib import Path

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
    sim = Simulation(p, CellControl.fixed(), dt=1e-2, refresh_every=10)  # absurd step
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


@pytest.mark.parametrize(
    "field,index,value",
    [("pos", (3, 1), np.nan), ("vel", (7, 2), np.inf), ("L", (1,), np.inf), ("L", (0,), np.nan), ("dt", (), np.nan)],
)
def test_non_finite_state_is_refused_before_running(field, index, value):
    p = granular_gas(50, 0.3, seed=1)
    sim = Simulation(p.copy(), CellControl.fixed())
    if field == "dt":
        p.dt = value
    else:
        getattr(p, field)[index] = value
    where = f"\\[{', '.join(map(str, index))}\\]" if index else ""
    with pytest.raises(ParameterError, match=f"packing.{field}{where}"):
        Simulation(p, CellControl.fixed())
    # and a state spoiled between two runs is refused by run(), before any kernel sees it
    sim.p.vel[4, 0] = np.nan
    with pytest.raises(ParameterError, match=r"packing.vel\[4, 0\]"):
        sim.run(10)


def test_integrator_state_is_one_named_field_and_restarts_exactly(tmp_path):
    from beadpack.engine.dynamics import IntegratorState

    ctl = CellControl.isotropic(1e4, inertia=1e-2)
    p = granular_gas(200, 0.5, seed=8, law=ContactLaw(mu=0.3))
    sim = Simulation(p, ctl, cundall=0.2)
    sim.run(450)
    assert IntegratorState.from_dict(p.integrator) == sim.integrator
    assert sim.integrator.control == ctl.to_dict()
    assert "_cell_control" not in p.meta and p.cell_gain is None
    # a state saved before IntegratorState existed: the legacy fields are read once, then dropped
    legacy = p.copy()
    g = sim.integrator
    legacy.integrator = None
    legacy.cell_gain = np.array([*g.cell_mass, *g.cell_omega, g.rate_cap])
    legacy.meta["_cell_control"] = repr(sorted(ctl.to_dict().items()))
    again = p.copy()
    s1, s2 = Simulation(legacy, ctl, cundall=0.2), Simulation(again, ctl, cundall=0.2)
    assert s1.integrator == s2.integrator == g
    assert legacy.cell_gain is None and "_cell_control" not in legacy.meta
    s1.run(300)
    s2.run(300)
    np.testing.assert_array_equal(legacy.pos, again.pos)
    # another control computes its own parameters
    s3 = Simulation(p.copy(), CellControl.isotropic(2e4, inertia=1e-2), cundall=0.2)
    assert s3.integrator.control != g.control


def test_callbacks_receive_the_simulation():
    p = granular_gas(100, 0.5, seed=4, law=ContactLaw(mu=0.3))
    sim = Simulation(p, CellControl.isotropic(1e4, inertia=1e-2), cundall=0.5, refresh_every=50)
    seen = []
    sim.run(230, callback=lambda s: seen.append(s.p.step))
    assert seen == [50, 100, 150, 200]
    reports = []
    sim.relax(600, equilibrium_every=200, callback=lambda s: reports.append(s.last_equilibrium))
    assert len(reports) == 3 and all(r is not None for r in reports)
    assert reports[-1] is sim.last_equilibrium


def test_md_is_scale_invariant():
    """Hertz contacts, the time step and the cell control scale with the grain size: a packing of 2 mm grains
    follows the 1 mm trajectory (in units of the diameter), under the same pressure, to round-off.

    (Measured: equal to the last bit for 1000 steps, 1e-15 a after 1500, 2e-13 a after 3000: round-off then
    grows as in any chaotic dynamics, which is why two preparations with different diameters end in
    different, statistically equivalent states; tests/test_lattice.py checks the moduli exactly.)"""
    small = granular_gas(200, 0.52, seed=6, law=ContactLaw(mu=0.3))
    big = small.copy()
    for name in ("pos", "radius", "L"):
        setattr(big, name, 2.0 * getattr(small, name))  # exact: a power of 2
    runs = []
    for p in (small, big):
        sim = Simulation(p, CellControl.isotropic(5e4, inertia=1e-2), cundall=0.3)
        sim.run(1500)
        runs.append((p, sim))
    (p1, s1), (p2, s2) = runs
    assert s2.p.dt == pytest.approx(2.0 * s1.p.dt, rel=1e-14)
    assert len(p1.contacts()) > p1.n  # a loaded network, not a gas
    np.testing.assert_allclose(p2.pos / p2.diameter, p1.pos / p1.diameter, rtol=0, atol=1e-12)
    np.testing.assert_allclose(p2.stress(), p1.stress(), rtol=0, atol=1e-10 * np.abs(p1.stress()).max())
    assert p2.phi == pytest.approx(p1.phi, rel=1e-13)


def test_neighbour_grid_of_a_huge_box():
    """A 1e6 m box of 1 mm grains: the cell grid is capped, the list is the brute-force one."""
    from beadpack.engine.neighbours import MAX_CELLS_PER_GRAIN, build_pairs, cell_grid

    rng = np.random.default_rng(3)
    L = np.full(3, 1e6)
    centres = rng.uniform(0, 1e6, (10, 3))
    pos = np.mod(np.repeat(centres, 5, axis=0) + rng.normal(0, 1e-3, (50, 3)), L)
    radius = np.full(50, 0.5e-3)
    skin = 1e-4
    grid = cell_grid(L, 2 * 0.5e-3 + skin, 50)
    assert np.prod(grid) <= MAX_CELLS_PER_GRAIN * 50
    i, j = build_pairs(pos, radius, L, skin)
    d = pos[None, :, :] - pos[:, None, :]
    d -= L * np.rint(d / L)
    close = np.triu(np.linalg.norm(d, axis=2) < 1e-3 + skin, 1)
    bi, bj = np.nonzero(close)
    assert bi.size > 0
    np.testing.assert_array_equal(i, bi)
    np.testing.assert_array_equal(j, bj)
    # a normal state keeps its grid: about one cell per grain
    p = granular_gas(500, 0.5, seed=1)
    width = 2 * p.radius.max() + 0.1 * p.diameter
    np.testing.assert_array_equal(cell_grid(p.L, width, p.n), np.floor(p.L / width).astype(np.int64))


def test_a_small_packing_runs_on_one_thread_whatever_numba_s_count():
    """Below SERIAL_BELOW grains the step is serial: the same trajectory as on one thread, bit for bit, and
    numba's thread count is left as it was (each parallel region of the passive wait policy costs a wake-up)."""
    import numba as nb

    from beadpack.engine.dynamics import SERIAL_BELOW

    golden = Path(__file__).resolve().parent / "golden" / "state_A.h5"
    outer = nb.get_num_threads()
    runs = []
    for threads in (1, nb.config.NUMBA_NUM_THREADS):
        p = load_packing(golden)
        assert p.n < SERIAL_BELOW
        nb.set_num_threads(threads)
        try:
            sim = Simulation(p, CellControl.fixed(), cundall=0.0, refresh_every=100)
            assert sim.threads == 1 and sim.nchunk == 1
            sim.run(300)
            assert nb.get_num_threads() == threads
        finally:
            nb.set_num_threads(outer)
        runs.append(p)
    assert np.array_equal(runs[0].pos, runs[1].pos) and np.array_equal(runs[0].tangential, runs[1].tangential)


def test_an_equilibrium_check_from_the_refresh_contacts_is_the_check_from_scratch():
    from beadpack.engine.equilibrium import equilibrium_report

    p = load_packing(Path(__file__).resolve().parent / "golden" / "state_A.h5")
    p.vel[:] += 1e-4  # a state out of equilibrium, so that every criterion has a value to compare
    ctl = CellControl.isotropic(p.pressure())
    c = p.contacts(include_zero_force=True)
    assert equilibrium_report(p, ctl, contacts=c) == equilibrium_report(p, ctl)
    # relax measures at a refresh step with the refresh's contacts: its last report is the fresh one
    sim = Simulation(p, ctl)
    r = sim.relax(300, equilibrium_every=100)
    assert p.step % sim.refresh_every == 0 and sim._refreshed[0] == p.step
    assert r.equilibrium == equilibrium_report(p, ctl, sim.criteria)


def test_the_frictionless_time_loop_gives_the_full_law_s_forces_and_no_history():
    """Under μ = 0 the time loop runs a law of its own without torques or spin terms
    (``pair_kernel._frictionless_law``); it must give the full law's forces, with spins and a stale history present."""
    from beadpack.engine.geometry import pair_sums

    p = load_packing(Path(__file__).parent / "golden" / "state_A.h5")
    p.law = ContactLaw(mu=0.0, zeta=p.law.zeta)
    rng = np.random.default_rng(5)
    sim = Simulation(p, CellControl.fixed())
    p.omega[:] = rng.normal(size=p.omega.shape) * 1e3  # the spins drop out of the normal relative velocity
    p.tangential[:] = rng.normal(size=p.tangential.shape)  # a history that μ = 0 must not use
    table = sim.pair_table()
    want = pair_sums(p.pair_i, p.pair_j, table[:, :3], p.n)
    assert np.count_nonzero(table[:, 9]) > 2 * p.n  # a jammed packing: z > 4
    sim.run(1)
    scale = np.abs(want).max()
    np.testing.assert_allclose(p.force, want, rtol=0, atol=1e-12 * scale)
    assert not p.torque.any() and not p.tangential.any()


def test_a_list_left_by_another_chunk_count_is_put_in_this_run_s_order(monkeypatch):
    """A stored list in a one-block traversal order (every contact first) is reordered for two chunks, so that
    each chunk gets its share of the contacts: the same pairs with the same history, each pair's force the same
    bit for bit; a list that fits the chunks, as a saved run leaves it, is left as it is (exact restarts)."""
    import numba as nb

    import beadpack.engine.dynamics as dyn
    from beadpack.engine.neighbours import fits_blocks
    from beadpack.engine.pair_kernel import chunk_bounds

    if nb.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two numba threads")
    p = load_packing(Path(__file__).resolve().parent / "golden" / "state_A.h5")
    assert not fits_blocks(p.pair_i, p.pair_j, p.n, 2)
    before = Simulation(p.copy(), CellControl.fixed(), cundall=0.0)
    table_before = before.pair_table()
    keys_before = p.pair_i.astype(np.int64) * p.n + p.pair_j
    monkeypatch.setattr(dyn, "SERIAL_BELOW", 0)
    outer = nb.get_num_threads()
    nb.set_num_threads(2)
    try:
        sim = Simulation(p, CellControl.fixed(), cundall=0.0)
        assert sim.nchunk == 2
        assert fits_blocks(p.pair_i, p.pair_j, p.n, 2)
        keys = p.pair_i.astype(np.int64) * p.n + p.pair_j
        o = np.argsort(keys_before)[np.searchsorted(np.sort(keys_before), keys)]
        assert np.array_equal(keys_before[o], keys)
        assert np.array_equal(sim.pair_table(), table_before[o])
        b = chunk_bounds(keys.size, 2)
        share = [int((p.h_prev[lo:hi] > 0).sum()) for lo, hi in zip(b[:-1], b[1:], strict=True)]
        assert abs(share[0] - share[1]) < 0.2 * sum(share), share
        order = p.pair_i.copy()
        Simulation(p, CellControl.fixed(), cundall=0.0)
        assert np.array_equal(p.pair_i, order)
    finally:
        nb.set_num_threads(outer)
