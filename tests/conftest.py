"""Shared test set-up: every test leaves no matplotlib figure open; the two studies as module fixtures."""

import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


@pytest.fixture(scope="module")
def chem():
    """The chemical study (Sec. 5) in its "input" reading: the disturbance repeats exactly and enters
    after the actuator, the signal the engine, constraint and beyond-the-paper claims were calibrated
    on (docs/beyond_the_paper.md gives the default reading's numbers too). A module may override it."""
    from pilc.studies import chemical

    return chemical.build(0, "input")


@pytest.fixture(scope="module")
def arm():
    """The robot study (Sec. 6) as published. A module may override it."""
    from pilc.studies import robot

    return robot.build()
