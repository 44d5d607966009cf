"""Physics and data: pure functions on SI floats/arrays. Never imports from planner/analytics/api.

One BLAS thread per process unless the caller said otherwise: trackkeeper parallelises with processes (Dask
workers), its matrices are small (a few hundred columns), and OpenBLAS's spinning threads on a busy 2-core
machine made one least-squares fit 14x slower (44 s against 3.2 s, measured 2026-12-18 at load 12). The
variables only act if set before numpy first loads OpenBLAS, so this package sets them on import.
"""

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
