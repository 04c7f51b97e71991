"""The reproduction report (``beadpack report RESULTS``): the paper's statements against the campaign's tables.

Every quantitative statement of §III–VII is an item of ``beadpack/data/paper_claims.json`` (its quotation,
the paper's value, range or relation, and the tolerance its printed precision allows).  :func:`evaluate`
measures each one on the tidy tables of a campaign (``results``, ``triaxial``) and gives a verdict;
:func:`render` writes the Markdown.  Nothing in the report is typed by hand: rebuilding it from the same
tables gives the same bytes (``tests/test_reproduction.py`` checks the committed one).

Kinds of statement.  ``value``, ``range`` and ``ratio`` (of two columns): per-sample values at a level or
over a pressure range; ``compare``: one quantity in two series, by a relation; ``exponent``, ``zero`` and
``trend``: fitted over the levels, bootstrapped over samples; ``contrast``: one selection against another
(``other`` replaces its series, branch, variant or quantities), level by level, combined by ``combine``
(ratio, difference, excess_error) and reduced by ``levels`` (mean, worst, trend, exponent); ``correlation``:
the Spearman rank correlation of ``quantity`` with ``x`` over the states; ``claim``: qualitative, untested.

Verdicts.  *match*: the measured mean is within the paper's tolerance widened by twice the standard error
of the mean over samples (or the bootstrap s.d. of a fitted value); *differs*: outside it; *not tested*:
the tables lack the data, or the statement is qualitative.  The rule is printed in the report.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError

#: the tables a report reads (CSV in a tables folder, or parquet in a campaign folder)
TABLES = ("results", "summary", "triaxial", "triaxial_curves", "paths")
#: verdict words
MATCH, DIFFERS, UNTESTED = "match", "differs", "not tested"
#: two levels are the same pressure when within this factor (the paper's "3 kPa" is the 3.16 kPa level)
LEVEL_FACTOR = 1.25


@dataclass(frozen=True)
class Row:
    """One line of the report."""

    id: str
    section: str
    figure: str
    statement: str
    paper: str
    measured: str
    n_samples: int
    verdict: str
    note: str

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------


def load_claims(path: str | Path | None = None) -> dict:
    """The paper's statements (default: the shipped ``beadpack/data/paper_claims.json``)."""
    if path is None:
        text = resources.files("beadpack").joinpath("data/paper_claims.json").read_text(encoding="utf-8")
    else:
        text = Path(path).read_text(encoding="utf-8")
    data = json.loads(text)
    if data.get("format") != "beadpack-paper-claims":
        raise ParameterError(f"claims file {path}: format is {data.get('format')!r}, not 'beadpack-paper-claims'")
    ids = [it["id"] for it in data["items"]]
    if len(set(ids)) != len(ids):
        raise ParameterError(f"claims file {path}: repeated ids {sorted({i for i in ids if ids.count(i) > 1})}")
    for it in data["items"]:
        where = it.get("discussed")
        if where is not None and not (isinstance(where, list) and len(where) == 2 and all(
                isinstance(x, str) and x for x in where)):  # fmt: skip
            raise ParameterError(f"claims file {path}: item {it['id']}: discussed = {where!r} must be "
                                 "[document, section], two non-empty strings")  # fmt: skip
    return data


def read_tables(folder: str | Path) -> dict:
    """The campaign tables of a folder (``NAME.parquet`` or ``NAME.csv``); absent ones are None.  Derived:
    ``unloading``, one row per unloading branch (:func:`unloading_points`)."""
    from beadpack.study.tables import read_table

    folder = Path(folder)
    if not folder.is_dir():
        raise ParameterError(f"results = {folder} is not a folder of campaign tables")
    out = {name: read_table(folder, name) for name in TABLES}
    if out["results"] is None:
        raise ParameterError(f"results = {folder} holds no results.csv or results.parquet")
    out["unloading"] = unloading_points(out["triaxial"])
    return out


def unloading_points(triaxial):
    """One row per unloading branch of the triaxial tests (Fig. 16): the test's series, sample, programme,
    branch and P_target, and the branch's record (``unloading_slope_over_E``, ``irreversible_fraction``,
    ``q_reversal_over_P``, ...); None when no test unloaded."""
    import pandas as pd

    if triaxial is None or "unloading" not in triaxial.columns:
        return None
    keys = [k for k in ("series", "sample", "programme", "branch", "P_target", "variant") if k in triaxial.columns]
    rows = []
    for _, t in triaxial.dropna(subset=["unloading"]).iterrows():
        points = json.loads(t["unloading"]) if isinstance(t["unloading"], str) else list(t["unloading"])
        rows += [{**{k: t[k] for k in keys}, **{k: v for k, v in p.items() if not isinstance(v, list | dict)}}
                 for p in points]  # fmt: skip
    return pd.DataFrame(rows) if rows else None


def export_tables(campaign: str | Path, out_dir: str | Path, *, force: bool = False) -> list[str]:
    """Copy a campaign's tidy tables (CSV) and its provenance into ``out_dir`` (e.g. docs/reproduction/)."""
    import pandas as pd

    from beadpack.io.atomic import atomic_write_json, atomic_write_text

    campaign, out_dir = Path(campaign), Path(out_dir)
    if not (campaign / "campaign.json").is_file():
        raise ParameterError(f"campaign = {campaign} is not a campaign output folder (no campaign.json)")
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name in TABLES:
        src = campaign / f"{name}.parquet"
        if not src.is_file():
            continue
        dst = out_dir / f"{name}.csv"
        if dst.exists() and not force:
            raise ParameterError(f"output = {dst} exists; refusing to overwrite it (use --force)")
        # curves at 10 significant digits (they are drawn, not computed on): a tenth of the bytes in the repository
        fmt = "%.10g" if name == "triaxial_curves" else None
        written.append(str(atomic_write_text(dst, pd.read_parquet(src).to_csv(index=False, float_format=fmt))))
    meta = json.loads((campaign / "campaign.json").read_text())
    prov = {"campaign": meta.get("spec", {}).get("name"), "hash": meta.get("hash"), "code": meta.get("code"),
            "version": meta.get("version"), "spec": meta.get("spec"), "cost": campaign_cost(campaign)}  # fmt: skip
    written.append(str(atomic_write_json(out_dir / "provenance.json", prov)))
    log = campaign / "campaign.log"
    if log.is_file():
        shutil.copyfile(log, out_dir / "campaign.log")
        written.append(str(out_dir / "campaign.log"))
    return written


def campaign_cost(campaign: str | Path) -> dict:
    """Worker hours (the steps' wall times, summed over the step records), per kind, and the steps done.

    A step runs on one worker with one thread, so on a machine with a free core per worker this is its CPU
    time; on a shared machine it is more."""
    by_kind: dict[str, float] = {}
    done = 0
    for f in sorted(Path(campaign).glob("steps/**/*.json")):
        rec = json.loads(f.read_text())
        kind = str(rec.get("kind", "?"))
        kind = "triaxial" if kind.startswith("triaxial") else kind
        by_kind[kind] = by_kind.get(kind, 0.0) + float(rec.get("seconds") or 0.0)
        done += 1
    return {"steps_done": done, "worker_hours": sum(by_kind.values()) / 3600.0,
            "worker_hours_by_kind": {k: v / 3600.0 for k, v in sorted(by_kind.items())}}  # fmt: skip


# ---------------------------------------------------------------------------
# measuring one statement
# ---------------------------------------------------------------------------


def _as_list(v) -> list | None:
    if v is None:
        return None
    return list(v) if isinstance(v, list | tuple) else [v]


def _select(tables: dict, c: dict):
    t = tables.get(c.get("table") or "results")
    if t is None:
        return None, f"no {c.get('table') or 'results'} table"
    d = t
    if "variant" in d.columns:
        d = d[d["variant"] == (c.get("variant") or "standard")]
    br = c.get("branch") or "up"
    if br != "both" and "branch" in d.columns:
        d = d[d["branch"] == br]
    if c.get("programme") and "programme" in d.columns:  # one table name, or several that run the same test
        d = d[d["programme"].isin(_as_list(c["programme"]))]
    return d, ""


def _at_pressure(d, P: float | None):
    if P is None or d.empty:
        return d
    levels = np.unique(d["P_target"].to_numpy(float))
    k = int(np.argmin(np.abs(np.log(levels / P))))
    if abs(math.log(levels[k] / P)) > math.log(LEVEL_FACTOR):
        return d.iloc[0:0]
    return d[np.isclose(d["P_target"], levels[k], rtol=1e-9)]


def _pick(d, c: dict):
    """The rows of the claim's series at its level ``P``, or over its range ``P_low``–``P_high``."""
    series = _as_list(c.get("series"))
    if series is not None:
        d = d[d["series"].isin(series)]
    return _at_pressure(d, c.get("P")) if c.get("P") is not None else _in_range(d, c.get("P_low"), c.get("P_high"))


def _in_range(d, lo: float | None, hi: float | None):
    if lo is not None:
        d = d[d["P_target"] >= lo / LEVEL_FACTOR]
    if hi is not None:
        d = d[d["P_target"] <= hi * LEVEL_FACTOR]
    return d


def _nearest(d, c: dict):
    """``nearest = {column: value}``: per sample, the row whose column is nearest the value (in log)."""
    if not c.get("nearest") or d.empty:
        return d
    ((col, target),) = c["nearest"].items()
    if col not in d.columns:
        return d.iloc[0:0]
    dist = np.abs(np.log(d[col].astype(float).abs() / float(target)))
    return d.loc[dist.groupby(d["sample"]).idxmin().to_numpy()]


def _complete_samples(d):
    """Over several levels, only the samples of a series that have all of its levels there: a sample still
    running would otherwise average its early levels against the others' whole range."""
    if d.empty or not {"series", "sample", "P_target"} <= set(d.columns) or d["P_target"].nunique() < 2:
        return d
    levels = d.groupby("series")["P_target"].transform("nunique")
    have = d.groupby(["series", "sample"])["P_target"].transform("nunique")
    return d[have == levels]


def _values(d, c: dict):
    """Per-sample values of the quantity (a ratio for kind ``ratio``), averaged over the chosen levels."""
    d = _complete_samples(_nearest(d, c))
    q, q2 = c["quantity"], c.get("quantity2")
    for col in (q, q2):
        if col is not None and col not in d.columns:
            return None, f"no column {col}"
    v = d[q].astype(float) if q2 is None else d[q].astype(float) / d[q2].astype(float)
    per = v.groupby(d["sample"]).mean() if "sample" in d.columns else v
    per = per[np.isfinite(per)]
    return (per.to_numpy(), "") if per.size else (None, f"no finite {q}" + (f"/{q2}" if q2 else ""))


def _fmt(x: float) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"


def _mean_sd(v: np.ndarray) -> tuple[float, float, float]:
    m = float(np.mean(v))
    sd = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
    sem = sd / math.sqrt(v.size) if v.size > 1 else 0.0
    return m, sd, sem


def _measured(m: float, sd: float) -> str:
    return _fmt(m) + ("" if not math.isfinite(sd) else f" ± {_fmt(sd)}")


def _paper_text(c: dict) -> str:
    kind = c["kind"]
    banded = ("range", "ratio", "contrast", "correlation", "exponent")  # a value, or else a band [low, high]
    if kind in ("value", "zero") or (kind in banded and c.get("value") is not None):
        u = c.get("uncertainty")
        return _fmt(c["value"]) + (f" ± {_fmt(u)}" if u is not None else "")
    if kind in banded:
        lo, hi = c.get("low"), c.get("high")
        return f"[{_fmt(lo) if lo is not None else '−∞'}, {_fmt(hi) if hi is not None else '∞'}]"
    if kind == "compare":
        s2 = c.get("series2")
        return f"{c['quantity']}({_series_text(c['series'])}) {c['relation']} {c['quantity']}({_series_text(s2)})"
    if kind == "trend":
        return f"{c['quantity']} {c['relation']} with P"
    return "(qualitative)"


def _series_text(s) -> str:
    return "/".join(_as_list(s) or ["all"])


def _lowest(c: dict) -> int | None:
    if c.get("lowest") is not None:
        return int(c["lowest"])
    m = re.search(r"(\d+)\s+(lowest|leftmost|smallest)", str(c.get("fit") or ""))
    return int(m.group(1)) if m else None


#: how a contrast combines the two sides' level means a and b
_COMBINE = {
    "ratio": lambda a, b: a / b,
    "difference": lambda a, b: a - b,
    "excess_error": lambda a, b: np.abs(a - 1.0) - np.abs(b - 1.0),  # |a − 1| − |b − 1|, a and b ratios to the exact
}
#: how a contrast reduces its per-level values to one number
_LEVELS = ("mean", "worst", "trend", "exponent")


def _band(c: dict) -> tuple[float, float]:
    lo = -math.inf if c.get("low") is None else float(c["low"])
    hi = math.inf if c.get("high") is None else float(c["high"])
    return lo, hi


def _level_key(P) -> np.ndarray:
    """Levels of two selections are the same pressure when their log10 agree to 1e-3 (up and down grids)."""
    return np.round(np.log10(np.asarray(P, float)), 3)


def _side(tables: dict, c: dict, over: dict):
    """One side of a contrast: the rows of ``c`` with the fields of ``over`` replaced; columns series, sample,
    P_target, _v (the quantity, or quantity/quantity2), _key (the level)."""
    cc = {**c, **over}
    if "quantity" in over and "quantity2" not in over:
        cc["quantity2"] = None
    d, why = _select(tables, cc)
    if d is None:
        return None, why
    series = _as_list(cc.get("series"))
    d = _pick(d, cc)
    q, q2 = cc["quantity"], cc.get("quantity2")
    for col in (q, q2):
        if col is not None and col not in d.columns:
            return None, f"no column {col}"
    if d.empty:
        return None, f"no data for series {_series_text(series)}" + (" at this pressure" if cc.get("P") else "")
    v = d[q].astype(float) if q2 is None else d[q].astype(float) / d[q2].astype(float)
    out = d[["series", "sample", "P_target"]].assign(_v=v.to_numpy(), _key=_level_key(d["P_target"]))
    return out[np.isfinite(out["_v"])], ""


def _columns(d, c: dict):
    """The columns a fitted statistic reads: a bootstrap then copies a few columns per replicate, not all."""
    keep = ("series", "sample", "branch", "level", "P_target", c.get("quantity"), c.get("x"))
    return d[[k for k in dict.fromkeys(keep) if k is not None and k in d.columns]]


def _contrast_stat(c: dict):
    """Statistic of a ``contrast``: the two sides' level means combined per level (``combine``), then reduced
    over the levels (``levels``): their mean, the worst level against the band, the slope against log10 P,
    or (``exponent``) the difference of the two sides' log-log slopes against P.  When both sides hold the
    same series, levels are matched series by series (``_grp``)."""
    combine, levels = _COMBINE[c.get("combine") or "ratio"], c.get("levels") or "mean"
    lo, hi = _band(c)

    def stat(df) -> float:
        from beadpack.study.stats import fit_line

        m1 = df[df["_side"] == 1].groupby(["_grp", "_key"])["_v"].mean()
        m2 = df[df["_side"] == 2].groupby(["_grp", "_key"])["_v"].mean()
        if levels == "exponent":
            slopes = []
            for m in (m1, m2):
                m = m[m > 0]
                logP = np.log(10.0) * m.index.get_level_values("_key").to_numpy()
                slopes.append(fit_line(logP, np.log(m.to_numpy()))[1])
            return slopes[0] - slopes[1]
        common = m1.index.intersection(m2.index)
        if common.empty:
            raise ParameterError("the two sides share no pressure level")
        r = np.asarray(combine(m1[common].to_numpy(), m2[common].to_numpy()), float)
        if levels == "mean":
            return float(np.mean(r))
        if levels == "trend":
            return fit_line(common.get_level_values("_key").to_numpy(), r)[1]
        outside = np.maximum(lo - r, r - hi)  # > 0 outside the band; the worst level is the largest
        return float(r[int(np.argmax(outside))])

    return stat


def _contrast(tables: dict, c: dict):
    """The table a contrast is bootstrapped on (both sides, tagged ``_side``), or (None, why)."""
    import pandas as pd

    if (c.get("levels") or "mean") not in _LEVELS or (c.get("combine") or "ratio") not in _COMBINE:
        raise ParameterError(f"claim {c['id']}: levels must be one of {_LEVELS} and combine one of {sorted(_COMBINE)}")
    if c.get("levels") == "exponent" and (c.get("combine") or "difference") != "difference":
        raise ParameterError(f"claim {c['id']}: levels = 'exponent' compares two slopes by their difference only")
    other = c.get("other") or {}
    a, why_a = _side(tables, c, {})
    b, why_b = _side(tables, c, other)
    if a is None or b is None:
        return None, why_a or why_b
    both = pd.concat([a.assign(_side=1), b.assign(_side=2)], ignore_index=True)
    # the same series on both sides: compare series by series (its branches, variants or quantities), then pool
    return both.assign(_grp=both["series"] if "series" not in other else ""), ""


def _contrast_note(c: dict) -> str:
    other = c.get("other") or {}
    side2 = ", ".join(f"{k} {_series_text(v) if k == 'series' else v}" for k, v in other.items())
    what = {"ratio": "ratio", "difference": "difference", "excess_error": "|a−1| − |b−1|"}[c.get("combine") or "ratio"]
    how = {"mean": "mean over levels", "worst": "worst level", "trend": "slope against log10 P",
           "exponent": "difference of the log-log slopes against P"}[c.get("levels") or "mean"]  # fmt: skip
    return f"{what} of level means, a: series {_series_text(c.get('series'))}, b: {side2 or 'the same rows'}; {how}"


def evaluate(c: dict, tables: dict) -> Row:
    """Measure one statement on the tables; its :class:`Row`."""
    from beadpack.study.stats import bootstrap, linear_zero, power_exponent

    base = {"id": c["id"], "section": str(c.get("section") or ""), "figure": str(c.get("figure") or ""),
            "statement": str(c.get("quote") or "").replace("|", "\\|"), "paper": _paper_text(c)}  # fmt: skip

    def row(measured="–", n=0, verdict=UNTESTED, note="") -> Row:
        if verdict == DIFFERS and c.get("discussed"):  # [doc, section]: where the difference is examined
            doc, section = c["discussed"]
            note = "; ".join(x for x in (note, f'examined in [{doc}]({doc}), "{section}"') if x)
        return Row(**base, measured=measured, n_samples=int(n), verdict=verdict, note=note)

    kind = c["kind"]
    if kind == "claim":
        return row(note=str(c.get("note") or "qualitative: not tested from the tables"))
    d, why = _select(tables, c)
    if d is None:
        return row(note=why)
    series = _as_list(c.get("series"))
    tol = float(c.get("tolerance") or 0.0)
    if kind in ("exponent", "zero", "trend"):
        if series is not None:
            d = d[d["series"].isin(series)]
        d = _in_range(d, c.get("P_low"), c.get("P_high"))
        if d.empty:
            return row(note=f"no data for series {_series_text(series)} in this pressure range")
        try:
            if kind == "zero":
                stat = linear_zero(c["x"], c["quantity"], lowest=_lowest(c))
            else:
                stat = power_exponent(c["quantity"])
            est = bootstrap(_columns(d, c).dropna(subset=[c["quantity"]]), stat)
        except (ParameterError, KeyError) as exc:
            return row(note=f"cannot fit: {exc}")
        spread = est.sd if math.isfinite(est.sd) else 0.0
        meas = _measured(est.value, est.sd)
        if kind == "trend":
            ok = (est.value > 0) if c.get("relation") == "increasing" else (est.value < 0)
            return row(f"slope {meas}", est.n_samples, MATCH if ok else DIFFERS,
                       "log-log slope against P; bootstrap over samples")  # fmt: skip
        if c.get("value") is not None:
            ok = abs(est.value - float(c["value"])) <= tol + 2.0 * spread
        else:  # an exponent's band (e.g. below a laboratory's)
            lo, hi = _band(c)
            ok = lo - tol - 2.0 * spread <= est.value <= hi + tol + 2.0 * spread
        return row(meas, est.n_samples, MATCH if ok else DIFFERS, "bootstrap over samples (s.d.)")
    if kind in ("contrast", "correlation"):
        if kind == "contrast":
            d, why = _contrast(tables, c)
            if d is None:
                return row(note=why)
            stat = _contrast_stat(c)
            note = _contrast_note(c)
        else:  # Spearman rank correlation of quantity with x over every state of the series
            from scipy.stats import spearmanr

            if series is not None:
                d = d[d["series"].isin(series)]
            d = _in_range(d, c.get("P_low"), c.get("P_high")).dropna(subset=[c["quantity"], c["x"]])
            if len(d) < 3:
                return row(note=f"no data for series {_series_text(series)}")

            def stat(df, _q=c["quantity"], _x=c["x"]) -> float:
                return float(spearmanr(df[_x], df[_q]).statistic)

            note = f"Spearman rank correlation of {c['quantity']} with {c['x']} over {len(d)} states"
        try:
            est = bootstrap(d if kind == "contrast" else _columns(d, c), stat)
        except (ParameterError, KeyError) as exc:
            return row(note=f"cannot measure: {exc}")
        spread = est.sd if math.isfinite(est.sd) else 0.0
        if c.get("value") is not None:
            ok = abs(est.value - float(c["value"])) <= tol + 2.0 * spread
        else:
            lo, hi = _band(c)
            ok = lo - tol - 2.0 * spread <= est.value <= hi + tol + 2.0 * spread
        return row(_measured(est.value, est.sd), est.n_samples, MATCH if ok else DIFFERS,
                   f"{note}; bootstrap over samples (s.d.)")  # fmt: skip
    if kind == "compare":
        d2 = _at_pressure(d, c.get("P"))
        da, db = d2[d2["series"].isin(series or [])], d2[d2["series"].isin(_as_list(c.get("series2")) or [])]
        for dd, ss in ((da, series), (db, _as_list(c.get("series2")))):
            if dd.empty:
                return row(note=f"no data for series {_series_text(ss)} at this pressure")
        a, wa = _values(da, c)
        b, wb = _values(db, c)
        if a is None or b is None:
            return row(note=wa or wb or "no data")
        ma, sa, _ = _mean_sd(a)
        mb, sb, _ = _mean_sd(b)
        ok = ma < mb if c.get("relation") == "<" else ma > mb
        return row(f"{_measured(ma, sa)} vs {_measured(mb, sb)}", min(a.size, b.size), MATCH if ok else DIFFERS)
    # value, range, ratio: per-sample values at a pressure (or averaged over a pressure range)
    d = _pick(d, c)
    if d.empty:
        return row(note=f"no data for series {_series_text(series)} at this pressure")
    v, why = _values(d, c)
    if v is None:
        return row(note=why)
    m, sd, sem = _mean_sd(v)
    if c.get("value") is not None:
        ok = abs(m - float(c["value"])) <= tol + 2.0 * sem
    else:
        lo = -math.inf if c.get("low") is None else float(c["low"])
        hi = math.inf if c.get("high") is None else float(c["high"])
        ok = lo - tol - 2.0 * sem <= m <= hi + tol + 2.0 * sem
    return row(_measured(m, sd), v.size, MATCH if ok else DIFFERS)


# ---------------------------------------------------------------------------
# the document
# ---------------------------------------------------------------------------

_DEPARTURES = """\
## Where beadpack departs from the printed formulas

- **LRJ, ξ₅ (eq. E1).** The printed ξ₅ lacks a factor 1/z* that the derivation requires; beadpack's `G_lrj`
  uses the consistent form, and `G_lrj_printed` keeps the printed one. The evidence is in
  [estimates.md](estimates.md) (`benchmarks/validate_lrj.py`).
- **Z̃(5/3) (eq. 18).** beadpack evaluates eq. (18) with the ratio r_TN = ‖T‖/N of each contact, as printed;
  the Reuss bound uses it (`B_reuss`), and `B_reuss_paper` keeps the form the paper's Fig. 4 implies. See
  [estimates.md](estimates.md).
- **K⁽²⁾ and the stress term.** The moduli of the tables are K⁽¹⁾-only, as in the paper (§II C). The exact
  Hessian modulus (`moduli --exact`: K⁽¹⁾ + K⁽²⁾ + the stress term of App. C) is discussed in
  [prestress.md](prestress.md).
"""


def render(
    rows: list[Row], *, provenance: dict | None = None, title: str = "Reproduction of Agnolin & Roux III"
) -> str:
    """The Markdown report (deterministic: no clock, no paths of this machine)."""
    counts = {v: sum(r.verdict == v for r in rows) for v in (MATCH, DIFFERS, UNTESTED)}
    prov = provenance or {}
    lines = [f"# {title}", "",
             "<!-- generated by `beadpack report`; do not edit: tests/test_reproduction.py rebuilds it -->", "",
             f"{len(rows)} statements of the paper's §III–VII: **{counts[MATCH]} match**, "
             f"**{counts[DIFFERS]} differ**, **{counts[UNTESTED]} not tested**.", ""]  # fmt: skip
    if prov:
        spec = prov.get("spec") or {}
        cost = prov.get("cost") or {}
        hours = cost.get("worker_hours", float("nan"))
        lines += [f"Campaign `{prov.get('campaign')}` (spec hash `{str(prov.get('hash'))[:12]}`), "
                  f"n = {spec.get('n')}, series {', '.join(spec.get('series', []))}, up to {spec.get('samples')} "
                  f"samples per series; {cost.get('steps_done', '?')} steps done, {hours:.1f} worker hours "
                  "(the steps' wall times summed; one thread per step).", ""]  # fmt: skip
    lines += ["Verdict rule: *match* when the measured mean is within the paper's tolerance (its printed precision, "
              "see `beadpack/data/paper_claims.json`) widened by twice the standard error over samples, or by twice "
              "the bootstrap s.d. of a fitted value; *differs* otherwise; *not tested* when the tables lack the data "
              "or the statement is qualitative. Measured values are mean ± s.d. over samples.", ""]  # fmt: skip
    head = ["id", "§", "fig.", "the paper says", "paper", "measured", "samples", "verdict", "note"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r.id, r.section, r.figure, r.statement, r.paper, r.measured, str(r.n_samples) if r.n_samples else "–",
                 f"**{r.verdict}**" if r.verdict == DIFFERS else r.verdict, r.note.replace("|", "\\|")]  # fmt: skip
        lines.append("| " + " | ".join(c.replace("\n", " ") for c in cells) + " |")
    lines += ["", _DEPARTURES]
    return "\n".join(lines).rstrip() + "\n"


def build_report(results: str | Path, *, claims: str | Path | None = None) -> tuple[str, list[Row]]:
    """The report's Markdown and rows from a folder of campaign tables (or a campaign folder)."""
    folder = Path(results)
    tables = read_tables(folder)
    data = load_claims(claims)
    rows = [evaluate(c, tables) for c in data["items"]]
    prov = None
    if (folder / "provenance.json").is_file():
        prov = json.loads((folder / "provenance.json").read_text())
    return render(rows, provenance=prov), rows
