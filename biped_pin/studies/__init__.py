"""Studies: sweeps of many independent "optimise a gait, certify it" points.

* :mod:`~biped_pin.studies.spec` — the SPEC.toml format: named parameters as grids, lists or
  seeded random samples, and the points they make (with their warm-start parents);
* :mod:`~biped_pin.studies.gait_point` — the real point: optimise the gait warm-started from a
  neighbour, certify it on the full-order map, one row of results;
* :mod:`~biped_pin.studies.gait_warmup` — loads the kernels and the design's model once, before
  local workers are forked from this process;
* :mod:`~biped_pin.studies.table` — the row columns, the journal, the atomic CSV and Parquet;
* :mod:`~biped_pin.studies.executors` — one point as a row (its timeout), run serially, on
  local processes or on a Dask cluster;
* :mod:`~biped_pin.studies.engine` — the sweep over those executors: levels of warm starts,
  dead workers, resume;
* :mod:`~biped_pin.studies.readings` and :mod:`~biped_pin.studies.reading_study` — readings of
  the paper's mechanism (where the masses sit, the mirror lever) and their speed band, zero
  dynamics and torque at the paper's masses.
"""
