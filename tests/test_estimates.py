"""Estimates of §IV B–C, App. D–E: closed forms, limits, and consistency with the exact contact sums."""

from __future__ import annotations

import math

import numpy as np
import pytest

from beadpack.core.errors import ParameterError
from beadpack.core.material import GLASS, Material
from beadpack.elastic.effective_medium import effective_medium
from beadpack.elastic.estimates import estimates, g_a, reduced_moduli, state_statistics, wave_speeds
from beadpack.elastic.lrj import lrj
from beadpack.elastic.moduli import moduli
from beadpack.elastic.options import StiffnessModel
from beadpack.elastic.reuss import reuss_average, reuss_isotropic
from beadpack.elastic.voigt import voigt_average, voigt_isotropic
from beadpack.engine.network import ContactNetwork
from beadpack.protocols.lattice import add_tangential_self_stress, fcc, relaxed_random
from beadpack.structure.forces import reduced_moment, reduced_moment_tilde
from beadpack.structure.microstructure import analyse


@pytest.fixture(scope="module")
def rand_t():
    p = relaxed_random(120, 0.66, seed=7)
    return add_tangential_self_stress(p, mobilisation=0.8, seed=1)


def isotropic_C(B, G):
    C = np.zeros((6, 6))
    C[:3, :3] = B - 2 * G / 3
    C[np.arange(3), np.arange(3)] = B + 4 * G / 3
    C[np.arange(3, 6), np.arange(3, 6)] = G
    return C


def test_effective_medium_ratios():
    # ν = 0.3: α_T = 1.4/1.7; G^e/B^e = (6 + 9α_T)/10 = 1.341, ν^e = 6(1−α_T)/(26 + 9α_T) = 0.0317 (eqs. 23–24)
    em = effective_medium(6.0, 0.64, 1e5, GLASS)
    assert em["G_e"] / em["B_e"] == pytest.approx(1.3412, abs=1e-4)
    assert em["nu_e"] == pytest.approx(0.0317, abs=1e-4)
    B, G = em["B_e"], em["G_e"]
    # eq. (24) as printed is not eq. (22) applied to eq. (23): both are reported
    assert em["nu_e_consistent"] == pytest.approx((3 * B - 2 * G) / (6 * B + 2 * G), rel=1e-12)
    assert em["nu_e_consistent"] == pytest.approx(0.0366, abs=1e-4)
    # B^e = ½ (zΦẼ/3π)^(2/3) P^(1/3): scaling with zΦ and P
    em2 = effective_medium(12.0, 0.64, 8e5, GLASS)
    assert em2["B_e"] / B == pytest.approx(2 ** (2 / 3) * 2, rel=1e-12)
    assert B == pytest.approx(0.5 * (6 * 0.64 * GLASS.E_tilde / (3 * math.pi)) ** (2 / 3) * 1e5 ** (1 / 3))
    with pytest.raises(ParameterError, match="phi"):
        effective_medium(6, 1.5, 1e5)


def test_fcc_effective_medium_is_exact_to_order_h():
    # the FCC lattice is affine and isotropic in its bulk response: B = B^e and G_voigt = G^e up to O(h/a)
    p = fcc(3, 1e6)
    r = moduli(p)
    e = r.estimates
    h_a = p.meta["overlap"] / p.diameter
    assert abs(r.B / e.B_e - 1) < 5 * h_a
    assert abs(e.G_voigt / e.G_e - 1) < 5 * h_a
    # notes §6.1: B = 0.4807 κP, i.e. b_r = 0.4807
    assert r.b_r == pytest.approx(0.4807, rel=1e-3)
    # Z(α) = 1 for equal forces, so the isotropic Voigt/Reuss forms collapse on B^e
    assert e.B_voigt_iso == pytest.approx(e.B_e, rel=1e-12)
    assert e.B_reuss_paper == pytest.approx(e.B_e, rel=1e-12)
    st = state_statistics(p)
    assert (st.z, st.z_star, st.x0, st.dz2_star, st.Z_1_3) == (12.0, 12.0, 0.0, 0.0, pytest.approx(1.0))


def test_voigt_reuss_averages_of_isotropic_tensor():
    B, G = 3.0e8, 1.7e8
    C = isotropic_C(B, G)
    assert voigt_average(C) == pytest.approx((B, G), rel=1e-12)
    assert reuss_average(np.linalg.inv(C)) == pytest.approx((B, G), rel=1e-12)
    # Hill: the Reuss projection of S never exceeds the Voigt projection of C
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6))
    C2 = C + 1e7 * A @ A.T
    bv, gv = voigt_average(C2)
    br, gr = reuss_average(np.linalg.inv(C2))
    assert br <= bv and gr <= gv


def test_lrj_closed_form():
    aT = GLASS.alpha_T
    # hand evaluation of eq. (E1) at z* = 6, Δz*² = 0, as printed and in the consistent form
    rho = (11 / 12 - 6 / 8) * (1 / 6 - 1 / 36)
    for form, second in (("printed", 1 - 24 / 78), ("consistent", (1 - 24 / 78) / 6)):
        xi5 = -3 * (11 / 13 - 18 / 26) * second
        fac = 1 - 2 * rho + 2 * xi5
        b = 1 - 2 * (rho + rho * fac)
        g = 0.6 * (1 - aT) * b + 1.5 * aT * (b + 1.2 * (xi5 + xi5 * fac))
        B, G = lrj(6.0, 0.0, 1.0, aT, form=form)
        assert (B, G) == pytest.approx((b, g), rel=1e-12)
    assert lrj(6.0, 0.0, 1.0, aT, form="printed") == pytest.approx((0.939137, 0.636861), abs=2e-6)
    assert lrj(6.0, 0.0, 1.0, aT) == lrj(6.0, 0.0, 1.0, aT, form="consistent")
    # the consistent form keeps 1 - 2ρ + 2ξ5 > 0 over the paper's states; the printed one does not at z* = 4.5
    z, dz2 = 4.5, 0.075 * 4.5**2
    r = (11 / 12 - z / 8) * (1 / z - 1 / z**2) + dz2 / (8 * z * z)
    for form, sign in (("consistent", 1), ("printed", -1)):
        second = (1 - 24 / (13 * z)) / (z if form == "consistent" else 1)
        x = -3 * (11 / 13 - 3 * z / 26) * second - 261 * dz2 / (676 * z * z)
        assert sign * (1 - 2 * r + 2 * x) > 0
    with pytest.raises(ParameterError, match="form"):
        lrj(6.0, 0.0, 1.0, aT, form="other")
    # at z* = 22/3 with no spread ξ5 = 0: the LRJ G/B ratio is the effective-medium one (6 + 9α_T)/10
    B, G = lrj(22 / 3, 0.0, 1.0, aT)
    assert G / B == pytest.approx((6 + 9 * aT) / 10, rel=1e-12)
    # sensible range for the paper's states (z* from 4 to 7): below Voigt, positive, decreasing spread effect
    for z in (4.0, 4.5, 5.0, 6.0, 7.0):
        Bl, Gl = lrj(z, 0.06 * z * z, 1.0, aT)
        assert 0.5 < Bl <= 1.0
        assert 0.0 < Gl < (6 + 9 * aT) / 10
    assert lrj(5.0, 2.0, 1.0, aT)[0] < lrj(5.0, 0.0, 1.0, aT)[0]
    with pytest.raises(ParameterError, match="z_star"):
        lrj(0.0, 0.0, 1.0, aT)


def test_scalar_helpers():
    mat = Material(E=70e9, nu=0.3, rho=2500.0)
    vp, vs = wave_speeds(3e8, 2e8, 0.6, 2500.0)
    assert vs == pytest.approx(math.sqrt(2e8 / 1500.0))
    assert vp == pytest.approx(math.sqrt((3e8 + 4 * 2e8 / 3) / 1500.0))
    b_r, g_r = reduced_moduli(3e8, 2e8, 1e5, mat)
    assert b_r * mat.E_tilde ** (2 / 3) * 1e5 ** (1 / 3) == pytest.approx(3e8)
    ga = g_a(2e8, 6.0, 1e5, 0.9, 0.05, 0.63, mat)
    assert ga == pytest.approx(2e8 * 6 ** (1 / 3) / (mat.modulus_unit(1e5) * 0.9 * 0.95 * 0.63 ** (2 / 3)))
    Bv, Gv = voigt_isotropic(6.0, 0.64, 1e5, 0.95, mat)
    em = effective_medium(6.0, 0.64, 1e5, mat)
    assert (Bv, Gv) == pytest.approx((0.95 * em["B_e"], 0.95 * em["G_e"]))
    assert reuss_isotropic(6.0, 0.64, 1e5, 1.2, mat) == pytest.approx(em["B_e"] / 1.2)


def test_statistics_and_estimates_on_random_state(rand_t):
    st = state_statistics(rand_t)
    assert sum(st.x_k) == pytest.approx(1.0)
    assert st.z == pytest.approx(sum(k * x for k, x in enumerate(st.x_k)))
    assert st.z_star == pytest.approx(st.z / (1 - st.x0))
    assert st.Z_1_3 < 1.0 < st.Z_5_3  # Jensen
    assert st.Z_tilde_5_3 > st.Z_tilde_5_3_printed > st.Z_5_3  # T ≠ 0, factor 1 vs the printed 5/6
    e = estimates(rand_t)
    # eq. (2) / App. D: <K_N> from z, Φ, P and Z(1/3), to O(h/a) and the polydispersity of distances
    assert e.mean_K_N == pytest.approx(e.mean_K_N_formula, rel=0.03)
    # exact-sum Voigt vs isotropic formula eq. (26): same to a few % on an isotropic sample
    assert e.B_voigt == pytest.approx(e.B_voigt_iso, rel=0.05)
    assert e.G_voigt == pytest.approx(e.G_voigt_iso, rel=0.05)
    # Reuss (exact sum) equals B^e/Z̃(5/3) of the same statistics up to O(h/a), and lies below the printed form
    assert e.B_reuss == pytest.approx(e.B_e / st.Z_tilde_5_3, rel=0.05)
    assert e.B_reuss < e.B_reuss_paper
    assert e.B_reuss < e.B_voigt_spin
    # a uniform spin does no work in an isotropic strain (r × ω ⟂ ε·r ∥ r): equal in exact arithmetic
    assert e.B_voigt_spin == pytest.approx(e.B_voigt, rel=1e-12)
    assert e.G_voigt_spin < e.G_voigt  # strictly here (T ≠ 0): 9e-4 apart
    d = e.to_dict()
    assert np.array(d["C_voigt"]).shape == (6, 6)


def test_estimates_against_exact_moduli(rand_t):
    # the orderings reported in Fig. 4 and Fig. 6 hold on a well-coordinated frictional state
    r = moduli(rand_t)
    e = r.estimates
    assert e.B_reuss <= r.B <= e.B_voigt
    assert r.G < e.G_voigt
    assert abs(e.G_lrj / r.G - 1) < abs(e.G_voigt / r.G - 1)  # LRJ improves on Voigt for G
    assert r.g_a > 0 and np.isfinite(r.g_a)


def test_network_is_shared_and_checked(rand_t):
    net = ContactNetwork.of(rand_t)
    assert state_statistics(rand_t, network=net) == state_statistics(rand_t)
    a, b = estimates(rand_t, network=net), estimates(rand_t)
    assert a.B_reuss == b.B_reuss and np.array_equal(a.C_voigt_spin, b.C_voigt_spin)
    # the A00 estimates need the frictionless rattler rule (< 4 contacts)
    with pytest.raises(ParameterError, match="frictional = True"):
        estimates(rand_t, StiffnessModel(frictionless=True), network=net)
    e00 = estimates(rand_t, StiffnessModel(frictionless=True), network=ContactNetwork.of(rand_t, frictional=False))
    assert e00.G_voigt_spin == e00.G_voigt  # no tangential stiffness: no spin to optimise (a copy)


def test_the_two_Z_tilde_are_named_apart(rand_t):
    # analyse's Zt_5_3 is eq. (18) as printed (factor 5/6); the moduli record's Z_tilde_5_3 the exact
    # Reuss sum (factor 1): with T = 0 both are Z(5/3)
    st = state_statistics(rand_t)
    assert analyse(rand_t)["Zt_5_3"] == pytest.approx(st.Z_tilde_5_3_printed, rel=1e-12)
    d = moduli(rand_t).to_dict()
    assert d["Z_tilde_5_3"] == pytest.approx(st.Z_tilde_5_3, rel=1e-12)
    assert d["B_reuss_paper"] == pytest.approx(d["B_e"] / st.Z_tilde_5_3_printed, rel=1e-12)
    N = np.array([1.0, 2.0, 3.0])
    assert reduced_moment_tilde(N, 0 * N, 0.8, form="exact") == pytest.approx(reduced_moment(N, 5 / 3), rel=1e-14)
    r = 0.3
    assert reduced_moment_tilde(N, r * N, 0.8, form="exact") == pytest.approx(
        reduced_moment(N, 5 / 3) * (1 + r * r / 0.8), rel=1e-14
    )
    with pytest.raises(ParameterError, match="form"):
        reduced_moment_tilde(N, N, 0.8, form="paper")
