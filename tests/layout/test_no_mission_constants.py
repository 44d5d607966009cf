"""Issue 17: no CBERS constant below the presets. The satellite and reference-orbit presets
(models/satellite.py, models/reference.py) are the only places that may name CBERS's numbers; everything
else takes a Satellite and a ReferenceOrbit (or a preset *name* through DEFAULT_PRESET). The request
schema lists the preset names the API accepts, so it may spell them.

The check reads the source tokens (not comments or docstrings): the preset's name as a string literal,
its repeat ratio passed to design_reference, its mass, calibrated area and semi-major axis as numbers.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PRESET_HOLDERS = {"models/satellite.py", "models/reference.py", "analytics/schema.py"}
NUMBERS = {"1450.0", "1450", "47.51", "7148865.0"}


def _sources() -> list[Path]:
    """Every module below the presets (the preset holders themselves are not scanned)."""
    return sorted(p for pkg in ("models", "planner", "analytics") for p in (ROOT / pkg).rglob("*.py")
                  if str(p.relative_to(ROOT)) not in PRESET_HOLDERS)


def _violations(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    found: list[str] = []
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.STRING and tok.string.strip("\"'frb").lower() == "cbers":
            found.append(f"line {tok.start[0]}: string {tok.string}")
        if tok.type == tokenize.NUMBER and tok.string in NUMBERS:
            found.append(f"line {tok.start[0]}: number {tok.string}")
    for m in re.finditer(r"design_reference\(\s*14\s*,\s*9\s*,\s*26", text):
        found.append(f"line {text.count(chr(10), 0, m.start()) + 1}: design_reference(14, 9, 26, ...)")
    return found


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_cbers_constant_below_the_presets(path: Path) -> None:
    assert _violations(path) == [], f"{path.relative_to(ROOT)} hard-wires the CBERS case"


def test_the_check_finds_a_planted_constant(tmp_path: Path) -> None:
    # the test must be able to fail: a module written the old way is caught on each pattern
    bad = tmp_path / "bad.py"
    bad.write_text('sat = preset("cbers")\nref = design_reference(14, 9, 26, 10.5)\nm = 1450.0\n', encoding="utf-8")
    assert len(_violations(bad)) == 3
