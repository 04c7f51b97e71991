"""Protocols: gas generation, series differences, quasistatic levels, resumable cycles, bad input."""

import math

import numpy as np
import pytest

from beadpack.core.errors import ParameterError, StateFileError
from beadpack.core.material import Material
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.state import Packing
from beadpack.io.hdf5 import save_packing
from beadpack.protocols.compression import half_decade_levels
from beadpack.protocols.cycle import run_cycle
from beadpack.protocols.gas import compress_gas, granular_gas, jam
from beadpack.protocols.series import PrepareOptions, prepare
from beadpack.protocols.sliding import release_sliding, unload_sliding
from beadpack.protocols.vibration import CRecipe, vibrate
from beadpack.structure.microstructure import analyse

P = 2e5  # high pressure: small test packings equilibrate quickly


def test_gas_has_no_overlap_and_right_density():
    p = granular_gas(2000, 0.45, seed=4)
    assert abs(p.phi - 0.45) < 1e-12
    i, j = build_pairs(p.pos, p.radius, p.L, 0.0)
    assert i.size == 0  # no pair closer than a diameter
    assert abs(p.vel.mean(axis=0)).max() < 1e-15
    q = granular_gas(2000, 0.45, seed=4)
    np.testing.assert_array_equal(p.pos, q.pos)


def test_half_decade_levels():
    lv = half_decade_levels(1e3, 1e8, down_to=1e3)
    assert len(lv) == 21
    assert lv[0] == 1e3 and lv[10] == 1e8 and lv[-1] == 1e3
    assert math.isclose(lv[1], 3162.278, rel_tol=1e-6)
    assert half_decade_levels(1e4, 1e8)[:3] == [1e4, 31622.78, 1e5]


@pytest.mark.parametrize("measured", [10000.4, 9999.6, 10000.0])
def test_a_cycle_from_a_states_measured_pressure_returns_to_its_nominal_level(measured):
    # `beadpack cycle` passes the state's measured pressure; 10 000.4 Pa once dropped the 10 kPa level
    lv = half_decade_levels(measured, 1e8, down_to=measured)
    assert lv[0] == lv[-1] == 1e4
    assert len(lv) == 17
    # a start clearly between two levels still stops above it
    assert half_decade_levels(12000.0, 1e8, down_to=12000.0)[-1] == 31622.78


@pytest.fixture(scope="module")
def a_and_d():
    a = prepare("A", 300, P, seed=2)
    d = prepare("D", 300, P, seed=2)
    return a, d


def test_lubricated_assembly_is_denser_and_better_coordinated(a_and_d):
    a, d = a_and_d
    ra, rd = analyse(a), analyse(d)
    for p in (a, d):
        s = np.diag(p.stress())
        assert np.all(np.abs(s - P) / P < 1e-4)
        assert p.meta["stages"][-1]["converged"]
    assert ra["phi"] > rd["phi"] + 0.01
    assert ra["z_star"] > rd["z_star"] + 0.8
    assert ra["z_star"] > 5.5  # near-isostatic frictionless network, z* → 6 as P → 0
    assert a.law.mu == 0.3 and d.law.mu == 0.3
    assert a.meta["series"] == "A"
    # well-equilibrated states have no contact exactly at the Coulomb limit (§II C)
    assert rd["n_sliding"] == 0 and ra["n_sliding"] == 0


def test_gas_compacts_before_local_damping(a_and_d):
    """D: the gas stage runs undamped to the loose criteria; only then does local damping settle it."""
    _, d = a_and_d
    st = d.meta["stages"]
    assert [s["name"] for s in st[:2]] == ["compress gas mu=0.3", "equilibrate mu=0.3"]
    assert st[0]["converged"] and st[0]["equilibrium"]["criteria"]["force_tol"] == pytest.approx(1e-2)
    assert st[1]["equilibrium"]["criteria"]["force_tol"] == pytest.approx(1e-4)
    assert d.meta["prepare"]["gas_cundall"] == 0.0
    # D's gas stage: agitated, weakly damped, slow; the equilibrium state has the model's own damping
    from beadpack.engine.contact_law import ContactLaw

    assert d.meta["prepare"]["gas_zeta"] == 0.05 and d.meta["prepare"]["gas_inertia"] == 1e-3
    assert d.law.zeta == ContactLaw().zeta != 0.05


def test_vibration_keeps_density_and_loses_contacts(a_and_d):
    """C from A (§III): nearly as dense, far less coordinated; compacted undamped, then settled."""
    a, _ = a_and_d
    c = a.copy()
    n_before = len(c.meta["stages"])
    rep = vibrate(c, P, CRecipe(), seed=3)
    stages = c.meta["stages"][n_before:]
    release_sliding(c, P, seed=3)
    ra, rc = analyse(a), analyse(c)
    assert [s["name"] for s in stages] == ["vibrate: agitation", "vibrate: recompress", "vibrate: settle"]
    assert stages[1]["equilibrium"]["criteria"]["force_tol"] == pytest.approx(1e-2) and stages[2]["converged"]
    # one report for the three stages: costs added, outcome of the last
    assert rep.name == "vibrate" and rep.converged
    assert rep.steps == sum(s["steps"] for s in stages)
    assert abs(rc["phi"] - ra["phi"]) < 0.01
    assert rc["z"] < ra["z"] - 1.0
    assert rc["n_sliding"] == 0
    assert c.law.zeta == a.law.zeta  # the weak damping of the agitated stages is not left behind
    s = np.diag(c.stress())
    assert np.all(np.abs(s - P) / P < 1e-4)


def test_unload_sliding_leaves_no_contact_at_the_limit(a_and_d):
    """The last resort of release_sliding: contacts at (or just past) μN are unloaded, equilibrium kept."""
    from beadpack.engine.cell import CellControl
    from beadpack.engine.equilibrium import equilibrium_report
    from beadpack.engine.hertz import hertz_force
    from beadpack.engine.network import sliding_count

    _, d = a_and_d
    p = d.copy()
    i, j = p.pair_i.astype(np.int64), p.pair_j.astype(np.int64)
    h = p.radius[i] + p.radius[j] - np.linalg.norm(p.branch_vectors(i, j), axis=1)
    rstar = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])
    N = np.where(h > 0, hertz_force(np.maximum(h, 0.0), rstar, p.material.E_tilde), 0.0)
    t = np.linalg.norm(p.tangential, axis=1)
    ratio = np.where(N > 0, t / (0.3 * np.where(N > 0, N, 1.0)), 0.0)
    top = np.argsort(ratio)[-6:]  # the most mobilised contacts, pushed onto the cone (one just past it)
    target = np.full(6, 1.0)
    target[0] = 1.0 + 1e-3
    p.tangential[top] *= (target * 0.3 * N[top] / t[top])[:, None]
    assert sliding_count(p.contacts(), 0.3) == 6
    F0 = p.contacts().T.copy()
    rep = unload_sliding(p, P)
    assert sliding_count(p.contacts(), 0.3) == 0
    assert equilibrium_report(p, CellControl.isotropic(P)).ok and rep.converged
    assert any(s["name"] == "unload sliding contacts (6)" for s in p.meta["stages"])
    if rep.steps == 0:  # criteria still met: only the six contacts changed
        dT = np.linalg.norm(p.contacts().T - F0, axis=1)
        assert np.count_nonzero(dT) == 6


def test_release_sliding_settles_with_local_damping_when_viscous_relaxation_stalls(a_and_d):
    _, d = a_and_d
    p = d.copy()
    p.vel += np.random.default_rng(0).normal(0.0, 1e-2, p.vel.shape)  # far too hot for 1 000 steps
    rep = release_sliding(p, P, seed=1, max_steps=1000, rounds=1)
    names = [s["name"] for s in p.meta["stages"]]
    assert names[-2:] == ["quench", "settle after release"] or "settle after release" in names
    assert rep.steps >= 2000


def test_cycle_resumes_and_refuses_foreign_folder(a_and_d, tmp_path):
    a, _ = a_and_d
    src = tmp_path / "a.h5"
    save_packing(a, src)
    out = tmp_path / "cycle"
    levels = [4e5, 2e5]
    rows = run_cycle(src, levels[:1], tmp_path / "first")
    assert len(rows) == 1
    full = run_cycle(src, levels, out)
    assert [r["level"] for r in full] == [0, 1]
    assert all(r["converged"] for r in full)
    assert full[0]["phi"] > full[1]["phi"] - 1e-3  # compaction is (almost) reversible in Φ
    # rerun: nothing recomputed
    again = run_cycle(src, levels, out)
    assert [r["seconds"] for r in again] == [r["seconds"] for r in full]
    with pytest.raises(StateFileError, match="another run"):
        run_cycle(src, [4e5, 1e5], out)


def test_the_gas_scales_with_the_diameter():
    """The same seed gives the same gas in units of the diameter, with the same velocities: the gas velocity's
    unit √(P_v/ρ) does not depend on the grain size (a recipe is scale invariant)."""
    a = granular_gas(300, 0.45, seed=2)
    b = granular_gas(300, 0.45, seed=2, diameter=2e-3)
    np.testing.assert_allclose(b.pos / b.diameter, a.pos / a.diameter, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(b.vel, a.vel)
    assert b.phi == pytest.approx(a.phi, rel=1e-13)
    glass = granular_gas(300, 0.45, seed=2, material=Material(rho=5000.0))
    np.testing.assert_allclose(glass.vel, a.vel / math.sqrt(2.0), rtol=1e-14)


def test_prepare_takes_material_and_diameter():
    glassy = Material(E=50e9, nu=0.25, rho=2000.0)
    p = prepare("A0", 100, P, seed=1, options=PrepareOptions(material=glassy, diameter=2e-3, inertia=2e-4))
    assert p.material == glassy and np.allclose(p.radius, 1e-3)
    rec = p.meta["prepare"]
    assert rec["diameter"] == 2e-3 and rec["material"] == glassy.to_dict() and rec["inertia"] == 2e-4
    assert all(s["converged"] for s in p.meta["stages"][-1:])
    s = np.diag(p.stress())
    assert np.all(np.abs(s - P) / P < 1e-4)
    # keyword fields of PrepareOptions are the same thing
    q = prepare("A0", 100, P, seed=1, material=glassy, diameter=2e-3, inertia=2e-4)
    np.testing.assert_array_equal(q.pos, p.pos)


def test_compress_gas_makes_a_packing_and_jam_reports():
    p = compress_gas(100, P, seed=3, mu=0.3)
    assert isinstance(p, Packing) and p.meta["stages"][-1]["converged"]
    g = granular_gas(100, 0.45, seed=3, law=ContactLaw(mu=0.3))
    rep = jam(g, P)
    assert rep.converged and rep.steps == sum(s["steps"] for s in g.meta["stages"])
    np.testing.assert_array_equal(g.pos, p.pos)


def test_bad_input():
    with pytest.raises(ParameterError, match="series"):
        prepare("Q", 100)
    with pytest.raises(ParameterError, match="pressure"):
        prepare("A", 100, -1.0)
    with pytest.raises(ParameterError, match="levels"):
        run_cycle("x.h5", [1e4, 0.0], "out")
    with pytest.raises(ParameterError, match="phi"):
        granular_gas(100, 0.7)
    with pytest.raises(ParameterError, match="diameter"):
        prepare("A", 100, diameter=-1e-3)
    with pytest.raises(ParameterError, match="max_steps"):
        PrepareOptions(max_steps=0)
    with pytest.raises(ParameterError, match="inertia"):
        prepare("A", 100, inertia=float("nan"))
    with pytest.raises(ParameterError, match="colour"):
        prepare("A", 100, colour="red")
    with pytest.raises(ParameterError, match="material"):
        PrepareOptions(material="glass")


@pytest.fixture(scope="module")
def gas48():
    """The jammed A gas of 48 grains, seed 2 (203 000 steps: a small, quick one)."""
    from beadpack.protocols.series import jammed_gas

    return jammed_gas("A", GAS_N, seed=GAS_SEED)


GAS_N, GAS_SEED = 48, 2


def test_shared_jammed_gas_gives_the_same_states_bit_for_bit(tmp_path, gas48):
    """A, A0 and C of one seed start from one jammed gas (a campaign's gas step): prepared from it, through an
    HDF5 file, each is the state that its own full preparation makes, exactly."""
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.protocols.series import jammed_gas, prepare

    save_packing(gas48, tmp_path / "gas.h5")
    loaded = load_packing(tmp_path / "gas.h5")
    for series in ("A", "A0", "C"):
        ref = prepare(series, GAS_N, seed=GAS_SEED)
        p = prepare(series, GAS_N, seed=GAS_SEED, gas=loaded)
        assert np.array_equal(p.pos, ref.pos) and np.array_equal(p.L, ref.L), series
        assert np.array_equal(p.tangential, ref.tangential) and np.array_equal(p.vel, ref.vel), series
        assert p.step == ref.step, series
        assert "jammed_gas" in loaded.meta and "jammed_gas" not in p.meta  # the given gas is not changed
    # a gas of another recipe is refused, naming both
    with pytest.raises(ParameterError, match="gas = the jammed gas of .*seed 2.*not of this preparation.*seed 5"):
        prepare("A", GAS_N, seed=5, gas=loaded)
    with pytest.raises(ParameterError, match="series 'D' does not start from a shared jammed gas"):
        prepare("D", GAS_N, seed=GAS_SEED, gas=loaded)
    with pytest.raises(ParameterError, match="only A, A0, C"):
        jammed_gas("B", GAS_N, seed=GAS_SEED)


def test_jammed_gas_continues_from_a_snapshot_bit_for_bit(tmp_path, gas48):
    """The long gas compression, killed after a snapshot and continued from the saved state, ends in the
    uninterrupted run's state, with the whole stage's step count; a snapshot of another recipe is refused."""
    from beadpack.io.hdf5 import load_packing, save_packing
    from beadpack.protocols.series import jammed_gas

    class Killed(BaseException):
        pass

    n, seed, ref = GAS_N, GAS_SEED, gas48
    calls = []

    def snap(q):
        calls.append(q.meta["jammed_gas_partial"]["steps"])
        save_packing(q, tmp_path / "part.h5")
        if len(calls) == 3:
            raise Killed

    with pytest.raises(Killed):
        jammed_gas("A", n, seed=seed, snapshot=snap)
    part = load_packing(tmp_path / "part.h5")
    assert part.meta["jammed_gas_partial"]["steps"] == calls[-1] > 0
    p = jammed_gas("A", n, seed=seed, resume=part)
    for name in ("pos", "vel", "L", "tangential"):
        assert np.array_equal(getattr(p, name), getattr(ref, name)), name
    assert p.step == ref.step and p.law == ref.law and p.meta["jammed_gas"] == ref.meta["jammed_gas"]
    assert p.meta["stages"][-1]["steps"] == ref.meta["stages"][-1]["steps"]
    with pytest.raises(ParameterError, match="resume = a partial gas of .*seed 2.*not of this one.*seed 5"):
        jammed_gas("A", n, seed=5, resume=part)


def test_gas_finish_minimise_hands_a_jammed_gas_to_the_minimiser():
    """gas_finish = "minimise": the frictionless gas stops MD once jammed (criteria within JAM_FACTOR and Φ
    stationary), and the minimiser leaves it in full equilibrium at the target pressure; the recipe records it,
    so a shared gas of the other recipe is refused; a frictional gas cannot take it."""
    from beadpack.engine.cell import CellControl
    from beadpack.engine.equilibrium import equilibrium_report
    from beadpack.protocols.gas import granular_gas, jam
    from beadpack.protocols.series import PrepareOptions, jammed_gas, prepare
    from beadpack.protocols.stages import JAM_PHI_TOL

    gas = jammed_gas("A", GAS_N, seed=GAS_SEED, gas_finish="minimise")
    stage, mini = gas.meta["stages"][-2:]
    assert stage["name"].startswith("compress gas") and stage["converged"] and mini["name"] == "enthalpy minimisation"
    assert equilibrium_report(gas, CellControl.isotropic(1e4)).ok
    assert gas.meta["jammed_gas"]["gas_finish"] == "minimise" and JAM_PHI_TOL < 1e-3
    p = prepare("A", GAS_N, seed=GAS_SEED, gas=gas, gas_finish="minimise")
    assert p.meta["prepare"]["gas_finish"] == "minimise" and 0.58 < p.phi < 0.68
    with pytest.raises(ParameterError, match="gas = the jammed gas of"):
        prepare("A", GAS_N, seed=GAS_SEED, gas=gas)  # the default recipe is another one
    with pytest.raises(ParameterError, match="gas_finish = 'fast'"):
        PrepareOptions(gas_finish="fast")
    with pytest.raises(ParameterError, match="needs a frictionless gas"):
        jam(granular_gas(50, 0.4, seed=1, law=ContactLaw(mu=0.3)), 1e4, gas_finish="minimise")


def test_a_preparation_that_ends_unequilibrated_says_so(monkeypatch):
    """A frictionless finish whose every round fails (seen on an A0 gas at n = 4000) leaves a state that is
    not equilibrated: prepare must warn, not return it silently."""
    import beadpack.protocols.stages as stages
    from beadpack.engine.minimize import MinimizeReport
    from beadpack.protocols.series import prepare

    def no_minimum(p, pressure, **kw):  # a minimiser that gets nowhere
        return MinimizeReport(iterations=0, evaluations=0, success=False, message="stub", max_grad_force=1.0,
                              max_grad_cell=1.0)

    monkeypatch.setattr(stages, "minimize_enthalpy", no_minimum)
    with pytest.warns(RuntimeWarning, match=r"prepare\('A0', n=64, seed=1\): the state is not equilibrated"):
        p = prepare("A0", 64, seed=1, max_steps=500)
    assert not p.meta["stages"][-1]["converged"]


def test_a_failed_frictionless_finish_lets_the_gas_creep_and_starts_again(monkeypatch):
    """When every round of the finish fails, the gas creeps under its own stage-1 settings and the rounds start
    again (at most CREEP_RETRIES times); a finish that converges never creeps (its state is unchanged)."""
    import beadpack.protocols.stages as stages
    from beadpack.protocols.series import prepare

    ok = prepare("A0", 64, seed=1, max_steps=200_000)
    assert not [s for s in ok.meta["stages"] if s["name"] == "creep gas"]
    assert ok.meta["stages"][-1]["converged"]

    real = stages.equilibrate
    checks = []

    def failing_checks(p, control, **kw):  # the first four MD checks of the finish fail
        rep = real(p, control, **kw)
        if kw.get("name") == "equilibrate mu=0":
            checks.append(rep.steps)
            if len(checks) <= 4:
                rep.converged = False
        return rep

    monkeypatch.setattr(stages, "equilibrate", failing_checks)
    monkeypatch.setattr(stages, "CREEP_STEPS", 3000)
    p = prepare("A0", 64, seed=1, max_steps=200_000)
    names = [s["name"] for s in p.meta["stages"]]
    creeps = [k for k, name in enumerate(names) if name == "creep gas"]
    assert len(creeps) == 1 and p.meta["stages"][creeps[0]]["steps"] == 3000
    assert names[creeps[0] + 1] == "enthalpy minimisation"  # the rounds start again after the creep
    assert len(checks) == 5 and p.meta["stages"][-1]["converged"]
