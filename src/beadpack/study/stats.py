"""Uncertainties over samples: a bootstrap that resamples whole samples (Figs. 8, 9, 13; the report).

The levels of one sample are one packing followed along its pressure path, so they are correlated: the
unit of resampling is the sample, drawn with replacement within each series.  A statistic (a fitted zero,
an exponent, a mean ratio) is recomputed on every replicate; its spread is the sample-to-sample
uncertainty, not the residual scatter of a fit through means (which ignores how much the means would
move with other samples).

:func:`bootstrap` is the one resampler; :func:`linear_zero` and :func:`power_exponent` are the two
fitted statistics the paper quotes (g_a = 0 at z*, z**; exponents of moduli and thresholds in P).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from beadpack.core.errors import ParameterError

#: replicates of every bootstrap unless told otherwise
N_BOOT = 1000


@dataclass(frozen=True)
class Estimate:
    """A statistic on the data, with its bootstrap spread over samples.

    ``value``: on the data as they are; ``sd``: s.d. of the replicates; ``low``/``high``: the 5 % and 95 %
    percentiles (a 90 % interval); ``n_samples``: samples per series (the smallest); ``n_boot``: replicates
    that gave a finite value.
    """

    value: float
    sd: float
    low: float
    high: float
    n_samples: int
    n_boot: int

    def to_dict(self) -> dict:
        return asdict(self)


def _sample_rows(df, by: str = "series", unit: str = "sample") -> list[list[np.ndarray]]:
    """Row positions of every sample, per group of ``by`` (both in order of first appearance); ``df`` has a
    RangeIndex."""
    groups = []
    for _, g in df.groupby(by, sort=False):
        pos, codes = g.index.to_numpy(), g[unit].to_numpy()
        groups.append([pos[codes == s] for s in g[unit].unique()])
    return groups


def _resample(df, rng: np.random.Generator, groups: list[list[np.ndarray]], unit: str = "sample"):
    """Draw, within each group, as many samples as it has, with replacement; they are renumbered 0, 1, …"""
    take, label = [], []
    for rows in groups:
        for k, j in enumerate(rng.choice(len(rows), size=len(rows), replace=True)):
            take.append(rows[j])
            label.append(np.full(rows[j].size, k))
    out = df.iloc[np.concatenate(take)].reset_index(drop=True)
    out[unit] = np.concatenate(label)
    return out


def bootstrap(df, statistic: Callable, *, n_boot: int = N_BOOT, seed: int = 0, by: str = "series") -> Estimate:
    """``statistic(df) -> float`` on the table and on ``n_boot`` resamplings of its samples (per ``by``)."""
    if df is None or len(df) == 0:
        raise ParameterError("bootstrap: the table is empty")
    df = df.reset_index(drop=True)
    value = float(statistic(df))
    n_samples = int(df.groupby(by)["sample"].nunique().min())
    reps = []
    if n_samples >= 2:
        rng = np.random.default_rng(seed)
        groups = _sample_rows(df, by)
        for _ in range(n_boot):
            try:
                v = float(statistic(_resample(df, rng, groups)))
            except (ParameterError, ValueError, np.linalg.LinAlgError, ZeroDivisionError):
                continue
            if math.isfinite(v):
                reps.append(v)
    if len(reps) >= 2:
        r = np.asarray(reps)
        sd, lo, hi = float(r.std(ddof=1)), float(np.percentile(r, 5)), float(np.percentile(r, 95))
    else:  # one sample: no spread can be measured, and none is claimed
        sd = lo = hi = math.nan
    return Estimate(value, sd, lo, hi, n_samples, len(reps))


def level_means(df, cols: list[str]):
    """Means over samples per (series, branch, level) of ``cols`` (rows ordered by series, then level)."""
    keys = [k for k in ("series", "branch", "level") if k in df.columns]
    return df.groupby(keys, sort=True)[cols].mean().reset_index()


def _level_means(df, cols: list[str]) -> list[np.ndarray]:
    """:func:`level_means` as arrays, one per column, groups in the same order (NaN skipped, as pandas does).

    The bootstrap calls this a thousand times per statistic: 0.8 ms against the groupby's 2.9 ms on the
    campaign's table.
    """
    import pandas as pd

    keys = [k for k in ("series", "branch", "level") if k in df.columns]
    codes = np.zeros(len(df), np.int64)
    keep = np.ones(len(df), bool)
    for k in keys:
        c, uniques = pd.factorize(df[k], sort=True)
        keep &= c >= 0  # a missing key leaves the row out, as groupby does
        codes = codes * (len(uniques) + 1) + c
    groups, inv = np.unique(codes[keep], return_inverse=True)
    out = []
    for col in cols:
        v = df[col].to_numpy(float)[keep]
        ok = ~np.isnan(v)
        total = np.bincount(inv, weights=np.where(ok, v, 0.0), minlength=groups.size)
        count = np.bincount(inv, weights=ok.astype(float), minlength=groups.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            out.append(total / count)
    return out


def fit_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares line y = a + b x: ``(a, b)``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if np.unique(x[ok]).size < 2:  # also a resampling that drew one abscissa only
        raise ParameterError(f"a linear fit needs at least 2 distinct abscissae, got {np.unique(x[ok]).size}")
    b, a = np.polyfit(x[ok], y[ok], 1)
    return float(a), float(b)


def linear_zero(x: str, y: str, *, lowest: int | None = None) -> Callable:
    """Statistic: the zero of the line through the level means of ``y`` against ``x`` (Figs. 8, 9).

    ``lowest``: fit only the ``lowest`` points with the smallest mean ``x`` (the paper's 6 leftmost A00
    points, the 4 lowest Z points).
    """

    def stat(df) -> float:
        mx, my = _level_means(df, [x, y])
        ok = np.isfinite(mx) & np.isfinite(my)
        mx, my = mx[ok], my[ok]
        order = np.argsort(mx)
        if lowest is not None:
            order = order[:lowest]
        a, b = fit_line(mx[order], my[order])
        if b == 0.0:
            raise ParameterError("the fitted line is flat: no zero")
        return -a / b

    return stat


def power_exponent(y: str, *, x: str = "P_target", low: float | None = None, high: float | None = None) -> Callable:
    """Statistic: the slope of log(mean y) against log(x) over the levels with ``low <= x <= high``."""

    def stat(df) -> float:
        d = df
        if low is not None:
            d = d[d[x] >= low * (1 - 1e-9)]
        if high is not None:
            d = d[d[x] <= high * (1 + 1e-9)]
        mx, my = _level_means(d, [x, y])
        ok = np.isfinite(mx) & np.isfinite(my) & (mx > 0) & (my > 0)
        _, b = fit_line(np.log(mx[ok]), np.log(my[ok]))
        return b

    return stat
