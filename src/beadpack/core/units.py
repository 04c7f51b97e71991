"""Pressures, stresses and moduli typed by people: ``1e4``, ``10kPa``, ``10 kPa``, ``2.5GPa``.

One small parser, shared by the CLI and the campaign specs (no pint dependency).  Rules:

* a number (``int``/``float``, not ``bool``) is taken as pascals;
* a string is a number optionally followed by a unit, with optional spaces around and between;
* units are ``Pa``, ``kPa``, ``MPa``, ``GPa`` (SI prefixes are case-sensitive: ``mPa`` would be a
  millipascal and ``Mpa``/``kpa`` are refused rather than guessed), plus ``bar`` (1e5 Pa) and
  ``atm`` (101325 Pa);
* the result must be a finite float: ``nan``, ``inf`` and overflowing values (``1e999``) are refused.

Every refusal is a :class:`~beadpack.core.errors.ParameterError` with one line naming the parameter,
e.g. ``pressure = '10 parsecs': unknown unit 'parsecs' (use Pa, kPa, MPa or GPa)``.
"""

from __future__ import annotations

import math
import re

from beadpack.core.errors import ParameterError
from beadpack.core.validate import show as _show

#: pressure units and their value in pascals
PRESSURE_UNITS: dict[str, float] = {
    "Pa": 1.0,
    "kPa": 1e3,
    "MPa": 1e6,
    "GPa": 1e9,
    "bar": 1e5,
    "atm": 101325.0,
}

_HINT = {"Pa": "use Pa, kPa, MPa or GPa"}

# a decimal number (no hex, no inf/nan words, no underscores), then the rest
_QUANTITY = re.compile(r"^\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(value, unit: str, name: str, units: dict[str, float] | None = None) -> float:
    """``value`` in the base ``unit`` (a float), from a number or a string with an optional unit.

    ``units`` maps the unit spellings accepted to their factor relative to ``unit``
    (default: ``{unit: 1.0}``).  Bad input raises :class:`ParameterError`, nothing else.
    """
    table = units if units is not None else {unit: 1.0}
    hint = _HINT.get(unit) or ("use " + ", ".join(table))
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {_show(value)} is not a number")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            v = float(value)
        except OverflowError:
            raise ParameterError(f"{name} = {_show(value)} is too large") from None
        if not math.isfinite(v):
            raise ParameterError(f"{name} = {v:g} is not allowed: it must be a finite number")
        return v
    if hasattr(value, "__float__") and not isinstance(value, str):  # numpy scalars
        try:
            return parse_quantity(float(value), unit, name, units)
        except (TypeError, ValueError, OverflowError):
            raise ParameterError(f"{name} = {_show(value)} is not a number") from None
    if not isinstance(value, str):
        raise ParameterError(f"{name} = {_show(value)} is not a number")
    text = value
    if text.strip() == "":
        raise ParameterError(f"{name} = {_show(text)} is empty: give a number, e.g. 10kPa")
    if text.strip().lower().lstrip("+-") in ("nan", "inf", "infinity"):
        raise ParameterError(f"{name} = {_show(text)} is not allowed: it must be a finite number")
    m = _QUANTITY.match(text)
    if m is None:
        raise ParameterError(f"{name} = {_show(text)} is not a number with a unit (e.g. 10kPa; {hint})")
    number, suffix = m.group(1), m.group(2)
    if suffix == "":
        factor = 1.0
    elif suffix in table:
        factor = table[suffix]
    else:
        raise ParameterError(f"{name} = {_show(text)}: unknown unit {_show(suffix)} ({hint})")
    try:
        v = float(number) * factor
    except OverflowError:  # pragma: no cover - float() of a decimal string gives inf, not an error
        v = math.inf
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {_show(text)} is too large: it must be a finite number")
    return v


def parse_pressure(value, name: str = "pressure") -> float:
    """A pressure, stress or modulus in pascals, from ``1e4``, ``"10kPa"``, ``"10 kPa"``, ``"1 MPa"``...

    Accepted units: Pa, kPa, MPa, GPa (case-sensitive), bar, atm; no unit means pascals.
    Bad input raises :class:`ParameterError` with one line naming ``name``.
    """
    return parse_quantity(value, "Pa", name, PRESSURE_UNITS)
