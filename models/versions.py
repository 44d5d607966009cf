"""Package versions for provenance, read once per process (``importlib.metadata`` costs milliseconds a call)."""

from __future__ import annotations

import platform
from functools import cache
from importlib import metadata


@cache
def _versions(packages: tuple[str, ...]) -> tuple[tuple[str, str], ...]:
    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "source tree" if pkg == "trackkeeper" else "not installed"
    return tuple(out.items())


def package_versions(*packages: str) -> dict[str, str]:
    """Python's and each named distribution's version (a fresh dict: callers may add to it)."""
    return dict(_versions(tuple(packages)))
