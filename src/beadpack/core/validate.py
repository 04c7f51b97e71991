"""Input validation, the one place for it: numbers, integers, seeds, sizes, input files and output paths.

Every check raises :class:`~beadpack.core.errors.ParameterError` with one line that names the
parameter, its value and the allowed range, before any work is done.  Values are shown as
people typed them (``-3``, ``'abc'``, ``results/x.h5``), never as Python reprs such as
``np.float64(-3.0)`` or ``PosixPath(...)``.
"""

from __future__ import annotations

import math
import numbers
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from beadpack.core.errors import ParameterError

#: bytes of memory one grain needs in MD (state, pair list with ~20 neighbours, kernel buffers),
#: a conservative round figure (measured about 3 kB at n = 4000)
BYTES_PER_GRAIN = 4096
#: fraction of the machine's memory a run may plan to use
MEMORY_FRACTION = 0.8
#: largest random seed (numpy's legacy seeding and most generators take 32-bit seeds)
SEED_MAX = 2**32 - 1


def show(value) -> str:
    """``value`` as a message shows it: strings quoted, numbers plainly, paths as text, no reprs."""
    if isinstance(value, os.PathLike):
        return "".join(c if c.isprintable() else repr(c)[1:-1] for c in os.fsdecode(os.fspath(value)))
    if isinstance(value, str):
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in value)
        return "'" + (text if len(text) <= 80 else text[:77] + "...") + "'"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        try:
            return repr(float(value))
        except (OverflowError, ValueError):  # pragma: no cover - exotic Real types
            return str(value)
    text = str(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _bound(x: float) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else f"{x:g}"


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
    an infinite upper bound means "no upper bound", not "inf is allowed".  Strings that
    Python reads as numbers (``"1e4"``) are accepted; for units use :mod:`beadpack.core.units`.
    """
    lb = "(" if low_open or low == -math.inf else "["
    hb = ")" if high_open or high == math.inf else "]"
    span = f"{lb}{_bound(low)}, {_bound(high)}{hb}"
    if isinstance(value, bool):
        raise ParameterError(f"{name} = {show(value)} is not a number (allowed range {span})")
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} = {show(value)} is not a number (allowed range {span})") from None
    if math.isnan(v):
        raise ParameterError(f"{name} = nan is not allowed (allowed range {span})")
    if math.isinf(v) and not allow_inf:
        raise ParameterError(f"{name} = {_bound(v)} is not allowed: it must be finite (allowed range {span})")
    ok_low = v > low if low_open else v >= low
    ok_high = v < high if high_open else v <= high
    if not (ok_low and ok_high):
        raise ParameterError(f"{name} = {show(value)} is outside the allowed range {span}")
    return v


def _to_int(value) -> int | None:
    """``value`` as an int if it is one (an int, an integral float, or a string of either); else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    if isinstance(value, str):
        text = value.strip()
        try:
            return int(text)
        except ValueError:
            pass
        try:
            value = float(text)
        except ValueError:
            return None
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    if not math.isfinite(f) or f != math.floor(f):
        return None
    return int(f)


def check_bool(name: str, value) -> bool:
    """``value`` if it is a bool (no 0/1, no strings); else a one-line ParameterError."""
    if not isinstance(value, bool):
        raise ParameterError(f"{name} = {show(value)} must be true or false")
    return value


def check_choice(name: str, value, choices: tuple[str, ...]) -> str:
    """``value`` if it is one of ``choices``; else a one-line ParameterError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(f"{name} = {show(value)} is not one of {', '.join(choices)}")
    return value


def check_int(name: str, value, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an int, if it is an integer in [low, high].

    Accepted: an int, a float with an integral value, or a string of either (``"12"``,
    ``"1e3"``); refused: bools, NaN, ±inf, fractions, anything else.
    """
    lo = "-inf" if low is None else str(low)
    hi = "inf" if high is None else str(high)
    span = f"[{lo}, {hi}]"
    v = _to_int(value)
    if v is None:
        raise ParameterError(f"{name} = {show(value)} must be an integer (allowed range {span})")
    if (low is not None and v < low) or (high is not None and v > high):
        raise ParameterError(f"{name} = {v} is outside the allowed range {span}")
    return v


def check_seed(name: str, value) -> int:
    """A random seed: an integer in [0, :data:`SEED_MAX`]."""
    return check_int(name, value, 0, SEED_MAX)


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
    copies = max(int(copies), 1)
    mem = machine_memory()
    cap = int(MEMORY_FRACTION * mem / (BYTES_PER_GRAIN * copies)) if mem else None
    v = check_int(name, n, low)
    need = v * copies * BYTES_PER_GRAIN
    if mem and need > MEMORY_FRACTION * mem:
        gib = 2.0**30
        raise ParameterError(
            f"{name} = {v} would need about {need / gib:.1f} GiB of memory; this machine has "
            f"{mem / gib:.1f} GiB, so the allowed range is [{low}, {cap}]"
        )
    return v


def _as_path(path, name: str) -> Path:
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    if not isinstance(path, (str, os.PathLike)):
        raise ParameterError(f"{name} = {show(path)} is not a path")
    text = os.fspath(path)
    if text.strip() == "":
        raise ParameterError(f"{name} = '' is not a path")
    if "\x00" in text:
        raise ParameterError(f"{name} = {show(text)} is not a path: it holds a NUL character")
    return Path(text)


def _stat_kind(p: Path, name: str) -> str:
    """``"missing"``, ``"dir"``, ``"file"``, ``"other"`` or ``"broken-link"`` for ``p``."""
    try:
        if p.is_symlink() and not p.exists():
            return "broken-link"
        if not p.exists():
            return "missing"
        return "dir" if p.is_dir() else "file" if p.is_file() else "other"
    except OSError as exc:  # name too long, permission denied on a parent, ...
        raise ParameterError(f"{name} = {show(p)} cannot be used: {exc.strerror or exc}") from None


def _same_file(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
        return a.resolve() == b.resolve()
    except (OSError, RuntimeError, ValueError):
        return False


def check_output_path(
    path,
    *,
    force: bool = False,
    kind: str = "file",
    name: str = "output",
    resume: bool = False,
    inputs: Iterable = (),
    parents: bool = False,
) -> Path:
    """Check an output path before any work: its folder can be made and written, it is not the
    wrong kind of thing, it is none of the ``inputs``, and an existing file is not overwritten
    unless ``force``.

    ``kind`` is ``"file"`` or ``"dir"``.  For a folder, ``resume`` allows an existing one (the
    command resumes there; it checks for itself that the folder is its own); without it a
    non-empty folder needs ``force``.  The folder that will hold the output (a file's folder, a
    folder's parent) must exist unless ``parents`` (the command then makes the missing folders):
    a mistyped folder is refused before a long run, not created.  Writability is checked by
    creating (and removing at once) a probe file in the nearest existing folder, so read-only
    mounts, ``/proc`` and paths whose parent is a regular file are refused too, even for root.
    Returns the path.
    """
    if kind not in ("file", "dir"):
        raise ParameterError(f"kind = {show(kind)} must be 'file' or 'dir'")
    p = _as_path(path, name)
    for src in inputs:
        if src is not None and _same_file(p, Path(os.fspath(src))):
            raise ParameterError(f"{name} = {show(p)} is the input file itself; choose another output path")
    state = _stat_kind(p, name)
    if state == "broken-link":
        raise ParameterError(f"{name} = {show(p)} is a broken symbolic link; remove it or choose another path")
    if state == "other":
        raise ParameterError(f"{name} = {show(p)} exists and is neither a file nor a folder")
    if state == "dir" and kind == "file":
        raise ParameterError(f"{name} = {show(p)} is a folder; a file path is needed")
    if state == "file" and kind == "dir":
        raise ParameterError(f"{name} = {show(p)} is a file; a folder path is needed")
    if state == "file" and not force:
        raise ParameterError(
            f"{name} = {show(p)} exists; refusing to overwrite it (use --force, or choose another path)"
        )
    if state == "dir" and kind == "dir" and not (resume or force):
        try:
            occupied = any(p.iterdir())
        except OSError as exc:
            raise ParameterError(f"{name} = {show(p)} cannot be read: {exc.strerror or exc}") from None
        if occupied:
            raise ParameterError(f"{name} = {show(p)} exists and is not empty (use --force, or choose another folder)")
    # the nearest existing ancestor must be a folder we can write into
    anc = p if state == "dir" else p.parent
    if not parents and state == "missing" and _stat_kind(anc, name) == "missing":
        raise ParameterError(
            f"{name} = {show(p)} cannot be written: the folder {show(anc)} does not exist (create it first)"
        )
    while _stat_kind(anc, name) == "missing":
        if anc.parent == anc:
            break
        anc = anc.parent
    if _stat_kind(anc, name) != "dir":
        raise ParameterError(f"{name} = {show(p)} cannot be created: {show(anc)} is a file, not a folder")
    if not _writable(anc):
        raise ParameterError(f"{name} = {show(p)} cannot be written: the folder {show(anc)} is not writable")
    return p


def _writable(folder: Path) -> bool:
    """Can files be created in ``folder``?  Asked of the OS, then tried with a probe file."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        st = os.statvfs(folder)
        if st.f_flag & os.ST_RDONLY:
            return False
    except OSError:  # pragma: no cover
        return False
    try:
        fd, probe = tempfile.mkstemp(prefix=".beadpack-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:  # pragma: no cover - created but not removable: still writable
        pass
    return True


def check_input_file(path, *, name: str = "input") -> Path:
    """An input file that exists, is a regular file and can be read; else :class:`ParameterError`."""
    p = _as_path(path, name)
    state = _stat_kind(p, name)
    if state in ("missing", "broken-link"):
        raise ParameterError(f"{name} = {show(p)} does not exist")
    if state == "dir":
        raise ParameterError(f"{name} = {show(p)} is a folder, not a file")
    if state == "other":
        raise ParameterError(f"{name} = {show(p)} is not a regular file")
    if not os.access(p, os.R_OK):
        raise ParameterError(f"{name} = {show(p)} cannot be read (permission denied)")
    return p
