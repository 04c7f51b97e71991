"""Writing a triaxial test out: its tidy table, JSON record and figures (q/P and ε_v against ε₁, Figs. 12–15),
and the `beadpack triaxial` command body."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from beadpack.experiments.triaxial import TriaxialResult, triaxial_test
from beadpack.experiments.triaxial_curves import _smooth, fit_power_law
from beadpack.io.hdf5 import load_packing


def results_table(result: TriaxialResult) -> pd.DataFrame:
    """Every curve of a result in one long table, with a ``branch`` column.

    ``loading`` holds the recorded (window-averaged) strains; the unloading
    branches (``unload_k``), the initial-network run and the isotropic cycle
    keep their raw samples.
    """
    parts = [result.table.assign(branch="loading")]
    for name, df in result.tables.items():
        parts.append(df.assign(branch=name))
    out = pd.concat(parts, ignore_index=True, sort=False)
    first = ["branch", "eps1", "q_over_P", "eps_v", "eps2", "eps3", "q", "sigma1", "sigma2", "sigma3"]
    cols = [c for c in first if c in out.columns] + [c for c in out.columns if c not in first]
    return out[cols]


def plot_triaxial(result: TriaxialResult, path: str | Path, *, log: bool = False, title: str | None = None) -> Path:
    """Fig. 12/16-style figure: q/P and ε_v against ε₁, with the straight lines of eq. (31).

    Panel (b) plots ε_v on an axis pointing down (contraction, ε_v > 0, goes
    down), as Fig. 12(b) does for the volume decrease.  ``log`` uses
    logarithmic strain axes (and a logarithmic q/P axis), which shows the
    departure from linearity over the whole range (panel b then has a
    symmetric-log axis if the sample dilates).  Unloading branches and the
    initial-network run are drawn when present.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    P = result.pressure
    tb = result.table
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4.2))
    e = (
        np.linspace(0.0, float(tb.eps1.max()), 50)
        if not log
        else np.logspace(math.log10(float(tb.eps1.min())), math.log10(float(tb.eps1.max())), 50)
    )
    ax1.plot(tb.eps1, tb.q / P, "o", ms=3.5, color="k", label="MD, loading")
    ax1.plot(e, result.E_matrix * e / P, "-", color="C3", label=f"eq. (31), E* = {result.E_matrix / 1e6:.4g} MPa")
    ax2.plot(tb.eps1, tb.eps_v, "o", ms=3.5, color="k", label="MD, loading")
    ax2.plot(e, (1.0 - 2.0 * result.nu_matrix) * e, "-", color="C3", label=f"eq. (31), ν* = {result.nu_matrix:.3f}")
    tables = result.tables
    for k, df in enumerate(d for n, d in tables.items() if n.startswith("unload")):
        d = df[(df.phase == 2) & (df.eps1 >= 0.5 * result.settings["first_strain"])]
        ax1.plot(d.eps1, _smooth(d.q.to_numpy()) / P, "-", color=f"C{k % 3}", lw=1.2, label=f"unloading {k + 1}")
        ax2.plot(d.eps1, d.eps_v, "-", color=f"C{k % 3}", lw=1.2)
    if "initial_network" in tables:
        d = tables["initial_network"]
        d = d[(d.phase == 1) & (d.eps1 >= 0.5 * result.settings["first_strain"])]
        ax1.plot(d.eps1, _smooth(d.q_total.to_numpy()) / P, ":", color="b", lw=1.5, label="initial contacts only")
        ax2.plot(d.eps1, d.eps_v, ":", color="b", lw=1.5)
    if log:
        ax1.set_xscale("log")
        ax1.set_yscale("log", nonpositive="mask")
        ax2.set_xscale("log")
        if (tb.eps_v > 0).all():
            ax2.set_yscale("log", nonpositive="mask")
        else:  # dilatancy too: logarithmic beyond a tenth of the first strain, either sign
            ax2.set_yscale("symlog", linthresh=0.1 * result.settings["first_strain"])
    ax1.set_xlabel("ε₁")
    ax1.set_ylabel("q / P")
    ax2.set_xlabel("ε₁")
    ax2.set_ylabel("ε_v  (axis pointing down: contraction)")
    ax2.invert_yaxis()
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or f"triaxial test, P = {P:.4g} Pa, n = {result.n}, I ≤ {result.settings['inertia']:g}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def plot_thresholds(results, path: str | Path, *, labels: Sequence[str] | None = None, key: str = "eps1_elas") -> dict:
    """Fig. 13: ε₁^elas against P for one or several series, with fitted exponents and a slope-2/3 guide.

    ``results``: a list of :class:`TriaxialResult` / ``to_dict()`` records (one
    series), or a dict ``{series label: list of records}``.  ``key`` picks the
    threshold (``"eps1_elas_slope"``: against the measured initial slope).
    Returns ``{label: (exponent, prefactor)}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not isinstance(results, dict):
        results = {(labels[0] if labels else "series"): list(results)}
    colors = {"A": "C3", "C": "k", "D": "C2"}
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    fits = {}
    allP = []
    for k, (lab, recs) in enumerate(results.items()):
        recs = [r.to_dict() if hasattr(r, "to_dict") else r for r in recs]
        P = np.array([r["pressure"] for r in recs], float)
        eps = np.array([math.nan if r.get(key) is None else r[key] for r in recs], float)
        order = np.argsort(P)
        P, eps = P[order], eps[order]
        b, A = fit_power_law(P, eps)
        fits[lab] = (b, A)
        col = colors.get(lab, f"C{k}")
        ok = np.isfinite(eps)
        ax.plot(P[ok], eps[ok], "o", color=col, label=f"{lab}" + (f": ∝ P^{b:.2f}" if math.isfinite(b) else ""))
        if math.isfinite(b):
            ax.plot(P[ok], A * P[ok] ** b, "-", color=col, lw=0.8)
        allP.extend(P[ok].tolist())
    if allP:
        p0, p1 = min(allP), max(allP)
        pp = np.array([p0, p1])
        ref = [v for recs in results.values() for v in
               [(r.to_dict() if hasattr(r, "to_dict") else r).get(key) for r in recs] if v]  # fmt: skip
        e0 = float(np.exp(np.mean(np.log(ref)))) if ref else 1e-5
        pm = math.sqrt(p0 * p1)
        ax.plot(pp, e0 * (pp / pm) ** (2.0 / 3.0), ":", color="gray", label="slope 2/3")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("P (Pa)")
    ref_name = "E*ε₁" if key == "eps1_elas" else "its initial tangent"
    ax.set_ylabel(f"ε₁^elas (q departs from {ref_name} by 5 %)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return fits


def write_outputs(result: TriaxialResult, folder: str | Path, *, stem: str = "triaxial", log: bool = True) -> dict:
    """Write ``stem.csv`` (:func:`results_table`), ``stem.json`` (``to_dict``), ``stem.png`` (:func:`plot_triaxial`)."""
    from beadpack.io.atomic import atomic_write_json, atomic_write_text

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    csv = atomic_write_text(folder / f"{stem}.csv", results_table(result).to_csv(index=False))
    js = atomic_write_json(folder / f"{stem}.json", result.to_dict())
    png = plot_triaxial(result, folder / f"{stem}.png", log=log)
    return {"table": str(csv), "json": str(js), "plot": str(png)}


def triaxial_command(
    state_path: str | Path,
    *,
    max_strain: float = 1e-3,
    inertia: float | None = None,
    unload_at: Sequence[float] = (),
    initial_contacts_only: bool = False,
    isotropic: bool = False,
    output: str | Path | None = None,
    strict: bool = True,
    log_plot: bool = True,
) -> dict:
    """``beadpack triaxial STATE``: run :func:`triaxial_test` on a state file; the JSON record.

    With ``output`` the table, record and plot are written there (named after
    the state) and their paths added under ``"files"``.
    """
    p = load_packing(state_path)
    res = triaxial_test(
        p, max_strain=max_strain, inertia=inertia, unload_at=tuple(unload_at),
        initial_contacts_only=initial_contacts_only, isotropic=isotropic, refuse_unequilibrated=strict,
    )  # fmt: skip
    d = res.to_dict()
    d["state"] = str(state_path)
    if output is not None:
        d["files"] = write_outputs(res, output, stem=Path(state_path).stem + "_triaxial", log=log_plot)
    return d
