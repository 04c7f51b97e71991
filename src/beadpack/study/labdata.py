"""Experimental references of §VI (Kuwano–Jardine, Jia–Mills, Domenico), as the paper states them.

Only public statements of the paper's text are shipped (``data/labdata.json``),
each with its source and quotation: fits known by their exponent and pressure
range only (a *shape*, prefactor unknown), and ranges of pressure, solid
fraction and Poisson ratio.  No experimental data point is known here, and none
is made up: a power-law shape is drawn with its level set on the simulated
series that the text compares it with (``anchor_series``), and labelled so.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np

from beadpack.core.errors import ParameterError

#: kinds of items in the file
KINDS = ("power_law_shape", "ratio", "pressure_range", "value_range", "trend")


def load_labdata(path: str | Path | None = None) -> dict:
    """The lab references (default: the shipped ``beadpack/data/labdata.json``), checked."""
    if path is None:
        text = resources.files("beadpack").joinpath("data/labdata.json").read_text(encoding="utf-8")
    else:
        text = Path(path).read_text(encoding="utf-8")
    data = json.loads(text)
    if data.get("format") != "beadpack-labdata":
        raise ParameterError(f"lab data file {path}: format is {data.get('format')!r}, not 'beadpack-labdata'")
    for it in data["items"]:
        if it.get("kind") not in KINDS:
            raise ParameterError(f"lab data item {it.get('id')!r}: kind {it.get('kind')!r} is not one of {KINDS}")
        if it.get("ref") not in data["references"]:
            raise ParameterError(f"lab data item {it.get('id')!r}: unknown reference {it.get('ref')!r}")
        if not it.get("quote"):
            raise ParameterError(f"lab data item {it.get('id')!r} has no quotation of its source")
    return data


def items(*, figure: str | None = None, quantity: str | None = None, data: dict | None = None) -> list[dict]:
    """Items drawn on ``figure`` (e.g. ``"fig02"``) and/or about ``quantity`` (``"G"``, ``"nu"``...)."""
    data = load_labdata() if data is None else data
    out = []
    for it in data["items"]:
        if figure is not None and figure not in it.get("figures", []):
            continue
        if quantity is not None and quantity not in [q.strip() for q in it["quantity"].split(",")]:
            continue
        out.append(it)
    return out


def anchor_level(item: dict, curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> tuple[float, float, list] | None:
    """Where a power-law shape is pinned: ``(P_mid, value, series used)``, or None.

    ``P_mid`` is the geometric middle of the item's pressure range; the value is
    the geometric mean over the item's ``anchor_series`` present in ``curves``
    (series → (P, y) of its first-compression means) of y interpolated in
    log–log at P_mid.  A series whose pressures do not bracket P_mid is not used
    (no extrapolation).
    """
    lo, hi = item["P_range"]
    p_mid = math.sqrt(lo * hi)
    vals, used = [], []
    for s in item.get("anchor_series", []):
        if s not in curves:
            continue
        P, y = (np.asarray(a, float) for a in curves[s])
        ok = np.isfinite(P) & np.isfinite(y) & (P > 0) & (y > 0)
        P, y = P[ok], y[ok]
        if P.size < 2 or not (P.min() <= p_mid <= P.max()):
            continue
        order = np.argsort(P)
        vals.append(np.interp(math.log(p_mid), np.log(P[order]), np.log(y[order])))
        used.append(s)
    if not vals:
        return None
    return p_mid, float(np.exp(np.mean(vals))), used


def shape_curve(item: dict, p_mid: float, level: float, npts: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """y = level (P/P_mid)^exponent over the item's pressure range (a shape, not data)."""
    if item["kind"] != "power_law_shape":
        raise ParameterError(f"lab data item {item['id']!r} is a {item['kind']}, not a power_law_shape")
    lo, hi = item["P_range"]
    P = np.geomspace(lo, hi, npts)
    return P, level * (P / p_mid) ** item["exponent"]
