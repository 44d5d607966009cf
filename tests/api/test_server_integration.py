"""The real server: uvicorn in a subprocess on a free loopback port with a temporary data directory.

* A plan posted with an inline *predicted* solar profile is fetched back, and again after a restart.
* Crash safety: the server is SIGKILLed while a budget job runs (a second one waits in the queue);
  after the restart every accepted job is there with a consistent status (the running one
  ``interrupted``, the queued one run to completion), the database passes ``PRAGMA integrity_check``,
  no plan is half-written, and the worker processes did not outlive the server.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from datetime import date, timedelta
from pathlib import Path
from typing import Any

import httpx
import pytest

ROOT = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 60.0


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _children(pid: int) -> list[int]:
    """Descendants of ``pid`` (from /proc), so the test can check and clean up what the server started."""
    parent: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        parent[int(entry.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    out: list[int] = []
    frontier = [pid]
    while frontier:
        p = frontier.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        frontier += kids
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


class Server:
    def __init__(self, data_dir: Path, log: Path) -> None:
        self.data_dir = data_dir
        self.log = log
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def start(self) -> None:
        self.port = _free_port()
        env = dict(os.environ)
        env.update({"TRACKKEEPER_DATA_DIR": str(self.data_dir), "TRACKKEEPER_WORKERS": "1",
                    "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)})
        env.pop("TRACKKEEPER_TOKEN", None)
        cmd = [sys.executable, "-m", "api.server", "--host", "127.0.0.1", "--port", str(self.port)]
        with self.log.open("ab") as fh:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < START_TIMEOUT_S:
            if self.proc.poll() is not None:
                pytest.fail(f"server exited with {self.proc.returncode}:\n{self.log.read_text()[-3000:]}")
            try:
                if httpx.get(self.url("/healthz"), timeout=2.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.kill()
        pytest.fail(f"server did not answer /healthz within {START_TIMEOUT_S} s:\n{self.log.read_text()[-3000:]}")

    def stop(self) -> None:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=30)
        self.proc = None

    def kill(self) -> tuple[list[int], list[int]]:
        """SIGKILL the server; ``(children it had, children still alive 10 s later)`` (then killed)."""
        assert self.proc is not None
        kids = _children(self.proc.pid)
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)
        self.proc = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10.0 and any(_alive(k) for k in kids):
            time.sleep(0.2)
        left = [k for k in kids if _alive(k)]
        for k in left:  # our own grandchildren, by pid
            try:
                os.kill(k, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return kids, left

    def cleanup(self) -> None:
        if self.proc is not None:
            self.kill()


@pytest.fixture
def server(tmp_path: Path) -> Any:
    srv = Server(tmp_path / "data", tmp_path / "server.log")
    yield srv
    srv.cleanup()


def _predicted_profile(start: date, n: int) -> dict[str, Any]:
    """A forecast: daily F10.7 with a 27-day solar-rotation wave, daily Ap, flagged predicted."""
    days = [{"date": (start + timedelta(days=k)).isoformat(),
             "f107_sfu": round(140.0 + 30.0 * math.sin(2 * math.pi * k / 27.0), 1), "ap": 10.0 + (k % 5)}
            for k in range(n)]
    return {"kind": "inline", "name": "forecast-2031", "flag": "predicted", "days": days}


def _wait_status(srv: Server, url: str, done: tuple[str, ...], timeout_s: float) -> dict[str, Any]:
    t0 = time.monotonic()
    while True:
        j: dict[str, Any] = httpx.get(srv.url(url), timeout=10.0).json()
        if j["status"] in done or time.monotonic() - t0 > timeout_s:
            return j
        time.sleep(0.2)


def test_plan_with_predicted_profile_persists_across_restart(server: Server) -> None:
    server.start()
    body = {"horizon_days": 40.0, "initial_state": {"kind": "on_reference", "epoch": "2031-06-01T00:00:00Z"},
            "solar_profile": _predicted_profile(date(2031, 6, 1), 45)}
    r = httpx.post(server.url("/v1/plans"), json=body, timeout=120.0, headers={"Idempotency-Key": "first-plan"})
    assert r.status_code == 201, r.text
    plan = r.json()
    assert plan["summary"]["maneuver_count"] >= 1
    sw = plan["provenance"]["space_weather"]
    assert sw["f107"]["predicted"] == sw["n_days"] >= 40  # the days the horizon used, all forecast values
    fetched = httpx.get(server.url(plan["links"]["self"]), timeout=10.0).json()
    assert fetched == plan

    server.stop()  # graceful restart
    server.start()
    again = httpx.get(server.url(plan["links"]["self"]), timeout=10.0)
    assert again.status_code == 200 and again.json() == plan
    page = httpx.get(server.url("/v1/plans"), timeout=10.0).json()
    assert page["total"] == 1 and page["items"][0]["id"] == plan["id"]
    replay = httpx.post(server.url("/v1/plans"), json=body, timeout=120.0, headers={"Idempotency-Key": "first-plan"})
    assert replay.status_code == 201 and replay.json()["id"] == plan["id"]
    assert httpx.get(server.url(plan["links"]["report"]), timeout=30.0).text.count("<img") == 1
    assert httpx.get(server.url(plan["links"]["opm"]), timeout=30.0).text.startswith("CCSDS_OPM_VERS")
    server.stop()


def test_sigkill_while_a_budget_job_runs(server: Server) -> None:
    server.start()
    plan = httpx.post(server.url("/v1/plans"), json={"horizon_days": 20.0}, timeout=120.0)
    assert plan.status_code == 201
    long_body = {"years": 6.0, "scenario": {"horizon_days": 365.25}}
    long = httpx.post(server.url("/v1/budgets"), json=long_body, headers={"Idempotency-Key": "long"}, timeout=30.0)
    short = httpx.post(server.url("/v1/budgets"), json={"years": 0.1, "scenario": {"horizon_days": 36.525}},
                       timeout=30.0)
    assert long.status_code == 202 and short.status_code == 202
    long_id, short_id = long.json()["id"], short.json()["id"]
    running = _wait_status(server, f"/v1/jobs/{long_id}", ("succeeded", "failed"), timeout_s=5.0)
    t0 = time.monotonic()
    while running["status"] != "running" or running["progress"] <= 0.0:  # killed mid-way, after real progress
        assert time.monotonic() - t0 < 60.0, running
        time.sleep(0.2)
        running = httpx.get(server.url(f"/v1/jobs/{long_id}"), timeout=10.0).json()
    assert 0.0 < running["progress"] < 1.0
    assert httpx.get(server.url(f"/v1/jobs/{short_id}"), timeout=10.0).json()["status"] == "queued"

    kids, left = server.kill()
    assert kids, "the server had no worker processes"
    assert left == [], f"worker processes outlived the server: {left}"  # the watchdog ended them

    db = server.data_dir / "trackkeeper.sqlite3"
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    states = dict(con.execute("SELECT id, status FROM jobs").fetchall())
    assert states == {long_id: "running", short_id: "queued"}  # as the crash left them
    con.close()

    server.start()
    after = httpx.get(server.url(f"/v1/jobs/{long_id}"), timeout=10.0).json()
    assert after["status"] == "interrupted" and after["error"]["type"] == "interrupted"
    assert after["progress"] >= running["progress"] and after["finished"] is not None
    done = _wait_status(server, f"/v1/jobs/{short_id}", ("succeeded", "failed", "interrupted"), timeout_s=60.0)
    assert done["status"] == "succeeded", done  # accepted before the crash, run after the restart
    assert done["result"]["total_propellant_kg"] > 0.0
    replay = httpx.post(server.url("/v1/budgets"), json=long_body, headers={"Idempotency-Key": "long"}, timeout=30.0)
    assert replay.json()["id"] == long_id and replay.json()["status"] == "interrupted"
    assert httpx.get(server.url(plan.json()["links"]["self"]), timeout=10.0).status_code == 200

    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    assert con.execute("SELECT COUNT(*) FROM plans").fetchone()[0] == 1
    assert con.execute("SELECT COUNT(*) FROM plans WHERE NOT (json_valid(result) AND json_valid(inputs) "
                       "AND json_valid(provenance))").fetchone()[0] == 0
    assert con.execute("SELECT COUNT(*) FROM jobs WHERE status IN ('running', 'queued')").fetchone()[0] == 0
    con.close()
    server.stop()
