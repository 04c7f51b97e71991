"""z* from moduli or wave speeds (beadpack.infer): synthetic calibrations with a known truth."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from beadpack.core.errors import ParameterError
from beadpack.core.material import GLASS
from beadpack.study.infer import cross_validate, fit_calibration, infer_z, load_calibration, predict, save_calibration

UNIT = GLASS.E_tilde ** (2 / 3)
B_SLOPE = 0.5 / (3 * math.pi) ** (2 / 3) * 0.9  # eq. (23) reduced (eq. 25), 10 % below B^e
G_SLOPE, G_X0 = 0.55, (4.0 * 0.6) ** (2 / 3)  # g_r vanishing at z*Φ = 2.4 (shear modulus singular near z* = 4)
NOISE = 0.004


def truth(z, phi):
    X = (z * phi) ** (2 / 3)
    return B_SLOPE * X, G_SLOPE * (X - G_X0)


def synthetic(n, seed, noise=NOISE):
    """Rows of a tidy table from the model above: z* in [4.3, 6.4], Φ in [0.58, 0.64], P in [10 kPa, 10 MPa]."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(4.3, 6.4, n)
    phi = rng.uniform(0.58, 0.64, n)
    P = 10 ** rng.uniform(4, 7, n)
    b, g = truth(z, phi)
    b = b + noise * rng.standard_normal(n)
    g = g + noise * rng.standard_normal(n)
    unit = UNIT * P ** (1 / 3)
    return pd.DataFrame({
        "series": np.where(z > 5.5, "A", "D"), "variant": "standard", "sample": rng.integers(1, 6, n),
        "branch": "up", "pressure": P, "phi": phi, "z_star": z, "b_r": b, "g_r": g, "B": b * unit, "G": g * unit,
    })  # fmt: skip


@pytest.fixture(scope="module")
def cal():
    return fit_calibration(synthetic(400, 1), provenance={"source": "synthetic test model"})


@pytest.fixture(scope="module")
def cal_x():
    """The model of eq. 23 alone: b_r, g_r linear in X."""
    return fit_calibration(synthetic(400, 1), terms=("1", "X"))


def test_fit_recovers_the_model(cal_x):
    cal = cal_x
    for k, (c0, c1) in {"b_r": (0.0, B_SLOPE), "g_r": (-G_SLOPE * G_X0, G_SLOPE)}.items():
        c = np.array(cal["coef"][k])
        sd = np.sqrt(np.diag(cal["coef_cov"][k]))
        assert abs(c[0] - c0) < 4 * sd[0] and abs(c[1] - c1) < 4 * sd[1]
        assert cal["residual_sd"][k] == pytest.approx(NOISE, rel=0.15)
    assert cal["ranges"]["z_star"][0] >= 4.3 and cal["ranges"]["z_star"][1] <= 6.4
    pr = predict(cal, 5.0, 0.6)
    assert pr["b_r"] == pytest.approx(truth(5.0, 0.6)[0], abs=3 * NOISE / math.sqrt(400) * 5)


def test_round_trip_from_moduli_within_reported_uncertainty(cal):
    held = synthetic(60, 7)
    inside = within = 0
    errs = []
    for _, r in held.iterrows():
        est = infer_z(r.pressure, B=r.B, G=r.G, phi=r.phi, calibration=cal)
        inside += est["z_star_lo"] <= r.z_star <= est["z_star_hi"]
        within += abs(est["z_star"] - r.z_star) <= est["z_star_sd"]
        errs.append(est["z_star"] - r.z_star)
    assert inside / len(held) >= 0.8  # 90 % intervals
    assert 0.5 <= within / len(held) <= 0.9  # ~68 % within one s.d. (not absurdly wide)
    assert abs(np.mean(errs)) < 0.05
    # the truth is recovered to a few hundredths: the noise on g_r is small
    assert np.sqrt(np.mean(np.square(errs))) < 0.15


def test_round_trip_from_wave_speeds_without_phi(cal):
    held = synthetic(30, 11)
    inside = 0
    for _, r in held.iterrows():
        rho = r.phi * GLASS.rho
        VS = math.sqrt(r.G / rho)
        VP = math.sqrt((r.B + 4 / 3 * r.G) / rho)
        est = infer_z(r.pressure, VP=VP, VS=VS, calibration=cal, rel_error=0.001)
        inside += est["z_star_lo"] <= r.z_star <= est["z_star_hi"]
        assert not est["phi_given"]
    assert inside / len(held) >= 0.8


def test_more_measurement_error_widens_the_interval(cal):
    z, phi, P = 5.2, 0.61, 2e5
    b, g = truth(z, phi)
    unit = UNIT * P ** (1 / 3)
    e0 = infer_z(P, B=b * unit, G=g * unit, phi=phi, calibration=cal)
    e1 = infer_z(P, B=b * unit, G=g * unit, phi=phi, calibration=cal, rel_error=0.05)
    assert e0["z_star"] == pytest.approx(z, abs=0.1)
    assert e1["z_star_sd"] > 2 * e0["z_star_sd"]
    assert e0["in_range"] and not e0["warnings"]
    # ν of the input follows eq. (22)
    assert e0["nu"] == pytest.approx((3 * b - 2 * g) / (6 * b + 2 * g))


def test_out_of_range_is_flagged(cal):
    unit = UNIT * 1e5 ** (1 / 3)
    b, g = truth(7.5, 0.62)  # beyond the calibrated z*
    est = infer_z(1e5, B=b * unit, G=g * unit, phi=0.62, calibration=cal)
    assert not est["in_range"] and any("outside the calibrated range" in w for w in est["warnings"])
    b, g = truth(5.0, 0.6)
    est = infer_z(1e9, B=b * UNIT * 1e9 ** (1 / 3), G=g * UNIT * 1e9 ** (1 / 3), phi=0.6, calibration=cal)
    assert not est["in_range"] and any("calibrated pressures" in w for w in est["warnings"])
    est = infer_z(1e5, B=b * unit, G=g * unit, phi=0.70, calibration=cal)
    assert not est["in_range"] and any("solid fractions" in w for w in est["warnings"])
    est = infer_z(1e5, B=b * unit, G=3 * b * unit, phi=0.6, calibration=cal)  # G/B impossible for the model
    assert not est["in_range"] and any("do not fit" in w for w in est["warnings"])


@pytest.mark.parametrize(
    "kw, words",
    [
        ({}, "either the wave speeds"),
        ({"VP": 500.0, "VS": 300.0, "B": 1e8, "G": 1e8}, "one pair"),
        ({"VP": 500.0}, "vp and vs must both"),
        ({"B": 1e8}, "B and G must both"),
        ({"VP": 300.0, "VS": 300.0}, "must exceed sqrt(4/3)"),
        ({"B": -1e8, "G": 1e8}, "B = -100000000.0"),
        ({"B": 1e8, "G": 1e8, "phi": 0.9}, "phi = 0.9"),
        ({"B": 1e8, "G": 1e8, "rel_error": -0.1}, "rel_error"),
    ],
)
def test_bad_input(cal, kw, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(").replace(")", r"\)")):
        infer_z(1e5, calibration=cal, **kw)
    with pytest.raises(ParameterError, match="pressure"):
        infer_z(-1.0, B=1e8, G=1e8, calibration=cal)


def test_calibration_files(cal, tmp_path):
    f = save_calibration(cal, tmp_path / "cal.json")
    assert load_calibration(f)["coef"] == cal["coef"]
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ParameterError, match="format"):
        load_calibration(tmp_path / "bad.json")
    with pytest.raises(ParameterError, match="lacks column"):
        fit_calibration(pd.DataFrame({"b_r": [1.0]}))


def test_default_calibration_is_shipped_with_provenance():
    cal = load_calibration()
    prov = cal["provenance"]
    assert prov.get("campaign") and prov.get("n") and prov.get("series")
    z0, z1 = cal["ranges"]["z_star"]
    zm, phim = 0.5 * (z0 + z1), float(np.mean(cal["ranges"]["phi"]))
    P = math.sqrt(cal["ranges"]["pressure"][0] * cal["ranges"]["pressure"][1])
    pr = predict(cal, zm, phim)
    unit = UNIT * P ** (1 / 3)
    est = infer_z(P, B=float(pr["b_r"]) * unit, G=float(pr["g_r"]) * unit, phi=phim)
    assert est["z_star_lo"] <= zm <= est["z_star_hi"] and est["in_range"]


def test_cross_validate_synthetic():
    res = cross_validate(synthetic(150, 3), fold="sample")
    assert res["n"] == 150 and res["coverage"] >= 0.8


def test_unknown_preparation_widens_the_interval():
    """Leaving a series out, its scatter about the others' fit is learnt (protocol_cov) and widens the
    interval of a preparation the calibration has not seen; a known one keeps the narrow interval."""
    rows = []
    rng = np.random.default_rng(3)
    # each preparation covers its own z* range and sits off the common curve by its own offset
    spec = {"A": (5.8, 6.3, 0.04), "B": (5.2, 5.7, -0.04), "C": (4.6, 5.1, 0.04), "D": (4.2, 4.5, -0.04)}
    for k, (s, (z0, z1, off)) in enumerate(spec.items()):
        for z in np.linspace(z0, z1, 10):
            phi = 0.60 + 0.005 * k
            b, g = truth(z, phi)
            rows.append({"series": s, "variant": "standard", "z_star": z, "phi": phi, "pressure": 1e5,
                         "b_r": b * (1 + off + 0.002 * rng.standard_normal()), "g_r": g + off})  # fmt: skip
    cal = fit_calibration(pd.DataFrame(rows))
    assert np.all(np.linalg.eigvalsh(np.asarray(cal["protocol_cov"])) >= 0)
    b, g = truth(5.4, 0.61)
    unit = UNIT * 1e5 ** (1 / 3)
    kw = {"B": b * 0.96 * unit, "G": (g - 0.04) * unit, "phi": 0.61, "calibration": cal}
    seen = infer_z(1e5, protocol="B", **kw)
    unseen = infer_z(1e5, protocol="Z", **kw)
    assert seen["protocol_known"] and not unseen["protocol_known"]
    assert unseen["z_star_sd"] > 1.3 * seen["z_star_sd"]
    assert "not one the calibration was fitted on" in unseen["protocol_note"]


def test_unknown_preparation_names_the_series_the_others_could_not_predict(cal):
    """The calibration records each series' leave-one-series-out coverage; for an unknown preparation,
    infer names those that fell short of the 90 % interval, and says nothing for a known one."""
    cv = {"series_out_coverage_90_by_series_with_phi": {"A": 1.0, "A0": 0.59, "D": 0.85},
          "series_out_coverage_90_by_series_without_phi": {"A": 1.0, "A0": 0.95, "D": 0.9}}  # fmt: skip
    c = dict(cal, provenance={"cross_validation": cv})
    b, g = truth(5.4, 0.61)
    unit = UNIT * 1e5 ** (1 / 3)
    kw = {"B": b * unit, "G": g * unit, "calibration": c}
    unseen = infer_z(1e5, phi=0.61, **kw)
    (msg,) = [w for w in unseen["warnings"] if "leave-one-series-out" in w]
    assert "A0 59 %" in msg and "D" not in msg.split(":")[1] and "A 100" not in msg  # only A0 fell short
    assert not [w for w in infer_z(1e5, phi=0.61, protocol="A", **kw)["warnings"] if "leave-one" in w]
    assert not [w for w in infer_z(1e5, **kw)["warnings"] if "leave-one" in w]  # without Φ none fell short
    assert not [w for w in infer_z(1e5, phi=0.61, level=0.8, **kw)["warnings"] if "leave-one" in w]
