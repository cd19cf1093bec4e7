"""Running tasks in a worker: build the plant point and the law (cached), run the seeds, report.

:func:`run_chunk` is what every executor runs. Its ``payload`` names the
sweep: ``(key, None)`` when the worker already holds it (the default pool's
workers are forked after the parent registered it, so any experiment works,
lambdas included), or ``(key, bytes)`` with the sweep pickled (cloudpickle
when installed, else pickle) for executors whose workers start elsewhere; a
worker unpickles a sweep once.

Each worker thread keeps the plant points and laws it built: a law given as a
:class:`~pilc.LawSpec` is designed from the design model and the reference
only, so one design serves every plant point and seed (reset between runs).
A law given as a factory gets the changed experiment, so it is rebuilt for
every plant point (and for every seed if it takes one).
"""

import copy
import os
import pickle
import threading
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from pilc.engine.runs import run_laws
from pilc.errors import PilcError
from pilc.sweeps.processes import pin_blas

__all__ = ["run_chunk", "register", "TaskResult"]

_SPECS = OrderedDict()
_LOCAL = threading.local()
_CACHE_SIZE = 64


@dataclass
class TaskResult:
    """What a task sends back: per seed of its group ``E``, ``E_true`` (``(seed, trial)``),
    ``diverged`` and ``failed`` flags, ``reason`` texts; one ``warning`` text; ``seconds`` per run."""

    task: int
    E: np.ndarray
    E_true: np.ndarray
    diverged: np.ndarray
    failed: np.ndarray
    reason: list
    warning: str
    seconds: float


def register(key, spec):
    """Make ``spec`` known in this process under ``key`` (before a pool is forked)."""
    _SPECS[key] = spec
    while len(_SPECS) > 4:
        _SPECS.popitem(last=False)


def unregister(key):
    _SPECS.pop(key, None)


def _spec(payload):
    key, blob = payload
    spec = _SPECS.get(key)
    if spec is None:
        if blob is None:
            raise RuntimeError(f"sweep {key[:12]} is not known in worker process {os.getpid()}")
        spec = pickle.loads(blob)
        register(key, spec)
    return key, spec


class _LRU(OrderedDict):
    def get_or_make(self, key, make):
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = self[key] = make()
        while len(self) > _CACHE_SIZE:
            self.popitem(last=False)
        return value


def _caches(key):
    caches = getattr(_LOCAL, "caches", None)
    if caches is None or caches[0] != key:
        caches = _LOCAL.caches = (key, _LRU(), _LRU())
    return caches[1], caches[2]


def _simulate(spec, variant, task, law, make_law):
    experiment = variant
    input_disturbance, output_disturbance = experiment.disturbances_per_seed()
    runs, _ = run_laws(experiment.plant, {task.label: law if make_law is None else make_law}, experiment.reference,
                       experiment.n_trials, list(task.seeds), input_disturbance=input_disturbance,
                       output_disturbance=output_disturbance, noise_std=experiment.noise_std)
    return runs[task.label]


def _warning_text(caught):
    texts = []
    for item in caught:
        text = f"{item.category.__name__}: {item.message}"
        if text not in texts:
            texts.append(text)
    return "; ".join(texts)[:1000]


def run_task(key, spec, index):
    """Run task ``index`` of ``spec``; a run that diverges or a law that cannot be built is a result."""
    from pilc.harness.experiment import LawSpec
    from pilc.laws.base import ILCLaw

    variants, laws = _caches(key)
    task = spec.task(index)
    n_seeds, n_trials = len(task.seeds), spec.experiment.n_trials
    E = np.full((n_seeds, n_trials), np.nan)
    E_true = np.full((n_seeds, n_trials), np.nan)
    diverged = np.zeros(n_seeds, dtype=np.int8)
    failed = np.zeros(n_seeds, dtype=np.int8)
    reason = [""] * n_seeds
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            variant = variants.get_or_make(task.point_key, lambda: spec.variant(task.settings))
            given = spec.experiment.laws[task.label]
            if isinstance(given, LawSpec):
                law = laws.get_or_make(task.law_key, lambda: spec.law_maker(task, variant)[0])
                make_law = None
            elif isinstance(given, ILCLaw):
                law = laws.get_or_make(task.law_key, lambda: copy.deepcopy(given))
                make_law = None
            else:
                law, make_law = spec.law_maker(task, variant)
            results = _simulate(spec, variant, task, law, make_law)
        except (PilcError, np.linalg.LinAlgError) as exc:
            failed[:] = 1
            reason = [f"{type(exc).__name__}: {exc}"] * n_seeds
        else:
            for s, result in enumerate(results):
                E[s], E_true[s] = result.E, result.E_true
                if result.diverged is not None:
                    diverged[s], reason[s] = 1, result.diverged
    seconds = (time.perf_counter() - start) / n_seeds
    return TaskResult(index, E, E_true, diverged, failed, reason, _warning_text(caught), seconds)


def warm_up():
    """Load the compiled kernels in this worker (from numba's cache) with a two-sample campaign.

    Submitted once per worker when a pool starts, so that a worker's first
    cells do not wait for the kernels while the parent is still opening the store.
    """
    pin_blas()
    from pilc.engine.simulate import simulate_trials
    from pilc.laws.phase_lead import PhaseLeadILC

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_trials((np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]])), PhaseLeadILC(0.5), np.ones(2), 2)


def run_chunk(payload, indices, pin=True):
    """Run the tasks ``indices`` of the sweep named by ``payload`` (module docstring).

    ``pin``: set this process to one BLAS thread first (``False`` when the
    caller already holds it at one, as the in-process executor does).
    """
    if pin:
        pin_blas()
    key, spec = _spec(payload)
    return [run_task(key, spec, index) for index in indices]
