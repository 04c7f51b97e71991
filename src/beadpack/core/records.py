"""JSON records: one coercion of numpy scalars, arrays, dataclasses and paths to JSON, used by every writer."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from beadpack.core.errors import ParameterError


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def to_json(obj: Any, *, name: str = "value", indent: int | None = None) -> str:
    """JSON text of ``obj`` (numpy scalars and arrays allowed; inf/nan kept as Infinity/NaN)."""
    try:
        return json.dumps(obj, default=_json_default, indent=indent, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} cannot be stored as JSON: {exc}") from None


def jsonable(obj: Any) -> Any:
    """``obj`` as plain Python (dict, list, str, int, float, bool, None): the value ``to_json`` writes."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):  # before the float test: np.float64 is a float
        return obj.item()
    if isinstance(obj, (str, int, float, bool)) or obj is None:
        return obj
    return jsonable(_json_default(obj))
