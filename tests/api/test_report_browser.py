"""The HTML report opened in headless Chromium (Debian's `chromium`, installed by .ci/run): the page
renders its drift plot and maneuver table, and the browser logs no console errors."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from api.report import write_report
from api.schemas import PlanRequest
from api.service import plan_local

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-logging=stderr", "--v=0"]


@pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium is not installed (.ci/run installs it)")
def test_report_renders_in_headless_chromium(tmp_path: Path) -> None:
    plan = plan_local(PlanRequest.model_validate({"horizon_days": 40.0, "strategy": "kuga"}))
    page = write_report(plan, tmp_path / "report.html")
    run = subprocess.run(
        [str(CHROMIUM), *FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
         # after load: the DOM as the browser built it, with the decoded size of every image
         "--run-all-compositor-stages-before-draw", "--virtual-time-budget=3000", "--dump-dom",
         page.resolve().as_uri()],
        capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = run.stdout
    assert re.search(r"<img[^>]+src=\"data:image/png;base64,", dom), "drift plot missing"
    assert "<table" in dom and dom.count("<tr") >= 1 + plan.summary.maneuver_count
    console_errors = [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln and ("ERROR" in ln or "Uncaught" in ln)]
    assert console_errors == []
    shot = tmp_path / "shot.png"
    subprocess.run([str(CHROMIUM), *FLAGS, f"--user-data-dir={tmp_path / 'profile2'}", "--window-size=1200,1600",
                    f"--screenshot={shot}", page.resolve().as_uri()], capture_output=True, timeout=120, check=True)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000  # not a blank page
