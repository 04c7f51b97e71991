"""Small-strain triaxial tests (paper III §VII): linear elasticity, eq. (31), reversibility, initial network."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from beadpack.core.errors import NotEquilibrated, ParameterError
from beadpack.experiments.triaxial import (
    LATERAL_CELL_INERTIA,
    REFINE_FACTOR,
    TriaxialCell,
    default_inertia,
    isotropic_cycle,
    triaxial_test,
)
from beadpack.experiments.triaxial_curves import elastic_threshold, fit_power_law
from beadpack.experiments.triaxial_output import triaxial_command
from beadpack.io.hdf5 import save_packing
from beadpack.protocols.compression import set_friction
from beadpack.protocols.gas import compress_gas

REQUIRED_KEYS = {
    "E_init_slope", "E_matrix", "nu_init_slope", "nu_matrix", "eps1_elas", "q_elas_over_P", "epsv_elas",
    "peak_q_over_p_initial_network", "recoverable_fraction", "inertia_number_max", "wall_time", "steps",
}  # fmt: skip


@pytest.fixture(scope="module")
def state():
    """An A-like state: frictionless assembly (T = 0 everywhere), then μ = 0.3; 1 MPa converges fast."""
    p = compress_gas(200, 1e6, seed=3, mu=0.0, minimize=False)  # the MD path is the fastest at n = 200
    assert p.meta["stages"][-1]["converged"]
    set_friction(p, 0.3)
    return p


@pytest.fixture(scope="module")
def result(state):
    return triaxial_test(state, max_strain=3e-5, unload_at=(1e-6,), initial_contacts_only=True)


# ------------------------------------------------------------------ eq. (31)


def test_initial_slope_is_the_stiffness_matrix_modulus(result):
    """q = E* ε₁ and ε_v = (1 − 2ν*) ε₁ at vanishing strain (eq. 31), E*, ν* from K of the initial state."""
    assert result.moduli_source == "stiffness matrix"
    assert result.E_init_slope == pytest.approx(result.E_matrix, rel=0.02)
    assert 1 - 2 * result.nu_init_slope == pytest.approx(1 - 2 * result.nu_matrix, rel=0.03)
    # the axis-1 modulus of a 200-grain sample is not the isotropic average: the test must use the former
    assert result.E_matrix == pytest.approx(result.E_matrix_isotropic, rel=0.25)
    # the noise floor of the initial state is far below the first recorded signal E*·1e-7
    assert result.noise["q_std_over_P"] < 0.02 * result.noise["first_signal_over_P"]
    # the ramp never exceeds the target inertia number (I = 1e-4 above 10 kPa)
    assert result.settings["inertia"] == 1e-4
    assert result.inertia_number_max <= 1.5e-4


def test_recorded_strains_and_departure_from_linearity(result):
    tb = result.table
    assert tb.eps1.iloc[0] <= 1.05e-7
    assert np.all(np.diff(tb.eps1.to_numpy()) > 0)
    # the lateral stresses stay at P while q grows
    assert np.abs(tb[["sigma2_total", "sigma3_total"]].to_numpy() / result.pressure - 1).max() < 2e-3
    # σ₁ grows: q is positive and monotonic at small strain, and the secant modulus softens, not stiffens
    q = tb.q.to_numpy()
    assert np.all(q > 0) and np.all(np.diff(q) > 0)
    secant = q / (result.E_matrix * tb.eps1.to_numpy())
    assert secant[-1] < secant[0] + 0.01


def test_to_dict_keys_and_json(result):
    d = result.to_dict()
    assert REQUIRED_KEYS <= set(d)
    json.dumps(d)  # plain JSON (None for undefined values)
    assert d["recoverable_fraction"] is None  # no isotropic cycle in this run
    assert d["settings"]["cell_inertia"] == LATERAL_CELL_INERTIA  # the mass the lateral axes really had


def test_cell_inertia_sets_the_mass_of_the_lateral_axes(state):
    """M_α = Ω m/(L_α² I a) (CellControl.cell_mass): the lateral mass follows ``cell_inertia`` as 1/I.

    The lateral axes once took their mass from a fixed light-cell default, whatever ``cell_inertia`` said.
    """
    P = float(np.trace(state.stress()) / 3.0)
    heavy, light = (TriaxialCell(state.copy(), P, cell_inertia=i).sim.integrator for i in (1e-3, 1e-2))
    assert heavy.cell_mass[1] / light.cell_mass[1] == pytest.approx(10.0, rel=1e-12)
    assert heavy.cell_mass[2] / light.cell_mass[2] == pytest.approx(10.0, rel=1e-12)


def test_friction_sliding_is_what_softens_a_frictional_assembly():
    """A gas compressed with μ = 0.3 has contacts at the Coulomb limit: they slide at once, so the initial
    slope falls below the stiffness-matrix E* (which has no sliding).  The same state loaded with μ = ∞
    recovers E* exactly: the protocol measures the quasistatic response, the gap is friction."""
    p = compress_gas(200, 1e6, seed=4, mu=0.3)
    assert p.meta["stages"][-1]["converged"]
    soft = triaxial_test(p, max_strain=2e-6, sliding_moduli=False)
    stiff = p.copy()
    set_friction(stiff, math.inf)
    hard = triaxial_test(stiff, max_strain=2e-6, sliding_moduli=False)
    assert soft.mobilized_fraction > 0.02
    # sliding ends the elastic range within REFINE_FACTOR of the first recorded strain (or before it: the
    # state, made by a chaotic compression, differs with the thread count), so the start is refined to
    # ε₁^elas/20; without sliding the curve stays in the band to the end
    first = soft.settings["first_strain_refined"]
    assert soft.eps1_elas < REFINE_FACTOR * soft.settings["first_strain"]
    assert first is not None and first == pytest.approx(max(soft.eps1_elas, 1e-7) / 20, rel=0.05)
    assert math.isnan(hard.eps1_elas)
    assert hard.E_matrix == pytest.approx(soft.E_matrix, rel=1e-9)  # same contacts, same K
    assert hard.E_init_slope == pytest.approx(hard.E_matrix, rel=0.02)

    # at 1 MPa and n = 200 the first points (q/P ≈ 5e-5) carry a settling offset of the same order,
    # so compare the secants at the last strain, where the signal dominates
    def last_secant(r):
        t = r.table.dropna(subset=["q"])
        return float(t.q.iloc[-1] / (t.eps1.iloc[-1] * r.E_matrix))

    assert last_secant(hard) == pytest.approx(1.0, abs=0.02)
    assert last_secant(soft) < 0.99 * last_secant(hard)


def test_a_threshold_near_the_first_strain_refines_the_start(state):
    """The curve bends within REFINE_FACTOR of the first recorded strain (the D-at-1-kPa case): the start is
    loaded again from ε₁^elas/20, which restores E_init = E*; the threshold itself does not move."""
    kw = dict(max_strain=3e-3, first_strain=2e-4, fit_max_strain=4e-4, sliding_moduli=False)
    coarse = triaxial_test(state, refine_start=False, **kw)
    fine = triaxial_test(state, **kw)
    assert coarse.eps1_elas < REFINE_FACTOR * 2e-4  # the case the refinement is for
    assert coarse.settings["first_strain_refined"] is None and "refine_start" not in coarse.phases
    assert coarse.E_init_slope / coarse.E_matrix < 0.98  # the fit reads a curve that already bends
    first = fine.settings["first_strain_refined"]
    assert first == pytest.approx(coarse.eps1_elas / 20, rel=1e-9)
    assert fine.E_init_slope == pytest.approx(fine.E_matrix, rel=0.01)
    assert fine.eps1_elas == pytest.approx(coarse.eps1_elas, rel=0.02)
    e1 = fine.table.eps1.to_numpy()
    assert e1[0] == pytest.approx(first, rel=0.05) and np.all(np.diff(e1) > 0)
    # the added points continue the main curve: equal secants on both sides of the join
    below, above = fine.table[e1 < 2e-4].iloc[-1], fine.table[e1 >= 2e-4 * 0.95].iloc[0]
    assert below.q / below.eps1 == pytest.approx(above.q / above.eps1, rel=0.02)
    assert fine.steps == coarse.steps + fine.phases["refine_start"]["steps"]
    assert "refine_start" in fine.tables and fine.noise["refined_first_signal_over_P"] > 0


# ------------------------------------------------------------ reversibility


def test_unloading_inside_the_elastic_range_returns_to_the_origin(result):
    (u,) = result.unloading
    assert u["returned_to_q0"]
    assert u["q_reversal_over_P"] > 0
    assert abs(u["eps1_irreversible"]) < 0.1 * u["eps1_reversal"]
    assert u["unloading_slope"] == pytest.approx(result.E_matrix, rel=0.1)


def test_initial_contacts_only_forms_no_new_contact(result):
    ini = result.initial_network
    assert ini["new_contacts"] == 0
    assert ini["n_initial_contacts"] > 0
    assert ini["peak_q_over_p"] > 0
    # while no contact would have formed anyway, the restricted network responds like the full one
    full = result.table
    d = result.tables["initial_network"]
    d = d[(d.phase == 1) & (d.eps1 > 0.9e-6) & (d.eps1 < 1.1e-6)]
    q_full = np.interp(d.eps1.mean(), full.eps1, full.q)
    assert d.q.mean() == pytest.approx(q_full, rel=0.02)


def test_isotropic_cycle_is_mostly_reversible(state):
    iso = isotropic_cycle(state, inertia=1e-4, hold_time=2.0)  # an A-like state is not rate sensitive
    assert iso["epsv_top"] > 0  # compression shrinks the sample
    assert iso["recoverable_fraction"] > 0.8
    assert iso["inertia_number_max"] < 5e-4
    # the secant bulk modulus of P → 2P lies between B(P) and B(2P) ≈ 2^(1/3) B(P), Hertz-like
    from beadpack.elastic.moduli import moduli

    B = moduli(state).B
    assert 0.8 * B < iso["secant_bulk_modulus"] < 1.5 * B


# ------------------------------------------------------------------- inputs


@pytest.mark.parametrize(
    "kw",
    [{"max_strain": 0.0}, {"max_strain": -1e-3}, {"inertia": 0.0}, {"inertia": -1e-4},
     {"first_strain": 2e-3}, {"unload_at": (5e-3,)}, {"n_points": 1}],
)  # fmt: skip
def test_bad_input_is_refused(state, kw):
    with pytest.raises(ParameterError):
        triaxial_test(state, **kw)


def test_unequilibrated_state_is_refused(state):
    p = state.copy()
    p.vel[:] = np.random.default_rng(0).normal(0.0, 0.05, p.vel.shape)  # m/s: KE ≫ 1e-8 P a³ per grain
    with pytest.raises(NotEquilibrated, match="kinetic"):
        triaxial_test(p)
    with pytest.raises(NotEquilibrated, match="kinetic"):
        isotropic_cycle(p)


def test_command_writes_table_and_plot(state, tmp_path):
    path = tmp_path / "s.h5"
    save_packing(state, path)
    d = triaxial_command(path, max_strain=1e-6, output=tmp_path / "out")
    assert REQUIRED_KEYS <= set(d)
    files = d["files"]
    import pandas as pd

    tb = pd.read_csv(files["table"])
    assert {"branch", "eps1", "q_over_P", "eps_v"} <= set(tb.columns)
    assert (tmp_path / "out" / "s_triaxial.png").stat().st_size > 1000
    assert json.loads((tmp_path / "out" / "s_triaxial.json").read_text())["E_matrix"] == pytest.approx(d["E_matrix"])


# -------------------------------------------------------- pure analysis code


def test_elastic_threshold_of_a_softening_curve():
    """q = Eε(1 − ε/ε_c) leaves the 5 % band exactly at ε = 0.05 ε_c."""
    eps = np.logspace(-7, -3, 41)
    E, ec = 3e8, 4e-4
    q = E * eps * (1 - eps / ec)
    got, k = elastic_threshold(eps, q, E * eps)
    assert got == pytest.approx(0.05 * ec, rel=0.02)
    # a noisy first point outside the band does not count: the departure must persist
    q2 = q.copy()
    q2[0] *= 1.2
    assert elastic_threshold(eps, q2, E * eps)[0] == pytest.approx(got)
    # never leaving the band
    assert math.isnan(elastic_threshold(eps, E * eps, E * eps)[0])


def test_default_inertia_number():
    """§VII: I = 1e-5 for the fragile states below 10 kPa, 1e-4 otherwise; a 10 kPa state is not 'below'."""
    assert default_inertia(1e3) == 1e-5
    assert default_inertia(9999.9) == 1e-4
    assert default_inertia(1e5) == 1e-4


def test_power_law_fit():
    P = np.array([1e4, 3e4, 1e5, 3e5, 1e6])
    b, A = fit_power_law(P, 2e-8 * P ** (2 / 3))
    assert b == pytest.approx(2 / 3)
    assert A == pytest.approx(2e-8)
    assert math.isnan(fit_power_law([1e4], [1e-5])[0])
