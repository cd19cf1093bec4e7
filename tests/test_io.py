"""Results that last: every array and the metadata round-trip through .npz and netCDF."""

import json

import numpy as np
import pytest

import pilc
from pilc.studies import chemical


@pytest.fixture(scope="module")
def result():
    study = chemical.build(0)
    law = chemical.design(study, 2)
    return pilc.simulate_trials(study.plant, law, study.reference, 3, noise_std=1e-3, seed=7,
                                input_disturbance=study.disturbance, label="predictive")


@pytest.mark.parametrize("suffix", [".npz", ".nc"])
def test_save_and_load_round_trip(result, tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    result.save(path)
    loaded = pilc.load(path)
    for name in ("reference", "outputs", "true_outputs", "inputs"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    np.testing.assert_array_equal(loaded.E, result.E)
    assert loaded.dt == result.dt and loaded.label == "predictive" and loaded.diverged is None
    assert loaded.metadata == result.metadata
    assert loaded.metadata["seed"] == 7 and loaded.metadata["law"]["law"] == "PredictiveILC"
    assert loaded.metadata["law"]["pole_radius"] == 0.4
    assert loaded.metadata["pilc_version"] == pilc.__version__
    json.dumps(loaded.metadata)


def test_a_flagged_divergence_round_trips(tmp_path):
    study = chemical.build(0)
    law = pilc.PhaseLeadILC(50.0, lead=0)  # far too high a gain: diverges within a few trials
    result = pilc.simulate_trials(study.plant, law, study.reference, 8, on_divergence="flag", divergence_limit=1e3)
    assert result.diverged is not None
    for suffix in (".npz", ".nc"):
        result.save(tmp_path / f"d{suffix}")
        loaded = pilc.load(tmp_path / f"d{suffix}")
        assert loaded.diverged == result.diverged
        np.testing.assert_array_equal(np.isnan(loaded.E), np.isnan(result.E))


def test_to_xarray_has_named_dimensions(result):
    dataset = result.to_xarray()
    assert dataset["outputs"].dims == ("trial", "time", "output")
    assert dataset["inputs"].dims == ("trial", "time", "input")
    np.testing.assert_allclose(dataset["time"].values, np.arange(400) * 0.25)
    np.testing.assert_array_equal(dataset["trial"].values, [1, 2, 3])
    np.testing.assert_allclose(dataset["E"].values, result.E)


def test_bad_paths_are_refused(result, tmp_path):
    with pytest.raises(pilc.errors.PilcValueError, match=r"^path must end in \.npz or \.nc"):
        result.save(tmp_path / "run.csv")
    with pytest.raises(pilc.errors.PilcFileError, match=r"^no such file"):
        pilc.load(tmp_path / "missing.npz")
