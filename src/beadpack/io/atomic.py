"""Atomic file writes (:func:`atomic_write` and its text/bytes/JSON helpers): a reader sees the old
file or the complete new one, never a partial one, even if the writer is killed; and
:func:`remove_stale_temporaries`, which clears the temporary files that killed writers leave.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

from beadpack.core.records import to_json

PathLike = str | os.PathLike

logger = logging.getLogger(__name__)

#: names of :func:`temporary_path`: ``<name>.tmp-<pid>-<8 hex digits>``
TEMPORARY_NAME = re.compile(r".+\.tmp-(?P<pid>[0-9]+)-[0-9a-f]{8}")


# ---------------------------------------------------------------------------
# atomic writes
# ---------------------------------------------------------------------------


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(folder: Path) -> None:
    # Makes the rename itself durable; not every platform allows it on a folder.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def temporary_path(path: PathLike) -> Path:
    """Name of the temporary file that :func:`atomic_write` uses for ``path``.

    ``<name>.tmp-<pid>-<random>`` in the same folder, so the final rename never
    crosses a file system and two writers (processes or threads) never collide.
    Stale ones, left by a killed process, match :data:`TEMPORARY_NAME` and are removed by
    :func:`remove_stale_temporaries`.
    """
    p = Path(path)
    return p.with_name(f"{p.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, OSError):
        return True  # exists (another user's) or cannot tell: keep its files
    return True


def remove_stale_temporaries(folder: PathLike, recursive: bool = True) -> int:
    """Remove the temporary files of :func:`atomic_write` that killed writers left in ``folder``
    (and its subfolders if ``recursive``); returns how many were removed.

    Only regular files named like :func:`temporary_path` (:data:`TEMPORARY_NAME`) are touched,
    and only those whose writer process is no longer alive on this machine, so a write in
    progress (in this process or another) is never broken.  Writers on other machines sharing
    the folder cannot be seen: call this only where no such writer runs, e.g. when a run starts
    or resumes.  A missing ``folder`` has nothing to remove.
    """
    root = Path(folder)
    if not root.is_dir():
        return 0
    removed = 0
    for f in root.rglob("*.tmp-*") if recursive else root.glob("*.tmp-*"):
        m = TEMPORARY_NAME.fullmatch(f.name)
        if m is None or _alive(int(m["pid"])):
            continue
        try:
            if not f.is_file() or f.is_symlink():
                continue
            f.unlink()
        except FileNotFoundError:
            continue  # removed meanwhile by another cleaner
        except OSError as exc:
            logger.warning("cannot remove the stale temporary file %s: %s", f, exc)
            continue
        removed += 1
        logger.info("removed the stale temporary file %s", f)
    return removed


def atomic_write(path: PathLike, writer: Callable[[Path], Any]) -> Path:
    """Write ``path`` atomically: ``writer(tmp)`` fills a temporary file, then it is renamed.

    The temporary file is fsynced before ``os.replace`` and the folder after it,
    so readers see either the old file or the complete new one, never a partial
    one, even if the process is killed.  If ``writer`` raises, the temporary
    file is removed, ``path`` is untouched and the exception propagates.
    Returns ``path``.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"cannot write {path}: folder {folder} does not exist")
    tmp = temporary_path(path)
    try:
        writer(tmp)
        if not tmp.exists():
            raise RuntimeError(f"writer for {path} did not create its temporary file {tmp}")
        _fsync_path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(folder)
    return path


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """Atomically replace ``path`` with ``data``."""
    return atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: PathLike, text: str, encoding: str = "utf-8") -> Path:
    """Atomically replace ``path`` with ``text``."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Atomically replace ``path`` with the JSON encoding of ``obj``."""
    return atomic_write_text(path, to_json(obj, name=str(path), indent=indent) + "\n")
