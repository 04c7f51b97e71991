"""Stiffness-matrix moduli (§II B–C, §IV, App. A–D) against exact results and invariants."""

from __future__ import annotations

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
import scipy.sparse as sp

from beadpack.core.errors import NotEquilibrated, ParameterError, SingularBackbone
from beadpack.core.material import GLASS
from beadpack.elastic import solvers
from beadpack.elastic.amg import HAVE_PYAMG
from beadpack.elastic.assembly import _galerkin, assemble
from beadpack.elastic.corrections import _FullSolve
from beadpack.elastic.moduli import MODULI_CRITERIA, moduli
from beadpack.elastic.nullspace import _mechanism_check, _reduce
from beadpack.elastic.options import SolverOptions, StiffnessModel
from beadpack.elastic.solvers import HAVE_CHOLMOD, _make_solver
from beadpack.elastic.spectrum import spectrum
from beadpack.elastic.stiffness import _block_diag, _tangent_frame, strain_map
from beadpack.elastic.tensors import rotate_voigt_stiffness
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.hertz import hertz_force, hertz_stiffness
from beadpack.engine.network import ContactNetwork
from beadpack.protocols.lattice import _newton_polish, add_tangential_self_stress, fcc, relaxed_random, simple_cubic

SOLVERS = ["cg"] + (["amg"] if HAVE_PYAMG else []) + (["cholmod"] if HAVE_CHOLMOD else [])
A00 = StiffnessModel(frictionless=True)
#: relative accuracy of Δ² (not variational) by solver, with a margin of 50–1000 over what the floppy-mode
#: state gives against CHOLMOD: CHOLMOD round-off (1e-15), CG stops at a 1e-9 residual (Δ² to 1e-9),
#: AMG-CG at 1e-6 (Δ² to 2e-7)
SOLVER_ACCURACY = {"cholmod": 1e-12, "cg": 1e-7, "amg": 1e-5}


def lattice_stiffnesses(p):
    """K_N, K_T and the centre distance d = a - h actually used in G (eq. 3–4)."""
    a = p.diameter
    h = p.meta["overlap"]
    KN = float(hertz_stiffness(h, 0.25 * a, p.material.E_tilde))  # Ẽ √(R* h), R* = a/4 (eq. 3)
    return KN, p.material.alpha_T * KN, a - h


# ---------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def rand0():
    """Frictionless-relaxed random packing (friction not mobilised: the A0 situation), non-cubic cell."""
    return relaxed_random(150, 0.66, seed=11, L_ratio=(1.0, 1.15, 0.9))


@pytest.fixture(scope="module")
def rand_t(rand0):
    """Same state with a self-balanced tangential force set (friction mobilised, still equilibrated)."""
    return add_tangential_self_stress(rand0, mobilisation=0.8, seed=3)


@pytest.fixture(scope="module")
def two_contact(rand_t):
    """One grain shrunk until it keeps exactly 2 (non-antipodal) contacts: a floppy mode. Not equilibrated."""
    p = rand_t.copy()
    c = p.contacts()
    cnt = np.bincount(c.i, minlength=p.n) + np.bincount(c.j, minlength=p.n)
    g = int(np.argmax(cnt))
    mine = (c.i == g) | (c.j == g)
    h = np.sort(c.overlap[mine])[::-1]
    p.radius = p.radius.copy()
    p.radius[g] -= 0.5 * (h[1] + h[2])
    return p, g


# ---------------------------------------------------------------- lattices (acceptance 1)


@pytest.mark.parametrize("pressure", [1e4, 1e6, 1e8])
@pytest.mark.parametrize("solver", SOLVERS)
def test_simple_cubic_moduli(pressure, solver):
    # SC, spacing d: C11 = K_N/d, C12 = 0, C44 = K_T/(2d) (engineering shear); affine, no rotation
    p = simple_cubic(3, pressure)
    KN, KT, d = lattice_stiffnesses(p)
    r = moduli(p, solver=SolverOptions(method=solver), strict=True)
    C = r.C
    for a in range(3):
        assert C[a, a] == pytest.approx(KN / d, rel=1e-8)
        assert C[a + 3, a + 3] == pytest.approx(KT / (2 * d), rel=1e-8)
    off = C - np.diag(np.diag(C))
    assert np.abs(off).max() < 1e-10 * C[0, 0]
    e = r.estimates
    # affine lattice: Voigt, spin-Voigt and B all coincide with the exact values
    assert np.allclose(e.C_voigt, C, rtol=0, atol=1e-9 * C[0, 0])
    assert np.allclose(e.C_voigt_spin, C, rtol=0, atol=1e-9 * C[0, 0])
    assert r.B == pytest.approx(KN / (3 * d), rel=1e-8)
    # proportional trial forces are exact here: the Reuss bound is attained
    assert e.B_reuss == pytest.approx(r.B, rel=1e-8)
    assert r.Delta2_iso < 1e-16 and r.Delta2_dev < 1e-16
    assert r.n_floppy == 0 and r.n_backbone == p.n


@pytest.mark.parametrize("pressure", [1e4, 1e7])
@pytest.mark.parametrize("solver", SOLVERS)
def test_fcc_moduli(pressure, solver):
    # FCC, nearest-neighbour distance d:
    # C11 = √2 (K_N + K_T)/d, C12 = (K_N − K_T)/(√2 d), C44 = (K_N + K_T)/(√2 d)
    p = fcc(3, pressure)
    KN, KT, d = lattice_stiffnesses(p)
    r = moduli(p, solver=SolverOptions(method=solver), strict=True)
    C = r.C
    s2 = math.sqrt(2.0)
    for a in range(3):
        assert C[a, a] == pytest.approx(s2 * (KN + KT) / d, rel=1e-8)
        assert C[a + 3, a + 3] == pytest.approx((KN + KT) / (s2 * d), rel=1e-8)
        assert C[a, (a + 1) % 3] == pytest.approx((KN - KT) / (s2 * d), rel=1e-8)
    assert np.abs(C[:3, 3:]).max() < 1e-10 * C[0, 0]
    assert r.B == pytest.approx(2 * s2 * KN / (3 * d), rel=1e-8)
    e = r.estimates
    assert np.allclose(e.C_voigt, C, rtol=0, atol=1e-9 * C[0, 0])
    assert np.allclose(e.C_voigt_spin, C, rtol=0, atol=1e-9 * C[0, 0])
    # G_voigt is the Voigt average (C11 − C12 + 3 C44)/5 = √2 (2 K_N + 3 K_T)/(5 d)
    assert e.G_voigt == pytest.approx(s2 * (2 * KN + 3 * KT) / (5 * d), rel=1e-8)
    assert e.G_voigt_spin == pytest.approx(e.G_voigt, rel=1e-8)
    assert e.B_reuss == pytest.approx(r.B, rel=1e-8)


def test_fcc_frictionless_cauchy():
    # A00: K_T = 0, rotations dropped; central forces on a Bravais lattice obey Cauchy's C12 = C44
    p = fcc(3, 1e6)
    KN, _, d = lattice_stiffnesses(p)
    r = moduli(p, A00)
    C = r.C
    s2 = math.sqrt(2.0)
    assert C[0, 0] == pytest.approx(s2 * KN / d, rel=1e-8)
    assert C[0, 1] == pytest.approx(KN / (s2 * d), rel=1e-8)
    assert C[3, 3] == pytest.approx(C[0, 1], rel=1e-8)
    assert r.n_floppy == 3 * p.n  # every rotation is a free mode without friction


def test_sc_frictionless_is_a_mechanism():
    # frictionless SC: planes slide freely (C44 = 0) -> never a garbage modulus
    for solver in SOLVERS:
        with pytest.raises(SingularBackbone, match="macroscopic mechanism|grains"):
            moduli(simple_cubic(3, 1e5), A00, SolverOptions(method=solver))


def test_sc_even_lattice_gear_modes():
    # with an even number of grains per row, counter-rotating "gear" patterns of the SC lattice are
    # mechanisms of the frictional network (the contacts along the axis only twist); no strain
    # excites them, so they are found, projected out, and C is the lattice's own
    ref = moduli(simple_cubic(3, 1e5))
    for solver in SOLVERS:
        with pytest.warns(RuntimeWarning, match="mechanism"):
            m = moduli(simple_cubic(4, 1e5), solver=SolverOptions(method=solver))
        np.testing.assert_allclose(m.C, ref.C, rtol=0, atol=1e-8 * np.abs(ref.C).max())
        assert m.n_floppy > 0 == ref.n_floppy


# ---------------------------------------------------------------- one network per state, the solver "auto"


def _count_network_builds(monkeypatch) -> dict:
    """Counters on Packing.contacts and on every module-level alias of the rattler function."""
    import sys

    import beadpack.engine.network as netmod
    from beadpack.engine.state import Packing

    calls = {"contacts": 0, "rattlers": 0}
    orig_contacts, orig_rattlers = Packing.contacts, netmod.rattlers

    def contacts(self, *a, **k):
        calls["contacts"] += 1
        return orig_contacts(self, *a, **k)

    def rattlers(*a, **k):
        calls["rattlers"] += 1
        return orig_rattlers(*a, **k)

    monkeypatch.setattr(Packing, "contacts", contacts)
    for mod in list(sys.modules.values()):
        if getattr(mod, "__name__", "").startswith("beadpack"):
            for name, val in list(vars(mod).items()):
                if val is orig_rattlers:
                    monkeypatch.setattr(mod, name, rattlers)
    return calls


def test_one_network_per_moduli_call(rand_t, monkeypatch):
    # the contacts and the rattlers of the state are found once and passed on to the assembly, the
    # imbalance, the statistics and the estimates
    ref = moduli(rand_t, StiffnessModel(receding=True))
    calls = _count_network_builds(monkeypatch)
    r = moduli(rand_t, StiffnessModel(receding=True))
    assert calls == {"contacts": 1, "rattlers": 1}
    # a network built by the caller is used as given: nothing is recomputed, the numbers are the same
    net = ContactNetwork.of(rand_t, frictional=True)
    calls.update(contacts=0, rattlers=0)
    r2 = moduli(rand_t, StiffnessModel(receding=True), network=net)
    assert calls == {"contacts": 0, "rattlers": 0}
    assert np.array_equal(r2.C, ref.C) and np.array_equal(r.C, ref.C)
    assert r2.to_dict()["B_reuss"] == ref.to_dict()["B_reuss"]


@pytest.mark.parametrize(
    "cholmod,pyamg,big,want",
    [
        (True, True, False, "cholmod"),
        (True, True, True, "amg"),
        (True, False, False, "cholmod"),
        (True, False, True, "cholmod"),
        (False, True, False, "cg"),  # without CHOLMOD, the more accurate CG (1e-9) below AMG_MIN_DOF
        (False, True, True, "amg"),
        (False, False, False, "cg"),
        (False, False, True, "cg"),
    ],
)
def test_auto_solver_choice(monkeypatch, cholmod, pyamg, big, want):
    monkeypatch.setattr(solvers, "HAVE_CHOLMOD", cholmod)
    monkeypatch.setattr(solvers, "HAVE_PYAMG", pyamg)
    ndof = solvers.AMG_MIN_DOF if big else solvers.AMG_MIN_DOF - 1
    assert solvers.choose_method(ndof) == want
    # without the rigid-body modes AMG is not possible
    assert solvers.choose_method(ndof, amg_possible=False) == ("cholmod" if cholmod else "cg")
    # a well-coordinated backbone takes AMG from AMG_DENSE_MIN_DOF; a loose one, or a smaller system, does not
    mid, z = solvers.AMG_DENSE_MIN_DOF, solvers.AMG_DENSE_Z_STAR
    assert solvers.choose_method(mid, z_star=z) == ("amg" if pyamg else ("cholmod" if cholmod else "cg"))
    assert solvers.choose_method(mid, z_star=z - 0.01) == solvers.choose_method(mid)
    assert solvers.choose_method(mid - 1, z_star=z) == solvers.choose_method(mid - 1)
    assert solvers.choose_method(mid, z_star=z, amg_possible=False) == ("cholmod" if cholmod else "cg")


def test_auto_solver_in_moduli(rand0, monkeypatch):
    assert moduli(rand0).solver == ("cholmod" if HAVE_CHOLMOD else "cg")
    monkeypatch.setattr(solvers, "HAVE_CHOLMOD", False)  # as if scikit-sparse were not installed
    assert moduli(rand0).solver == "cg"
    with pytest.raises(ParameterError, match="scikit-sparse"):
        moduli(rand0, solver=SolverOptions(method="cholmod"))
    if HAVE_PYAMG:
        # moduli passes the backbone's z* on: a dense state from AMG_DENSE_MIN_DOF, any state from AMG_MIN_DOF
        monkeypatch.setattr(solvers, "AMG_DENSE_MIN_DOF", 10)
        z_star = moduli(rand0).to_dict()["z_star"]
        monkeypatch.setattr(solvers, "AMG_DENSE_Z_STAR", z_star - 0.01)
        assert moduli(rand0).solver == "amg-cg"
        # but not for GMRES's inner solver, applied at every iteration, where a factor is far faster
        assert moduli(rand0, StiffnessModel(geometric=True)).solver == "gmres+cg"  # CHOLMOD is patched away here
        monkeypatch.setattr(solvers, "AMG_DENSE_Z_STAR", z_star + 0.01)
        assert moduli(rand0).solver == "cg"
        monkeypatch.setattr(solvers, "AMG_MIN_DOF", 10)
        assert moduli(rand0).solver == "amg-cg"


# ---------------------------------------------------------------- invariants


def test_null_space_methods_agree(two_contact):
    p, g = two_contact
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sysm = assemble(p)
        assert g in sysm.backbone[sysm.floppy_grain]
        # the floppy mode is an exact null vector of G (rigid rotation about the contact chord)
        v = np.zeros(sysm.ndof)
        k = int(np.flatnonzero(sysm.backbone[sysm.floppy_grain] == g)[0])
        loc = sysm.floppy_grain[k]
        v[6 * loc : 6 * loc + 6] = sysm.floppy_mode[k]
        assert np.abs(sysm.G_u @ v).max() < 1e-12 * p.radius.mean()
        # not a pure spin: the two contacts are not antipodal
        assert np.linalg.norm(sysm.floppy_mode[k, :3]) > 1e-3
        res = {
            (ns, s): moduli(p, solver=SolverOptions(method=s, null_space=ns))
            for ns in ("eliminate", "penalty")
            for s in SOLVERS
        }
    # reference: the most accurate solver present; each pair is held to the tolerance of the less
    # accurate of the two (C is variational: the same 1e-9 for all; Δ² is not, and AMG-CG stops at
    # a 1e-6 residual, CG at 1e-9, CHOLMOD at round-off)
    ref_solver = min(SOLVERS, key=SOLVER_ACCURACY.get)
    ref = res[("eliminate", ref_solver)]
    assert ref.n_floppy >= 1
    for (ns, s), r in res.items():
        assert np.allclose(r.C, ref.C, rtol=0, atol=1e-9 * np.abs(ref.C).max()), (ns, s)
        # the fields are projected off the whole null space, so Δ² is method-independent too
        tol = max(SOLVER_ACCURACY[s], SOLVER_ACCURACY[ref_solver])
        assert r.Delta2_dev == pytest.approx(ref.Delta2_dev, rel=tol), (ns, s)
        assert r.Delta2_iso == pytest.approx(ref.Delta2_iso, rel=tol), (ns, s)


def test_block_assembly_is_exactly_symmetric_and_equals_the_product_of_its_factors(two_contact):
    p, _ = two_contact
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        sysm = assemble(p)
    K = sysm.K_uu
    assert (K != K.T).nnz == 0  # bit for bit, which the Cholesky factor's one triangle relies on
    ref = (sysm.G_u.T @ _block_diag(sysm.k_blocks) @ sysm.G_u).toarray()  # K = ᵀG 𝒦 G, eq. (14)
    assert np.abs(K.toarray() - ref).max() <= 1e-14 * np.abs(ref).max()
    Ke = sysm.G_u.T @ (_block_diag(sysm.k_blocks) @ sysm.G_e)
    assert np.abs(sysm.K_ue - Ke).max() <= 1e-14 * np.abs(Ke).max()
    # the reduction keeps it: Qᵀ K Q by blocks, symmetric bit for bit, equal to the product
    red = _reduce(sysm, "eliminate")
    assert sysm.floppy_grain.size >= 1 and (red.K != red.K.T).nnz == 0
    QKQ = (red.Q.T @ K @ red.Q).toarray()
    assert np.abs(red.K.toarray() - QKQ).max() <= 1e-14 * np.abs(QKQ).max()


def test_galerkin_sums_repeated_pairs_and_a_self_image_like_the_dense_product():
    rng = np.random.default_rng(4)
    # contacts between grains (0,1), (1,0) again, (2,1), (0,2) and a grain against its own image (3,3)
    pi, pj = np.array([0, 1, 2, 0, 3]), np.array([1, 0, 1, 2, 3])
    m, ng, nd = pi.size, 4, 6
    A_i, A_j = rng.standard_normal((m, 3, nd)), rng.standard_normal((m, 3, nd))
    k = rng.standard_normal((m, 3, 3))
    k = k @ np.swapaxes(k, 1, 2)  # symmetric contact stiffnesses
    K = _galerkin(A_i, A_j, k, pi, pj, ng)
    ref = np.zeros((nd * ng, nd * ng))
    for c in range(m):
        G = np.zeros((3, nd * ng))
        G[:, nd * pi[c] : nd * pi[c] + nd] += A_i[c]
        G[:, nd * pj[c] : nd * pj[c] + nd] += A_j[c]
        ref += G.T @ k[c] @ G
    assert (K != K.T).nnz == 0
    assert np.abs(K.toarray() - ref).max() <= 1e-13 * np.abs(ref).max()


@pytest.mark.skipif(not HAVE_CHOLMOD, reason="scikit-sparse not installed")
def test_cholmod_and_cg_agree(rand_t):
    a = moduli(rand_t, solver=SolverOptions(method="cholmod"))
    b = moduli(rand_t, solver=SolverOptions(method="cg"))
    assert a.solver == "cholmod" and b.solver == "cg"
    assert np.allclose(a.C, b.C, rtol=0, atol=1e-8 * np.abs(a.C).max())
    assert a.Delta2_iso == pytest.approx(b.Delta2_iso, rel=1e-6)


@pytest.mark.skipif(not HAVE_PYAMG, reason="pyamg not installed")
@pytest.mark.parametrize("frictionless", [False, True])
def test_amg_and_cg_agree(rand_t, frictionless):
    # the AMG-preconditioned CG (large packings) against block-Jacobi CG, with and without rotations
    a = moduli(rand_t, StiffnessModel(frictionless=frictionless), SolverOptions(method="cg"))
    b = moduli(rand_t, StiffnessModel(frictionless=frictionless), SolverOptions(method="amg"))
    assert b.solver == "amg-cg" and len(b.solver_info["levels"]) >= 2
    assert np.allclose(a.C, b.C, rtol=0, atol=1e-8 * np.abs(a.C).max())
    assert a.Delta2_dev == pytest.approx(b.Delta2_dev, rel=1e-5)
    # far fewer iterations than the one-level preconditioner
    assert max(b.solver_info["iterations"]) < max(a.solver_info["iterations"])


@pytest.mark.skipif(not HAVE_PYAMG, reason="pyamg not installed")
@pytest.mark.parametrize("colouring", [False, True])
def test_amg_cycle_is_a_symmetric_preconditioner_on_every_smoothing_path(rand_t, colouring):
    # CG needs a symmetric positive M: the forward sweeps before the coarse correction and the exact reverse after
    # it make it so on the serial path, on the multicolour path (forced on every level here) and in the
    # eight-column register kernels that padded() right-hand sides take
    from beadpack.elastic.amg import WIDTH, AMGPreconditioner, _Csr, padded
    from beadpack.elastic.nullspace import _near_null

    sysm = assemble(rand_t)
    red = _reduce(sysm, "eliminate")
    pre = AMGPreconditioner(red.K, _near_null(rand_t, sysm, red), red.groups, colouring=colouring, parallel_min_rows=0)
    assert (pre.info["colours"] is not None) == colouring
    n = red.K.shape[0]
    rng = np.random.default_rng(2)
    for k in (3, WIDTH):
        X, Y = rng.standard_normal((n, k)), rng.standard_normal((n, k))
        MX, MY = pre(padded(X))[:, :k], pre(padded(Y))[:, :k]
        assert np.allclose(np.einsum("ij,ij->j", Y, MX), np.einsum("ij,ij->j", X, MY), rtol=1e-10, atol=0)
        assert np.all(np.einsum("ij,ij->j", X, MX) > 0)
    # the register kernels (k = WIDTH, padded) and the generic loop (k = 3 unpadded) sum alike, column by column
    assert np.allclose(pre(padded(X[:, :3]))[:, :3], pre(np.ascontiguousarray(X[:, :3])), rtol=1e-13, atol=0)
    P = rng.standard_normal((n, WIDTH))
    assert np.allclose(_Csr(red.K) @ P, red.K @ P, rtol=0, atol=1e-13 * np.abs(red.K @ P).max())
    assert padded(np.ones((4, 2))).shape == (4, WIDTH) and not padded(np.ones((4, 2)))[:, 2:].any()


@pytest.mark.skipif(not HAVE_PYAMG, reason="pyamg not installed")
def test_rigid_body_modes_are_null_vectors_of_K(rand_t):
    # the AMG coarse spaces: rigid translations and rotations (grains turning with the cluster) of a
    # cluster cost no energy, so K·B vanishes on grains whose contacts all lie inside it
    from beadpack.elastic.amg import rigid_body_modes

    sysm = assemble(rand_t)
    b = sysm.backbone
    B = rigid_body_modes(rand_t.pos[b], rand_t.radius[b], rotations=True)
    KB = sysm.K_uu @ B
    # translations: exact null vectors of the periodic network
    assert np.abs(KB[:, :3]).max() < 1e-10 * np.abs(sysm.K_uu).max()
    # rotations: only the contacts that cross the periodic boundary see a jump
    c = sysm.contacts
    crossing = np.abs(rand_t.pos[c.i] - rand_t.pos[c.j]).max(axis=1) > 0.5 * rand_t.L.min()
    inner = np.ones(b.size, bool)
    inner[sysm.grain_index[c.i[crossing]]] = inner[sysm.grain_index[c.j[crossing]]] = False
    rows = (6 * np.flatnonzero(inner)[:, None] + np.arange(6)).ravel()
    assert inner.sum() > 10
    assert np.abs(KB[rows, 3:]).max() < 1e-8 * np.abs(sysm.K_uu).max() * rand_t.L.max()


def test_translation_invariance(rand_t):
    q = rand_t.copy()
    q.pos = np.mod(q.pos + np.array([0.31, -0.77, 0.45]) * q.L, q.L)
    a = moduli(rand_t)
    b = moduli(q)
    assert np.allclose(a.C, b.C, rtol=0, atol=1e-9 * np.abs(a.C).max())


def test_objectivity_rotation_about_z(rand_t):
    # rotate the (non-cubic, frictional) packing by 90° about z: C must transform as a tensor
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    p = rand_t
    q = p.copy()
    q.L = p.L[[1, 0, 2]].copy()
    q.pos = np.mod(p.pos @ R.T, q.L)
    q.tangential = p.tangential @ R.T
    a = moduli(p)
    b = moduli(q)
    expect = rotate_voigt_stiffness(a.C, R)
    assert not np.allclose(expect, a.C, rtol=1e-3)  # the test is not trivial
    assert np.allclose(b.C, expect, rtol=0, atol=1e-9 * np.abs(a.C).max())


def test_bounds_on_random_packings(rand0, rand_t):
    # B_reuss ≤ B ≤ B_voigt (eq. 27), G ≤ G_voigt_spin ≤ G_voigt (D8), for the frictional matrix and in A00
    for st in (rand0, rand_t):
        for fl in (False, True):
            r = moduli(st, StiffnessModel(frictionless=fl), strict=True)
            e = r.estimates
            assert e.B_reuss <= r.B <= e.B_voigt
            assert r.B <= r.per_direction["B_C"] <= e.B_voigt * (1 + 1e-12)
            assert r.G <= e.G_voigt_spin * (1 + 1e-12)
            assert e.G_voigt_spin <= e.G_voigt * (1 + 1e-12)
            # C ≤ C_voigt in the sense of quadratic forms
            assert np.linalg.eigvalsh(e.C_voigt - r.C).min() > -1e-9 * r.C[0, 0]
    # tangential elasticity stiffens the packing; without it G collapses (§V A)
    a0 = moduli(rand0)
    a00 = moduli(rand0, A00)
    assert a00.B < a0.B and a00.G < 0.5 * a0.G


def test_reuss_bound_exact_contact_sum(rand_t):
    # the complementary energy of Δf = (ΔP/P) f bounds σ̂·S·σ̂ for the actual (slightly anisotropic) σ
    r = moduli(rand_t)
    c = rand_t.contacts()
    sig = np.einsum("ka,kb->ab", c.force, c.branch) / rand_t.volume
    P = np.trace(sig) / 3
    sv = np.array([sig[0, 0], sig[1, 1], sig[2, 2], sig[1, 2], sig[0, 2], sig[0, 1]]) / P
    W = np.sum(c.N**2 / c.K_N) + np.sum(np.sum(c.T**2, axis=1) / c.K_T)
    assert sv @ r.S @ sv <= W / (rand_t.volume * P**2)


def test_isotropic_sample_consistency(rand0):
    r = moduli(rand0)
    pdir = r.per_direction
    # every per-direction value is finite, and the isotropic reading is internally consistent
    assert np.all(np.isfinite(pdir["E_alpha"])) and np.all(pdir["G_dev_pairs"] > 0)
    assert r.E == pytest.approx(9 * r.B * r.G / (3 * r.B + r.G))
    assert r.nu == pytest.approx((3 * r.B - 2 * r.G) / (6 * r.B + 2 * r.G))
    assert r.B_paper_C8 == pytest.approx(r.B + r.pressure / 3)
    assert r.G_paper_C8 == pytest.approx(r.G - r.pressure)
    assert np.allclose(r.C @ r.S, np.eye(6), atol=1e-10)
    assert r.Delta2_dev > r.Delta2_iso > 0  # Fig. 5: fluctuations larger for deviatoric increments
    assert r.VS == pytest.approx(math.sqrt(r.G / (r.phi * GLASS.rho)))


# ---------------------------------------------------------------- bad input


def test_not_equilibrated_warns_and_strict_raises(rand0):
    q = rand0.copy()
    rng = np.random.default_rng(0)
    h = q.contacts().overlap.mean()
    q.pos = np.mod(q.pos + 0.05 * h * rng.standard_normal(q.pos.shape), q.L)
    with pytest.warns(RuntimeWarning, match="not equilibrated: max net force"):
        moduli(q)
    with pytest.raises(NotEquilibrated, match="max net force"):
        moduli(q, strict=True)
    moduli(rand0, strict=True)  # the relaxed state passes


def test_bad_options(rand0):
    # every option is checked when the options object is built: one-line ParameterError naming it
    with pytest.raises(ParameterError, match=r"SolverOptions.method = 'splu' is not one of"):
        SolverOptions(method="splu")
    with pytest.raises(ParameterError, match=r"SolverOptions.null_space = 'pinv'"):
        SolverOptions(null_space="pinv")
    with pytest.raises(ParameterError, match=r"SolverOptions.seed = -1 is outside"):
        SolverOptions(seed=-1)
    with pytest.raises(ParameterError, match=r"StiffnessModel.slip_form = 'x'"):
        StiffnessModel(slip=True, slip_form="x")
    for flag in ("frictionless", "receding", "slip", "sliding", "geometric"):
        with pytest.raises(ParameterError, match=rf"StiffnessModel.{flag} = 'yes' must be true or false"):
            StiffnessModel(**{flag: "yes"})
    with pytest.raises(ParameterError, match="not a SolverOptions"):
        moduli(rand0, solver="cg")
    with pytest.raises(ParameterError, match="not a StiffnessModel"):
        moduli(rand0, {"frictionless": True})
    with pytest.raises(ParameterError, match="not an EquilibriumCriteria"):
        moduli(rand0, criteria=1e-3)
    with pytest.raises(ParameterError, match="strict = 1 must be true or false"):
        moduli(rand0, strict=1)
    # a network of the frictional rule cannot serve the A00 model, nor one of another packing
    with pytest.raises(ParameterError, match="frictional = True.*frictionless"):
        moduli(rand0, A00, network=ContactNetwork.of(rand0, frictional=True))
    with pytest.raises(ParameterError, match="grains"):
        moduli(rand0, network=ContactNetwork.of(fcc(2, 1e5)))


def test_options_record_and_criteria(rand0):
    # the options sub-dict is the model's fields plus the null-space method, nothing else
    r = moduli(rand0, StiffnessModel(slip=True), SolverOptions(method="cg", null_space="penalty"))
    assert r.options == {"frictionless": False, "receding": False, "slip": True, "slip_form": "mu",
                         "sliding": False, "geometric": False, "null_space": "penalty"}  # fmt: skip
    d = r.to_dict()
    assert d["options"] == r.options and d["solver"] == "cg" == r.solver
    # to_dict comes from the dataclass fields: each plain field is a key, per_direction and the
    # estimates are flattened, the displacement fields are never in it
    for f in dataclasses.fields(r):
        if not f.metadata:
            assert f.name in d, f.name
    assert set(r.per_direction) <= set(d) and "displacements" not in d and "receding_corrections" not in d
    assert "C_voigt" not in d and d["B_voigt"] == r.estimates.B_voigt
    # the default criteria are the former eq_tol = 1e-3, on the same quantities
    assert MODULI_CRITERIA.force_tol == MODULI_CRITERIA.torque_tol == 1e-3
    imb = r.imbalance
    tight = EquilibriumCriteria(force_tol=0.5 * imb["force"], torque_tol=1.0)
    with pytest.raises(NotEquilibrated, match="tolerances"):
        moduli(rand0, criteria=tight, strict=True)
    moduli(rand0, criteria=EquilibriumCriteria(force_tol=2 * imb["force"], torque_tol=1.0), strict=True)


# ---------------------------------------------------------------- relaxation check (acceptance 2, frictionless)


def _relaxed_stress(p, eps3, tol=1e-13):
    """Ω'σ'/Ω after a diagonal strain (compression positive), re-relaxed at fixed cell (frictionless)."""
    scale = 1.0 - np.asarray(eps3)
    L = p.L * scale
    pos = _newton_polish(np.mod(p.pos * scale, L), p.radius, L, p.material.E_tilde, tol)
    b = pos[None, :, :] - pos[:, None, :]
    b -= L * np.rint(b / L)
    d = np.linalg.norm(b, axis=2)
    rs = p.radius[:, None] + p.radius[None, :]
    h = np.where(np.triu(np.ones_like(d, bool), 1), rs - d, 0.0)
    i, j = np.nonzero(h > 0)
    rstar = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j])
    N = hertz_force(h[i, j], rstar, p.material.E_tilde)
    f = (N / d[i, j])[:, None] * b[i, j]
    s = np.einsum("ka,kb->ab", f, b[i, j]) / p.volume  # Δ(Ωσ)/Ω0
    return np.array([s[0, 0], s[1, 1], s[2, 2], s[1, 2], s[0, 2], s[0, 1]])


def test_matrix_prediction_matches_relaxation(rand0):
    # A00 moduli vs a nonlinear re-equilibration after a small strain step (central differences).
    # The strain rows carry Δ(Ωσ) (eq. 10), so the measured quantity is Δ(Ω σ)/Ω0.
    eps = 2e-7
    r1 = moduli(rand0, A00)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the fixed-box state is unstable under stress control
        r2 = moduli(rand0, StiffnessModel(frictionless=True, geometric=True))
    dev1 = dev2 = 0.0
    for k in range(3):
        e3 = np.zeros(3)
        e3[k] = eps
        ds = (_relaxed_stress(rand0, e3) - _relaxed_stress(rand0, -e3)) / (2 * eps)
        scale = np.abs(ds).max()
        dev1 = max(dev1, np.abs(r1.C[:, k] - ds).max() / scale)
        dev2 = max(dev2, np.abs(r2.C[:, k] - ds).max() / scale)
    # with K⁽²⁾ (App. B) the predicted tangent is exact; K⁽¹⁾ alone misses the prestress terms, which
    # are large for a frictionless packing this close to isostaticity at κ ≈ 170 (soft modes)
    assert dev2 < 1e-4
    assert dev1 > 10 * dev2


# ---------------------------------------------------------------- geometric stiffness (App. B), finite differences


def _generalized_load(c, radius_i, radius_j, U_i, U_j, eps, KT):
    """ᵀG f at the displaced configuration, forces carried by the contact frame as in the DEM kernel."""
    A = strain_map(c.branch)
    ui, wi = U_i[:, :3], U_i[:, 3:] / radius_i[:, None]
    uj, wj = U_j[:, :3], U_j[:, 3:] / radius_j[:, None]
    r = c.branch + uj - ui - np.einsum("mab,b->ma", A, eps)
    d = np.linalg.norm(r, axis=1)
    n = r / d[:, None]
    rs = radius_i + radius_j
    li, lj = radius_i * d / rs, radius_j * d / rs
    N = hertz_force(rs - d, radius_i * radius_j / rs, GLASS.E_tilde)
    # stored T: projected on the new tangent plane (magnitude kept), turned about n by the mean spin
    T = c.T - np.einsum("ma,ma->m", c.T, n)[:, None] * n
    tn0 = np.linalg.norm(c.T, axis=1)
    tn = np.linalg.norm(T, axis=1)
    T *= np.where(tn > 0, tn0 / np.where(tn > 0, tn, 1), 0)[:, None]
    th = 0.5 * np.einsum("ma,ma->m", wi + wj, n)
    T = T * np.cos(th)[:, None] + np.cross(n, T) * np.sin(th)[:, None]
    # elastic tangential increment from the relative displacement of the contact points
    g = ui - uj + np.einsum("mab,b->ma", A, eps) - np.cross(n, li[:, None] * wi + lj[:, None] * wj)
    gt = g - np.einsum("ma,ma->m", g, n)[:, None] * n
    f = N[:, None] * n + T + KT[:, None] * gt
    Pu_i, Pu_j = f, -f
    Pw_i = (li / radius_i)[:, None] * np.cross(n, f)
    Pw_j = (lj / radius_j)[:, None] * np.cross(n, f)
    Pe = np.einsum("mai,ma->i", strain_map(r), f)
    return Pu_i, Pw_i, Pu_j, Pw_j, Pe


def test_geometric_stiffness_finite_differences(rand_t):
    sysm = assemble(rand_t, StiffnessModel(geometric=True))
    c = sysm.contacts
    nb = sysm.n_backbone
    rng = np.random.default_rng(4)
    a = rand_t.diameter
    h = c.overlap.mean()
    U = 1e-3 * h * rng.standard_normal((nb, 6))
    eps = 1e-3 * h / a * rng.standard_normal(6)
    gi, gj = sysm.grain_index[c.i], sysm.grain_index[c.j]

    def load(s):
        pui, pwi, puj, pwj, pe = _generalized_load(c, c.r_i, c.r_j, s * U[gi], s * U[gj], s * eps, sysm.K_T)
        out = np.zeros((nb, 6))
        for col, (pi, pj) in ((slice(0, 3), (pui, puj)), (slice(3, 6), (pwi, pwj))):
            for k in range(3):
                out[:, col.start + k] = np.bincount(gi, pi[:, k], nb) + np.bincount(gj, pj[:, k], nb)
        return np.concatenate([out.ravel(), pe])

    fd = (load(1.0) - load(-1.0)) / 2.0
    K = sp.bmat([[sysm.K_uu, sp.csr_matrix(sysm.K_ue)], [sp.csr_matrix(sysm.K_eu), sp.csr_matrix(sysm.K_ee)]])
    x = np.concatenate([U.ravel(), eps])
    pred = K @ x
    K1 = assemble(rand_t)
    pred1 = sp.bmat([[K1.K_uu, sp.csr_matrix(K1.K_ue)], [sp.csr_matrix(K1.K_eu), sp.csr_matrix(K1.K_ee)]]) @ x
    err2 = np.abs(pred - fd).max()
    err1 = np.abs(pred1 - fd).max()
    assert err2 < 1e-5 * np.abs(fd).max()
    assert err1 > 30 * err2  # K⁽²⁾ is what closes the gap
    # the non-symmetric solve (GMRES preconditioned by K⁽¹⁾) gives the dense Schur complement
    r = moduli(rand_t, StiffnessModel(geometric=True))
    red = _reduce(sysm, "eliminate")
    Cd = (sysm.K_ee - red.K_eu @ np.linalg.solve(red.K.toarray(), red.K_ue)) / rand_t.volume
    assert np.allclose(r.C, Cd, rtol=0, atol=1e-9 * np.abs(Cd).max())
    assert 1e-5 < np.abs(r.C - moduli(rand_t).C).max() / np.abs(Cd).max() < 0.1


# ---------------------------------------------------------------- App. A options


def test_receding_and_slip_corrections(rand0, rand_t):
    lat = moduli(fcc(2, 1e5), StiffnessModel(receding=True))
    assert lat.receding_corrections["max_abs"] == 0.0  # T = 0: the A1 block is the E block
    r = moduli(rand_t, StiffnessModel(receding=True))
    rc = r.receding_corrections
    assert 0.0 < rc["max_abs"] < 0.01  # App. A: below 1 %
    # A1 only acts on receding contacts: a pure pressure increase recedes few, a decrease many
    s = moduli(rand_t, StiffnessModel(slip=True))
    base = moduli(rand_t)
    assert s.G < base.G and s.B <= base.B * (1 + 1e-12)
    sp_ = moduli(rand_t, StiffnessModel(slip=True, slip_form="printed"))
    assert sp_.G != s.G
    assert moduli(rand0, StiffnessModel(slip=True)).G == pytest.approx(moduli(rand0).G, rel=1e-12)  # T = 0: no slip


def test_receding_first_order_matches_exact(rand_t):
    # A2 is the first-order term: compare with the exact solution of (K + ΔK) U = F for one load direction
    sysm = assemble(rand_t)
    red = _reduce(sysm, "eliminate")
    slv = _make_solver(red.K, red.groups, "cg")
    X = slv.solve(red.K_ue)
    C_om = sysm.K_ee - red.K_ue.T @ X
    fs = _FullSolve(sysm, red, slv, X, C_om)
    sig = -np.array([1.0, 1.0, 1.0, 0, 0, 0]) / math.sqrt(3)
    b = np.concatenate([np.zeros(fs.nr), sysm.volume * sig])
    U0 = fs(b)
    c = sysm.contacts
    t1, _ = _tangent_frame(c.normal, c.T)
    g = fs.contact_disp(U0[:, None])[:, :, 0]
    rec = np.einsum("ma,ma->m", c.normal, g) < 0
    coef = np.where(rec, np.linalg.norm(c.T, axis=1) / (3 * c.N) * sysm.K_N, 0.0)
    dk = coef[:, None, None] * t1[:, :, None] * c.normal[:, None, :]
    Gf = sp.hstack([sysm.G_u @ red.Q, sp.csr_matrix(sysm.G_e)]).tocsr()
    dK = (Gf.T @ _block_diag(dk) @ Gf).toarray()
    Kf = np.block([[red.K.toarray(), red.K_ue], [red.K_eu, sysm.K_ee]])
    exact = np.linalg.solve(Kf + dK, b)
    first = -fs(dK @ U0)
    d_exact = sig @ (exact - U0)[fs.nr :]
    d_first = sig @ first[fs.nr :]
    assert d_first != 0.0
    assert d_first == pytest.approx(d_exact, rel=0.02)
    r = moduli(rand_t, StiffnessModel(receding=True))
    assert r.receding_corrections["isotropic-"] == pytest.approx(d_first / (sig @ U0[fs.nr :]), rel=1e-6)


def test_sliding_contacts(rand_t):
    # put the most mobilised contact exactly at the Coulomb limit: the A4 loading block applies
    c = rand_t.contacts()
    q = rand_t.copy()
    q.law = ContactLaw(mu=float((np.linalg.norm(c.T, axis=1) / c.N).max()), zeta=0.0)
    base = moduli(q)
    r = moduli(q, StiffnessModel(sliding=True))
    assert r.sliding["n_sliding"] >= 1
    assert sum(r.sliding["n_loading"]) >= 1
    # a sliding contact can only soften the response to the loads that make it slide
    for k in range(6):
        assert r.S[k, k] >= base.S[k, k] * (1 - 1e-12)
    # exact check of one column against a dense solve with the loading block on the active contacts
    sysm = assemble(q)
    red = _reduce(sysm, "eliminate")
    mu = q.law.mu
    cb = sysm.contacts
    idx = np.flatnonzero(np.linalg.norm(cb.T, axis=1) >= mu * cb.N * (1 - 1e-6))
    t1, _ = _tangent_frame(cb.normal, cb.T)
    Gf = sp.hstack([sysm.G_u @ red.Q, sp.csr_matrix(sysm.G_e)]).tocsr()
    Kf = np.block([[red.K.toarray(), red.K_ue], [red.K_eu, sysm.K_ee]])
    nr = red.K.shape[0]
    for k in range(6):
        b = np.zeros(nr + 6)
        b[nr + k] = sysm.volume
        x = np.linalg.solve(Kf, b)
        for _ in range(10):  # same active-set rule as the implementation
            g = (Gf @ x).reshape(-1, 3)
            act = idx[
                cb.K_T[idx] * np.einsum("ma,ma->m", t1[idx], g[idx])
                - mu * cb.K_N[idx] * np.einsum("ma,ma->m", cb.normal[idx], g[idx])
                > 0
            ]
            dk = np.zeros((len(cb), 3, 3))
            dk[act] = (
                t1[act, :, None] * (mu * cb.K_N[act, None] * cb.normal[act] - cb.K_T[act, None] * t1[act])[:, None, :]
            )
            x_new = np.linalg.solve(Kf + (Gf.T @ _block_diag(dk) @ Gf).toarray(), b)
            if np.allclose(x_new, x, rtol=0, atol=1e-14 * np.abs(x).max()):
                break
            x = x_new
        assert np.allclose(r.S[:, k], x[nr:], rtol=1e-7, atol=1e-9 * np.abs(r.S).max())


# ---------------------------------------------------------------- spectrum


def test_spectrum_dense_and_kpm(rand_t):
    dense = spectrum(rand_t, method="dense")
    lam = dense.eigenvalues
    assert lam.min() > -1e-9
    # exactly 3 translations (+ floppy modes) at zero, nothing else below 1e-9 <K_N>
    assert np.sum(lam < 1e-9) == dense.n_null == 3
    kpm = spectrum(rand_t, method="kpm", n_moments=200, n_vectors=20)
    # the two densities agree in the bulk of the spectrum (L1 distance of the histograms)
    w = np.diff(np.concatenate([[0.0], dense.omega + 0.5 * (dense.omega[1] - dense.omega[0])]))
    d = np.interp(dense.omega, kpm.omega, kpm.dos)
    assert np.sum(np.abs(d - dense.dos) * w) < 0.15
    assert kpm.lambda_max == pytest.approx(lam.max(), rel=0.02)
    lat = spectrum(fcc(2, 1e5), threshold=1e-3)
    assert lat.n_soft == 0


def test_to_dict_has_documented_keys(rand_t):
    keys = (
        "B G E nu C S B_paper_C8 G_paper_C8 B_e G_e B_voigt G_voigt B_reuss G_voigt_spin B_lrj G_lrj g_a "
        "Delta2_iso Delta2_dev VP VS b_r g_r n_backbone n_floppy solver seconds"
    ).split()
    d = moduli(rand_t).to_dict()
    for k in keys:
        assert k in d, k
    assert np.array(d["C"]).shape == (6, 6) and np.array(d["S"]).shape == (6, 6)
    json.dumps(d)
    assert d["seconds"] > 0 and d["n_backbone"] <= rand_t.n


def test_unloaded_mechanism_is_deflated_and_a_loaded_one_raises():
    """A null vector that no load excites cannot change C (found and projected out); one the loads see raises."""
    from types import SimpleNamespace

    rng = np.random.default_rng(7)
    n = 24
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    lam = np.linspace(1.0, 3.0, n)
    lam[0] = 0.0  # one exact mechanism, m = Q[:, 0]
    K = (Q * lam) @ Q.T
    m = Q[:, 0]
    pinv = (Q[:, 1:] / lam[1:]) @ Q[:, 1:].T  # a solve that returns the minimum-norm answer

    class Solver:
        def solve(self, b):
            return pinv @ b

    sysm = SimpleNamespace(nd=6, backbone=np.arange(n // 6))
    red = SimpleNamespace(Q=sp.identity(n, format="csr"))
    z = rng.standard_normal(n)
    loads = Q[:, 1:7] @ rng.standard_normal((6, 6))  # orthogonal to m
    found: list = []
    _mechanism_check(K, Solver(), pinv @ (K @ z), z, sysm, red, 1.0, loads, found)
    assert len(found) == 1 and abs(abs(found[0] @ m) - 1.0) < 1e-10
    # the same check passes once the mechanism is known
    z2 = rng.standard_normal(n)
    assert _mechanism_check(K, Solver(), pinv @ (K @ z2), z2, sysm, red, 1.0, loads, found) < 1e-10
    # a load with a component along the mechanism: a singular backbone
    with pytest.raises(SingularBackbone, match="coupling to the loads"):
        _mechanism_check(K, Solver(), pinv @ (K @ z), z, sysm, red, 1.0, loads + 0.1 * m[:, None], [])


@pytest.mark.skipif(not HAVE_CHOLMOD, reason="scikit-sparse not installed")
def test_gmres_preconditioned_by_a_singular_block_still_solves():
    """The geometric path's K⁽¹⁾ preconditioner may hold a floppy mode that K⁽²⁾ stiffens: it is factorised
    with a tiny shift instead of failing, and GMRES on the full matrix solves to its tolerance."""
    from beadpack.elastic.solvers import _GMRESSolver

    n = 60
    lap = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tolil()
    lap[7, :] = 0.0
    lap[:, 7] = 0.0  # DOF 7 carries no K⁽¹⁾ stiffness: a null mode of the preconditioner
    pre = sp.csr_matrix(lap)
    K = (pre + sp.diags(np.linspace(1e-3, 2e-3, n)) + 1e-4 * sp.random(n, n, 0.05, random_state=1)).tocsr()
    groups = np.arange(n) // 3
    with pytest.raises(Exception, match="positive definite"):
        _GMRESSolver(K, groups, "cholmod", pre)
    b = np.random.default_rng(0).standard_normal(n)
    x = _GMRESSolver(K, groups, "cholmod", pre, shift=1e-12).solve(b)
    assert np.linalg.norm(K @ x - b) <= 1e-9 * np.linalg.norm(b)
