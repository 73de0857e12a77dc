"""Design studies: many closed-loop runs or modal analyses over a grid of parameters, each case
a task on Dask (a :class:`distributed.LocalCluster` on this machine, or an existing cluster).

* :mod:`.keys` reads the sweep keys (``K_v``, ``period``, ``mu``, ``link3.tip_mass``,
  ``theta2`` ...) and turns each case into validated plain data: the arm description, the
  experiment and the controller overrides, every value checked before any work;
* :mod:`.cases` runs one case on a worker (the model derived once per worker and arm) and
  classifies it with the classifier ``simulate`` uses (:mod:`modelgen.sim.verdict`: stable,
  not settled, contact lost, diverged, large deflection, integrator failure; failed);
* :mod:`.store` keeps finished cases, one small JSON file each, by a hash of their inputs,
  so that an interrupted sweep resumes; :mod:`.table` writes the table of every case as
  Parquet and CSV; :mod:`.plot` draws heat maps;
* :mod:`.cluster` is the one Dask path (progress line with an ETA); :mod:`.sweep` and
  :mod:`.posture_map` are the ``modelgen sweep`` and ``modelgen map`` commands;
* :mod:`.fit` (``modelgen fit``) identifies an arm's numbers from measured modes
  (:mod:`.fit_data` reads them, :mod:`.fit_keys` places the keys in the arm file,
  :mod:`.fit_modal` computes the modes and their sensitivities, :mod:`.fit_stats` checks
  identifiability, :mod:`.fit_yaml` writes the fitted file, :mod:`.fit_report` the report),
  and :mod:`.fit_series` the plant's numbers from a recorded run.

Nothing here is imported by ``modelgen`` itself: Dask and pyarrow are imported inside the
functions that need them.
"""
