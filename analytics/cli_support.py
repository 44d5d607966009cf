"""Plain functions behind ``trackkeeper compare`` and ``trackkeeper budget`` (and the service).

Both run on Dask distributed. ``scheduler=None`` starts an embedded ``LocalCluster`` of worker
*processes* sized to the machine (one per core, ``threads_per_worker=1``: IPOPT's MUMPS and the numba
force model are not to be run in threads), closed afterwards; ``scheduler='tcp://HOST:8786'``
connects to an existing cluster and uses it unchanged (its workers need trackkeeper importable; the
client is closed, the cluster is left running). Results are identical for a seed whatever the
worker count. ``progress=None`` shows a rich progress bar on stderr when stderr is a terminal.
"""

from __future__ import annotations

import importlib
import logging
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from analytics import budget as budget_mod
from analytics import compare as compare_mod
from models.errors import InputError
from models.satellite import DEFAULT_PRESET

__all__ = ["dask_client", "machine_workers", "run_budget", "run_compare", "validate_scheduler"]

_SCHEDULER_RE = re.compile(r"^(tcp|tls|ucx|inproc)://[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$")
MAX_LOCAL_WORKERS = 256


def machine_workers() -> int:
    """Worker processes of the embedded cluster: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def validate_scheduler(scheduler: object) -> str | None:
    """None, or a scheduler address 'tcp://HOST:PORT' (InputError otherwise)."""
    if scheduler is None or scheduler == "":
        return None
    if not isinstance(scheduler, str) or not _SCHEDULER_RE.match(scheduler.strip()):
        raise InputError(f"scheduler: {scheduler!r} is not a Dask scheduler address like 'tcp://HOST:8786'")
    port = int(scheduler.strip().rsplit(":", 1)[1])
    if not 1 <= port <= 65535:
        raise InputError(f"scheduler: port {port} is outside the allowed range 1..65535")
    return scheduler.strip()


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None) -> Iterator[Any]:
    """A ``distributed.Client``: on ``scheduler`` if given, else on an embedded LocalCluster of
    ``n_workers`` processes (default: the machine's cores), one thread each."""
    dist: Any = importlib.import_module("distributed")
    address = validate_scheduler(scheduler)
    if address is not None:
        if n_workers is not None:
            raise InputError("n_workers: must be omitted with an existing scheduler (its cluster is used unchanged)")
        try:
            client = dist.Client(address, timeout="10s")
        except OSError as exc:
            raise InputError(f"scheduler: cannot connect to {address!r}: {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    n = machine_workers() if n_workers is None else n_workers
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_LOCAL_WORKERS:
        raise InputError(f"n_workers: {n_workers!r} is outside the allowed range 1..{MAX_LOCAL_WORKERS}")
    cluster = dist.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    try:
        client = dist.Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@contextmanager
def _progress_hook(enabled: bool | None, label: str) -> Iterator[Callable[[int, int], None] | None]:
    show = sys.stderr.isatty() if enabled is None else bool(enabled)
    if not show:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task(label, total=None)

        def hook(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield hook


def run_compare(profiles: Sequence[str], deadbands_m: Sequence[float], strategies: Sequence[str] | None = None,
                days: float = 365.0, seed: int = 1, scheduler: str | None = None,
                progress: bool | None = None, n_workers: int | None = None, satellite: Any = DEFAULT_PRESET,
                reference: Any = DEFAULT_PRESET) -> list[dict[str, Any]]:
    """Rows of the profiles x dead-bands x strategies sweep (see ``analytics.compare``) for a satellite and
    reference orbit (objects or preset names); one closed-loop run per Dask task. Validation (InputError)
    happens before any cluster is started."""
    cells = compare_mod.sweep_cells(profiles, deadbands_m, strategies, days, seed, satellite, reference)
    validate_scheduler(scheduler)
    with _progress_hook(progress, "compare") as hook, dask_client(scheduler, n_workers) as client:
        result = compare_mod.run_sweep(cells, client=client, progress=hook)
    return result.rows


def run_budget(years: float = 5.0, samples: int = 200, seed: int = 1, start: Any = None, deadband_m: float = 3900.0,
               strategy: str = "galski", scheduler: str | None = None, progress: bool | None = None,
               profile: Any = "celestrak", n_workers: int | None = None, satellite: Any = DEFAULT_PRESET,
               ref: Any = None, **options: Any) -> dict[str, Any]:
    """The Monte Carlo fuel budget as a JSON-ready dict with ``propellant_kg`` and ``dv_mps``
    percentiles (p50, p90, p99), ``per_year``, ``samples``, ``wall_s`` (including the cluster start)
    and more (``analytics.budget.BudgetResult.to_dict``). ``satellite``: a ``models.satellite.Satellite`` or a
    preset name (default the CBERS preset); ``ref``: a ``models.reference.ReferenceOrbit`` (default the
    preset's reference orbit). ``options``: other ``BudgetSpec`` fields.
    Validation (InputError) happens before any cluster is started."""
    t0 = time.perf_counter()
    allowed = set(budget_mod.BudgetSpec.__dataclass_fields__) - {"years", "samples", "seed", "start", "deadband_m",
                                                                  "strategy", "profile", "satellite", "reference"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise InputError(f"options: {', '.join(unknown)} not one of {', '.join(sorted(allowed))}")
    spec = budget_mod.BudgetSpec(years=years, samples=samples, seed=seed, start=start, deadband_m=deadband_m,
                                 strategy=strategy, profile=profile, satellite=satellite, reference=ref, **options)
    budget_mod.load_budget_profile(spec)  # coverage errors before any work
    validate_scheduler(scheduler)
    with _progress_hook(progress, "budget") as hook, dask_client(scheduler, n_workers) as client:
        result = budget_mod.run_budget(spec, client=client, progress=hook)
    out = result.to_dict()
    out["compute_wall_s"] = out["wall_s"]
    out["wall_s"] = time.perf_counter() - t0
    return out
