"""The paper's Figs. 1–18 from a campaign's tidy tables (``beadpack figures RESULTS``).

:func:`make_figures` reads ``results.parquet`` (or ``.csv``) of a campaign
folder and writes ``figNN.png`` and ``figNN.pdf`` for every figure whose columns
are present, plus ``fig_nu`` (ν* of eq. 22 against P, with the Jia–Mills range);
Figs. 12–18 come from the triaxial tables beside it (:mod:`beadpack.study.figures_triaxial`), and the
triaxial module's own PNGs are copied when the campaign made some; the stress paths' figures
(``path_NAME_SERIES``, :mod:`beadpack.study.figures_paths`) are drawn when it has a ``paths`` table.  A figure whose
columns are missing is skipped with a note; the notes and the files are listed
in ``index.json`` and ``README.md`` of the output folder.

Series colours are the paper's: A red, A0 red dotted, B blue, C black, D green,
Z magenta; A00 (A0 states, moduli without tangential stiffness, the
``frictionless`` variant) dark red dashed.  Points are means over samples per
level, error bars one standard deviation (§IV A).  Experimental references
(:mod:`beadpack.labdata`) are drawn in grey/blue and labelled "exp.".
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError
from beadpack.study.figures_triaxial import FIGURES_TRIAXIAL
from beadpack.study.plotting import EXP_STYLE as _EXP
from beadpack.study.plotting import SERIES_STYLE, save_figure
from beadpack.study.plotting import Skip as _Skip
from beadpack.study.plotting import finish as _finish
from beadpack.study.plotting import log_x as _logx
from beadpack.study.plotting import missing as _missing
from beadpack.study.plotting import need as _need
from beadpack.study.plotting import new_figure as _new
from beadpack.study.plotting import series_in as _series_in
from beadpack.study.plotting import style as _style

#: colour of each experimental reference's ranges
_REF_COLOUR = {"KJ": "tab:blue", "JM": "tab:cyan", "Domenico": "tab:orange"}


# ---------------------------------------------------------------------------
# data helpers
# ---------------------------------------------------------------------------


def _read(results):
    import pandas as pd

    from beadpack.study.tables import read_results

    if isinstance(results, pd.DataFrame):
        return results.copy()
    return read_results(results)


def _std(df):
    return df[df["variant"] == "standard"] if "variant" in df.columns else df


def _fr(df):
    return df[df["variant"] == "frictionless"] if "variant" in df.columns else df.iloc[0:0]


def level_means(df, cols: list[str], *, xcol: str = "pressure") -> dict:
    """Means and s.d. over samples of ``cols`` per (series, branch, level), ordered along the path.

    Returns ``{(series, branch): {"x": mean of xcol, col: mean, col + "_sd": sd}}``.
    """
    out: dict = {}
    if df.empty:
        return out
    keys = [k for k in ("series", "branch", "level") if k in df.columns]
    use = [xcol, *[c for c in cols if c != xcol]]
    g = df.groupby(keys, sort=False)[use]
    mean, sd = g.mean(), g.std(ddof=1)
    for idx in mean.index.unique():
        key = idx if isinstance(idx, tuple) else (idx,)
        s, b = key[0], key[1] if len(key) > 1 else "up"
        d = out.setdefault((s, b), {"level": [], "x": []})
        d["level"].append(key[-1])
        d["x"].append(float(mean.loc[idx, xcol]))
        for c in cols:
            if c == xcol:
                continue
            d.setdefault(c, []).append(float(mean.loc[idx, c]))
            d.setdefault(c + "_sd", []).append(float(sd.loc[idx, c]) if np.isfinite(sd.loc[idx, c]) else 0.0)
    for d in out.values():
        order = np.argsort(d["level"])
        for k in list(d):
            d[k] = np.asarray(d[k])[order]
    return out


def _plot_series(ax, x, y, yerr, series, branch="up", label=True, **kw):
    st = dict(_style(series))
    if branch == "down":
        st.update(ls="--", mfc="none")
    lab = (series if branch != "down" else f"{series} (decompression)") if label else None
    ax.errorbar(x, y, yerr=yerr, color=st["color"], ls=st["ls"], marker=st["marker"], mfc=st["mfc"],
                ms=5, capsize=2, lw=1, label=lab, **kw)  # fmt: skip


def fit_zero(x: np.ndarray, y: np.ndarray) -> dict:
    """Least-squares line y = a + b x and its zero x0 = -a/b with a delta-method s.d. (Figs. 8–9)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2:
        raise ParameterError(f"a linear fit needs at least 2 points, got {x.size}")
    X = np.column_stack([np.ones_like(x), x])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    a, b = coef
    dof = x.size - 2
    if dof > 0:
        s2 = float(np.sum((y - X @ coef) ** 2) / dof)
        cov = s2 * np.linalg.inv(X.T @ X)
        g = np.array([-1.0 / b, a / b**2])  # ∂x0/∂(a, b)
        sd = float(math.sqrt(max(g @ cov @ g, 0.0)))
    else:
        sd = math.nan
    return {"a": float(a), "b": float(b), "x0": float(-a / b), "x0_sd": sd, "n": int(x.size)}


def _zero_bootstrap(d, x: str, lowest: int):
    """Bootstrap over samples of the zero of g_a against ``x`` through the ``lowest`` level means."""
    from beadpack.study.stats import bootstrap, linear_zero

    try:
        return bootstrap(d, linear_zero(x, "g_a", lowest=lowest))
    except ParameterError:
        return None


def _sd_text(est) -> str:
    if est is None or not np.isfinite(est.sd):
        return "(one sample: no interval)"
    return f"± {est.sd:.3f} (bootstrap, {est.n_samples} samples; 90 %: {est.low:.3f}–{est.high:.3f})"


# ---------------------------------------------------------------------------
# figure helpers
# ---------------------------------------------------------------------------


def _curves(lm: dict, col: str, branch: str = "up") -> dict:
    return {s: (d["x"], d[col]) for (s, b), d in lm.items() if b == branch and col in d}


def _draw_ranges(ax, fig_id: str, notes: list, quantity: str | None = None) -> None:
    from beadpack.study.labdata import items

    for it in items(figure=fig_id):
        if it["kind"] == "pressure_range":
            lo, hi = it["P_range"]
            x0, x1 = ax.get_xlim()
            hi = hi if hi is not None else max(x1, lo * 10)
            ax.axvspan(lo, hi, color=_REF_COLOUR.get(it["ref"], "gray"), alpha=0.15, lw=0,
                       label=f"exp. {it['ref']}: range of P ({it['quantity']}; values not in the text)")  # fmt: skip
            ax.set_xlim(min(x0, lo / 1.5), max(x1, hi if it["P_range"][1] is not None else x1))
            notes.append(f"{it['id']}: drawn as a pressure range only ({it['note']})")
        elif it["kind"] == "value_range" and (quantity is None or it["quantity"] == quantity):
            lo, hi = it["P_range"]
            v0, v1 = it["range"]
            ax.fill_between([lo, hi], [v0, v0], [v1, v1], color="tab:blue", alpha=0.3, lw=0,
                            label=f"exp. {it['ref']}: {it['quantity']} {v0}–{v1}")  # fmt: skip
            notes.append(f"{it['id']}: range {v0}–{v1} over {lo:g}–{hi:g} Pa (from the text)")


def _draw_shapes(ax, fig_id: str, quantity: str, curves: dict, notes: list) -> None:
    from beadpack.study.labdata import anchor_level, items, lab_curves, legend_label, shape_curve

    shapes = [it for it in items(figure=fig_id, quantity=quantity) if it["kind"] == "power_law_shape"]
    ratios = [it for it in items(figure=fig_id, quantity=quantity) if it["kind"] == "ratio"]
    for it in shapes:
        anc = anchor_level(it, curves)
        lo, hi = it["P_range"]
        if anc is None:
            lab = f"exp. {it['ref']}: P range of the {quantity} fit (prefactor not in the text)"
            ax.axvspan(lo, hi, color=_EXP["color"], alpha=_EXP["alpha"], lw=0, label=lab)
            notes.append(f"{it['id']}: no {'/'.join(it['anchor_series'])} results at {math.sqrt(lo * hi):.3g} Pa "
                         "to set the level of the shape; only its pressure range is drawn")  # fmt: skip
            continue
        p_mid, level, used = anc
        P, y = shape_curve(it, p_mid, level)
        ax.plot(P, y, color="tab:blue", ls="--", lw=2, label=legend_label(it, used))
        notes.append(f"{it['id']}: exponent {it['exponent']} over {lo:g}–{hi:g} Pa from §VI; prefactor unknown, "
                     f"level set on the simulated {'/'.join(used)} mean at {p_mid:.3g} Pa "
                     "(shape only, level arbitrary: no comparison of magnitudes)")  # fmt: skip
        for r in ratios:
            if r.get("of") == it["id"]:
                ax.plot(P, y * r["factor"], color="tab:blue", ls=":", lw=1.5, label=legend_label(r))
    for c in lab_curves(figure=fig_id, quantity=quantity):  # measured points, at their own level
        ax.plot(c.P, c.y, "D", color="tab:blue", ms=5, mfc="none", label=c.label)
        notes.append(f"{c.label}: measured points from the cited source (docs/labdata.md)")


# ---------------------------------------------------------------------------
# the figures: each returns (Figure, notes) or raises _Skip
# ---------------------------------------------------------------------------


def fig01(df, ctx):
    """Fig. 1: Φ, z*, x₀ against P over the pressure cycle."""
    d = _std(df)
    cols = [c for c in ("phi", "z_star", "x0") if not _missing(d, [c])]
    if not cols:
        raise _Skip("missing columns phi, z_star, x0")
    lm = level_means(d, cols)
    fig, axes = _new(len(cols), 1, 4.2, 3.6)
    labels = {"phi": "Φ", "z_star": "z*", "x0": "x₀"}
    for ax, c in zip(axes, cols, strict=True):
        for (s, b), v in lm.items():
            _plot_series(ax, v["x"], v[c], v[c + "_sd"], s, b)
        _logx(ax)
        ax.set_ylabel(labels[c])
        _finish(ax, legend=(c == cols[0]))
    fig.suptitle("Fig. 1: state variables in the pressure cycle")
    return fig, []


def fig02(df, ctx):
    """Fig. 2: B and G against P, first compression (with the Kuwano–Jardine G shape)."""
    d = _std(df)
    _need(d, ["B", "G"])
    d = d[d["branch"] != "down"]
    lm = level_means(d, ["B", "G"])
    fig, (a, b) = _new(2, 1, 4.8, 4.0)
    notes: list[str] = []
    for ax, c in ((a, "B"), (b, "G")):
        for (s, br), v in lm.items():
            _plot_series(ax, v["x"], v[c], v[c + "_sd"], s, br)
        ax.set_yscale("log")
        _logx(ax)
        ax.set_ylabel(f"{c} (Pa)")
    _draw_shapes(b, "fig02", "G", _curves(lm, "G"), notes)
    _finish(a)
    _finish(b)
    a.set_title("(a) bulk modulus")
    b.set_title("(b) shear modulus")
    return fig, notes


def fig03(df, ctx):
    """Fig. 3: b_r, g_r against (zΦ)^(2/3), all states of the cycle, with eq. 23's lines."""
    d = _std(df).copy()
    _need(d, ["b_r", "g_r", "z", "phi"])
    d["X"] = (d["z"] * d["phi"]) ** (2.0 / 3.0)
    lm = level_means(d, ["b_r", "g_r"], xcol="X")
    alpha_T = ctx["material"].alpha_T
    fig, axes = _new(2, 1, 4.8, 4.0)
    xs = np.concatenate([v["x"] for v in lm.values()])
    X = np.linspace(max(0.0, np.nanmin(xs) * 0.95), np.nanmax(xs) * 1.05, 20)
    b_e = 0.5 * X / (3.0 * math.pi) ** (2.0 / 3.0)  # eq. 23 reduced by eq. 25
    lines = {"b_r": b_e, "g_r": (6.0 + 9.0 * alpha_T) / 10.0 * b_e}
    for ax, c, lab in ((axes[0], "b_r", "(a) b_r"), (axes[1], "g_r", "(b) g_r")):
        for (s, br), v in lm.items():
            _plot_series(ax, v["x"], v[c], v[c + "_sd"], s, br)
        ax.plot(X, lines[c], "k:", lw=1, label="eq. (23)")
        ax.set_xlabel("(zΦ)^(2/3)")
        ax.set_ylabel(f"{c} = {c[0].upper()}/(Ẽ^(2/3) P^(1/3))")
        ax.set_title(lab)
        _finish(ax)
    return fig, []


def fig04(df, ctx):
    """Fig. 4: B/B^e with the Voigt and Reuss bounds, first compression (A and C, else all)."""
    d = _std(df).copy()
    _need(d, ["B", "B_e", "B_voigt", "B_reuss"])
    d = d[d["branch"] != "down"]
    for c in ("B", "B_voigt", "B_reuss"):
        d[c + "_r"] = d[c] / d["B_e"]
    pick = [s for s in ("A", "C") if s in set(d["series"])] or _series_in(d)
    lm = level_means(d[d["series"].isin(pick)], ["B_r", "B_voigt_r", "B_reuss_r"])
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    notes = []
    for (s, br), v in lm.items():
        _plot_series(ax, v["x"], v["B_r"], v["B_r_sd"], s, br)
        st = _style(s)
        for c, lab, mk, ls in (("B_voigt_r", "Voigt", "^", ":"), ("B_reuss_r", "Reuss", "v", "-.")):
            ax.errorbar(v["x"], v[c], yerr=v[c + "_sd"], color=st["color"], ls=ls, marker=mk,
                        mfc="none", ms=5, lw=1, label=f"{s} {lab}")  # fmt: skip
        inside = np.mean((v["B_reuss_r"] <= v["B_r"] * (1 + 1e-9)) & (v["B_r"] <= v["B_voigt_r"] * (1 + 1e-9)))
        notes.append(f"{s}: Reuss ≤ B ≤ Voigt at {100 * inside:.0f} % of the levels")
    _logx(ax)
    ax.set_ylabel("B/B^e, B^Voigt/B^e, B^Reuss/B^e")
    _finish(ax)
    ax.set_title("Fig. 4: bulk modulus and its bounds (eq. 27)")
    return fig, notes


def fig05(df, ctx):
    """Fig. 5: Δ² (eq. 28) against z*, isotropic and deviatoric increments, every sample."""
    d = _std(df)
    _need(d, ["Delta2_iso", "Delta2_dev", "z_star"])
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    isz = d["series"] == "Z"
    for mask, ci, cd, tag in ((~isz, "red", "black", ""), (isz, "green", "blue", " (Z)")):
        if mask.any():
            ax.plot(d.loc[mask, "z_star"], d.loc[mask, "Delta2_iso"], "*", color=ci, ls="none",
                    label=f"isotropic{tag}")  # fmt: skip
            ax.plot(d.loc[mask, "z_star"], d.loc[mask, "Delta2_dev"], "x", color=cd, ls="none",
                    label=f"deviatoric{tag}")  # fmt: skip
    ax.set_yscale("log")
    ax.set_xlabel("z*")
    ax.set_ylabel("Δ² (units of a², a the diameter; eq. 28)")
    ax.set_title("Fig. 5: displacement fluctuations (eq. 28)")
    _finish(ax)
    return fig, []


def fig06(df, ctx):
    """Fig. 6: G^est/G with G^est = G^Voigt (larger) and G^LRJ, against P."""
    d = _std(df).copy()
    _need(d, ["G", "G_voigt", "G_lrj"])
    d = d[d["branch"] != "down"]
    d["rv"] = d["G_voigt"] / d["G"]
    d["rl"] = d["G_lrj"] / d["G"]
    lm = level_means(d, ["rv", "rl"])
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    for (s, br), v in lm.items():
        _plot_series(ax, v["x"], v["rv"], v["rv_sd"], s, br)
        st = _style(s)
        ax.errorbar(v["x"], v["rl"], yerr=v["rl_sd"], color=st["color"], ls="--", marker=st["marker"], mfc="none",
                    ms=4, lw=1, label=f"{s} LRJ (ξ₅ consistent form)")  # fmt: skip
    ax.axhline(1.0, color="gray", lw=0.8)
    _logx(ax)
    ax.set_ylabel("G^est / G   (Voigt: solid, LRJ: dashed)")
    notes = ["LRJ: eq. (E1) with the consistent ξ₅ (one more 1/z* than printed; docs/estimates.md), column G_lrj"]
    ax.set_title("Fig. 6: estimated over measured shear modulus")
    _finish(ax)
    return fig, notes


def fig07(df, ctx):
    """Fig. 7: A0 states with (A0) and without (A00) tangential elasticity: B and G against P."""
    d0 = _std(df)
    d0 = d0[(d0["series"] == "A0") & (d0["branch"] != "down")]
    d00 = _fr(df)
    d00 = d00[(d00["series"] == "A0") & (d00["branch"] != "down")]
    if d0.empty or d00.empty:
        raise _Skip("needs series A0 with its frictionless (A00) moduli (measure.moduli.frictionless_series)")
    _need(d0, ["B", "G"])
    fig, axes = _new(2, 1, 4.8, 4.0)
    notes = []
    for lab, dd in (("A0", d0), ("A00", d00)):
        v = level_means(dd, ["B", "G"])[("A0", "up")]
        for ax, c in zip(axes, ("B", "G"), strict=True):
            st = SERIES_STYLE[lab]
            ax.errorbar(v["x"], v[c], yerr=v[c + "_sd"], color=st["color"], ls=st["ls"], marker=st["marker"],
                        mfc=st["mfc"], ms=5, capsize=2, lw=1, label=lab)  # fmt: skip
        if lab == "A00" and v["x"].size >= 2:
            k, _ = np.polyfit(np.log(v["x"]), np.log(v["G"]), 1)
            notes.append(f"A00: G ∝ P^{k:.2f} (paper: 2/3)")
    for ax, c, t in zip(axes, ("B", "G"), ("(a) bulk modulus", "(b) shear modulus"), strict=True):
        ax.set_yscale("log")
        _logx(ax)
        ax.set_ylabel(f"{c} (Pa)")
        ax.set_title(t)
        _finish(ax)
    return fig, notes


def fig08(df, ctx):
    """Fig. 8: g_a (eq. 29) of A00 states against z*, linear fit through the 6 leftmost points and its zero."""
    d = _fr(df)
    if d.empty:
        raise _Skip("needs frictionless (A00) moduli (measure.moduli.frictionless_series)")
    _need(d, ["g_a", "z_star"])
    d = d[d["branch"] != "down"]
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    notes = []
    zs, gs = [], []
    for (s, _br), v in level_means(d, ["g_a", "z_star"], xcol="z_star").items():
        st = SERIES_STYLE["A00"]
        lab = "A00" if s == "A0" else f"{s} frictionless"
        ax.errorbar(v["x"], v["g_a"], yerr=v["g_a_sd"], color=st["color"], ls="none", marker=st["marker"],
                    mfc=st["mfc"], ms=5, capsize=2, label=lab)  # fmt: skip
        zs.append(v["x"])
        gs.append(v["g_a"])
    z, g = np.concatenate(zs), np.concatenate(gs)
    order = np.argsort(z)
    z, g = z[order][:6], g[order][:6]
    if z.size >= 2:
        f = fit_zero(z, g)
        est = _zero_bootstrap(d[d["series"] == "A0"] if "A0" in set(d["series"]) else d, "z_star", 6)
        x = np.linspace(min(f["x0"], z.min()) - 0.02, z.max() + 0.05, 10)
        sd = _sd_text(est)
        ax.plot(x, f["a"] + f["b"] * x, "k-", lw=1, label=f"fit ({f['n']} points): g_a = 0 at z* = {f['x0']:.3f}\n{sd}")
        ax.axhline(0.0, color="gray", lw=0.8)
        notes.append(f"g_a = 0 at z* = {f['x0']:.4f} {sd} (paper: 5.994 ± 0.008)")
        ctx["fit08"] = {**f, "bootstrap": est.to_dict() if est else None}
    ax.set_xlabel("z*")
    ax.set_ylabel("g_a (eq. 29)")
    ax.set_title("Fig. 8: frictionless shear amplitude")
    _finish(ax)
    return fig, notes


def fig09(df, ctx):
    """Fig. 9: g_a against z** for C, D, Z, fit through the 4 lowest Z points, and LRJ's g_a."""
    d = _std(df).copy()
    _need(d, ["g_a", "z_2star"])
    d = d[d["branch"] != "down"]
    pick = [s for s in ("C", "D", "Z") if s in set(d["series"])]
    notes = []
    if not pick:
        pick = _series_in(d)
        notes.append(f"no C, D or Z series: plotted {', '.join(pick)}")
    d = d[d["series"].isin(pick)]
    if "G_lrj" in d.columns and "G" in d.columns:
        d["g_a_lrj"] = d["g_a"] * d["G_lrj"] / d["G"]  # g_a is proportional to G (eq. 29)
    cols = ["g_a", "g_a_lrj"] if "g_a_lrj" in d.columns else ["g_a"]
    lm = level_means(d, cols, xcol="z_2star")
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    for (s, _br), v in lm.items():
        st = _style(s)
        ax.errorbar(v["x"], v["g_a"], yerr=v["g_a_sd"], color=st["color"], ls="none", marker=st["marker"],
                    mfc=st["mfc"], ms=5, capsize=2, label=s)  # fmt: skip
        if "g_a_lrj" in v:
            ax.plot(v["x"], v["g_a_lrj"], "x--", color=st["color"], lw=0.8, label=f"{s} LRJ")
    fit_s = "Z" if ("Z", "up") in lm else None
    src = lm[(fit_s, "up")] if fit_s else None
    if src is None:
        z = np.concatenate([v["x"] for v in lm.values()])
        g = np.concatenate([v["g_a"] for v in lm.values()])
        notes.append("no Z series: the fit uses the 4 lowest points of the series shown")
    else:
        z, g = src["x"], src["g_a"]
    o = np.argsort(z)
    z, g = z[o][:4], g[o][:4]
    if z.size >= 2:
        f = fit_zero(z, g)
        est = _zero_bootstrap(d[d["series"] == fit_s] if fit_s else d, "z_2star", 4)
        x = np.linspace(min(f["x0"], z.min()) - 0.05, np.nanmax([v["x"].max() for v in lm.values()]), 10)
        sd = _sd_text(est)
        # two lines: a long one-line label widens the outside legend, and constrained layout squeezes the axes
        ax.plot(x, f["a"] + f["b"] * x, "k:", lw=1, label=f"fit: g_a = 0 at z** = {f['x0']:.3f}\n{sd}")
        notes.append(f"g_a = 0 at z** = {f['x0']:.3f} {sd} (paper, Z: 3.99 ± 0.02)")
        ctx["fit09"] = {**f, "bootstrap": est.to_dict() if est else None}
    ax.axhline(0.0, color="gray", lw=0.8)
    ax.set_xlabel("z** (eq. 20)")
    ax.set_ylabel("g_a (eq. 29)")
    ax.set_title("Fig. 9: shear amplitude of poorly coordinated states")
    _finish(ax)
    return fig, notes


def fig10(df, ctx):
    """Fig. 10: V_P and V_S against P, with the Jia–Mills and Domenico pressure ranges."""
    d = _std(df)
    _need(d, ["VP", "VS"])
    d = d[d["branch"] != "down"]
    lm = level_means(d, ["VP", "VS"])
    fig, (ax,) = _new(1, 1, 6.5, 4.6)
    for (s, br), v in lm.items():
        _plot_series(ax, v["x"], v["VP"], v["VP_sd"], s, br)
        _plot_series(ax, v["x"], v["VS"], v["VS_sd"], s, br, label=False)
    ax.set_yscale("log")
    _logx(ax)
    ax.set_ylabel("V_P (upper), V_S (lower) (m/s)")
    notes: list[str] = []
    _draw_ranges(ax, "fig10", notes)
    ax.set_title("Fig. 10: sound velocities")
    _finish(ax)
    return fig, notes


def fig11(df, ctx):
    """Fig. 11: Young modulus E* against P, with the Kuwano–Jardine E shape."""
    d = _std(df)
    _need(d, ["E"])
    d = d[d["branch"] != "down"]
    lm = level_means(d, ["E"])
    fig, (ax,) = _new(1, 1, 6.0, 4.4)
    for (s, br), v in lm.items():
        _plot_series(ax, v["x"], v["E"], v["E_sd"], s, br)
    ax.set_yscale("log")
    _logx(ax)
    ax.set_ylabel("E* (Pa)")
    notes: list[str] = []
    _draw_shapes(ax, "fig11", "E", _curves(lm, "E"), notes)
    ax.set_title("Fig. 11: Young modulus")
    _finish(ax)
    return fig, notes


def fig_nu(df, ctx):
    """ν* (eq. 22) against P, first compression, with the Jia–Mills Poisson-ratio range."""
    d = _std(df)
    _need(d, ["nu"])
    d = d[d["branch"] != "down"]
    lm = level_means(d, ["nu"])
    fig, (ax,) = _new(1, 1, 6.0, 4.2)
    for (s, br), v in lm.items():
        _plot_series(ax, v["x"], v["nu"], v["nu_sd"], s, br)
    _logx(ax)
    ax.set_ylabel("ν* (eq. 22)")
    notes: list[str] = []
    _draw_ranges(ax, "fig_nu", notes, quantity="nu")
    for (s, _br), v in lm.items():
        if v["x"].size >= 2:
            x, y = v["x"], v["nu"]
            notes.append(f"{s}: ν* from {y[0]:.3f} to {y[-1]:.3f} over {x[0]:.3g}–{x[-1]:.3g} Pa")
    ax.set_title("Poisson ratio ν*")
    _finish(ax)
    return fig, notes


#: figure id -> function; every function documents what it draws
FIGURES: dict[str, Callable] = {
    "fig01": fig01, "fig02": fig02, "fig03": fig03, "fig04": fig04, "fig05": fig05, "fig06": fig06,
    "fig07": fig07, "fig08": fig08, "fig09": fig09, "fig10": fig10, "fig11": fig11, **FIGURES_TRIAXIAL,
    "fig_nu": fig_nu,
}  # fmt: skip


def _side_table(results_dir, name: str):
    """``name.parquet`` (or ``.csv``) beside a campaign's results table, or None."""
    import pandas as pd

    from beadpack.study.tables import read_table

    if isinstance(results_dir, pd.DataFrame):
        return None
    base = Path(results_dir)
    return read_table(base if base.is_dir() else base.parent, name)


def make_figures(
    results_dir, out_dir=None, *, formats: tuple[str, ...] = ("png", "pdf"), material=None, only=None
) -> dict:
    """Write the paper's figures from a campaign folder (or a tidy table / its file).

    ``out_dir`` defaults to ``RESULTS/figures``.  Returns ``{figure id: {"files": [...],
    "notes": [...]} or {"skipped": reason}}`` plus ``"triaxial"`` (copied PNGs) and
    ``"index"`` (the index.json path).  A figure that fails for want of data is
    skipped, never fatal.
    """
    import pandas as pd

    from beadpack.core.material import GLASS
    from beadpack.io.atomic import atomic_write_json, atomic_write_text

    for f in formats:
        if f not in ("png", "pdf", "svg"):
            raise ParameterError(f"formats = {formats!r}: {f!r} is not one of png, pdf, svg")
    df = _read(results_dir)
    if out_dir is None:
        if isinstance(results_dir, pd.DataFrame):
            raise ParameterError("out_dir is needed when results_dir is a table")
        base = Path(results_dir)
        out_dir = (base if base.is_dir() else base.parent) / "figures"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for c, default in (("variant", "standard"), ("branch", "up"), ("level", 0)):
        if c not in df.columns:
            df[c] = default
    if "pressure" not in df.columns and "P_target" in df.columns:
        df["pressure"] = df["P_target"]
    ctx = {"material": material or GLASS, "triaxial": _side_table(results_dir, "triaxial"),
           "curves": _side_table(results_dir, "triaxial_curves")}  # fmt: skip
    report: dict = {}
    for fid, fn in FIGURES.items():
        if only is not None and fid not in only:
            continue
        try:
            if "pressure" not in df.columns or "series" not in df.columns:
                raise _Skip("the table has no series/pressure columns")
            fig, notes = fn(df, ctx)
        except _Skip as exc:
            report[fid] = {"skipped": str(exc)}
            continue
        except (ValueError, KeyError, IndexError, np.linalg.LinAlgError) as exc:  # thin data: skip, say why
            report[fid] = {"skipped": f"{type(exc).__name__}: {exc}"}
            continue
        files = save_figure(fig, out, fid, formats)
        report[fid] = {"files": files, "notes": notes, "title": (fn.__doc__ or "").strip().splitlines()[0]}
    tri = []
    if not isinstance(results_dir, pd.DataFrame):
        base = Path(results_dir)
        base = base if base.is_dir() else base.parent
        tdir = base / "triaxial"
        if tdir.is_dir():
            (out / "triaxial").mkdir(exist_ok=True)
            for png in sorted(tdir.rglob("*.png")):
                dst = out / "triaxial" / "_".join(png.relative_to(tdir).parts)  # programme_SERIES_sNN_LNN_name
                shutil.copyfile(png, dst)
                tri.append(str(dst))
    report["triaxial"] = tri
    paths = _side_table(results_dir, "paths")  # the stress-path programmes (beadpack.study.figures_paths)
    if paths is not None and (only is None or "paths" in only):
        from beadpack.study.figures_paths import path_figures

        report.update(path_figures(paths, out, formats=formats))
    atomic_write_json(out / "index.json", report)
    lines = ["# Figures", ""]
    for fid, r in report.items():
        if fid == "triaxial":
            continue
        if "skipped" in r:
            lines.append(f"- **{fid}**: skipped ({r['skipped']})")
        else:
            lines.append(f"- **{fid}**: {r['title']} — {', '.join(Path(f).name for f in r['files'])}")
            lines += [f"  - {n}" for n in r["notes"]]
    if tri:
        lines.append(f"- triaxial: {len(tri)} figure(s) from the triaxial tests in triaxial/")
    atomic_write_text(out / "README.md", "\n".join(lines) + "\n")
    report["index"] = str(out / "index.json")
    return json.loads(json.dumps(report))
