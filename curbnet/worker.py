"""One second thread per process for stage work whose inner loops release the GIL.

The geometric stages are compiled kernels (numba, `nogil=True`) joined by short NumPy steps; on
two cores the column search runs beside the ring search (`stages.features.curb_features`) and
the curb memory's search beside the fits, the road angles beside the features' last steps
(`detector.CurbDetector`); the network's input build and
its decode each run in two halves of the rows (`in_halves`: `model.inputs.scan_to_tensor`,
`model.predict.LabelPredictor`). Outputs are the same, bit for bit, as in line (each computation is
the same; only when it runs changes).
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from typing import Callable, TypeVar

T = TypeVar("T")

NAME = "curbnet-stages"                                # the worker thread's name prefix
_POOL: tuple[int, ThreadPoolExecutor] | None = None   # (pid, its executor)


def second_thread() -> ThreadPoolExecutor | None:
    """This process's one worker thread: a new one after a fork (a forked child inherits the
    executor but not its thread, and would wait on it forever); None on that thread itself (work
    it submitted to itself would wait forever too)."""
    global _POOL
    if threading.current_thread().name.startswith(NAME):
        return None
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(1, thread_name_prefix=NAME))
    return _POOL[1]


def beside(pool: Executor | None, fn: Callable[..., T], *args) -> Callable[[], T]:
    """Start fn(*args) on the pool, beside what the caller does next; returns its result's getter.
    Without a pool fn runs in line, when the getter is called (so it may wait for work done before)."""
    if pool is None:
        return lambda: fn(*args)
    return pool.submit(fn, *args).result


def in_halves(pool: Executor | None, start: int, stop: int, fn: Callable[..., object], *args,
              mid: int | None = None) -> None:
    """fn(*args, start, mid) and fn(*args, mid, stop), mid halfway unless given (where the work is
    split evenly): the second on the pool beside the first, or here after it if the pool has not
    started it by then; without a pool fn(*args, start, stop) in line. For kernels over independent
    rows or columns that release the GIL and write disjoint parts of their outputs: the same bits
    as fn(*args, start, stop)."""
    mid = start + (stop - start) // 2 if mid is None else min(max(int(mid), start), stop)
    if pool is None:
        fn(*args, start, stop)
        return
    rest = pool.submit(fn, *args, mid, stop)
    fn(*args, start, mid)
    # A worker still busy with earlier work has not started the second half: it is done here
    # instead of waited for (the curb strip after the road angles, in a slow frame).
    if rest.cancel():
        fn(*args, mid, stop)
    else:
        rest.result()


def deferred(fn: Callable[..., T], *args) -> tuple[Callable[[], None], Future]:
    """A job that runs fn(*args) into a Future, and the Future: for a callee to start on its own
    pool when it has a worker free (`stages.features.curb_features(then=)`). An exception goes
    into the Future too, so whoever waits on it sees it."""
    fut: Future = Future()

    def job() -> None:
        try:
            fut.set_result(fn(*args))
        except BaseException as err:  # noqa: BLE001, handed to the waiter
            fut.set_exception(err)
    return job, fut
