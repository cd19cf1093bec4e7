"""The one run function for laws x seeds x trials: :func:`~pilc.engine.runs.run_laws`.

Every comparison of laws runs through it: :func:`pilc.run_experiment`, the
sweep workers (:mod:`pilc.sweeps.worker`), the constrained studies
(:mod:`pilc.studies.constrained`) and the robustness report
(:mod:`pilc.studies.robustness_report`). For each law it runs every seed on
equal terms (the same plant, reference, disturbances and noise stream per
seed) and returns one :class:`~pilc.TrialResult` per seed:

* a law given as one :class:`~pilc.laws.ILCLaw`, with several seeds and
  disturbances that do not depend on the seed, runs through
  :func:`pilc.simulate_seeds` (in this process), which batches the seeds in
  one compiled kernel call when the law and the plant allow it (equal to the
  per-seed runs to rounding, ``tests/test_engine.py``) and otherwise runs
  them one by one on copies of the law;
* otherwise (one seed, a factory ``seed -> law``, or a disturbance drawn per
  seed) each seed is one :func:`pilc.simulate_trials` call, the given law
  itself reset before each.
"""

import time

from pilc._validation import as_int
from pilc.engine.simulate import ON_DIVERGENCE, simulate_seeds, simulate_trials
from pilc.errors import DivergenceError, PilcTypeError, PilcValueError
from pilc.laws.base import ILCLaw

__all__ = ["run_laws"]


def _seeds(seeds):
    try:
        seeds = list(seeds)
    except TypeError:
        raise PilcTypeError(f"seeds must be a sequence of integers >= 0, got {seeds!r}") from None
    seeds = [as_int(seed, "seeds entry", 0) for seed in seeds]
    if not seeds:
        raise PilcValueError("seeds must hold at least one seed, got an empty sequence")
    return seeds


def run_laws(plant, laws, reference, n_trials, seeds=(0,), *, input_disturbance=None, output_disturbance=None,
             noise_std=None, divergence_limit=1e6, on_divergence="flag"):
    """Run every law on every seed, ``n_trials`` trials each (module docstring).

    Parameters
    ----------
    plant : Plant or LTI model
        The plant every run uses (each run resets it).
    laws : dict
        ``label -> ILCLaw`` (the same law for every seed) or
        ``label -> callable seed -> ILCLaw`` (a law built for each seed), in
        the order they run.
    reference : array_like
        As in :func:`pilc.simulate_trials`.
    n_trials : int
        Trials per run.
    seeds : sequence of int
        Measurement-noise seeds; one run per law and seed.
    input_disturbance, output_disturbance : array_like, callable or None
        As in :func:`pilc.simulate_trials`, or ``seed -> array`` for a
        disturbance drawn for each seed (called once per seed, in the order
        of ``seeds``, before any run).
    noise_std : float or array_like, optional
    divergence_limit : float or None
    on_divergence : {"flag", "raise"}
        ``"flag"``: a diverged run is flagged in its result. ``"raise"``:
        :class:`~pilc.errors.DivergenceError` naming the label and seed of the first
        diverged run in seed-major order (every seed's laws before the next
        seed's).

    Returns
    -------
    runs : dict
        ``label -> [TrialResult, ...]``, one per seed in the order of ``seeds``.
    seconds : dict
        ``label -> wall-clock seconds`` of its runs (building the laws of a
        factory included).
    """
    if not isinstance(laws, dict) or not laws:
        raise PilcTypeError("laws must be a non-empty dict label -> ILCLaw or callable seed -> ILCLaw")
    for label, law in laws.items():
        if not (isinstance(law, ILCLaw) or callable(law)):
            raise PilcTypeError(f"law {label!r} must be an ILCLaw or a callable seed -> ILCLaw, "
                                f"got {type(law).__name__}")
    if on_divergence not in ON_DIVERGENCE:
        raise PilcValueError(f"on_divergence must be one of {ON_DIVERGENCE}, got {on_divergence!r}")
    seeds = _seeds(seeds)
    seeded = callable(input_disturbance) or callable(output_disturbance)
    disturbances = {}
    for seed in seeds:
        if seed not in disturbances:
            disturbances[seed] = tuple(value(seed) if callable(value) else value
                                       for value in (input_disturbance, output_disturbance))
    common = dict(noise_std=noise_std, divergence_limit=divergence_limit, on_divergence="flag")
    runs, seconds = {}, {}
    for label, law in laws.items():
        start = time.perf_counter()
        if isinstance(law, ILCLaw) and len(seeds) > 1 and not seeded:
            results = simulate_seeds(plant, law, reference, n_trials, seeds, processes=1, label=label,
                                     input_disturbance=input_disturbance, output_disturbance=output_disturbance,
                                     **common)
            for result in results:
                # the batched path stores numpy integers from its seed split; JSON (save) needs int
                if result.metadata.get("seed") is not None:
                    result.metadata["seed"] = int(result.metadata["seed"])
        else:
            results = []
            for seed in seeds:
                d_in, d_out = disturbances[seed]
                results.append(simulate_trials(plant, law if isinstance(law, ILCLaw) else law(seed), reference,
                                               n_trials, input_disturbance=d_in, output_disturbance=d_out,
                                               seed=seed, label=label, **common))
        seconds[label] = time.perf_counter() - start
        runs[label] = results
    if on_divergence == "raise":
        for s, seed in enumerate(seeds):
            for label in laws:
                message = runs[label][s].diverged
                if message is not None:
                    raise DivergenceError(f"{label}, seed {seed}: {message}")
    return runs, seconds
