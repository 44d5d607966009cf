"""docs/architecture.md names a function for every paper equation (issue 16: "a newcomer should find any law from
its equation number in one search"). Every dotted name in the doc must resolve to a real module attribute, so the
map cannot point at a function that was renamed or moved."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "architecture.md"
LAYERS = ("models", "planner", "analytics", "api")


def _names() -> list[str]:
    found = re.findall(r"`((?:models|planner|analytics|api)\.[A-Za-z_][\w.]*)`", DOC.read_text(encoding="utf-8"))
    return sorted(set(found))


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 1, -1):  # the longest importable prefix, then attributes
        try:
            obj: object = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def test_the_doc_names_functions() -> None:
    names = _names()
    assert len(names) >= 20, names  # the equation table and the plan path are read
    assert "planner.two_burn.two_burn" in names


def test_every_name_in_the_doc_exists() -> None:
    missing = [n for n in _names() if not _resolves(n)]
    assert not missing, f"docs/architecture.md names what the code does not have: {missing}"


def test_the_check_finds_a_missing_name() -> None:
    assert not _resolves("planner.kuga.no_such_law")
    assert not _resolves("planner.no_such_module.f")
