"""How well each reading of Figure 1 reproduces the paper's Sec. 5 numbers, and why.

The paper publishes seven numbers for Sec. 5 (seed 0: E_1, E_2, E_k for
k >= 3 with ``D = (1 - z^-1)^2`` and with ``D = 1 - z^-1``; seed 6: the same
for ``D = (1 - z^-1)^2``) and the ratio 7.5 of the settled single- to
double-integrator E. This module measures every reading of
:mod:`pilc.studies.chemical.figure1` against them (:func:`reading_numbers`,
:func:`readings_table`), fits a reading's unstated numbers to them
(:func:`fit_reading`), and looks for what makes E_2 / E_1 = 0.78
(:func:`e2_over_e1_investigation`).

``python -m pilc.studies.chemical.reconstruction [--fit] [--investigate]``
prints the tables of ``docs/reproduction.md``.
"""

import argparse
from dataclasses import dataclass

import numpy as np

from pilc.design.observer import KalmanObserver, PoleRadiusObserver
from pilc.engine.simulate import simulate_trials
from pilc.studies.chemical import build, design
from pilc.studies.chemical.figure1 import READINGS, DisturbanceReading, as_reading

__all__ = [
    "PAPER_E",
    "PAPER_RATIO",
    "VARIANTS",
    "ReadingNumbers",
    "reading_numbers",
    "readings_table",
    "fit_reading",
    "e2_over_e1_investigation",
    "main",
]

PAPER_E = {
    "double_integrator": (0.1526, 0.1186, 0.1191),
    "double_integrator_seed6": (0.147, 0.1155, 0.1159),
    "single_integrator": (0.953, 0.8965, 0.8967),
}
"""E_1, E_2 and the settled E_k (k >= 3) published in Sec. 5 (seed 0 unless named)."""

PAPER_RATIO = 7.5
"""Settled single-integrator E over double-integrator E (Sec. 5)."""

VARIANTS = {
    "input, noise through the filter": DisturbanceReading("input-filtered", side="input", filter_start="zero",
                                                          between_trials="reset"),
    "output, noise after the filter": DisturbanceReading("output-after", noise="after", filter_start="zero",
                                                         between_trials="reset"),
    "output, noise through the filter, reset": DisturbanceReading("output-reset", filter_start="zero",
                                                                  between_trials="reset"),
    "input, acting before and between trials": DisturbanceReading("input-rest", side="input", noise="after"),
    "input, new noise every trial": READINGS["input"].with_changes(name="input-new-noise",
                                                                   new_noise_each_trial=True),
    "output, reset, new noise every trial": DisturbanceReading("output-reset-new-noise", filter_start="zero",
                                                               between_trials="reset", new_noise_each_trial=True),
}
"""Readings beside the named ones that the paper's text also allows (none fitted)."""


@dataclass(frozen=True)
class ReadingNumbers:
    """The paper's numbers as one reading reproduces them.

    Attributes
    ----------
    reading : DisturbanceReading
    double, double_seed6, single : ndarray
        E_k per trial: ``D = (1 - z^-1)^2`` with seeds 0 and 6, ``D = 1 - z^-1`` with seed 0.
    """

    reading: DisturbanceReading
    double: np.ndarray
    double_seed6: np.ndarray
    single: np.ndarray

    @property
    def six(self):
        """E_1, E_2, E_3 of the double- then of the single-integrator design (seed 0)."""
        return np.concatenate([self.double[:3], self.single[:3]])

    @property
    def ratio(self):
        """Last-trial single-integrator E over double-integrator E (seed 0)."""
        return float(self.single[-1] / self.double[-1])

    @property
    def drops(self):
        """E_2 / E_1 for the double integrator (seeds 0 and 6) and the single integrator."""
        return tuple(float(E[1] / E[0]) for E in (self.double, self.double_seed6, self.single))

    def worst_relative_error(self):
        """Largest ``|E / E_paper - 1|`` over the six seed-0 numbers."""
        paper = np.concatenate([PAPER_E["double_integrator"], PAPER_E["single_integrator"]])
        return float(np.max(np.abs(self.six / paper - 1.0)))


_LAWS = {}


def _law(integrators):
    # Every reading uses the same two designs; building them once saves most of the time.
    if integrators not in _LAWS:
        _LAWS[integrators] = design(build(0, "input"), integrators)
    return _LAWS[integrators]


def _E(reading, integrators, seed, n_trials):
    study = build(seed, reading)
    return simulate_trials(study.plant, _law(integrators), study.reference, n_trials,
                           **study.simulation_inputs(n_trials)).E


def reading_numbers(reading, n_trials=6):
    """Run both designs of Sec. 5 under ``reading`` with seeds 0 and 6.

    Parameters
    ----------
    reading : str or DisturbanceReading
    n_trials : int
        At least 3.

    Returns
    -------
    ReadingNumbers
    """
    reading = as_reading(reading)
    return ReadingNumbers(reading, _E(reading, 2, 0, n_trials), _E(reading, 2, 6, n_trials),
                          _E(reading, 1, 0, n_trials))


def _row(name, six, seed6, ratio, drops):
    numbers = " | ".join(f"{value:.4g}" for value in six)
    return (f"| {name} | {numbers} | {' | '.join(f'{v:.4g}' for v in seed6)} | {ratio:.3g} | "
            f"{drops[0]:.3f} / {drops[1]:.3f} / {drops[2]:.3f} |")


def readings_table(readings=None, n_trials=6):
    """A Markdown table: the paper's numbers, then each reading's.

    Parameters
    ----------
    readings : dict, optional
        ``label -> reading`` (default: :data:`READINGS` then :data:`VARIANTS`).
    n_trials : int

    Returns
    -------
    str
    """
    readings = {**{name: name for name in READINGS}, **VARIANTS} if readings is None else readings
    header = ("| reading | D2 E_1 | D2 E_2 | D2 E_3 | D1 E_1 | D1 E_2 | D1 E_3 | D2 seed 6: E_1 | E_2 | E_3 "
              "| ratio D1/D2 | E_2/E_1: D2 / D2 seed 6 / D1 |")
    lines = [header, "|" + "---|" * 13]
    paper_drops = tuple(E[1] / E[0] for E in (PAPER_E["double_integrator"], PAPER_E["double_integrator_seed6"],
                                              PAPER_E["single_integrator"]))
    lines.append(_row("paper", PAPER_E["double_integrator"] + PAPER_E["single_integrator"],
                      PAPER_E["double_integrator_seed6"], PAPER_RATIO, paper_drops))
    for label, reading in readings.items():
        numbers = reading_numbers(reading, n_trials)
        lines.append(_row(label, numbers.six, numbers.double_seed6[:3], numbers.ratio, numbers.drops))
    return "\n".join(lines)


def fit_reading(reading="output", parameters=("amplitude", "time_constant", "reference_scale"), n_trials=3):
    """Fit some numbers of a reading to the paper's six seed-0 E values (least squares on log E).

    This is a reconstruction: the result matches the paper by construction
    and says only that the reading's structure can; it is not a prediction.

    Parameters
    ----------
    reading : str or DisturbanceReading
        The start point and the structure kept.
    parameters : sequence of str
        Attributes to fit (positive numbers).
    n_trials : int
        Trials simulated per evaluation (3 covers E_1, E_2 and the settled E).

    Returns
    -------
    DisturbanceReading
        With the fitted values (rounded to 4 significant digits) and ``fitted``.
    """
    import scipy.optimize

    base = as_reading(reading)
    parameters = tuple(parameters)
    paper = np.log(np.concatenate([PAPER_E["double_integrator"], PAPER_E["single_integrator"]]))

    def candidate(theta):
        values = dict(zip(parameters, np.exp(theta)))
        return base.with_changes(name=f"{base.name}-fit", fitted=parameters, **values)

    def residual(theta):
        numbers = candidate(theta)
        six = np.concatenate([_E(numbers, 2, 0, n_trials)[:3], _E(numbers, 1, 0, n_trials)[:3]])
        return np.log(six) - paper

    start = np.log([getattr(base, name) for name in parameters])
    solution = scipy.optimize.least_squares(residual, start, x_scale=1.0)
    rounded = {name: float(f"{value:.4g}") for name, value in zip(parameters, np.exp(solution.x))}
    return base.with_changes(name=f"{base.name}-fit", fitted=parameters, **rounded)


def _without_learning(reading, integrators, seed=0):
    """E of a fresh first trial that meets trial 2's disturbance: what trial 2 would be with no learning."""
    study = build(seed, reading)
    later = reading.disturbance(seed, 2)
    second = later[1] if later.ndim == 3 else later
    return simulate_trials(study.plant, _law(integrators), study.reference, 1,
                           **{f"{reading.side}_disturbance": second}).E[0]


def e2_over_e1_investigation(reading="output-fitted", n_trials=4):
    """What in the law, the observer or the disturbance moves E_2 / E_1 (the paper: 0.777 and 0.941).

    Returns
    -------
    list of (str, float, float)
        ``(what was changed, E_2 / E_1 with D = (1 - z^-1)^2, with D = 1 - z^-1)``.
    """
    reading = as_reading(reading)
    rows = []

    def ratio_of(make, current=reading):
        study = build(0, current)
        values = []
        for integrators in (2, 1):
            E = simulate_trials(study.plant, make(integrators), study.reference, n_trials,
                                **study.simulation_inputs(n_trials)).E
            values.append(float(E[1] / E[0]))
        return tuple(values)

    for previous_trial in ("stored", "projected"):
        rows.append((f"law: previous_trial = {previous_trial!r}",
                     *ratio_of(lambda i, p=previous_trial: design(build(0), i, previous_trial=p))))
    for R in (0.01, 100.0):
        rows.append((f"law: R = {R:g} (R_L and the learning contraction change with it)",
                     *ratio_of(lambda i, R=R: design(build(0), i, R=R))))
    observers = (("Kalman W/V = 1e-4", KalmanObserver(1e-4, 1.0)), ("Kalman W/V = 1e4", KalmanObserver(1e4, 1.0)),
                 ("pole radius 0.2", PoleRadiusObserver(0.2)), ("pole radius 0.9", PoleRadiusObserver(0.9)))
    for name, observer in observers:
        rows.append((f"observer: {name}", *ratio_of(lambda i, o=observer: design(build(0), i, observer=o))))
    same = reading.with_changes(name="reset", filter_start="zero", between_trials="reset")
    rows.append(("disturbance: the same on every trial from the zero state",
                 *ratio_of(lambda i: design(build(0), i), same)))
    fresh = reading.with_changes(name="new noise", new_noise_each_trial=True)
    rows.append(("disturbance: new noise every trial", *ratio_of(lambda i: design(build(0), i), fresh)))
    rows.append(("the reading as it is", *ratio_of(lambda i: design(build(0), i))))
    numbers = reading_numbers(reading, 2)
    first = [float(numbers.double[0]), float(numbers.single[0])]
    no_learning = [_without_learning(reading, i) / first[index] for index, i in enumerate((2, 1))]
    rows.append(("no learning: trial 1 law on trial 2's disturbance, over E_1", *no_learning))
    return rows


def main(argv=None):
    """Print the readings table (and with ``--fit`` a fit, with ``--investigate`` the E_2/E_1 rows).

    Parameters
    ----------
    argv : list of str, optional
    """
    parser = argparse.ArgumentParser(prog="python -m pilc.studies.chemical.reconstruction",
                                     description="the chemical readings against the paper's numbers")
    parser.add_argument("--fit", action="store_true", help="fit amplitude, tau and reference scale of 'output'")
    parser.add_argument("--investigate", action="store_true", help="E_2 / E_1 under law, observer, disturbance")
    args = parser.parse_args(argv)
    print(readings_table())
    for name, reading in READINGS.items():
        print(f"\n{name}: {reading.summary()}")
    if args.fit:
        fitted = fit_reading("output")
        numbers = reading_numbers(fitted)
        print(f"\nfit from 'output': {fitted.summary()}; worst error {numbers.worst_relative_error():.2%}")
    if args.investigate:
        print("\n| changed | E_2/E_1 D2 | E_2/E_1 D1 |\n|---|---|---|")
        for what, double, single in e2_over_e1_investigation():
            print(f"| {what} | {double:.3f} | {single:.3f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
