"""Hypothesis runs derandomized in CI (CI=1 or TRACKKEEPER_CI=1) so a landing never depends on luck;
locally it explores new examples each run."""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI") or os.environ.get("TRACKKEEPER_CI"):
    settings.load_profile("ci")
