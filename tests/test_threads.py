"""The thread defaults of core/threads.py: a short libgomp spin, set at import unless the user named a policy or a
spin count, and the fallback to fewer threads while other processes hold the cores."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from beadpack.core import threads
from beadpack.core.threads import GOMP_SPINCOUNT_DEFAULT, parse_proc_stat, set_thread_defaults, threads_for

_OURS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def test_the_default_is_set_when_the_environment_names_none():
    env: dict = {}
    assert set_thread_defaults(env) == {"GOMP_SPINCOUNT": "10000"}
    assert env["GOMP_SPINCOUNT"] == GOMP_SPINCOUNT_DEFAULT == "10000"
    assert "OMP_WAIT_POLICY" not in env


@pytest.mark.parametrize("user", [{"OMP_WAIT_POLICY": "PASSIVE"}, {"OMP_WAIT_POLICY": "ACTIVE"},
                                  {"GOMP_SPINCOUNT": "0"}])  # fmt: skip
def test_a_policy_or_spin_count_the_user_set_is_kept(user):
    env = dict(user)
    assert set_thread_defaults(env) == {}
    assert env == user


def _env_after_import(extra: dict, module: str = "beadpack") -> str:
    env = {k: v for k, v in os.environ.items() if k not in _OURS} | extra
    code = f"import os, {module}; print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('GOMP_SPINCOUNT'))"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()  # fmt: skip


def test_importing_beadpack_sets_the_spin_count_before_any_kernel_runs():
    assert _env_after_import({}) == "None 10000"
    # any submodule import runs the package's __init__ first
    assert _env_after_import({}, "beadpack.engine.dynamics") == "None 10000"


def test_importing_beadpack_keeps_the_users_policy():
    assert _env_after_import({"OMP_WAIT_POLICY": "PASSIVE"}) == "PASSIVE None"


PROC_STAT = """cpu  1000 20 300 50000 40 5 6 700 80 0
cpu0 500 10 150 25000 20 2 3 350 40 0
intr 12345
"""


def test_the_busy_time_counts_user_nice_system_irq_softirq_but_not_idle_iowait_steal_guest():
    assert parse_proc_stat(PROC_STAT) == 1000 + 20 + 300 + 5 + 6
    assert parse_proc_stat("cpu  7 0 3 90\n") == 10  # an old kernel's four fields
    with pytest.raises(ValueError, match="no 'cpu' line"):
        parse_proc_stat("intr 1\n")


@given(nchunk=st.integers(1, 64), others=st.floats(-1.0, 128.0), ncpu=st.integers(1, 64))
def test_the_thread_count_is_the_free_cores_between_one_and_the_chunks(nchunk, others, ncpu):
    k = threads_for(nchunk, others, ncpu)
    assert 1 <= k <= nchunk
    free = ncpu - max(others, 0.0)
    # never more threads than free cores (rounded), unless only one is left
    assert k == 1 or k <= free + 0.5


def test_two_chunks_keep_two_threads_on_a_quiet_machine_and_get_one_beside_a_busy_process():
    assert threads_for(2, 0.0, 2) == 2
    assert threads_for(2, 0.3, 2) == 2
    assert threads_for(2, 1.0, 2) == 1
    assert threads_for(2, 1.0, 4) == 2


def test_the_fallback_is_off_when_the_environment_says_so(monkeypatch):
    monkeypatch.setattr(threads, "other_cpu_load", lambda: 5.0)
    monkeypatch.setattr(threads, "_WARNED", [True])
    assert threads.adaptive_threads(2) == 1
    monkeypatch.setenv(threads.ADAPTIVE_ENV, "0")
    assert threads.adaptive_threads(2) == 2
    assert threads.adaptive_threads(1) == 1


def test_the_fallback_warns_once(monkeypatch, caplog):
    monkeypatch.setattr(threads, "other_cpu_load", lambda: 5.0)
    monkeypatch.setattr(threads, "_WARNED", [False])
    monkeypatch.delenv(threads.ADAPTIVE_ENV, raising=False)
    with caplog.at_level("WARNING", logger="beadpack"):
        threads.adaptive_threads(2)
        threads.adaptive_threads(2)
    lines = [r.getMessage() for r in caplog.records if "other processes use" in r.getMessage()]
    assert len(lines) == 1 and "BEADPACK_ADAPTIVE_THREADS=0" in lines[0]


def test_the_load_of_others_is_the_machines_busy_time_less_ours_sustained_over_two_windows(monkeypatch):
    monitor = threads._OtherLoad()
    # (wall s, machine busy s, our CPU s) every 0.5 s; the windows' loads of others: 1.0, 1.0, 0.0, 0.7, 1.0
    snaps = iter([(10.0, 100.0, 5.0), (10.5, 101.5, 6.0), (11.0, 103.0, 7.0), (11.5, 104.0, 8.0),
                  (12.0, 105.35, 9.0), (12.5, 106.85, 10.0)])  # fmt: skip
    monkeypatch.setattr(monitor, "_snapshot", lambda: next(snaps))
    monkeypatch.setattr(threads.time, "perf_counter", lambda: 1e9)  # every call is past the window
    assert monitor() == 0.0  # the baseline
    assert monitor() == 0.0  # one busy window is not yet a busy process
    assert monitor() == pytest.approx(1.0, rel=1e-12)
    assert monitor() == 0.0  # busy 1.0 s, all of it ours
    assert monitor() == 0.0  # a burst after a quiet window
    assert monitor() == pytest.approx(0.7, rel=1e-12)


def test_the_load_is_not_resampled_inside_the_window(monkeypatch):
    monitor = threads._OtherLoad()
    calls = []
    monkeypatch.setattr(monitor, "_snapshot", lambda: calls.append(1) or (threads.time.perf_counter(), 0.0, 0.0))
    monitor()
    monitor()
    assert len(calls) == 1


@pytest.mark.skipif(not os.path.exists("/proc/stat"), reason="no /proc/stat (not Linux)")
def test_a_busy_process_beside_this_one_is_measured_as_about_one_core():
    import time

    monitor = threads._OtherLoad()
    assert monitor() == 0.0  # the first call is the baseline
    busy = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() < t + 3:\n pass"])
    try:
        # this process sleeps, so that the busy one has a core even on a one-core machine (that our own CPU
        # time is not counted is the synthetic test above)
        time.sleep(0.6)
        monitor()
        time.sleep(0.6)
        others = monitor()  # the smaller of two windows of 0.6 s
    finally:
        busy.kill()
        busy.wait()
    # the busy process's core, less its start-up and the 10 ms ticks; other jobs of the machine may add to it
    assert 0.5 < others <= os.cpu_count() + 0.1
