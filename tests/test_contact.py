"""Two-sphere tests of the Hertz–Mindlin contact law against the analytic laws."""

import math

import numpy as np
import pytest

from beadpack.core.errors import ParameterError
from beadpack.core.material import GLASS, Material
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.hertz import hertz_force, hertz_stiffness, hertz_stiffness_from_force
from beadpack.engine.pair_kernel import NCOL, Grains, PairList, chunk_bounds, contact_params, pair_forces

A = 1e-3  # diameter
R = 0.5 * A
ET = GLASS.E_tilde
AT = GLASS.alpha_T
BOX = np.array([10 * A, 10 * A, 10 * A])


class Pair:
    """Two spheres and their pair history, driven by hand through the kernel."""

    def __init__(self, h, mu=0.3, zeta=0.0, radii=(R, R)):
        self.radius = np.array(radii, dtype=float)
        self.pos = np.array([[5 * A, 5 * A, 5 * A], [5 * A + self.radius.sum() - h, 5 * A, 5 * A]])
        self.vel = np.zeros((2, 3))
        self.omega = np.zeros((2, 3))
        self.mass = GLASS.rho * 4 / 3 * math.pi * self.radius**3
        self.tang = np.zeros((1, 3))
        self.hprev = np.zeros(1)
        self.out = np.zeros((1, NCOL))
        self.law = contact_params(GLASS, ContactLaw(mu=mu, zeta=zeta))

    def step(self, dt=1e-7):
        inertia = 0.4 * self.mass * self.radius**2
        grains = Grains(self.pos, self.vel, self.omega, self.radius, self.mass, inertia, np.zeros((2, 3)),
                        np.zeros((2, 3)))  # fmt: skip
        pairs = PairList(np.array([0], np.int32), np.array([1], np.int32), np.ones(1, np.int8), self.tang,
                         self.hprev, chunk_bounds(1, 1), self.pos.copy(), BOX, 0.0)  # fmt: skip
        pair_forces(grains, pairs, BOX, np.zeros(3), self.law, dt, self.out, True)
        return self.out[0]

    @property
    def T(self):
        return self.tang[0].copy()


@pytest.mark.parametrize("h", [1e-9, 3e-7, 2e-5, 1e-4])
def test_normal_force_is_hertz(h):
    o = Pair(h).step()
    # the overlap seen by the kernel differs from h only by position round-off
    assert abs(o[11] - h) < 1e-15 * BOX[0]
    h = o[11]
    exact = ET * math.sqrt(A) / 3.0 * h**1.5  # equal spheres, eq. (3) integrated
    assert abs(o[10] - exact) / exact < 1e-12
    assert abs(o[9] - exact) / exact < 1e-12  # no velocity: no viscous part
    # the force on j points from i to j (repulsion)
    assert o[0] > 0 and abs(o[1]) == 0 and abs(o[2]) == 0


def test_unequal_radii_use_effective_radius():
    h = 1e-6
    r1, r2 = 0.3e-3, 0.7e-3
    o = Pair(h, radii=(r1, r2)).step()
    h = o[11]
    rs = r1 * r2 / (r1 + r2)
    exact = 4.0 / 3.0 * (ET / 2) * math.sqrt(rs) * h**1.5
    assert abs(o[10] - exact) / exact < 1e-12


def test_stiffness_formulas_agree():
    h = np.logspace(-9, -4, 7)
    rs = A / 4
    kn = hertz_stiffness(h, rs, ET)
    assert np.allclose(kn, ET * math.sqrt(A) / 2 * np.sqrt(h), rtol=1e-14)
    n = hertz_force(h, rs, ET)
    # eq. (3): K_N = 3^{1/3}/2 Ẽ^{2/3} a^{1/3} N^{1/3}
    eq3 = 3 ** (1 / 3) / 2 * ET ** (2 / 3) * A ** (1 / 3) * n ** (1 / 3)
    assert np.allclose(hertz_stiffness_from_force(n, rs, ET), eq3)
    # numerical derivative of N
    dn = (hertz_force(h * (1 + 1e-6), rs, ET) - hertz_force(h * (1 - 1e-6), rs, ET)) / (2e-6 * h)
    assert np.allclose(dn, kn, rtol=1e-8)


def test_tangential_incremental_law_and_coulomb_cap():
    h = 1e-5
    mu = 0.3
    pr = Pair(h, mu=mu)
    pr.step()
    n_el = pr.out[0, 10]
    kt = AT * ET * math.sqrt(A / 4 * h)
    dt = 1e-7
    vt = 1e-4  # j slides along +y relative to i
    pr.vel[1, 1] = vt
    steps_to_cap = mu * n_el / (kt * vt * dt)
    k_half = int(steps_to_cap / 2)
    for k in range(1, k_half + 1):
        pr.step(dt)
        # dT = -K_T du_T, with du_T = v_t dt (j relative to i)
        expected = -kt * vt * dt * k
        assert abs(pr.T[1] - expected) <= 1e-12 * abs(expected)
        # the contact moved by dt*vt: undo the move so h stays constant
    for _ in range(int(steps_to_cap)):
        pr.step(dt)
    t = np.linalg.norm(pr.T)
    assert abs(t - mu * n_el) / (mu * n_el) < 1e-12
    assert pr.T[1] < 0  # opposes the motion of j
    # further sliding keeps it at the cap
    for _ in range(50):
        pr.step(dt)
    assert abs(np.linalg.norm(pr.T) - mu * n_el) / (mu * n_el) < 1e-12


def test_no_tangential_force_when_frictionless_and_no_cap_when_infinite():
    for mu in (0.0, math.inf):
        pr = Pair(1e-5, mu=mu)
        pr.step()
        pr.vel[1, 2] = 1.0
        for _ in range(200):
            pr.step(1e-7)
        t = np.linalg.norm(pr.T)
        if mu == 0:
            assert t == 0.0
        else:
            kt = AT * ET * math.sqrt(A / 4 * 1e-5)
            assert abs(t - kt * 200 * 1e-7) / t < 1e-12
            assert t > 0.3 * pr.out[0, 10]  # beyond any finite cap


def test_elata_berryman_rescaling_on_unloading():
    h0 = 2e-5
    pr = Pair(h0, mu=0.3)
    pr.step()
    pr.vel[1, 1] = 1e-4
    for _ in range(100):
        pr.step(1e-7)
    pr.vel[:] = 0
    t0 = np.linalg.norm(pr.T)
    # unload in steps by moving j outward: T must follow K_T, T ∝ h^{1/2} = N^{1/3}
    for h in np.linspace(h0, 0.2 * h0, 40)[1:]:
        pr.pos[1, 0] = pr.pos[0, 0] + 2 * R - h
        pr.step(1e-7)
        n_ratio = pr.out[0, 10] / (ET * math.sqrt(A) / 3 * h0**1.5)
        assert abs(np.linalg.norm(pr.T) - t0 * n_ratio ** (1 / 3)) <= 1e-12 * t0
    # reloading does not rescale back up
    t_low = np.linalg.norm(pr.T)
    pr.pos[1, 0] = pr.pos[0, 0] + 2 * R - h0
    pr.step(1e-7)
    assert abs(np.linalg.norm(pr.T) - t_low) <= 1e-12 * t_low


def rotation_error(axis, nsteps=2000):
    """Relative change of |T| when a loaded pair is turned rigidly by 90° about ``axis`` in ``nsteps`` steps.

    Also returns the normal component of T relative to |T| at the end (T must stay tangent).
    """
    h = 2e-5
    pr = Pair(h, mu=math.inf)
    pr.step()
    pr.vel[1, 1] = 1e-4
    pr.vel[1, 2] = -5e-5
    for _ in range(50):
        pr.step(1e-7)
    t0 = np.linalg.norm(pr.T)
    assert t0 > 0
    centre = pr.pos.mean(axis=0)
    x0 = pr.pos - centre
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    total = math.pi / 2
    dt = 1e-6
    w = total / (nsteps * dt)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    for k in range(1, nsteps + 1):
        th = total * k / nsteps
        rot = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
        pr.pos = centre + x0 @ rot.T
        pr.vel = np.cross(w * axis, pr.pos - centre)
        pr.omega[:] = w * axis
        pr.step(dt)
    n = (pr.pos[1] - pr.pos[0]) / np.linalg.norm(pr.pos[1] - pr.pos[0])
    return abs(np.linalg.norm(pr.T) - t0) / t0, abs(pr.T @ n) / t0


@pytest.mark.parametrize("axis", [np.array([0.0, 0.0, 1.0]), np.array([0.3, -0.5, 0.8])])
def test_rigid_rotation_keeps_tangential_magnitude(axis):
    """A loaded pair turned rigidly by 90° in small steps keeps |T| (objectivity) and T stays tangent."""
    err, normal = rotation_error(axis)
    assert err < 1e-9
    assert normal < 1e-9


def test_viscous_damping_and_no_attraction():
    h = 1e-5
    pr = Pair(h, mu=0.3, zeta=0.98)
    pr.step()
    kn = ET * math.sqrt(A / 4 * h)
    mstar = pr.mass[0] / 2
    vn = 1e-3  # j approaching i: dh/dt = vn, vn_rel = -vn
    pr.vel[1, 0] = -vn
    o = pr.step()
    expected = ET * math.sqrt(A) / 3 * h**1.5 + 0.98 * 2 * math.sqrt(mstar * kn) * vn
    assert abs(o[9] - expected) / expected < 1e-12
    pr.vel[1, 0] = +10.0  # separating fast: viscous part would pull
    o = pr.step()
    assert o[9] == 0.0


def test_bad_parameters_are_named():
    with pytest.raises(ParameterError, match="mu"):
        ContactLaw(mu=-0.1)
    with pytest.raises(ParameterError, match="nu"):
        Material(nu=0.5)
    with pytest.raises(ParameterError, match="nu"):
        Material(nu=-1.2)
    with pytest.raises(ParameterError, match="E"):
        Material(E=0)


def test_kernel_twins_equal_the_array_definitions():
    """The jitted scalars of engine.hertz and engine.geometry compute what their numpy definitions do."""
    from beadpack.engine.geometry import min_image, minimum_image
    from beadpack.engine.hertz import hertz_force_1, hertz_force_from_stiffness_1, hertz_stiffness_1

    rs = 0.3e-3 * 0.7e-3 / 1e-3
    for h in np.logspace(-10, -4, 13):
        k = hertz_stiffness_1(h, rs, ET)
        assert k == float(hertz_stiffness(h, rs, ET))  # the same operations
        n = float(hertz_force(h, rs, ET))
        assert abs(hertz_force_1(h, rs, ET) - n) <= 1e-15 * n
        assert abs(hertz_force_from_stiffness_1(k, h) - n) <= 1e-15 * n
    rng = np.random.default_rng(0)
    L = 3.7e-3
    for d in rng.uniform(-1.5 * L, 1.5 * L, 2000):
        assert min_image(d, L) == float(minimum_image(np.array([d]), np.array([L]))[0])


def test_pair_geometry_kernels_equal_their_numpy_forms_bit_for_bit():
    """pair_overlaps and take_rows (Packing.contacts's one pass) give exactly minimum_image, norm, the overlap and
    fancy indexing, for grains inside and outside the cell."""
    from beadpack.engine.geometry import minimum_image, pair_overlaps, take_rows

    rng = np.random.default_rng(3)
    n, m = 300, 2000
    L = np.array([4.1e-3, 3.3e-3, 5.2e-3])
    pos = rng.uniform(-1.2, 2.2, (n, 3)) * L  # also far outside [0, L): the minimum image of any separation
    radius = rng.uniform(0.2e-3, 0.9e-3, n)
    i = rng.integers(0, n, m)
    j = rng.integers(0, n, m)
    b, d, h = pair_overlaps(pos, radius, L, i, j)
    b_ref = minimum_image(pos[j] - pos[i], L)
    d_ref = np.linalg.norm(b_ref, axis=1)
    assert np.array_equal(b, b_ref)
    assert np.array_equal(d, d_ref)
    assert np.array_equal(h, radius[i] + radius[j] - d_ref)
    rows = rng.permutation(m)[: m // 3]
    assert np.array_equal(take_rows(b, rows), b[rows])
    assert take_rows(b, rows[:0]).shape == (0, 3)


def test_pair_sums_equals_bincount_bit_for_bit():
    """The jitted net force sums each grain's pair forces in pair order, as np.bincount does: the same bits, also
    for a strided view of the forces, forces of very different sizes, repeated pairs and no pairs at all."""
    from beadpack.engine.geometry import pair_sums

    rng = np.random.default_rng(5)
    for n, m in [(7, 0), (5, 40), (400, 3000)]:
        i = rng.integers(0, n, m).astype(np.int32)
        j = rng.integers(0, n, m)
        table = rng.standard_normal((m, 7)) * 10.0 ** rng.integers(-9, 9, (m, 1))
        f = table[:, 2:5]
        want = np.stack([np.bincount(j, f[:, a], n) - np.bincount(i, f[:, a], n) for a in range(3)], axis=1)
        got = pair_sums(i, j, f, n)
        assert got.shape == (n, 3)
        assert np.array_equal(got, want)
