"""``pilc.sweep``: an experiment over axes, on an executor, into a store.

The loop keeps at most one **batch** of runs between their submission and the
store (submitted, running, or finished and waiting to be written) and writes
the finished ones whenever half a batch is ready: a kill loses at most one
batch, and the workers never wait for the store. Tasks go out in chunks of
about a quarter of a batch per worker, so each worker has work queued.

Unless ``batch`` is given, the batch follows the cost of a run: after every
write it becomes the runs of about :data:`WINDOW_SECONDS` of work on all
workers (at least ``max(64, 32 x workers, seed_group)`` runs, at most
:data:`LARGEST_BATCH`), so cheap runs are not slowed by writes and chunk
round trips, and a kill of slow runs loses little time.
"""

import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, wait

import numpy as np

from pilc._validation import as_int
from pilc.errors import PilcTypeError, PilcValueError
from pilc.sweeps.axes import make_axes
from pilc.sweeps.executors import check_executor, executing
from pilc.sweeps.plan import SweepSpec, check_seeds
from pilc.sweeps.processes import _threadpoolctl, single_threaded_blas
from pilc.sweeps.progress import Progress
from pilc.sweeps.store import SweepStore, _xarray, check_store_path, sweep_attrs

__all__ = ["sweep"]


WINDOW_SECONDS = 2.0
"""Seconds of work (on all workers) the adaptive batch aims at."""

LARGEST_BATCH = 4096
"""Largest adaptive batch (runs)."""


def _smallest_batch(workers, seed_group):
    return max(64, 32 * workers, seed_group)


def _adapted(results, runs, workers, floor):
    """The batch of about WINDOW_SECONDS of work, from the run times of ``results``."""
    seconds = sum(result.seconds * len(result.reason) for result in results) / max(1, runs)
    return int(max(floor, min(LARGEST_BATCH, WINDOW_SECONDS * workers / max(seconds, 1e-6))))


def _require_store_packages():
    """The sweep extra's store packages, found without importing them (the import comes with the store)."""
    import importlib.util

    if importlib.util.find_spec("xarray") is None or importlib.util.find_spec("h5netcdf") is None:
        _xarray()  # raises the store's own message


def _next_chunk(spec, queue, runs_per_chunk):
    """Pop consecutive pending tasks of about ``runs_per_chunk`` runs (at least one task)."""
    indices, runs = [], 0
    while queue and (not indices or runs + spec.task_runs(queue[0]) <= runs_per_chunk):
        index = queue.popleft()
        indices.append(index)
        runs += spec.task_runs(index)
    return indices, runs


def _arrays(spec, results):
    """The store's per-cell arrays of finished tasks (a task fills its cells at every copy)."""
    cells, E, E_true, diverged, failed, reason, warning, seconds = [], [], [], [], [], [], [], []
    for result in results:
        flat = spec.cells(result.task)
        copies, n_seeds = flat.shape
        cells.append(flat.ravel())
        E.append(np.broadcast_to(result.E, (copies, *result.E.shape)).reshape(-1, result.E.shape[1]))
        E_true.append(np.broadcast_to(result.E_true, (copies, *result.E.shape)).reshape(-1, result.E.shape[1]))
        diverged.append(np.tile(result.diverged, copies))
        failed.append(np.tile(result.failed, copies))
        reason.extend(list(result.reason) * copies)
        warning.extend([result.warning] * (copies * n_seeds))
        seconds.append(np.full(copies * n_seeds, result.seconds))
    return {
        "cell": np.concatenate(cells), "E": np.concatenate(E), "E_true": np.concatenate(E_true),
        "diverged": np.concatenate(diverged), "failed": np.concatenate(failed),
        "done": np.ones(sum(c.size for c in cells), dtype=np.int8),
        "reason": np.array(reason, dtype=str), "warning": np.array(warning, dtype=str),
        "seconds": np.concatenate(seconds),
    }


def _execute(execution, spec, store, pending, batch, progress, started=None):
    """Submit chunks within the batch, store finished results by half batches (module docstring).

    ``batch=None`` adapts it (module docstring). ``started()``, when given, is
    called once the first chunks are submitted (the store's first write, done
    while the workers run them). Returns the last batch.
    """
    workers = execution.workers
    floor = _smallest_batch(workers, spec.seed_group)
    adaptive, batch = batch is None, batch or floor
    queue = deque(pending)
    queued_runs = sum(spec.task_runs(i) for i in queue)
    in_flight, finished, finished_runs = {}, [], 0

    def flush():
        nonlocal finished, finished_runs, batch
        if finished:
            store.write(_arrays(spec, finished))
            if adaptive:
                batch = _adapted(finished, finished_runs, workers, floor)
            finished, finished_runs = [], 0

    try:
        while queue or in_flight:
            in_flight_runs = sum(in_flight.values())
            # Guided chunks: never more than a share of what is left, so that near the end the
            # chunks shrink and every worker takes cells until the queue is empty.
            runs_per_chunk = max(1, min(batch // (4 * workers), queued_runs // (2 * workers)))
            while queue and (in_flight_runs + finished_runs + spec.task_runs(queue[0]) <= batch
                             or not (in_flight or finished)):
                indices, runs = _next_chunk(spec, queue, min(runs_per_chunk, batch - in_flight_runs - finished_runs))
                in_flight[execution.submit(indices)] = runs
                in_flight_runs += runs
                queued_runs -= runs
            if started is not None:
                started()
                started = None
            if not in_flight:
                flush()
                continue
            done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
            for future in done:
                runs = in_flight.pop(future)
                results = future.result()
                finished.extend(results)
                finished_runs += runs
                progress.update(runs, int(sum(r.diverged.sum() for r in results)),
                                int(sum(r.failed.sum() for r in results)))
            if 2 * finished_runs >= batch or not (queue or in_flight):
                flush()
    except BaseException:
        flush()  # what finished is kept, whatever stopped the loop
        raise
    return batch


def sweep(experiment, axes=None, seeds=None, store=None, resume=True, executor=None, *, n_trials=None,
          workers=None, batch=None, seed_group=8, progress=True, consolidate_every=300.0):
    """Run an experiment over a grid of axes and seeds; every run's E per trial, stored as it goes.

    A cell is one run of the experiment's trials: one law, one value of every
    axis, one seed. A run that diverges, or a law that cannot be built at a
    cell (no stabilising design), is a result: flagged, with the reason.

    Parameters
    ----------
    experiment : Experiment
    axes : dict, optional
        ``name -> values`` (:mod:`pilc.sweeps.axes`): ``"law"``, a plant
        field (``gain_error``, ``delay``, ``quantisation``, ``input_limits``),
        ``noise_std``, or ``"LABEL.PARAMETER"`` of a law given as a
        :class:`~pilc.LawSpec` (``"predictive.pole_radius"``). Values are a
        sequence or a dict ``{coordinate: value}``. An unknown name or a value
        the field refuses is an error before any run.
    seeds : sequence of int, optional
        Noise seeds (default: the experiment's).
    store : str or pathlib.Path, optional
        A ``.nc`` file (:mod:`pilc.sweeps.store`); default: results in memory only.
    resume : bool, default True
        Continue the store if it holds this sweep (only its missing cells
        run); ``False`` refuses an existing store.
    executor : None, "serial", concurrent.futures.Executor or distributed.Client
        Where tasks run (:mod:`pilc.sweeps.executors`; a Dask cluster:
        ``with pilc.sweeps.dask_executor("local") as ex: pilc.sweep(..., executor=ex)``).
        Every executor gives the same numbers.
    n_trials : int, optional
        Trials per run (default: the experiment's).
    workers : int, optional
        Processes of the default pool (default: all cores).
    batch : int, optional
        Runs that may be between submission and the store at once: what a
        kill can lose. Default: adapted to the run time, about 2 s of work on
        all workers and at least ``max(64, 32 * workers, seed_group)``
        (:mod:`pilc.sweeps.run`).
    seed_group : int, default 8
        Seeds run together in one task (one kernel call where the law allows).
        Part of the sweep's definition: the grouping changes rounding, so a
        store resumes only with the same value.
    progress : bool or callable, default True
        A bar on standard error when it is a terminal; or
        ``progress(done, total, diverged)``.
    consolidate_every : float, default 300
        Seconds between rewrites of the store file while running.

    Returns
    -------
    xarray.Dataset
        Dimensions ``(law, *axes, seed, trial)``: ``E``, ``E_true``,
        ``diverged``, ``failed``, ``done``, ``reason``, ``warning``,
        ``seconds``; attribute ``sweep`` holds the experiment's description
        (JSON). The layout of :mod:`pilc.sweeps.store`.
    """
    from pilc.harness.experiment import Experiment

    if not isinstance(experiment, Experiment):
        raise PilcTypeError(f"experiment must be a pilc.Experiment, got {type(experiment).__name__}")
    _require_store_packages()
    _threadpoolctl()
    if n_trials is not None:
        experiment = experiment.with_changes(n_trials=as_int(n_trials, "n_trials", 1))
    seeds = check_seeds(experiment.seeds if seeds is None else seeds)
    seed_group = min(as_int(seed_group, "seed_group", 1), len(seeds))
    if workers is not None:
        workers = as_int(workers, "workers", 1)
    if batch is not None:
        batch = as_int(batch, "batch", 1)
        if batch < seed_group:
            raise PilcValueError(f"batch must be at least seed_group ({seed_group}) runs, got {batch}")
    if not (isinstance(progress, bool) or callable(progress)):
        raise PilcTypeError(f"progress must be True, False or a callable, got {progress!r}")
    check_executor(executor, workers)
    path = None if store is None else check_store_path(store, resume)
    with single_threaded_blas():
        labels, made = make_axes(experiment, axes, n_seeds=len(seeds))
        spec = SweepSpec(experiment, labels, made, seeds, seed_group)
        description = spec.describe()
    fingerprint = spec.fingerprint(description)
    attrs = sweep_attrs(spec, description, fingerprint)
    # The workers start (and load the compiled kernels) while this process reads the store, and
    # run the first cells while it imports the netCDF packages and writes the store's first
    # version; a sweep with every cell stored starts them for nothing.
    with executing(executor, workers, spec, fingerprint) as execution:
        sweep_store = SweepStore(path, spec, attrs, consolidate_every)
        opened = False
        try:
            state = sweep_store.open(consolidate=False)
            opened = True
            firsts = spec.first_cells()
            pending = [int(i) for i in np.flatnonzero(state.done[firsts] == 0)]
            resumed_runs = spec.n_runs - sum(spec.task_runs(i) for i in pending)
            start = time.perf_counter()
            meter = Progress(sum(spec.task_runs(i) for i in pending), progress, resumed_runs)
            name, n_workers, last_batch = "none (all cells stored)", 0, 0
            try:
                if pending:
                    name, n_workers = execution.name, execution.workers
                    last_batch = _execute(execution, spec, sweep_store, pending, batch, meter,
                                          started=sweep_store.consolidate)
            finally:
                meter.close()
            sweep_store.attrs.update(last_session_runs=meter.done, last_session_resumed_runs=resumed_runs,
                                     last_session_seconds=time.perf_counter() - start, last_session_executor=name,
                                     last_session_workers=n_workers, last_session_batch=last_batch)
        finally:
            if opened:
                sweep_store.close()
            else:
                sweep_store.release()
    return sweep_store.dataset()
