"""A discrete LTI model as a C99 header: the simulated plant of a reference target (examples/target/).

:func:`plant_to_c` writes ``NAME.h`` with ``PLANT_NX``, ``PLANT_DT`` and the
model's ``plant_A``, ``plant_B``, ``plant_C`` as exact (hexadecimal) constant
arrays of ``x(p+1) = A x(p) + B u(p)``, ``y(p) = C x(p)``. Only a plant that
is that model (a :class:`pilc.LinearPlant` or a model): a perturbed plant, a
delay or a saturation is refused, so the target is the plant that
:func:`pilc.simulate_trials` runs.
"""

from pathlib import Path

import numpy as np

from pilc._validation import as_file_name
from pilc.errors import PilcValueError
from pilc.export.c_code import _as_c_name, _as_directory, _literal

__all__ = ["plant_to_c"]


def _rows(matrix):
    if matrix.size == 0:
        return "{{0}}"
    return "{\n" + ",\n".join("    {" + ", ".join(_literal(v, "double") for v in row) + "}" for row in matrix) + "\n}"


def plant_to_c(plant, directory, name="plant"):
    """Write ``directory/NAME.h``: the plant's model as constant arrays (module docstring); returns its path.

    Parameters
    ----------
    plant : LinearPlant, DiscreteModel or model
    directory : str or pathlib.Path
    name : str
        The header's file name (a C identifier).
    """
    from pilc.lti.models import DiscreteModel, as_discrete_model
    from pilc.lti.plants import LinearPlant
    from pilc.results.atomic import atomic_write

    name = as_file_name(_as_c_name(name), "name")
    directory = _as_directory(directory)
    if isinstance(plant, LinearPlant):
        model = plant.model
    elif isinstance(plant, DiscreteModel) or isinstance(plant, tuple):
        model = as_discrete_model(plant, name="plant")
    else:
        raise PilcValueError(f"plant: a {type(plant).__name__} is not a plain discrete model; the target's plant "
                             "is x(p+1) = A x + B u, y = C x (a pilc.LinearPlant or a model)")
    A, B, C = (np.asarray(m, dtype=float) for m in (model.A, model.B, model.C))
    n_x = A.shape[0]
    dt = model.dt if model.dt is not None else 1.0
    header = f"""/* {name}.h: a discrete plant x(p+1) = A x(p) + B u(p), y(p) = C x(p), written by pilc.export.plant_to_c. */
#ifndef PLANT_H_INCLUDED
#define PLANT_H_INCLUDED

#define PLANT_NX {n_x}
#define PLANT_NU {B.shape[1]}
#define PLANT_NY {C.shape[0]}
#define PLANT_DT {_literal(dt, "double")}

static const double plant_A[{max(n_x, 1)}][{max(n_x, 1)}] = {_rows(A)};
static const double plant_B[{max(n_x, 1)}][{B.shape[1]}] = {_rows(B)};
static const double plant_C[{C.shape[0]}][{max(n_x, 1)}] = {_rows(C)};

#endif
"""
    directory.mkdir(parents=True, exist_ok=True)
    return atomic_write(Path(directory) / f"{name}.h", header)
