"""Command line: `trackkeeper reference | propagate | law | simulate | serve | plan | compare | budget | run`."""

from __future__ import annotations

import functools
import inspect
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import typer
from typer import rich_utils

from analytics.schema import DEFAULT_HALF_BAND_M
from models.errors import InputError

if rich_utils.MAX_WIDTH is None:  # help at least 120 columns wide (80 cut the option texts); TERMINAL_WIDTH wins
    rich_utils.MAX_WIDTH = max(120, shutil.get_terminal_size((120, 24)).columns)
_CONTEXT = {"max_content_width": 120, "help_option_names": ["-h", "--help"]}
app = typer.Typer(add_completion=False, no_args_is_help=True, help="Ground-track maintenance planning.",
                  context_settings=_CONTEXT)
law_app = typer.Typer(no_args_is_help=True, help="Closed-form laws of the seed papers.", context_settings=_CONTEXT)
app.add_typer(law_app, name="law")

PROFILE_HELP = ("solar profile: a preset (moderate | critical | quiet | critical_360), a CelesTrak year 2003 (the "
                "epoch follows the year) or range 2003-03-01..2003-09-01, a file (SWPC 27-day / 45-day / solar-cycle, "
                "CelesTrak SW-All, .csv/.json series), a+b, @shift=N, @scale=k")
EPOCH_HELP = "start, UTC ISO-8601 (default: the profile's first day; 2001-01-01 for presets)"
BAND_HELP = f"dead-band half-width: D kept in [-x, +x] m (default {DEFAULT_HALF_BAND_M:g}, as the API's)"
DAYS_HELP = "span in days"
SEED_HELP = "random seed of the GPS noise and burn errors (same seed, same run)"


# --------------------------------------------------------------------------------------------------
# the case flags, the same on every command (the API's satellite and reference objects)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseFlags:
    request: str | None
    satellite: str
    mass_kg: float | None
    area_m2: float | None
    cd: float | None
    isp_s: float | None
    thrust_n: float | None
    n_revs: int | None
    p_num: int | None
    q_days: int | None
    ltdn: str | None
    given: tuple[str, ...]  # the flags typed on the command line, as spelt (refused together with --request)

    def parts(self) -> dict[str, Any]:
        """The request's ``satellite`` and ``reference`` members."""
        from analytics.commands import reference_body, satellite_body

        return {"satellite": satellite_body(self.satellite, self.mass_kg, self.area_m2, self.cd, self.isp_s,
                                            self.thrust_n),
                "reference": reference_body(self.n_revs, self.p_num, self.q_days, self.ltdn)}


_CASE_OPTIONS: list[tuple[str, Any, Any]] = [
    ("request", str | None, typer.Option(None, "--request", help="a PlanRequest JSON file (the API's schema): "
                                         "satellite, reference, solar profile, initial state, dead-band, horizon; the "
                                         "case flags are then refused (edit the file instead)")),
    ("satellite", str, typer.Option("cbers", "--satellite", help="a preset (cbers) or a .json file holding the "
                                    "API's satellite object")),
    ("mass_kg", float | None, typer.Option(None, "--mass-kg", help="wet mass at the epoch (kg)")),
    ("area_m2", float | None, typer.Option(None, "--area-m2", help="effective drag area (m^2)")),
    ("cd", float | None, typer.Option(None, "--cd", help="drag coefficient C_D")),
    ("isp_s", float | None, typer.Option(None, "--isp-s", help="specific impulse (s)")),
    ("thrust_n", float | None, typer.Option(None, "--thrust-n", help="thrust of the orbit-control thrusters (N)")),
    ("n_revs", int | None, typer.Option(None, "--N", help="reference: integer revolutions per nodal day (default 14)")),
    ("p_num", int | None, typer.Option(None, "--P", help="reference: numerator of the daily fraction P/Q (default 9)")),
    ("q_days", int | None, typer.Option(None, "--Q", help="reference: repeat cycle Q in days (default 26)")),
    ("ltdn", str | None, typer.Option(None, "--ltdn", help="reference: local time of the descending node HH:MM "
                                      "(default 10:30)")),
]


def with_case(func: Callable[..., None]) -> Callable[..., None]:
    """Add the case flags to a command; it receives them as ``case: CaseFlags``."""
    sig = inspect.signature(func, eval_str=True)
    extra = [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=opt, annotation=ann)
             for name, ann, opt in _CASE_OPTIONS]
    extra.append(inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context))
    params = [p for p in sig.parameters.values() if p.name != "case"] + extra

    @functools.wraps(func)
    def wrapper(**kwargs: Any) -> None:
        ctx = kwargs.pop("ctx")
        flag = {p.name: (p.opts or [str(p.name)])[0] for p in ctx.command.params}
        given = tuple(flag.get(n, n) for n in ctx.params
                      if getattr(ctx.get_parameter_source(n), "name", None) == "COMMANDLINE")
        flags = CaseFlags(**{name: kwargs.pop(name) for name, _, _ in _CASE_OPTIONS}, given=given)
        func(case=flags, **kwargs)

    wrapper.__signature__ = sig.replace(parameters=params)  # type: ignore[attr-defined]
    wrapper.__annotations__ = {p.name: p.annotation for p in params}
    return wrapper


def _errors(exc: Exception) -> None:
    """Print a validation failure as field: message lines and exit 2."""
    from pydantic import ValidationError

    from api.schemas import PlanRequest, error_items
    from api.service import Rejected

    if isinstance(exc, ValidationError):
        items = error_items(exc.errors(), PlanRequest)
        lines = [f"{i.field}: {i.message}" for i in items]
    elif isinstance(exc, Rejected):
        lines = [f"{i.field}: {i.message}" for i in exc.detail]
    else:
        lines = [str(exc)]
    for line in lines:
        typer.echo(f"error: {line}", err=True)
    raise typer.Exit(code=2)


REQUEST_FLAGS = ("--profile", "--epoch", "--days", "--deadband-m", "--state", "--strategy", "--fuel-budget-kg",
                 "--ltdn-band-min", "--ltdn-drift-uncertainty")  # what a request file holds besides the case flags


def case_request(case: CaseFlags, *, profile: str, epoch: str | None, days: float, deadband_m: float,
                 state: str | None = None, from_file: tuple[str, ...] = REQUEST_FLAGS, **extra: Any) -> Any:
    """The validated PlanRequest of a command: the ``--request`` file, or the flags. With a file, the case flags
    and ``from_file`` (the command's flags the file replaces) are refused by name; the command's own other flags
    (e.g. compare's --profiles) stay."""
    from pydantic import ValidationError

    from analytics.commands import request_body
    from api.schemas import PlanRequest

    try:
        if case.request:
            replaced = {opt.param_decls[0] for _, _, opt in _CASE_OPTIONS if opt.param_decls} | set(from_file)
            clash = [f for f in case.given if f in replaced and f != "--request"]
            if clash:
                raise InputError(f"{', '.join(clash)}: not allowed with --request (the request file is the whole "
                                 "case; edit it instead)")
            from analytics.commands import read_json_object

            body = read_json_object(case.request, "--request")
        else:
            body = request_body(**case.parts(), profile=profile, epoch=_epoch(epoch) if epoch else None, days=days,
                                deadband_m=deadband_m, state=state, **extra)
        return PlanRequest.model_validate(body)
    except (ValidationError, InputError) as exc:
        _errors(exc)


def case_objects(req: Any) -> tuple[Any, Any]:
    """(Satellite, ReferenceOrbit) of a validated request."""
    from analytics.case import reference_from_spec, satellite_from_spec

    try:
        return satellite_from_spec(req.satellite)[0], reference_from_spec(req.reference)
    except InputError as exc:
        _errors(exc)
        raise  # pragma: no cover - _errors exits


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
@with_case
def propagate(
    case: CaseFlags,
    profile: str = typer.Option("moderate", help=PROFILE_HELP),
    days: float = typer.Option(30.0, help=DAYS_HELP),
    epoch: str | None = typer.Option(None, help=EPOCH_HELP),
    drag: str = typer.Option("msis", help="msis | msis00 | exponential | none"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Propagate the truth model (full force model) freely, without maneuvers, from the reference state."""
    from analytics.commands import free_propagation

    req = case_request(case, profile=profile, epoch=epoch, days=days, deadband_m=DEFAULT_HALF_BAND_M)
    sat, ref = case_objects(req)
    try:
        out = free_propagation(sat, ref, profile, days, _epoch(epoch) if epoch else None, drag)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json)


@law_app.command("kuga")
def law_kuga(
    decay_rate_m_per_day: float = typer.Option(..., help="mean decay rate of a (m/day, negative)"),
    deadband_m: float = typer.Option(..., help="dead-band half-width x (m): D kept in [-x, +x], so Kuga's full "
                                     "width Delta L = 2x"),
    xi: float = typer.Option(0.0, help="relative accuracy of the predicted decay rate (0..1)"),
    epsilon_m: float = typer.Option(0.0, help="accuracy of the maneuver correction (m)"),
    min_cycle_days: float = typer.Option(1.0, help="shortest acceptable maneuver cycle (days)"),
    a_ref_m: float = typer.Option(7148865.0, help="reference mean semi-major axis (m)"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Kuga, Lopes & Rao 1996: optimal offset and interval, and with xi/epsilon the robust laws."""
    from analytics.commands import kuga_law

    try:
        out = kuga_law(decay_rate_m_per_day, 2.0 * deadband_m, xi, epsilon_m, min_cycle_days, a_ref_m)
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
@with_case
def simulate(
    case: CaseFlags,
    profile: str = typer.Option("moderate", help="truth " + PROFILE_HELP),
    forecast: str | None = typer.Option(None, help="the controller's forecast profile, same syntax (default: the "
                                        "truth's), e.g. 2015 with truth 2016"),
    deadband_m: float = typer.Option(DEFAULT_HALF_BAND_M, help=BAND_HELP),
    requirement_m: float | None = typer.Option(None, help="band for time_outside_band (default: +-deadband-m)"),
    control_margin_m: float = typer.Option(0.0, help="the law's control limits are +-(deadband-m - this) m"),
    mission_end_known: bool = typer.Option(False, help="nlp-mpc plans no further than the end of the run "
                                           "(the last burn sized for the remaining days)"),
    law: str = typer.Option("galski", help="galski | constant | kuga | nlp-mpc"),
    days: float = typer.Option(365.0, help=DAYS_HELP),
    seed: int = typer.Option(1, help=SEED_HELP),
    step_m: float = typer.Option(3.0, help="Delta a of the constant-amplitude law (m)"),
    smoothing_d_h: float | None = typer.Option(None, help="smoothing window of D (h); default: the paper's"),
    smoothing_ddot_h: float | None = typer.Option(None, help="smoothing window of D-dot (h); default: the paper's"),
    ddot: str = typer.Option("physics", help="controller's D-ddot: physics (mean-element model: drag and "
                             "luni-solar) | polynomial (the cbers preset's F10.7/Kp drag table plus the luni-solar "
                             "terms)"),
    ddot_mode: str = typer.Option("arc", help="Galski Eq 12 with D-ddot over the coming arc (default; holds the "
                                  "band) | instant (D-ddot now, as the paper)"),
    match_ripple: bool = typer.Option(True, help="move the smoothing windows to whole orbits (J2 ripple)"),
    lag_compensation: bool = typer.Option(False, help="move smoothed D, D-dot to the current time (not in paper)"),
    noise_free: bool = typer.Option(False, help="controller sees the truth (no GPS/navigator)"),
    epoch: str | None = typer.Option(None, help=EPOCH_HELP),
    state: str | None = typer.Option(None, help="initial state file (.tle/.txt, .opm/.kvn, .json as for plan); "
                                     "default: on the reference"),
    json_out: str | None = typer.Option(None, "--json", help="write the full result as JSON to this file"),
    plot: str | None = typer.Option(None, help="write the D(t) / maneuver plot (PNG) to this file"),
    report: str | None = typer.Option(None, help="write an HTML report (D(t), maneuvers, fuel) to this file"),
) -> None:
    """Closed-loop run: truth orbit, GPS, navigator, controller, maneuver execution, for any satellite and orbit."""
    from analytics.scenario import Scenario, run_scenario

    req = case_request(case, profile=profile, epoch=epoch, days=days, deadband_m=deadband_m, state=state)
    sat, ref = case_objects(req)
    truth: Any = profile
    start, initial = (_epoch(epoch) if epoch else None), None
    if case.request:  # the file's profile, epoch, band and horizon
        truth, start, days, deadband_m = _request_loop_case(req)
    if case.request or state:  # from the given state, D on the reference track (D(0) the state's)
        from analytics.case import build_case

        try:
            built = build_case(req, with_profile=False)
        except InputError as exc:
            _fail(exc)
        start, initial = built.epoch, (built.y0, built.track)
    try:
        sc = Scenario(law=law, profile=truth, forecast=forecast, deadband_m=deadband_m,
                      requirement_m=requirement_m, control_margin_m=control_margin_m,
                      mission_end_known=mission_end_known, days=days, seed=seed, step_m=step_m,
                      smoothing_d_h=smoothing_d_h, smoothing_ddot_h=smoothing_ddot_h, ddot=ddot,
                      ddot_mode=ddot_mode, match_ripple=match_ripple, lag_compensation=lag_compensation,
                      navigation=not noise_free, satellite=sat, reference=ref, epoch=start, initial=initial)
        label = f"{law}, {sat.name}, {getattr(truth, 'name', truth)}, ±{deadband_m:g} m"
        ctx, cb = _progress_bar(label)
        with ctx:
            res = run_scenario(sc, cb)
    except InputError as exc:
        _fail(exc)
    if json_out:
        with open(json_out, "w") as fh:
            json.dump(res.to_dict(), fh, default=float)
    if plot:
        from analytics.plots import plot_drift

        plot_drift(res, plot, title=label, limits_m=(-deadband_m, deadband_m))
    if report:
        from api.report import write_simulation_report

        write_simulation_report(res, report, title=label, limits_m=(-deadband_m, deadband_m))
    _emit(dict(res.summary), as_json=True)


def _request_loop_case(req: Any) -> tuple[Any, datetime, float, float]:
    """(truth profile, epoch, days, half band) of a request file for the closed loop (a symmetric band)."""
    from analytics.case import build_profile

    lo, hi = req.deadband.min_m, req.deadband.max_m
    if lo != -hi:
        _fail(InputError(f"deadband: [{lo:g}, {hi:g}] m: the closed loop takes a symmetric band [-x, +x]"))
    try:
        prof = build_profile(req, span_days=req.horizon_days + 3.0)
    except InputError as exc:
        _fail(exc)
    return prof, req.epoch, req.horizon_days, hi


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
@with_case
def plan(
    case: CaseFlags,
    profile: str = typer.Option("moderate", help=PROFILE_HELP),
    epoch: str | None = typer.Option(None, help="plan epoch, UTC ISO-8601 (default: the state's, else the profile's "
                                     "first day; 2001-01-01 for presets)"),
    state: str | None = typer.Option(None, help="initial state file: .tle/.txt (two-line elements, SGP4), .opm/.kvn "
                                     "(CCSDS OPM) or .json (the API's initial_state object); default: on the "
                                     "reference at the epoch"),
    deadband_m: float = typer.Option(DEFAULT_HALF_BAND_M, help=BAND_HELP),
    days: float = typer.Option(365.0, help="planning horizon (days)"),
    strategy: str = typer.Option("nlp", help="nlp (optimal, truth-targeted, rehearsed) | milp | kuga | galski | "
                                 "constant (the last two: closed-loop laws)"),
    fuel_budget_kg: float | None = typer.Option(None, help="propellant available over the horizon (kg)"),
    ltdn_band_min: float | None = typer.Option(None, help="also hold the local time of the descending node within "
                                               "+-x minutes: out-of-plane maneuvers beside the in-plane ones "
                                               "(default: off)"),
    ltdn_drift_uncertainty: float | None = typer.Option(None, help="relative uncertainty xi of the LTDN drift rate "
                                                        "for the conservative LTDN law (default 0.05)"),
    as_json: bool = typer.Option(False, "--json", help="print the whole plan as JSON"),
    report: str | None = typer.Option(None, help="write the HTML report (same page as the API's) here"),
) -> None:
    """Plan maneuvers over a horizon with the API's request schema, in this process."""
    from api.report import write_report
    from api.service import Rejected, plan_local

    t0 = time.perf_counter()
    req = case_request(case, profile=profile, epoch=epoch, days=days, deadband_m=deadband_m, state=state,
                       strategy=strategy, fuel_budget_kg=fuel_budget_kg, ltdn_band_min=ltdn_band_min,
                       ltdn_drift_uncertainty=ltdn_drift_uncertainty)
    try:
        res = plan_local(req)
    except Rejected as exc:
        _errors(exc)
    if report:
        write_report(res, report)
    out = json.loads(res.model_dump_json())
    out["wall_s"] = round(time.perf_counter() - t0, 3)
    if as_json:
        typer.echo(json.dumps(out, indent=2))
    else:
        summary = out.get("summary", {})
        age = (out.get("provenance") or {}).get("solar_data_age") or {}
        _emit({"status": out.get("status"), "verification": out["verification"]["status"],
               "rehearsal": out["rehearsal"]["status"],
               **{k: v for k, v in summary.items() if not isinstance(v, dict | list)}, "wall_s": out["wall_s"],
               **({"solar_data": age["message"]} if age.get("message") else {})}, False)


def _csv(text: str, kind: type) -> list[Any]:
    try:
        return [kind(x.strip()) for x in text.split(",") if x.strip()]
    except ValueError as exc:
        raise InputError(f"list: '{text}' is not a comma-separated list of {kind.__name__}") from exc


@app.command()
@with_case
def compare(
    case: CaseFlags,
    profiles: str = typer.Option("moderate,critical", help="comma-separated profiles (presets, CelesTrak years)"),
    deadbands_m: str = typer.Option("100,3900", help="comma-separated dead-band half-widths (m)"),
    strategies: str | None = typer.Option(None, help="comma-separated strategies (default: all available)"),
    days: float = typer.Option(365.0, help=DAYS_HELP),
    seed: int = typer.Option(1, help=SEED_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler tcp://HOST:8786 (default: local cluster)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Optimal vs analytic maneuver counts: profiles x dead-bands x strategies, one closed loop each (the
    satellite and reference from the case flags or --request)."""
    from analytics.cli_support import run_compare

    req = case_request(case, profile=_csv(profiles, str)[0] if profiles else "moderate", epoch=None, days=days,
                       deadband_m=DEFAULT_HALF_BAND_M, from_file=())  # the file gives the satellite and orbit
    sat, ref = case_objects(req)
    try:
        rows = run_compare(_csv(profiles, str), _csv(deadbands_m, float),
                           _csv(strategies, str) if strategies else None, days=days, seed=seed, scheduler=scheduler,
                           satellite=sat, reference=ref)
    except InputError as exc:
        _fail(exc)
    if as_json:
        typer.echo(json.dumps(rows, indent=2, default=float))
    else:
        for r in rows:
            typer.echo("  ".join(f"{k}={v}" for k, v in r.items()))


@app.command()
@with_case
def budget(
    case: CaseFlags,
    years: float = typer.Option(5.0, help="mission span in years"),
    samples: int = typer.Option(200, help="Monte Carlo samples (forecast, drag, Isp, storms, execution, navigation)"),
    seed: int = typer.Option(1, help="random seed (same seed, same budget)"),
    deadband_m: float = typer.Option(DEFAULT_HALF_BAND_M, help=BAND_HELP),
    strategy: str = typer.Option("galski", help="galski | constant | kuga | nlp | milp | nlp-mpc (the fast model's "
                                 "stand-in laws; see analytics/fast_model.py)"),
    start: str | None = typer.Option(None, help="first day YYYY-MM-DD (default: CelesTrak's first forecast day)"),
    profile: str = typer.Option("celestrak", help="celestrak (with the forecast error by lead time) | " + PROFILE_HELP),
    scheduler: str | None = typer.Option(None, help="Dask scheduler tcp://HOST:8786 (default: local cluster)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON"),
) -> None:
    """Mission-life fuel budget for any satellite and orbit: Monte Carlo over forecast, drag, Isp, storm,
    execution and navigation errors."""
    from datetime import date

    from analytics.cli_support import run_budget
    from analytics.commands import budget_profile

    req = case_request(case, profile="moderate", epoch=None, days=1.0, deadband_m=deadband_m,
                       from_file=("--deadband-m",))  # a request file gives the satellite, orbit and band
    sat, ref = case_objects(req)
    deadband_m = req.deadband.max_m if case.request else deadband_m
    try:
        try:
            first = date.fromisoformat(start) if start else None
        except ValueError as exc:
            raise InputError(f"start: '{start}' is not a date YYYY-MM-DD") from exc
        prof = budget_profile(profile, first, years)
        out = run_budget(years=years, samples=samples, seed=seed, start=first, deadband_m=deadband_m,
                         strategy=strategy, scheduler=scheduler, profile=prof, satellite=sat, ref=ref)
    except InputError as exc:
        _fail(exc)
    _emit(out, as_json=True) if as_json else _emit({k: v for k, v in out.items() if not isinstance(v, list)}, False)


@app.command()
@with_case
def run(
    case: CaseFlags,
    out_dir: str = typer.Option("out", help="where the report and its data go"),
    days: float = typer.Option(365.0, help=DAYS_HELP),
    deadband_m: float = typer.Option(DEFAULT_HALF_BAND_M, help=BAND_HELP),
    profile: str = typer.Option("moderate", help=PROFILE_HELP),
    epoch: str | None = typer.Option(None, help=EPOCH_HELP),
) -> None:
    """The main job: plan a year (CBERS by default), verify it in closed loop, compare with Galski, write the report."""
    from api.mainjob import run_main_job

    req = case_request(case, profile=profile, epoch=epoch, days=days, deadband_m=deadband_m, strategy="nlp")
    if case.request:
        _request_loop_case(req)  # the closed loops start on the reference with a symmetric band
    try:
        run_main_job(out_dir, req, echo=typer.echo)
    except InputError as exc:
        _fail(exc)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
