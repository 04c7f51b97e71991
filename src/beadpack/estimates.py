"""Estimates of the elastic moduli from the state of a packing (§IV B–C, §V, §VI, App. D–E).

Two layers:

* pure functions of scalar inputs, for tables and theory curves:
  :func:`effective_medium` (eqs. 23–24), :func:`voigt_isotropic` (eq. 26),
  :func:`reuss_isotropic` (eq. 27), :func:`lrj` (App. E, eq. E1), :func:`g_a`
  (eq. 29), :func:`wave_speeds` (§VI), :func:`reduced_moduli` (eq. 25),
  :func:`mean_normal_stiffness` (App. D);
* functions of a :class:`~beadpack.state.Packing`: :func:`state_statistics`
  (z, z*, x_k, Δz*², z**, Z(α), Z̃(5/3), Φ, P from the contacts) and
  :func:`estimates`, which evaluates every estimate on the actual contacts:
  the affine (Voigt) stiffness tensor and the optimal-uniform-spin one
  (App. D, eqs. D6–D8, D11, generalised to the six strain components) by exact
  contact sums, and the Reuss lower bound of B from the trial forces
  Δf = (ΔP/P) f (eq. D14).

Reuss bound and eq. (18).  With the symmetric contact stiffness (6) the
complementary energy of the trial forces is ``½ (ΔP/P)² Σ (N²/K_N + T²/K_T)``,
which gives ``B_reuss = Ω P² / Σ (N²/K_N + T²/K_T) = B^e / Z̃`` with
``Z̃ = ⟨N^(5/3) (1 + r²/α_T)⟩/⟨N⟩^(5/3)``, r = |T|/N.  Eq. (18) as printed has
``5 r²/(6 α_T)`` instead of ``r²/α_T``; that value (``Z_tilde_5_3_paper``,
``B_reuss_paper``) is slightly larger and not guaranteed to be a bound of the
matrix we solve, so ``B_reuss`` uses the exact sum.  The two coincide when T = 0.

Eq. (24).  As printed, ν^e = 6(1−α_T)/(26+9α_T) ≈ 0.032 (ν = 0.3), the value the
paper quotes; but eq. (22) applied to eq. (23) gives (1−α_T)/(4+α_T) ≈ 0.037.
``nu_e`` is the printed form, ``nu_e_consistent`` the other.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .analysis import rattlers
from .errors import ParameterError, check_range
from .material import GLASS, Material
from .state import Contacts, Packing

__all__ = [
    "Estimates",
    "StateStatistics",
    "affine_stiffness",
    "effective_medium",
    "estimates",
    "g_a",
    "lrj",
    "mean_normal_stiffness",
    "reduced_moduli",
    "reuss_average",
    "reuss_bulk",
    "reuss_isotropic",
    "spin_voigt_stiffness",
    "state_statistics",
    "voigt_average",
    "voigt_isotropic",
    "wave_speeds",
]


# ---------------------------------------------------------------------------
# pure functions
# ---------------------------------------------------------------------------


def effective_medium(z: float, phi: float, pressure: float, material: Material = GLASS) -> dict:
    """Effective-medium moduli, eqs. (23)–(24): B^e = ½ (zΦẼ/(3π))^(2/3) P^(1/3), G^e = (6+9α_T)/10 B^e.

    ``nu_e`` is eq. (24) as printed, 6(1−α_T)/(26+9α_T) ≈ 0.032; ``nu_e_consistent``
    = (1−α_T)/(4+α_T) ≈ 0.037 is what eq. (22) gives from B^e and G^e (see module doc).
    """
    check_range("z", z, 0.0, math.inf)
    check_range("phi", phi, 0.0, 1.0)
    check_range("pressure", pressure, 0.0, math.inf)
    aT = material.alpha_T
    B_e = 0.5 * (z * phi * material.E_tilde / (3.0 * math.pi)) ** (2.0 / 3.0) * pressure ** (1.0 / 3.0)
    G_e = (6.0 + 9.0 * aT) / 10.0 * B_e
    nu_e = 6.0 * (1.0 - aT) / (26.0 + 9.0 * aT)
    # eq. (24) as printed (0.0317 for ν = 0.3) is not eq. (22) applied to eq. (23), which gives
    # (1 − α_T)/(4 + α_T) = 0.0366 (Walton's rough-sphere value); both are reported
    nu_c = (1.0 - aT) / (4.0 + aT)
    return {"B_e": B_e, "G_e": G_e, "nu_e": nu_e, "nu_e_consistent": nu_c}


def effective_medium_frictionless(z: float, phi: float, pressure: float, material: Material = GLASS) -> dict:
    """Eq. (23) with α_T = 0 (no tangential stiffness, A00): G^e = 0.6 B^e, ν^e = 0.25."""
    d = effective_medium(z, phi, pressure, material)
    return {"B_e": d["B_e"], "G_e": 0.6 * d["B_e"], "nu_e": 0.25, "nu_e_consistent": 0.25}


def voigt_isotropic(z: float, phi: float, pressure: float, Z_1_3: float, material: Material = GLASS) -> tuple:
    """Eq. (26): B^Voigt = B^e Z(1/3), G^Voigt = G^e Z(1/3) (isotropic, |r| = a)."""
    d = effective_medium(z, phi, pressure, material)
    return d["B_e"] * Z_1_3, d["G_e"] * Z_1_3


def reuss_isotropic(z: float, phi: float, pressure: float, Z_tilde_5_3: float, material: Material = GLASS) -> float:
    """Eq. (27): B^Reuss = B^e / Z̃(5/3)."""
    check_range("Z_tilde_5_3", Z_tilde_5_3, 0.0, math.inf, low_open=True)
    return effective_medium(z, phi, pressure, material)["B_e"] / Z_tilde_5_3


def mean_normal_stiffness(
    z: float, phi: float, pressure: float, Z_1_3: float, diameter: float, material: Material = GLASS
) -> float:
    """⟨K_N⟩ = (3^(1/3)/2) Ẽ^(2/3) Z(1/3) π^(1/3) a P^(1/3) / (zΦ)^(1/3) (App. D, from eqs. 2–3)."""
    check_range("z", z, 0.0, math.inf, low_open=True)
    return (
        3.0 ** (1.0 / 3.0)
        / 2.0
        * material.E_tilde ** (2.0 / 3.0)
        * Z_1_3
        * math.pi ** (1.0 / 3.0)
        * diameter
        * pressure ** (1.0 / 3.0)
        / (z * phi) ** (1.0 / 3.0)
    )


#: forms of ξ5 in eq. (E1): "printed" is the paper's text; "consistent" (default) has one more
#: factor 1/z* (see :func:`lrj`)
LRJ_FORMS = ("consistent", "printed")


def lrj(
    z_star: float, dz2_star: float, B_voigt: float, alpha_T: float, form: str = "consistent"
) -> tuple[float, float]:
    """La Ragione–Jenkins estimates (App. E, eq. E1), in the paper's form with the factor Z(1/3) in B^Voigt.

    ``z_star`` backbone coordination number, ``dz2_star`` the variance of the
    number of contacts of backbone grains, ``B_voigt`` = B^e Z(1/3),
    ``alpha_T`` = K_T/K_N.  Returns ``(B_lrj, G_lrj)``.

    ``form``: our copy of the paper prints ξ5's second factor as (1 − 24/(13 z*)).
    With it, 1 − 2ρ + 2ξ5 turns negative below z* ≈ 5 and G^LRJ falls 35 % below
    the measured G of A states, against the paper's own reading of its Fig. 6
    (A and B "accurately predicted", C and D over-estimated by 50–70 %).  The
    ``"consistent"`` form, (1/z* − 24/(13 z*²)), is built like ρ's
    (1/z* − 1/z*²), keeps both factors positive for the paper's states and
    reproduces both statements (docs/analysis.md); it is the default.
    ``"printed"`` gives the formula as printed.
    """
    check_range("z_star", z_star, 0.0, math.inf, low_open=True)
    check_range("dz2_star", dz2_star, 0.0, math.inf)
    if form not in LRJ_FORMS:
        raise ParameterError(f"form = {form!r} is not one of {', '.join(LRJ_FORMS)}")
    z, dz2 = z_star, dz2_star
    rho = (11.0 / 12.0 - z / 8.0) * (1.0 / z - 1.0 / z**2) + dz2 / (8.0 * z**2)
    second = 1.0 - 24.0 / (13.0 * z)
    if form == "consistent":
        second /= z
    xi5 = -3.0 * (11.0 / 13.0 - 3.0 * z / 26.0) * second - 261.0 * dz2 / (676.0 * z**2)
    fac = 1.0 - 2.0 * rho + 2.0 * xi5
    rho_s = rho * fac
    xi5_s = xi5 * fac
    b = 1.0 - 2.0 * (rho + rho_s)
    B = B_voigt * b
    G = B_voigt * (0.6 * (1.0 - alpha_T) * b + 1.5 * alpha_T * (b + 1.2 * (xi5 + xi5_s)))
    return B, G


def g_a(G: float, z: float, pressure: float, Z_1_3: float, x0: float, phi: float, material: Material = GLASS) -> float:
    """Reduced shear amplitude, eq. (29): g_a = G z^(1/3) / (Ẽ^(2/3) P^(1/3) Z(1/3) (1−x0) Φ^(2/3))."""
    check_range("pressure", pressure, 0.0, math.inf, low_open=True)
    return G * z ** (1.0 / 3.0) / (material.modulus_unit(pressure) * Z_1_3 * (1.0 - x0) * phi ** (2.0 / 3.0))


def wave_speeds(B: float, G: float, phi: float, rho_s: float) -> tuple[float, float]:
    """§VI: V_P = sqrt((B + 4G/3)/ρ), V_S = sqrt(G/ρ), ρ = Φ ρ_s (m/s)."""
    rho = phi * rho_s
    vp = math.sqrt(max(B + 4.0 * G / 3.0, 0.0) / rho)
    vs = math.sqrt(max(G, 0.0) / rho)
    return vp, vs


def reduced_moduli(B: float, G: float, pressure: float, material: Material = GLASS) -> tuple[float, float]:
    """Eq. (25): b_r = B/(Ẽ^(2/3) P^(1/3)), g_r = G/(Ẽ^(2/3) P^(1/3))."""
    u = material.modulus_unit(pressure)
    return B / u, G / u


def voigt_average(C: np.ndarray) -> tuple[float, float]:
    """Isotropic Voigt projection of a 6×6 stiffness (engineering shears): (B, G)."""
    C = np.asarray(C, float)
    B = float(C[:3, :3].sum() / 9.0)
    G = float((np.trace(C[:3, :3]) - (C[0, 1] + C[0, 2] + C[1, 2]) + 3.0 * np.trace(C[3:, 3:])) / 15.0)
    return B, G


def reuss_average(S: np.ndarray) -> tuple[float, float]:
    """Isotropic Reuss projection of a 6×6 compliance (engineering shears): (B, G)."""
    S = np.asarray(S, float)
    B = 1.0 / float(S[:3, :3].sum())
    G = 15.0 / float(4.0 * np.trace(S[:3, :3]) - 4.0 * (S[0, 1] + S[0, 2] + S[1, 2]) + 3.0 * np.trace(S[3:, 3:]))
    return B, G


# ---------------------------------------------------------------------------
# contact sums
# ---------------------------------------------------------------------------


def _strain_operator(branch: np.ndarray) -> np.ndarray:
    """(m, 3, 6): affine relative displacement ε·r for a Voigt strain (engineering shears)."""
    r = branch
    m = r.shape[0]
    A = np.zeros((m, 3, 6))
    for a in range(3):
        A[:, a, a] = r[:, a]
    # (23): ε_23 = γ/2 → (ε r)_2 = γ r3/2, (ε r)_3 = γ r2/2, and likewise
    for col, (p, q) in ((3, (1, 2)), (4, (0, 2)), (5, (0, 1))):
        A[:, p, col] = 0.5 * r[:, q]
        A[:, q, col] = 0.5 * r[:, p]
    return A


def _contact_k(c: Contacts, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    nn = c.normal[:, :, None] * c.normal[:, None, :]
    return K_N[:, None, None] * nn + K_T[:, None, None] * (np.eye(3) - nn)


def affine_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt (affine) stiffness tensor, 6×6: (1/Ω) Σ_c Aᵀ 𝒦 A (App. D, matrix L of eq. D11, all 6 strains)."""
    A = _strain_operator(c.branch)
    k = _contact_k(c, K_N, K_T)
    return np.einsum("mai,mab,mbj->ij", A, k, A) / volume


def spin_voigt_stiffness(c: Contacts, volume: float, K_N: np.ndarray, K_T: np.ndarray) -> np.ndarray:
    """Voigt estimate with the optimal uniform spin, eqs. (D6)–(D8): L − M N⁻¹ ᵀM, from the contact sums.

    Trial field: affine displacements plus the same rotation ω for every grain;
    the relative displacement of the contact points is then ε·r − r × ω (lever
    arms summing to |r|).  N is singular without tangential stiffness; its
    pseudo-inverse is used (then M = 0).
    """
    A = _strain_operator(c.branch)
    k = _contact_k(c, K_N, K_T)
    X = np.zeros((len(c), 3, 3))  # -[r]×
    r = c.branch
    X[:, 0, 1] = r[:, 2]
    X[:, 0, 2] = -r[:, 1]
    X[:, 1, 0] = -r[:, 2]
    X[:, 1, 2] = r[:, 0]
    X[:, 2, 0] = r[:, 1]
    X[:, 2, 1] = -r[:, 0]
    L = np.einsum("mai,mab,mbj->ij", A, k, A)
    M = np.einsum("mai,mab,mbj->ij", A, k, X)
    N = np.einsum("mai,mab,mbj->ij", X, k, X)
    return (L - M @ np.linalg.pinv(N, rcond=1e-12) @ M.T) / volume


def reuss_bulk(c: Contacts, volume: float, pressure: float, K_N: np.ndarray, K_T: np.ndarray) -> float:
    """Reuss-type lower bound of B (eq. D14): Ω P² / Σ (N²/K_N + |T|²/K_T).

    Tangential terms are dropped where K_T = 0 (frictionless evaluation).
    """
    w = np.sum(c.N**2 / K_N)
    t2 = np.sum(c.T**2, axis=1)
    ok = K_T > 0
    w += np.sum(t2[ok] / K_T[ok])
    return float(volume * pressure**2 / w) if w > 0 else math.nan


# ---------------------------------------------------------------------------
# statistics of a state
# ---------------------------------------------------------------------------


@dataclass
class StateStatistics:
    """Contact statistics of a state (§III), on the backbone (rattlers removed).

    ``z`` = 2 N_c/n (force-carrying contacts per grain, all grains),
    ``z_star`` = z/(1−x0), ``x_k`` the fraction of grains with k contacts,
    ``dz2_star`` the variance of the contact number of backbone grains (App. E),
    ``z_2star`` eq. (20), ``Z_1_3``, ``Z_5_3`` eq. (17), ``Z_tilde_5_3`` exact
    (see module doc), ``Z_tilde_5_3_paper`` eq. (18) as printed,
    ``mobilisation`` ⟨|T|/(μN)⟩, ``pressure`` tr σ/3 (Pa), ``phi``, ``diameter``.
    """

    n: int
    n_backbone: int
    n_contacts: int
    x0: float
    x2: float
    x_k: list
    z: float
    z_star: float
    dz2_star: float
    z_2star: float
    Z_1_3: float
    Z_5_3: float
    Z_tilde_5_3: float
    Z_tilde_5_3_paper: float
    mean_N: float
    mobilisation: float
    pressure: float
    phi: float
    diameter: float
    volume: float
    alpha_T: float

    def to_dict(self) -> dict:
        return asdict(self)


def _backbone(packing: Packing, frictional: bool, contacts, rattler_mask):
    c = packing.contacts() if contacts is None else contacts
    ratt = rattlers(c, packing.n, frictional=frictional) if rattler_mask is None else rattler_mask
    keep = ~ratt[c.i] & ~ratt[c.j]
    return c.subset(keep), ratt


def state_statistics(
    packing: Packing,
    frictional: bool = True,
    contacts: Contacts | None = None,
    rattler_mask: np.ndarray | None = None,
) -> StateStatistics:
    """Compute z, z*, x_k, Δz*², z**, Z(α), Z̃(5/3), Φ, P of a packing (§III, App. E)."""
    c, ratt = _backbone(packing, frictional, contacts, rattler_mask)
    n = packing.n
    nb = int((~ratt).sum())
    nc = len(c)
    cnt = np.bincount(c.i, minlength=n) + np.bincount(c.j, minlength=n)
    kk = cnt[~ratt]
    x_k = (np.bincount(cnt, minlength=1) / n).tolist()
    x0 = float(ratt.mean())
    x2 = float(np.mean(cnt == 2)) if frictional else 0.0
    z = 2.0 * nc / n
    z_star = 2.0 * nc / nb if nb else 0.0
    dz2 = float(np.mean((kk - z_star) ** 2)) if nb else 0.0
    z2s = z_star + 2.0 * x2 / (3.0 * (1.0 - x0)) if x0 < 1 else math.nan
    aT = packing.material.alpha_T
    mu = packing.law.mu
    if nc:
        Nm = float(c.N.mean())
        Z13 = float(np.mean(c.N ** (1.0 / 3.0)) / Nm ** (1.0 / 3.0))
        Z53 = float(np.mean(c.N ** (5.0 / 3.0)) / Nm ** (5.0 / 3.0))
        r2 = np.sum(c.T**2, axis=1) / c.N**2
        Zt = float(np.mean(c.N ** (5.0 / 3.0) * (1.0 + r2 / aT)) / Nm ** (5.0 / 3.0))
        Ztp = float(np.mean(c.N ** (5.0 / 3.0) * (1.0 + 5.0 * r2 / (6.0 * aT))) / Nm ** (5.0 / 3.0))
        mob = float(np.mean(np.sqrt(r2) / mu)) if (mu > 0 and not math.isinf(mu)) else 0.0
        sig = np.einsum("ka,kb->ab", c.force, c.branch) / packing.volume
        P = float(np.trace(sig) / 3.0)
    else:
        Nm = Z13 = Z53 = Zt = Ztp = mob = P = math.nan
    return StateStatistics(
        n=n,
        n_backbone=nb,
        n_contacts=nc,
        x0=x0,
        x2=x2,
        x_k=x_k,
        z=z,
        z_star=z_star,
        dz2_star=dz2,
        z_2star=z2s,
        Z_1_3=Z13,
        Z_5_3=Z53,
        Z_tilde_5_3=Zt,
        Z_tilde_5_3_paper=Ztp,
        mean_N=Nm,
        mobilisation=mob,
        pressure=P,
        phi=packing.phi,
        diameter=packing.diameter,
        volume=packing.volume,
        alpha_T=aT,
    )


@dataclass
class Estimates:
    """Every estimate of §IV B–C and App. D–E for one state (SI units, Pa)."""

    B_e: float
    G_e: float
    nu_e: float
    nu_e_consistent: float
    B_voigt: float
    G_voigt: float
    B_voigt_iso: float
    G_voigt_iso: float
    B_voigt_spin: float
    G_voigt_spin: float
    B_reuss: float
    B_reuss_paper: float
    B_lrj: float
    G_lrj: float
    B_lrj_printed: float
    G_lrj_printed: float
    C_voigt: np.ndarray
    C_voigt_spin: np.ndarray
    mean_K_N: float
    mean_K_N_formula: float
    z: float
    z_star: float
    dz2_star: float
    x0: float
    Z_1_3: float
    Z_tilde_5_3: float
    pressure: float

    def to_dict(self) -> dict:
        d = asdict(self)
        d["C_voigt"] = self.C_voigt.tolist()
        d["C_voigt_spin"] = self.C_voigt_spin.tolist()
        return d


def estimates(
    packing: Packing,
    *,
    frictionless: bool = False,
    slip: bool = False,
    slip_form: str = "mu",
    stats: StateStatistics | None = None,
    contacts: Contacts | None = None,
    rattler_mask: np.ndarray | None = None,
) -> Estimates:
    """All estimates of the moduli of ``packing`` from its contacts and forces.

    ``B_e``, ``G_e``, ``nu_e``: eqs. (23)–(24) (α_T = 0 when ``frictionless``);
    ``B_voigt``, ``G_voigt``: Voigt projections of the affine stiffness from exact
    contact sums (rigorous upper bounds of the strain-controlled moduli);
    ``B_voigt_iso``, ``G_voigt_iso``: eq. (26); ``B_voigt_spin``, ``G_voigt_spin``:
    optimal uniform spin (D7–D8); ``B_reuss``: Reuss lower bound (D14) from exact
    sums; ``B_reuss_paper``: B^e/Z̃(5/3) with eq. (18) as printed; ``B_lrj``,
    ``G_lrj``: App. E with the backbone z* and Δz*²; ``mean_K_N`` measured and
    ``mean_K_N_formula`` (App. D).  The contact stiffnesses are those of the
    stiffness matrix (eq. 6, or A3 with ``slip``).
    """
    from .elasticity import contact_stiffness_blocks

    if packing.n < 1:
        raise ParameterError("empty packing")
    frictional = not frictionless
    c, ratt = _backbone(packing, frictional, contacts, rattler_mask)
    st = stats or state_statistics(packing, frictional, contacts, ratt)
    _, KN, KT = contact_stiffness_blocks(c, packing.law.mu, frictionless=frictionless, slip=slip, slip_form=slip_form)
    mat = packing.material
    P = st.pressure
    aT = 0.0 if frictionless else mat.alpha_T
    if P > 0 and st.z > 0:
        em = (
            effective_medium_frictionless(st.z, st.phi, P, mat)
            if frictionless
            else effective_medium(st.z, st.phi, P, mat)
        )
        Bvi = em["B_e"] * st.Z_1_3
        Gvi = em["G_e"] * st.Z_1_3
        Zt = st.Z_5_3 if frictionless else st.Z_tilde_5_3
        Ztp = st.Z_5_3 if frictionless else st.Z_tilde_5_3_paper
        B_reuss_paper = em["B_e"] / Ztp
        B_lrj, G_lrj = lrj(st.z_star, st.dz2_star, Bvi, aT)
        B_lrj_printed, G_lrj_printed = lrj(st.z_star, st.dz2_star, Bvi, aT, form="printed")
        knf = mean_normal_stiffness(st.z, st.phi, P, st.Z_1_3, st.diameter, mat)
    else:
        em = {"B_e": math.nan, "G_e": math.nan, "nu_e": math.nan, "nu_e_consistent": math.nan}
        Bvi = Gvi = B_reuss_paper = B_lrj = G_lrj = B_lrj_printed = G_lrj_printed = knf = math.nan
        Zt = math.nan
    vol = packing.volume
    Cv = affine_stiffness(c, vol, KN, KT)
    Cs = spin_voigt_stiffness(c, vol, KN, KT) if frictional else Cv.copy()
    Bv, Gv = voigt_average(Cv)
    Bs, Gs = voigt_average(Cs)
    Br = reuss_bulk(c, vol, P, KN, KT) if P > 0 else math.nan
    return Estimates(
        B_e=em["B_e"],
        G_e=em["G_e"],
        nu_e=em["nu_e"],
        nu_e_consistent=em["nu_e_consistent"],
        B_voigt=Bv,
        G_voigt=Gv,
        B_voigt_iso=Bvi,
        G_voigt_iso=Gvi,
        B_voigt_spin=Bs,
        G_voigt_spin=Gs,
        B_reuss=Br,
        B_reuss_paper=B_reuss_paper,
        B_lrj=B_lrj,
        G_lrj=G_lrj,
        B_lrj_printed=B_lrj_printed,
        G_lrj_printed=G_lrj_printed,
        C_voigt=Cv,
        C_voigt_spin=Cs,
        mean_K_N=float(KN.mean()) if KN.size else math.nan,
        mean_K_N_formula=knf,
        z=st.z,
        z_star=st.z_star,
        dz2_star=st.dz2_star,
        x0=st.x0,
        Z_1_3=st.Z_1_3,
        Z_tilde_5_3=Zt,
        pressure=P,
    )
