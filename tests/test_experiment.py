"""The experiment harness and ``pilc compare``: every law on equal terms (paper Sec. 5-6).

Equal terms: every law sees the same plant, reference, disturbance and noise
realisation per seed. The classic tuning of the chemical study
(:data:`pilc.studies.chemical.CLASSIC_TUNING`) is re-derived here from an
independent ZOH of ``G_m`` and the frequency condition ``|Q (1 - L G)| < 1``
(Bristow et al. 2006, eq. (14)).
"""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.signal

import pilc
from pilc import Experiment, LawSpec, NormOptimalILC, PhaseLeadILC, QFilterILC, run_experiment, simulate_trials
from pilc.cli.main import main
from pilc.harness.experiment import ExperimentResult
from pilc.studies import chemical

PLANT = (np.array([[0.5]]), np.array([[1.0]]), np.array([[1.0]]), 1.0)
MODEL = (np.array([[0.6]]), np.array([[1.1]]), np.array([[1.0]]), 1.0)  # mismatched design model
N = 50
REFERENCE = (np.sin(np.pi * np.arange(N) / N) ** 2)[:, None]
DISTURBANCE = 0.05 * np.cos(0.3 * np.arange(N))[:, None]
NOISE = 0.01


def _experiment(laws, n_trials=4, seeds=(0,)):
    return Experiment("small", MODEL, PLANT, REFERENCE, laws, n_trials=n_trials, seeds=seeds,
                      input_disturbance=DISTURBANCE, noise_std=NOISE)


def _direct(law, seed, n_trials=4):
    return simulate_trials(
        PLANT, law, REFERENCE, n_trials, input_disturbance=DISTURBANCE, noise_std=NOISE, seed=seed
    ).E


def test_identical_laws_see_identical_conditions():
    """Two identical laws give bit-identical E; each equals a direct simulate_trials run with that seed."""
    laws = {
        "a": PhaseLeadILC(0.5, lead=1),
        "b": lambda experiment: PhaseLeadILC(0.5, lead=1),
        "no": LawSpec("norm_optimal", {"Q": 1.0, "R": 0.1}),
    }
    result = run_experiment(_experiment(laws, seeds=(3,)))
    assert result.name == "small" and result.labels == ["a", "b", "no"]
    np.testing.assert_array_equal(result.E["a"], result.E["b"])
    np.testing.assert_array_equal(result.E["a"], _direct(PhaseLeadILC(0.5, lead=1), 3))
    np.testing.assert_array_equal(result.E["no"], _direct(NormOptimalILC(MODEL, 1.0, 0.1), 3))
    assert not np.array_equal(result.E["a"], result.E["no"])


def test_seeded_factories_and_seed_average():
    """A (experiment, seed) factory sees each seed; several seeds are averaged (the noise differs per seed)."""
    seen = []

    def factory(experiment, seed):
        seen.append(seed)
        return PhaseLeadILC(0.5, lead=1)

    result = run_experiment(_experiment({"inst": PhaseLeadILC(0.5, lead=1), "fact": factory}, seeds=(0, 1)))
    assert seen == [0, 1]
    np.testing.assert_array_equal(result.E["inst"], result.E["fact"])
    E0, E1 = _direct(PhaseLeadILC(0.5, lead=1), 0), _direct(PhaseLeadILC(0.5, lead=1), 1)
    assert not np.array_equal(E0, E1)
    np.testing.assert_allclose(result.E["fact"], 0.5 * (E0 + E1), rtol=1e-14)
    assert result.seeds == (0, 1) and len(result.runs["fact"]) == 2
    np.testing.assert_array_equal(result.E_per_seed["fact"], np.array([E0, E1]))


def test_a_seeded_disturbance_is_drawn_for_each_seed():
    drawn = []

    def disturbance(seed):
        drawn.append(seed)
        return np.random.default_rng(seed).normal(0.0, 0.05, (N, 1))

    experiment = Experiment("seeded", MODEL, PLANT, REFERENCE, {"p": PhaseLeadILC(0.5, lead=1)}, n_trials=2,
                            seeds=(4, 5), input_disturbance=disturbance)
    result = run_experiment(experiment)
    assert drawn == [4, 5]
    direct = simulate_trials(PLANT, PhaseLeadILC(0.5, lead=1), REFERENCE, 2, input_disturbance=disturbance(5), seed=5)
    np.testing.assert_array_equal(result.runs["p"][1].E, direct.E)


def test_table_contains_every_label_and_fits_in_100_columns():
    result = run_experiment(_experiment({"first_law": PhaseLeadILC(0.5, lead=1),
                                         "second": LawSpec("norm_optimal")}, n_trials=3))
    table = result.table()
    assert "first_law" in table and "second" in table
    assert len([line for line in table.splitlines() if line.split()[:1] in (["1"], ["2"], ["3"])]) == 3
    assert max(len(line) for line in table.splitlines()) <= 100


def _fake(E_by_label):
    runs = {label: [SimpleNamespace(E=np.asarray(E, dtype=float), inputs=np.zeros((1, 2, 1)))]
            for label, E in E_by_label.items()}
    experiment = SimpleNamespace(name="fake", seeds=(0,), n_trials=len(next(iter(E_by_label.values()))))
    return ExperimentResult(experiment, runs, dict.fromkeys(runs, 0.0))


def test_trials_to_within_and_best_at_with_ties():
    result = _fake({"x": [10.0, 5.0, 1.015, 1.0, 1.5], "y": [8.0, 6.0, 0.5, 2.0, 3.0], "z": [8.0, 7.0, 9.0, 9.0, 9.0]})
    assert result.trials_to_within("x") == 3  # 1.015 <= 1.02 * 1.0
    assert result.trials_to_within("x", fraction=0.01) == 4
    assert result.trials_to_within("y") == 3
    assert result.best_at(1) == ["y", "z"]  # a tie is a tie
    assert result.best_at(2) == ["x"]
    assert result.best_at(3) == ["y"]
    assert result.best_at(4) == ["x"]


def test_to_dict_schema():
    result = run_experiment(_experiment({"p": PhaseLeadILC(0.5, lead=1), "n": LawSpec("norm_optimal")}, n_trials=3))
    d = result.to_dict()
    assert {"case", "laws", "seeds"} <= set(d) and d["case"] == "small"
    assert [law["label"] for law in d["laws"]] == ["p", "n"]
    for law in d["laws"]:
        assert {"label", "E", "law", "diverged"} <= set(law)
        assert len(law["E"]) == 3 and all(type(e) is float for e in law["E"])
        assert law["E"] == list(result.E[law["label"]])
        assert law["diverged"] == [None]
    assert d["laws"][1]["law"]["law"] == "NormOptimalILC"
    assert json.loads(result.to_json()) == d


def test_a_diverging_law_is_flagged_and_the_others_run():
    result = run_experiment(_experiment({"wild": PhaseLeadILC(40.0, lead=0), "calm": PhaseLeadILC(0.5, lead=1)},
                                        n_trials=12))
    assert result.diverged["wild"][0] is not None and result.diverged["calm"] == [None]
    assert np.isnan(result.E["wild"][-1]) and np.all(np.isfinite(result.E["calm"]))
    assert result.to_dict()["laws"][0]["E"][-1] is None


def test_experiment_results_save_every_run(tmp_path):
    result = run_experiment(_experiment({"p": PhaseLeadILC(0.5, lead=1)}, n_trials=2, seeds=(0, 1)))
    paths = result.save(tmp_path)
    assert sorted(path.name for path in paths) == ["p_seed0.npz", "p_seed1.npz", "summary.json"]
    np.testing.assert_array_equal(pilc.load(tmp_path / "p_seed1.npz").E, result.runs["p"][1].E)


def test_bad_experiments_are_refused():
    with pytest.raises(pilc.errors.PilcTypeError, match=r"^laws must be a non-empty dict"):
        _experiment({})
    with pytest.raises(pilc.errors.PilcValueError, match=r"^unknown law label"):
        run_experiment(_experiment({"p": PhaseLeadILC(0.5)}), laws=["q"])
    with pytest.raises(pilc.errors.PilcValueError, match=r"^law kind must be one of"):
        run_experiment(_experiment({"x": LawSpec("fuzzy")}))


def test_cli_compare_chemical_json(capsys):
    assert main(["compare", "chemical", "--trials", "3", "--json"]) == 0
    out = capsys.readouterr().out
    payload = json.loads(out)  # fails on any extra text
    assert payload["case"] == "chemical"
    labels = [law["label"] for law in payload["laws"]]
    assert labels == list(chemical.COMPARISON_LABELS)
    for law in payload["laws"]:
        assert len(law["E"]) == 3 and np.all(np.isfinite(law["E"]))


def test_cli_compare_robot_json(capsys):
    assert main(["compare", "robot", "--trials", "2", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["case"] == "robot"
    labels = [law["label"] for law in payload["laws"]]
    assert "predictive" in labels and "norm_optimal_Q100" in labels and "predictive_warm_start" in labels


# ------------------------------------------------ CLASSIC_TUNING docstring claims

def _model_response(n_points=4096):
    """G_m(e^{jw}) from an independent ZOH of 1.2/((6s+1)(3s+1)) at dt = 0.25."""
    numd, dend, _ = scipy.signal.cont2discrete(([1.2], np.polymul([6.0, 1.0], [3.0, 1.0])), chemical.DT, method="zoh")
    omega = np.linspace(0.0, np.pi, n_points)
    _, G = scipy.signal.freqz(np.ravel(numd), dend, worN=omega)
    return omega, G


def test_classic_lead_minimises_the_peak():
    """Lead 7 minimises max_w |1 - L G_m| over leads 0..20 at gain 1.0; the peak is just above 1."""
    tuning = chemical.CLASSIC_TUNING["phase_lead"]
    assert tuning["gain"] == 1.0 and tuning["lead"] == 7
    omega, G = _model_response()
    z = np.exp(1j * omega)
    peaks = [np.max(np.abs(1 - tuning["gain"] * z**lead * G)) for lead in range(21)]
    assert int(np.argmin(peaks)) == 7
    assert 1.0 < peaks[7] < 1.01  # "0.5% above 1"


def test_classic_cutoff_is_the_highest_that_meets_the_condition():
    tuning = chemical.CLASSIC_TUNING["q_filter"]
    assert (tuning["gain"], tuning["lead"], tuning["cutoff"], tuning["order"]) == (1.0, 7, 0.5, 2)
    omega, G = _model_response()
    z = np.exp(1j * omega)
    passing = []
    for cutoff in (0.1, 0.2, 0.3, 0.5, 0.7):
        b, a = scipy.signal.butter(2, cutoff)
        _, H = scipy.signal.freqz(b, a, worN=omega)
        if np.max(np.abs(H) ** 2 * np.abs(1 - z**7 * G)) < 1:
            passing.append(cutoff)
    assert max(passing) == 0.5 and 0.7 not in passing


def test_comparison_laws_use_the_documented_tuning():
    """The laws built for the comparison follow CLASSIC_TUNING, start from zeros and use G_m."""
    laws = chemical.comparison_laws(0)
    study = chemical.build(0)
    for label in ("norm_optimal_R1", "norm_optimal_R001"):
        law = laws[label]
        assert isinstance(law, NormOptimalILC)
        np.testing.assert_array_equal(law.R, chemical.CLASSIC_TUNING[label]["R"] * np.eye(1))
        np.testing.assert_array_equal(law.model.A, study.model.A)
    assert isinstance(laws["phase_lead"], PhaseLeadILC) and laws["phase_lead"].lead == 7
    assert isinstance(laws["q_filter"], QFilterILC) and laws["q_filter"].cutoff == 0.5
    for label in ("norm_optimal_R1", "norm_optimal_R001", "phase_lead", "q_filter"):
        assert laws[label].first_input == "zeros"
