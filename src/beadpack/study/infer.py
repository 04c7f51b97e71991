"""The backbone coordination number z* read from measured moduli or wave speeds (§IV B, §VIII).

Eq. (23) makes the reduced moduli of eq. (25), ``b_r = B/(Ẽ^(2/3) P^(1/3))`` and
``g_r``, functions of ``(zΦ)^(2/3)`` to a first approximation, and Fig. 3 shows
the simulated states of every series and pressure collapsing roughly onto one
curve each.  :func:`fit_calibration` fits that collapse on a campaign's tidy
table, with the backbone coordination in the abscissa, plus a term linear in
z* itself (the distance to the isostatic z* = 4, to which G is sensitive
beyond eq. 23, §V B)::

    y_k = c_k0 + c_k1 X + c_k2 z*,   X = (z* Φ)^(2/3),   y_k ∈ {b_r, g_r}

(other terms: :data:`TERMS`), and records the scatter of the simulated points about it (the 2×2 residual
covariance), the coefficients' covariance and the calibrated ranges.
:func:`infer_z` inverts it: a measured (P, V_P, V_S) or (P, B, G), with Φ
given or unknown, yields a posterior for z* on a grid (Gaussian likelihood with
the calibration scatter, the coefficient uncertainty and the measurement
error; flat prior in z*; Φ Gaussian when given, flat over the calibrated range
when not).  The ratio G/B, which falls steeply as z* → 4 (§IV A, §V B), carries
most of the information; b_r alone fixes X.

The quantities g_a of eq. (29) need Z(1/3) and x₀, which no measurement gives,
so they are not used here.  The shipped default calibration
(``beadpack/data/calibration_default.json``) records its provenance.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.material import GLASS, Material
from beadpack.core.validate import check_range

CALIBRATION_FORMAT = "beadpack-infer-calibration"
OBSERVABLES = ("b_r", "g_r")
#: χ² (2 degrees of freedom) above which the measurement is inconsistent with the calibration (p = 0.001)
CHI2_INCONSISTENT = 13.8
#: relative slack on the calibrated pressure range, absolute slack on the calibrated Φ range
P_SLACK = 0.05
PHI_SLACK = 0.002


def _table(results):
    import pandas as pd

    if isinstance(results, pd.DataFrame):
        return results
    from beadpack.study.tables import read_results

    return read_results(results)


#: terms a calibration may use, as functions of (z*, Φ); X = (z*Φ)^(2/3) (eq. 23)
TERMS = {
    "1": lambda z, phi: np.ones_like(z * phi),
    "X": lambda z, phi: (z * phi) ** (2.0 / 3.0),
    "X^2": lambda z, phi: (z * phi) ** (4.0 / 3.0),
    "z_star": lambda z, phi: z * np.ones_like(phi),
    "z_star^2": lambda z, phi: z**2 * np.ones_like(phi),
    "phi": lambda z, phi: phi * np.ones_like(z),
}
#: default model: eq. 23's X plus a linear z* term (cross-validated on the default campaign, docs/campaigns.md)
DEFAULT_TERMS = ("1", "X", "z_star")


def _design(z, phi, terms) -> np.ndarray:
    z, phi = np.asarray(z, float), np.asarray(phi, float)
    return np.stack([TERMS[t](z, phi) for t in terms], axis=-1)


def fit_calibration(
    results,
    *,
    terms: tuple[str, ...] = DEFAULT_TERMS,
    series: list[str] | None = None,
    branch: str | None = None,
    material: Material = GLASS,
    provenance: dict | None = None,
) -> dict:
    """Fit b_r and g_r as linear combinations of ``terms`` of (z*, Φ) on a campaign's tidy table (eqs. 23, 25).

    ``terms`` are names of :data:`TERMS` (default ``("1", "X", "z_star")``).
    Rows of the ``standard`` moduli variant with finite ``b_r``, ``g_r``,
    ``z_star``, ``phi`` and ``pressure`` are used, optionally only ``series``
    and one ``branch`` (``"up"``/``"down"``).  Returns a JSON-ready dict (save it
    with :func:`save_calibration`).
    """
    df = _table(results)
    need = ["b_r", "g_r", "z_star", "phi", "pressure"]
    miss = [c for c in need if c not in df.columns]
    if miss:
        raise ParameterError(f"results table lacks column(s) {', '.join(miss)} needed for a calibration")
    terms = tuple(terms)
    bad = [t for t in terms if t not in TERMS]
    if bad or not terms or len(set(terms)) != len(terms):
        raise ParameterError(f"terms = {terms!r}: each must be one of {', '.join(TERMS)}, without repeats")
    d = df
    if "variant" in d.columns:
        d = d[d["variant"] == "standard"]
    if series is not None:
        d = d[d["series"].isin(series)]
    if branch is not None:
        d = d[d["branch"] == branch]
    d = d[np.isfinite(d[need].astype(float)).all(axis=1)]
    if len(d) < len(terms) + 2:
        raise ParameterError(f"only {len(d)} usable rows for a {len(terms)}-term calibration; need {len(terms) + 2}")
    zs, ph = d["z_star"].to_numpy(float), d["phi"].to_numpy(float)
    X = (zs * ph) ** (2.0 / 3.0)
    A = _design(zs, ph, terms)
    coef, cov_coef, resid = {}, {}, []
    AtA_inv = np.linalg.pinv(A.T @ A)
    dof = len(d) - len(terms)
    for k in OBSERVABLES:
        y = d[k].to_numpy(float)
        c, *_ = np.linalg.lstsq(A, y, rcond=None)
        r = y - A @ c
        coef[k] = c.tolist()
        cov_coef[k] = (float(r @ r) / dof * AtA_inv).tolist()
        resid.append(r)
    R = np.stack(resid, axis=1)
    cov_r = (R.T @ R) / dof
    cov_p = _protocol_cov(d, terms, cov_r)
    ranges = {k: [float(d[k].min()), float(d[k].max())] for k in ("z_star", "phi", "pressure", "b_r", "g_r")}
    ranges["X"] = [float(X.min()), float(X.max())]
    counts = d.groupby("series").size().to_dict() if "series" in d.columns else {}
    return {
        "format": CALIBRATION_FORMAT,
        "version": 1,
        "model": "y = sum_j coef[y][j] term_j(z_star, phi), X = (z_star phi)^(2/3), y in {b_r, g_r}; "
        "b_r = B/(E~^(2/3) P^(1/3)) (eq. 25); residuals Gaussian with covariance residual_cov",
        "observables": list(OBSERVABLES),
        "terms": list(terms),
        "coef": coef,
        "coef_cov": cov_coef,
        "residual_cov": cov_r.tolist(),
        "residual_sd": {k: float(math.sqrt(cov_r[i, i])) for i, k in enumerate(OBSERVABLES)},
        # added to residual_cov for a preparation the calibration has not seen (leave-one-series-out)
        "protocol_cov": None if cov_p is None else cov_p.tolist(),
        "n_points": int(len(d)),
        "series_counts": {str(k): int(v) for k, v in counts.items()},
        "ranges": ranges,
        "material": material.to_dict(),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "provenance": provenance or {},
    }


def _protocol_cov(d, terms, cov_r: np.ndarray) -> np.ndarray | None:
    """Extra scatter of a preparation the fit has not seen: leave-one-series-out residuals beyond cov_r.

    Each series is predicted by the fit on the others; the second moment of those residuals, less the
    in-sample residual covariance (negative parts clipped), is what an unseen protocol adds.  None with
    fewer than 3 series (nothing to learn it from).
    """
    if "series" not in d.columns or d["series"].nunique() < 3:
        return None
    out = []
    for s in d["series"].unique():
        train, test = d[d["series"] != s], d[d["series"] == s]
        if len(train) < len(terms) + 2:
            return None
        A = _design(train["z_star"].to_numpy(float), train["phi"].to_numpy(float), terms)
        At = _design(test["z_star"].to_numpy(float), test["phi"].to_numpy(float), terms)
        cols = []
        for k in OBSERVABLES:
            c, *_ = np.linalg.lstsq(A, train[k].to_numpy(float), rcond=None)
            cols.append(test[k].to_numpy(float) - At @ c)
        out.append(np.stack(cols, axis=1))
    R = np.concatenate(out)
    w, V = np.linalg.eigh((R.T @ R) / len(R) - cov_r)
    return (V * np.clip(w, 0.0, None)) @ V.T


def save_calibration(cal: dict, path: str | Path) -> Path:
    """Write a calibration as JSON (atomically)."""
    from beadpack.io.atomic import atomic_write_json

    _check_calibration(cal, str(path))
    return atomic_write_json(path, cal)


def load_calibration(path: str | Path | None = None) -> dict:
    """A calibration file, or the shipped default (``beadpack/data/calibration_default.json``)."""
    if path is None:
        text = resources.files("beadpack").joinpath("data/calibration_default.json").read_text(encoding="utf-8")
        src = "the default calibration"
    else:
        p = Path(path)
        if not p.is_file():
            raise ParameterError(f"calibration = {str(path)!r} is not a file")
        text, src = p.read_text(encoding="utf-8"), str(path)
    try:
        cal = json.loads(text)
    except ValueError as exc:
        raise ParameterError(f"calibration {src} is not JSON ({exc})") from None
    _check_calibration(cal, src)
    return cal


def _check_calibration(cal: dict, src: str) -> None:
    if not isinstance(cal, dict) or cal.get("format") != CALIBRATION_FORMAT:
        raise ParameterError(f"calibration {src}: format is not {CALIBRATION_FORMAT!r}")
    for k in ("coef", "coef_cov", "residual_cov", "ranges", "terms", "material"):
        if k not in cal:
            raise ParameterError(f"calibration {src} lacks the key {k!r}")
    if any(t not in TERMS for t in cal["terms"]):
        raise ParameterError(f"calibration {src}: terms {cal['terms']} are not all among {', '.join(TERMS)}")


def predict(cal: dict, z_star, phi) -> dict:
    """Calibrated b_r and g_r (and their model variance) at (z*, Φ); broadcasts."""
    A = _design(z_star, phi, cal["terms"])
    out = {}
    for k in OBSERVABLES:
        c = np.asarray(cal["coef"][k])
        C = np.asarray(cal["coef_cov"][k])
        out[k] = A @ c
        out[k + "_var"] = np.einsum("...i,ij,...j->...", A, C, A)
    return out


def _positive(name: str, v) -> float:
    return check_range(name, v, 0.0, math.inf, low_open=True, high_open=True)


def infer_z(
    P: float,
    VP: float | None = None,
    VS: float | None = None,
    B: float | None = None,
    G: float | None = None,
    phi: float | None = None,
    calibration: dict | str | Path | None = None,
    *,
    rel_error: float = 0.0,
    phi_error: float = 0.003,
    level: float = 0.9,
    n_grid: int = 801,
    protocol: str | None = None,
) -> dict:
    """Estimate z* of a glass-bead packing from P and (V_P, V_S) or (B, G), with Φ if known.

    ``rel_error``: relative standard error of the measured moduli (for wave
    speeds, the moduli ρV² carry twice the relative error of V).  ``phi_error``:
    s.d. of a given Φ.  Returns ``z_star`` (posterior mean), ``z_star_sd``,
    ``z_star_lo``/``z_star_hi`` (central ``level`` interval), ``z_star_map``,
    ``phi`` (posterior mean), ``b_r``, ``g_r``, ``nu`` (eq. 22) of the input,
    ``chi2_min``, ``in_range`` (False when P, Φ or the estimate lie outside the
    calibrated ranges, or the moduli do not fit the calibration), ``warnings``
    and the calibration's provenance.

    ``protocol``: the series whose preparation the packing follows (A ... Z).  When it is None, or not one
    the calibration was fitted on, the packing's preparation is unknown to the calibration, and the
    scatter between preparations (``protocol_cov``, leave-one-series-out) widens the interval; the
    output says so (``protocol_known``).
    """
    cal = calibration if isinstance(calibration, dict) else load_calibration(calibration)
    _check_calibration(cal, "given")
    P = _positive("pressure", P)
    check_range("rel_error", rel_error, 0.0, 1.0, high_open=True)
    check_range("level", level, 0.0, 1.0, low_open=True, high_open=True)
    check_range("phi_error", phi_error, 0.0, 0.1, low_open=True)
    vel = VP is not None or VS is not None
    mod = B is not None or G is not None
    if vel == mod:
        raise ParameterError("give either the wave speeds vp and vs, or the moduli B and G (one pair, not both)")
    if vel and (VP is None or VS is None):
        raise ParameterError("vp and vs must both be given")
    if mod and (B is None or G is None):
        raise ParameterError("B and G must both be given")
    if vel:
        VP, VS = _positive("vp", VP), _positive("vs", VS)
        if VP**2 <= 4.0 / 3.0 * VS**2:
            raise ParameterError(f"vp = {VP:g} m/s must exceed sqrt(4/3) vs = {math.sqrt(4 / 3) * VS:g} m/s (B > 0)")
    else:
        B, G = _positive("B", B), _positive("G", G)
    if phi is not None:
        phi = check_range("phi", phi, 0.0, 0.75, low_open=True)
    mat = Material(**{k: cal["material"][k] for k in ("E", "nu", "rho")})
    unit = mat.E_tilde ** (2.0 / 3.0) * P ** (1.0 / 3.0)
    rg = cal["ranges"]
    warn: list[str] = []

    # grids: z* beyond the calibrated range on both sides, so out-of-range answers show
    z0, z1 = rg["z_star"]
    pad = max(1.0, 0.5 * (z1 - z0))
    z = np.linspace(max(z0 - pad, 1.0), z1 + pad, int(n_grid))
    if phi is None:
        f0, f1 = rg["phi"]
        ph = np.linspace(f0 - 0.01, f1 + 0.01, 41)
        logprior = np.zeros_like(ph)
    else:
        ph = phi + phi_error * np.linspace(-4.0, 4.0, 41)
        ph = ph[(ph > 0) & (ph < 0.75)]
        logprior = -0.5 * ((ph - phi) / phi_error) ** 2
    # observed reduced moduli for each Φ (wave speeds need ρ = Φ ρ_s)
    if vel:
        rho = ph * mat.rho
        b_obs = rho * (VP**2 - 4.0 / 3.0 * VS**2) / unit
        g_obs = rho * VS**2 / unit
        nu_in = (3 * (VP**2 - 4 / 3 * VS**2) - 2 * VS**2) / (6 * (VP**2 - 4 / 3 * VS**2) + 2 * VS**2)
    else:
        b_obs = np.full_like(ph, B / unit)
        g_obs = np.full_like(ph, G / unit)
        nu_in = (3 * B - 2 * G) / (6 * B + 2 * G)
    pred = predict(cal, z[:, None], ph[None, :])
    Sr = np.asarray(cal["residual_cov"], float)
    known = protocol is not None and str(protocol) in (cal.get("series_counts") or {})
    if known:
        note = f"preparation {protocol} is one the calibration was fitted on"
    elif cal.get("protocol_cov") is not None:
        Sr = Sr + np.asarray(cal["protocol_cov"], float)
        note = ("the preparation is not one the calibration was fitted on"
                + (f" ({protocol!r})" if protocol is not None else " (give protocol=)")
                + ": the interval includes the scatter between preparations (leave-one-series-out)")  # fmt: skip
    else:
        note = ("this calibration records no scatter between preparations (protocol_cov): the interval assumes "
                "the packing was prepared like the calibrated ones")  # fmt: skip
    if not known:
        warn.extend(_protocol_coverage_warnings(cal, level, phi is not None))
    r1 = b_obs[None, :] - pred["b_r"]
    r2 = g_obs[None, :] - pred["g_r"]
    s11 = Sr[0, 0] + pred["b_r_var"] + (rel_error * b_obs[None, :]) ** 2
    s22 = Sr[1, 1] + pred["g_r_var"] + (rel_error * g_obs[None, :]) ** 2
    s12 = Sr[0, 1] + 0.0 * r1
    det = s11 * s22 - s12**2
    chi2 = (s22 * r1**2 - 2 * s12 * r1 * r2 + s11 * r2**2) / det
    logL = -0.5 * chi2 - 0.5 * np.log(det) + logprior[None, :]
    w = np.exp(logL - logL.max())
    pz = w.sum(axis=1)
    pz /= pz.sum()
    pphi = w.sum(axis=0)
    pphi /= pphi.sum()
    mean = float(pz @ z)
    sd = float(math.sqrt(max(pz @ (z - mean) ** 2, 0.0)))
    cdf = np.cumsum(pz)
    lo = float(np.interp((1 - level) / 2, cdf, z))
    hi = float(np.interp((1 + level) / 2, cdf, z))
    chi2_min = float(chi2.min())
    phi_mean = float(pphi @ ph)
    in_range = True
    # the calibrated states sit at their target pressures within the stress tolerance: allow a little slack
    if not rg["pressure"][0] * (1 - P_SLACK) <= P <= rg["pressure"][1] * (1 + P_SLACK):
        warn.append(f"P = {P:g} Pa lies outside the calibrated pressures [{rg['pressure'][0]:g}, "
                    f"{rg['pressure'][1]:g}] Pa")  # fmt: skip
        in_range = False
    if phi is not None and not rg["phi"][0] - PHI_SLACK <= phi <= rg["phi"][1] + PHI_SLACK:
        f0, f1 = rg["phi"]
        warn.append(f"phi = {phi:g} lies outside the calibrated solid fractions [{f0:.4f}, {f1:.4f}]")
        in_range = False
    if not z0 <= mean <= z1:
        warn.append(f"the estimate z* = {mean:.3f} lies outside the calibrated range [{z0:.3f}, {z1:.3f}]")
        in_range = False
    elif lo < z0 or hi > z1:
        warn.append(f"the {level:.0%} interval [{lo:.3f}, {hi:.3f}] reaches outside the calibrated z* range "
                    f"[{z0:.3f}, {z1:.3f}]")  # fmt: skip
    if chi2_min > CHI2_INCONSISTENT:
        warn.append(f"the moduli do not fit the calibration (chi2_min = {chi2_min:.1f} > {CHI2_INCONSISTENT}): "
                    "check units, P and the material (glass)")  # fmt: skip
        in_range = False
    if pz[0] > 1e-3 or pz[-1] > 1e-3:
        warn.append("the posterior reaches the end of the z* grid: the estimate is an extrapolation")
        in_range = False
    k = int(np.argmin(np.abs(ph - phi_mean)))
    return {
        "z_star": mean,
        "z_star_sd": sd,
        "z_star_lo": lo,
        "z_star_hi": hi,
        "level": level,
        "z_star_map": float(z[int(np.argmax(pz))]),
        "phi": phi_mean,
        "phi_given": phi is not None,
        "b_r": float(b_obs[k]),
        "g_r": float(g_obs[k]),
        "nu": float(nu_in),
        "chi2_min": chi2_min,
        "in_range": in_range,
        "protocol": protocol,
        "protocol_known": known,
        "protocol_note": note,
        "warnings": warn,
        "calibration": {"n_points": cal.get("n_points"), "ranges": rg, "provenance": cal.get("provenance", {})},
    }


#: a series left out of the fit whose interval coverage fell this far below the nominal level is named
COVERAGE_SHORTFALL = 0.1


def _protocol_coverage_warnings(cal: dict, level: float, phi_given: bool) -> list[str]:
    """Warnings for a preparation the calibration has not seen: the series whose leave-one-series-out
    coverage (recorded by ``benchmarks/calibrate_infer.py --write`` in the provenance) fell short."""
    cv = (cal.get("provenance") or {}).get("cross_validation") or {}
    by = cv.get("series_out_coverage_90_by_series_" + ("with_phi" if phi_given else "without_phi"))
    if not by or abs(level - 0.9) > 1e-9:  # the recorded coverages are those of the 90 % interval
        return []
    short = {s: c for s, c in by.items() if c < 0.9 - COVERAGE_SHORTFALL}
    if not short:
        return []
    named = ", ".join(f"{s} {100 * c:.0f} %" for s, c in sorted(short.items()))
    return [f"left out of the fit, these calibrated preparations had fewer of their states inside the 90 % "
            f"interval than 90 %: {named} (leave-one-series-out): a preparation unlike the calibrated ones "
            "can lie outside this interval"]  # fmt: skip


def series_coverage(result: dict) -> dict:
    """Per series, the fraction of held-out rows of a :func:`cross_validate` result inside their interval."""
    by: dict = {}
    for r in result["rows"]:
        by.setdefault(str(r["series"]), []).append(r["z_lo"] <= r["z_true"] <= r["z_hi"])
    return {s: float(np.mean(v)) for s, v in sorted(by.items())}


def cross_validate(results, *, fold: str = "sample", use_phi: bool = True, level: float = 0.9, **fit_kw) -> dict:
    """Leave-one-``fold``-out check: fit on the other folds, infer z* of every held-out row from its B, G, P (Φ).

    Returns ``coverage`` (fraction of rows whose true z* lies in the reported
    ``level`` interval), ``within_sd`` (fraction within one reported s.d.),
    ``mean_abs_error``, ``n`` and ``rows`` (truth and estimate per row).
    """
    df = _table(results)
    if fold not in df.columns:
        raise ParameterError(f"fold = {fold!r} is not a column of the results table")
    d = df[df["variant"] == "standard"] if "variant" in df.columns else df
    d = d[np.isfinite(d[["B", "G", "z_star", "phi", "pressure"]].astype(float)).all(axis=1)]
    rows = []
    for key in sorted(d[fold].unique()):
        cal = fit_calibration(d[d[fold] != key], **fit_kw)
        for _, r in d[d[fold] == key].iterrows():
            # leaving a series out, its preparation is unknown to the fit; leaving a sample out, it is known
            proto = None if fold == "series" else r.get("series")
            est = infer_z(float(r["pressure"]), B=float(r["B"]), G=float(r["G"]), protocol=proto,
                          phi=float(r["phi"]) if use_phi else None, calibration=cal, level=level)  # fmt: skip
            rows.append({
                fold: key.item() if hasattr(key, "item") else key, "series": r.get("series"),
                "pressure": float(r["pressure"]), "z_true": float(r["z_star"]),
                "z_est": est["z_star"], "z_sd": est["z_star_sd"], "z_lo": est["z_star_lo"], "z_hi": est["z_star_hi"],
                "in_range": est["in_range"],
            })  # fmt: skip
    if not rows:
        raise ParameterError("no usable rows for cross-validation")
    zt = np.array([r["z_true"] for r in rows])
    ze = np.array([r["z_est"] for r in rows])
    inside = np.array([r["z_lo"] <= r["z_true"] <= r["z_hi"] for r in rows])
    within = np.abs(ze - zt) <= np.array([r["z_sd"] for r in rows])
    return {
        "coverage": float(inside.mean()), "within_sd": float(within.mean()),
        "mean_abs_error": float(np.abs(ze - zt).mean()), "n": len(rows), "level": level, "rows": rows,
    }  # fmt: skip
