"""What every process that runs sweep cells does first: one BLAS thread, and exit with its parent.

**One BLAS thread.** pilc's matrices are small; a multi-threaded BLAS only
adds contention (``benchmarks/_single_thread_blas.py``), and its blocked
reductions round differently from a single thread's, so results would depend
on where a cell ran (a dask worker pins one thread by itself). Environment
variables act only before numpy loads its BLAS, and a forked worker inherits a
loaded one, so the number of threads is set at run time through
``threadpoolctl`` (part of the ``sweep`` extra).

**Exit with the parent.** A process-pool worker blocked on its task queue
does not notice that its parent was killed (the queue's other ends stay open
in its siblings). Each worker asks Linux to send it SIGKILL when the parent
dies (``prctl(PR_SET_PDEATHSIG)``) and, on any system, polls its parent id
once a second.
"""

import contextlib
import os
import signal
import sys
import threading
import time

__all__ = ["pin_blas", "single_threaded_blas", "init_pool_worker"]

_BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_PINNED_IN = None


def _threadpoolctl():
    try:
        import threadpoolctl
    except ImportError as exc:  # pragma: no cover - depends on the environment
        from pilc.errors import PilcValueError

        raise PilcValueError('sweeps need the sweep extra: pip install "pilc[sweep]" (threadpoolctl missing)') from exc
    return threadpoolctl


def pin_blas():
    """One BLAS thread in this process from now on (and in processes it starts); idempotent."""
    global _PINNED_IN
    if _PINNED_IN == os.getpid():
        return
    for variable in _BLAS_VARIABLES:
        os.environ[variable] = "1"
    _threadpoolctl().threadpool_limits(1, user_api="blas")
    _PINNED_IN = os.getpid()


@contextlib.contextmanager
def single_threaded_blas():
    """One BLAS thread in this process while the block runs (restored after)."""
    if _PINNED_IN == os.getpid():
        yield
        return
    with _threadpoolctl().threadpool_limits(1, user_api="blas"):
        yield


def _watch_parent(parent):
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:
            os._exit(1)


def init_pool_worker(parent):
    """Initializer of the default pool's workers (module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - unusual libc
            pass
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="pilc-parent-watch").start()
    pin_blas()
