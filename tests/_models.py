"""Models shared by test modules (imported as ``_models``: pytest puts this folder on the path)."""

import numpy as np

import pilc


def random_stable(n, m, seed):
    """A random ``n``-state plant with ``m`` inputs and outputs, spectral radius 0.9, ``dt = 0.01``."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return pilc.DiscreteModel(A, rng.standard_normal((n, m)), rng.standard_normal((m, n)), 0.01)
