"""No number changed: the outputs recorded by ``tests/golden/record.py`` before the redesign.

The moduli must agree to 1e-12 relative (each solver against its own record; a list
is compared relative to its largest entry, an imbalance ratio relative to 1), the analysis likewise, and the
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
#: records whose entries are residuals of sums that cancel (net force and torque over a grain's contacts, σ − P·1),
#: already divided by the scale of their terms (⟨|f|⟩, P): their round-off is a few ulps of 1, not of themselves
#: (seen: 1.602611458920585e-05 recomputed as 1.6026114589478438e-05, 2.7e-16 apart, on a fresh install with
#: numpy 2.4.6 and numba 0.68.1), so they are
#: compared to RTOL of 1
RESIDUALS = {"imbalance": {"force", "torque", "stress_anisotropy"}}
#: counts of stored entries, which depend on which exact cancellations round to 0.0 (the block assembly of #17
#: stores 32 fewer round-off entries of K at n = 4000 than ᵀG𝒦G did, and AMG's operator complexity moved by
#: 2e-5 while every modulus stayed within 1e-12): compared to this relative tolerance
STRUCTURE_RTOL = {"operator_complexity": 1e-3}

_spec = importlib.util.spec_from_file_location("golden_record", HERE / "record.py")
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)
GOLDEN = json.loads((HERE / "golden.json").read_text())


def _residual_scale(path: str, key: str) -> float | None:
    """1 for a dimensionless residual ratio of :data:`RESIDUALS`, else None (relative to the value itself)."""
    return 1.0 if key in RESIDUALS.get(path.rsplit(".", 1)[-1], ()) else None


def _compare(path: str, got, want, scale: float | None = None) -> list[str]:
    if isinstance(want, dict):
        bad = [f"{path}: keys differ: {sorted(set(got) ^ set(want))}"] if set(got) != set(want) else []
        for k in want:
            if k in record.VOLATILE or k not in got:
                continue
            if k in STRUCTURE_RTOL:
                if not math.isclose(got[k], want[k], rel_tol=STRUCTURE_RTOL[k]):
                    bad.append(f"{path}.{k}: {got[k]!r} != {want[k]!r}")
                continue
            bad += _compare(f"{path}.{k}", got[k], want[k], _residual_scale(path, k))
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


def test_an_imbalance_ratio_is_compared_to_ulps_of_one_and_everything_else_to_itself():
    want = {"imbalance": {"force": 1.602611458920585e-05, "mean_force": 0.008265205558295649}}
    roundoff = {"imbalance": {"force": 1.6026114589478438e-05, "mean_force": 0.008265205558295649}}
    assert _compare("A0", roundoff, want) == []
    moved = {"imbalance": {"force": 1.6026e-05 + 1e-11, "mean_force": 0.008265205558295649}}
    assert _compare("A0", moved, want) != []
    # a dimensional entry beside the ratios keeps its relative 1e-12
    drift = {"imbalance": {"force": 1.602611458920585e-05, "mean_force": 0.008265205558295649 * (1 + 1e-10)}}
    assert _compare("A0", drift, want) != []


def test_an_entry_count_is_compared_to_its_structure_tolerance_and_a_real_change_is_caught():
    want = {"solver_info": {"operator_complexity": 1.221545255668459, "iterations": 14}}
    assert _compare("A", {"solver_info": {"operator_complexity": 1.2215724363562008, "iterations": 14}}, want) == []
    assert _compare("A", {"solver_info": {"operator_complexity": 1.235, "iterations": 14}}, want) != []
