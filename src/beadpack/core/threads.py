"""Thread defaults of the numba kernels, set before any parallel kernel starts, and their fallback on a busy
machine (issue #17).

Each MD step has two parallel regions, so an idle thread waits twice per step for its partner. How it
waits is the trade-off:

- libgomp's default spins for 300 000 rounds before sleeping. On a quiet machine that costs nothing, but
  beside one CPU-bound process a spinning thread holds the core its partner needs, and the 2-thread step
  (n = 4000, 2 cores) slowed down 19–28×.
- ``OMP_WAIT_POLICY=PASSIVE`` puts idle threads to sleep at once. Beside a busy process the step then
  slowed only 1.0–1.4×, but every parallel region pays a wake-up, about 60 µs here, and the quiet 2-thread
  step was 23–25 % slower than with spinning (``benchmarks/bench_threads.py``, 2026-12-25).
- beadpack therefore sets a short spin, :data:`GOMP_SPINCOUNT_DEFAULT` rounds (about 0.1 ms), which
  bridges the gap between two regions of a step, and leaves the wait policy unset. A simulation with
  several chunks watches the CPU time of other processes (:func:`other_cpu_load`) and runs its chunks on
  one thread while the others hold a core in two windows in a row (:func:`threads_for`). Its chunks, and
  so its round-off, stay the same: the trajectory is bit for bit that of the quiet machine.

The defaults are set in ``os.environ``, so OpenMP programs that the same process starts inherit them.
libgomp reads them once, when it is loaded, so :func:`set_thread_defaults` runs when ``beadpack`` is
imported. A wait policy or a spin count that the user set is kept, and ``BEADPACK_ADAPTIVE_THREADS=0``
turns the fallback off.

A sleeping thread costs a wake-up at every parallel region, which a small packing cannot repay: below
:data:`beadpack.engine.dynamics.SERIAL_BELOW` grains a simulation runs on one thread (n = 200: 36–39 µs per
step, against 163–191 µs on 2 threads with the passive policy).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager

#: libgomp's spin count before an idle thread sleeps, set unless the environment names a policy or a count
GOMP_SPINCOUNT_DEFAULT = "10000"
#: the shortest window over which the CPU time of other processes is measured (s)
SAMPLE_SECONDS = 0.25
#: the environment variable that turns the busy-machine fallback off when it is "0"
ADAPTIVE_ENV = "BEADPACK_ADAPTIVE_THREADS"


def set_thread_defaults(environ: dict | None = None) -> dict:
    """Set ``GOMP_SPINCOUNT`` to :data:`GOMP_SPINCOUNT_DEFAULT` unless ``OMP_WAIT_POLICY`` or
    ``GOMP_SPINCOUNT`` is set; returns what was set."""
    env = os.environ if environ is None else environ
    done = {}
    if not env.get("OMP_WAIT_POLICY") and not env.get("GOMP_SPINCOUNT"):
        env["GOMP_SPINCOUNT"] = GOMP_SPINCOUNT_DEFAULT
        done["GOMP_SPINCOUNT"] = GOMP_SPINCOUNT_DEFAULT
    return done


def cap_numba_threads(k: int) -> int:
    """Cap numba's thread count at ``k`` from now on; returns the count before.

    Only ``numba.set_num_threads`` is used: changing ``NUMBA_NUM_THREADS`` in the environment of a process
    whose numba threads are running makes numba refuse to reload its configuration.
    """
    import numba  # here, not at import: set_thread_defaults must run before numba's OpenMP layer loads

    outer = numba.get_num_threads()
    if outer > k:
        numba.set_num_threads(k)
    return outer


@contextmanager
def at_most_threads(k: int) -> Iterator[None]:
    """numba's thread count capped at ``k`` inside the block (:func:`cap_numba_threads`) and restored after it."""
    outer = cap_numba_threads(k)
    try:
        yield
    finally:
        if outer > k:
            import numba

            numba.set_num_threads(outer)


# ---------------------------------------------------------------------------
# the busy-machine fallback
# ---------------------------------------------------------------------------


def parse_proc_stat(text: str) -> float:
    """Busy CPU time of the whole machine in clock ticks, from the ``cpu`` line of ``/proc/stat``.

    Busy is user + nice + system + irq + softirq: idle and I/O wait are not, and neither is steal (the
    hypervisor's) nor guest, which user already includes.
    """
    for line in text.splitlines():
        if line.startswith("cpu "):
            f = [float(x) for x in line.split()[1:]]
            f += [0.0] * (7 - len(f))
            return f[0] + f[1] + f[2] + f[5] + f[6]
    raise ValueError("/proc/stat has no 'cpu' line")


def threads_for(nchunk: int, others: float, ncpu: int) -> int:
    """Threads for ``nchunk`` chunks when other processes use ``others`` cores of ``ncpu``.

    As many as the free cores, rounded to the nearest, and at least one: a thread whose core another process
    holds stalls its partners at every barrier.
    """
    free = ncpu - max(others, 0.0)
    return max(1, min(int(nchunk), int(free + 0.5)))


class _OtherLoad:
    """The CPU time of other processes, in cores, sustained over the last two windows of at least
    :data:`SAMPLE_SECONDS` each (the smaller of the two): a burst of kernel work in one window (seen: 0.7 of a
    core, on a quiet machine after a run that wrote many files) is not a busy process."""

    def __init__(self) -> None:
        self._last: tuple[float, float, float] | None = None
        self._windows = [0.0, 0.0]
        try:
            self._tick = float(os.sysconf("SC_CLK_TCK"))
        except (AttributeError, ValueError, OSError):
            self._tick = 100.0

    def _snapshot(self) -> tuple[float, float, float] | None:
        try:
            with open("/proc/stat") as f:
                busy = parse_proc_stat(f.read()) / self._tick
        except (OSError, ValueError):
            return None
        t = os.times()
        return time.perf_counter(), busy, t.user + t.system

    def __call__(self) -> float:
        now = time.perf_counter()
        if self._last is not None and now - self._last[0] < SAMPLE_SECONDS:
            return min(self._windows)
        snap = self._snapshot()
        if snap is None:
            return 0.0
        wall = snap[0] - self._last[0] if self._last is not None else 0.0
        if wall > 0.0:
            others = max(0.0, ((snap[1] - self._last[1]) - (snap[2] - self._last[2])) / wall)
            self._windows = [self._windows[1], others]
        self._last = snap
        return min(self._windows)


#: the process's one monitor (:func:`other_cpu_load`)
_OTHER_LOAD = _OtherLoad()
_WARNED = [False]


def other_cpu_load() -> float:
    """Cores that other processes used over each of the last two windows (the smaller; Linux ``/proc/stat``;
    0 where unavailable)."""
    return _OTHER_LOAD()


def usable_cpus() -> int:
    """The cores this process may run on (its affinity where the platform has one)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def adaptive_threads(nchunk: int) -> int:
    """Threads a simulation of ``nchunk`` chunks should run on now (:func:`threads_for`); ``nchunk`` when the
    fallback is off (:data:`ADAPTIVE_ENV`) or cannot measure.  Logs a warning the first time it falls back."""
    if nchunk <= 1 or os.environ.get(ADAPTIVE_ENV, "1") == "0":
        return nchunk
    ncpu = usable_cpus()
    others = other_cpu_load()
    k = threads_for(nchunk, others, ncpu)
    if k < nchunk and not _WARNED[0]:
        _WARNED[0] = True
        logging.getLogger("beadpack").warning(
            "other processes use %.1f of %d CPUs: the MD kernels run on %d thread(s) of %d while they do "
            "(same chunks, same results; %s=0 turns this off)", others, ncpu, k, nchunk, ADAPTIVE_ENV)  # fmt: skip
    return k
