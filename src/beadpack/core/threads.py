"""Thread defaults of the numba kernels, set before any parallel kernel starts (issue #17).

numba's OpenMP layer (libgomp) spins its idle threads by default. On a machine where another
process wants the same cores, a spinning thread holds a core its partner needs at the next barrier,
and the MD step, with two parallel regions per step, slowed down 19–28× beside one CPU-bound process
(n = 4000, 2 threads, 2 cores, 5 paired rounds). A passive wait policy puts idle threads to sleep: the
same run slowed down 1.3–1.6×, less than LAMMPS ``mpirun -np 2`` (2.8–4.3×). On a quiet machine the step
was 3–14 % slower than with spinning threads (median 0.165 against 0.155 µs per particle-step), within
this machine's drift (``benchmarks/bench_threads.py``; the README's performance table).

The policy is set in ``os.environ``, so OpenMP programs that the same process starts inherit it.

A sleeping thread costs a wake-up at every parallel region (about 60 µs per region on this machine), which a
small packing cannot repay: below :data:`beadpack.engine.dynamics.SERIAL_BELOW` grains a simulation runs on
one thread (n = 200: 36–39 µs per step, against 163–191 µs on 2 threads).

libgomp reads ``OMP_WAIT_POLICY`` once, when it is loaded, so :func:`set_thread_defaults` runs when
``beadpack`` is imported. A value the user set is kept.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

#: the OpenMP wait policy beadpack sets unless the environment already names one
OMP_WAIT_POLICY_DEFAULT = "PASSIVE"


def set_thread_defaults(environ: dict | None = None) -> dict:
    """Set ``OMP_WAIT_POLICY`` to :data:`OMP_WAIT_POLICY_DEFAULT` unless it is set; returns what was set."""
    env = os.environ if environ is None else environ
    done = {}
    if not env.get("OMP_WAIT_POLICY"):
        env["OMP_WAIT_POLICY"] = OMP_WAIT_POLICY_DEFAULT
        done["OMP_WAIT_POLICY"] = OMP_WAIT_POLICY_DEFAULT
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
