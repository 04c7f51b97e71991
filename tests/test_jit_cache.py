"""The numba cache of a package's kernels is invalidated by an edit of any of its kernel modules
(core/jit_cache.py), where numba alone keys each function on its own file."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from beadpack.core.jit_cache import PACKAGE_ROOT, numba_sources_digest
from beadpack.core.version import sources_digest

CALLEE = """
import numba
@numba.njit(cache=True)
def law(x):
    return x + {value}
"""

CALLER = """
import numba
from kernels.callee import law
@numba.njit(cache=True)
def step(x):
    return law(x)
"""

RUN = """
import sys
sys.path.insert(0, {root!r})
if {guard}:
    from beadpack.core.jit_cache import install
    install({pkg!r})
from kernels.caller import step
print(step(1.0))
"""


def _run(root: Path, guard: bool) -> float:
    code = RUN.format(root=str(root), pkg=str(root / "kernels"), guard=guard)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}  # numba's in-tree cache
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    return float(out.stdout.split()[-1])


def _package(root: Path, value: int) -> None:
    pkg = root / "kernels"
    pkg.mkdir(parents=True, exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(textwrap.dedent(CALLEE.format(value=value)))
    (pkg / "caller.py").write_text(textwrap.dedent(CALLER))


def test_an_edit_of_a_callee_module_reaches_its_cached_caller(tmp_path):
    _package(tmp_path / "guarded", 1)
    _package(tmp_path / "plain", 1)
    assert _run(tmp_path / "guarded", True) == 2.0
    assert _run(tmp_path / "plain", False) == 2.0
    _package(tmp_path / "guarded", 10)  # only the callee's file changes
    _package(tmp_path / "plain", 10)
    assert _run(tmp_path / "guarded", True) == 11.0
    # numba alone keeps the caller's old machine code: the hazard the guard removes (should a numba
    # release key a function on its callees too, this fails, and the guard can go)
    assert _run(tmp_path / "plain", False) == 2.0


def test_the_digest_covers_the_kernel_modules_only(tmp_path):
    _package(tmp_path, 1)
    d0 = numba_sources_digest(str(tmp_path))
    (tmp_path / "kernels" / "notes.py").write_text("x = 1\n")  # no numba: no new digest
    sources_digest.cache_clear()
    assert numba_sources_digest(str(tmp_path)) == d0
    _package(tmp_path, 2)
    sources_digest.cache_clear()
    assert numba_sources_digest(str(tmp_path)) != d0
    assert len(numba_sources_digest(str(PACKAGE_ROOT))) == 64


def _cached_kernels(module) -> list:
    """The numba kernels of ``module`` that numba caches on disk."""
    return [v for v in vars(module).values() if hasattr(v, "py_func") and hasattr(getattr(v, "_cache", None), "_impl")]


def test_beadpack_s_own_kernels_are_stamped():
    from beadpack.elastic import amg, assembly
    from beadpack.engine import dynamics, pair_kernel

    digest = numba_sources_digest(str(PACKAGE_ROOT))
    for module in (dynamics, pair_kernel, assembly, amg):
        kernels = _cached_kernels(module)
        assert kernels, module
        for kernel in kernels:
            locator = kernel._cache._impl.locator
            assert type(locator).__name__.startswith("Package"), kernel
            assert locator.get_source_stamp()[1] == digest
