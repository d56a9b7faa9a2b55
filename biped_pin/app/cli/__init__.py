"""The ``biped-pin`` command line.

One BLAS thread per process: the walker's linear algebra is 2 x 2 to 12 x 12, where OpenBLAS's
thread per core only adds contention, and the studies and sweeps already run one process per
core (two sweep points at once were 18 % slower each with OpenBLAS's threads, 7 % without,
measured by ``scripts/benchmark_sweep.py``). Set here, before numpy loads; a user's own
``OPENBLAS_NUM_THREADS`` wins. Worker processes inherit it.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
