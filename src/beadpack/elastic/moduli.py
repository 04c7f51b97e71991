"""Exact elastic moduli of a packing from its contact stiffness matrix (§II B–C, §IV–V, App. A–D).

Conventions (the paper's, §II B)
--------------------------------
* Degrees of freedom of the backbone grains: the periodic displacements ũ_i and
  the rotations written as lengths, ``w_i = R_i Δθ_i`` (so that every column of
  the rigidity matrix has the dimension of a length); plus the six components of
  the homogeneous cell strain in Voigt order ``(11, 22, 33, 23, 13, 12)`` with
  *engineering* shears ``γ_23 = 2 ε_23`` etc.  Strains and stresses are positive
  in compression, ``u_i = ũ_i - ε·r_i`` (§II B).
* Relative displacement of contact c = (i, j), eq. (8): with the lever arms
  ``l_i = R_i d/(R_i+R_j)``, ``l_j = R_j d/(R_i+R_j)`` (they sum to the centre
  distance d, as in the DEM kernel, so a rigid rotation of a pair produces no
  relative motion)::

      δu_c = ũ_i - ũ_j + ε·r_ij - n × (l_i Δθ_i + l_j Δθ_j)            (eqs. 8–9)

  δu_c·n is the increment of the overlap h; the increment of the force that i
  exerts on j is ``Δf_c = 𝒦_c δu_c`` with ``𝒦_c = K_N nn + K_T (1 - nn)`` (eq. 6).
* K = ᵀG 𝒦 G (eq. 14); the load conjugate to the strains is ΩΔσ (eq. 10) with
  Δσ in Voigt order, so the compliance S maps Voigt stresses to Voigt
  (engineering) strains and ``C = S⁻¹``; for an isotropic medium
  ``C11 = B + 4G/3``, ``C12 = B - 2G/3``, ``C44 = G``.

Moduli are obtained from the Schur complement of the grain block (equivalent to
solving (13) with unit stress loads ΩΔσ on the strain rows)::

    Ω C = K_εε - K_εu K_uu⁻¹ K_uε,    S = C⁻¹,

evaluated in the variational ("energy") form, which is accurate to second order
in the solver error (App. D).  The linear solvers are in :mod:`beadpack.elastic.solvers`
(``SolverOptions(method=...)``): with ``"auto"``, the grain block is factorised once by
CHOLMOD (scikit-sparse, METIS ordering) below ``AMG_MIN_DOF`` reduced DOFs
(n ≲ 10 000) when it is installed, else solved by block-Jacobi preconditioned
conjugate gradients; above, where the factor's dense periodic separator makes it
cost ∝ ndof², by conjugate gradients preconditioned with algebraic multigrid on the
grains' rigid-body modes (:mod:`beadpack.elastic.amg`, pyamg) when installed, and so
already from ``AMG_DENSE_MIN_DOF`` on a well-coordinated backbone (z* ≥ 5.5), whose
factor is the densest (:func:`beadpack.elastic.solvers.choose_method`).

Where things are: the options objects in :mod:`beadpack.elastic.options`, G and 𝒦 in
:mod:`beadpack.elastic.stiffness`, K in :mod:`beadpack.elastic.assembly`, K⁽²⁾ in
:mod:`beadpack.elastic.geometric`, the stress term and the stress measures in
:mod:`beadpack.elastic.prestress` (docs/prestress.md), the null space in :mod:`beadpack.elastic.nullspace`,
the App. A corrections in :mod:`beadpack.elastic.corrections`, the per-direction
readings of C and S in :mod:`beadpack.elastic.tensors`, the estimates in
:mod:`beadpack.elastic.estimates`.

Null space (§II C, App. B).  Rattlers (fewer than 2 force-carrying contacts, 4
without friction, found iteratively) are removed.  What remains singular: the 3
global translations, and one floppy mode per 2-contact grain, the rigid rotation
about the line through its two contact points (a pure spin when the contacts
are diametrically opposite); in frictionless (A00) mode all rotations are
dropped.  Two interchangeable treatments (``SolverOptions(null_space=...)``):

* ``"eliminate"``: pin the translations of one grain and drop, for each
  2-contact grain, the direction of its floppy mode (orthonormal local basis);
* ``"penalty"``: keep every DOF, tie one (other) grain to the lab frame by a
  spring and add a spring along each floppy mode.

(In frictionless mode the rotations are not degrees of freedom in either method.)

The strain loads are orthogonal to these modes, so both give the same moduli to
round-off (tested).  Any other mechanism of the backbone is detected by a
randomised consistency solve and raises :class:`SingularBackbone` naming the
grains it involves.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field, fields, is_dataclass

import numpy as np

from beadpack.core.errors import NotEquilibrated, ParameterError, SingularBackbone
from beadpack.core.records import to_json
from beadpack.core.validate import check_bool
from beadpack.elastic.assembly import StiffnessSystem, assemble
from beadpack.elastic.corrections import _receding_corrections, _sliding_moduli
from beadpack.elastic.estimates import Estimates, estimates, g_a, reduced_moduli, state_statistics, wave_speeds
from beadpack.elastic.nullspace import (
    _collect_unloaded,
    _mechanism_check,
    _near_null,
    _raise_mechanism,
    _reduce,
    _remove_null,
    load_floor,
)
from beadpack.elastic.options import SolverOptions, StiffnessModel
from beadpack.elastic.prestress import cell_moduli, prestress_record, stress_term
from beadpack.elastic.reuss import reuss_average
from beadpack.elastic.solvers import _GMRESSolver, _make_solver, _Refined
from beadpack.elastic.stiffness import VOIGT_LABELS
from beadpack.elastic.tensors import _paper_style, _per_direction
from beadpack.elastic.voigt import voigt_average
from beadpack.engine.equilibrium import EquilibriumCriteria
from beadpack.engine.geometry import net_force_torque
from beadpack.engine.network import ContactNetwork, network_of
from beadpack.engine.state import Packing

#: the equilibrium criteria the moduli apply by default: criteria 1–2 of EquilibriumCriteria, tolerances
#: 1e-3, measured relative to the state's own mean contact force (see :func:`moduli`, "Equilibrium")
MODULI_CRITERIA = EquilibriumCriteria().scaled(10.0)

# ---------------------------------------------------------------------------
# equilibrium check
# ---------------------------------------------------------------------------


def equilibrium_imbalance(packing: Packing, *, network: ContactNetwork | None = None) -> dict:
    """Measured imbalance of a state (§II; paper I criteria 1–2), relative to its own contact forces.

    ``force``: max |net force| on a non-rattler / mean contact force ⟨|f|⟩;
    ``torque``: max |net torque| / (mean radius × ⟨|f|⟩);
    ``stress_anisotropy``: max |σ_ab − P δ_ab| / P (information: an anisotropic
    state may be perfectly equilibrated); ``mean_force`` ⟨|f|⟩ (N); ``pressure``
    tr σ/3 of the contact stress (Pa).  Net forces and torques are those of
    :func:`beadpack.engine.geometry.net_force_torque` on every contact with N > 0;
    rattlers are those of ``network`` (built with the packing's rule if not given).
    """
    net = network_of(packing, network)
    c = net.contacts
    n = packing.n
    F, Tq = net_force_torque(c, n)
    f = c.force
    fmean = float(np.linalg.norm(f, axis=1).mean()) if len(c) else 0.0
    live = ~net.rattlers
    out = {"force": 0.0, "torque": 0.0, "stress_anisotropy": 0.0, "mean_force": fmean}
    if fmean > 0 and live.any():
        out["force"] = float(np.linalg.norm(F[live], axis=1).max() / fmean)
        out["torque"] = float(np.linalg.norm(Tq[live], axis=1).max() / (packing.radius.mean() * fmean))
    s = packing.stress(kinetic=False, contacts=c)
    P = float(np.trace(s) / 3.0)
    if P > 0:
        out["stress_anisotropy"] = float(np.abs(s - P * np.eye(3)).max() / P)
    out["pressure"] = P
    return out


# ---------------------------------------------------------------------------
# the moduli
# ---------------------------------------------------------------------------

#: field metadata of :class:`ModuliResult` saying how a field enters :meth:`ModuliResult.to_dict`:
#: "flatten" (a dict or dataclass whose items become top-level keys), "optional" (left out when
#: None), "skip" (not in the record); no metadata: the field is a key of its own
FLATTEN = {"record": "flatten"}
OPTIONAL = {"record": "optional"}
SKIP = {"record": "skip"}


def _items(v) -> dict:
    """The items a "flatten" field contributes: a dict's, or a dataclass's fields not marked out of the record."""
    if is_dataclass(v):
        return {f.name: getattr(v, f.name) for f in fields(v) if f.metadata.get("in_moduli_record", True)}
    return dict(v)


@dataclass
class ModuliResult:
    """Elastic moduli of one state; see :func:`moduli` for every field.

    :meth:`to_dict` serialises the fields in order: each is a key of its own, except
    ``per_direction`` and ``estimates`` (flattened into the top level; :class:`Estimates` leaves
    out its tensors), ``receding_corrections``, ``sliding`` and ``prestress`` (only when computed) and
    ``displacements`` (never: large arrays).
    """

    C: np.ndarray
    S: np.ndarray
    B: float
    G: float
    E: float
    nu: float
    B_paper_C8: float
    G_paper_C8: float
    per_direction: dict = field(metadata=FLATTEN)
    estimates: Estimates = field(metadata=FLATTEN)
    Delta2_iso: float
    Delta2_dev: float
    Delta2_shear: float
    VP: float
    VS: float
    b_r: float
    g_r: float
    g_a: float
    n_backbone: int
    n_floppy: int
    n_contacts: int
    solver: str
    seconds: float
    pressure: float
    kappa: float
    phi: float
    imbalance: dict
    options: dict
    solver_info: dict
    receding_corrections: dict | None = field(default=None, metadata=OPTIONAL)
    sliding: dict | None = field(default=None, metadata=OPTIONAL)
    prestress: dict | None = field(default=None, metadata=OPTIONAL)
    #: on a polydisperse packing, the estimates that are equal-sphere closed forms (docs/psd.md)
    monodisperse_only: list | None = field(default=None, metadata=OPTIONAL)
    displacements: np.ndarray | None = field(default=None, metadata=SKIP)  # (6, n, 3) ũ per unit Voigt stress

    def to_dict(self) -> dict:
        """JSON-ready dict with the documented keys (see :func:`moduli`), built from the dataclass fields."""
        d: dict = {}
        for f in fields(self):
            how = f.metadata.get("record")
            v = getattr(self, f.name)
            if how == "skip" or (how == "optional" and v is None):
                continue
            items = _items(v) if how == "flatten" else {f.name: v}
            clash = d.keys() & items.keys()
            if clash:  # pragma: no cover - a programming error
                raise RuntimeError(f"ModuliResult.to_dict: keys {sorted(clash)} appear twice")
            d.update(items)
        return json.loads(to_json(d, name="moduli record"))


def _delta2(fields: np.ndarray, eps: np.ndarray, sysm: StiffnessSystem, diameter: float) -> float:
    """Eq. (28): Σ|ũ_i|²/(n* ‖ε‖²), ũ in units of the diameter a; ‖ε‖² = Σ_ab ε_ab² (tensor)."""
    nb, nd = sysm.n_backbone, sysm.nd
    U = fields.reshape(nb, nd)[:, :3]
    e2 = float(np.sum(eps[:3] ** 2) + 0.5 * np.sum(eps[3:] ** 2))  # γ = 2ε: 2 ε_ab² = γ²/2
    return float(np.sum(U**2) / (nb * e2 * diameter**2))


def moduli(
    packing: Packing,
    model: StiffnessModel | None = None,
    solver: SolverOptions | None = None,
    *,
    network: ContactNetwork | None = None,
    criteria: EquilibriumCriteria | None = None,
    strict: bool = False,
    keep_fields: bool = False,
) -> ModuliResult:
    """Exact elastic moduli of an equilibrated packing from its stiffness matrix (§II C, §IV A).

    ``model`` (:class:`StiffnessModel`, the physics; default ``StiffnessModel()``):
    ``frictionless`` (A00: K_T = 0, rotations dropped, rattlers < 4 contacts), ``receding``
    (first-order directional corrections of App. A, eqs. A1–A2, reported as relative changes
    of the compliance), ``slip`` (K_T' of eq. A3, see :func:`contact_stiffness_blocks` for
    ``slip_form``), ``sliding`` (the loading block K^L of eq. A4 for contacts with
    |T| ≥ μN (1 − 10⁻⁶), with a per-load-case active set; direction dependent), ``geometric``
    (add K⁽²⁾ of App. B, see :func:`_geometric_blocks`; C is then the "Kirchhoff" tangent
    Δ(Ωσ)/Ω₀ of docs/prestress.md), ``exact`` (K⁽²⁾ and the stress term D(σ) of
    :func:`beadpack.elastic.prestress.stress_term` added to C: the exact Hessian of the elastic
    energy, grains relaxed, at fixed contacts; every modulus of the record is then read from it).

    ``solver`` (:class:`SolverOptions`, the numerics; default ``SolverOptions()``): ``method``
    (``"auto"``, ``"cholmod"``, ``"cg"``, ``"amg"``; what auto takes is
    :func:`beadpack.elastic.solvers.choose_method`: CHOLMOD below :data:`AMG_MIN_DOF` reduced
    DOFs when installed, else block-Jacobi CG; AMG-preconditioned CG above when pyamg is
    installed, and from :data:`AMG_DENSE_MIN_DOF` on a backbone with z* ≥ 5.5), ``null_space``
    (``"eliminate"`` or ``"penalty"``), ``seed`` (of the randomised
    mechanism check).

    ``network``: the state's :class:`~beadpack.engine.network.ContactNetwork`, built with the
    model's rattler rule (``ContactNetwork.of(packing, frictional=not model.frictionless)``);
    built here if not given, and passed on to the assembly, the imbalance, the statistics and
    the estimates, so that the contacts and the rattlers are found once.

    Equilibrium.  ``criteria`` (default :data:`MODULI_CRITERIA` = ``EquilibriumCriteria().scaled(10)``):
    the state passes when ``imbalance["force"] <= criteria.force_tol`` and
    ``imbalance["torque"] <= criteria.torque_tol`` (criteria 1–2 of
    :class:`~beadpack.engine.equilibrium.EquilibriumCriteria`); otherwise a ``RuntimeWarning``,
    or :class:`NotEquilibrated` with ``strict``.  The moduli measure the net force relative to
    the state's own mean contact force ⟨|f|⟩ and the torque relative to ⟨R⟩⟨|f|⟩
    (:func:`equilibrium_imbalance`), where :func:`~beadpack.engine.equilibrium.equilibrium_report`
    uses a²P and a³P.  The two units really differ: ⟨|f|⟩/(a²P), about π/(zΦ) for equal
    spheres with |T| ≪ N, depends on the state (0.83 on the golden A state, 1.74 on Z), so no
    fixed rescaling of the criteria maps one on the other.  The moduli keep their units and the former default
    ``eq_tol = 1e-3`` (hence the factor 10 on the criteria's 1e-4): the same states pass as
    before.  ``stress_tol`` and ``kinetic_tol`` do not apply (no stress target; the stiffness
    matrix does not see velocities).  ``keep_fields``: keep the displacement fields
    (``ModuliResult.displacements``).

    Keys of :meth:`ModuliResult.to_dict` (SI units; moduli in Pa):

    * ``C``, ``S``: 6×6 stiffness and compliance, Voigt order 11,22,33,23,13,12,
      engineering shear strains (C44 = G for an isotropic medium), stresses and
      strains positive in compression.  ``C = S⁻¹``.
    * ``B``, ``G``, ``E``, ``nu``: the paper's set-up (§II C): diagonal stress
      increments on the rectangular cell (no shear strain), with S₃ = (C₃ₓ₃)⁻¹:
      ``B`` = 1/Σ_ab S₃,ab (isotropic increment; the modulus bounded by eqs. 26–27),
      ``G`` = mean over pairs of 1/(S₃,aa + S₃,bb − 2S₃,ab) (deviatoric increments
      (q, −q, 0), eq. D4), ``E`` = 9BG/(3B+G), ``nu`` = (3B−2G)/(6B+2G) (eq. 22).
      ``E_paper``/``nu_paper`` average ε_a = σ_a/E*, ε_b = −ν*σ_a/E* over directions.
    * ``B_cell6``, ``G_cell6``: the same from the full 6×6 S (a cell also free to
      shear): 1/Σ_{a,b≤3} S_ab and 15/[4(S11+S22+S33) − 4(S12+S13+S23) + 3(S44+S55+S66)].
      They differ from B, G when a finite sample's residual shear stresses
      couple normal and shear strains (strongest in near-isostatic A00 packings).
    * ``B_paper_C8`` = B + P/3 and ``G_paper_C8`` = G − P: the App. C text's conversion applied to B and G.
      It turns the elastic constants ℂ of eq. C4 into the Cauchy ("apparent") moduli, but B and G
      are not ℂ: the default ones are the K⁽¹⁾-only moduli (no stress measure), the ``geometric``
      ones the Kirchhoff tangent (Cauchy: B + P, G), the ``exact`` ones the Hessian (Cauchy:
      B + 2P/3, G − P/2).  Neither key is an apparent modulus (they were called ``B_apparent``,
      ``G_apparent`` before); the moduli of every stress measure are in ``prestress`` (docs/prestress.md).
    * ``E_alpha`` (3): 1/S_aa; ``nu_alpha_beta`` (3×3): −S_ab/S_aa; ``G_dev_pairs``:
      1/(S_aa+S_bb−2S_ab) for pairs 12, 23, 13 (eq. D4); ``G_shear``: 1/S44..1/S66;
      ``C_prime_pairs``: (C_aa+C_bb−2C_ab)/4; ``C44_66``; ``isotropy_defect`` =
      |⟨C44⟩ − ⟨C'⟩|/⟨C44⟩.  ``E_paper``, ``nu_paper``, ``B_paper``, ``G_paper``:
      the paper's reading with diagonal stresses only (cell not sheared).
      ``B_C``, ``G_C``: Voigt projections of C (strain-controlled).
    * Estimates from the same contacts (see :mod:`beadpack.elastic.estimates`): ``B_e``,
      ``G_e``, ``nu_e`` (eqs. 23–24); ``B_voigt``, ``G_voigt`` (affine, exact
      contact sums, upper bounds); ``B_voigt_iso``, ``G_voigt_iso`` = B^e Z(1/3),
      G^e Z(1/3) (eq. 26); ``B_reuss`` (eq. 27 from exact sums, lower bound);
      ``B_reuss_paper`` (eq. 27 with the printed Z̃(5/3) of eq. 18);
      ``B_voigt_spin``, ``G_voigt_spin`` (optimal uniform spin, D7–D8);
      ``B_lrj``, ``G_lrj`` (App. E, eq. E1; ``*_printed``: the formula as printed, see
      :func:`beadpack.elastic.lrj.lrj`); ``g_a`` (eq. 29); ``z``, ``z_star``,
      ``x0``, ``Z_1_3``; ``Z_tilde_5_3``: the exact Reuss sum ⟨N^(5/3)(1 + r²/α_T)⟩/⟨N⟩^(5/3)
      (factor 1; Z(5/3) in A00), not eq. (18) as printed (factor 5/6: the ``analyse``
      record's ``Zt_5_3``).
    * ``Delta2_iso``, ``Delta2_dev`` (eq. 28, ũ in units of a²; deviatoric: mean
      over the three (q,−q,0) stress increments), ``Delta2_shear`` (pure shear stresses).
    * ``VP``, ``VS``: wave speeds (§VI) with ρ = Φρ_s (m/s); ``b_r``, ``g_r`` (eq. 25).
    * ``n_backbone`` (non-rattlers), ``n_floppy`` (floppy modes removed: one per
      2-contact grain; in A00 mode the 3n' rotations; plus any null vector that
      no load excites, found by the randomised check and projected out), ``n_contacts``,
      ``solver``, ``seconds`` (wall time of this call), ``pressure`` (Pa),
      ``kappa``, ``phi``, ``imbalance`` (see :func:`equilibrium_imbalance`),
      ``options``.
    * ``receding_corrections`` (with ``receding``): relative change of σ̂·S·σ̂ for
      the load directions ±uniaxial (mean of the 3 axes), ±isotropic,
      ±deviatoric (q,−q,0) and ±shear.
    * ``sliding`` (with ``sliding``): number of sliding contacts and of those
      loading in each of the 6 load cases.
    * ``prestress`` (with ``exact``): :func:`beadpack.elastic.prestress.prestress_record` of C:
      ``B_``/``G_`` + ``kirchhoff``, ``hessian``, ``lagrange``, ``cauchy`` (the four stress
      measures), ``stress`` (σ⁰ of the backbone contacts), ``min_eigenvalue`` and ``min_mode``
      (smallest eigenvalue of C and its Voigt strain mode), ``min_eigenvalue_barostat`` (cell at
      constant pressure), ``unstable`` (a negative eigenvalue: the state is not a minimum of the
      energy under homogeneous strain; also a ``RuntimeWarning``).
    """

    t0 = time.perf_counter()
    model = StiffnessModel() if model is None else model
    solver = SolverOptions() if solver is None else solver
    criteria = MODULI_CRITERIA if criteria is None else criteria
    if not isinstance(model, StiffnessModel):
        raise ParameterError(f"model = {model!r} is not a StiffnessModel")
    if not isinstance(solver, SolverOptions):
        raise ParameterError(f"solver = {solver!r} is not a SolverOptions")
    if not isinstance(criteria, EquilibriumCriteria):
        raise ParameterError(f"criteria = {criteria!r} is not an EquilibriumCriteria")
    check_bool("strict", strict)
    check_bool("keep_fields", keep_fields)
    if packing.n < 2:
        raise ParameterError(f"packing has {packing.n} grains; at least 2 are needed")
    net = network_of(packing, network, frictional=model.frictional)
    ratt = net.rattlers
    imb = equilibrium_imbalance(packing, network=net)
    if imb["force"] > criteria.force_tol or imb["torque"] > criteria.torque_tol:
        msg = (
            f"state is not equilibrated: max net force {imb['force']:.2e} and max net torque "
            f"{imb['torque']:.2e} of the mean contact force (tolerances {criteria.force_tol:g}, "
            f"{criteria.torque_tol:g}); stress anisotropy {imb['stress_anisotropy']:.2e}"
        )
        if strict:
            raise NotEquilibrated(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=2)
    if (~ratt).sum() < 2:
        raise SingularBackbone(f"no backbone: {int((~ratt).sum())} non-rattler grains")
    sysm = assemble(packing, model, network=net)
    red = _reduce(sysm, solver.null_space)
    kbar = sysm.mean_KN
    stats = state_statistics(packing, network=net)  # before the solve: "auto" reads its z*
    floor = load_floor(sysm)
    if sysm.symmetric:
        rigid = lambda: _near_null(packing, sysm, red)  # noqa: E731 - evaluated only if AMG is chosen
        slv = _make_solver(red.K, red.groups, solver.method, near_null=rigid, shift=1e-12 * kbar, z_star=stats.z_star)
        exc = getattr(slv, "failure", None)
        if exc is not None:
            # a null vector: the factor was redone with a tiny shift, so that the randomised solve below
            # exposes the mode (and the grains it moves); if it finds none, name the failing pivot's grain
            z = np.random.default_rng(solver.seed).standard_normal(red.K.shape[0])
            probe: list = []
            _mechanism_check(red.K, slv, slv.solve(red.K @ z), z, sysm, red, kbar, red.K_ue, probe, floor=floor)
            if not probe:
                v = np.zeros(sysm.ndof)
                if exc.column is not None and exc.column < red.Q.shape[1]:
                    v = np.asarray(red.Q[:, exc.column].todense()).ravel()
                _raise_mechanism(v, sysm, f"Cholesky factorisation failed: {exc}")
            # only mechanisms that no load excites: the shifted factor, refined on the range of K
            slv = _Refined(slv, red.K)
    else:
        slv = _GMRESSolver(
            red.K,
            red.groups,
            solver.method,
            red.K_pre,
            near_null=lambda: _near_null(packing, sysm, red),
            shift=1e-12 * kbar,
        )  # no z_star: GMRES applies its inner solver at every iteration, where a factor beats AMG-CG (2.6 s
        # against 27 s for the geometric model of an n = 4000 A state), so the dense-backbone rule is not for it
    rng = np.random.default_rng(solver.seed)
    z = rng.standard_normal(red.K.shape[0])
    rhs = np.column_stack([red.K_ue, red.K @ z])
    sol = slv.solve(rhs)
    X = sol[:, :6]
    unloaded: list = []  # null vectors that no load excites (see _mechanism_check)
    loads = red.K_ue if sysm.symmetric else None
    _mechanism_check(red.K, slv, sol[:, 6], z, sysm, red, kbar, loads, unloaded, floor=floor)
    if unloaded:
        _collect_unloaded(red.K, slv, sysm, red, kbar, loads, unloaded, rng, floor=floor)
        Mu = np.column_stack(unloaded)  # orthonormal (see _collect_unloaded)
        X = X - Mu @ (Mu.T @ X)
        warnings.warn(
            f"the backbone has {len(unloaded)} mechanism(s) besides the known floppy modes, orthogonal to every "
            "load (a straight chain of 2-contact grains, say): they cannot change C and were projected out "
            "of the displacement fields",
            RuntimeWarning,
            stacklevel=2,
        )
    vol = sysm.volume
    if sysm.symmetric:
        # energy form: exact to second order in the error of X (App. D)
        C_om = sysm.K_ee - red.K_ue.T @ X - X.T @ red.K_ue + X.T @ (red.K @ X)
        C_om = 0.5 * (C_om + C_om.T)
    else:
        C_om = sysm.K_ee - red.K_eu @ X
    C = C_om / vol
    pre = None
    if model.exact:
        # the strain rows carry Δ(Ωσ); the Hessian adds D(σ⁰) of the same contacts (docs/prestress.md)
        cs = sysm.contacts if sysm.rotations else dataclasses.replace(sysm.contacts, T=np.zeros_like(sysm.contacts.T))
        sigma0 = packing.stress(kinetic=False, contacts=cs)
        C = C + stress_term(sigma0)
        pre = prestress_record(C, sigma0)
    ev = np.linalg.eigvalsh(0.5 * (C + C.T))
    scale = max(float(np.abs(np.diag(C)).max()), 1e-300)
    if pre is not None and pre["unstable"]:
        mode = pre["min_mode"]
        lab = ", ".join(f"{VOIGT_LABELS[k]}:{mode[k]:+.2f}" for k in range(6))
        warnings.warn(
            f"exact Hessian: the stiffness tensor has a negative eigenvalue {pre['min_eigenvalue']:.3e} Pa along "
            f"the strain mode [{lab}]: the state is not stable under homogeneous strain (docs/prestress.md)",
            RuntimeWarning,
            stacklevel=2,
        )
    elif pre is None and not sysm.symmetric and ev.min() < -1e-10 * scale:
        # with K⁽²⁾ the tangent Δ(Ωσ)/Ω vs ε is not an energy Hessian; a negative
        # eigenvalue means the state is unstable under that stress control, not a bug
        warnings.warn(
            f"with geometric stiffness the tangent stiffness has a negative eigenvalue {ev.min():.3e} Pa",
            RuntimeWarning,
            stacklevel=2,
        )
    elif abs(ev).min() <= 1e-10 * scale or (sysm.symmetric and ev.min() <= 1e-10 * scale):
        w, vecs = np.linalg.eigh(0.5 * (C + C.T))
        mode = vecs[:, 0]
        lab = ", ".join(f"{VOIGT_LABELS[k]}:{mode[k]:+.2f}" for k in range(6))
        raise SingularBackbone(
            f"macroscopic mechanism: the stiffness tensor has eigenvalue {w[0]:.3e} Pa "
            f"(largest {w[-1]:.3e} Pa) along the strain mode [{lab}] (Voigt, engineering shears)"
        )
    S = np.linalg.inv(C)
    sliding_info = None
    if model.sliding:
        C, S, sliding_info = _sliding_moduli(sysm, red, slv, X, C_om, packing.law.mu)
    # The paper's moduli (§II C): diagonal stress increments on the rectangular cell,
    # no shear strain (eq. 22 from the averaged E*, ν*).  These are the ones bounded
    # by eqs. (26)-(27).  The cell free to shear (full 6×6 S) is reported apart.
    paper = _paper_style(C)
    S3_3 = np.linalg.inv(C[:3, :3])
    B, G = cell_moduli(C)
    E = 9.0 * B * G / (3.0 * B + G)
    nu = (3.0 * B - 2.0 * G) / (6.0 * B + 2.0 * G)
    B6, G6 = reuss_average(S)
    S3 = np.zeros((6, 6))
    S3[:3, :3] = S3_3
    P = imb["pressure"]
    mat = packing.material
    est = estimates(packing, model, network=net, stats=stats)
    # fluctuations (eq. 28): ũ = -X ε for a strain ε; remove the null-space components
    U_full = _remove_null(-(red.Q @ X), sysm)  # (ndof, 6) per unit Voigt strain
    d2 = {}
    for name, sig in (
        ("iso", [np.array([1.0, 1.0, 1.0, 0, 0, 0])]),
        ("dev", [np.array(v, float) for v in ([1, -1, 0, 0, 0, 0], [0, 1, -1, 0, 0, 0], [1, 0, -1, 0, 0, 0])]),
        ("shear", [np.eye(6)[k] for k in (3, 4, 5)]),
    ):
        vals = []
        for s in sig:
            # diagonal stresses act on the rectangular cell (no shear strain), as in the paper
            eps = (S3 if name != "shear" else S) @ s
            vals.append(_delta2(U_full @ eps, eps, sysm, packing.diameter))
        d2[name] = float(np.mean(vals))
    VP, VS = wave_speeds(B, G, packing.phi, mat.rho)
    b_r, g_r = reduced_moduli(B, G, P, mat) if P > 0 else (math.nan, math.nan)
    g_apparent = g_a(G, stats.z, P, stats.Z_1_3, stats.x0, packing.phi, mat) if (P > 0 and stats.z > 0) else math.nan
    per = _per_direction(C, S)
    per.update(paper)
    per["B_cell6"], per["G_cell6"] = B6, G6
    Bc, Gc = voigt_average(C)
    per["B_C"], per["G_C"] = Bc, Gc
    rec = None
    if model.receding:
        rec = _receding_corrections(sysm, red, slv, X, C_om, packing)
    fields_out = None
    if keep_fields:
        fields_out = np.zeros((6, packing.n, 3))
        Us = (U_full @ S).reshape(sysm.n_backbone, sysm.nd, 6)[:, :3, :]
        fields_out[:, sysm.backbone, :] = np.transpose(Us, (2, 0, 1))
    n_floppy = int(sysm.floppy_grain.size) if sysm.rotations else 3 * sysm.n_backbone
    n_floppy += len(unloaded)
    solver_name = slv.name
    return ModuliResult(
        C=C,
        S=S,
        B=B,
        G=G,
        E=E,
        nu=nu,
        B_paper_C8=B + P / 3.0,
        G_paper_C8=G - P,
        per_direction=per,
        estimates=est,
        Delta2_iso=d2["iso"],
        Delta2_dev=d2["dev"],
        Delta2_shear=d2["shear"],
        VP=VP,
        VS=VS,
        b_r=b_r,
        g_r=g_r,
        g_a=g_apparent,
        n_backbone=sysm.n_backbone,
        n_floppy=n_floppy,
        n_contacts=len(sysm.contacts),
        solver=solver_name,
        seconds=time.perf_counter() - t0,
        pressure=P,
        kappa=mat.kappa(P) if P > 0 else math.inf,
        phi=packing.phi,
        imbalance=imb,
        options={**model.to_dict(), "null_space": solver.null_space},
        solver_info={k: v for k, v in slv.info.items() if k != "inner"},
        receding_corrections=rec,
        sliding=sliding_info,
        prestress=pre,
        monodisperse_only=list(est.monodisperse_only) or None,
        displacements=fields_out,
    )
