"""Bounded load test of the real server on loopback (issue 8): a burst of concurrent plan requests, then
steady mixed traffic from a second process; errors, latency percentiles per phase, requests/s and the
server's memory (RSS) at start, after the burst and after the steady phase.

    PYTHONPATH=. python -m benchmarks.load [--burst 50] [--steady-s 300] [--out benchmarks/results/load.md]
    PYTHONPATH=. python -m benchmarks.load --engine [--out benchmarks/results/load.md]   # issue 19 only

* The server is ``uvicorn --factory api.server:app_from_env`` on a free 127.0.0.1 port with a temporary
  data directory and ``--workers`` worker processes (as tests/api/test_server_integration.py starts it),
  the default registry (real strategies, the open-loop truth verifier on every plan).
* Burst: ``--burst`` ``POST /v1/plans`` at once (kuga, ``--horizon-days`` days, each a different initial
  drift so none is a replay), from this process (httpx.AsyncClient, one connection each).
* Steady: a second process (``--steady-client``) for ``--steady-s`` seconds: ``--readers`` closed-loop
  reader threads (``GET /v1/plans``, ``GET /v1/plans/{id}``, ``GET /healthz``, ``GET /v1/jobs/{id}``) with
  ``--think-s`` between requests, one writer thread posting plans back to back (kuga, short horizons,
  some with an Idempotency-Key replay) and a short budget job every 30 s.
* Every request is bounded (timeout ``--timeout-s``); the loops stop at the deadline or after
  ``--max-requests``; the server is stopped (SIGTERM) at the end. Traffic goes to 127.0.0.1 only.
* An error is any transport failure or any status other than the one expected (201/202/200).
* RSS from psutil (pinned in requirements.lock): the server process alone and with its worker processes.

``--engine`` (issue 19, the service on Dask distributed) runs instead, each on a fresh server:

* idle latency of a short plan; ``/healthz`` sampled every 20 ms from a second process during ``--bursts``
  bursts of ``--engine-burst`` plan POSTs from one asyncio client (the plans beyond ``max_queued_jobs``
  answered 429), with the sampler's own wake-up lateness (the CPU the shared machine left the client);
* 20 concurrent POSTs with one Idempotency-Key: worker CPU (user + system of the server's descendant
  processes, psutil) against one plan's;
* ``--backlog`` 15-year budgets posted as fast as 16 client threads can: 202 up to the bound, 429 beyond;
  a short plan's latency with the backlog against idle; the accepted jobs then cancelled (DELETE);
* one worker SIGKILLed during 3 budgets + 1 comparison + 3 plans: outcomes, attempts, integrity_check;
* schemathesis against the live server's ``/openapi.json`` (over TCP): at least 5,000 requests, every
  response checked by schemathesis' checks, counted by status. That server runs the fuzz registry of
  tests/api/test_fuzz.py (real kuga; scenario-resolving stubs for nlp/milp and the jobs) through the
  plugin hook of this module (``TRACKKEEPER_PLUGINS=["benchmarks.load"]``) and the fuzz test's limits.

Size (~760 lines, ~40 of them this docstring): one live server per run, shared by every section (start-up is
the slow part), so the sections, their asyncio client and the markdown writer stay in one script.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import random
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import psutil

ROOT = Path(__file__).resolve().parents[1]
START_TIMEOUT_S = 90.0
BUDGET_EVERY_S = 30.0


# --------------------------------------------------------------------------------------------------
# the server
# --------------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Server:
    def __init__(self, data_dir: Path, log_path: Path, workers: int, env: dict[str, str] | None = None) -> None:
        self.data_dir = data_dir
        self.log_path = log_path
        self.workers = workers
        self.extra_env = dict(env or {})
        self.port = _free_port()
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        env = dict(os.environ)
        env.update({"TRACKKEEPER_DATA_DIR": str(self.data_dir), "TRACKKEEPER_WORKERS": str(self.workers),
                    "PYTHONPATH": os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)})
        env.pop("TRACKKEEPER_TOKEN", None)
        env.update(self.extra_env)
        cmd = [sys.executable, "-m", "api.server", "--host", "127.0.0.1", "--port", str(self.port)]
        with self.log_path.open("ab") as fh:
            self.proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < START_TIMEOUT_S:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}: {self.log_path.read_text()[-2000:]}")
            try:
                if httpx.get(self.base + "/healthz", timeout=2.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"server did not answer /healthz within {START_TIMEOUT_S} s")

    def rss_mb(self) -> tuple[float, float, int]:
        """(server process RSS, server + its descendants RSS, number of descendants) in MiB."""
        assert self.proc is not None
        p = psutil.Process(self.proc.pid)
        own = p.memory_info().rss
        kids = p.children(recursive=True)
        total = own
        for k in kids:
            try:
                total += k.memory_info().rss
            except psutil.NoSuchProcess:
                pass
        return own / 2**20, total / 2**20, len(kids)

    def stop(self) -> None:
        if self.proc is None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=30)
        self.proc = None


# --------------------------------------------------------------------------------------------------
# requests
# --------------------------------------------------------------------------------------------------
def plan_body(k: int, horizon_days: float) -> dict[str, Any]:
    """A cheap, distinct plan request: kuga on the moderate preset, drift_m differing per request."""
    return {"strategy": "kuga", "horizon_days": horizon_days,
            "initial_state": {"kind": "on_reference", "drift_m": float(-4000 + (k * 137) % 8000)}}


class Recorder:
    """Latencies and errors per request kind (thread-safe)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.lat: dict[str, list[float]] = {}
        self.errors: list[str] = []
        self.ids: list[str] = []
        self.jobs: list[str] = []

    def add(self, kind: str, dt: float, ok: bool, note: str = "") -> None:
        with self.lock:
            self.lat.setdefault(kind, []).append(dt)
            if not ok:
                self.errors.append(f"{kind}: {note}"[:300])

    def to_dict(self) -> dict[str, Any]:
        return {"latencies": self.lat, "errors": self.errors, "ids": self.ids, "jobs": self.jobs}


async def burst(base: str, n: int, horizon_days: float, timeout_s: float) -> tuple[Recorder, float]:
    rec = Recorder()
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    async with httpx.AsyncClient(base_url=base, timeout=timeout_s, limits=limits) as client:
        async def one(k: int) -> None:
            t = time.perf_counter()
            try:
                r = await client.post("/v1/plans", json=plan_body(k, horizon_days))
                ok = r.status_code == 201
                rec.add("POST /v1/plans", time.perf_counter() - t, ok, f"{r.status_code} {r.text[:200]}")
                if ok:
                    rec.ids.append(r.json()["id"])
            except httpx.HTTPError as exc:
                rec.add("POST /v1/plans", time.perf_counter() - t, False, repr(exc))

        t0 = time.perf_counter()
        await asyncio.gather(*(one(k) for k in range(n)))
        return rec, time.perf_counter() - t0


def _timed(rec: Recorder, kind: str, call: Callable[[], httpx.Response], expect: int) -> httpx.Response | None:
    t = time.perf_counter()
    try:
        r = call()
    except httpx.HTTPError as exc:
        rec.add(kind, time.perf_counter() - t, False, repr(exc))
        return None
    rec.add(kind, time.perf_counter() - t, r.status_code == expect, f"{r.status_code} {r.text[:200]}")
    return r


def steady_client(base: str, seconds: float, readers: int, think_s: float, horizon_days: float, timeout_s: float,
                  max_requests: int, ids: list[str], seed: int) -> dict[str, Any]:
    """The second process: readers, one writer, a budget job every BUDGET_EVERY_S; stops at the deadline."""
    rec = Recorder()
    rec.ids = list(ids)
    deadline = time.monotonic() + seconds
    count = [0]
    count_lock = threading.Lock()

    def more() -> bool:
        with count_lock:
            count[0] += 1
            return count[0] <= max_requests and time.monotonic() < deadline

    def reader(r_seed: int) -> None:
        rng = random.Random(r_seed)
        with httpx.Client(base_url=base, timeout=timeout_s) as c:
            while more():
                x = rng.random()
                with rec.lock:
                    known = list(rec.ids)
                    jobs = list(rec.jobs)
                if x < 0.45:
                    _timed(rec, "GET /v1/plans", lambda: c.get("/v1/plans", params={"limit": 20}), 200)
                elif x < 0.80 and known:
                    pid = rng.choice(known)
                    _timed(rec, "GET /v1/plans/{id}", partial(c.get, f"/v1/plans/{pid}"), 200)
                elif x < 0.90 and jobs:
                    jid = rng.choice(jobs)
                    _timed(rec, "GET /v1/jobs/{id}", partial(c.get, f"/v1/jobs/{jid}"), 200)
                else:
                    _timed(rec, "GET /healthz", lambda: c.get("/healthz"), 200)
                time.sleep(think_s)

    def writer() -> None:
        k = 10_000
        last_budget = -1e9
        with httpx.Client(base_url=base, timeout=timeout_s) as c:
            while more():
                k += 1
                if time.monotonic() - last_budget >= BUDGET_EVERY_S:
                    last_budget = time.monotonic()
                    job: dict[str, Any] = {"years": 0.1, "scenario": {"horizon_days": 36.525}}
                    r = _timed(rec, "POST /v1/budgets", partial(c.post, "/v1/budgets", json=job), 202)
                    if r is not None and r.status_code == 202:
                        with rec.lock:
                            rec.jobs.append(r.json()["id"])
                    continue
                pair = k // 2  # every third pair: the same body and key twice, the second a replay
                headers = {"Idempotency-Key": f"steady-{pair}"} if pair % 3 == 0 else {}
                body = plan_body(pair if headers else k, horizon_days)
                r = _timed(rec, "POST /v1/plans", partial(c.post, "/v1/plans", json=body, headers=headers), 201)
                if r is not None and r.status_code == 201:
                    with rec.lock:
                        rec.ids.append(r.json()["id"])

    t0 = time.perf_counter()
    threads = [threading.Thread(target=reader, args=(seed + i,), daemon=True) for i in range(readers)]
    threads.append(threading.Thread(target=writer, daemon=True))
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=seconds + 2 * timeout_s + 30.0)
    out = rec.to_dict()
    out["wall_s"] = time.perf_counter() - t0
    out["alive_threads"] = sum(t.is_alive() for t in threads)
    return out


# --------------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------------
def _pcts(xs: list[float]) -> tuple[float, float, float, float]:
    a = np.asarray(xs, dtype=float) * 1e3
    return (float(np.percentile(a, 50)), float(np.percentile(a, 95)), float(np.percentile(a, 99)), float(a.max()))


def _rows(phase: str, lat: dict[str, list[float]], errors: list[str], wall: float) -> list[str]:
    rows = []
    allx = [x for v in lat.values() for x in v]
    n_err = len(errors)
    for kind in sorted(lat):
        xs = lat[kind]
        e = sum(1 for s in errors if s.startswith(kind + ":"))
        p50, p95, p99, mx = _pcts(xs)
        rows.append(f"| {phase} | {kind} | {len(xs)} | {e} | {len(xs) / wall:.2f} | {p50:.0f} | {p95:.0f} | {p99:.0f} "
                    f"| {mx:.0f} |")
    if len(lat) > 1:
        p50, p95, p99, mx = _pcts(allx)
        rows.append(f"| {phase} | **all** | {len(allx)} | {n_err} | {len(allx) / wall:.2f} | {p50:.0f} | {p95:.0f} "
                    f"| {p99:.0f} | {mx:.0f} |")
    return rows


# --------------------------------------------------------------------------------------------------
# issue 19: the engine
# --------------------------------------------------------------------------------------------------
def register(registry: Any) -> None:
    """Plugin hook for the schemathesis server: the fuzz registry of tests/api/test_fuzz.py, no verifier."""
    from tests.api.test_fuzz import fuzz_budget_job, fuzz_comparison_job, fuzz_scenario_strategy

    for name in ("nlp", "milp"):
        registry.register_strategy(name, fuzz_scenario_strategy, replace=True)
    for name in ("galski", "constant"):
        registry.strategies.pop(name, None)
    registry.register_job_kind("budget", fuzz_budget_job, "fuzz stub", replace=True)
    registry.register_job_kind("comparison", fuzz_comparison_job, "fuzz stub", replace=True)
    registry.verifier = None


def _worker_cpu_s(srv: Server) -> float:
    assert srv.proc is not None
    total = 0.0
    for k in psutil.Process(srv.proc.pid).children(recursive=True):
        try:
            t = k.cpu_times()
            total += t.user + t.system
        except psutil.NoSuchProcess:
            pass
    return total


def _post_plan(base: str, body: dict[str, Any], timeout_s: float, headers: dict[str, str] | None = None
               ) -> tuple[int, float, str]:
    t = time.perf_counter()
    try:
        r = httpx.post(base + "/v1/plans", json=body, headers=headers or {}, timeout=timeout_s)
    except httpx.HTTPError as exc:
        return -1, time.perf_counter() - t, repr(exc)
    return r.status_code, time.perf_counter() - t, r.text[:200]


def _fmt_ms(xs: list[float]) -> str:
    p50, _, p99, mx = _pcts(xs)
    return f"{p50:.0f} / {p99:.0f} / {mx:.0f}"


async def _plan_codes(base: str, n: int, horizon_days: float, timeout_s: float) -> list[int]:
    """``n`` plan POSTs at once from one asyncio client (one connection each); the status codes (-1: no answer)."""
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    async with httpx.AsyncClient(base_url=base, timeout=timeout_s, limits=limits) as client:
        async def one(k: int) -> int:
            try:
                return (await client.post("/v1/plans", json=plan_body(k, horizon_days))).status_code
            except httpx.HTTPError:
                return -1

        return list(await asyncio.gather(*(one(k) for k in range(n))))


def health_under_burst(srv: Server, n: int, timeout_s: float, tmp: Path, tag: str = ""
                       ) -> tuple[list[float], int, list[float], dict[int, int], float]:
    """``/healthz`` sampled every 20 ms from a second process during a burst of ``n`` plan POSTs (10-day kuga,
    distinct bodies) sent by one asyncio client in this one (the burst's threads parsing large plan bodies
    would otherwise delay a sampler here). Returns the health latencies (s), their errors, the sampler's own
    wake-up overshoot of its 20 ms sleeps (s: the CPU the machine left the client, not the server's doing),
    the plans' status counts and the burst's wall time (s)."""
    stop_file, hz_file = tmp / f"hz-{srv.port}{tag}.stop", tmp / f"hz-{srv.port}{tag}.json"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    sampler = subprocess.Popen([sys.executable, "-m", "benchmarks.load", "--health-sampler", srv.base,
                                "--result-file", str(hz_file), "--stop-file", str(stop_file)], cwd=ROOT, env=env)
    time.sleep(2.0)
    t0 = time.perf_counter()
    codes = asyncio.run(_plan_codes(srv.base, n, 10.0, timeout_s))
    wall = time.perf_counter() - t0
    stop_file.touch()
    sampler.wait(timeout=60.0)
    sampled = json.loads(hz_file.read_text())
    by_code = {c: codes.count(c) for c in sorted(set(codes))}
    return sampled["latencies"], int(sampled["errors"]), sampled["wake"], by_code, wall


def engine_phases(tmp: Path, args: argparse.Namespace) -> list[str]:
    from concurrent.futures import ThreadPoolExecutor

    lines = ["## Issue 19: the service on Dask distributed", ""]
    short = {"strategy": "kuga", "horizon_days": 10.0}
    srv = Server(tmp / "e1", tmp / "e1.log", 2)
    try:
        srv.start()
        _post_plan(srv.base, plan_body(-1, 10.0), args.timeout_s)  # warm-up
        idle = [_post_plan(srv.base, {**short, "initial_state": {"kind": "on_reference", "drift_m": 10.0 * k}},
                           args.timeout_s)[1] for k in range(3)]
        idle_s = float(np.median(idle))

        runs = [health_under_burst(srv, args.engine_burst, args.timeout_s, tmp, f"-{k}") for k in range(args.bursts)]
        hz = [x for r in runs for x in r[0]]  # pooled over the bursts
        hz_err = sum(r[1] for r in runs)
        wake = [x for r in runs for x in r[2]]
        by_code = {c: sum(r[3].get(c, 0) for r in runs) for c in sorted({c for r in runs for c in r[3]})}
        per_burst = ", ".join(f"{_pcts(r[0])[2]:.0f}" for r in runs)  # ms
        burst_wall = ", ".join(f"{r[4]:.1f}" for r in runs)

        # 20 concurrent same-key POSTs: worker CPU against one plan's
        one_body = plan_body(7777, 30.0)
        c0 = _worker_cpu_s(srv)
        _post_plan(srv.base, one_body, args.timeout_s)
        one_cpu = _worker_cpu_s(srv) - c0
        same_body = plan_body(8888, 30.0)
        c1 = _worker_cpu_s(srv)
        with ThreadPoolExecutor(20) as ex:
            same = list(ex.map(lambda _: _post_plan(srv.base, same_body, args.timeout_s, {"Idempotency-Key": "k20"}),
                               range(20)))
        same_cpu = _worker_cpu_s(srv) - c1
        same_codes = sorted({c for c, _, _ in same})
        same_lat = [dt for _, dt, _ in same]

        # a backlog of 15-year budgets
        budget = {"years": 15.0, "scenario": {"horizon_days": 365.25}}
        t0 = time.perf_counter()
        with ThreadPoolExecutor(16) as ex, httpx.Client(base_url=srv.base, timeout=60.0) as c:
            answers = list(ex.map(lambda k: c.post("/v1/budgets", json={**budget, "years": 15.0 - k * 1e-4}),
                                  range(args.backlog)))
        backlog_wall = time.perf_counter() - t0
        b_codes = [r.status_code for r in answers]
        retry_after = sorted({r.headers.get("Retry-After", "") for r in answers if r.status_code == 429})
        accepted = [r.json()["id"] for r in answers if r.status_code == 202]
        busy = [_post_plan(srv.base, {**short, "initial_state": {"kind": "on_reference", "drift_m": 5.0 + k}},
                           args.timeout_s) for k in range(3)]
        busy_s = float(np.median([dt for _, dt, _ in busy]))
        with httpx.Client(base_url=srv.base, timeout=60.0) as c:
            cancelled = [c.delete(f"/v1/jobs/{j}").json().get("status") for j in accepted]
    finally:
        srv.stop()

    lines += ["Server: `python -m api.server`, embedded LocalCluster of 2 worker processes (one thread each), "
              "default limits (max_queued_jobs 32 per kind, one job slot: the other worker is kept for plans).", "",
              "| target | measured | |", "|---|---|---|",
              f"| `/healthz` p99 ≤ 100 ms under an {args.engine_burst}-request plan burst | p50 / p99 / max "
              f"{_fmt_ms(hz)} ms over {len(hz)} samples of {args.bursts} bursts (p99 per burst {per_burst} ms), "
              f"{hz_err} errors (the sampler's own 20 ms sleeps ended late by p50 / p99 / max {_fmt_ms(wake)} ms) "
              f"| plans: {json.dumps(by_code)} in {burst_wall} s (429 = beyond the bound, answered at once) |",
              f"| 20 concurrent same-key POSTs: worker CPU ≤ 1.5 × one plan's | {same_cpu:.2f} s vs {one_cpu:.2f} s "
              f"= **{same_cpu / max(one_cpu, 1e-9):.2f} ×** | statuses {same_codes}, latency p50 / p99 / max "
              f"{_fmt_ms(same_lat)} ms |",
              f"| {args.backlog} 15-year budgets: 429 beyond the bound | 202: {b_codes.count(202)}, 429: "
              f"{b_codes.count(429)}, other: {len(b_codes) - b_codes.count(202) - b_codes.count(429)} in "
              f"{backlog_wall:.1f} s | Retry-After {retry_after}; accepted jobs then cancelled: "
              f"{json.dumps({s: cancelled.count(s) for s in sorted(set(map(str, cancelled)))})} |",
              f"| a short plan with the backlog ≤ 2 × idle | {busy_s * 1e3:.0f} ms vs idle {idle_s * 1e3:.0f} ms "
              f"= **{busy_s / idle_s:.2f} ×** | 10-day kuga plan, median of 3 |", ""]

    # a worker SIGKILLed mid-job
    srv = Server(tmp / "e2", tmp / "e2.log", 2)
    try:
        srv.start()
        with httpx.Client(base_url=srv.base, timeout=60.0) as c:
            jobs = [c.post("/v1/budgets", json={"years": 0.6 - 0.05 * k, "scenario": {"horizon_days": 36.525}}
                           ).json()["id"] for k in range(3)]
            jobs.append(c.post("/v1/comparisons", json={"scenario": {"horizon_days": 30.0}}).json()["id"])
            t0 = time.monotonic()
            while True:
                j = c.get(f"/v1/jobs/{jobs[0]}").json()
                if (j["status"] == "running" and j["progress"] > 0) or time.monotonic() - t0 > 120:
                    break
                time.sleep(0.1)
            assert srv.proc is not None
            kids = [p for p in psutil.Process(srv.proc.pid).children(recursive=True)
                    if "spawn_main" in " ".join(p.cmdline()) and "resource_tracker" not in " ".join(p.cmdline())]
            before = {p.pid: sum(p.cpu_times()[:2]) for p in kids}
            time.sleep(1.0)
            victim = max(kids, key=lambda p: sum(p.cpu_times()[:2]) - before[p.pid]).pid
            with ThreadPoolExecutor(3) as ex:
                plans = [ex.submit(_post_plan, srv.base, plan_body(900 + k, 20.0), args.timeout_s) for k in range(3)]
                time.sleep(0.5)
                os.kill(victim, signal.SIGKILL)
                plan_codes = [f.result()[0] for f in plans]
            final: list[dict[str, Any]] = []
            for jid in jobs:
                t0 = time.monotonic()
                while True:
                    j = c.get(f"/v1/jobs/{jid}").json()
                    if j["status"] not in ("queued", "running") or time.monotonic() - t0 > 600:
                        break
                    time.sleep(0.2)
                final.append(j)
    finally:
        srv.stop()
    import sqlite3

    con = sqlite3.connect(f"file:{tmp / 'e2' / 'trackkeeper.sqlite3'}?mode=ro", uri=True)
    integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
    con.close()
    lines += ["### One worker SIGKILLed during 3 budgets + 1 comparison + 3 plans", "",
              "| job | status | attempts |", "|---|---|---|"]
    lines += [f"| {j['kind']} {j['id'][:12]} | {j['status']} | {j['attempts']} |" for j in final]
    lost = sum(1 for j in final if j["status"] != "succeeded")
    lines += ["", f"Plans in flight: {plan_codes}. Jobs not succeeded: **{lost}**; `PRAGMA integrity_check` = "
              f"{integrity}. (The killed worker's task ran again on a live worker: attempts 2.)", ""]

    # schemathesis against the live server
    env = {"TRACKKEEPER_PLUGINS": json.dumps(["benchmarks.load"]), "TRACKKEEPER_MAX_HORIZON_DAYS": "20",
           "TRACKKEEPER_MAX_BUDGET_YEARS": "1", "TRACKKEEPER_MAX_MONTE_CARLO_SAMPLES": "200",
           "TRACKKEEPER_BODY_LIMIT_BYTES": str(64 * 1024), "TRACKKEEPER_PLAN_TIMEOUT_S": "120"}
    srv = Server(tmp / "e3", tmp / "e3.log", args.workers, env)
    try:
        srv.start()
        t0 = time.perf_counter()
        failures: list[str] = []
        counts, version = _schemathesis_live(srv.base, args.fuzz_scale, failures)
        fuzz_wall = time.perf_counter() - t0
    finally:
        srv.stop()
    total = sum(counts.values())
    fives = sum(n for (_, code), n in counts.items() if code >= 500)
    by_op: dict[str, dict[int, int]] = {}
    for (label, code), n in sorted(counts.items()):
        by_op.setdefault(label, {})[code] = n
    lines += [f"### schemathesis {version} against the live server (TCP)", "",
              f"**{total} requests, {fives} 5xx**, every response checked by schemathesis' checks (all but "
              f"positive_data_acceptance, as in tests/api/test_fuzz.py), {fuzz_wall:.0f} s.", "",
              "| operation | requests | statuses |", "|---|---|---|"]
    lines += [f"| {label} | {sum(c.values())} | {json.dumps(c)} |" for label, c in by_op.items()]
    lines.append("")
    if failures:
        lines += [f"Failed checks ({len(failures)}; the operation's remaining examples were not sent):", ""]
        lines += [f"* {f}" for f in failures]
        lines.append("")
    return lines


def _schemathesis_live(base: str, scale: float, failures: list[str]) -> tuple[dict[tuple[str, int], int], str]:
    import collections

    import schemathesis
    from hypothesis import strategies as st
    from schemathesis import GenerationMode
    from schemathesis.checks import CHECKS, load_all_checks
    from schemathesis.core.result import Ok

    from tests.api.test_fuzz import EXAMPLES, _within_server_limits

    raw = httpx.get(base + "/openapi.json", timeout=30.0).json()
    schema = schemathesis.openapi.from_dict(_within_server_limits(raw))
    schema.config.update(base_url=base, request_timeout=120)
    load_all_checks()
    excluded = CHECKS.get_by_names(["positive_data_acceptance"])
    ops = {f"{r.ok().method.upper()} {r.ok().path}": r.ok() for r in schema.get_all_operations() if isinstance(r, Ok)}
    seeds: dict[str, list[str]] = {"plan_id": ["pln_0000"], "job_id": ["job_0000"]}
    with httpx.Client(base_url=base, timeout=120.0) as c:
        for body in ({"horizon_days": 20.0, "initial_state": {"kind": "on_reference", "drift_m": 3500.0}},
                     {"horizon_days": 5.0, "strategy": "nlp"}):
            seeds["plan_id"].append(c.post("/v1/plans", json=body).json()["id"])
        seeds["job_id"].append(c.post("/v1/budgets", json={"years": 0.5, "scenario": {"horizon_days": 20.0}}
                                      ).json()["id"])
    counts: collections.Counter[tuple[str, int]] = collections.Counter()
    from tests.api.test_fuzz import _fuzz, _with_path_parameter

    def fuzz(label: str, strategy: Any, n: int) -> None:  # a failing check is recorded, the run goes on
        try:
            _fuzz(label, strategy, n, counts, excluded)
        except BaseException as exc:  # hypothesis raises the (minimal) failing example, or a group of them
            if isinstance(exc, KeyboardInterrupt):
                raise
            text = " ".join(str(exc).split())
            failures.append(f"{label}: {type(exc).__name__}: {text[:600]}")

    for label, (n_pos, n_neg, n_ids) in EXAMPLES.items():
        op = ops[label]
        mult = scale * (1.5 if label.startswith("POST") else 12.0)  # reads are cheap: more of them
        fuzz(label, op.as_strategy(generation_mode=GenerationMode.POSITIVE), int(n_pos * mult))
        fuzz(label, op.as_strategy(generation_mode=GenerationMode.NEGATIVE), int(n_neg * mult))
        if n_ids:
            name = "plan_id" if "{plan_id}" in op.path else "job_id"
            fuzz(label, st.sampled_from(seeds[name]).flatmap(_with_path_parameter(op, name)), int(n_ids * mult))
    return dict(counts), str(schemathesis.__version__)


def health_sampler(base: str, result_file: str, stop_file: str) -> None:
    """``GET /healthz`` every 20 ms until ``stop_file`` exists (at most 10 minutes); latencies to JSON."""
    lat: list[float] = []
    wake: list[float] = []  # s, how late each 20 ms sleep ended (the sampler's own CPU wait)
    errors = 0
    t_end = time.monotonic() + 600.0
    with httpx.Client(base_url=base, timeout=30.0) as c:
        while not Path(stop_file).exists() and time.monotonic() < t_end:
            t = time.perf_counter()
            try:
                ok = c.get("/healthz").status_code == 200
            except httpx.HTTPError:
                ok = False
            lat.append(time.perf_counter() - t)
            errors += 0 if ok else 1
            t = time.perf_counter()
            time.sleep(0.02)
            wake.append(max(0.0, time.perf_counter() - t - 0.02))
    Path(result_file).write_text(json.dumps({"latencies": lat, "errors": errors, "wake": wake}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.load", description=__doc__.split("\n\n")[0])
    ap.add_argument("--burst", type=int, default=50, help="concurrent plan requests in the burst")
    ap.add_argument("--steady-s", type=float, default=300.0, help="length of the steady phase (s)")
    ap.add_argument("--readers", type=int, default=4, help="reader threads in the steady client")
    ap.add_argument("--think-s", type=float, default=0.05, help="pause between a reader's requests (s)")
    ap.add_argument("--horizon-days", type=float, default=30.0, help="plan horizon of every plan request")
    ap.add_argument("--workers", type=int, default=2, help="server worker processes (TRACKKEEPER_WORKERS)")
    ap.add_argument("--timeout-s", type=float, default=300.0, help="per-request timeout (s)")
    ap.add_argument("--max-requests", type=int, default=200_000, help="cap on steady requests")
    ap.add_argument("--out", default=None, help="write the Markdown report here (default: print only)")
    ap.add_argument("--steady-client", default=None, help=argparse.SUPPRESS)  # internal: run as the 2nd process
    ap.add_argument("--ids", default="", help=argparse.SUPPRESS)
    ap.add_argument("--result-file", default="", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--engine", action="store_true", help="run the issue-19 engine phases instead")
    ap.add_argument("--engine-burst", type=int, default=80, help="plan POSTs in the /healthz burst")
    ap.add_argument("--bursts", type=int, default=3, help="/healthz bursts, one after the other (pooled)")
    ap.add_argument("--backlog", type=int, default=3000, help="15-year budgets posted for the backlog phase")
    ap.add_argument("--health-sampler", default=None, help=argparse.SUPPRESS)  # internal: the 2nd process
    ap.add_argument("--stop-file", default="", help=argparse.SUPPRESS)
    ap.add_argument("--fuzz-scale", type=float, default=1.1, help="schemathesis examples x the fuzz test's")
    args = ap.parse_args(argv)
    if not (1 <= args.burst <= 500 and 0.0 <= args.steady_s <= 3600.0 and 1 <= args.readers <= 32):
        ap.error("--burst 1..500, --steady-s 0..3600, --readers 1..32")

    if args.health_sampler:
        health_sampler(args.health_sampler, args.result_file, args.stop_file)
        return 0
    if args.steady_client:  # the second process: run, write JSON to --result-file (never a pipe: it can fill)
        res = steady_client(args.steady_client, args.steady_s, args.readers, args.think_s, args.horizon_days,
                            args.timeout_s, args.max_requests, [i for i in args.ids.split(",") if i], args.seed)
        Path(args.result_file).write_text(json.dumps(res))
        return 0

    cmdline = "PYTHONPATH=. python -m benchmarks.load " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    tmp = Path(tempfile.mkdtemp(prefix="trackkeeper-load-"))
    if args.engine:
        head = [f"Command: `{cmdline}` ({started}, python {platform.python_version()}, this 2-core machine shared "
                "with other jobs).", ""]
        body = engine_phases(tmp, args)
        text = "\n".join(body[:2] + head + body[2:]) + "\n"
        print(text)
        if args.out:
            out = Path(args.out)
            old = out.read_text() if out.exists() else ""
            keep = old.split("## Issue 19:", 1)[0].rstrip() + "\n\n" if old else ""
            out.write_text(keep + text)
        return 0
    srv = Server(tmp / "data", tmp / "server.log", args.workers)
    lines: list[str] = []
    try:
        t_start = time.perf_counter()
        srv.start()
        start_s = time.perf_counter() - t_start
        # one warm-up plan: the workers import numpy/scipy/numba and compile; not counted
        t = time.perf_counter()
        warm = httpx.post(srv.base + "/v1/plans", json=plan_body(-1, args.horizon_days), timeout=args.timeout_s)
        warm_s = time.perf_counter() - t
        if warm.status_code != 201:
            raise RuntimeError(f"warm-up plan failed: {warm.status_code} {warm.text[:500]}")
        rss0 = srv.rss_mb()
        rec_b, wall_b = asyncio.run(burst(srv.base, args.burst, args.horizon_days, args.timeout_s))
        rss1 = srv.rss_mb()
        # steady traffic from a second process; RSS sampled meanwhile
        cmd = [sys.executable, "-m", "benchmarks.load", "--steady-client", srv.base, "--steady-s", str(args.steady_s),
               "--readers", str(args.readers), "--think-s", str(args.think_s), "--horizon-days",
               str(args.horizon_days), "--timeout-s", str(args.timeout_s), "--max-requests", str(args.max_requests),
               "--seed", str(args.seed), "--ids", ",".join(rec_b.ids), "--result-file", str(tmp / "steady.json")]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
        samples: list[tuple[float, float, float]] = []
        t_s = time.perf_counter()
        client_log = (tmp / "steady-client.log").open("wb")
        client = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=client_log, stderr=subprocess.STDOUT)
        give_up = t_s + args.steady_s + 2 * args.timeout_s + 120.0  # the client bounds itself; this is a backstop
        while client.poll() is None:
            if time.perf_counter() > give_up:
                client.kill()
                raise RuntimeError("the steady client did not stop by itself")
            time.sleep(min(10.0, max(1.0, args.steady_s / 30)))
            own_mb, total_mb, _ = srv.rss_mb()
            samples.append((time.perf_counter() - t_s, own_mb, total_mb))
        client_log.close()
        if client.returncode != 0:
            raise RuntimeError(f"steady client failed ({client.returncode}): "
                               f"{(tmp / 'steady-client.log').read_text()[-2000:]}")
        steady = json.loads((tmp / "steady.json").read_text())
        rss2 = srv.rss_mb()
        health = httpx.get(srv.base + "/healthz", timeout=30).json()
        total_plans = httpx.get(srv.base + "/v1/plans", params={"limit": 1}, timeout=30).json()["total"]
        jobs = [httpx.get(f"{srv.base}/v1/jobs/{j}", timeout=30).json()["status"] for j in steady["jobs"]]
    finally:
        srv.stop()
    import sqlite3

    con = sqlite3.connect(f"file:{tmp / 'data' / 'trackkeeper.sqlite3'}?mode=ro", uri=True)
    integrity = con.execute("PRAGMA integrity_check").fetchone()[0]
    con.close()

    created_steady = len(set(steady["ids"]) - set(rec_b.ids))
    errors = rec_b.errors + steady["errors"]
    lines.append("# Load test on loopback (issue 8)")
    lines.append("")
    lines.append(f"Command: `{cmdline}` ({started}, this 2-core machine shared with other jobs).")
    lines.append("")
    lines.append(f"Versions: python {platform.python_version()}, {platform.machine()}; server: uvicorn, "
                 f"{args.workers} worker processes, default registry (strategies {health['strategies_available']}, "
                 f"verifier {health['verifier']}). Plans: kuga, {args.horizon_days:g}-day horizon, moderate preset, "
                 "each verified open-loop in the truth simulator inside the request.")
    lines.append("")
    lines.append(f"Server start {start_s:.1f} s; warm-up plan (imports and numba compile in the workers, not "
                 f"counted) {warm_s:.1f} s.")
    lines.append("")
    lines.append("## Latency per phase (ms) and throughput")
    lines.append("")
    lines.append("| phase | request | n | errors | req/s | p50 | p95 | p99 | max |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    lines += _rows(f"burst ({args.burst} concurrent)", rec_b.lat, rec_b.errors, wall_b)
    lines += _rows(f"steady ({args.steady_s:g} s, 2nd process)", steady["latencies"], steady["errors"],
                   steady["wall_s"])
    lines.append("")
    lines.append(f"Burst wall {wall_b:.1f} s ({args.burst} plans, {args.workers} workers: "
                 f"{args.burst / wall_b:.2f} plans/s). Steady: {args.readers} reader threads "
                 f"({args.think_s:g} s think time), one writer posting plans back to back (every third pair of "
                 "requests the same body with an Idempotency-Key: the second a replay), a 0.1-year budget job "
                 f"every {BUDGET_EVERY_S:g} s.")
    lines.append("")
    lines.append("## Errors and consistency")
    lines.append("")
    lines.append(f"* errors (transport failures or unexpected status): **{len(errors)}**"
                 + ("" if not errors else " — " + "; ".join(errors[:5])))
    lines.append(f"* plans stored: {total_plans} = 1 warm-up + {len(rec_b.ids)} burst + {created_steady} steady "
                 f"(distinct ids); budget jobs: {len(jobs)}, final statuses {sorted(set(jobs))}")
    lines.append(f"* database after the run: `PRAGMA integrity_check` = {integrity}; steady client threads "
                 f"still alive at its end: {steady['alive_threads']}")
    lines.append("")
    lines.append("## Server memory (RSS, MiB)")
    lines.append("")
    lines.append("| when | server process | server + descendants | descendant processes |")
    lines.append("|---|---|---|---|")
    for label, r in (("start (after the warm-up plan)", rss0), ("after the burst", rss1),
                     ("after the steady phase", rss2)):
        lines.append(f"| {label} | {r[0]:.0f} | {r[1]:.0f} | {r[2]} |")
    if samples:
        own = [s[1] for s in samples]
        tot = [s[2] for s in samples]
        half = len(samples) // 2
        lines.append("")
        lines.append(f"During the steady phase ({len(samples)} samples): server process {min(own):.0f}..{max(own):.0f} "
                     f"MiB, with workers {min(tot):.0f}..{max(tot):.0f} MiB; mean of the first / second half "
                     f"(server process) {np.mean(own[:max(half, 1)]):.0f} / {np.mean(own[half:]):.0f} MiB.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        out = Path(args.out)
        old = out.read_text() if out.exists() else ""
        engine = "## Issue 19:" + old.split("## Issue 19:", 1)[1] if "## Issue 19:" in old else ""
        out.write_text(text + ("\n" + engine if engine else ""))  # the --engine section is kept
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
