"""Bounded load test of the real server on loopback (issue 8): a burst of concurrent plan requests, then
steady mixed traffic from a second process; errors, latency percentiles per phase, requests/s and the
server's memory (RSS) at start, after the burst and after the steady phase.

    PYTHONPATH=. python -m benchmarks.load [--burst 50] [--steady-s 300] [--out benchmarks/results/load.md]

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
    def __init__(self, data_dir: Path, log_path: Path, workers: int) -> None:
        self.data_dir = data_dir
        self.log_path = log_path
        self.workers = workers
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
        cmd = [sys.executable, "-m", "uvicorn", "--factory", "api.server:app_from_env", "--host", "127.0.0.1",
               "--port", str(self.port), "--log-level", "warning"]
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
    args = ap.parse_args(argv)
    if not (1 <= args.burst <= 500 and 0.0 <= args.steady_s <= 3600.0 and 1 <= args.readers <= 32):
        ap.error("--burst 1..500, --steady-s 0..3600, --readers 1..32")

    if args.steady_client:  # the second process: run, write JSON to --result-file (never a pipe: it can fill)
        res = steady_client(args.steady_client, args.steady_s, args.readers, args.think_s, args.horizon_days,
                            args.timeout_s, args.max_requests, [i for i in args.ids.split(",") if i], args.seed)
        Path(args.result_file).write_text(json.dumps(res))
        return 0

    cmdline = "PYTHONPATH=. python -m benchmarks.load " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    tmp = Path(tempfile.mkdtemp(prefix="trackkeeper-load-"))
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
        Path(args.out).write_text(text)
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
