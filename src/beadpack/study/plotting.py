"""The figures' shared look: the paper's series styles, figure and axis helpers, and the skip signal.

Used by :mod:`beadpack.study.figures` (Figs. 1–11, ν*) and :mod:`beadpack.study.figures_triaxial`
(Figs. 12–18).  Matplotlib is imported only inside :func:`new_figure` (no pyplot, no global state).
"""

from __future__ import annotations

import textwrap

import numpy as np

#: line/marker style of every series (paper's colours, Fig. 2 caption)
SERIES_STYLE: dict[str, dict] = {
    "A": {"color": "red", "ls": "-", "marker": "x", "mfc": "red"},
    "A0": {"color": "red", "ls": ":", "marker": "o", "mfc": "red"},
    "B": {"color": "blue", "ls": ":", "marker": "*", "mfc": "blue"},
    "C": {"color": "black", "ls": "-", "marker": "s", "mfc": "black"},
    "D": {"color": "green", "ls": ":", "marker": "s", "mfc": "none"},
    "Z": {"color": "magenta", "ls": "-", "marker": "^", "mfc": "magenta"},
    "A00": {"color": "darkred", "ls": "--", "marker": "o", "mfc": "none"},
}
#: the paper's order of the series
SERIES_ORDER = ["A", "A0", "B", "C", "D", "Z"]
#: look of the experimental references
EXP_STYLE = {"color": "tab:blue", "alpha": 0.12}
#: legend labels wrap at this many characters
LEGEND_WIDTH = 34


class Skip(Exception):
    """A figure cannot be drawn from these data (the reason is its message); never fatal."""


def missing(df, cols) -> list[str]:
    """The columns of ``cols`` that are absent or hold no finite value."""
    return [c for c in cols if c not in df.columns or not np.isfinite(df[c].astype(float)).any()]


def need(df, cols, what: str = "") -> None:
    """Raise :class:`Skip` naming the missing columns."""
    miss = missing(df, cols)
    if miss:
        raise Skip(f"missing column(s) {', '.join(miss)}{what}")


def series_in(df) -> list[str]:
    """The series of a table, in the paper's order, then any others."""
    present = list(dict.fromkeys(df["series"])) if "series" in df.columns else []
    return [s for s in SERIES_ORDER if s in present] + [s for s in present if s not in SERIES_ORDER]


def style(series: str) -> dict:
    """Colour, line style, marker and marker face of a series (grey for an unknown one)."""
    return SERIES_STYLE.get(series, {"color": "gray", "ls": "-", "marker": "d", "mfc": "gray"})


def new_figure(ncols: int = 1, nrows: int = 1, w: float = 5.0, h: float = 4.0):
    """A matplotlib Figure (constrained layout) and its flat array of axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w * ncols, h * nrows), constrained_layout=True)
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    return fig, axes


def log_x(ax, xlabel: str = "P (Pa)") -> None:
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)


def finish(ax, legend: bool = True) -> None:
    """Grid, and the legend outside the axes, so that no legend hides data.  Long labels are wrapped: one
    wide entry would otherwise squeeze the axes (the lab shapes of Fig. 2)."""
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            labels = ["\n".join(textwrap.fill(line, LEGEND_WIDTH) for line in lab.split("\n")) for lab in labels]
            ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ax.grid(True, which="both", alpha=0.25)


def save_figure(fig, out, fid: str, formats) -> list[str]:
    """Write ``fig`` as OUT/FID.FMT for each format (PNG at 130 dpi); returns the file names."""
    files = []
    for fmt in formats:
        path = out / f"{fid}.{fmt}"
        # "tight": a title wider than its axes (beside an outside legend) is kept whole
        fig.savefig(path, dpi=130 if fmt == "png" else None, bbox_inches="tight")
        files.append(str(path))
    return files
