"""Numba's on-disk cache, made to notice a change in any of beadpack's kernel modules.

Numba keys a cached function on the source of its own file only.  A kernel that calls a kernel of
another module (``dynamics.advance_steps`` calls ``pair_kernel.pair_forces_accumulate``) has the callee
compiled into it, so after an edit of the callee's file numba loads the caller's old machine code: the
old law runs, silently, until the cache is cleared.  An editable install that pulls a change of
``pair_kernel.py`` alone would do the same.

:func:`install` puts locators in front of numba's own for the files of one package.  They find the
cache where numba's would, and stamp every entry with a digest of all the package's modules that use
numba, so an edit of any of them invalidates every kernel of the package and nothing else.
"""

from __future__ import annotations

from pathlib import Path

from beadpack.core.version import PACKAGE_ROOT, sources_digest


def numba_sources_digest(root: str) -> str:
    """SHA-256 over the paths and contents of the ``.py`` files under ``root`` that import numba."""
    return sources_digest(root, b"import numba")


def _locators(root: Path) -> list[type]:
    """Subclasses of numba's source-file locators for the files under ``root`` (in numba's order)."""
    from numba.core import caching

    # older numba releases name them with a leading underscore
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    base = [getattr(caching, name, None) or getattr(caching, "_" + name, None) for name in names]
    root_s = str(root)

    def from_function(cls, py_func, py_file):
        try:
            inside = Path(py_file).resolve().is_relative_to(root)
        except (OSError, ValueError):
            return None
        return super(cls, cls).from_function(py_func, py_file) if inside else None

    def get_source_stamp(self):
        # the file's own stamp, as numba makes it, and the digest of its package's kernel modules
        return super(type(self), self).get_source_stamp(), numba_sources_digest(root_s)

    made = []
    for cls in base:
        if cls is None:
            continue
        sub = type(f"Package{cls.__name__}", (cls,), {"get_source_stamp": get_source_stamp, "__module__": __name__})
        sub.from_function = classmethod(from_function)
        sub._package_root = root_s
        made.append(sub)
    return made


def install(root: Path = PACKAGE_ROOT) -> bool:
    """Stamp the numba cache of the kernels under ``root`` with :func:`numba_sources_digest`; idempotent.

    Returns False, and changes nothing, where numba's caching module lacks the expected locator list.
    """
    try:
        from numba.core import caching
    except ImportError:  # a numba without this module: its own cache keys stay
        return False
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)  # older: _CacheImpl
    classes = getattr(impl, "_locator_classes", None)
    if not isinstance(classes, list):
        return False
    root = Path(root).resolve()
    if any(getattr(c, "_package_root", None) == str(root) for c in classes):
        return True
    classes[:0] = _locators(root)
    return True
