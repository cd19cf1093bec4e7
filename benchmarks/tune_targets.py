"""Issue 21's target table for pilc.tune: each row measured, beside its target, met or not.

Usage::

    python benchmarks/tune_targets.py [siso] [dc_motor] [mimo] [robot] [chemical] [grid] [held_back] [--json]

(no case: all). Noise off, the file's or study's disturbance kept; the tuned
law is what ``pilc.tune`` returns for the set named in each row:

* ``siso`` - ``zoh(1/(s+1)^2, 0.05)``, ``sin(2 pi t / 5) + 0.1 t`` over 201
  samples, the plant with +10% gain, 20 trials; default set.
* ``dc_motor``, ``mimo`` - ``examples/dc_motor.toml`` and
  ``examples/mimo_2x2.toml``: their model, reference and mismatched plant;
  default set.
* ``robot`` - the study's model and set (``pilc.studies.robot.robust``),
  the issue's four plants beyond the set: +50% gain both joints and 2
  samples delay; +30% and 3 samples; 4 samples; an unmodelled resonance
  (1.5 rad/sample, damping 0.05, unit DC gain) on each input. 20 trials.
* ``chemical`` - the study's model, set and disturbance; the plant with
  -30% gain, and with +30% gain and one sample delay; tuned E_10 beside
  norm-optimal ILC (Q = 1, R = 0.01) on the same plant.
* ``grid`` - the robot mismatch grid (``pilc reproduce robot --mismatch-grid``'s
  cells: gains (+g, -g) for g = 0, 0.05, 0.3, delays 0-2, noise off and the
  study's 1e-3) with the law tuned once on the study's model, set and noise;
  10 trials, seed 0.
* ``held_back`` - a flexible-load servo and a process plant used nowhere in
  pilc's design work, their models wrong in the dynamics
  (:func:`held_back`), beside a Q-filter ILC designed from the same model.

Tune times are ``time.process_time()`` inside :func:`pilc.tune` with
single-threaded BLAS (one core).
"""

import _single_thread_blas  # noqa: F401  (before numpy)

import argparse
import json
import warnings
from pathlib import Path

import control
import numpy as np

import pilc
from pilc.errors import PilcWarning
from pilc.lti.models import as_discrete_model
from pilc.robust.tune import tune

ROOT = Path(__file__).resolve().parents[1]
ROWS = []


def row(case, measured, target, met):
    ROWS.append({"case": case, "measured": measured, "target": target, "met": bool(met)})
    print(f"[{'met ' if met else 'MISS'}] {case}: {measured}  (target {target})", flush=True)


def tuned(model, reference, uncertainty=None, label=""):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PilcWarning)
        law, record = tune(model, reference, uncertainty)
    seconds = record.log["cpu_seconds"]
    print(f"  tune {label}: {seconds:.1f} s CPU, margins met: {record.met} {record.missed or ''}", flush=True)
    for warning in caught:
        print(f"  warning: {warning.message}", flush=True)
    return law, seconds


def _learns(case, plant, law, reference, n_trials=20, **kwargs):
    result = pilc.simulate_trials(plant, law, reference, n_trials, on_divergence="flag", **kwargs)
    E = result.E
    row(case, f"E_1 {E[0]:.3g}, E_10 {E[9]:.3g}, E_10/E_1 {E[9] / E[0]:.3g}, diverged {result.diverged}",
        "E_10 <= 0.05 E_1, no divergence", E[9] <= 0.05 * E[0] and result.diverged is None)
    return result


def siso():
    model = pilc.zoh(control.tf([1.0], [1.0, 2.0, 1.0]), 0.05)
    t = np.arange(201) * 0.05
    reference = (np.sin(2 * np.pi * t / 5.0) + 0.1 * t)[:, None]
    law, seconds = tuned(model, reference, label="SISO order 2, default set")
    row("tune time, SISO order 2 (default set)", f"{seconds:.1f} s CPU", "<= 10 s", seconds <= 10)
    _learns("1/(s+1)^2 +10% gain, sine + ramp", pilc.PerturbedPlant(model, gain_error=0.1), law, reference)


def example(name, label):
    experiment = pilc.load_experiment(ROOT / "examples" / name)
    law, seconds = tuned(experiment.model, experiment.reference, label=f"{label}, default set")
    if experiment.model.n_inputs == 1 and experiment.model.n_states <= 6:
        row(f"tune time, {label} (order {experiment.model.n_states})", f"{seconds:.1f} s CPU", "<= 10 s",
            seconds <= 10)
    else:
        print(f"  tune time {label}: {seconds:.1f} s CPU (order {experiment.model.n_states})")
    _learns(label, experiment.plant, law, experiment.reference, input_disturbance=experiment.input_disturbance,
            output_disturbance=experiment.output_disturbance)


def _with_resonance(model, omega=1.5, damping=0.05):
    """``model`` after a unit-DC-gain resonance at ``omega`` rad/sample on each input."""
    radius = np.exp(-damping * omega)
    den = [1.0, -2.0 * radius * np.cos(omega), radius**2]
    resonance = control.tf([sum(den)], den, model.dt)
    inputs = control.append(*[control.ss(resonance)] * model.n_inputs)
    system = control.series(inputs, control.ss(model.A, model.B, model.C, np.zeros((model.n_outputs,
                                                                                    model.n_inputs)), model.dt))
    return as_discrete_model(system, name="robot with resonance")


def robot():
    from pilc.studies import robot as robot_study
    from pilc.studies.robot import robust

    study = robot_study.build(noise_std=0.0)
    law, seconds = tuned(study.model, study.reference, robust.uncertainty(study), "robot, the study's set")
    row("tune time, robot", f"{seconds:.1f} s CPU", "<= 60 s", seconds <= 60)
    full = study.realisation.full
    plants = {"+50% gain both joints, 2 samples delay": pilc.PerturbedPlant(full, gain_error=0.5, delay=2),
              "+30% both, 3 samples delay": pilc.PerturbedPlant(full, gain_error=0.3, delay=3),
              "4 samples delay": pilc.PerturbedPlant(full, delay=4),
              "resonance 1.5 rad/sample, damping 0.05": pilc.LinearPlant(_with_resonance(full))}
    for name, plant in plants.items():
        law.reset()
        result = pilc.simulate_trials(plant, law, study.reference, 20, on_divergence="flag")
        E = result.E
        row(f"robot: {name}", f"E_1 {E[0]:.3g}, E_5 {E[4]:.3g}, E_20 {E[19]:.3g}", "E_1 <= 1.0, E_20 <= E_5",
            E[0] <= 1.0 and E[19] <= E[4])


GRID_TARGETS = "E_1 <= 0.02 (gain <= 5%, no delay) / 0.3 (30%, no delay) / 1.0 (1-2 samples); E_10 <= 1.3x floor with noise"


def grid():
    """The robot mismatch grid with the tuned law: gains (+g, -g), delays, noise off / the study's, 10 trials, seed 0.

    The law is tuned once, on the study's model and set with the study's noise (what ``pilc tune`` sees), as the
    stored design serves the whole grid; the floor is ``T m_y sigma^2``.
    """
    from pilc.studies import robot as robot_study
    from pilc.studies.robot import robust

    base = robot_study.build(gain_error=(0.0, 0.0), delay=0, noise_std=robot_study.NOISE_STD)
    law, seconds = tuned(base.model, base.reference, robust.uncertainty(base), "robot grid, the study's set and noise")
    floor = base.reference.size * robot_study.NOISE_STD**2
    for gain in (0.0, 0.05, 0.3):
        for delay in (0, 1, 2):
            limit = 1.0 if delay else (0.02 if gain <= 0.05 else 0.3)
            for noise in (0.0, robot_study.NOISE_STD):
                study = robot_study.build(gain_error=(gain, -gain), delay=delay, noise_std=noise)
                law.reset()
                result = pilc.simulate_trials(study.plant, law, study.reference, 10, noise_std=noise, seed=0,
                                              on_divergence="flag")
                E = result.E
                text = f"E_1 {E[0]:.3g}, E_10 {E[9]:.3g}"
                met = E[0] <= limit and result.diverged is None
                target = f"E_1 <= {limit}"
                if noise:
                    text += f", E_10/floor {E[9] / floor:.3g}"
                    met = met and E[9] <= 1.3 * floor
                    target += ", E_10 <= 1.3x floor"
                row(f"robot grid: gain (+{gain}, -{gain}), delay {delay}, noise {'on' if noise else 'off'}", text,
                    target, met)


def chemical():
    from pilc.studies import chemical as chemical_study
    from pilc.studies.chemical import robust

    study = chemical_study.build(0)
    law, seconds = tuned(study.model, study.reference, robust.uncertainty(), "chemical, the study's set")
    print(f"  tune time chemical: {seconds:.1f} s CPU (order {study.model.n_states})")
    for name, gain, delay in (("-30% gain", -0.3, 0), ("+30% gain, 1 sample delay", 0.3, 1)):
        plant = pilc.PerturbedPlant(study.plant, gain_error=gain, delay=delay)
        disturbance = study.simulation_inputs(10)
        tuned_E = pilc.simulate_trials(plant, law, study.reference, 10, on_divergence="flag", **disturbance).E
        baseline = pilc.NormOptimalILC(study.model, Q=1.0, R=0.01)
        base_E = pilc.simulate_trials(plant, baseline, study.reference, 10, on_divergence="flag", **disturbance).E
        row(f"chemical: {name}", f"tuned E_10 {tuned_E[9]:.3g}, norm-optimal R=0.01 E_10 {base_E[9]:.3g}",
            "tuned E_10 <= norm-optimal's", tuned_E[9] <= base_E[9])


def qfilter_from_model(model, reference, bound=0.9):
    """A textbook Q-filter ILC designed from ``model`` alone (Bristow, Tharayil and Alleyne 2006, eq. 5).

    ``u_{k+1} = Q (u_k + gamma e_k(. + lead))``: ``lead`` the lag of the model's largest Markov parameter,
    ``gamma`` half the inverse of the model's DC gain, and the highest cutoff of
    :data:`pilc.robust.tune.TUNE_CUTOFFS` with ``|Q| |1 - gamma e^{jw lead} G| <= bound`` at every frequency
    on the model (monotone convergence as the model predicts it). First input: the reference.
    """
    from pilc.lti.filters import ZeroPhaseLowPass
    from pilc.lti.models import frequency_response
    from pilc.robust.refinement import markov_parameters
    from pilc.robust.tune import TUNE_CUTOFFS

    h = markov_parameters(model, reference.shape[0])[:, 0, 0]
    lead = int(np.argmax(np.abs(h))) + 1
    omega = np.linspace(1e-3, np.pi, 400)
    G = frequency_response(model, omega)[:, 0, 0]
    gamma = 0.5 / abs(frequency_response(model, [1e-6])[0, 0, 0])
    learning = np.abs(1.0 - gamma * np.exp(1j * omega * lead) * G)
    for cutoff in sorted(TUNE_CUTOFFS, reverse=True):
        if np.max(np.abs(ZeroPhaseLowPass(cutoff).response(np.exp(1j * omega))) * learning) <= bound:
            break
    return pilc.QFilterILC(gamma, lead=lead, cutoff=cutoff, first_input="reference"), (gamma, lead, cutoff)


def held_back():
    """Two plants used nowhere in pilc's design work, each with a model whose dynamics are wrong:

    * a velocity servo with a flexible load, ``w^2 / ((0.2 s + 1)(s^2 + 2 0.05 w s + w^2))``, model load such that
      ``w = 20`` rad/s, plant 50% heavier (``w = 20 / sqrt(1.5)``, motor lag 0.25 s), dt = 0.01 s, 300 samples;
    * a process, model ``1 / ((10 s + 1)(3 s + 1))``, plant ``1 / ((13 s + 1)(3 s + 1)(s + 1))`` with one sample
      of dead time, dt = 0.5 s, 240 samples.

    Reference a smooth rise and return (``1 - cos``); the tuned law (default set) beside the model-designed
    Q-filter ILC (:func:`qfilter_from_model`), 20 trials, noise off.
    """
    def servo(w, lag):
        return control.tf([w * w], [lag, 1.0]) * control.tf([1.0], [1.0, 2 * 0.05 * w, w * w])

    cases = {
        "servo, load 50% heavier than modelled": (pilc.zoh(servo(20.0, 0.2), 0.01),
                                                  pilc.zoh(servo(20.0 / np.sqrt(1.5), 0.25), 0.01), 300),
        "process, slower lag, extra lag and dead time": (
            pilc.zoh(control.tf([1.0], [30.0, 13.0, 1.0]), 0.5),
            pilc.PerturbedPlant(pilc.zoh(control.tf([1.0], [39.0, 55.0, 17.0, 1.0]), 0.5), delay=1), 240)}
    for name, (model, plant, n) in cases.items():
        t = np.arange(n) / (n - 1)
        reference = (0.5 * (1.0 - np.cos(2 * np.pi * t)))[:, None]
        law, _ = tuned(model, reference, label=name)
        baseline, (gamma, lead, cutoff) = qfilter_from_model(model, reference)
        plant = plant if isinstance(plant, pilc.PerturbedPlant) else pilc.LinearPlant(plant)
        E = pilc.simulate_trials(plant, law, reference, 20, on_divergence="flag").E
        B = pilc.simulate_trials(plant, baseline, reference, 20, on_divergence="flag").E
        row(f"held back: {name}",
            f"tuned E_5 {E[4]:.3g}, E_20 {E[19]:.3g}; Q-filter (gain {gamma:.3g}, lead {lead}, cutoff {cutoff}) "
            f"E_5 {B[4]:.3g}, E_20 {B[19]:.3g}", "E_5 <= 0.5x, E_20 <= 0.1x the Q-filter's",
            E[4] <= 0.5 * B[4] and E[19] <= 0.1 * B[19])


CASES = {"siso": siso, "dc_motor": lambda: example("dc_motor.toml", "DC motor (examples/dc_motor.toml)"),
         "mimo": lambda: example("mimo_2x2.toml", "2x2 example (examples/mimo_2x2.toml)"),
         "robot": robot, "chemical": chemical, "grid": grid, "held_back": held_back}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", metavar="CASE", help=f"any of {list(CASES)} (default: all)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    unknown = sorted(set(args.cases) - set(CASES))
    if unknown:
        parser.error(f"unknown case(s) {unknown}; choose from {list(CASES)}")
    for name in args.cases or list(CASES):
        print(f"== {name}", flush=True)
        CASES[name]()
    print(f"{sum(r['met'] for r in ROWS)} of {len(ROWS)} rows met")
    if args.json:
        print(json.dumps(ROWS))


if __name__ == "__main__":
    main()
