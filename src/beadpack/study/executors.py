"""TODO docstring (campaign)."""

from __future__ import annotations

import os

from beadpack.core.errors import ParameterError
from beadpack.study.spec import CampaignError
from beadpack.study.steps import _worker_init

# ---------------------------------------------------------------------------
# executors: in-process, local process pool, dask.distributed
# ---------------------------------------------------------------------------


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
        # progress threads are running is unsafe)
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                         initializer=_worker_init)  # fmt: skip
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


def _make_executor(scheduler: str | None, workers: int | None, timeout: float):
    if scheduler:
        if not isinstance(scheduler, str) or "://" not in scheduler:
            raise CampaignError(f"scheduler = {scheduler!r} must be an address like tcp://HOST:PORT")
        return _DaskExecutor(scheduler, timeout)
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ParameterError(f"workers = {workers!r} must be an integer >= 0 (0 = in-process)")
    return _SerialExecutor() if workers == 0 else _PoolExecutor(workers)
