"""No number changed: the outputs recorded by ``tests/golden/record.py`` before the redesign.

The moduli must agree to 1e-12 relative (each solver against its own record; a list
is compared relative to its largest entry), the analysis likewise, and the
2000-step MD trajectory bit for bit (one numba thread).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent / "golden"
RTOL = 1e-12

_spec = importlib.util.spec_from_file_location("golden_record", HERE / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)
GOLDEN = json.loads((HERE / "golden.json").read_text())


def _compare(path: str, got, want, scale: float | None = None) -> list[str]:
    if isinstance(want, dict):
        bad = [f"{path}: keys differ: {sorted(set(got) ^ set(want))}"] if set(got) != set(want) else []
        for k in want:
            if k in record.VOLATILE or k not in got:
                continue
            bad += _compare(f"{path}.{k}", got[k], want[k])
        return bad
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{path}: {got!r} != {want!r}"]
        flat = [abs(x) for x in np.ravel(np.array(want, dtype=object)) if isinstance(x, float) and math.isfinite(x)]
        s = max(flat, default=0.0)
        return [b for k, (g, w) in enumerate(zip(got, want, strict=True)) for b in _compare(f"{path}[{k}]", g, w, s)]
    if isinstance(want, float) and isinstance(got, (int, float)):
        if math.isnan(want):
            return [] if math.isnan(got) else [f"{path}: {got!r} != nan"]
        ref = max(abs(want), scale or 0.0)
        return [] if abs(got - want) <= RTOL * ref else [f"{path}: {got!r} != {want!r}"]
    return [] if got == want else [f"{path}: {got!r} != {want!r}"]


@pytest.mark.parametrize("label,state,flags", record.CASES, ids=[c[0] for c in record.CASES])
def test_analyse_unchanged(label, state, flags):
    if flags:
        pytest.skip("the analysis does not depend on the moduli flags")
    got = record.cli_json(["analyse", str(HERE / f"state_{state}.h5"), "--json"])
    assert _compare(label, got, GOLDEN[label]["analyse"]) == []


@pytest.mark.parametrize("solver", record.SOLVERS)
@pytest.mark.parametrize("label,state,flags", record.CASES, ids=[c[0] for c in record.CASES])
def test_moduli_unchanged(label, state, flags, solver):
    if solver not in record.available_solvers():
        pytest.skip(f"{solver} is not installed")
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        got = record.moduli_record(HERE / f"state_{state}.h5", bool(flags), solver)
    finally:
        numba.set_num_threads(threads)
    assert _compare(label, got, GOLDEN[label][f"moduli_{solver}"]) == []


def test_md_trajectory_bit_identical():
    import numba

    threads = numba.get_num_threads()
    try:
        got = record.md_trajectory()
    finally:
        numba.set_num_threads(threads)
    want = np.load(HERE / "md.npz")
    for k in want.files:
        assert np.array_equal(got[k], want[k]), k
