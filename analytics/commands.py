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
from models.reference import design_reference, parse_local_time
from models.truth import default_truth, natural_run
from planner import kuga
from planner.two_burn import two_burn

MAX_DAYS = 3660.0


def reference_orbit(n: int, p: int, q: int, ltdn: str) -> dict[str, Any]:
    """The phased sun-synchronous frozen reference orbit (models.reference.design_reference) as a dict."""
    ref = design_reference(n, p, q, parse_local_time(ltdn))
    return {k: (float(v) if isinstance(v, float) else v) for k, v in ref.to_dict().items()}


def free_propagation(satellite: str, profile: str, days: float, start: datetime, drag: str) -> dict[str, Any]:
    """The truth model (full force model) propagated freely from the CBERS-grid reference state."""
    t0 = time.perf_counter()
    sat = sat_mod.preset(satellite)
    if not (0 < days <= MAX_DAYS):
        raise InputError(f"days: {days} is outside (0, {MAX_DAYS:g}]")
    prof = spaceweather.preset(profile, start=start, days=int(math.ceil(days)) + 2)
    ref = design_reference(14, 9, 26, 10.5)
    prop = default_truth(sat, start, prof, ref, ForceModel(drag=drag))
    run = natural_run(prop, ref, days)
    return {
        "satellite": satellite, "profile": profile, "days": days, "force_model": prop.force_model.describe(),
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


def budget_profile(spec: str) -> Any:
    """The budget command's profile argument: a user series file (.csv/.json), else the name as given."""
    if spec.endswith(".csv"):
        return spaceweather.from_csv(spec)
    if spec.endswith(".json"):
        return spaceweather.from_json(spec)
    return spec


def osculating_elements(position_m: Any, velocity_mps: Any) -> Keplerian:
    """Osculating Keplerian elements of an EME2000 state (Vallado Alg. 9), for the OPM's optional block."""
    return keplerian_from_cartesian(np.asarray(position_m, dtype=float), np.asarray(velocity_mps, dtype=float))


PRESETS = ("moderate", "critical", "critical_360", "quiet")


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
