"""What the command line's small commands compute (``trackkeeper reference | propagate | law``, the budget's
profile argument, the OPM's osculating elements), so that api/ stays an edge that parses and prints."""

from __future__ import annotations

import math
import time
from datetime import UTC, date, datetime, timedelta
from typing import Any

import numpy as np

from models import satellite as sat_mod
from models import spaceweather
from models.constants import MU_EARTH
from models.elements import Keplerian, keplerian_from_cartesian
from models.errors import InputError
from models.propagator import ForceModel
from models.reference import ReferenceOrbit, design_reference, parse_local_time
from models.truth import default_truth, natural_run
from planner import kuga
from planner.two_burn import two_burn

MAX_DAYS = 3660.0


def reference_orbit(n: int, p: int, q: int, ltdn: str) -> dict[str, Any]:
    """The phased sun-synchronous frozen reference orbit (models.reference.design_reference) as a dict."""
    ref = design_reference(n, p, q, parse_local_time(ltdn))
    return {k: (float(v) if isinstance(v, float) else v) for k, v in ref.to_dict().items()}


def free_propagation(sat: sat_mod.Satellite, ref: ReferenceOrbit, profile: str, days: float, start: datetime | None,
                     drag: str) -> dict[str, Any]:
    """The truth model (full force model) propagated freely, without maneuvers, from the reference state."""
    from models.solar_inputs import solar_profile_from_spec

    t0 = time.perf_counter()
    if not (0 < days <= MAX_DAYS):
        raise InputError(f"days: {days} is outside (0, {MAX_DAYS:g}]")
    prof = solar_profile_from_spec(profile, epoch=start, days=days + 2.0)
    epoch = start or prof.start
    prop = default_truth(sat, epoch, prof, ref, ForceModel(drag=drag))
    run = natural_run(prop, ref, days)
    return {
        "satellite": sat.name, "reference": ref.to_dict(), "profile": prof.name, "epoch": epoch.isoformat(),
        "days": days, "force_model": prop.force_model.describe(),
        "delta_mean_a_m": float(run.mean_a_m[-1] - run.mean_a_m[0]), "final_drift_m": float(run.drift_m[-1]),
        "max_abs_drift_m": float(abs(run.drift_m).max()), "integrator_steps": run.steps,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def kuga_law(decay_rate_m_per_day: float, deadband_m: float, xi: float, epsilon_m: float, min_cycle_days: float,
             a_ref_m: float) -> dict[str, Any]:
    """Kuga, Lopes & Rao 1996: the optimal offset and interval (Eqs 11-12) and, with ξ/ε, the robust laws."""
    decay = decay_rate_m_per_day / 86400.0
    opt = kuga.optimal(decay, deadband_m, a_ref_m)
    out: dict[str, Any] = {"offset_m": opt.offset_m, "interval_days": opt.interval_s / 86400.0,
                           "peak_time_days": opt.peak_time_s / 86400.0}
    if xi > 0 or epsilon_m > 0:
        sel = kuga.select_strategy(decay, deadband_m, xi, epsilon_m, a_ref_m, min_cycle_days * 86400.0)
        chosen = sel.to_dict()
        out["selected_strategy"] = chosen.pop("strategy")
        out["selected_offset_m"] = chosen.pop("offset_m")
        out.update({k: v for k, v in chosen.items() if k != "optimal"})
    return out


def two_burn_law(delta_a_m: float, delta_ex: float, delta_ey: float, a_m: float) -> dict[str, Any]:
    """Kuga Eqs 46-53: the two tangential burns realising (Δa, Δe) at least cost."""
    if not (math.isfinite(a_m) and a_m > 6.4e6):
        raise InputError(f"a_m: {a_m} must be a finite orbit radius > 6.4e6 m")
    tb = two_burn(delta_a_m, delta_ex, delta_ey, a_m, math.sqrt(MU_EARTH / a_m))
    d: dict[str, Any] = tb.to_dict()
    d["u1_deg"], d["u2_deg"] = math.degrees(tb.u1_rad), math.degrees(tb.u2_rad)
    return d


def budget_profile(spec: str, start: date | None, years: float) -> Any:
    """The budget command's profile: ``celestrak`` and the presets by name (the budget knows their forecast
    error), anything else in the one profile syntax (``models.solar_inputs.solar_profile_from_spec``) over the
    mission from ``start``."""
    from models.solar_inputs import solar_profile_from_spec

    if spec in ("celestrak", *PRESETS):
        return spec
    epoch = datetime(start.year, start.month, start.day, tzinfo=UTC) if start else None
    return solar_profile_from_spec(spec, epoch=epoch, days=years * 365.25 + 3.0)


def osculating_elements(position_m: Any, velocity_mps: Any) -> Keplerian:
    """Osculating Keplerian elements of an EME2000 state (Vallado Alg. 9), for the OPM's optional block."""
    return keplerian_from_cartesian(np.asarray(position_m, dtype=float), np.asarray(velocity_mps, dtype=float))


PRESETS = ("moderate", "critical", "critical_360", "quiet")


def _first_predicted_day() -> str:
    """The first day the bundled CelesTrak file predicts (the default start of ``--profile celestrak``)."""
    from models.solar_inputs import solar_profile_from_spec

    return solar_profile_from_spec("celestrak", days=1.0).start.date().isoformat()


def profile_request(spec: str, epoch: datetime | None, days: float) -> tuple[dict[str, Any], datetime]:
    """The one solar-profile syntax of the command line (``models.solar_inputs.solar_profile_from_spec``) as the
    API's ``solar_profile`` member, and the epoch it implies (given, else the profile's first day: a CelesTrak
    year ``2003`` starts 2003-01-01). Presets and CelesTrak years/ranges stay symbolic; files, splices and
    ``@shift``/``@scale`` modifiers become an inline day series (their provenance named in its name)."""
    from models.solar_inputs import solar_profile_from_spec

    base = spec.strip()
    if base in PRESETS:
        return {"kind": "preset", "name": base}, epoch or datetime(2001, 1, 1, tzinfo=UTC)
    if base.isdigit() and len(base) == 4:
        start = epoch or datetime(int(base), 1, 1, tzinfo=UTC)
        return {"kind": "celestrak"}, start
    if base == "celestrak" or (base.startswith("celestrak:") and "@" not in base and "+" not in base):
        # the bundled file, kept symbolic so the result names its date (and how old its predictions are)
        if base == "celestrak":
            first = date.fromisoformat(_first_predicted_day()) if epoch is None else epoch.date()
        else:
            try:
                first = date.fromisoformat(base.split(":", 1)[1])
            except ValueError as exc:
                raise InputError(f"profile: '{spec}': the date after 'celestrak:' is not YYYY-MM-DD") from exc
        start = epoch or datetime(first.year, first.month, first.day, tzinfo=UTC)
        return {"kind": "celestrak", "start": first.isoformat()}, start
    if ".." in base and "@" not in base and "+" not in base:
        a, _, b = base.partition("..")
        try:
            first, last = date.fromisoformat(a), date.fromisoformat(b)
        except ValueError as exc:
            raise InputError(f"profile: '{spec}' is not a range YYYY-MM-DD..YYYY-MM-DD") from exc
        start = epoch or datetime(first.year, first.month, first.day, tzinfo=UTC)
        return {"kind": "celestrak", "start": first.isoformat(), "end": last.isoformat()}, start
    prof = solar_profile_from_spec(base, epoch=epoch, days=days + 3)
    start = epoch or prof.start
    rows = [{"date": (prof.start.date() + timedelta(days=k)).isoformat(),
             "f107_sfu": float(prof.f107_sfu[k]), "f107a_sfu": float(prof.f107a_sfu[k]),
             "ap_3h": [float(x) for x in prof.ap[k]]} for k in range(prof.n_days)]
    observed = bool(np.all(prof.f107_flag == spaceweather.ValueFlag.OBSERVED))
    name = "".join(c if c.isalnum() or c in " _.-" else "_" for c in prof.name).lstrip(" _.-")[:63] or "profile"
    return {"kind": "inline", "name": name, "flag": "observed" if observed else "predicted", "days": rows}, start


# --------------------------------------------------------------------------------------------------
# the case on the command line: one request body (the API's PlanRequest) from any command's flags
# --------------------------------------------------------------------------------------------------
def _read(path: str, field: str) -> str:
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as exc:
        raise InputError(f"{field}: cannot read {path!r}: {exc.strerror}") from None


def read_json_object(path: str, field: str) -> dict[str, Any]:
    import json

    try:
        obj = json.loads(_read(path, field))
    except json.JSONDecodeError as exc:
        raise InputError(f"{field}: {path!r} is not JSON (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(obj, dict):
        raise InputError(f"{field}: {path!r} must hold a JSON object, not {type(obj).__name__}")
    return obj


def satellite_body(satellite: str, mass_kg: float | None = None, area_m2: float | None = None,
                   cd: float | None = None, isp_s: float | None = None,
                   thrust_n: float | None = None) -> dict[str, Any]:
    """The API's ``satellite`` member from ``--satellite NAME|FILE.json`` and the parameter flags: a preset (its
    mass overridable), a JSON file holding the API's satellite object, and any of drag area, C_D, Isp, thrust
    given on top turn the preset into explicit parameters."""
    if satellite.endswith(".json"):
        body = read_json_object(satellite, "--satellite")
    elif satellite in sat_mod.PRESETS:
        body = {"kind": "preset", "name": satellite}
    else:
        raise InputError(f"--satellite: '{satellite}' is neither a preset ({', '.join(sat_mod.PRESETS)}) nor a "
                         ".json file of the API's satellite object")
    overrides = {"drag_area_m2": area_m2, "cd": cd, "isp_s": isp_s, "thrust_n": thrust_n}
    given = {k: v for k, v in overrides.items() if v is not None}
    if given and body.get("kind", "preset") == "preset" and body.get("name") in sat_mod.PRESETS:
        s = sat_mod.preset(str(body["name"]))
        body = {"kind": "parameters", "name": f"{s.name}-modified", "object_id": body.get("object_id", "UNKNOWN"),
                "mass_kg": body.get("mass_kg", s.mass_kg), "drag_area_m2": s.drag_area_m2, "cd": s.cd,
                "srp_area_m2": s.srp_area_m2, "cr": s.cr, "isp_s": s.isp_s, "thrust_n": s.thrust_n}
    body.update(given)
    if mass_kg is not None:
        body["mass_kg"] = mass_kg
    return body


def reference_body(n: int | None = None, p: int | None = None, q: int | None = None,
                   ltdn: str | None = None) -> dict[str, Any]:
    """The API's ``reference`` member (a phased repeat orbit N + P/Q, LTDN) from the flags; omitted ones keep the
    schema's defaults (the CBERS orbit, 14 + 9/26 at 10:30)."""
    body: dict[str, Any] = {"kind": "repeat"}
    for key, v in (("N", n), ("P", p), ("Q", q), ("ltdn", ltdn)):
        if v is not None:
            body[key] = v
    return body


def state_body(path: str | None, epoch: datetime) -> dict[str, Any]:
    """The API's ``initial_state`` from ``--state FILE``: a two-line element set (``.tle``/``.txt``, SGP4 to the
    element set's epoch unless ``--epoch`` moves it), a CCSDS OPM (``.opm``/``.kvn``), or a ``.json`` file of the
    API's initial_state object; without a file, on the reference at the epoch."""
    if path is None:
        return {"kind": "on_reference", "epoch": epoch.isoformat()}
    low = path.lower()
    if low.endswith(".json"):
        return read_json_object(path, "--state")
    if low.endswith((".tle", ".txt", ".3le")):
        return {"kind": "tle", "tle": _read(path, "--state").strip()}
    if low.endswith((".opm", ".kvn")):
        return {"kind": "opm", "opm": _read(path, "--state")}
    raise InputError(f"--state: {path!r}: the suffix must be .tle/.txt (two-line elements), .opm/.kvn (CCSDS OPM) "
                     "or .json (the API's initial_state object)")


def request_body(*, satellite: dict[str, Any], reference: dict[str, Any], profile: str, epoch: datetime | None,
                 days: float, deadband_m: float, state: str | None = None, **extra: Any) -> dict[str, Any]:
    """A PlanRequest body from a command's flags (``extra``: strategy, fuel_budget_kg, ...). An epoch given with a
    TLE/OPM state moves the state there (a TLE by SGP4; an OPM must match it)."""
    prof, start = profile_request(profile, epoch, days)
    st = state_body(state, start)
    if state is not None and epoch is not None and st.get("kind") in ("tle", "opm"):
        st["epoch"] = epoch.isoformat()
    body = {"satellite": satellite, "reference": reference, "solar_profile": prof, "initial_state": st,
            "horizon_days": days, "deadband": {"min_m": -deadband_m, "max_m": deadband_m}}
    body.update({k: v for k, v in extra.items() if v is not None})
    return body
