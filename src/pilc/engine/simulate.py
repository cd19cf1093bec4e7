"""The engine: a plant, an ILC law and a reference, over several trials.

The simulator owns the plant; the law sees only the reference and the
measured output. Before every trial the plant state is reset to zero (the
paper's assumption under eq. 7).

Signal timing at sample ``p`` of trial ``k``::

    y(p)  = C x(p) + output_disturbance(p)          (true output)
    ym(p) = y(p) + noise_k(p)                        (measured output)
    u(p)  = law(ym(p), r(p))
    x(p+1) = A x(p) + B (u(p) + input_disturbance(p))

Two ways to run a trial, with the same result to rounding
(``tests/test_engine.py``):

* **compiled** - when the law is linear along the trial
  (:class:`~pilc.laws.base.LinearILCLaw`) and the plant describes itself
  (:meth:`~pilc.lti.plants.Plant.engine_form`), the law's
  :class:`~pilc.laws.description.TrialPlan` and the plant are run together
  in one compiled kernel (:func:`pilc.engine.kernels.closed_loop_trial`), the plant
  in modal coordinates when that is well conditioned
  (:func:`pilc.lti.models.modal_form`), every matrix stored by its nonzeros
  (:mod:`pilc.engine.packing`); several noise seeds of one law run in one call
  (:func:`simulate_seeds`);
  when the law also describes its update between trials
  (:meth:`~pilc.laws.base.LinearILCLaw.learning_update`, a
  :class:`~pilc.laws.description.LearningUpdate`), all trials and all
  updates run in one compiled call (:func:`pilc.engine.kernels.campaign`),
  for every seed of :func:`simulate_seeds` at once; a law that does not (a
  refitting estimator, a first trial unlike the next) learns in Python
  between trial calls and is asked again before the next trial;
* **steps** - otherwise, sample by sample through the law's step API and the
  plant's ``output``/``advance``, in the step protocol's one trial loop
  (:func:`pilc.engine.steps.run_trial`, which the machine runner runs too).

Measurement noise: all noise of a run is drawn before the first trial,
``numpy.random.default_rng(seed).standard_normal((n_trials, T, m_y)) * std``,
so a seed gives the same noise on either path and in :func:`simulate_seeds`.
"""

import copy
import math
import numbers
import os

import numpy as np

from pilc._content import content_key
from pilc.engine import kernels
from pilc.engine.cache import COMPILED
from pilc._validation import as_int, as_signal, require_memory
from pilc._version import __version__
from pilc.errors import DivergenceError, PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw, LinearILCLaw
from pilc.laws.description import TrialRecord
from pilc.lti.models import modal_form
from pilc.engine.packing import pack, pack_update, structure
from pilc.engine.steps import _generator  # noqa: F401  (tests compare its stream with default_rng)
from pilc.engine.steps import TrialSignals, as_noise_std, run_steps, seed_value, trial_signal
from pilc.lti.plants import as_plant
from pilc.results.trial_result import TrialResult

__all__ = ["simulate_trials", "simulate_seeds", "ENGINES", "engine_flops"]

ENGINES = ("auto", "compiled", "steps")
"""``engine=`` choices of :func:`simulate_trials`: the compiled kernel when possible, always it, or the step loop."""

ON_DIVERGENCE = ("raise", "flag")
"""``on_divergence=`` choices: raise :class:`~pilc.errors.DivergenceError`, or return the trials so far, flagged."""


_LARGEST_ENERGY = 1e300
"""The largest error energy ``E`` pilc accepts as a number (beyond it squares overflow)."""


def _safe_peak(n_values):
    """A magnitude below which ``n_values`` squared errors cannot reach :data:`_LARGEST_ENERGY`."""
    return math.sqrt(_LARGEST_ENERGY / max(n_values, 1)) / 2.0


def _divergence_limit(value):
    """``divergence_limit``: a positive float, or ``None`` for no limit (only non-finite outputs stop a trial)."""
    if value is None:
        return np.inf
    allowed = "a positive number, or None for no limit"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise PilcTypeError(f"divergence_limit must be {allowed}, got {value!r}")
    if not (0.0 < value < np.inf):
        raise PilcValueError(f"divergence_limit must be {allowed}, got {value!r}")
    return float(value)


class _Run:
    """Everything of one run that does not depend on the law's learning: validated once."""

    def __init__(self, plant, law, reference, n_trials, input_disturbance, output_disturbance, noise_std,
                 divergence_limit, engine, on_divergence, label="", reset=True):
        self.plant = as_plant(plant)
        if not isinstance(law, ILCLaw):
            raise PilcTypeError(f"law must be a pilc ILCLaw (the step protocol), got {type(law).__name__}")
        self.law = law
        self.n_trials = as_int(n_trials, "n_trials", 1)
        if not isinstance(label, str):
            raise PilcTypeError(f"label must be a str, got {label!r}")
        if not isinstance(reset, (bool, np.bool_)):
            raise PilcTypeError(f"reset must be True or False, got {reset!r}")
        if law.n_inputs != self.plant.n_inputs or law.n_outputs != self.plant.n_outputs:
            raise PilcValueError(
                f"law is for {law.n_inputs} input(s) / {law.n_outputs} output(s) but the "
                f"plant has {self.plant.n_inputs} / {self.plant.n_outputs}"
            )
        if engine not in ENGINES:
            raise PilcValueError(f"engine must be one of {ENGINES}, got {engine!r}")
        if on_divergence not in ON_DIVERGENCE:
            raise PilcValueError(f"on_divergence must be one of {ON_DIVERGENCE}, got {on_divergence!r}")
        self.on_divergence = on_divergence
        self.reference = np.ascontiguousarray(as_signal(reference, "reference", self.plant.n_outputs))
        self.n_samples = self.reference.shape[0]
        channels = 2 * self.plant.n_outputs + self.plant.n_inputs
        require_memory(8.0 * self.n_trials * self.n_samples * channels,
                       f"n_trials={self.n_trials} trials of {self.n_samples} samples", "run fewer trials per call")
        self.peak = max(float(self.reference.max()), -float(self.reference.min()))  # max |r|, without a temporary
        if self.peak > _safe_peak(self.reference.size):
            with np.errstate(over="ignore"):
                energy = np.sum(self.reference**2)
            if not energy < _LARGEST_ENERGY:
                raise PilcValueError(
                    f"reference is too large for float64 arithmetic: its largest entry {self.peak:.3g} makes the "
                    "squared error sum overflow; rescale its units"
                )
        self.limit = _divergence_limit(divergence_limit) * max(1.0, self.peak)
        if not math.isfinite(self.limit):
            self.limit = np.finfo(float).max
        self.d_in = trial_signal(input_disturbance, "input_disturbance", self.n_samples, self.plant.n_inputs,
                                 self.n_trials)
        self.d_out = trial_signal(output_disturbance, "output_disturbance", self.n_samples, self.plant.n_outputs,
                                  self.n_trials)
        self.std = as_noise_std(noise_std, self.plant.n_outputs)
        form = self.plant.engine_form() if isinstance(law, LinearILCLaw) else None
        if engine == "compiled" and form is None:
            raise PilcValueError(
                "engine='compiled' needs a law linear along the trial (pilc.laws.LinearILCLaw) and a plant with "
                "an engine form (LinearPlant, PerturbedPlant)"
            )
        use_compiled = form is not None and (engine == "compiled" or (engine == "auto" and kernels.FAST))
        self.form = form if use_compiled else None

    def dt(self):
        return getattr(self.plant, "dt", None)

    def signals(self, seed):
        """The run's disturbances with the measurement noise of ``seed`` (:class:`~pilc.engine.steps.TrialSignals`)."""
        return TrialSignals(self.d_in, self.d_out, self.std, seed)

    def metadata(self, seed):
        """JSON types describing the run, stored with the result."""
        return {
            "law": self.law.describe(),
            "seed": seed if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) else None,
            "noise_std": self.std.tolist(),
            "n_trials": self.n_trials,
            "engine": "compiled" if self.form is not None else "steps",
            "plant": repr(self.plant),
            "pilc_version": __version__,
        }


def simulate_trials(
    plant,
    law,
    reference,
    n_trials,
    *,
    input_disturbance=None,
    output_disturbance=None,
    noise_std=None,
    seed=None,
    reset=True,
    label="",
    divergence_limit=1e6,
    engine="auto",
    on_divergence="raise",
):
    """Run ``n_trials`` trials of an ILC law on a plant.

    Parameters
    ----------
    plant : Plant, control.StateSpace or (A, B, C[, dt])
        The "true" plant; may differ from the law's design model.
    law : ILCLaw
        Any law following the step protocol.
    reference : array_like, shape (time,) or (time, m_y)
        ``r(p)``, the same on every trial.
    n_trials : int
        Number of trials, at least 1.
    input_disturbance : array_like, optional
        Added to the plant input; ``(time, m_u)`` (or ``(time,)``) repeats on
        every trial, ``(trial, time, m_u)`` gives one realisation per trial.
    output_disturbance : array_like, optional
        Added to the plant output, same shapes with ``m_y`` channels.
    noise_std : float or array_like, optional
        Standard deviation of white Gaussian measurement noise, scalar or one
        per output. New noise is drawn on every trial.
    seed : int >= 0 or numpy.random.Generator, optional
        Seed of the measurement noise (module docstring: the stream).
    reset : bool, default True
        Call ``law.reset()`` first, so that the run starts from a first trial.
    label : str
        Stored in the result.
    divergence_limit : float > 0 or None, default 1e6
        A trial stops once an output exceeds
        ``divergence_limit * max(1, max |r|)`` in magnitude: by then the loop
        is unstable and the numbers that follow would overflow. ``None``: no
        limit; a trial stops only when an output stops being finite. Either
        way a finished run whose error energy ``E`` overflows float64 counts
        as diverged.
    engine : {"auto", "compiled", "steps"}
        ``"auto"``: the compiled kernel when the law is linear along the trial
        and the plant has an engine form and numba is available, else the
        step loop; ``"compiled"``: the kernel (plain Python without numba);
        ``"steps"``: the law's step API sample by sample.
    on_divergence : {"raise", "flag"}
        ``"raise"``: :class:`~pilc.errors.DivergenceError`. ``"flag"``: return the
        result, with ``diverged`` set, the stopped trial's samples from the stop
        on and every later trial NaN.

    Returns
    -------
    TrialResult
        Arrays shaped ``(trial, time, channel)``.

    Raises
    ------
    DivergenceError
        With ``on_divergence="raise"``, if an output leaves the divergence
        limit or stops being finite, the law returns a non-finite input, or
        ``E`` overflows; the same class on every engine.
    PilcValueError, PilcTypeError
        For bad arguments, before any trial runs (a reference so large that
        its squared error sum overflows float64 included).
    """
    run = _Run(plant, law, reference, n_trials, input_disturbance, output_disturbance, noise_std,
               divergence_limit, engine, on_divergence, label, reset)
    seed = seed_value(seed)
    signals = run.signals(seed)
    noise = signals.noise(run.n_trials)
    if reset:
        law.reset()
    if run.form is not None:
        inputs, true_outputs, measured, stops = _run_compiled(run, law, noise[:, None])
        inputs, true_outputs, measured, stop = inputs[0], true_outputs[0], measured[0], stops[0]
    else:
        recorder = run_steps(law, run.plant, run.reference, run.n_trials, signals, run.limit)
        inputs, true_outputs, measured, stop = recorder.inputs, recorder.true_outputs, recorder.outputs, recorder.stop
    diverged = None
    noise_peak = max(float(noise.max(initial=0.0)), -float(noise.min(initial=0.0)))
    if stop is None and run.limit + run.peak + noise_peak > _safe_peak(run.reference.size):
        stop = _energy_overflow(run.reference, measured, true_outputs)
    if stop is not None:
        diverged = _divergence_message(stop, run.limit)
        if run.on_divergence == "raise":
            raise DivergenceError(diverged)
    return TrialResult(run.reference, measured, true_outputs, inputs, dt=run.dt(), label=label, diverged=diverged,
                       metadata=run.metadata(seed))


STOP_ENERGY = -1
"""Stop reason of a finished run whose error energy ``E`` overflowed (every sample finite)."""


def _energy_overflow(reference, measured, true_outputs):
    """``(trial, 0, STOP_ENERGY)`` of the first trial whose ``E`` or ``E_true`` is not a finite number."""
    for outputs in (measured, true_outputs):
        with np.errstate(over="ignore", invalid="ignore"):
            energy = np.sum((reference[None] - outputs) ** 2, axis=(1, 2))
        bad = np.flatnonzero(~(energy < _LARGEST_ENERGY))
        if bad.size:
            return int(bad[0]), 0, STOP_ENERGY
    return None


def _divergence_message(stop, limit):
    trial, sample, reason = stop
    if reason == STOP_ENERGY:
        return (f"the error energy E of trial {trial + 1} overflowed float64 although every sample is finite: "
                "the loop is unstable or the signals need rescaling")
    if reason == kernels.STOP_INPUT:
        return f"the law returned a non-finite input at trial {trial + 1}, sample {sample}"
    if limit >= np.finfo(float).max:
        return f"the plant output stopped being finite at trial {trial + 1}, sample {sample}: the closed loop is unstable"
    return (
        f"the plant output left the divergence limit {limit:.3g} (or stopped being finite) at trial "
        f"{trial + 1}, sample {sample}: the closed loop is unstable"
    )


class _PlantStructure:
    """A plant's matrices stored for the kernel (modal when safe), prepared from ``(A, B, C)`` alone."""

    def __init__(self, model):
        modal = modal_form(model.A)
        if modal is None:
            A, B, C = model.A, model.B, model.C
        else:
            T, A = modal
            B, C = np.linalg.solve(T, model.B), model.C @ T
        self.modal = modal is not None
        self.matrices = (structure(C), structure(np.hstack([A, B])))


def _form_structure(form):
    """``(key, structure)`` of a :class:`~pilc.lti.plants.PlantForm`, from the engine's content-keyed cache."""
    key = form.structure_key
    return key, COMPILED.get(key, lambda: _PlantStructure(form.model))


def _plant_structure(plant):
    """The prepared structure of ``plant``'s engine form (which it must have)."""
    return _form_structure(plant.engine_form())[1]


def _controller_structure(controller):
    def prepare():
        outputs = np.block([[controller.C_s, controller.D_s], [controller.C, controller.D]])
        state = np.hstack([controller.A, controller.B, controller.B_u])
        return structure(outputs), structure(state)

    return COMPILED.get(controller.content_key, prepare)


def _packed(controller, plant_key, plant_structure):
    """``(ints, floats)`` of plant and controller for :func:`pilc.engine.kernels.closed_loop_trial`, cached."""
    key = content_key("packed", plant_key, controller.content_key)
    return COMPILED.get(key, lambda: pack(plant_structure.matrices + _controller_structure(controller)))


def engine_flops(plant, controller):
    """Floating-point operations per sample and seed of the compiled kernel for this plant and controller.

    Two per stored matrix entry (a multiply and an add), i.e. the cost of the
    realisation the kernel actually runs (modal plant, sparse controller).

    Parameters
    ----------
    plant : Plant
        A plant with an engine form.
    controller : LTIController

    Returns
    -------
    int
    """
    matrices = _plant_structure(as_plant(plant)).matrices + _controller_structure(controller)
    return 2 * sum(m.stored for m in matrices)


def _batched(array, n_samples, n_channels):
    """``array`` as a C-contiguous ``(seed or 1, time, channel)`` array."""
    array = np.asarray(array, dtype=float)
    return np.ascontiguousarray(array.reshape(-1, n_samples, n_channels))


def _watchdog_arrays(run, watchdog, T, m_u):
    """``(error_limit, fallback)`` of a plan's watchdog as the kernel takes them."""
    if watchdog is None:
        return np.inf, np.zeros((1, T, m_u))
    if isinstance(watchdog.fallback, str):
        return float(watchdog.error_limit), run.reference[None]
    if watchdog.fallback is not None:
        return float(watchdog.error_limit), _batched(watchdog.fallback, T, m_u)
    return float(watchdog.error_limit), np.zeros((1, T, m_u))


def _run_compiled(run, law, noise):
    """All trials in the compiled kernel for ``S`` seeds: ``noise`` is ``(trial, seed, time, m_y)``.

    While the law describes its update (:meth:`~pilc.laws.base.LinearILCLaw.learning_update`)
    the remaining trials and their learning run in one compiled call
    (:func:`pilc.engine.kernels.campaign`); otherwise one trial runs and the
    law learns in Python, and the law is asked again before the next.

    Returns ``(inputs, true_outputs, measured, stops)`` with arrays
    ``(seed, trial, time, channel)`` and per seed ``(trial, sample, reason)`` or ``None``.
    """
    K, S, T, m_y = noise.shape
    m_u = run.plant.n_inputs
    inputs = np.empty((S, K, T, m_u))
    true_outputs = np.empty((S, K, T, m_y))
    measured = np.empty((S, K, T, m_y))
    stops = [None] * S
    dead = np.zeros(S, dtype=bool)
    k = 0
    while k < K and not dead.all():
        update = law.learning_update(T)
        if update is not None:
            _campaign(run, law, update, noise, k, inputs, true_outputs, measured, stops, dead)
            break
        _one_trial(run, law, noise, k, inputs, true_outputs, measured, stops, dead)
        k += 1
    for s, stop in enumerate(stops):
        if stop is not None:
            trial, sample, _ = stop
            for array in (inputs, true_outputs, measured):
                array[s, trial, sample:] = np.nan
                array[s, trial + 1 :] = np.nan
    return inputs, true_outputs, measured, stops


def _record_stops(status, k, stops, dead):
    """Note the seeds that stopped on trial ``k`` (``status`` ``(S, 3)``); whether every seed has stopped."""
    stopped = status[:, 0] >= 0
    for s in np.flatnonzero(stopped & ~dead):
        stops[s] = (k, int(status[s, 0]), int(status[s, 1]))
    dead |= stopped
    return dead.all()


def _one_trial(run, law, noise, k, inputs, true_outputs, measured, stops, dead):
    """Trial ``k`` of ``law``'s plan in the kernel, then ``law.complete_trial`` in Python."""
    K, S, T, m_y = noise.shape
    m_u = run.plant.n_inputs
    form = run.form
    plant_key, plant_structure = _form_structure(form)
    plan = law.trial_plan(T)
    controller = plan.controller
    ints, floats = _packed(controller, plant_key, plant_structure)
    m_f = controller.n_feedforward
    feedforward = np.zeros((1, T, m_f)) if plan.feedforward is None else _batched(plan.feedforward, T, m_f)
    error_limit, fallback = _watchdog_arrays(run, plan.watchdog, T, m_u)
    signals = np.empty((S, T, controller.n_signals))
    status = np.empty((S, 3), dtype=np.int64)
    kernels.closed_loop_trial(
        ints, floats, form.delay, form.lower, form.upper, form.quantum, run.limit, run.reference,
        feedforward, run.d_in[k % run.d_in.shape[0]][None], run.d_out[k % run.d_out.shape[0]][None],
        noise[k], error_limit, fallback, k, inputs, true_outputs, measured, signals, status,
    )
    if _record_stops(status, k, stops, dead):
        return
    if S == 1:
        record = TrialRecord.trusted(measured[0, k], run.reference, inputs[0, k], signals[0], int(status[0, 2]))
    else:
        outputs_k, inputs_k = measured[:, k], inputs[:, k]
        if dead.any():  # a diverged seed learns from zeros so that the batch stays finite
            outputs_k, inputs_k = outputs_k.copy(), inputs_k.copy()
            outputs_k[dead], inputs_k[dead], signals[dead] = 0.0, 0.0, 0.0
        record = TrialRecord.trusted(outputs_k, run.reference, inputs_k, signals, status[:, 2].copy())
    law.complete_trial(record)


def _campaign(run, law, update, noise, first, inputs, true_outputs, measured, stops, dead):
    """Trials ``first ..`` with their learning in one :func:`pilc.engine.kernels.campaign` call."""
    K, S, T, m_y = noise.shape
    m_u = run.plant.n_inputs
    form = run.form
    plant_key, plant_structure = _form_structure(form)
    controller = update.controller
    ints, floats = _packed(controller, plant_key, plant_structure)
    program, program_floats, store, columns, layout = pack_update(update, S, run.reference, m_u,
                                                                   controller.n_signals)
    error_limit, fallback = _watchdog_arrays(run, update.watchdog, T, m_u)
    status = np.empty((K, S, 3), dtype=np.int64)
    updates = np.zeros(1, dtype=np.int64)
    kernels.campaign(
        ints, floats, form.delay, form.lower, form.upper, form.quantum, run.limit, run.reference,
        np.ascontiguousarray(run.d_in), np.ascontiguousarray(run.d_out), noise, error_limit, fallback, first, inputs, true_outputs, measured, status, program,
        program_floats, store, columns, dead, updates,
    )
    # The kernel marked the dead seeds itself; record each seed's first stop from the trial statuses.
    for k in range(first, K):
        for s in range(S):
            if stops[s] is None and status[k, s, 0] >= 0:
                stops[s] = (k, int(status[k, s, 0]), int(status[k, s, 1]))
    n_updates = int(updates[0])
    failed = n_updates < 0
    if failed:
        n_updates = -n_updates - first
    learned = {}
    for name, channels, _ in update.state:
        column = layout[name][0]
        # Views: the store was made for this call alone, and copying a batch's state costs more
        # (about 8 ms for the robot's 256 seeds) than the rest of the call's Python.
        value = store[:, :, column : column + channels]
        learned[name] = value[0] if S == 1 else value
    if failed:
        raise PilcValueError("the learning update produced a non-finite input")
    law.finish_campaign(learned, n_updates, T)


_PENDING_JOBS = []


def _simulate_seed(job):
    plant, make_law, reference, n_trials, seed, options = job
    return simulate_trials(plant, make_law(seed), reference, n_trials, seed=seed, **options)


def _simulate_pending(index):
    return _PENDING_JOBS[index]()


def _seed_batch(plant, law, reference, n_trials, seeds, options):
    """One batched compiled run of ``law`` (a copy) over ``seeds``; a list of TrialResult."""
    label = options.pop("label", "")
    on_divergence = options.pop("on_divergence", "flag")
    run = _Run(plant, law, reference, n_trials, options.pop("input_disturbance", None),
               options.pop("output_disturbance", None), options.pop("noise_std", None),
               options.pop("divergence_limit", 1e6), "compiled", on_divergence)
    if options:
        raise PilcTypeError(f"simulate_seeds got unexpected options: {sorted(options)}")
    batch_law = copy.deepcopy(law)
    batch_law.reset()
    noise = np.stack([run.signals(seed).noise(run.n_trials) for seed in seeds], axis=1)
    inputs, true_outputs, measured, stops = _run_compiled(run, batch_law, noise)
    # As in simulate_trials: a finished run's E can overflow only if the outputs may come near the limit.
    may_overflow = run.limit + run.peak + float(np.max(np.abs(noise), initial=0.0)) > _safe_peak(run.reference.size)
    results = []
    for s, stop in enumerate(stops):
        if stop is None and may_overflow:
            stop = _energy_overflow(run.reference, measured[s], true_outputs[s])
        diverged = None if stop is None else _divergence_message(stop, run.limit)
        if diverged is not None and on_divergence == "raise":
            raise DivergenceError(f"seed {seeds[s]}: {diverged}")
        results.append(TrialResult(run.reference, measured[s], true_outputs[s], inputs[s], dt=run.dt(),
                                   label=label, diverged=diverged, metadata=run.metadata(seeds[s])))
    return results


def simulate_seeds(plant, law, reference, n_trials, seeds, processes=None, **options):
    """Monte-Carlo runs of :func:`simulate_trials`, one per noise seed.

    When ``law`` is one law linear along the trial (a
    :class:`~pilc.laws.base.LinearILCLaw` with ``batchable``) and the plant
    has an engine form, every seed runs in the same compiled kernel call
    (the products of all seeds as matrix-matrix products), split over
    ``processes`` worker processes; each seed's result equals
    ``simulate_trials(plant, law, reference, n_trials, seed=seed, ...)`` to
    rounding. Otherwise (a factory ``seed -> law``, a law of the step
    protocol only) the seeds run one by one, on ``processes`` processes.

    Parameters
    ----------
    plant : Plant or LTI model
        The plant, shared by every run (each run resets it).
    law : ILCLaw or callable
        The law (copied for the runs; the object itself is not changed), or
        ``seed -> ILCLaw`` for a fresh law per run. Where processes are forked
        (Linux) a factory may be any callable, a lambda included; elsewhere
        it must be picklable.
    reference : array_like
        As in :func:`simulate_trials`.
    n_trials : int
        Trials per run.
    seeds : sequence of int
        One run per seed (the measurement-noise seed).
    processes : int, optional
        Worker processes (default: all cores); 1 runs in this process.
    **options
        Passed to :func:`simulate_trials` (``noise_std``, disturbances,
        ``divergence_limit``, ``on_divergence``, ``label``). A diverged seed
        is flagged in its result by default (``on_divergence="flag"``).

    Returns
    -------
    list of TrialResult
        In the order of ``seeds``.
    """
    import multiprocessing  # with the pool below: loaded only by a call that may need processes
    from concurrent.futures import ProcessPoolExecutor

    if "seed" in options:
        raise PilcValueError("give the seeds in seeds=, not seed= in the options")
    if np.ndim(seeds) != 1:
        raise PilcTypeError(f"seeds must be a sequence of integers, got {seeds!r}")
    seeds = [as_int(seed, "seeds entry", 0) for seed in seeds]
    if not seeds:
        raise PilcValueError("seeds must hold at least one seed, got an empty sequence")
    processes = (os.cpu_count() or 1) if processes is None else as_int(processes, "processes", 1)
    options.setdefault("on_divergence", "flag")
    batched = (
        isinstance(law, LinearILCLaw) and law.batchable and kernels.FAST
        and as_plant(plant).engine_form() is not None and options.get("engine", "auto") != "steps"
    )
    options.pop("engine", None) if batched else None
    if isinstance(law, ILCLaw) and not batched:
        template = law
        law = lambda seed: copy.deepcopy(template)  # noqa: E731
    elif not isinstance(law, ILCLaw) and not callable(law):
        raise PilcTypeError(f"law must be an ILCLaw or a callable seed -> ILCLaw, got {type(law).__name__}")
    if batched:
        chunks = [list(chunk) for chunk in np.array_split(seeds, min(processes, len(seeds))) if len(chunk)]
        jobs = [lambda chunk=chunk: _seed_batch(plant, law, reference, n_trials, chunk, dict(options))
                for chunk in chunks]
    else:
        jobs = [lambda seed=seed: _simulate_seed((plant, law, reference, n_trials, seed, options)) for seed in seeds]
    # Jobs are closures: they cross to forked workers by inheritance; without fork they run here.
    if processes == 1 or len(jobs) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        outputs = [job() for job in jobs]
    else:
        _PENDING_JOBS[:] = jobs
        try:
            with ProcessPoolExecutor(max_workers=processes, mp_context=multiprocessing.get_context("fork")) as pool:
                outputs = list(pool.map(_simulate_pending, range(len(jobs)), chunksize=max(1, len(jobs) // (4 * processes))))
        finally:
            _PENDING_JOBS.clear()
    if batched:
        return [result for chunk in outputs for result in chunk]
    return outputs
