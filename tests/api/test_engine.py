"""The service on the Dask engine (issue 19): one test per finding of the outside probe, each failing on the
hand-rolled ProcessPoolExecutor service it replaced.

Timing is controlled, never asserted: the strategies below are the real ``kuga`` strategy behind a gate
(a file in a directory named by ``TRACKKEEPER_TEST_GATE_DIR``; the worker processes inherit the variable),
so a test holds a computation for as long as it needs and counts, from marker files, how many computations
started and how many ran to their end. Bounds on waits (``timeout_s``) are liveness limits, not speed
targets; the speed figures are in benchmarks/load.py.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import psutil
import pytest
from fastapi.testclient import TestClient

from analytics.outcome import PlanOutcome
from analytics.plan_path import Registry
from analytics.registry import default_registry
from analytics.strategies import kuga_strategy
from api.schemas import PlanRequest
from api.server import create_app
from api.service import PlanService
from api.settings import Settings
from api.storage import Storage, StorageError

ROOT = Path(__file__).resolve().parents[2]
GATE_ENV = "TRACKKEEPER_TEST_GATE_DIR"
PLUGIN = "tests.api.test_engine"


# --------------------------------------------------------------------------------------------------
# gated strategies (module-level: the workers import them by name)
# --------------------------------------------------------------------------------------------------
def _gate_dir() -> Path:
    return Path(os.environ[GATE_ENV])


def gated_kuga(req: PlanRequest) -> PlanOutcome:
    """``kuga`` after the gate opens (file ``release``); markers ``started-*`` and ``done-*`` count the runs."""
    d = _gate_dir()
    tag = uuid.uuid4().hex
    (d / f"started-{tag}").touch()
    while not (d / "release").exists():
        time.sleep(0.05)
    out = kuga_strategy(req)
    (d / f"done-{tag}").touch()
    return out


def register(registry: Registry) -> None:
    """Plugin entry (TRACKKEEPER_PLUGINS): ``kuga`` and ``milp`` become the gated kuga."""
    registry.register_strategy("kuga", gated_kuga, replace=True)
    registry.register_strategy("milp", gated_kuga, replace=True)


def _gated_registry() -> Registry:
    reg = default_registry()
    register(reg)
    return reg


def _count(d: Path, prefix: str) -> int:
    return sum(1 for p in d.iterdir() if p.name.startswith(prefix))


def _until(cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, f"not within {timeout_s} s: {what}"
        time.sleep(0.1)


@pytest.fixture
def gate(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "gate"
    d.mkdir()
    monkeypatch.setenv(GATE_ENV, str(d))
    return d


def _app(data: Path, **kw: Any) -> Any:
    return create_app(Settings(data_dir=data, **{"workers": 1, **kw}), _gated_registry())


def _job(c: TestClient, url: str, done: tuple[str, ...] = ("succeeded", "failed", "cancelled", "interrupted"),
         timeout_s: float = 90.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while True:
        j: dict[str, Any] = c.get(url).json()
        if j["status"] in done:
            return j
        assert time.monotonic() - t0 < timeout_s, j
        time.sleep(0.1)


# --------------------------------------------------------------------------------------------------
# a real server (python -m api.server) with extra environment
# --------------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Live:
    def __init__(self, data: Path, log: Path, env: dict[str, str]) -> None:
        self.data, self.log, self.extra = data, log, env
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def start(self) -> None:
        self.port = _free_port()
        env = dict(os.environ)
        env.pop("TRACKKEEPER_TOKEN", None)
        env.update({"TRACKKEEPER_DATA_DIR": str(self.data), "TRACKKEEPER_WORKERS": "1",
                    "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
                    **self.extra})
        with self.log.open("ab") as fh:
            self.proc = subprocess.Popen([sys.executable, "-m", "api.server", "--host", "127.0.0.1", "--port",
                                          str(self.port)], cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 90.0:
            assert self.proc.poll() is None, self.log.read_text()[-3000:]
            try:
                if httpx.get(self.url("/healthz"), timeout=2.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        pytest.fail(f"server did not start:\n{self.log.read_text()[-3000:]}")

    def signal(self, sig: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        assert self.proc is not None
        rc = self.proc.wait(timeout=timeout_s)
        self.proc = None
        return rc

    def kill(self) -> None:
        if self.proc is not None:
            pids = [c.pid for c in psutil.Process(self.proc.pid).children(recursive=True)]
            self.proc.kill()
            self.proc.wait(timeout=30)
            self.proc = None
            for pid in pids:  # our own grandchildren, by pid
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass


@pytest.fixture
def live(tmp_path: Path) -> Iterator[Callable[..., Live]]:
    made: list[Live] = []

    def make(**env: str) -> Live:
        srv = Live(tmp_path / "data", tmp_path / "server.log", env)
        made.append(srv)
        return srv

    yield make
    for srv in made:
        srv.kill()


def _rows(db: Path) -> dict[str, tuple[str, int]]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return {r[0]: (r[1], r[2]) for r in con.execute("SELECT id, status, attempts FROM jobs")}
    finally:
        con.close()


def _busy_worker_pid(server_pid: int) -> int:
    """The Dask worker process (a spawned child of the server) using the most CPU over one second."""
    kids = [p for p in psutil.Process(server_pid).children(recursive=True)
            if "spawn_main" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())]
    assert len(kids) >= 2, kids
    before = {p.pid: sum(p.cpu_times()[:2]) for p in kids}
    time.sleep(1.0)
    delta = {p.pid: sum(p.cpu_times()[:2]) - before[p.pid] for p in kids}
    return max(delta, key=lambda pid: delta[pid])


# --------------------------------------------------------------------------------------------------
# finding 1: a dead worker fails nothing but (at most) its own task, which runs again elsewhere
# --------------------------------------------------------------------------------------------------
def test_worker_sigkill_mid_job_loses_nothing(live: Callable[..., Live]) -> None:
    """Issue 19 finding 1: kill -9 of one worker during 3 budgets + 1 comparison + 3 plans failed every job
    of the pool. Now the killed worker's task is rerun by the scheduler on a live worker (Dask's
    allowed-failures), nothing else notices: 0 lost, 0 failed, integrity_check ok."""
    srv = live(TRACKKEEPER_WORKERS="2")
    srv.start()
    budget = {"years": 0.6, "scenario": {"horizon_days": 36.525}}  # 6 periods: a few seconds per job
    jobs = [httpx.post(srv.url("/v1/budgets"), json={**budget, "years": 0.6 - 0.05 * k},
                       timeout=30.0).json()["id"] for k in range(3)]
    jobs.append(httpx.post(srv.url("/v1/comparisons"), json={"scenario": {"horizon_days": 30.0}},
                           timeout=30.0).json()["id"])
    first = jobs[0]
    t0 = time.monotonic()
    while True:  # the first budget running, after real progress
        j = httpx.get(srv.url(f"/v1/jobs/{first}"), timeout=10.0).json()
        if j["status"] == "running" and j["progress"] > 0.0:
            break
        assert time.monotonic() - t0 < 120.0, j
        time.sleep(0.1)
    assert srv.proc is not None
    victim = _busy_worker_pid(srv.proc.pid)  # the one computing the first budget (the other is idle)
    with ThreadPoolExecutor(3) as ex:
        plans = [ex.submit(httpx.post, srv.url("/v1/plans"), json={"horizon_days": 20.0 + k}, timeout=300.0)
                 for k in range(3)]
        time.sleep(0.5)
        os.kill(victim, signal.SIGKILL)
        answers = [p.result() for p in plans]
    assert [a.status_code for a in answers] == [201, 201, 201], [a.text[:300] for a in answers]
    done = {jid: _wait_live(srv, jid) for jid in jobs}
    assert {jid: d["status"] for jid, d in done.items()} == dict.fromkeys(jobs, "succeeded")
    assert done[first]["attempts"] == 2  # started on the killed worker, finished on its restart or the other
    assert all(done[jid]["attempts"] == 1 for jid in jobs[1:])
    assert all(st == "succeeded" for st, _ in _rows(srv.data / "trackkeeper.sqlite3").values())
    srv.signal(signal.SIGTERM)
    srv.wait(60.0)


def _wait_live(srv: Live, job_id: str, timeout_s: float = 300.0) -> dict[str, Any]:
    t0 = time.monotonic()
    while True:
        j: dict[str, Any] = httpx.get(srv.url(f"/v1/jobs/{job_id}"), timeout=10.0).json()
        if j["status"] not in ("queued", "running"):
            return j
        assert time.monotonic() - t0 < timeout_s, j
        time.sleep(0.2)


# --------------------------------------------------------------------------------------------------
# finding 2: a final write that fails (disk full) fails the job with its reason; a plan answers 507
# --------------------------------------------------------------------------------------------------
def _fill_database(st: Storage) -> None:
    """SQLITE_FULL for real: the database may not grow (max_page_count) and its free pages are taken."""
    with st._write_lock:
        c = st._writer
        c.execute("CREATE TABLE IF NOT EXISTS filler (b BLOB)")
        pages = c.execute("PRAGMA page_count").fetchone()[0]
        c.execute(f"PRAGMA max_page_count = {pages + 2}")
        try:
            for _ in range(100_000):
                c.execute("INSERT INTO filler VALUES (zeroblob(1000))")
        except sqlite3.OperationalError as exc:
            assert "full" in str(exc)


def _unfill_database(st: Storage) -> None:
    with st._write_lock:
        st._writer.execute("DROP TABLE filler")
        st._writer.execute("PRAGMA max_page_count = 1073741823")


def test_full_disk_fails_the_job_with_its_reason_and_a_plan_is_507(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 2: the completion callback caught StorageError but not sqlite3.OperationalError, so a
    job whose final write failed stayed `running` for ever and a full disk answered 500."""
    with TestClient(_app(tmp_path / "data")) as c:
        svc: PlanService = c.app.state.service  # type: ignore[attr-defined]
        body = {"years": 0.1, "scenario": {"horizon_days": 2.0}}  # 19 periods: a result larger than a page
        job = c.post("/v1/budgets", json=body).json()
        _until(lambda: _count(gate, "started-") == 1, 60.0, "the budget started")
        _fill_database(svc.storage)
        (gate / "release").touch()
        r = c.post("/v1/plans", json={"horizon_days": 3.0})
        assert r.status_code == 507 and r.json()["error"] == "insufficient_storage", r.text
        assert "full" in r.json()["message"]
        _until(lambda: _count(gate, "done-") >= 20, 90.0, "the budget's 19 periods and the plan ended")
        time.sleep(1.0)  # the final write is refused now; the outcome waits in memory
        _unfill_database(svc.storage)
        done = _job(c, job["links"]["self"])
        assert done["status"] == "failed" and done["error"]["type"] == "storage_full", done
        assert done["result"] is None and "could not be stored" in done["error"]["message"]
        assert c.get("/v1/plans").json()["total"] == 0  # nothing half-written
        assert svc.storage.integrity_check() == "ok"


# --------------------------------------------------------------------------------------------------
# finding 3: one computation per Idempotency-Key, a different body refused before any work
# --------------------------------------------------------------------------------------------------
def test_concurrent_same_key_posts_run_one_computation(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 3: 20 concurrent POSTs with one Idempotency-Key each ran the whole plan (the key was
    claimed only when the plan was stored) and a different body got 422 only after its computation."""
    with TestClient(_app(tmp_path / "data", workers=2)) as c:
        h = {"Idempotency-Key": "same-key"}
        body = {"horizon_days": 4.0}
        with ThreadPoolExecutor(20) as ex:
            futs = [ex.submit(c.post, "/v1/plans", json=body, headers=h) for _ in range(20)]
            _until(lambda: _count(gate, "started-") == 1, 60.0, "the first computation started")
            time.sleep(1.0)  # every other request has arrived and waits for that one
            other = c.post("/v1/plans", json={"horizon_days": 5.0}, headers=h)  # gate still closed
            assert other.status_code == 422 and other.json()["detail"][0]["type"] == "idempotency_key_reused"
            (gate / "release").touch()
            answers = [f.result() for f in futs]
        assert [a.status_code for a in answers] == [201] * 20
        assert len({a.json()["id"] for a in answers}) == 1
        assert sum(a.headers.get("Idempotent-Replayed") == "true" for a in answers) == 19
        assert _count(gate, "started-") == 1 and _count(gate, "done-") == 1  # one computation in all
        assert c.get("/v1/plans").json()["total"] == 1


# --------------------------------------------------------------------------------------------------
# finding 4: bounded queue per kind (429 + Retry-After), cancellation, plans not behind the job backlog
# --------------------------------------------------------------------------------------------------
def test_bounded_queue_cancel_and_plans_ahead_of_jobs(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 4: the queue was unbounded (3,000 15-year budgets accepted), shared FIFO with the
    plans (a 10-day plan got no answer) and nothing could be cancelled."""
    reg = _gated_registry()
    reg.register_strategy("kuga", kuga_strategy, replace=True)  # plans ungated; budgets use the gated milp
    app = create_app(Settings(data_dir=tmp_path / "data", workers=2, max_queued_jobs=2, retry_after_s=7), reg)
    with TestClient(app) as c:
        body = {"years": 0.05, "scenario": {"horizon_days": 10.0, "strategy": "milp"}}
        a = c.post("/v1/budgets", json=body).json()
        b = c.post("/v1/budgets", json={**body, "years": 0.04}).json()
        full = c.post("/v1/budgets", json={**body, "years": 0.03})
        assert full.status_code == 429 and full.headers["Retry-After"] == "7", full.text
        assert full.json()["error"] == "queue_full" and "max_queued_jobs = 2" in full.json()["message"]
        _until(lambda: c.get(a["links"]["self"]).json()["status"] == "running", 60.0, "job a running")
        assert c.get(b["links"]["self"]).json()["status"] == "queued"  # one job slot: a worker kept for plans
        plan = c.post("/v1/plans", json={"horizon_days": 10.0})  # answered while the job holds a worker
        assert plan.status_code == 201, plan.text

        cb = c.delete(b["links"]["self"])  # queued: never runs
        assert cb.status_code == 200 and cb.json()["status"] == "cancelled"
        ca = c.delete(a["links"]["self"])  # running: stopped (its worker is restarted)
        assert ca.status_code == 200 and ca.json()["status"] == "cancelled"
        assert c.delete(a["links"]["self"]).status_code == 409
        assert c.delete("/v1/jobs/job_nope").status_code == 404
        time.sleep(3.0)  # the worker restart (in the background) has ended the computation
        (gate / "release").touch()
        time.sleep(3.0)
        assert _count(gate, "started-") == 1 and _count(gate, "done-") == 0  # a stopped, b never started
        d = c.post("/v1/budgets", json={**body, "years": 0.03})  # room again
        assert d.status_code == 202
        assert _job(c, d.json()["links"]["self"])["status"] == "succeeded"
        assert c.get(a["links"]["self"]).json()["status"] == "cancelled"  # the late outcome never overwrites


# --------------------------------------------------------------------------------------------------
# finding 5: health and reads never wait behind plans
# --------------------------------------------------------------------------------------------------
def test_health_and_reads_answer_with_plans_in_flight(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 5: with 80 plan POSTs in flight /healthz waited 25 s or timed out: the plans held every
    thread of the pool the reads needed. 45 blocked plans (more than the 40 threads anyio lends by default)."""
    with TestClient(_app(tmp_path / "data", max_queued_jobs=60)) as c:
        svc: PlanService = c.app.state.service  # type: ignore[attr-defined]
        with ThreadPoolExecutor(45) as ex:
            futs = [ex.submit(c.post, "/v1/plans", json={"horizon_days": 1.0 + 0.01 * k}) for k in range(45)]
            _until(lambda: svc.gate.in_flight() == 45, 60.0, "45 plans in flight")
            with ThreadPoolExecutor(2) as reads:
                health = reads.submit(c.get, "/healthz")
                page = reads.submit(c.get, "/v1/plans")
                assert health.result(timeout=30.0).status_code == 200  # liveness bound, not a speed target
                assert page.result(timeout=30.0).status_code == 200
            assert _count(gate, "done-") == 0  # they answered while every plan was still waiting
            (gate / "release").touch()
            assert [f.result().status_code for f in futs] == [201] * 45


# --------------------------------------------------------------------------------------------------
# findings 5 and 6: a plan past its timeout, or whose client left, is stopped
# --------------------------------------------------------------------------------------------------
def test_plan_timeout_stops_the_computation(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 6: TRACKKEEPER_PLAN_TIMEOUT_S answered 503 but the worker computed on, so the next
    request timed out too."""
    # 15 s: the gated plan must have started in its worker (at nice +10, slow to be scheduled on a busy machine)
    with TestClient(_app(tmp_path / "data", plan_timeout_s=15.0)) as c:
        r = c.post("/v1/plans", json={"horizon_days": 3.0})
        assert r.status_code == 503 and "plan_timeout_s" in r.json()["message"]
        time.sleep(3.0)  # the worker restart (in the background) has ended the computation
        (gate / "release").touch()
        time.sleep(3.0)
        assert _count(gate, "started-") == 1 and _count(gate, "done-") == 0  # stopped, never finished
        r2 = c.post("/v1/plans", json={"horizon_days": 3.0})  # the restarted worker takes the next plan
        assert r2.status_code == 201, r2.text


def test_client_disconnect_stops_the_plan(live: Callable[..., Live], tmp_path: Path) -> None:
    """Issue 19 finding 5: work continued after the client disconnected."""
    g = tmp_path / "gate"
    g.mkdir()
    srv = live(TRACKKEEPER_PLUGINS=json.dumps([PLUGIN]), **{GATE_ENV: str(g)})
    srv.start()
    body = json.dumps({"horizon_days": 3.0}).encode()
    # a raw connection the client closes once the plan computes (a client timeout could fire during admission,
    # before the plan was sent to a worker: the server then never starts it, see the next test)
    sock = socket.create_connection(("127.0.0.1", srv.port))
    sock.sendall(b"POST /v1/plans HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                 b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body)
    _until(lambda: _count(g, "started-") == 1, 60.0, "the plan started")
    sock.close()  # the client leaves
    time.sleep(3.0)
    (g / "release").touch()
    time.sleep(3.0)
    assert _count(g, "done-") == 0
    srv.signal(signal.SIGTERM)
    srv.wait(60.0)


def test_client_gone_during_admission_starts_no_plan(tmp_path: Path, gate: Path) -> None:
    """A client that left while its plan was admitted (the admission process can take seconds when cold): the plan
    is not sent to a worker. Before, it was submitted and cancelled at once, and a task cancelled as it started
    ran to its end (the disconnect test above failed that way with the admission process)."""
    import threading

    from analytics.schema import PlanRequest
    from api.jobs import ClientGone

    with TestClient(_app(tmp_path / "data")) as c:
        svc = c.app.state.service  # type: ignore[attr-defined]
        gone = threading.Event()
        gone.set()
        with pytest.raises(ClientGone):
            svc.create_plan(PlanRequest.model_validate({"horizon_days": 3.0}), None, gone)
        (gate / "release").touch()
        time.sleep(3.0)
        assert _count(gate, "started-") == 0 and _count(gate, "done-") == 0
        assert c.get("/v1/plans").json()["total"] == 0  # nothing stored


# --------------------------------------------------------------------------------------------------
# finding 7 (and the tiny-years part of 10): admission checks before any work
# --------------------------------------------------------------------------------------------------
_RAAN0 = {"kind": "elements", "epoch": "2001-01-01T00:00:00Z", "semi_major_axis_m": 7148865.0,
          "eccentricity": 0.0011, "inclination_deg": 98.504, "raan_deg": 0.0, "arg_of_perigee_deg": 90.0,
          "mean_anomaly_deg": 0.0}


def test_bad_cases_rejected_before_any_work(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 7: a CelesTrak profile past 2041-10-01, an elements state with RAAN 0, galski with a
    0.05-day horizon and nlp with ``fuel_budget_kg`` 0 were accepted with 202 (or 422 after 15 s of work) and
    failed in the worker, leaving a stored failed job; ``years: 5e-324`` was a job that succeeded with 0
    periods. The gate stays closed: a request that reached a worker would hang."""
    with TestClient(_app(tmp_path / "data")) as c:
        past = {"horizon_days": 30.0, "initial_state": {"kind": "on_reference", "epoch": "2041-09-20T00:00:00Z"},
                "solar_profile": {"kind": "celestrak", "start": "2041-09-20", "end": "2041-12-31"}}
        cases = [("/v1/budgets", {"years": 0.2, "scenario": past}, "2041-10-01"),
                 ("/v1/comparisons", {"scenario": {"horizon_days": 10.0, "initial_state": _RAAN0}}, "raan"),
                 ("/v1/budgets", {"years": 0.2, "scenario": {"horizon_days": 10.0, "initial_state": _RAAN0}}, "raan"),
                 ("/v1/plans", {"horizon_days": 10.0, "initial_state": _RAAN0}, "raan"),
                 ("/v1/plans", past, "2041-10-01"),
                 ("/v1/budgets", {"years": 5e-324}, "years"),
                 ("/v1/plans", {"strategy": "galski", "horizon_days": 0.05}, "galski"),
                 ("/v1/budgets", {"years": 0.2, "scenario": {"strategy": "galski", "horizon_days": 0.05}}, "galski"),
                 ("/v1/plans", {"strategy": "nlp", "horizon_days": 10.0, "fuel_budget_kg": 0}, "fuel_budget_kg"),
                 ("/v1/comparisons", {"scenario": {"horizon_days": 10.0, "fuel_budget_kg": 0}}, "fuel_budget_kg")]
        for url, body, word in cases:
            r = c.post(url, content=json.dumps(body), headers={"Content-Type": "application/json"})
            assert r.status_code == 422, (url, r.text)
            assert word in r.json()["message"], r.json()
        assert _count(gate, "started-") == 0
        con = sqlite3.connect(tmp_path / "data" / "trackkeeper.sqlite3")
        assert con.execute("SELECT COUNT(*) FROM jobs").fetchone()[0] == 0  # nothing stored
        con.close()


# --------------------------------------------------------------------------------------------------
# finding 8: graceful shutdown hands work back, never leaves `running` rows
# --------------------------------------------------------------------------------------------------
def test_sigterm_hands_back_work_and_never_leaves_running_rows(live: Callable[..., Live], tmp_path: Path) -> None:
    """Issue 19 finding 8: SIGTERM marked never-started queued jobs `interrupted`, did not finish within 60 s
    with a plan waiting, and a following SIGINT left jobs `running` in the database."""
    g = tmp_path / "gate"
    g.mkdir()
    srv = live(TRACKKEEPER_PLUGINS=json.dumps([PLUGIN]), TRACKKEEPER_SHUTDOWN_GRACE_S="2", **{GATE_ENV: str(g)})
    db = srv.data / "trackkeeper.sqlite3"
    srv.start()
    body = {"years": 0.05, "scenario": {"horizon_days": 10.0}}
    a = httpx.post(srv.url("/v1/budgets"), json=body, timeout=30.0).json()["id"]
    b = httpx.post(srv.url("/v1/budgets"), json={**body, "years": 0.04}, timeout=30.0).json()["id"]
    _until(lambda: httpx.get(srv.url(f"/v1/jobs/{a}"), timeout=10.0).json()["status"] == "running", 60.0, "a runs")
    with ThreadPoolExecutor(1) as ex:
        plan = ex.submit(httpx.post, srv.url("/v1/plans"), json={"horizon_days": 3.0}, timeout=120.0)
        time.sleep(1.0)
        srv.signal(signal.SIGTERM)
        srv.wait(45.0)  # liveness bound: grace 2 s, then the plan is stopped and the job handed back
        answer = plan.result()
    assert answer.status_code == 503 and answer.headers.get("Retry-After"), answer.text
    assert _rows(db) == {a: ("queued", 1), b: ("queued", 0)}  # handed back / never started: nothing interrupted

    (g / "release").touch()
    srv.start()
    assert _wait_live(srv, a)["status"] == "succeeded" and _wait_live(srv, b)["status"] == "succeeded"
    (g / "release").unlink()
    c = httpx.post(srv.url("/v1/budgets"), json={**body, "years": 0.03}, timeout=30.0).json()["id"]
    _until(lambda: httpx.get(srv.url(f"/v1/jobs/{c}"), timeout=10.0).json()["status"] == "running", 60.0, "c runs")
    srv.signal(signal.SIGTERM)
    time.sleep(0.3)
    srv.signal(signal.SIGINT)  # forced exit: the lifespan shutdown is skipped, the exit handler books it
    srv.wait(45.0)
    rows = _rows(db)
    assert rows[c][0] == "queued" and "running" not in {st for st, _ in rows.values()}, rows


# --------------------------------------------------------------------------------------------------
# finding 10: epochs only ISO-8601 with an offset; OPTIONS and HEAD
# --------------------------------------------------------------------------------------------------
def test_epochs_are_iso_text_with_offset_and_methods_answered(tmp_path: Path, gate: Path) -> None:
    """Issue 19 finding 10: ``"epoch": 0`` and ``"1000000000"`` were read as Unix times; ``OPTIONS /v1/plans``
    answered ``Allow: POST`` though GET exists; HEAD was 405."""
    with TestClient(_app(tmp_path / "data")) as c:
        for bad in (0, 1000000000, "1000000000", "2001-01-01T00:00:00", "2001-01-01", 1.5e9):
            r = c.post("/v1/plans", json={"initial_state": {"kind": "on_reference", "epoch": bad}})
            assert r.status_code == 422, (bad, r.text)
            item = r.json()["detail"][0]
            assert item["field"] == "initial_state.epoch" and "offset" in item["allowed"], item
        state = {"kind": "on_reference", "epoch": "2001-01-01T03:00:00+03:00"}
        ok = PlanRequest.model_validate({"initial_state": state})
        assert ok.epoch.isoformat() == "2001-01-01T00:00:00+00:00"
        assert _count(gate, "started-") == 0

        o = c.options("/v1/plans")
        assert o.status_code == 204 and o.headers["Allow"] == "GET, HEAD, OPTIONS, POST"
        assert c.options("/v1/jobs/job_x").headers["Allow"] == "DELETE, GET, HEAD, OPTIONS"
        assert c.options("/nowhere").status_code == 404
        h = c.head("/v1/plans")
        assert h.status_code == 200 and h.content == b"" and h.headers["content-type"] == "application/json"
        assert c.head("/healthz").status_code == 200
        assert c.head("/v1/plans/pln_nope").status_code == 404
        put = c.put("/v1/plans", json={})
        assert put.status_code == 405 and put.headers["Allow"] == "GET, HEAD, OPTIONS, POST"


# --------------------------------------------------------------------------------------------------
# finding 11: a partial request does not hold a connection
# --------------------------------------------------------------------------------------------------
def test_partial_requests_time_out(live: Callable[..., Live]) -> None:
    """Issue 19 finding 11: no header/body read timeout; a partial request held a connection >= 40 s."""
    srv = live(TRACKKEEPER_HEADER_TIMEOUT_S="1", TRACKKEEPER_BODY_TIMEOUT_S="1")
    srv.start()
    with socket.create_connection(("127.0.0.1", srv.port), timeout=15.0) as s:  # the head never completes
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        t0 = time.monotonic()
        assert s.recv(1024) == b""  # closed by the server
        assert time.monotonic() - t0 < 10.0
    with socket.create_connection(("127.0.0.1", srv.port), timeout=15.0) as s:  # the body never completes
        s.sendall(b"POST /v1/plans HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 100\r\n\r\n{\"horizon")
        reply = s.recv(4096)
        assert reply.startswith(b"HTTP/1.1 408"), reply
    assert httpx.get(srv.url("/healthz"), timeout=10.0).status_code == 200
    srv.signal(signal.SIGTERM)
    srv.wait(60.0)


# --------------------------------------------------------------------------------------------------
# finding 12: an unusable data directory is one line naming the path
# --------------------------------------------------------------------------------------------------
def test_unusable_data_dir_is_one_line(tmp_path: Path) -> None:
    """Issue 19 finding 12: a bad data directory at start ended in a 40-line traceback."""
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("x")
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "trackkeeper.sqlite3").write_bytes(b"this is not an SQLite database" * 100)
    for d in (not_a_dir / "sub", garbage):
        with pytest.raises(StorageError, match=str(d)):
            Storage(d)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "TRACKKEEPER_DATA_DIR": str(d)}
        p = subprocess.run([sys.executable, "-m", "api.server", "--port", str(_free_port())], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=60)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert p.returncode == 2 and len(lines) == 1 and str(d) in lines[0], p.stderr


def _no_file_growth() -> None:  # preexec_fn: every write that grows a file fails with EFBIG (a full disk)
    import resource

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))


def test_full_data_dir_at_start_is_one_line(tmp_path: Path) -> None:
    """Issue 19 finding 12, the full disk: no file may grow (RLIMIT_FSIZE 0, the kernel's EFBIG as a full
    disk would answer ENOSPC), so the new database cannot be written; one line naming it, exit 2."""
    d = tmp_path / "full"
    d.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TRACKKEEPER_DATA_DIR": str(d), "PYTHONDONTWRITEBYTECODE": "1"}
    p = subprocess.run([sys.executable, "-m", "api.server", "--port", str(_free_port())], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=60, preexec_fn=_no_file_growth)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert str(d / "trackkeeper.sqlite3") in lines[0] and "cannot be opened for writing" in lines[0], lines


def _chattr(flag: str, *paths: Path) -> bool:
    import shutil

    exe = shutil.which("chattr")
    return exe is not None and subprocess.run([exe, flag, *map(str, paths)], capture_output=True).returncode == 0


def test_read_only_data_dir_at_start_is_one_line(tmp_path: Path) -> None:
    """Issue 19 finding 12, the read-only data directory: made immutable (``chattr +i``: refused even to root,
    which file modes are not), empty and with an existing database; one line naming the path, exit 2."""
    empty, used = tmp_path / "empty", tmp_path / "used"
    empty.mkdir()
    Storage(used).close()
    if not _chattr("+i", empty, used, *used.iterdir()):
        pytest.skip("chattr +i is not available on this file system")
    try:
        for d in (empty, used):
            env = {**os.environ, "PYTHONPATH": str(ROOT), "TRACKKEEPER_DATA_DIR": str(d),
                   "PYTHONDONTWRITEBYTECODE": "1"}
            p = subprocess.run([sys.executable, "-m", "api.server", "--port", str(_free_port())], cwd=ROOT, env=env,
                               capture_output=True, text=True, timeout=60)
            lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
            assert p.returncode == 2 and len(lines) == 1 and str(d) in lines[0], (d, p.stderr)
    finally:
        _chattr("-i", empty, used, *used.iterdir())


def test_storage_migrates_a_version_1_database(tmp_path: Path) -> None:
    """The jobs table of schema 1 (no 'cancelled' status) is rebuilt with its rows."""
    con = sqlite3.connect(tmp_path / "trackkeeper.sqlite3")
    con.executescript("""
        CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
        INSERT INTO meta VALUES ('schema_version', '1');
        CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, kind TEXT NOT NULL,
            status TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'interrupted')),
            progress REAL NOT NULL DEFAULT 0, message TEXT NOT NULL DEFAULT '', inputs TEXT NOT NULL,
            result TEXT, error TEXT, attempts INTEGER NOT NULL DEFAULT 0, created TEXT NOT NULL, started TEXT,
            finished TEXT, updated TEXT NOT NULL);
        INSERT INTO jobs (id, kind, status, inputs, created, updated) VALUES ('job_old', 'budget', 'queued', '{}',
            '2026-01-01T00:00:00+00:00', '2026-01-01T00:00:00+00:00');
    """)
    con.close()
    s = Storage(tmp_path)
    assert s.finish_job("job_old", "cancelled", None, {"type": "cancelled", "message": "x"}, "cancelled")
    row = s.get_job("job_old")
    assert row is not None and row.status == "cancelled"
    s.close()


# --------------------------------------------------------------------------------------------------
# an existing Dask cluster (TRACKKEEPER_SCHEDULER)
# --------------------------------------------------------------------------------------------------
def test_service_on_an_existing_scheduler(tmp_path: Path) -> None:
    """``scheduler = tcp://...``: plans and jobs run on that cluster's workers; the service leaves it running."""
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address="127.0.0.1:0",
                                  host="127.0.0.1") as cluster:
        app = create_app(Settings(data_dir=tmp_path / "data", scheduler=cluster.scheduler_address))
        with TestClient(app) as c:
            assert c.post("/v1/plans", json={"horizon_days": 5.0}).status_code == 201
            job = c.post("/v1/budgets", json={"years": 0.03, "scenario": {"horizon_days": 5.0}}).json()
            done = _job(c, job["links"]["self"])
            assert done["status"] == "succeeded" and done["attempts"] == 1, done
        with distributed.Client(cluster) as client:  # still serving after the service stopped
            assert client.submit(sum, [1, 2], pure=False).result() == 3
    with pytest.raises(Exception, match="scheduler"):
        Settings(data_dir=tmp_path, scheduler="http://nowhere:1")


def _own_niceness() -> int:
    return os.getpriority(os.PRIO_PROCESS, 0)


def test_embedded_workers_compute_below_the_event_loop() -> None:
    """Issue 19: /healthz waited behind the plans on a 2-core machine. The embedded workers run at
    WORKER_NICE more niceness than the server (the kernel then schedules the event loop first); checked
    through the workers' own getpriority, not the plugin's code."""
    from api.jobs import WORKER_NICE, Engine

    eng = Engine(1, None, 0, lambda _event: None)
    try:
        mine = _own_niceness()
        seen = eng.client.run(_own_niceness)
        assert seen and all(v == min(19, mine + WORKER_NICE) for v in seen.values()), (mine, seen)
    finally:
        eng.close()


# --------------------------------------------------------------------------------------------------
# finding 5, the server process: admission's case checks run in admission processes
# --------------------------------------------------------------------------------------------------
def test_case_checks_run_outside_the_server_process(tmp_path: Path, gate: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 19 finding 5, measured again with the Dask engine: /healthz p99 ~200 ms under an 80-plan burst,
    the server's GIL held by 80 admissions (``build_case`` propagates the initial state, ~40 ms of CPU each;
    benchmarks/load.py). The checks now run in an admission process: ``build_case`` replaced in *this*
    process is never called, yet the RAAN-0 state is still refused with the real check's message; a full
    job queue is 429 before any check (the 3,000-budget backlog phase). The gate stays closed."""
    import analytics.case
    import api.service

    calls: list[str] = []

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append("build_case")
        raise AssertionError("build_case ran in the server process")

    monkeypatch.setattr(analytics.case, "build_case", spy)
    monkeypatch.setattr(api.service, "build_case", spy, raising=False)  # where the former service called it
    with TestClient(_app(tmp_path / "data", max_queued_jobs=1)) as c:
        r = c.post("/v1/plans", json={"horizon_days": 10.0, "initial_state": _RAAN0})
        assert r.status_code == 422 and "raan" in r.json()["message"], r.text
        first = c.post("/v1/budgets", json={"years": 0.05, "scenario": {"horizon_days": 10.0}})
        assert first.status_code == 202, first.text
        full = c.post("/v1/budgets", json={"years": 0.2, "scenario": {"horizon_days": 10.0, "initial_state": _RAAN0}})
        assert full.status_code == 429 and full.json()["error"] == "queue_full", full.text
        assert c.get("/healthz").status_code == 200
    assert calls == []


def test_admission_process_death_is_survived() -> None:
    """A dead admission process (OOM, kill -9) breaks its pool; the next check gets a new pool and the same
    verdict as ``analytics.case.build_case`` run here (the authority: the worker builds the case with it)."""
    from analytics.case import build_case
    from api.jobs import Admission
    from models.errors import InputError

    bad = PlanRequest.model_validate({"horizon_days": 10.0, "initial_state": _RAAN0})
    with pytest.raises(InputError) as here:
        build_case(bad, with_profile=False)
    adm = Admission(1)
    try:
        pid = adm.run(os.getpid)
        assert pid != os.getpid()
        os.kill(pid, signal.SIGKILL)
        time.sleep(0.5)
        with pytest.raises(InputError) as there:
            adm.check(bad, 10.0)
        assert str(there.value) == str(here.value)
        assert adm.run(os.getpid) not in (pid, os.getpid())  # a new process
        adm.check(PlanRequest.model_validate({"horizon_days": 10.0}), 10.0)  # a good case passes
    finally:
        adm.close()
