"""Input validation, the one place for it: numbers, integers, sizes and output paths.

Every check raises :class:`~beadpack.core.errors.ParameterError` with one line that names the
parameter, its value and the allowed range, before any work is done.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from beadpack.core.errors import ParameterError

#: bytes of memory one grain needs in MD (state, pair list with ~20 neighbours, kernel buffers),
#: a conservative round figure (measured about 3 kB at n = 4000)
BYTES_PER_GRAIN = 4096
#: fraction of the machine's memory a run may plan to use
MEMORY_FRACTION = 0.8


def check_range(
    name: str,
    value: float,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_open: bool = False,
    high_open: bool = False,
    allow_inf: bool = False,
) -> float:
    """``value`` as a float, if ``low (<|<=) value (<|<=) high``; else :class:`ParameterError`.

    NaN is always refused, and so is ±inf unless ``allow_inf`` (inf is meaningful for μ only):
    an infinite upper bound means "no upper bound", not "inf is allowed".
    """
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} is not a number")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} = {value!r} is not a number") from None
    lb = "(" if low_open else "["
    hb = ")" if high_open else "]"
    span = f"{lb}{low:g}, {high:g}{hb}"
    if math.isnan(v):
        raise ParameterError(f"{name} = nan is not allowed (allowed range {span})")
    if math.isinf(v) and not allow_inf:
        raise ParameterError(f"{name} = {v:g} is not allowed: it must be finite (allowed range {span})")
    ok_low = v > low if low_open else v >= low
    ok_high = v < high if high_open else v <= high
    if not (ok_low and ok_high):
        raise ParameterError(f"{name} = {value!r} is outside the allowed range {span}")
    return v


def check_int(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, if it is an integer (an int, or a float with an integral value) in [low, high]."""
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {value!r} must be an integer")
    if isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            raise ParameterError(f"{name} = {value!r} must be an integer")
    elif not isinstance(value, int):
        try:
            value = int(str(value).strip())
        except (TypeError, ValueError):
            raise ParameterError(f"{name} = {value!r} must be an integer") from None
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        lo = "-inf" if low is None else str(low)
        hi = "inf" if high is None else str(high)
        raise ParameterError(f"{name} = {v} is outside the allowed range [{lo}, {hi}]")
    return v


def machine_memory() -> int:
    """Physical memory of this machine in bytes (0 if unknown)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return 0


def check_grain_count(name: str, n, *, copies: int = 1, low: int = 2) -> int:
    """A number of grains ``n`` (an integer ≥ ``low``) whose runs fit in this machine's memory.

    ``copies`` is the number of packings of n grains that one command holds at once (e.g.
    samples run side by side).  The estimate is :data:`BYTES_PER_GRAIN` per grain.
    """
    v = check_int(name, n, low)
    mem = machine_memory()
    need = v * max(int(copies), 1) * BYTES_PER_GRAIN
    if mem and need > MEMORY_FRACTION * mem:
        gib = 2.0**30
        cap = int(MEMORY_FRACTION * mem / (BYTES_PER_GRAIN * max(int(copies), 1)))
        raise ParameterError(
            f"{name} = {v} would need about {need / gib:.1f} GiB of memory; this machine has "
            f"{mem / gib:.1f} GiB, so the allowed range is [{low}, {cap}]"
        )
    return v


def check_output_path(path, *, force: bool = False, kind: str = "file", name: str = "output",
                      resume: bool = False) -> Path:
    """Check an output path before any work: its folder can be made and written, it is not the
    wrong kind of thing, and an existing file is not overwritten unless ``force``.

    ``kind`` is ``"file"`` or ``"dir"``.  For a folder, ``resume`` allows an existing one (the
    command resumes there; it checks for itself that the folder is its own).  Returns the path.
    """
    if kind not in ("file", "dir"):
        raise ParameterError(f"kind = {kind!r} must be 'file' or 'dir'")
    p = Path(path)
    if str(path).strip() == "":
        raise ParameterError(f"{name} = '' is not a path")
    if p.exists():
        if kind == "file" and p.is_dir():
            raise ParameterError(f"{name} = {p} is a folder; a file path is needed")
        if kind == "dir" and not p.is_dir():
            raise ParameterError(f"{name} = {p} is a file; a folder path is needed")
        if kind == "file" and not force:
            raise ParameterError(f"{name} = {p} exists; refusing to overwrite it (use --force, or choose another path)")
        if kind == "dir" and not (resume or force) and any(p.iterdir()):
            raise ParameterError(f"{name} = {p} exists and is not empty (use --force, or choose another folder)")
    # the nearest existing ancestor must be a folder we can write into
    anc = p if (kind == "dir" and p.is_dir()) else p.parent
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise ParameterError(f"{name} = {p} cannot be created: {anc} is a file, not a folder")
    if not _writable(anc):
        raise ParameterError(f"{name} = {p} cannot be written: the folder {anc} is not writable")
    return p


def _writable(folder: Path) -> bool:
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        st = os.statvfs(folder)
    except OSError:  # pragma: no cover
        return False
    return not (st.f_flag & os.ST_RDONLY)
