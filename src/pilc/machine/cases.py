"""The plants and laws ``pilc serve-plant`` and ``pilc machine run`` take by name.

A case is a name of :data:`pilc.harness.registry.cases` (the studies register
``"chemical"`` and ``"robot"``) or an experiment file (``.toml``,
:mod:`pilc.harness.files`). Both sides build it the same way, from the
registered builder (for the studies, their own experiment builders
:func:`pilc.studies.chemical.experiment`, :func:`pilc.studies.robot.experiment`)
or the file, so the served plant has the case's disturbance and noise for the
seed, and the controller the case's law:

* the plant: :meth:`~pilc.machine.plant_io.SimulatedPlantIO.from_experiment`,
  the experiment's plant with its disturbances and noise for the seed, exactly
  as :func:`pilc.run_experiment` simulates it;
* the law: the case's main law (the one its builder names; a file's first
  law), or any other of its labels.
"""

from dataclasses import dataclass
from pathlib import Path

from pilc._validation import as_int
from pilc.errors import PilcTypeError, PilcValueError
from pilc.harness.registry import cases

__all__ = ["CASES", "Case", "load_case"]

CASES = cases
"""The cases served by name (:data:`pilc.harness.registry.cases`)."""


@dataclass(frozen=True)
class Case:
    """A case: its experiment (for one seed) and its main law's label.

    Attributes
    ----------
    name : str
    experiment : pilc.Experiment
    main_law : str
    seed : int
    """

    name: str
    experiment: object
    main_law: str
    seed: int

    def law(self, label=None):
        """A fresh law ``label`` (default: the main law) of the case."""
        label = self.main_law if label is None else label
        if label not in self.experiment.laws:
            raise PilcValueError(f"law must be one of {list(self.experiment.laws)} for case {self.name!r}, "
                                 f"got {label!r}")
        return self.experiment.build(label, self.seed)

    def plant(self):
        """The case's plant with its disturbances and noise for the seed (a SimulatedPlantIO)."""
        from pilc.machine.plant_io import SimulatedPlantIO

        return SimulatedPlantIO.from_experiment(self.experiment, self.seed)

    @property
    def reference(self):
        """``r``, ``(time, m_y)``."""
        return self.experiment.reference

    @property
    def dt(self):
        """The case's sampling interval (s), or ``None``."""
        return self.experiment.dt


def load_case(case, seed=0):
    """The :class:`Case` named ``case`` (a study or an experiment file) for ``seed``.

    Parameters
    ----------
    case : str or pathlib.Path
        A name of :data:`CASES` (``"chemical"``, ``"robot"``) or the path of
        a ``.toml`` experiment file.
    seed : int
        The seed of the disturbance and noise (the study's ``--seed``).
    """
    seed = as_int(seed, "seed", 0)
    if not isinstance(case, (str, Path)):
        raise PilcTypeError(f"case must be {list(CASES)} or an experiment file path, got {type(case).__name__}")
    path = Path(case)
    if path.suffix != ".toml" and str(case) in CASES:
        experiment, main_law = CASES.lookup(str(case))(seed)
        return Case(str(case), experiment, main_law, seed)
    if path.suffix != ".toml" or not path.is_file():
        raise PilcValueError(f"case must be one of {list(CASES)} or an existing .toml experiment file, got {str(case)!r}")
    from pilc.harness.files import load_experiment

    experiment = load_experiment(path, seeds=[seed])
    return Case(experiment.name, experiment, next(iter(experiment.laws)), seed)
