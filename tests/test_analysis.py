"""Microstructure analysis on hand-made packings with known answers (§III, eqs. 17–21, App. E)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from beadpack.core.errors import ParameterError
from beadpack.core.material import GLASS
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.hertz import hertz_force
from beadpack.engine.neighbours import build_pairs
from beadpack.engine.network import (
    ContactNetwork,
    backbone_contacts,
    mobilization_histogram,
    mobilized_fraction,
    rattlers,
    sliding_count,
)
from beadpack.engine.state import Packing
from beadpack.structure.coordination import dz2_star, force_indeterminacy, z_2star
from beadpack.structure.forces import force_pdf, reduced_moment, reduced_moment_tilde
from beadpack.structure.geometry import bond_order, fabric_anisotropy, fabric_tensor, gap_coordination, steinhardt
from beadpack.structure.microstructure import RECORD_KEYS, analyse

A = 1.0e-3  # diameter (m)
DELTA = 1.0e-3  # overlap / a of the lattice contacts
Q6_SC = math.sqrt(2.0) / 4.0  # 0.35355
Q6_FCC = 0.574524

REQUIRED = (
    "phi z z_star x0 x2 z_2star H H_per_dof Z_1_3 Z_2 Z_5_3 Zt_5_3 mobilized_fraction pressure kappa n series "
    "seed dz2_star n_sliding fabric_anisotropy Q6 q6_local x_k stress"
).split()


# ---------------------------------------------------------------------------
# hand-made packings
# ---------------------------------------------------------------------------


def make_packing(pos: np.ndarray, L: np.ndarray, mu: float = 0.3, skin: float = 0.05 * A) -> Packing:
    """A Packing with its pair list and contact history set up by hand (no dynamics)."""
    p = Packing(pos=np.mod(pos, L), radius=np.full(len(pos), A / 2), L=np.asarray(L, float), law=ContactLaw(mu=mu))
    pi, pj = build_pairs(p.pos, p.radius, p.L, skin)
    p.pair_i, p.pair_j = pi, pj
    p.tangential = np.zeros((pi.shape[0], 3))
    d = np.linalg.norm(p.branch_vectors(pi.astype(np.int64), pj.astype(np.int64)), axis=1)
    p.h_prev = np.maximum(A - d, 0.0)
    return p


def orthorhombic(m: int, spacing: tuple[float, float, float], mu: float = 0.3) -> Packing:
    """m³ grains on a rectangular lattice with the given spacings (m)."""
    g = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), axis=-1).reshape(-1, 3).astype(float)
    s = np.asarray(spacing)
    return make_packing(g * s, m * s, mu=mu)


def simple_cubic(m: int = 5, delta: float = DELTA, mu: float = 0.3) -> Packing:
    s = A * (1 - delta)
    return orthorhombic(m, (s, s, s), mu)


def fcc(m: int = 3, delta: float = DELTA, mu: float = 0.3) -> Packing:
    c = math.sqrt(2.0) * A * (1 - delta)
    basis = np.array([[0, 0, 0], [0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]])
    g = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), axis=-1).reshape(-1, 1, 3)
    pos = ((g + basis[None]) * c).reshape(-1, 3)
    return make_packing(pos, np.full(3, m * c), mu=mu)


def remove_grain(p: Packing, k: int) -> Packing:
    keep = np.arange(p.n) != k
    return make_packing(p.pos[keep], p.L, mu=p.law.mu)


def hertz_N(delta: float) -> float:
    return float(hertz_force(delta * A, A / 4, GLASS.E_tilde))


# ---------------------------------------------------------------------------
# lattices
# ---------------------------------------------------------------------------


def test_simple_cubic_record():
    p = simple_cubic()
    p.seed = 7
    r = analyse(p, series="SC")
    n = p.n
    assert r["n"] == n == 125
    assert r["z"] == pytest.approx(6.0) and r["z_all"] == pytest.approx(6.0)
    assert r["x0"] == 0.0 and r["z_star"] == pytest.approx(6.0)
    assert r["x_k"][6] == pytest.approx(1.0) and sum(r["x_k"]) == pytest.approx(1.0)
    assert r["x2"] == 0.0 and r["z_2star"] == pytest.approx(6.0)
    assert r["H"] == pytest.approx(1.5 * n * (6 - 4))  # eq. 21
    assert r["H_per_dof"] == pytest.approx(0.5)
    assert r["dz2_star"] == pytest.approx(0.0, abs=1e-12)
    for key in ("Z_1_3", "Z_2", "Z_5_3", "Zt_5_3"):
        assert r[key] == pytest.approx(1.0, rel=1e-12)
    assert np.allclose(r["fabric"], np.eye(3) / 3, atol=1e-12)
    assert r["fabric_anisotropy"] < 1e-12
    assert r["Q6"] == pytest.approx(Q6_SC, rel=1e-9)
    assert r["q6_local"] == pytest.approx(Q6_SC, rel=1e-9)
    # eq. 1 on the lattice: one contact per axis per grain, σ_aa = N / s²
    s = A * (1 - DELTA)
    P = hertz_N(DELTA) / s**2
    assert r["pressure"] == pytest.approx(P, rel=1e-9)
    assert np.allclose(r["stress"], P * np.eye(3), rtol=1e-9, atol=1e-9 * P)
    assert r["kappa"] == pytest.approx(GLASS.kappa(P))
    assert r["phi"] == pytest.approx(math.pi / 6 / (1 - DELTA) ** 3)
    assert r["mobilized_fraction"] == 0.0 and r["n_sliding"] == 0
    assert r["series"] == "SC" and r["seed"] == 7


def test_record_is_strict_json_with_documented_keys():
    r = analyse(simple_cubic())
    assert list(r) == RECORD_KEYS
    assert set(REQUIRED) <= set(r)
    back = json.loads(json.dumps(r, allow_nan=False))
    assert back == r

    def plain(v):
        if isinstance(v, list):
            return all(plain(x) for x in v)
        return v is None or type(v) in (float, int, str, bool)

    assert all(plain(v) for v in r.values())


def test_fcc():
    p = fcc()
    r = analyse(p)
    assert r["n"] == 108
    assert r["z"] == pytest.approx(12.0) and r["x0"] == 0.0
    assert r["H"] == pytest.approx(1.5 * p.n * 8)
    assert r["fabric_anisotropy"] < 1e-12
    assert r["Q6"] == pytest.approx(Q6_FCC, rel=1e-5)
    assert r["q6_local"] == pytest.approx(Q6_FCC, rel=1e-5)
    assert r["phi"] == pytest.approx(math.pi / (3 * math.sqrt(2)) / (1 - DELTA) ** 3)


def test_frictionless_rule_and_H():
    p = simple_cubic(mu=0.0)
    r = analyse(p)
    assert r["frictional"] is False and r["x0"] == 0.0  # 6 >= 4 contacts
    assert r["H"] == pytest.approx(0.0, abs=1e-9)  # z* = 6 is isostatic without friction
    assert r["H_frictionless"] == pytest.approx(0.5 * p.n * (6 - 6), abs=1e-9)
    assert r["mobilized_fraction"] is None and r["mean_mobilization"] is None and r["n_sliding"] == 0
    assert r["H_frictional"] == pytest.approx(3.0 * p.n)  # the frictional count is still reported


# ---------------------------------------------------------------------------
# rattlers, chains, cascades, x_k, z**, H by direct counting
# ---------------------------------------------------------------------------


def chain_lattice(m: int = 5) -> Packing:
    """Lines of touching grains along x; lines 2% apart in y and z (no contact)."""
    return orthorhombic(m, (A * (1 - DELTA), 1.02 * A, 1.02 * A))


def H_by_count(r: dict, frictional: bool) -> float:
    """Force indeterminacy by counting unknowns and equations on the backbone."""
    n_b = r["n"] - r["n_rattlers"]
    Nc = r["n_backbone_contacts"]
    n2 = round(r["x2"] * r["n"])
    return 3 * Nc - 6 * n_b + n2 if frictional else Nc - 3 * n_b


def test_closed_chains_are_divalent_backbone():
    p = chain_lattice()
    r = analyse(p)
    assert r["x0"] == 0.0 and r["z"] == pytest.approx(2.0)
    assert r["x2"] == pytest.approx(1.0)
    assert r["z_2star"] == pytest.approx(2.0 + 2.0 / 3.0)
    assert r["H"] == pytest.approx(H_by_count(r, True)) == pytest.approx(-2.0 * p.n)
    assert r["fabric_anisotropy"] == pytest.approx(math.sqrt(6) / 3)  # all normals along x
    # frictionless rule: nobody has 4 contacts, everything rattles
    r0 = analyse(p, frictional=False)
    assert r0["x0"] == 1.0 and r0["z"] == 0.0 and r0["z_star"] is None and r0["Z_2"] is None


def test_broken_chain_cascades():
    m = 5
    p = remove_grain(chain_lattice(m), 0)  # opens the line through grain 0 (m - 1 grains left in it)
    c = p.contacts()
    ratt = rattlers(c, p.n, frictional=True)
    line = np.all(np.abs(p.pos[:, 1:]) < 0.1 * A, axis=1)  # the broken line: y = z = 0
    assert line.sum() == m - 1
    assert np.array_equal(ratt, line)  # only the two ends have 1 contact; the rest falls in cascade
    r = analyse(p)
    assert r["x0"] == pytest.approx((m - 1) / p.n)
    assert r["z"] == pytest.approx(2 * (p.n - (m - 1)) / p.n)
    assert r["z_star"] == pytest.approx(2.0)
    assert r["H"] == pytest.approx(H_by_count(r, True))
    # the chain's own contacts are force-carrying but not backbone
    assert r["z_all"] > r["z"]
    assert len(backbone_contacts(c, ratt)) == r["n_backbone_contacts"]
    # z(0+) = z*: only non-rattler neighbours are counted
    zh = gap_coordination(p, [1e-6, 0.03], ratt)
    assert zh[0] == pytest.approx(r["z_star"])
    # at h = 3 % the side lines (1.02 a) count too: 375 lattice pairs minus the 25 that touch the broken line
    assert zh[1] == pytest.approx(2 * 350 / (p.n - (m - 1)))


def test_contact_network_of_a_broken_chain_lattice():
    m = 5
    p = remove_grain(chain_lattice(m), 0)
    net = ContactNetwork.of(p)
    c = p.contacts()
    assert net.frictional and net.force_tol == 0.0 and net.n == p.n
    assert np.array_equal(net.rattlers, rattlers(c, p.n, frictional=True))
    # the backbone: the contacts between two non-rattlers, each counted on both of its grains
    b = net.backbone
    assert len(b) == len(backbone_contacts(c, net.rattlers)) and not (net.rattlers[b.i] | net.rattlers[b.j]).any()
    assert net.counts.sum() == 2 * len(b) and not net.counts[net.rattlers].any()
    assert net.n_backbone + net.n_rattlers == p.n == net.n_backbone + m - 1
    assert np.array_equal(net.grain_index[net.grains], np.arange(net.n_backbone))
    assert np.all(net.grain_index[net.rattlers] == -1)
    # every grain of an intact chain has 2 contacts: all backbone grains are divalent (x2 = 1 - x0)
    assert np.array_equal(net.divalent, net.grains)
    r = analyse(p, network=net)
    assert r["x2"] == len(net.divalent) / p.n and r["n_rattlers"] == net.n_rattlers
    # the record is the one analyse builds for itself
    assert r == analyse(p)
    # the network is shared by every stage, so it cannot be changed
    with pytest.raises(ValueError, match="read-only"):
        net.rattlers[0] = True
    with pytest.raises(ValueError, match="read-only"):
        net.backbone.N[0] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        net.frictional = False
    # it must be this packing's, built with the rule and force threshold asked for
    with pytest.raises(ParameterError, match="frictional = True"):
        analyse(p, network=net, frictional=False)
    with pytest.raises(ParameterError, match="force_tol"):
        analyse(p, network=net, force_tol=1.0)
    with pytest.raises(ParameterError, match="grains"):
        analyse(simple_cubic(), network=net)
    with pytest.raises(ParameterError, match="not a ContactNetwork"):
        analyse(p, network=c)
    with pytest.raises(ParameterError, match="force_tol"):
        ContactNetwork.of(p, force_tol=-1.0)
    # a force threshold: the carrying contacts are a subset, the record follows the network's threshold
    N = hertz_N(DELTA)
    strong = ContactNetwork.of(p, force_tol=2 * N)
    assert len(strong.carrying) == 0 < len(strong.contacts) and strong.n_rattlers == p.n
    assert analyse(p, network=strong) == analyse(p, force_tol=2 * N)


def test_frictionless_cascade_strips_a_square_layer():
    m = 5
    layers = orthorhombic(m, (A * (1 - DELTA), A * (1 - DELTA), 1.02 * A), mu=0.0)  # square layers, 4 contacts
    assert analyse(layers)["x0"] == 0.0
    p = remove_grain(layers, 0)
    r = analyse(p)
    layer = np.abs(p.pos[:, 2]) < 0.1 * A
    assert np.array_equal(rattlers(p.contacts(), p.n, frictional=False), layer)
    assert r["x0"] == pytest.approx((m * m - 1) / p.n)
    assert r["z_star"] == pytest.approx(4.0)
    assert r["H"] == pytest.approx(H_by_count(r, False))
    # the frictional rule keeps the layer (every grain still has >= 2 contacts)
    assert analyse(p, frictional=True)["x0"] == 0.0


def test_force_tol_discards_weak_contacts():
    p = simple_cubic()
    N = hertz_N(DELTA)
    r = analyse(p, force_tol=2 * N)
    assert r["x0"] == 1.0 and r["n_contacts"] == 0


def test_z2star_and_H_formulas():
    # eq. 20: z** - z* = 2 x2 / (3 (1 - x0))
    assert z_2star(4.0, 0.06, 0.2) == pytest.approx(4.0 + 0.12 / 2.4)
    # eq. 21 with the Z numbers of §III: x0 = 0.184, x2 = 0.068, H/[6n(1-x0)] = 0.03
    n, x0, x2 = 4000, 0.184, 0.068
    zs = 4.0 + 4 * 0.03 - 2 * x2 / (3 * (1 - x0))
    H = force_indeterminacy(n, x0, zs, x2, frictional=True)
    assert H / (6 * n * (1 - x0)) == pytest.approx(0.03)
    assert force_indeterminacy(n, x0, 6.5, frictional=False) == pytest.approx(0.5 * n * (1 - x0) * 0.5)


def test_dz2_star_of_known_distribution():
    # 10 % rattlers, backbone grains equally split among k = 2, 3, 4: z* = 3, Δz*² = 2/3
    assert dz2_star(np.array([0.1, 0.0, 0.3, 0.3, 0.3])) == pytest.approx(2.0 / 3.0)
    # two values k = 4 and 6 in proportions 3:1 -> z* = 4.5, variance = 0.75
    assert dz2_star(np.array([0.2, 0, 0, 0, 0.6, 0, 0.2])) == pytest.approx(0.75)
    assert math.isnan(dz2_star(np.array([1.0])))


# ---------------------------------------------------------------------------
# force moments (eqs. 17–18)
# ---------------------------------------------------------------------------


def test_reduced_moments_two_values():
    f, N1, N2 = 0.25, 1.0, 3.0
    N = np.array([N1] * 1 + [N2] * 3)
    mean = f * N1 + (1 - f) * N2
    for a in (1 / 3, 2.0, 5 / 3):
        assert reduced_moment(N, a) == pytest.approx((f * N1**a + (1 - f) * N2**a) / mean**a)
    assert reduced_moment(N, 1.0) == pytest.approx(1.0)
    # scale invariance
    assert reduced_moment(7.5 * N, 2.0) == pytest.approx(reduced_moment(N, 2.0))
    # Z̃ with the same |T|/N everywhere: Z(5/3) (1 + 5 r² / (6 α_T))
    r, aT = 0.2, GLASS.alpha_T
    assert reduced_moment_tilde(N, r * N, aT) == pytest.approx(reduced_moment(N, 5 / 3) * (1 + 5 * r * r / (6 * aT)))
    assert math.isnan(reduced_moment(np.zeros(0), 2.0))


def test_reduced_moments_jensen_bounds():
    rng = np.random.default_rng(3)
    N = rng.exponential(size=2000)
    assert reduced_moment(N, 2.0) == pytest.approx(2.0, rel=0.15)  # exponential: <N²>/<N>² = 2
    assert reduced_moment(N, 1 / 3) < 1.0 < reduced_moment(N, 5 / 3) < reduced_moment(N, 2.0)


def test_moments_from_lattice_with_two_force_levels():
    # contacts along x overlap 1e-3 a, along y and z 3e-3 a: 1/3 of forces N1, 2/3 N2
    d1, d2 = 1e-3, 3e-3
    p = orthorhombic(5, (A * (1 - d1), A * (1 - d2), A * (1 - d2)))
    r = analyse(p)
    N1, N2 = hertz_N(d1), hertz_N(d2)
    mean = (N1 + 2 * N2) / 3
    for key, a in (("Z_1_3", 1 / 3), ("Z_2", 2.0), ("Z_5_3", 5 / 3)):
        assert r[key] == pytest.approx((N1**a + 2 * N2**a) / 3 / mean**a, rel=1e-9)
    assert r["mean_N"] == pytest.approx(mean)
    x, pdf, over = force_pdf(p.contacts().N, bins=60, x_max=6.0)
    assert over == 0.0 and np.sum(pdf) * (x[1] - x[0]) == pytest.approx(1.0)
    assert x[np.argmax(pdf)] == pytest.approx(N2 / mean, abs=0.05)


# ---------------------------------------------------------------------------
# friction mobilization
# ---------------------------------------------------------------------------


def with_tangential(p: Packing, fractions: np.ndarray) -> Packing:
    """Set |T| = f μ N (f cycling through ``fractions``) perpendicular to each contact normal."""
    i, j = p.pair_i.astype(np.int64), p.pair_j.astype(np.int64)
    b = p.branch_vectors(i, j)
    nrm = b / np.linalg.norm(b, axis=1)[:, None]
    t = np.cross(nrm, np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0))
    t /= np.linalg.norm(t, axis=1)[:, None]
    N = hertz_force(p.h_prev, A / 4, GLASS.E_tilde)
    f = np.resize(np.asarray(fractions, float), i.shape[0])
    mu = p.law.mu if math.isfinite(p.law.mu) else 0.3
    p.tangential = t * (f * mu * N)[:, None]
    return p


def test_mobilization_histogram_and_sliding():
    p = with_tangential(simple_cubic(), [0.52, 0.995, 1.0, 0.27])
    c = p.contacts()
    f = np.resize([0.52, 0.995, 1.0, 0.27], len(p.pair_i))[p.h_prev > 0]
    assert mobilized_fraction(c, 0.3) == pytest.approx(np.mean(f > 0.99))
    assert sliding_count(c, 0.3) == np.count_nonzero(f == 1.0) > 0
    edges, hist = mobilization_histogram(c, 0.3, bins=20)
    assert hist.sum() == pytest.approx(1.0)
    assert hist[-1] == pytest.approx(np.mean(f > 0.95))
    assert hist[10] == pytest.approx(np.mean(f == 0.52))
    r = analyse(p)
    assert r["n_sliding"] == sliding_count(c, 0.3) and r["n_sliding_all"] == r["n_sliding"]
    assert r["mean_mobilization"] == pytest.approx(f.mean())
    # Z̃(5/3) > Z(5/3) when there is tangential force, by the r_TN² term of eq. 18
    rtn = 0.3 * f
    assert r["Zt_5_3"] == pytest.approx(np.mean(1 + 5 * rtn**2 / (6 * GLASS.alpha_T)), rel=1e-9)
    # just below the cap is not sliding
    p2 = with_tangential(simple_cubic(), [1 - 1e-6])
    assert sliding_count(p2.contacts(), 0.3) == 0


def test_mobilization_infinite_and_zero_friction():
    p = with_tangential(simple_cubic(mu=math.inf), [0.7])
    r = analyse(p)
    assert r["mobilized_fraction"] == 0.0 and r["n_sliding"] == 0 and r["mu"] is None
    assert r["mobilization_hist"][0] == pytest.approx(1.0)
    c = p.contacts()
    assert math.isnan(mobilized_fraction(c, 0.0)) and sliding_count(c, 0.0) == 0
    assert np.all(np.isnan(mobilization_histogram(c, 0.0)[1]))
    with pytest.raises(ParameterError, match="mu"):
        mobilized_fraction(c, -0.1)


# ---------------------------------------------------------------------------
# z(h), fabric, Q6
# ---------------------------------------------------------------------------


def test_gap_coordination_simple_cubic_shells():
    p = simple_cubic()
    zh = gap_coordination(p, [1e-6, 0.01, 0.5, 0.8])
    # shells at s, √2 s, √3 s, 2 s with s = a (1 - 1e-3): 6, +12, +8
    assert zh.tolist() == pytest.approx([6, 6, 18, 26])
    r = analyse(p)
    assert r["zh_z"][0] == pytest.approx(r["z_star"])
    assert np.all(np.diff(r["zh_z"]) >= 0)
    with pytest.raises(ParameterError, match="cutoff"):
        gap_coordination(p, [2.0])  # beyond half the cell
    with pytest.raises(ParameterError, match="h ="):
        gap_coordination(p, [-0.1])


def test_fabric_tensor_is_invariant_and_traceless_deviator():
    c = fcc().contacts()
    F = fabric_tensor(c)
    assert np.trace(F) == pytest.approx(1.0) and np.allclose(F, F.T)
    assert fabric_anisotropy(np.diag([1.0, 0.0, 0.0])) == pytest.approx(math.sqrt(6) / 3)
    assert fabric_anisotropy(np.eye(3) / 3) == pytest.approx(0.0)


def test_steinhardt_rotation_invariant():
    # the 12 FCC bond directions, randomly rotated: Q6 is rotation invariant
    d = np.array([[1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1], [0, 1, 1], [0, 1, -1]], float)
    d = np.vstack([d, -d])
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    bonds = d @ q.T
    zero = np.zeros(12, np.int64)
    Q, q_loc = steinhardt(bonds, zero, np.arange(1, 13), 13, l=6)
    assert Q == pytest.approx(Q6_FCC, rel=1e-5)
    assert q_loc[0] == pytest.approx(Q6_FCC, rel=1e-5)  # the centre grain sees the whole shell
    assert np.allclose(q_loc[1:], 1.0)  # a single bond has q_l = 1
    Q4, _ = steinhardt(bonds, zero, np.arange(1, 13), 13, l=4)
    assert Q4 == pytest.approx(0.190941, rel=1e-4)


def test_q6_of_random_points_is_small():
    rng = np.random.default_rng(0)
    L = np.full(3, 8 * A)
    p = Packing(pos=rng.uniform(0, 8 * A, size=(600, 3)), radius=np.full(600, A / 2), L=L)
    Q, q = bond_order(p, 6, 1.2)
    assert Q < 0.1
    assert 0.3 < q < 0.8  # few bonds per grain: local q6 is large even without order


def test_empty_packing_is_clean():
    rng = np.random.default_rng(2)
    p = Packing(pos=rng.uniform(0, 10 * A, size=(50, 3)) * [1, 1, 1], radius=np.full(50, 0.1 * A), L=np.full(3, 10 * A))
    r = analyse(p)
    assert r["z"] == 0.0 and r["x0"] == 1.0 and r["z_star"] is None and r["n_contacts"] == 0
    assert r["pressure"] == 0.0 and r["kappa"] is None and r["mobilized_fraction"] is None
    json.dumps(r, allow_nan=False)


def test_bad_input():
    p = simple_cubic()
    with pytest.raises(ParameterError, match="force_tol"):
        analyse(p, force_tol=-1.0)
    with pytest.raises(ParameterError, match="mobilization_threshold"):
        analyse(p, mobilization_threshold=1.5)
    with pytest.raises(ParameterError, match="x_max"):
        force_pdf(np.ones(3), x_max=0.0)
