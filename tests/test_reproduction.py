"""The reproduction report: its verdicts on synthetic tables, and the committed report against its tables."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from beadpack.core.errors import ParameterError
from beadpack.study.report import DIFFERS, MATCH, UNTESTED, build_report, evaluate, load_claims, render

ROOT = Path(__file__).resolve().parents[1]
TABLES = ROOT / "docs" / "reproduction"
REPORT = ROOT / "docs" / "reproduction.md"


def _tables(phi_A=(0.637, 0.638, 0.639)) -> dict:
    rows = []
    for s, phi in enumerate(phi_A, start=1):
        for lev, P in enumerate((1e4, 1e5, 1e6), start=1):
            G = 1e8 * (P / 1e4) ** 0.4 * (1 + 0.01 * s)
            rows.append({"series": "A", "variant": "standard", "branch": "up", "sample": s, "level": lev,
                         "P_target": P, "phi": phi, "G": G, "B": 2 * G})  # fmt: skip
            rows.append({"series": "D", "variant": "standard", "branch": "up", "sample": s, "level": lev,
                         "P_target": P, "phi": phi - 0.04, "G": G / 2, "B": 2 * G})  # fmt: skip
    return {"results": pd.DataFrame(rows), "triaxial": None}


def _claim(**kw) -> dict:
    base = {"id": "t", "section": "III", "figure": None, "quote": "q", "kind": "value", "quantity": "phi",
            "quantity2": None, "series": "A", "variant": "standard", "branch": "up", "table": "results",
            "P": 1e4, "value": 0.638, "uncertainty": None, "tolerance": 0.0005}  # fmt: skip
    return {**base, **kw}


def test_value_match_and_differ():
    t = _tables()
    assert evaluate(_claim(), t).verdict == MATCH
    assert evaluate(_claim(value=0.60), t).verdict == DIFFERS
    # the "3 kPa" of the text is not a level here (nearest 10 kPa is beyond the level factor)
    assert evaluate(_claim(P=3e2), t).verdict == UNTESTED


def test_range_ratio_compare_exponent():
    t = _tables()
    assert evaluate(_claim(kind="range", value=None, low=0.63, high=0.64), t).verdict == MATCH
    assert evaluate(_claim(kind="ratio", quantity="B", quantity2="G", value=2.0, tolerance=1e-9), t).verdict == MATCH
    assert evaluate(_claim(kind="compare", series="D", series2="A", relation="<"), t).verdict == MATCH
    assert evaluate(_claim(kind="compare", series="D", series2="A", relation=">"), t).verdict == DIFFERS
    ex = _claim(kind="exponent", quantity="G", value=0.4, tolerance=0.01, P=None, P_low=1e4, P_high=1e6)
    assert evaluate(ex, t).verdict == MATCH
    assert evaluate({**ex, "value": 0.5}, t).verdict == DIFFERS
    assert evaluate(_claim(kind="trend", quantity="G", relation="increasing", P=None), t).verdict == MATCH


def _contrast(**kw) -> dict:
    base = {"kind": "contrast", "quantity": "G", "series": "A", "other": {"series": "D"}, "P": None, "value": None,
            "combine": "ratio", "levels": "mean", "tolerance": 0.0}  # fmt: skip
    return _claim(**{**base, **kw})


def test_contrast_between_series_and_within_rows():
    """G_D = G_A/2 and Φ_D = Φ_A − 0.04 at every level of every sample; both grow as P^0.4."""
    t = _tables()
    ratio = evaluate(_contrast(value=2.0, tolerance=1e-9), t)
    assert ratio.verdict == MATCH and ratio.measured.startswith("2 ")
    assert evaluate(_contrast(value=2.1), t).verdict == DIFFERS
    diff = _contrast(quantity="phi", combine="difference", value=0.04, tolerance=1e-9)
    assert evaluate(diff, t).verdict == MATCH
    # the worst level against a band: every level's ratio is 2
    assert evaluate(_contrast(levels="worst", low=1.9, high=2.1), t).verdict == MATCH
    assert evaluate(_contrast(levels="worst", low=1.0, high=1.5), t).verdict == DIFFERS
    # the same exponent on both sides; a flat ratio has no trend
    assert evaluate(_contrast(levels="exponent", combine="difference", value=0.0, tolerance=1e-9), t).verdict == MATCH
    assert evaluate(_contrast(levels="trend", high=-0.01), t).verdict == DIFFERS
    # within the same rows: B/G against G/G, series by series
    rows = _contrast(quantity="B", quantity2="G", other={"quantity": "G", "quantity2": "G"}, value=2.0, tolerance=1e-9)
    assert evaluate(rows, t).verdict == MATCH
    assert evaluate(_contrast(other={"series": "Z"}), t).verdict == UNTESTED
    with pytest.raises(ParameterError, match="difference only"):
        evaluate(_contrast(levels="exponent", combine="ratio"), t)  # a ratio of slopes is not offered


def test_correlation_of_two_columns():
    t = _tables()
    rho = _claim(kind="correlation", quantity="B", x="G", P=None, value=None, low=0.99)
    assert evaluate(rho, t).verdict == MATCH  # B = 2G: ranks agree exactly
    assert evaluate({**rho, "low": None, "high": -0.5}, t).verdict == DIFFERS


def test_unloading_branches_become_rows_and_the_nearest_is_chosen():
    import json

    from beadpack.study.report import unloading_points

    tri = pd.DataFrame([{"series": "D", "programme": "unloading", "branch": "up", "variant": "standard", "sample": s,
                         "P_target": 1e5, "unloading": json.dumps([
                             {"eps1_start": 1e-5, "q_reversal_over_P": 0.02, "irreversible_fraction": 0.1 * s},
                             {"eps1_start": 1e-4, "q_reversal_over_P": 0.15, "irreversible_fraction": 0.4 * s}])}
                        for s in (1, 2)])  # fmt: skip
    points = unloading_points(tri)
    assert len(points) == 4 and set(points["sample"]) == {1, 2}
    t = {"results": _tables()["results"], "unloading": points}
    c = _claim(table="unloading", series="D", P=1e5, quantity="irreversible_fraction", tolerance=1e-9,
               nearest={"q_reversal_over_P": 0.1})  # fmt: skip
    row = evaluate({**c, "value": 0.6}, t)  # (0.4 + 0.8)/2, the branches reversed nearest q/σ₃ = 0.1
    assert row.verdict == MATCH and row.n_samples == 2
    assert evaluate({**c, "value": 0.15}, t).verdict == DIFFERS  # the first branches' mean
    assert unloading_points(None) is None


def test_a_sample_still_running_is_left_out_of_a_range_average():
    t = _tables()
    r = t["results"]
    running = r[~((r["sample"] == 3) & (r["level"] > 1))]  # sample 3 has only its first level
    whole = r[(r["sample"] < 3) & (r["series"] == "A")].groupby("sample")["G"].mean().mean()  # 1 and 2, all levels
    c = _claim(quantity="G", P=None, P_low=1e4, P_high=1e6, value=whole, tolerance=1e-6 * whole)
    row = evaluate(c, {"results": running, "triaxial": None})
    assert row.verdict == MATCH and row.n_samples == 2


def test_missing_data_is_not_tested():
    t = _tables()
    assert evaluate(_claim(series="Z"), t).verdict == UNTESTED
    assert evaluate(_claim(quantity="no_such_column"), t).verdict == UNTESTED
    assert evaluate(_claim(table="triaxial"), t).verdict == UNTESTED
    assert evaluate(_claim(kind="claim"), t).verdict == UNTESTED


def test_a_differing_row_points_to_where_it_is_examined(tmp_path):
    t = _tables()
    where = ["triaxial.md", "What sets C's order"]
    assert evaluate(_claim(value=0.60, discussed=where), t).note == (
        'examined in [triaxial.md](triaxial.md), "What sets C\'s order"'
    )
    assert evaluate(_claim(discussed=where), t).note == ""  # a match needs no pointer
    bad = {"format": "beadpack-paper-claims", "items": [_claim(discussed="triaxial.md")]}
    (tmp_path / "c.json").write_text(json.dumps(bad), encoding="utf-8")
    with pytest.raises(ParameterError, match="discussed"):
        load_claims(tmp_path / "c.json")


def test_render_is_deterministic():
    t = _tables()
    rows = [evaluate(_claim(id=f"c{k}", value=0.638 + 0.01 * k), t) for k in range(3)]
    assert render(rows) == render(rows)
    assert "1 match" in render(rows).replace("**", "")


def test_shipped_claims_load():
    data = load_claims()
    kinds = {it["kind"] for it in data["items"]}
    assert len(data["items"]) >= 40
    assert sum(it["kind"] != "claim" for it in data["items"]) >= 40
    assert kinds <= {"value", "range", "ratio", "compare", "exponent", "zero", "trend", "contrast", "correlation",
                     "claim"}  # fmt: skip


@pytest.mark.skipif(not (TABLES / "results.csv").is_file(), reason="no committed campaign tables")
def test_committed_report_matches_its_tables():
    """docs/reproduction.md is what `beadpack report docs/reproduction` makes of the committed tables."""
    text, rows = build_report(TABLES)
    assert len(rows) >= 40
    assert REPORT.read_text(encoding="utf-8") == text, "docs/reproduction.md drifted: rerun `beadpack report`"


def test_report_rows_are_finite_text():
    t = _tables()
    row = evaluate(_claim(), t)
    assert "nan" not in row.measured.lower() and np.isfinite(row.n_samples)
