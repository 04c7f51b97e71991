"""Where a campaign's steps run: in-process, in a local process pool, or on a dask.distributed cluster.

Every executor has ``submit(fn, *args) -> Future``, ``slots`` (how many steps it runs at once),
``label`` (for the log) and ``close(cancel=False)``.

Pool workers die with their parent.  A worker of :class:`_PoolExecutor` is a child of the
campaign's process; if that process is killed (``kill -9``, the OOM killer), the worker must not
go on writing steps into the output folder, nor idle forever.  Its initializer
(:func:`_worker_init`) therefore

* asks Linux for a parent-death signal, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills
  the worker as soon as its parent dies;
* starts a watchdog thread that polls ``os.getppid()`` against the parent's pid and leaves with
  ``os._exit`` (no cleanup, no write) when they differ: the same guarantee where prctl is not
  available, and a second line of defence where it is.

A worker killed in the middle of a write leaves at most a ``*.tmp-*`` file, which the next run
removes (:func:`beadpack.io.atomic.remove_stale_temporaries`); the step has no record, so it runs
again.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading

from beadpack.core.errors import ParameterError
from beadpack.core.threads import cap_numba_threads, usable_cpus
from beadpack.core.validate import check_int, check_range
from beadpack.study.spec import CampaignError

logger = logging.getLogger(__name__)

#: seconds between two checks of the watchdog thread of a pool worker
WATCHDOG_SECONDS = 0.2
#: exit status of a worker whose parent died
ORPHAN_EXIT = 70
#: most local worker processes (``workers``)
MAX_WORKERS = 4096
#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``
_PR_SET_PDEATHSIG = 1


def _set_parent_death_signal() -> bool:
    """Linux only: have the kernel send SIGKILL to this process when its parent dies; True if set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):  # pragma: no cover - no libc / no prctl
        return False


def _watchdog(parent_pid: int, period: float) -> None:
    import time

    while True:
        if os.getppid() != parent_pid:
            os._exit(ORPHAN_EXIT)  # no cleanup handlers, no buffered output, no write
        time.sleep(period)


def _worker_init(parent_pid: int) -> None:
    """Initializer of a pool worker: die with the parent (prctl and a watchdog), one numba thread."""
    _set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(ORPHAN_EXIT)
    threading.Thread(target=_watchdog, args=(parent_pid, WATCHDOG_SECONDS), name="beadpack-watchdog",
                     daemon=True).start()  # fmt: skip
    cap_numba_threads(1)  # one numba thread per worker: the pool already uses every core


class _SerialExecutor:
    label = "in-process"
    slots = 1

    def submit(self, fn, *args):
        from concurrent.futures import Future

        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except Exception as exc:  # noqa: BLE001 - reported by the runner
            f.set_exception(exc)
        return f

    def close(self, cancel: bool = False) -> None:
        pass


class _PoolExecutor:
    def __init__(self, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawn: a clean interpreter per worker (forking a process whose numba or
        # progress threads are running is unsafe); its parent is this process
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                         initializer=_worker_init, initargs=(os.getpid(),))  # fmt: skip
        self.slots = workers
        self.label = f"local process pool, {workers} worker(s)"

    def submit(self, fn, *args):
        return self._pool.submit(fn, *args)

    def close(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)


class _DaskExecutor:
    def __init__(self, address: str, timeout: float):
        try:
            from distributed import Client
        except ImportError:
            raise CampaignError(
                "--scheduler needs dask.distributed: install it with  pip install 'beadpack[dask]'"
            ) from None
        try:
            self._client = Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is one clear error
            raise CampaignError(f"cannot reach the Dask scheduler at {address} ({type(exc).__name__}: {exc})") from None
        try:
            self._client.wait_for_workers(1, timeout=timeout)
        except Exception:  # noqa: BLE001
            self._client.close()
            raise CampaignError(f"the Dask scheduler at {address} has no workers (waited {timeout:g} s)") from None
        nw = len(self._client.scheduler_info().get("workers", {}))
        threads = sum(self._client.nthreads().values())
        self.slots = max(1, threads)
        self.label = f"dask scheduler {address}, {nw} worker(s), {threads} thread(s)"

    def submit(self, fn, *args):
        return self._client.submit(fn, *args, pure=False)

    def close(self, cancel: bool = False) -> None:
        self._client.close()


def default_workers() -> int:
    """The usable cores of this process (the default pool size)."""
    return usable_cpus()


def oversubscription(workers: int) -> str | None:
    """A warning when ``workers`` single-thread steps would share cores with each other or with other jobs.

    numba's threads stall when a core is shared (issue #17: 6.4× slower steps with two other jobs on a
    2-core machine), so every step runs one thread, and the pool should not exceed the free cores.
    """
    cores = default_workers()
    if workers > cores:
        return (f"{workers} workers on {cores} usable core(s): steps will share cores and run slower than "
                f"with workers = {cores}")  # fmt: skip
    try:
        load = os.getloadavg()[0]
    except OSError:  # pragma: no cover - not available on this platform
        return None
    if load + workers > 1.25 * cores:
        return (f"the machine is busy (load average {load:.1f} on {cores} core(s)): {workers} more worker(s) will "
                "share cores with other jobs; steps will be slower, results the same")  # fmt: skip
    return None


def check_executor_options(scheduler: str | None, workers: int | None, timeout: float) -> int | None:
    """Validate the executor options before anything runs; returns the pool size (None with a scheduler)."""
    check_range("scheduler_timeout", timeout, 0.0, 3600.0, low_open=True)
    if scheduler is not None:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise CampaignError(f"scheduler = {scheduler!r} must be an address like tcp://HOST:PORT")
        return None
    if workers is None:
        return default_workers()
    if isinstance(workers, str):
        raise ParameterError(f"workers = {workers!r} must be an integer (allowed range [0, {MAX_WORKERS}])")
    return check_int("workers", workers, 0, MAX_WORKERS)


def _make_executor(scheduler: str | None, workers: int | None, timeout: float):
    workers = check_executor_options(scheduler, workers, timeout)
    if scheduler:
        return _DaskExecutor(scheduler, timeout)
    return _SerialExecutor() if workers == 0 else _PoolExecutor(workers)
