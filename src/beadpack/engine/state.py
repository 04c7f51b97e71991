"""The :class:`Packing` state that flows through every beadpack step.

A packing is everything needed to continue a run bit for bit: grain positions,
radii, velocities and spins, the cell and its rate, the Verlet pair list with the
tangential contact history, the last forces, the material, the contact law, the
seed, the step counter and the time step, and the Simulation's adaptive cell
parameters (``integrator``: :class:`beadpack.engine.dynamics.IntegratorState` as
plain data).  Every array is SI.

Contacts are the pairs of the Verlet list that overlap (``overlap > 0``) and carry
a non-zero normal force.  ``contacts()`` returns them as a :class:`Contacts`
record, the input of analysis and elasticity.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from beadpack.core.material import GLASS, Material
from beadpack.engine.contact_law import ContactLaw
from beadpack.engine.geometry import minimum_image, pair_overlaps, take_rows
from beadpack.engine.hertz import hertz_force, hertz_stiffness


@dataclass
class Contacts:
    """Force-carrying contacts of a packing, one row per contact.

    ``i, j`` grain indices (i < j); ``branch`` the vector r_ij from the centre of
    i to the nearest image of j (m); ``normal`` its unit vector; ``overlap`` h (m);
    ``N`` the elastic normal force (N); ``T`` the tangential force vector (N),
    the force i exerts on j being ``N * normal + T``; ``K_N`` and ``K_T`` the
    contact stiffnesses (eqs. 3–4); ``r_i, r_j`` the radii.
    """

    i: np.ndarray
    j: np.ndarray
    branch: np.ndarray
    normal: np.ndarray
    overlap: np.ndarray
    N: np.ndarray
    T: np.ndarray
    K_N: np.ndarray
    K_T: np.ndarray
    r_i: np.ndarray
    r_j: np.ndarray

    def __len__(self) -> int:
        return int(self.i.shape[0])

    def subset(self, mask: np.ndarray) -> Contacts:
        return Contacts(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})

    def loaded(self) -> Contacts:
        """The contacts that carry a normal force (N > 0): this record itself when all of them do (the usual
        case: N = 0 at h > 0 only where h^{3/2} underflows), else a :meth:`subset`."""
        carrying = self.N > 0.0
        return self if carrying.all() else self.subset(carrying)

    @property
    def force(self) -> np.ndarray:
        """Force exerted by i on j, N n + T."""
        return self.N[:, None] * self.normal + self.T


@dataclass
class Packing:
    """State of a periodic packing of spheres in a rectangular cell."""

    pos: np.ndarray  # (n, 3) positions, wrapped into [0, L)
    radius: np.ndarray  # (n,)
    L: np.ndarray  # (3,) cell lengths
    vel: np.ndarray | None = None  # (n, 3) velocities relative to the affine flow
    omega: np.ndarray | None = None  # (n, 3) angular velocities
    L_dot: np.ndarray | None = None  # (3,) dL/dt
    material: Material = GLASS
    law: ContactLaw = field(default_factory=ContactLaw)
    seed: int = 0
    # Verlet list and contact history, aligned with each other
    pair_i: np.ndarray | None = None
    pair_j: np.ndarray | None = None
    tangential: np.ndarray | None = None  # (m, 3) stored tangential force
    h_prev: np.ndarray | None = None  # (m,) overlap at the last update
    nbr_pos: np.ndarray | None = None  # positions at the last list build
    nbr_L: np.ndarray | None = None
    skin: float = 0.0
    # last computed forces (needed for an exact velocity-Verlet restart)
    force: np.ndarray | None = None
    torque: np.ndarray | None = None
    step: int = 0
    time: float = 0.0
    dt: float = 0.0
    # the Simulation's IntegratorState (beadpack.engine.dynamics) as plain data: the adaptive cell
    # parameters an exact restart needs; None until a Simulation has run the packing
    integrator: dict | None = None
    # legacy: the same parameters in states saved before IntegratorState ([M_1..3, ω_1..3, ε̇_max], with
    # meta["_cell_control"]); read once by Simulation, which then clears it
    cell_gain: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    # density scaling of the dynamics (0: true masses): grains lighter than mass_floor times the mass of a
    # grain of the mean diameter move with that mass (dynamic_mass); static states do not depend on it
    mass_floor: float = 0.0

    def __post_init__(self) -> None:
        self.pos = np.ascontiguousarray(self.pos, dtype=np.float64)
        self.radius = np.ascontiguousarray(self.radius, dtype=np.float64)
        self.L = np.ascontiguousarray(self.L, dtype=np.float64)
        n = self.n
        if self.pos.shape != (n, 3):
            raise ValueError(f"pos has shape {self.pos.shape}, expected ({n}, 3)")
        if self.vel is None:
            self.vel = np.zeros((n, 3))
        if self.omega is None:
            self.omega = np.zeros((n, 3))
        if self.L_dot is None:
            self.L_dot = np.zeros(3)
        if self.force is None:
            self.force = np.zeros((n, 3))
        if self.torque is None:
            self.torque = np.zeros((n, 3))
        if self.pair_i is None:
            self.pair_i = np.zeros(0, np.int32)
            self.pair_j = np.zeros(0, np.int32)
            self.tangential = np.zeros((0, 3))
            self.h_prev = np.zeros(0)

    # ------------------------------------------------------------------ basics
    @property
    def n(self) -> int:
        return int(self.radius.shape[0])

    @property
    def volume(self) -> float:
        return float(np.prod(self.L))

    @property
    def mass(self) -> np.ndarray:
        return self.material.rho * (4.0 / 3.0) * np.pi * self.radius**3

    @property
    def inertia(self) -> np.ndarray:
        """Moment of inertia of solid spheres, (2/5) m R²."""
        return 0.4 * self.mass * self.radius**2

    @property
    def dynamic_mass(self) -> np.ndarray:
        """The masses the dynamics uses: :attr:`mass`, raised to ``mass_floor · ρ π a³/6`` (a the mean
        diameter) for lighter grains.  Density scaling: the time step follows the lightest grain, so a wide
        size distribution costs many steps (docs/psd.md); equilibrium states do not depend on the masses."""
        m = self.mass
        if self.mass_floor > 0.0:
            floor = self.mass_floor * self.material.rho * (np.pi / 6.0) * self.diameter**3
            # a grain at the floor within round-off keeps its own mass (equal spheres are never scaled)
            m = np.where(m < floor * (1.0 - 1e-12), floor, m)
        return m

    @property
    def dynamic_inertia(self) -> np.ndarray:
        """Moments of inertia of the dynamics, (2/5) m R² with the :attr:`dynamic_mass`."""
        return 0.4 * self.dynamic_mass * self.radius**2

    @property
    def diameter(self) -> float:
        """Mean diameter a."""
        return float(2.0 * self.radius.mean())

    @property
    def phi(self) -> float:
        """Solid fraction Φ."""
        return float((4.0 / 3.0) * np.pi * np.sum(self.radius**3) / self.volume)

    def copy(self) -> Packing:
        return copy.deepcopy(self)

    # --------------------------------------------------------------- contacts
    def branch_vectors(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Vectors r_ij from the centres of grains ``i`` to the nearest images of grains ``j``."""
        return minimum_image(self.pos[j] - self.pos[i], self.L)

    def pair_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Branch vectors (m, 3), centre distances and overlaps ``R_i + R_j − d`` of every pair of the Verlet list,
        in list order (:func:`~beadpack.engine.geometry.pair_overlaps`; negative overlaps are gaps)."""
        return pair_overlaps(self.pos, self.radius, self.L, self.pair_i.astype(np.int64), self.pair_j.astype(np.int64))

    def contacts(self, include_zero_force: bool = False) -> Contacts:
        """Current contacts (pairs of the list that overlap).

        Forces are the *elastic* ones (no viscous part): they are the forces of
        the equilibrium state that the moduli and the estimates use.
        """
        i = self.pair_i.astype(np.int64)
        j = self.pair_j.astype(np.int64)
        b, d, h = pair_overlaps(self.pos, self.radius, self.L, i, j)  # pair_geometry, with the indices at hand
        # in (i, j) order, whatever the order of the pair list (traversal order in the time loop)
        keep = np.flatnonzero(h > 0.0)
        keep = keep[np.argsort(i[keep] * self.n + j[keep], kind="stable")]
        i, j, b, d, h = i[keep], j[keep], take_rows(b, keep), d[keep], h[keep]
        ri, rj = self.radius[i], self.radius[j]
        rstar = ri * rj / (ri + rj)
        et = self.material.E_tilde
        N = hertz_force(h, rstar, et)
        K_N = hertz_stiffness(h, rstar, et)
        T = take_rows(self.tangential, keep) if self.tangential.shape[0] else np.zeros((0, 3))
        nrm = b / d[:, None]
        c = Contacts(
            i=i,
            j=j,
            branch=b,
            normal=nrm,
            overlap=h,
            N=N,
            T=np.asarray(T, dtype=np.float64).reshape(-1, 3),
            K_N=K_N,
            K_T=self.material.alpha_T * K_N,
            r_i=ri,
            r_j=rj,
        )
        return c if include_zero_force else c.loaded()

    # ----------------------------------------------------------------- stress
    def stress(self, kinetic: bool = True, contacts: Contacts | None = None) -> np.ndarray:
        """Cauchy stress tensor (3×3, compression positive), eq. (1).

        σ = (1/Ω) Σ_c F_c ⊗ r_c, plus the kinetic term (1/Ω) Σ_i m v_i ⊗ v_i.  ``contacts``: the
        contacts to sum over when the caller has them already (e.g. ``ContactNetwork.contacts``);
        by default this state's force-carrying contacts.
        """
        c = self.contacts() if contacts is None else contacts
        s = np.einsum("ka,kb->ab", c.force, c.branch)
        if kinetic:
            s += np.einsum("i,ia,ib->ab", self.dynamic_mass, self.vel, self.vel)
        return s / self.volume

    def pressure(self) -> float:
        return float(np.trace(self.stress()) / 3.0)
