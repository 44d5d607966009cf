"""Command line: `trackkeeper reference | propagate | law | simulate | serve | plan | compare | budget | run`."""

from __future__ import annotations

import json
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
    from analytics.commands import reference_orbit

    try:
        out = reference_orbit(n, p, q, ltdn)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json)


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
    from analytics.commands import free_propagation

    try:
        out = free_propagation(satellite, profile, days, _epoch(epoch), drag)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json)


@law_app.command("kuga")
def law_kuga(
    decay_rate_m_per_day: float = typer.Option(..., help="mean decay rate of a (m/day, negative)"),
    deadband_m: float = typer.Option(..., help="full dead-band width Delta L (m)"),
    xi: float = typer.Option(0.0, help="relative accuracy of the predicted decay rate (0..1)"),
    epsilon_m: float = typer.Option(0.0, help="accuracy of the maneuver correction (m)"),
    min_cycle_days: float = typer.Option(1.0, help="shortest acceptable maneuver cycle (days)"),
    a_ref_m: float = typer.Option(7148865.0, help="reference mean semi-major axis (m)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Kuga, Lopes & Rao 1996: optimal offset and interval, and with xi/epsilon the robust laws."""
    from analytics.commands import kuga_law

    try:
        out = kuga_law(decay_rate_m_per_day, deadband_m, xi, epsilon_m, min_cycle_days, a_ref_m)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json)


@law_app.command("two-burn")
def law_two_burn(
    delta_a_m: float = typer.Option(..., help="requested change of mean a (m)"),
    delta_ex: float = typer.Option(0.0, help="requested change of e cos w"),
    delta_ey: float = typer.Option(0.0, help="requested change of e sin w"),
    a_m: float = typer.Option(7148865.0, help="semi-major axis (m)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Kuga Eqs 46-53: the two tangential burns realising (Delta a, Delta e) at least cost."""
    from analytics.commands import two_burn_law

    try:
        d = two_burn_law(delta_a_m, delta_ex, delta_ey, a_m)
    except InputError as exc:
        _fail(exc)
    _emit(d, as_json)


def _progress_bar(label: str) -> Any:
    """A rich progress bar on a terminal (nothing when output is piped); returns (context, callback)."""
    import sys
    from contextlib import nullcontext

    if not sys.stderr.isatty():
        return nullcontext(), None
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn(label), BarColumn(), TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(),
                   transient=True)
    task = bar.add_task(label, total=1.0)
    return bar, lambda frac: bar.update(task, completed=frac)


@app.command()
def simulate(
    profile: str = typer.Option("moderate", help="truth solar profile: preset name or CelesTrak year YYYY"),
    forecast: str | None = typer.Option(None, help="the controller's forecast profile (default: the truth's)"),
    deadband_m: float = typer.Option(3900.0, help="control limits: D kept in [-x, +x] m"),
    requirement_m: float | None = typer.Option(None, help="band for time_outside_band_s (default: +-deadband-m)"),
    control_margin_m: float = typer.Option(0.0, help="the law's control limits are +-(deadband-m - this) m"),
    mission_end_known: bool = typer.Option(False, help="nlp-mpc plans no further than the end of the run "
                                           "(the last burn sized for the remaining days)"),
    law: str = typer.Option("galski", help="galski | constant | kuga | nlp-mpc"),
    days: float = typer.Option(365.0),
    seed: int = typer.Option(1),
    step_m: float = typer.Option(3.0, help="Delta a of the constant-amplitude law (m)"),
    smoothing_d_h: float | None = typer.Option(None, help="smoothing window of D (h); default: the paper's"),
    smoothing_ddot_h: float | None = typer.Option(None, help="smoothing window of D-dot (h); default: the paper's"),
    ddot: str = typer.Option("physics", help="controller's D-ddot: physics (mean-element model: drag and "
                             "luni-solar) | polynomial (the F10.7/Kp drag table plus the luni-solar terms)"),
    ddot_mode: str = typer.Option("instant", help="Galski Eq 12 with D-ddot now (paper) | arc (forecast over the arc)"),
    match_ripple: bool = typer.Option(True, help="move the smoothing windows to whole orbits (J2 ripple)"),
    lag_compensation: bool = typer.Option(False, help="move smoothed D, D-dot to the current time (not in paper)"),
    noise_free: bool = typer.Option(False, help="controller sees the truth (no GPS/navigator)"),
    epoch: str = typer.Option(DEFAULT_EPOCH),
    json_out: str | None = typer.Option(None, "--json", help="write the full result as JSON to this file"),
    plot: str | None = typer.Option(None, help="write the D(t) / maneuver plot (PNG) to this file"),
    report: str | None = typer.Option(None, help="write an HTML report (D(t), maneuvers, fuel) to this file"),
) -> None:
    """Closed-loop year: truth orbit, GPS, navigator, controller, maneuver execution."""
    from analytics.scenario import Scenario, run_scenario

    try:
        sc = Scenario(law=law, profile=profile, forecast=forecast, deadband_m=deadband_m,
                      requirement_m=requirement_m, control_margin_m=control_margin_m,
                      mission_end_known=mission_end_known, days=days, seed=seed, step_m=step_m,
                      smoothing_d_h=smoothing_d_h, smoothing_ddot_h=smoothing_ddot_h, ddot=ddot,
                      ddot_mode=ddot_mode, match_ripple=match_ripple,
                      lag_compensation=lag_compensation, navigation=not noise_free, epoch=_epoch(epoch))
        ctx, cb = _progress_bar(f"{law} {profile} +-{deadband_m:g} m")
        with ctx:
            res = run_scenario(sc, cb)
    except InputError as exc:
        _fail(exc)
    if json_out:
        with open(json_out, "w") as fh:
            json.dump(res.to_dict(), fh, default=float)
    if plot:
        from analytics.plots import plot_drift

        plot_drift(res, plot, title=f"{law}, {profile}, +-{deadband_m:g} m", limits_m=(-deadband_m, deadband_m))
    if report:
        from api.report import write_simulation_report

        write_simulation_report(res, report, title=f"{law}, {profile}, ±{deadband_m:g} m",
                                limits_m=(-deadband_m, deadband_m))
    _emit(dict(res.summary), as_json=True)


@app.command()
def serve(
    host: str = typer.Option("127.0.0.1", help="bind address (loopback unless told)"),
    port: int = typer.Option(8000),
    data_dir: str | None = typer.Option(None, help="SQLite data directory (default: $TRACKKEEPER_DATA_DIR)"),
) -> None:
    """Run the HTTP service (FastAPI; OpenAPI docs at /docs)."""
    from api.server import serve as run_server

    run_server(host, port, data_dir)


@app.command()
def plan(
    ctx: typer.Context,
    profile: str = typer.Option("moderate", help="solar profile: a preset (moderate | critical | quiet | "
                                "critical_360), a CelesTrak year 2003 or range 2003-03-01..2003-09-01, a file (SWPC "
                                "27-day / 45-day / solar-cycle, CelesTrak SW-All, .csv/.json series), a+b, @shift=N, "
                                "@scale=k"),
    epoch: str | None = typer.Option(None, help="plan epoch, UTC ISO-8601 (default: the profile's first day; "
                                     "2001-01-01 for presets)"),
    deadband_m: float = typer.Option(3900.0, help="dead-band half-width: D in [-x, +x] m"),
    days: float = typer.Option(365.0, help="planning horizon (days)"),
    strategy: str = typer.Option("nlp", help="nlp (optimal, truth-targeted, rehearsed) | milp | kuga | galski | "
                                 "constant (the last two: closed-loop laws)"),
    fuel_budget_kg: float | None = typer.Option(None, help="propellant available over the horizon (kg)"),
    request: str | None = typer.Option(None, help="a full PlanRequest JSON file (the API's schema) instead"),
    as_json: bool = typer.Option(False, "--json"),
    report: str | None = typer.Option(None, help="write the HTML report (same page as the API's) here"),
) -> None:
    """Plan maneuvers over a horizon with the API's request schema, in this process."""
    from pydantic import ValidationError

    from analytics.commands import profile_request
    from api.report import write_report
    from api.schemas import PlanRequest, error_items
    from api.service import Rejected, plan_local

    body: dict[str, Any]
    if request:
        given = [f"--{n.replace('_', '-')}" for n in ("profile", "epoch", "deadband_m", "days", "strategy",
                                                      "fuel_budget_kg")
                 if getattr(ctx.get_parameter_source(n), "name", None) == "COMMANDLINE"]
        if given:
            typer.echo(f"error: {', '.join(given)}: not allowed with --request (the request file is the whole "
                       "request; edit it instead)", err=True)
            raise typer.Exit(code=2)
        try:
            with open(request) as fh:
                body = json.load(fh)
        except OSError as exc:
            typer.echo(f"error: --request: cannot read {request!r}: {exc.strerror}", err=True)
            raise typer.Exit(code=2) from None
        except json.JSONDecodeError as exc:
            typer.echo(f"error: --request: {request!r} is not JSON (line {exc.lineno}: {exc.msg})", err=True)
            raise typer.Exit(code=2) from None
    else:
        try:
            prof, start = profile_request(profile, _epoch(epoch) if epoch else None, days)
        except InputError as exc:
            _fail(exc)
        body = {"horizon_days": days, "strategy": strategy,
                "deadband": {"min_m": -deadband_m, "max_m": deadband_m}, "solar_profile": prof,
                "initial_state": {"kind": "on_reference", "epoch": start.isoformat()}}
        if fuel_budget_kg is not None:
            body["fuel_budget_kg"] = fuel_budget_kg
    t0 = time.perf_counter()
    try:
        req = PlanRequest.model_validate(body)
        res = plan_local(req)
    except ValidationError as exc:
        for item in error_items(exc.errors(), PlanRequest):
            typer.echo(f"error: {item.field}: {item.message}", err=True)
        raise typer.Exit(code=2) from None
    except Rejected as exc:
        for item in exc.detail:
            typer.echo(f"error: {item.field}: {item.message}", err=True)
        raise typer.Exit(code=2) from None
    if report:
        write_report(res, report)
    out = json.loads(res.model_dump_json())
    out["wall_s"] = round(time.perf_counter() - t0, 3)
    if as_json:
        typer.echo(json.dumps(out, indent=2))
    else:
        summary = out.get("summary", {})
        _emit({"status": out.get("status"), "verification": out["verification"]["status"],
               "rehearsal": out["rehearsal"]["status"],
               **{k: v for k, v in summary.items() if not isinstance(v, dict | list)}, "wall_s": out["wall_s"]}, False)


def _csv(text: str, kind: type) -> list[Any]:
    try:
        return [kind(x.strip()) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise InputError(f"list: '{text}' is not a comma-separated list of {kind.__name__}") from exc


@app.command()
def compare(
    profiles: str = typer.Option("moderate,critical", help="comma-separated profiles (presets, CelesTrak years)"),
    deadbands_m: str = typer.Option("100,3900", help="comma-separated dead-band half-widths (m)"),
    strategies: str | None = typer.Option(None, help="comma-separated strategies (default: all available)"),
    days: float = typer.Option(365.0),
    seed: int = typer.Option(1),
    scheduler: str | None = typer.Option(None, help="Dask scheduler tcp://HOST:8786 (default: local cluster)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Optimal vs analytic maneuver counts: profiles x dead-bands x strategies, one closed loop each."""
    from analytics.cli_support import run_compare

    try:
        rows = run_compare(_csv(profiles, str), _csv(deadbands_m, float),
                           _csv(strategies, str) if strategies else None, days=days, seed=seed, scheduler=scheduler)
    except InputError as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(rows, indent=2, default=float))
    else:
        for r in rows:
            typer.echo("  ".join(f"{k}={v}" for k, v in r.items()))


@app.command()
def budget(
    years: float = typer.Option(5.0),
    samples: int = typer.Option(200),
    seed: int = typer.Option(1),
    deadband_m: float = typer.Option(3900.0),
    strategy: str = typer.Option("galski"),
    start: str | None = typer.Option(None, help="first day YYYY-MM-DD (default: CelesTrak's first forecast day)"),
    profile: str = typer.Option("celestrak", help="celestrak | a preset name | a user series .csv/.json file"),
    scheduler: str | None = typer.Option(None, help="Dask scheduler tcp://HOST:8786 (default: local cluster)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Mission-life fuel budget: Monte Carlo over forecast, execution and navigation errors."""
    from datetime import date

    from analytics.cli_support import run_budget
    from analytics.commands import budget_profile

    try:
        prof = budget_profile(profile)
        try:
            first = date.fromisoformat(start) if start else None
        except ValueError as exc:
            raise InputError(f"start: '{start}' is not a date YYYY-MM-DD") from exc
        out = run_budget(years=years, samples=samples, seed=seed, start=first, deadband_m=deadband_m,
                         strategy=strategy, scheduler=scheduler, profile=prof)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json=True) if as_json else _emit({k: v for k, v in out.items() if not isinstance(v, list)}, False)


@app.command()
def run(
    out_dir: str = typer.Option("out", help="where the report and its data go"),
    days: float = typer.Option(365.0),
    deadband_m: float = typer.Option(3900.0),
    profile: str = typer.Option("moderate"),
) -> None:
    """The main job: plan a CBERS year, verify it in closed loop, compare with Galski, write the report."""
    from api.mainjob import run_main_job

    try:
        run_main_job(out_dir, days=days, deadband_m=deadband_m, profile=profile, echo=typer.echo)
    except InputError as exc:
        _fail(exc)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
