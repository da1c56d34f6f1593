"""Worker processes: the pools that the CLI's ``--workers`` and the loft's ``workers`` use.

Every pool is of *spawned* processes (not forked: no lock or thread of the main process is
copied half-held), whose workers leave Ctrl-C to the main process; the main process stops
them at once on an interruption or an error (:func:`stop`).
"""

from __future__ import annotations

import os
import sys

from .errors import SliceReconError

__all__ = ["check_count", "spawn_pool", "stop", "ignore_interrupts", "run_in_workers",
           "each_in_workers", "shared"]


def check_count(n: int) -> int:
    """``--workers N`` as a process count: ``N`` itself, or one per usable core for 0.

    Raises
    ------
    SliceReconError
        A negative ``N``.
    """
    if n < 0:
        raise SliceReconError(f"--workers must be 0 (one per core) or more; got {n}")
    if n == 0:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # not on Linux
            return max(1, os.cpu_count() or 1)
    return n


def ignore_interrupts() -> None:
    """In a worker process: leave Ctrl-C to the main process, which stops the workers
    (each would otherwise print its own traceback and go on to its next task), and end
    when the main process is gone (:func:`_exit_with_parent`)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _exit_with_parent()


#: Seconds between a worker's looks at whether its main process is still there.
_PARENT_POLL = 0.5


def _exit_with_parent() -> None:
    """End this worker once its parent is gone.

    A main process ended by SIGKILL (or the out-of-memory killer) runs no clean-up, and a
    spawned pool's workers would go on with their task and then wait on their queue for
    ever.  On Linux the kernel is asked to send this process SIGKILL when its parent ends
    (``prctl(PR_SET_PDEATHSIG)``); everywhere, a thread compares the parent's id every
    ``_PARENT_POLL`` seconds with the one this worker started under (an orphan is given to
    another parent) and ends the process when it changed (a thread that runs only when no
    compiled call holds the interpreter, hence the kernel's way first).
    """
    import threading
    import time

    import multiprocessing

    # the process that started this one (the parent may be gone already, and this process
    # given to another, while it was still importing)
    started_by = multiprocessing.parent_process()
    parent = started_by.pid if started_by is not None else os.getppid()
    if os.getppid() != parent:
        os._exit(1)
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if os.getppid() != parent:  # the parent ended before the request
            os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(_PARENT_POLL)
        os._exit(1)

    threading.Thread(target=watch, name="slicerecon-exit-with-parent", daemon=True).start()


def spawn_pool(n: int, *, initializer=ignore_interrupts, initargs=()):
    """A ``ProcessPoolExecutor`` of ``n`` spawned processes; ``initializer`` runs in each
    as it starts (it should call :func:`ignore_interrupts`, as the default does)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=int(n), mp_context=multiprocessing.get_context("spawn"),
                               initializer=initializer, initargs=initargs)


def stop(pool) -> None:
    """Stop an executor's processes now: cancel what has not started, end what runs."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # shutdown drops them
    for proc in procs:
        proc.terminate()
    # then wait: the executor's thread sees them gone and closes its queues
    pool.shutdown(wait=True, cancel_futures=True)


def each_in_workers(task, items, *, workers: int, shared=None, cost=None, show_warning=None):
    """``(index, result, error)`` of each ``task(item)`` as it finishes, run in ``workers``
    spawned processes (as :func:`run_in_workers` runs them).

    ``error`` is the exception an item raised (its ``result`` None), so that one failing
    item loses nothing of the others; items go out in decreasing ``cost(item)``.  Closing
    the generator, or Ctrl-C while it waits, stops the workers.
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    items = list(items)
    order = sorted(range(len(items)), key=lambda i: -cost(items[i])) if cost else range(len(items))
    pool = spawn_pool(min(workers, len(items)), initializer=_init,
                      initargs=(shared, show_warning))
    try:
        futures = {pool.submit(task, items[i]): i for i in order}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=futures.get):
                exc = f.exception()
                yield futures[f], (None if exc else f.result()), exc
    except BaseException:  # Ctrl-C, or the caller closed the generator
        stop(pool)
        raise
    pool.shutdown()


#: What every task of a :func:`run_in_workers` process shares (set once per process).
_SHARED = None


def shared():
    """In a :func:`run_in_workers` task: the ``shared`` object its call was given."""
    return _SHARED


def _init(value, show_warning) -> None:
    import warnings

    global _SHARED
    _SHARED = value
    if show_warning is not None:
        warnings.showwarning = show_warning  # warnings read as in the main process
    ignore_interrupts()


def run_in_workers(task, items, *, workers: int, shared=None, cost=None, show: bool = False,
                   desc: str = "items", show_warning=None) -> list:
    """``[task(item) for item in items]``, run in ``workers`` spawned processes.

    ``task`` is a module-level function; ``shared`` is sent once to each process (not once
    per item), where the task finds it with :func:`shared`.  Items go out in decreasing
    ``cost(item)``, so the largest start first, and come back in the order of ``items``.
    ``show_warning``: a ``warnings.showwarning`` for the workers.  The first error an item
    raises is raised here; the items not started are cancelled and the workers stopped (so
    is Ctrl-C, which the workers leave to this process).
    """
    from concurrent.futures import FIRST_EXCEPTION, wait

    from tqdm import tqdm

    items = list(items)
    order = sorted(range(len(items)), key=lambda i: -cost(items[i])) if cost else range(len(items))
    out = [None] * len(items)
    pool = spawn_pool(min(workers, len(items)), initializer=_init,
                      initargs=(shared, show_warning))
    try:
        futures = {pool.submit(task, items[i]): i for i in order}
        pending = set(futures)
        with tqdm(total=len(items), desc=desc, unit=desc.rstrip("s") or "item",
                  disable=not show) as bar:
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for f in done:
                    out[futures[f]] = f.result()  # raises the item's error
                    bar.update(1)
    except BaseException:
        stop(pool)
        raise
    pool.shutdown()
    return out
