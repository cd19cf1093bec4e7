"""Sweeps: an experiment over a grid of plant mismatch, noise, law parameters and seeds.

::

    import pilc

    experiment = pilc.load_experiment("examples/robot.toml")
    results = pilc.sweep(experiment, axes={"gain_error": [0.0, 0.1, 0.2], "delay": [0, 1],
                                           "predictive.pole_radius": [0.6, 0.7, 0.8]},
                         seeds=range(10), store="robot-sweep.nc")
    results["E"].sel(trial=5)          # xarray: (law, gain_error, delay, predictive.pole_radius, seed)

or ``pilc sweep examples/robot.toml --axis gain_error=0,0.1,0.2 --seeds 0-9
--store robot-sweep.nc``. Modules:

* :mod:`~pilc.sweeps.axes` - axis names and values;
* :mod:`~pilc.sweeps.plan` - cells, tasks, the sweep's fingerprint;
* :mod:`~pilc.sweeps.run` - :func:`sweep`;
* :mod:`~pilc.sweeps.executors` - the pool, Dask (:func:`dask_executor`), any Executor;
* :mod:`~pilc.sweeps.store` - the netCDF store, resuming, :func:`open_sweep`;
* :mod:`~pilc.sweeps.maps` - heat maps and convergence bands (``pilc plot-sweep``).

Needs the ``sweep`` extra (``pip install "pilc[sweep]"``: xarray, h5netcdf,
tqdm, threadpoolctl); Dask needs the ``dask`` extra. ``docs/sweeps.md`` has
the measurements.
"""

from pilc.sweeps.axes import EXPERIMENT_FIELDS, LAW_AXIS, PLANT_FIELDS, parse_axis
from pilc.sweeps.executors import dask_executor
from pilc.sweeps.run import sweep
from pilc.sweeps.store import open_sweep

__all__ = ["sweep", "open_sweep", "dask_executor", "parse_axis", "PLANT_FIELDS", "EXPERIMENT_FIELDS", "LAW_AXIS"]
