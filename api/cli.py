"""Command line: `trackkeeper reference | propagate | law | simulate | run`."""

from __future__ import annotations

import json
import math
import time
from datetime import UTC, datetime
from typing import Any

import typer

from models.errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Ground-track maintenance planning.")
law_app = typer.Typer(no_args_is_help=True, help="Closed-form laws of the seed papers.")
app.add_typer(law_app, name="law")

DEFAULT_EPOCH = "2001-01-01T00:00:00+00:00"


def _emit(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        typer.echo(json.dumps(result, indent=2, default=float))
    else:
        width = max(len(k) for k in result)
        for k, v in result.items():
            typer.echo(f"{k:<{width}}  {v}")


def _fail(exc: Exception) -> None:
    typer.echo(f"error: {exc}", err=True)
    raise typer.Exit(code=2)


def _epoch(text: str) -> datetime:
    try:
        t = datetime.fromisoformat(text)
    except ValueError as exc:
        raise InputError(f"epoch: '{text}' is not ISO-8601") from exc
    return t if t.tzinfo else t.replace(tzinfo=UTC)


@app.command()
def reference(
    n: int = typer.Option(14, "--N", help="integer revolutions per day"),
    p: int = typer.Option(9, "--P", help="numerator of the daily fraction"),
    q: int = typer.Option(26, "--Q", help="repeat cycle in days"),
    ltdn: str = typer.Option("10:30", help="local solar time of the descending node HH:MM"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Design the phased sun-synchronous frozen reference orbit."""
    from models.reference import design_reference, parse_local_time

    try:
        ref = design_reference(n, p, q, parse_local_time(ltdn))
    except InputError as exc:
        _fail(exc)
    _emit({k: (float(v) if isinstance(v, float) else v) for k, v in ref.to_dict().items()}, as_json)


@app.command()
def propagate(
    satellite: str = typer.Option("cbers"),
    profile: str = typer.Option("moderate", help="solar profile preset"),
    days: float = typer.Option(30.0, help="arc length in days"),
    epoch: str = typer.Option(DEFAULT_EPOCH, help="start (UTC ISO-8601)"),
    drag: str = typer.Option("msis", help="msis | msis00 | exponential | none"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Propagate the truth model (full force model) freely from the reference state."""
    from models import satellite as sat_mod
    from models import spaceweather
    from models.propagator import ForceModel
    from models.reference import design_reference
    from models.truth import default_truth, natural_run

    try:
        t0 = time.perf_counter()
        start = _epoch(epoch)
        sat = sat_mod.preset(satellite)
        if not (0 < days <= 3660):
            raise InputError(f"days: {days} is outside (0, 3660]")
        prof = spaceweather.preset(profile, start=start, days=int(math.ceil(days)) + 2)
        ref = design_reference(14, 9, 26, 10.5)
        prop = default_truth(sat, start, prof, ref, ForceModel(drag=drag))
        run = natural_run(prop, ref, days)
    except InputError as exc:
        _fail(exc)
    wall = time.perf_counter() - t0
    _emit({
        "satellite": satellite, "profile": profile, "days": days,
        "force_model": prop.force_model.describe(),
        "delta_mean_a_m": float(run.mean_a_m[-1] - run.mean_a_m[0]),
        "final_drift_m": float(run.drift_m[-1]),
        "max_abs_drift_m": float(abs(run.drift_m).max()),
        "integrator_steps": run.steps,
        "wall_s": round(wall, 3),
    }, as_json)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
