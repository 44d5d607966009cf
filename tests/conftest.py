"""Hypothesis runs derandomized in CI (CI=1 or TRACKKEEPER_CI=1) so a landing never depends on luck;
locally it explores new examples each run. ``import models`` first: one BLAS thread per process
(models/__init__.py), set before numpy loads OpenBLAS."""

import os

from hypothesis import settings

import models  # noqa: F401 - sets the BLAS thread count before numpy is loaded

settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI") or os.environ.get("TRACKKEEPER_CI"):
    settings.load_profile("ci")
