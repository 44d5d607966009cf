"""The README's examples are what the code prints today (issue 17: README examples must not drift).

* The service example: docs/examples/plan_request.json runs through the same path as ``POST /v1/plans``
  (``api.service.plan_local``); every figure of the abridged answer the README shows is compared with it.
* The command line: every ``trackkeeper ...`` line of the README's command block names a command and flags that
  exist; each ``$ trackkeeper ...`` example block is run (in-process, the quick closed-form commands) and every
  line it shows must be a line the command prints.
* The key figures: each bullet that cites ``benchmarks/results/...`` quotes only numbers found in those committed
  files (at the precision quoted), or derived from one there (compare.csv: seconds to days, count / bound).
The outside references are the code's own output and the committed benchmark tables: the README is the thing
under test."""

from __future__ import annotations

import csv
import json
import re
import shlex
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from analytics.schema import PlanRequest
from api.cli import app
from api.service import plan_local

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
RESULTS = ROOT / "benchmarks" / "results"
NUM = r"(?<![\w.])\d+(?:\.\d+)?(?![\w])"


def _fences(text: str) -> list[str]:
    return re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.S | re.M)


def _section(title: str) -> str:
    return README.split(f"\n## {title}", 1)[1].split("\n## ", 1)[0]


# --------------------------------------------------------------------------------------------------
# the service example
# --------------------------------------------------------------------------------------------------
def _shown() -> str:
    block = README.split("answers `201` with (abridged", 1)[1].split("```", 2)[1]
    return block


def _shown_number(shown: str, key: str, nth: int = 0) -> float:
    found = re.findall(rf'"{key}": \[?(-?[0-9.]+)', shown)
    assert len(found) > nth, f"README's example answer no longer shows {key}"
    return float(found[nth])


def _decimals(shown: str, key: str) -> int:
    text = re.findall(rf'"{key}": \[?(-?[0-9.]+)', shown)[0]
    return len(text.split(".")[1]) if "." in text else 0


def test_readme_plan_example_matches_the_code() -> None:
    shown = _shown()
    req = PlanRequest.model_validate(json.loads((ROOT / "docs/examples/plan_request.json").read_text()))
    res = plan_local(req)
    assert re.search(rf'"status": "{res.status}", "message": "{re.escape(res.message)}"', shown), \
        (res.status, res.message)
    s = res.summary
    assert f'"maneuver_count": {s.maneuver_count},' in shown
    assert f'"count_lower_bound": {res.count_lower_bound},' in shown
    # every figure shown, at the precision shown (the last digit may move by one: BLAS-level noise)
    m0, b0 = res.maneuvers[0], res.maneuvers[0].burns[0]
    ver = res.verification.summary
    figures = {
        "total_dv_mps": s.total_dv_mps, "propellant_kg": s.propellant_kg,
        "propellant_lower_bound_kg": s.propellant_lower_bound_kg,
        "propellant_gap_to_bound_fraction": s.propellant_gap_to_bound_fraction,
        "delta_a_m": m0.delta_a_m, "u1_deg": m0.u1_deg, "u2_deg": m0.u2_deg, "duration_s": b0.duration_s,
        "u_deg": b0.u_deg, "dv_rtn_mps": b0.dv_rtn_mps[0], "max_drift_m": ver["max_drift_m"],
        "min_drift_m": ver["min_drift_m"],
    }
    for key, value in figures.items():
        assert value is not None, key
        k = _decimals(shown, key)
        assert _shown_number(shown, key) == pytest.approx(float(value), abs=1.01 * 10.0**-k), key
    shown_dv_t = float(re.search(r'"dv_rtn_mps": \[[^,]+, ([0-9.]+)', shown).group(1))  # type: ignore[union-attr]
    assert shown_dv_t == pytest.approx(b0.dv_rtn_mps[1], abs=2e-5)
    assert f'"reference_epoch": "{m0.reference_epoch.strftime("%Y-%m-%dT%H:%M")}' in shown
    assert f'"ignition_epoch": "{b0.ignition_epoch.strftime("%Y-%m-%dT%H:%M")}' in shown
    assert f'"verification": {{"status": "{res.verification.status}"' in shown
    assert f'"time_outside_band_s": {ver["time_outside_band_s"]},' in shown
    r = res.rehearsal
    assert f'"rehearsal": {{"status": "{r.status}", "seed": {r.seed}, "maneuver_count": {r.maneuver_count}, ' \
           f'"time_outside_band_s": {r.time_outside_band_s},' in shown


# --------------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------------
def _command_lines() -> list[list[str]]:
    block = _fences(_section("Command line"))[0]
    return [shlex.split(line.split("#", 1)[0]) for line in block.splitlines() if line.startswith("trackkeeper ")]


def test_readme_commands_and_flags_exist() -> None:
    root = typer.main.get_command(app)
    lines = _command_lines()
    assert len(lines) >= 8
    for argv in lines:
        cmd = root
        words = argv[1:]
        while words and hasattr(cmd, "commands") and words[0] in cmd.commands:  # type: ignore[attr-defined]
            cmd = cmd.commands[words.pop(0)]  # type: ignore[attr-defined]
        assert not hasattr(cmd, "commands"), f"README: no such command in {' '.join(argv)}"
        known = {opt for p in cmd.params for opt in (*p.opts, *p.secondary_opts)}
        flags = [w.split("=", 1)[0] for w in words if w.startswith("--")]
        unknown = [f for f in flags if f not in known]
        assert unknown == [], f"README: {' '.join(argv[:3])} has no {unknown} (known: {sorted(known)})"


def _examples() -> list[tuple[list[str], list[str]]]:
    out = []
    for block in _fences(README):
        lines = block.splitlines()
        if lines and lines[0].startswith("$ trackkeeper "):
            out.append((shlex.split(lines[0][2:])[1:], [ln for ln in lines[1:] if ln.strip() not in ("", "…")]))
    return out


def _norm(line: str) -> str:
    return " ".join(line.split())  # column alignment aside


def test_readme_example_outputs_are_printed_today() -> None:
    examples = _examples()
    assert {tuple(argv[:2]) for argv, _ in examples} >= {("reference", "--N"), ("law", "kuga"), ("law", "two-burn")}
    runner = CliRunner()
    for argv, shown in examples:
        res = runner.invoke(app, argv)
        assert res.exit_code == 0, (argv, res.output[-1000:])
        printed = {_norm(ln) for ln in res.output.splitlines()}
        missing = [ln for ln in shown if _norm(ln) not in printed]
        assert missing == [], f"README's `trackkeeper {' '.join(argv)}` shows lines it no longer prints: {missing}"


# --------------------------------------------------------------------------------------------------
# the key figures
# --------------------------------------------------------------------------------------------------
# settings and targets quoted beside the figures (not measurements): "one fix per 180 s", "the ≤ 30 s target"
_SETTINGS = re.compile(r"(?:per|every|≤)\s*\d+(?:\.\d+)?\s*s\b")


def _compare_derived(files: list[Path]) -> set[str]:
    """compare.csv gives time outside in seconds and each cell's proven count bound as a row: the README quotes
    days (86400 s/day) and count / bound ratios."""
    out: set[str] = set()
    for f in files:
        if f.name != "compare.csv":
            continue
        rows = list(csv.DictReader(f.open(encoding="utf-8")))
        bound = {(r["profile"], r["deadband_m"]): float(r["maneuver_count"]) for r in rows
                 if r["strategy"] == "count-lower-bound"}
        for r in rows:
            if r["time_outside_band_s"]:
                days = float(r["time_outside_band_s"]) / 86400.0
                out |= {f"{days:.0f}", f"{days:.1f}", f"{days:.2f}"}
            lb = bound.get((r["profile"], r["deadband_m"]))
            if lb and r["strategy"] != "count-lower-bound" and r["maneuver_count"]:
                out.add(f"{float(r['maneuver_count']) / lb:.2f}")
    return out


def _bullets() -> list[str]:
    sec = _section("Key figures").split("\n", 1)[1]  # after the heading's own "(measured, see ...)"
    return [b for b in re.split(r"\n- ", "\n" + sec.strip()) if "benchmarks/results/" in b]


def _cited(bullet: str) -> list[Path]:
    files: list[Path] = []
    for c in re.findall(r"benchmarks/results/([\w*./-]+)", bullet):
        c = c.rstrip(".,;)")
        if not c:
            continue
        if c.endswith("/"):
            files += sorted((RESULTS / c).rglob("*.md")) + sorted((RESULTS / c).rglob("*.csv"))
        else:
            files += sorted(RESULTS.glob(c))
    return list(dict.fromkeys(files))


def _matches(figure: str, table_numbers: set[str]) -> bool:
    k = len(figure.split(".")[1]) if "." in figure else 0
    x = float(figure)
    for t in table_numbers:
        kt = len(t.split(".")[1]) if "." in t else 0
        if kt >= k and abs(float(t) - x) <= 0.5 * 10.0**-k + 1e-12:  # the table's figure rounded as quoted
            return True
    return False


def test_readme_key_figures_are_in_the_committed_results() -> None:
    bullets = _bullets()
    assert len(bullets) >= 6
    problems = []
    for bullet in bullets:
        files = _cited(bullet)
        assert files, f"README cites a results file that is not committed: {bullet[:80]}"
        text = "\n".join(f.read_text(encoding="utf-8") for f in files)
        numbers = set(re.findall(r"\d+(?:\.\d+)?", text)) | _compare_derived(files)
        prose = _SETTINGS.sub("", re.sub(r"benchmarks/results/\S+|`[^`]*`", "", bullet))  # files, commands, settings
        quoted = [n for n in re.findall(NUM, prose) if len(n.replace(".", "")) >= 2]
        missing = [n for n in quoted if not _matches(n, numbers)]
        if missing:
            problems.append(f"{bullet[:60]!r} ({', '.join(f.name for f in files)}): {missing}")
    assert problems == [], "README figures not in the results they cite:\n" + "\n".join(problems)


def test_readme_make_run_block_is_the_committed_run() -> None:
    """`make run`'s lines in the README are those of benchmarks/results/make_run.md (the run that printed them),
    so the README cannot drift from a run nobody made."""
    shown = [ln for ln in _fences(_section("What `make run` produces"))[0].splitlines() if ln.strip()]
    committed = (ROOT / "benchmarks/results/make_run.md").read_text(encoding="utf-8")
    assert shown and all(ln in committed for ln in shown), [ln for ln in shown if ln not in committed]
