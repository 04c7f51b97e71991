"""The installed beadpack version and the digest of its sources (recorded in every output)."""

from __future__ import annotations

import functools
import hashlib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

try:
    __version__ = version("beadpack")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0.0.0+unknown"

#: the folder of the beadpack package
PACKAGE_ROOT = Path(__file__).resolve().parent.parent


@functools.lru_cache(maxsize=8)
def sources_digest(root: str = str(PACKAGE_ROOT), containing: bytes = b"") -> str:
    """SHA-256 over the relative paths and contents of the ``.py`` files under ``root``, in sorted order; with
    ``containing``, of only the files whose text contains it.  Cached per process."""
    h = hashlib.sha256()
    for path in sorted(Path(root).rglob("*.py")):
        text = path.read_bytes()
        if containing in text:
            h.update(str(path.relative_to(root)).encode() + b"\0" + text)
    return h.hexdigest()
