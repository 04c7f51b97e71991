"""The results of a campaign: the tidy table, its summary over samples, and a Markdown report.

:func:`write_tables` reads the step records of an output folder and writes ``results.{parquet,csv}``
(one row per sample, level and moduli variant: the pressure step's ``eq_*`` columns, the analysis,
the moduli, the triaxial test with the prefix ``triax_``) and ``summary.{parquet,csv}`` (mean and
s.d. over samples), ``triaxial.{parquet,csv}`` when the campaign ran triaxial tests (one row per
test and programme), and ``paths.{parquet,csv}`` when it ran stress paths (one row per stop).
Nested values are flattened by :func:`flatten`; wall-clock times are left out, so identical runs give
identical tables.  Lists too long to expand are stored as JSON text written
by :func:`beadpack.core.records.to_json`, the one JSON coercion of beadpack.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.core.records import to_json
from beadpack.study.plan import build_plan
from beadpack.study.spec import KEY_COLUMNS, CampaignSpec, is_path_kind

# ---------------------------------------------------------------------------
# results: tidy table and summary
# ---------------------------------------------------------------------------

#: keys dropped from the tables: wall-clock times differ between identical runs
_VOLATILE = {"seconds", "wall_time"}
#: 1-D lists up to this length become indexed columns; longer ones a JSON string
_MAX_EXPAND = 16


def _is_volatile(key: str) -> bool:
    # wall-clock times (moduli "seconds", solver "factor_s", triaxial "wall_time")
    return (
        key in _VOLATILE
        or key.endswith(("_seconds", "wall_time"))
        or (key.startswith(("solver_info_", "triax_solver_info_")) and key.endswith("_s"))
    )


def flatten(d: dict, prefix: str = "") -> dict:
    """Flatten a record for a table: dicts recurse (``a_b``), 3×3 → ``k_11``…``k_33``,
    6×6 → ``k_11``…``k_66`` (Voigt), short 1-D lists → ``k_0``…, long lists → JSON text,
    ``None`` → NaN."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if _is_volatile(k) or _is_volatile(key):
            continue
        if isinstance(v, dict):
            out.update(flatten(v, key + "_"))
        elif isinstance(v, list | tuple):
            if v and all(isinstance(r, list | tuple) for r in v):
                if all(len(r) == len(v) for r in v) and len(v) in (3, 6):
                    for a, row in enumerate(v):
                        for b, x in enumerate(row):
                            out[f"{key}_{a + 1}{b + 1}"] = _scalar(x)
                else:
                    out[key] = to_json(v, name=key)
            elif len(v) <= _MAX_EXPAND and all(not isinstance(x, list | tuple | dict) for x in v):
                for a, x in enumerate(v):
                    out[f"{key}_{a}"] = _scalar(x)
            else:
                out[key] = to_json(v, name=key)
        else:
            out[key] = _scalar(v)
    return out


def _scalar(x: Any) -> Any:
    if x is None:
        return math.nan
    if isinstance(x, bool | int | float | str):
        return x
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def _collect_rows(out: Path, plan: list[dict]) -> list[dict]:
    recs = {}
    for t in plan:
        f = out / t["record"]
        if f.is_file():
            recs[t["id"]] = json.loads(f.read_text())
    rows = []
    for t in plan:
        if t["kind"] != "pressure" or t["id"] not in recs:
            continue
        base = t["id"].rsplit("/", 1)[0] + f"/L{t['level']:02d}_"
        prec = recs[t["id"]]
        key = {
            "series": t["series"], "variant": "standard", "sample": t["sample"], "seed": t["seed"],
            "level": t["level"], "branch": t["branch"], "P_target": t["P_target"], "n": t["spec"]["n"],
        }  # fmt: skip
        rep = prec.get("report") or {}
        eq = rep.get("equilibrium") or {}
        common = {
            "eq_converged": rep.get("converged", math.nan), "eq_steps": rep.get("steps", math.nan),
            "eq_inertia_max": rep.get("inertia_max", math.nan),
        }  # fmt: skip
        for k in ("force", "torque", "stress", "kinetic", "ok"):
            common[f"eq_{k}"] = eq.get(k, math.nan)
        ana = recs.get(base + "analyse", {}).get("result") or {}
        common.update(flatten(ana))
        tri = recs.get(base + "triaxial")
        if tri is not None:
            common.update(flatten(tri.get("result") or {}, "triax_"))
        for kind, variant in (("moduli", "standard"), ("moduli_frictionless", "frictionless")):
            mrec = recs.get(base + kind)
            if mrec is None:
                if kind == "moduli":
                    rows.append({**key, **common})
                continue
            mod = flatten(mrec.get("result") or {})
            row = {**key, "variant": variant, **common}
            for k, v in mod.items():
                if k in ana and k not in key:
                    row[f"analysis_{k}"] = row.pop(k)  # the moduli value (its rattler rule) wins
                row[k] = v
            if mrec.get("error"):
                row["moduli_error"] = mrec["error"]
            rows.append(row)
    return rows


def _collect_triaxial(out: Path, plan: list[dict]) -> list[dict]:
    """One row per triaxial step (every programme): the keys, the programme and its flattened record."""
    rows = []
    for t in plan:
        if not t["kind"].startswith("triaxial"):
            continue
        f = out / t["record"]
        if not f.is_file():
            continue
        rec = json.loads(f.read_text())
        row = {"series": t["series"], "programme": t["kind"].removeprefix("triaxial").lstrip("_") or "triaxial",
               "sample": t["sample"], "seed": t["seed"], "level": t["level"], "branch": t["branch"],
               "P_target": t["P_target"], "n": t["spec"]["n"]}  # fmt: skip
        row.update(flatten(rec.get("result") or {}))
        if rec.get("error"):
            row["triaxial_error"] = rec["error"]
        rows.append(row)
    return rows


def _collect_paths(out: Path, plan: list[dict]) -> list[dict]:
    """One row per stop of every stress-path step: the keys, the programme, ``stop`` and the stop's record
    (the ``path.csv`` row, the 6×6 ``C_11``…``C_66``, ``fabric_11``…, ``z_star``, ``x0``); wall times left out."""
    rows = []
    for t in plan:
        if not is_path_kind(t["kind"]) or not (out / t["record"]).is_file():
            continue
        rec = json.loads((out / t["record"]).read_text())
        res = rec.get("result") or {}
        key = {"series": t["series"], "programme": t["kind"].removeprefix("path_"), "sample": t["sample"],
               "seed": t["seed"], "level": t["level"], "branch": t["branch"], "P_target": t["P_target"],
               "n": t["spec"]["n"]}  # fmt: skip
        stops = res.get("stops") or ()
        for stop in stops:
            row = {**key, "stop": stop.get("index")}
            row.update({k: v for k, v in flatten(stop).items() if k != "index" and not k.startswith("seconds_")})
            row["folder"] = res.get("folder")
            if rec.get("error"):
                row["path_error"] = rec["error"]
            rows.append(row)
        if rec.get("error") and not stops:  # a path that failed before its first stop: one row that says so
            rows.append({**key, "stop": math.nan, "folder": res.get("folder"), "path_error": rec["error"]})
    return rows


#: the key columns of the paths table
PATH_KEY_COLUMNS = ("series", "programme", "sample", "seed", "level", "branch", "P_target", "n", "stop")
#: columns of the paths table that follow its keys (the others come after them, in the records' order)
_PATH_FIRST = (
    "target", "stop_kind", "q_over_p", "p", "q", "eps1", "eps2", "eps3", "eps_v", "phi", "z", "z_star", "x0",
    "C11", "C33", "C44", "C66", "C13", "G_hh", "G_hv", "G_hh_over_G_hv", "ti_residual", "B", "G", "fabric_axial",
    "fabric_anisotropy", "converged",
)  # fmt: skip


def _paths_frame(rows: list[dict], plan: list[dict]):
    """The paths table, sorted by series (in the campaign's order), programme, sample, level and stop."""
    import pandas as pd

    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(PATH_KEY_COLUMNS))
    rank = {s: k for k, s in enumerate(dict.fromkeys(t["series"] for t in plan))}
    df = df.sort_values(["series", "programme", "sample", "level", "stop"], kind="stable",
                        key=lambda c: c.map(rank) if c.name == "series" else c)  # fmt: skip
    first = [c for c in (*PATH_KEY_COLUMNS, *_PATH_FIRST) if c in df.columns]
    return df[first + [c for c in df.columns if c not in first]].reset_index(drop=True)


#: columns of the triaxial curves kept in the campaign's long table (the per-test CSV keeps them all)
CURVE_COLUMNS = ("eps1", "q_over_P", "eps_v", "pressure", "phase", "time")
#: rows kept per curve: raw runs are thinned evenly, the first and last rows always kept
MAX_CURVE_ROWS = 200


def _thin(index, limit: int = MAX_CURVE_ROWS) -> list:
    if len(index) <= limit:
        return list(index)
    return list(index[np.unique(np.linspace(0, len(index) - 1, limit).round().astype(int))])


def _collect_triaxial_curves(out: Path, plan: list[dict]):
    """Every triaxial curve (loading, unloading, initial network, isotropic cycle) in one long table."""
    import pandas as pd

    parts = []
    for t in plan:
        if not t["kind"].startswith("triaxial") or not (out / t["record"]).is_file():
            continue
        name = t["kind"].removeprefix("triaxial").lstrip("_")
        f = out / "triaxial" / name / f"{t['series']}_s{t['sample']:02d}_L{t['level']:02d}" / "triaxial.csv"
        if not f.is_file():
            continue
        c = pd.read_csv(f)
        keep = ["branch"] + [k for k in CURVE_COLUMNS if k in c.columns]
        rows = [i for _, g in c.groupby("branch", sort=False) for i in _thin(g.index)]
        c = c.loc[rows, keep]
        parts.append(c.rename(columns={"branch": "curve"}).assign(
            series=t["series"], programme=name or "triaxial", sample=t["sample"], level=t["level"],
            P_target=t["P_target"]))  # fmt: skip
    return pd.concat(parts, ignore_index=True) if parts else None


def summarise(df):
    """Mean and s.d. over samples per (series, variant, branch, level): columns ``X_mean``, ``X_sd``."""
    import pandas as pd

    if df.empty:
        return pd.DataFrame()
    keys = ["series", "variant", "branch", "level", "P_target", "n"]
    num = [c for c in df.columns if c not in KEY_COLUMNS and pd.api.types.is_numeric_dtype(df[c])
           and not pd.api.types.is_bool_dtype(df[c])]  # fmt: skip
    g = df.groupby(keys, sort=False, dropna=False)
    mean = g[num].mean().add_suffix("_mean")
    sd = g[num].std(ddof=1).add_suffix("_sd")
    cnt = g.size().rename("n_samples")
    res = pd.concat([cnt, mean, sd], axis=1)
    order = ["n_samples"] + [c for pair in zip(mean.columns, sd.columns, strict=True) for c in pair]
    return res[order].reset_index()


def write_tables(out: Path, spec: CampaignSpec | None = None, plan: list[dict] | None = None) -> dict:
    """Build and write ``results.{parquet,csv}`` and ``summary.{parquet,csv}`` from the step records."""
    import pandas as pd

    from beadpack.io.atomic import atomic_write

    if plan is None:
        if spec is None:
            spec = CampaignSpec.from_dict(json.loads((out / "campaign.json").read_text())["spec"])
        plan = build_plan(spec)
    rows = _collect_rows(out, plan)
    df = pd.DataFrame(rows)
    if not df.empty:
        order = ["series", "variant", "sample", "level"]
        rank = {"series": {s: k for k, s in enumerate(dict.fromkeys(t["series"] for t in plan))},
                "variant": {"standard": 0, "frictionless": 1}}  # fmt: skip
        df = df.sort_values(order, key=lambda c: c.map(rank[c.name]) if c.name in rank else c, kind="stable")
        df = df.reset_index(drop=True)
    summ = summarise(df)
    tables = [("results", df), ("summary", summ)]
    tri = _collect_triaxial(out, plan)
    if tri:
        tables.append(("triaxial", pd.DataFrame(tri)))
        curves = _collect_triaxial_curves(out, plan)
        if curves is not None:
            tables.append(("triaxial_curves", curves))
    if any(is_path_kind(t["kind"]) for t in plan):
        tables.append(("paths", _paths_frame(_collect_paths(out, plan), plan)))
    paths = {}
    for name, table in tables:
        pq = out / f"{name}.parquet"
        atomic_write(pq, lambda tmp, t=table: t.to_parquet(tmp, index=False))
        atomic_write(out / f"{name}.csv", lambda tmp, t=table: t.to_csv(tmp, index=False))
        paths[name] = str(pq)
    return {**paths, "rows": len(df)}


def read_table(folder: str | os.PathLike, name: str):
    """The table ``NAME.parquet`` (or ``NAME.csv``) of a campaign or tables folder, or None if it has none."""
    import pandas as pd

    folder = Path(folder)
    for ext, read in ((".parquet", pd.read_parquet), (".csv", pd.read_csv)):
        if (folder / f"{name}{ext}").is_file():
            return read(folder / f"{name}{ext}")
    return None


def read_results(results: str | os.PathLike):
    """The tidy table of a campaign folder (or of a ``.parquet`` / ``.csv`` file) as a DataFrame."""
    import pandas as pd

    p = Path(results)
    if p.is_dir():
        for name in ("results.parquet", "results.csv"):
            if (p / name).is_file():
                p = p / name
                break
        else:
            raise ParameterError(f"results = {str(results)!r}: no results.parquet or results.csv in that folder")
    if not p.is_file():
        raise ParameterError(f"results = {str(results)!r} is not a file or a campaign folder")
    return pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p)


#: columns of :func:`summary_markdown` by default: (column, header, format)
REPORT_COLUMNS = (
    ("phi", "Φ", ".4f"), ("z_star", "z*", ".3f"), ("x0", "x₀", ".3f"), ("B", "B (MPa)", ".1f"),
    ("G", "G (MPa)", ".1f"), ("nu", "ν*", ".3f"), ("VP", "V_P (m/s)", ".0f"), ("VS", "V_S (m/s)", ".0f"),
)  # fmt: skip


def summary_markdown(results, columns=REPORT_COLUMNS) -> str:
    """A Markdown table of the summary, mean ± s.d. per series, variant and level (for reports)."""
    import pandas as pd

    p = Path(results)
    summ = pd.read_parquet(p / "summary.parquet") if p.is_dir() else pd.read_parquet(p)
    cols = [c for c in columns if f"{c[0]}_mean" in summ.columns]
    head = ["series", "variant", "branch", "P (Pa)", "samples"] + [c[1] for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in summ.iterrows():
        cells = [str(r["series"]), str(r["variant"]), str(r["branch"]), f"{r['P_target']:.3g}", str(r["n_samples"])]
        for c, _, fmt in cols:
            scale = 1e-6 if c in ("B", "G", "E") else 1.0
            m, sd = r[f"{c}_mean"] * scale, r[f"{c}_sd"] * scale
            cells.append(format(m, fmt) + ("" if not np.isfinite(sd) else f" ± {format(sd, fmt)}"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
