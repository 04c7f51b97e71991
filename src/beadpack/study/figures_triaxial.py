"""The paper's Figs. 12–18 (§VII) from a campaign's triaxial tables.

Inputs are the two tables :func:`beadpack.study.tables.write_tables` writes when a campaign ran triaxial
programmes: ``triaxial`` (one row per test: thresholds, slopes, peak q/σ₃ of the initial network,
recoverable fraction) and ``triaxial_curves`` (the curves, long format: ``curve`` = ``loading``,
``unload_k``, ``initial_network`` or ``isotropic_cycle``).  The programmes are those of
``examples/paper.toml``: ``thresholds`` (Figs. 12–15), ``unloading`` (Figs. 16, 18) and ``isotropic``
(Fig. 17).  Each function takes ``(results, ctx)`` like those of :mod:`beadpack.study.figures`, with the
tables in ``ctx["triaxial"]`` and ``ctx["curves"]``; a figure without its data raises
:class:`~beadpack.study.plotting.Skip`.
"""

from __future__ import annotations

import numpy as np

from beadpack.study.plotting import Skip, finish, log_x, need, new_figure, style


def _tests(ctx, programme: str, series: list[str] | None = None):
    t = ctx.get("triaxial")
    if t is None or t.empty:
        raise Skip("the campaign has no triaxial table (no [[measure.triaxial]] programme ran)")
    t = t[t["programme"] == programme]
    if series is not None:
        t = t[t["series"].isin(series)]
    if t.empty:
        raise Skip(f"no triaxial test of programme {programme!r} for series {series}")
    return t


def _curves(ctx, programme: str, series: str):
    c = ctx.get("curves")
    if c is None or c.empty:
        raise Skip("the campaign has no triaxial curves table")
    c = c[(c["programme"] == programme) & (c["series"] == series)]
    if c.empty:
        raise Skip(f"no {programme!r} curves for series {series}")
    return c[c["sample"] == c["sample"].min()]  # one sample drawn, as the paper does


def _threshold_plot(ax, t, col: str, series: list[str]) -> list[str]:
    from beadpack.study.stats import bootstrap, power_exponent

    notes = []
    for s in series:
        d = t[t["series"] == s]
        if d.empty or not np.isfinite(d[col].astype(float)).any():
            continue
        g = d.groupby("P_target")[col]
        P, m, sd = g.mean().index.to_numpy(), g.mean().to_numpy(), g.std(ddof=1).to_numpy()
        st = style(s)
        k = d.dropna(subset=[col]).groupby("P_target")["sample"].nunique()  # a running sample has fewer levels
        n_s = f"{k.min()}" if k.min() == k.max() else f"{k.min()}–{k.max()}"
        ax.errorbar(P, m, yerr=sd, color=st["color"], marker=st["marker"], mfc=st["mfc"], ls="-", ms=5, capsize=2,
                    lw=1, label=f"{s} ({n_s} samples)")  # fmt: skip
        if P.size >= 2:
            est = bootstrap(d.dropna(subset=[col]), power_exponent(col))
            sd_s = f" ± {est.sd:.2f}" if np.isfinite(est.sd) else ""
            notes.append(f"{s}: {col} ∝ P^{est.value:.2f}{sd_s} over {P.min():.3g}–{P.max():.3g} Pa "
                         f"(bootstrap over {est.n_samples} samples)")  # fmt: skip
    return notes


def fig12(df, ctx):
    """Fig. 12: q/P and ε_v against ε₁ at the start of triaxial compression of a C sample, with eq. (31)."""
    c = _curves(ctx, "thresholds", "C")
    t = _tests(ctx, "thresholds", ["C"])
    fig, (a, b) = new_figure(2, 1, 4.8, 4.0)
    levels = sorted(c["level"].unique())
    colours = [f"C{k}" for k in range(len(levels))]
    for lev, col in zip(levels, colours, strict=True):
        cl = c[(c["level"] == lev) & (c["curve"] == "loading")]
        if cl.empty:
            continue
        P = float(cl["P_target"].iloc[0])
        row = t[(t["level"] == lev) & (t["sample"] == cl["sample"].iloc[0])]
        a.plot(cl["eps1"], cl["q_over_P"], "o", ms=3, color=col, label=f"P = {P:.3g} Pa")
        b.plot(cl["eps1"], cl["eps_v"], "o", ms=3, color=col)
        if not row.empty:
            e = np.logspace(np.log10(cl["eps1"].min()), np.log10(cl["eps1"].max()), 30)
            E, nu = float(row["E_matrix"].iloc[0]), float(row["nu_matrix"].iloc[0])
            a.plot(e, E * e / P, "-", color=col, lw=0.8)
            b.plot(e, (1.0 - 2.0 * nu) * e, "-", color=col, lw=0.8)
    for ax in (a, b):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("ε₁")
    a.set_ylabel("q/P")
    b.set_ylabel("ε_v (contraction > 0)")
    a.set_title("(a) deviator; lines: E*ε₁/P (eq. 31)")
    b.set_title("(b) volumetric strain; lines: (1−2ν*)ε₁")
    finish(a)
    finish(b, legend=False)
    return fig, [f"C sample {int(c['sample'].min())}, levels {', '.join(str(int(v)) for v in levels)}"]


def fig13(df, ctx):
    """Fig. 13: the threshold ε₁^elas (q departs from Eε₁ by 5 %) against P, series A, C and D, slope 2/3."""
    t = _tests(ctx, "thresholds", ["A", "C", "D"])
    need(t, ["eps1_elas"])
    fig, (ax,) = new_figure(1, 1, 6.0, 4.4)
    notes = _threshold_plot(ax, t, "eps1_elas", ["A", "C", "D"])
    P = np.array([t["P_target"].min(), t["P_target"].max()])
    mid = float(np.nanmedian(t["eps1_elas"]))
    Pm = float(np.sqrt(P[0] * P[1]))
    ax.plot(P, mid * (P / Pm) ** (2.0 / 3.0), "k:", lw=1, label="slope 2/3")
    ax.set_yscale("log")
    log_x(ax)
    ax.set_ylabel("ε₁^elas")
    ax.set_title("Fig. 13: elastic threshold in axial strain")
    finish(ax)
    return fig, notes


def fig14(df, ctx):
    """Fig. 14: q^elas/P against P, series A."""
    t = _tests(ctx, "thresholds", ["A"])
    need(t, ["q_elas_over_P"])
    fig, (ax,) = new_figure(1, 1, 6.0, 4.2)
    notes = _threshold_plot(ax, t, "q_elas_over_P", ["A"])
    log_x(ax)
    ax.set_ylabel("q^elas / P")
    ax.set_ylim(bottom=0.0)
    ax.set_title("Fig. 14: elastic threshold in stress ratio, A")
    finish(ax)
    return fig, notes


def fig15(df, ctx):
    """Fig. 15: q^elas/P against P, series C and D."""
    t = _tests(ctx, "thresholds", ["C", "D"])
    need(t, ["q_elas_over_P"])
    fig, (ax,) = new_figure(1, 1, 6.0, 4.2)
    notes = _threshold_plot(ax, t, "q_elas_over_P", ["C", "D"])
    log_x(ax)
    ax.set_ylabel("q^elas / P")
    ax.set_ylim(bottom=0.0)
    ax.set_title("Fig. 15: elastic threshold in stress ratio, C and D")
    finish(ax)
    return fig, notes


def _unloading(ctx, series: str, fig_no: int):
    c = _curves(ctx, "unloading", series)
    P = float(c["P_target"].iloc[0])
    fig, (ax,) = new_figure(1, 1, 6.5, 4.6)
    ax2 = ax.twinx()
    names = list(dict.fromkeys(c["curve"]))
    for name in names:
        cl = c[c["curve"] == name]
        if name == "isotropic_cycle":
            continue
        if name == "initial_network":
            ax.plot(cl["eps1"], cl["q_over_P"], ":", color="blue", lw=1.5, label="initial contacts only")
            continue
        lab = "loading" if name == "loading" else ("unloading" if name == "unload_1" else None)
        ax.plot(cl["eps1"], cl["q_over_P"], "-", color="black", lw=1, label=lab)
        ax2.plot(cl["eps1"], cl["eps_v"], "-", color="red", lw=1, label="ε_v" if name == "loading" else None)
    ax.set_xlabel("ε₁")
    ax.set_ylabel("q/σ₃ (black; blue: initial contacts only)")
    ax2.set_ylabel("ε_v (red)", color="red")
    ax.set_title(f"Fig. {fig_no}: {series} sample under {P:.3g} Pa, unloading branches")
    finish(ax, legend=False)
    handles = [h for a in (ax, ax2) for h in a.get_legend_handles_labels()[0]]
    labels = [lab for a in (ax, ax2) for lab in a.get_legend_handles_labels()[1]]
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=7)  # below: clear of both axes
    notes = []
    t = _tests(ctx, "unloading", [series])
    if "peak_q_over_p_initial_network" in t.columns:
        v = t["peak_q_over_p_initial_network"].astype(float)
        notes.append(f"{series} at {P:.3g} Pa: peak q/σ₃ of the initial network {v.mean():.3f} ± "
                     f"{v.std(ddof=1):.3f} ({v.notna().sum()} samples)")  # fmt: skip
    return fig, notes


def fig16(df, ctx):
    """Fig. 16: q/σ₃ and ε_v against ε₁ with unloading branches, D at 100 kPa; initial contacts only (blue)."""
    return _unloading(ctx, "D", 16)


def fig17(df, ctx):
    """Fig. 17: pressure increase against volume change in the isotropic cycle P → 2P → P of C samples."""
    c = _curves(ctx, "isotropic", "C")
    c = c[c["curve"] == "isotropic_cycle"]
    if c.empty or "pressure" not in c.columns:
        raise Skip("no isotropic_cycle curve for series C")
    P0 = float(c["P_target"].iloc[0])
    fig, (ax,) = new_figure(1, 1, 6.0, 4.2)
    ax.plot(c["eps_v"], c["pressure"] / P0 - 1.0, "-", color="black", lw=1)
    ax.set_xlabel("ΔV/V (contraction > 0)")
    ax.set_ylabel("ΔP / P₀")
    ax.set_title(f"Fig. 17: isotropic cycle from P₀ = {P0:.3g} Pa, C")
    finish(ax, legend=False)
    t = _tests(ctx, "isotropic", ["C"])
    v = t["recoverable_fraction"].astype(float)
    return fig, [f"recoverable fraction of the volume change {v.mean():.3f} ± {v.std(ddof=1):.3f} "
                 f"({v.notna().sum()} samples; paper: about 93 %)"]  # fmt: skip


def fig18(df, ctx):
    """Fig. 18: the analogue of Fig. 16 for an A sample."""
    return _unloading(ctx, "A", 18)


#: figure id -> function (merged into :data:`beadpack.study.figures.FIGURES`)
FIGURES_TRIAXIAL = {
    "fig12": fig12, "fig13": fig13, "fig14": fig14, "fig15": fig15, "fig16": fig16, "fig17": fig17, "fig18": fig18,
}  # fmt: skip
