"""Where tasks run: the default process pool, in this process, any Executor, or a Dask cluster.

* ``None`` - a process pool over all cores. Workers are forked where the
  system can (Linux), after the sweep is registered in the parent, so a task
  carries only its indices and any experiment works (law factories that are
  lambdas included); elsewhere they are spawned and the sweep is pickled.
  Workers run with one BLAS thread and exit when the parent dies
  (:mod:`pilc.sweeps.processes`).
* ``"serial"`` - in this process, one task after another.
* any ``concurrent.futures.Executor`` - the sweep travels pickled
  (cloudpickle when installed, so lambdas work; else pickle). A thread pool
  shares this process's sweep.
* a Dask cluster - :func:`dask_executor` (``"local"`` for a ``LocalCluster``
  on this machine, or a scheduler address), or a ``distributed.Client``: its
  executor interface (``Client.get_executor``), with the pickled sweep
  scattered to every worker once.
"""

import contextlib
import logging
import multiprocessing
import os
import pickle
import sys
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass

from pilc.errors import PilcTypeError, PilcValueError
from pilc.sweeps.processes import init_pool_worker, single_threaded_blas
from pilc.sweeps.worker import register, run_chunk, unregister, warm_up

__all__ = ["dask_executor", "executing", "Execution"]


class _Serial(Executor):
    """Runs each submitted call at once, in this process, with one BLAS thread until shut down."""

    def __init__(self):
        self._blas = contextlib.ExitStack()
        self._blas.enter_context(single_threaded_blas())

    def submit(self, fn, /, *args, **kwargs):
        future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - handed to the caller through the future
            future.set_exception(exc)
        return future

    def shutdown(self, wait=True, *, cancel_futures=False):
        self._blas.close()


@dataclass
class Execution:
    """An executor ready for a sweep: ``submit(indices) -> Future``, its worker count and a name."""

    executor: object
    payload: tuple
    workers: int
    name: str
    pin: bool = True

    def submit(self, indices):
        return self.executor.submit(run_chunk, self.payload, indices, self.pin)


def _pickled(spec):
    try:
        import cloudpickle

        dumps = cloudpickle.dumps
    except ImportError:
        dumps = pickle.dumps
    try:
        return dumps(spec)
    except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing here
        raise PilcTypeError(
            f"this sweep cannot be sent to the executor's workers ({type(exc).__name__}: {exc}); use the "
            "default pool (executor=None), install cloudpickle (it comes with the dask extra), or give the "
            "laws as LawSpec and disturbances as arrays"
        ) from exc


def _dask_client_type():
    # A Client exists only once distributed has been imported: importing it here (about half a
    # second) only to compare types would delay every sweep's first cell.
    distributed = sys.modules.get("distributed")
    return None if distributed is None else distributed.Client


def _terminate(pool):
    processes = getattr(pool, "_processes", None) or {}
    for process in list(processes.values()):
        if process.is_alive():
            process.terminate()


def check_executor(executor, workers):
    """Refuse an ``executor`` / ``workers`` pair :func:`executing` cannot run, before any store is written."""
    if workers is not None and executor is not None:
        raise PilcValueError("workers= applies to the default pool only; size your own executor yourself")
    if isinstance(executor, str) and executor != "serial":
        raise PilcValueError(f"executor must be None, 'serial', a concurrent.futures.Executor or a "
                             f"distributed.Client, got {executor!r} (a Dask scheduler: use dask_executor)")
    client_type = _dask_client_type()
    if not (executor is None or isinstance(executor, (str, Executor))
            or (client_type is not None and isinstance(executor, client_type))):
        raise PilcTypeError(f"executor must be None, 'serial', a concurrent.futures.Executor or a "
                            f"distributed.Client, got {type(executor).__name__}")


@contextlib.contextmanager
def executing(executor, workers, spec, key):
    """An :class:`Execution` for ``executor`` (module docstring), closed (pool shut down) after the block."""
    check_executor(executor, workers)
    client_type = _dask_client_type()
    if executor is None:
        workers = (os.cpu_count() or 1) if workers is None else workers
        fork = "fork" in multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if fork else "spawn")
        payload = (key, None) if fork else (key, _pickled(spec))
        register(key, spec)
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=init_pool_worker,
                                   initargs=(os.getpid(),))
        clean = False
        try:
            for _ in range(workers):  # the workers start now and load the kernels before the first cell
                pool.submit(warm_up)
            yield Execution(pool, payload, workers, f"process pool ({workers} {context.get_start_method()}ed workers)")
            clean = True
        finally:
            if not clean:
                _terminate(pool)
            pool.shutdown(wait=clean, cancel_futures=not clean)
            unregister(key)
        return
    if isinstance(executor, str):
        register(key, spec)
        serial = _Serial()
        try:
            yield Execution(serial, (key, None), 1, "serial (this process)", pin=False)
        finally:
            serial.shutdown()
            unregister(key)
        return
    if client_type is not None and isinstance(executor, client_type):
        executor = executor.get_executor(pure=False)
    client = getattr(executor, "_client", None)
    if client_type is not None and isinstance(client, client_type):
        blob = client.scatter(_pickled(spec), broadcast=True)
        workers = max(1, sum(client.nthreads().values()))
        yield Execution(executor, (key, blob), workers, f"dask ({workers} worker threads, {client.scheduler.address})")
        return
    if isinstance(executor, ThreadPoolExecutor):
        # The threads share this process: hold it at one BLAS thread for the sweep only (as the
        # serial executor does), instead of pinning the caller's process for good.
        register(key, spec)
        try:
            with single_threaded_blas():
                yield Execution(executor, (key, None), getattr(executor, "_max_workers", 1), "thread pool",
                                pin=False)
        finally:
            unregister(key)
        return
    workers = getattr(executor, "_max_workers", None) or os.cpu_count() or 1
    yield Execution(executor, (key, _pickled(spec)), workers, type(executor).__name__)


@contextlib.contextmanager
def dask_executor(scheduler="local", workers=None):
    """A Dask executor for :func:`pilc.sweep`: ``"local"`` starts a ``LocalCluster`` here, else connects.

    Parameters
    ----------
    scheduler : str
        ``"local"`` (one single-threaded worker process per core, or
        ``workers``) or a scheduler address (``tcp://host:8786``).
    workers : int, optional
        Workers of a local cluster.

    Yields
    ------
    concurrent.futures.Executor
        ``Client.get_executor(pure=False)``; the client (and a local cluster)
        is closed after the block.
    """
    try:
        import distributed
    except ImportError as exc:
        raise PilcValueError('a Dask scheduler needs the dask extra: pip install "pilc[dask]"') from exc
    if not isinstance(scheduler, str) or not scheduler:
        raise PilcValueError(f"scheduler must be 'local' or an address such as tcp://host:8786, got {scheduler!r}")
    cluster = None
    if scheduler == "local":
        cluster = distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                           processes=True, dashboard_address=None, silence_logs=logging.ERROR)
        client = distributed.Client(cluster)
    else:
        try:
            client = distributed.Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise PilcValueError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
    try:
        yield client.get_executor(pure=False)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
