"""The service layer: everything the route handlers do, and the registries other layers fill.

Route handlers in ``api/server.py`` only translate HTTP to calls of :class:`PlanService` and back.

Registries (no mutable globals: one :class:`Registry` per app, built by :func:`default_registry`)
------------------------------------------------------------------------------------------------
* **Strategies** ``(PlanRequest) -> PlanOutcome``. Built in: ``kuga`` (:func:`kuga_strategy`); the
  default registry adds ``nlp``, ``milp``, ``galski`` and ``constant`` from ``api/strategies.py``. A
  registry may lack some (a request naming one that is not registered gets 422 "strategy X is not
  available in this build"); the registration points::

      registry.register_strategy("nlp", fn)       # adapter over planner.nlp.plan_optimal -> Plan
      registry.register_strategy("milp", fn)      # convex / mixed-integer planner
      registry.register_strategy("galski", fn)    # planner/galski.py variable-amplitude law
      registry.register_strategy("constant", fn)  # constant-amplitude law

  An adapter builds the physical scenario with :func:`build_scenario` (satellite, reference, profile,
  initial mean state, reference track), calls its planner and returns ``PlanOutcome(plan, scenario)``;
  propellant, burn epochs, the fuel-budget check, provenance and the response are done here, the same
  for every strategy.
* **Verifier** ``(PlanRequest, PlanOutcome) -> VerificationOut``: the closed-loop check of a plan
  (``registry.set_verifier(fn)``, e.g. over analytics.closed_loop.simulate). Without one, a plan's
  ``verification.status`` is ``not-available`` -- it is never faked.
* **Job kinds** ``(inputs: dict, ctx: JobContext) -> dict``: built in ``budget`` (:func:`budget_job`)
  and ``comparison`` (:func:`comparison_job`, plan-level); analytics may replace ``comparison`` with a
  closed-loop one or add kinds (``registry.register_job_kind(name, fn, replace=True)``).
* **Plugins**: ``Settings.plugins`` lists modules whose ``register(registry)`` is called at start-up.

Every registered callable must be a module-level function: it is sent to the worker processes by
reference (module and name), so the worker imports its module itself.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib
import json
import logging
import math
import platform
import threading
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta
from importlib import metadata
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from api.jobs import Conflict, JobContext, JobFn, JobRunner, PlanGate, QueueFull, WorkLost
from api.schemas import (
    DAYS_PER_YEAR,
    MIN_HORIZON_DAYS,
    STRATEGY_NAMES,
    BudgetRequest,
    CartesianState,
    CelestrakProfile,
    ComparisonRequest,
    ElementsState,
    ErrorItem,
    HealthResponse,
    InfeasibilityOut,
    InitialStateOut,
    InlineProfile,
    JobError,
    JobResponse,
    Links,
    ManeuverOut,
    MeanElementsReference,
    OnReferenceState,
    PlanListItem,
    PlanPage,
    PlanRequest,
    PlanResponse,
    PlanResult,
    PlanSummaryOut,
    PredictionOut,
    PresetProfile,
    SatelliteOut,
    SatellitePreset,
    VerificationOut,
    field_of_message,
)
from api.settings import Settings
from api.storage import ActiveLimit, IdempotencyConflict, JobRow, PlanRow, Storage, utc_now
from models.constants import MU_EARTH, OMEGA_EARTH, R_EARTH, SECONDS_PER_DAY
from models.drift import ReferenceTrack
from models.elements import Keplerian, NonSingular, cartesian_from_keplerian, true_from_mean
from models.errors import InputError
from models.reference import ReferenceOrbit, design_reference, frozen_eccentricity, parse_local_time, secular_rates
from models.satellite import Satellite, burn_duration_s, propellant_for_dv
from models.satellite import preset as satellite_preset
from models.spaceweather import SolarProfile, ValueFlag, ap_from_kp, from_celestrak, from_records
from models.spaceweather import preset as profile_preset
from planner.plan import Infeasibility, Maneuver, Plan, PlanStatus

log = logging.getLogger("trackkeeper.service")

API_VERSION = "1"
MAX_RAAN_OFFSET_DEG = 1.0  # deg: initial node allowed off the LTDN node (4 min of local time)
MAX_SERIES_POINTS = 2000  # samples of the predicted drift kept in a plan
MAX_MANEUVERS = 5000  # a plan with more is cut ("limit" status)


# ==================================================================================================
# errors the server maps to HTTP
# ==================================================================================================
class ServiceError(Exception):
    status_code = 500
    code = "error"

    def __init__(self, message: str, detail: Sequence[ErrorItem] = ()) -> None:
        super().__init__(message)
        self.message = message
        self.detail = list(detail)


class NotFound(ServiceError):
    status_code = 404
    code = "not_found"


class Rejected(ServiceError):
    """422: the request cannot be served as given (field, value and allowed range in ``detail``)."""

    status_code = 422
    code = "validation_error"


class Unavailable(ServiceError):
    status_code = 503
    code = "unavailable"


def _rejected(field: str, loc: Sequence[str | int], value: Any, allowed: Any, message: str, kind: str) -> Rejected:
    return Rejected(message, [ErrorItem(field=field, loc=list(loc), value=value, allowed=allowed, message=message,
                                        type=kind)])


def input_error_rejection(exc: InputError, loc_prefix: Sequence[str | int] = ("body",)) -> Rejected:
    msg = str(exc)
    fld = field_of_message(msg)
    return _rejected(fld, [*loc_prefix, *fld.split(".")] if fld else list(loc_prefix), None, None, msg, "input_error")


# ==================================================================================================
# outcome and registry
# ==================================================================================================
@dataclass(frozen=True)
class DriftPrediction:
    """Ground-track position predicted with the planned maneuvers by a named model (SI, s since epoch)."""

    model: str
    t_s: np.ndarray
    drift_m: np.ndarray
    mean_a_offset_m: np.ndarray


@dataclass(frozen=True)
class Scenario:
    """The physical problem behind a PlanRequest (SI inside, UTC epoch)."""

    satellite: Satellite
    object_id: str
    ref: ReferenceOrbit
    epoch: datetime
    horizon_s: float
    band_m: tuple[float, float]
    eccentricity_tolerance: float
    fuel_budget_kg: float | None
    profile: SolarProfile | None
    y0: np.ndarray  # osculating EME2000 state at the epoch (m, m/s)
    mean0: NonSingular  # mean elements at the epoch
    track: ReferenceTrack  # reference node and argument of latitude: D(0) = drift0_m
    drift0_m: float

    @property
    def x0(self) -> np.ndarray:
        """Mean state for models.mean_elements: a, e_x, e_y, i, RAAN, u."""
        return np.asarray(self.mean0.as_array(), dtype=float)


@dataclass(frozen=True)
class PlanOutcome:
    """What a strategy returns: the plan, the scenario it planned, and optionally a drift prediction."""

    plan: Plan
    scenario: Scenario | None = None
    prediction: DriftPrediction | None = None
    provenance: dict[str, Any] = field(default_factory=dict)


StrategyFn = Callable[[PlanRequest], PlanOutcome]
VerifierFn = Callable[[PlanRequest, PlanOutcome], VerificationOut]


@dataclass(frozen=True)
class JobKind:
    name: str
    fn: JobFn
    description: str


def _check_importable(fn: Callable[..., Any], what: str) -> None:
    qual = getattr(fn, "__qualname__", "")
    if not getattr(fn, "__module__", None) or "<locals>" in qual or "<lambda>" in qual:
        raise TypeError(f"{what}: {fn!r} must be a module-level function (it is sent to worker processes by name)")


class Registry:
    """Strategies, job kinds and the closed-loop verifier available to one app."""

    def __init__(self) -> None:
        self.strategies: dict[str, StrategyFn] = {}
        self.job_kinds: dict[str, JobKind] = {}
        self.verifier: VerifierFn | None = None

    def register_strategy(self, name: str, fn: StrategyFn, *, replace: bool = False) -> None:
        if name not in STRATEGY_NAMES:
            raise ValueError(f"strategy name {name!r} is not one of {', '.join(STRATEGY_NAMES)} (schemas.StrategyName)")
        if name in self.strategies and not replace:
            raise ValueError(f"strategy {name!r} is already registered")
        _check_importable(fn, f"strategy {name}")
        self.strategies[name] = fn

    def register_job_kind(self, name: str, fn: JobFn, description: str = "", *, replace: bool = False) -> None:
        if name in self.job_kinds and not replace:
            raise ValueError(f"job kind {name!r} is already registered")
        _check_importable(fn, f"job kind {name}")
        self.job_kinds[name] = JobKind(name, fn, description)

    def set_verifier(self, fn: VerifierFn) -> None:
        _check_importable(fn, "verifier")
        self.verifier = fn

    def load_plugins(self, modules: Sequence[str]) -> None:
        for name in modules:
            mod = importlib.import_module(name)
            reg = getattr(mod, "register", None)
            if not callable(reg):
                raise TypeError(f"plugin {name!r} has no register(registry) function")
            reg(self)


def default_registry() -> Registry:
    """The built-ins: the ``kuga`` strategy, ``nlp``/``milp``/``galski``/``constant`` (api/strategies.py),
    the open-loop truth verifier (api/verifier.py) and the ``budget`` and ``comparison`` job kinds."""
    reg = Registry()
    reg.register_strategy("kuga", kuga_strategy)
    reg.register_job_kind("budget", budget_job, "propellant over N years, the scenario's strategy period by period")
    reg.register_job_kind("comparison", comparison_job, "the scenario planned by several strategies (plan level)")
    from api.strategies import (  # planner/analytics: kept out of import time
        constant_strategy,
        galski_strategy,
        milp_strategy,
        nlp_strategy,
    )
    from api.verifier import open_loop_truth_verifier

    reg.register_strategy("nlp", nlp_strategy)
    reg.register_strategy("milp", milp_strategy)
    reg.register_strategy("galski", galski_strategy)  # closed loop on the truth: ~50 s per simulated year
    reg.register_strategy("constant", constant_strategy)
    reg.set_verifier(open_loop_truth_verifier)
    return reg


# ==================================================================================================
# scenario building (shared by every strategy adapter)
# ==================================================================================================
@dataclass(frozen=True)
class ExplicitReference(ReferenceOrbit):
    """A reference given by mean elements: revolutions per nodal day follow from its secular rates."""

    @property
    def revs_per_day(self) -> float:
        return self.u_dot * self.nodal_day_s / (2.0 * math.pi)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "mean_elements",
            "ltdn": f"{int(self.ltdn_h):02d}:{round((self.ltdn_h % 1) * 60):02d}",
            "semi_major_axis_m": self.a_m,
            "inclination_deg": math.degrees(self.i_rad),
            "eccentricity_x": self.ex,
            "eccentricity_y": self.ey,
            "raan_rate_deg_per_day": math.degrees(self.raan_dot) * SECONDS_PER_DAY,
            "nodal_day_s": self.nodal_day_s,
            "revolutions_per_nodal_day": self.revs_per_day,
        }


def build_satellite(spec: PlanRequest) -> tuple[Satellite, str]:
    s = spec.satellite
    if isinstance(s, SatellitePreset):
        sat = satellite_preset(s.name)
        if s.mass_kg is not None:
            sat = sat.with_mass(s.mass_kg)
        return sat, s.object_id
    return Satellite(name=s.name, mass_kg=s.mass_kg, drag_area_m2=s.drag_area_m2, cd=s.cd, srp_area_m2=s.srp_area_m2,
                     cr=s.cr, isp_s=s.isp_s, thrust_n=s.thrust_n, calibration="user parameters"), s.object_id


def build_reference(spec: PlanRequest) -> ReferenceOrbit:
    r = spec.reference
    if isinstance(r, MeanElementsReference):
        a, i = r.semi_major_axis_m, math.radians(r.inclination_deg)
        rates = secular_rates(a, math.hypot(r.eccentricity_x, r.eccentricity_y), i)
        nodal_day = 2.0 * math.pi / (OMEGA_EARTH - rates.raan_dot)
        revs = rates.u_dot * nodal_day / (2.0 * math.pi)
        return ExplicitReference(int(revs), 0, 1, parse_local_time(r.ltdn), a, i, r.eccentricity_x, r.eccentricity_y,
                                 rates.raan_dot, rates.u_dot, nodal_day)
    return design_reference(r.N, r.P, r.Q, parse_local_time(r.ltdn))


def _midnight(t: datetime) -> datetime:
    t = t.astimezone(UTC)
    return datetime(t.year, t.month, t.day, tzinfo=UTC)


def build_profile(spec: PlanRequest, span_days: float | None = None) -> SolarProfile:
    """The solar profile covering the epoch .. epoch + span (default the horizon), sliced to that span."""
    span = spec.horizon_days if span_days is None else span_days
    epoch = spec.epoch
    start = _midnight(epoch)
    need = int(math.ceil((epoch - start).total_seconds() / SECONDS_PER_DAY + span)) + 2  # days, with margin
    p = spec.solar_profile
    if isinstance(p, PresetProfile):
        return profile_preset(p.name, start=start, days=need)
    if isinstance(p, CelestrakProfile):
        prof = from_celestrak(p.start, (p.end - p.start).days + 1)
    else:
        prof = _inline_profile(p)
    first = (start - prof.start).days
    if first < 0:
        raise InputError(f"solar_profile: starts {prof.start.date().isoformat()}, after the epoch {epoch.isoformat()}")
    return prof.slice_days(first, min(need, prof.n_days - first))


def _inline_profile(p: InlineProfile) -> SolarProfile:
    records: list[dict[str, Any]] = []
    for d in p.days:
        rec: dict[str, Any] = {"date": d.date.isoformat(), "f107_sfu": d.f107_sfu}
        if d.f107a_sfu is not None:
            rec["f107a_sfu"] = d.f107a_sfu
        if d.ap_3h is not None:
            rec["ap_3h"] = list(d.ap_3h)
        elif d.ap is not None:
            rec["ap"] = d.ap
        elif d.kp is not None:  # ap from the standard table; Kp is recomputed from it (the same table)
            rec["ap"] = float(ap_from_kp(d.kp))
        records.append(rec)
    flag = ValueFlag.PREDICTED if p.flag == "predicted" else ValueFlag.OBSERVED
    return from_records(records, name=p.name, source=f"inline series in the request ({p.flag})", flag=flag)


def _initial_state(spec: PlanRequest, sat: Satellite, ref: ReferenceOrbit,
                   epoch: datetime) -> tuple[np.ndarray, NonSingular, ReferenceTrack, float]:
    from models.propagator import ForceModel, TruthPropagator
    from models.truth import initial_state_on_reference, mean_elements_numerical, node_raan_for_local_time

    st = spec.initial_state
    raan0 = node_raan_for_local_time(ref, epoch)
    revs = ref.revs_per_day
    d0 = st.drift_m
    if isinstance(st, OnReferenceState):
        u_ref0 = math.radians(st.argument_of_latitude_deg)
        du = d0 * revs / R_EARTH
        ini = initial_state_on_reference(ref, epoch, u_ref0 + du)
        return np.asarray(ini.y0, dtype=float), ini.mean, ReferenceTrack(ref, raan0, u_ref0), d0
    if isinstance(st, ElementsState):
        e = st.eccentricity
        m = math.radians(st.mean_anomaly_deg)
        kep = Keplerian(st.semi_major_axis_m, e, math.radians(st.inclination_deg), math.radians(st.raan_deg),
                        math.radians(st.arg_of_perigee_deg), true_from_mean(m, e))
        r, v = cartesian_from_keplerian(kep)
        y0 = np.concatenate([r, v])
    elif isinstance(st, CartesianState):
        y0 = np.array([*st.position_m, *st.velocity_mps], dtype=float)
    else:  # pragma: no cover - the discriminated union has three members
        raise InputError(f"initial_state.kind = {st.kind!r} is unknown")
    cons = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), sat, epoch)
    avg = mean_elements_numerical(cons, y0)
    if not (np.all(np.isfinite(avg.as_array())) and 0.0 < avg.a_m):
        raise InputError("initial_state: the state does not average to finite mean elements (not a bound LEO orbit)")
    # One-orbit averages of osculating elements differ from the model's (Brouwer) mean elements at O(J2²):
    # tens of metres in a, i.e. hundreds of m/day of spurious drift. Measure that bias on the reference
    # state itself (same epoch and phase) and remove it.
    on_ref = initial_state_on_reference(ref, epoch, avg.u_rad)
    ref_avg = mean_elements_numerical(cons, on_ref.y0)
    bias = np.array(ref_avg.as_array()) - np.array(on_ref.mean.as_array())
    bias[4:] = (bias[4:] + math.pi) % (2.0 * math.pi) - math.pi
    mean = NonSingular(*(np.array(avg.as_array()) - bias).tolist())
    d_raan = (mean.raan_rad - raan0 + math.pi) % (2.0 * math.pi) - math.pi
    if abs(math.degrees(d_raan)) > MAX_RAAN_OFFSET_DEG:
        raise InputError(
            f"initial_state.raan: the mean node {math.degrees(mean.raan_rad):.3f} deg is "
            f"{math.degrees(d_raan):+.3f} deg from the reference node at LTDN {ref.ltdn_h:.2f} h "
            f"({math.degrees(raan0):.3f} deg); allowed range ±{MAX_RAAN_OFFSET_DEG:g} deg"
        )
    u_ref0 = mean.u_rad - (d0 / R_EARTH - d_raan) * revs
    return y0, mean, ReferenceTrack(ref, raan0, u_ref0), d0


def build_scenario(spec: PlanRequest, *, with_profile: bool = True) -> Scenario:
    """Resolve a request into physics (``InputError`` for anything the models reject)."""
    sat, object_id = build_satellite(spec)
    ref = build_reference(spec)
    epoch = spec.epoch.astimezone(UTC)
    try:
        profile = build_profile(spec) if with_profile else None
    except InputError as exc:
        msg = str(exc)
        raise InputError(msg if msg.startswith("solar_profile") else f"solar_profile: {msg}") from exc
    y0, mean0, track, d0 = _initial_state(spec, sat, ref, epoch)
    return Scenario(
        satellite=sat, object_id=object_id, ref=ref, epoch=epoch, horizon_s=spec.horizon_days * SECONDS_PER_DAY,
        band_m=(spec.deadband.min_m, spec.deadband.max_m), eccentricity_tolerance=spec.eccentricity_tolerance,
        fuel_budget_kg=spec.fuel_budget_kg, profile=profile, y0=y0, mean0=mean0, track=_anchor(track, mean0),
        drift0_m=d0,
    )


def _drift(track: ReferenceTrack, t: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Galski Eq 1 on the continuous mean RAAN and u of the mean-element model, *without* wrapping: the
    track is anchored within half a turn of the initial state (:func:`build_scenario`), so a slow node
    drift (luni-solar inclination change) that the phase compensates never shows as a 2πR/(N+P/Q) jump."""
    ref = track.ref
    d_raan = xs[:, 4] - (track.raan0_rad + ref.raan_dot * t)
    d_u = xs[:, 5] - (track.u0_rad + ref.u_dot * t)
    return np.asarray(R_EARTH * (d_raan + d_u / ref.revs_per_day), dtype=float)


def _anchor(track: ReferenceTrack, mean0: NonSingular) -> ReferenceTrack:
    """The same reference track with its angles within half a turn of the state's (for :func:`_drift`)."""
    two_pi = 2.0 * math.pi
    raan0 = track.raan0_rad + two_pi * round((mean0.raan_rad - track.raan0_rad) / two_pi)
    u0 = track.u0_rad + two_pi * round((mean0.u_rad - track.u0_rad) / two_pi)
    return ReferenceTrack(track.ref, raan0, u0)


# ==================================================================================================
# the kuga strategy: Kuga's law cycle by cycle on the mean-element prediction
# ==================================================================================================
KUGA_MODEL = ("mean-element model (J2/J2²/J4 secular rates, frozen-eccentricity rotation, orbit-averaged "
              "NRLMSIS drag from the request's profile, luni-solar i/RAAN drift): the planner's own model, "
              "not an independent closed-loop check")
SAMPLE_MIN_S = 6 * 3600.0  # s, finest sampling of the prediction (boundary crossings interpolated)
CHUNK_S = 60 * SECONDS_PER_DAY  # s, propagation chunk while looking for the next boundary crossing
DECAY_FLOOR_MPS = -1e-9  # m/s: a decay slower than 0.09 mm/day is treated as this (laws need a < 0)


def _drift_rate(me: Any, track: ReferenceTrack, t: float, x: np.ndarray) -> float:
    """dD/dt [m/s] of the mean state ``x`` at ``t`` (Galski Eq 1 differentiated with the model's rates)."""
    r = me.rates(float(t), x)
    ref = track.ref
    return float(R_EARTH * ((r[4] - ref.raan_dot) + (r[5] - ref.u_dot) / ref.revs_per_day))


def _crossing(me: Any, track: ReferenceTrack, bound: float, t0: float, x0: np.ndarray, d0: float, t1: float,
              d1: float) -> tuple[float, np.ndarray, float]:
    """Time, state and D where the drift crosses ``bound`` between samples (regula falsi, to 0.1 m)."""
    lo_t, lo_d, hi_t, hi_d = t0, d0, t1, d1
    t_c, x_c, d_c = t0, x0, d0
    for _ in range(6):
        frac = min(1.0, max(0.0, (bound - lo_d) / (hi_d - lo_d))) if hi_d != lo_d else 0.0
        t_c = lo_t + frac * (hi_t - lo_t)
        x_c = me.propagate(x0, np.array([t_c]), t0_s=t0)[0] if t_c > t0 + 1e-3 else x0
        d_c = float(_drift(track, np.array([t_c]), x_c[None, :])[0])
        if abs(d_c - bound) < 0.1 or t_c <= t0 + 1e-3:
            break
        if (d_c - bound) * (lo_d - bound) > 0.0:
            lo_t, lo_d = t_c, d_c
        else:
            hi_t, hi_d = t_c, d_c
    return t_c, x_c, d_c


def _cycle_decay(me: Any, track: ReferenceTrack, x: np.ndarray, t: float, t_max: float, a_ref: float,
                 deadband_m: float) -> tuple[float, float]:
    """``(ȧ_eff, ȧ_drag)`` [m/s] predicted for the coming cycle from the mean-element model.

    ȧ_drag is the mean of the model's da/dt along the profile (at a = a_ref). ȧ_eff is the decay rate
    that, in Kuga's Eq 7 ``L = K(δa t + ȧ t²/2)``, gives the ground-track acceleration the model
    predicts: ``ȧ_eff = −D̈/K`` from a quadratic fit of the free drift over the cycle, so it also carries
    the luni-solar inclination drift acting through Ω̇(i) (DESIGN.md: ~10 % of the drag term). The
    cycle length is iterated with Kuga's optimal law (Eq 12).
    """
    from planner import kuga

    k_gain = kuga.drift_gain_per_s(a_ref)
    cycle = 30.0 * SECONDS_PER_DAY
    adot_eff = adot_drag = DECAY_FLOOR_MPS
    for _ in range(2):
        t1 = max(t + SECONDS_PER_DAY, min(t + cycle, t_max))
        ts = np.linspace(t, t1, max(5, int(round((t1 - t) / SECONDS_PER_DAY)) + 1))
        xe = np.array(x, dtype=float)
        xe[0] = a_ref
        adot_drag = min(float(np.mean([me.rates(float(tt), xe)[0] for tt in ts])), DECAY_FLOOR_MPS)
        xs = me.propagate(xe, ts[1:], t0_s=t)
        d = _drift(track, ts, np.vstack([xe[None, :], xs]))
        ddot = 2.0 * float(np.polyfit(ts - t, d, 2)[0])
        adot_eff = min(-ddot / k_gain, DECAY_FLOOR_MPS)
        cycle = min(kuga.optimal(adot_eff, deadband_m, a_ref).interval_s, 400.0 * SECONDS_PER_DAY)
    return adot_eff, adot_drag


def _eccentricity_correction(dev: tuple[float, float], delta_a: float, a: float,
                             tol: float) -> tuple[str, float, float]:
    """(kind, Δe_x, Δe_y) for a maneuver of Δa when the mean e-vector is ``dev`` off the frozen point.

    A single tangential burn changes e by |Δa|/a in a direction chosen by where it burns, at no extra
    cost: aimed at the frozen point it is used when the residual stays within tol/2. Otherwise two
    burns (Kuga Eqs 46-53): the full correction is free while |Δe| <= |Δa|/a; beyond that only what
    brings |e - e_f| back to tol/2 is bought (degenerate case, Eq 53).
    """
    mag = math.hypot(*dev)
    free = abs(delta_a) / a
    ux, uy = ((-dev[0] / mag, -dev[1] / mag) if mag > 0.0 else (1.0, 0.0))
    if abs(mag - free) <= 0.5 * tol:  # a single burn aimed at the frozen point leaves |mag - free|
        return "single", free * ux, free * uy
    if mag < free:  # full correction, free of charge (|Δe| <= |Δa|/a)
        return "two-burn", -dev[0], -dev[1]
    if mag <= tol:  # still inside the tolerance: the free single burn reduces the deviation
        return "single", free * ux, free * uy
    want = mag - 0.5 * tol  # buy only what brings |e - e_f| back to tol/2
    return "two-burn", want * ux, want * uy


def kuga_strategy(req: PlanRequest) -> PlanOutcome:
    """Open-loop schedule from Kuga's laws (planner.kuga) on the mean-element prediction.

    From the initial state the mean elements are propagated (models.mean_elements, the request's
    profile and satellite) until the ground track D reaches a dead-band boundary moving outwards
    (crossing interpolated between samples). There the decay rate predicted for the coming cycle
    (:func:`_cycle_decay`) and ξ, ε, the minimum cycle go to ``kuga.select_strategy``: at the east
    (upper, D_max) boundary the optimal (Eq 11), conservative (Eq 18) or relaxed offset; at the west
    boundary the left-boundary law (Eq 40). The semi-major axis is changed to that offset (Δa = offset −
    current offset) by one tangential burn or two (``planner.two_burn``), with the eccentricity pulled
    toward the frozen point (:func:`_eccentricity_correction`); propellant from the rocket equation, the
    mass and ballistic coefficient updated. Repeated to the horizon. No navigation or execution errors:
    the prediction is the plan's own model (``prediction.model`` says so).
    """
    from models.mean_elements import MeanElementPropagator
    from models.truth import InitialState, default_truth, radius_profile
    from planner import kuga
    from planner.two_burn import single_tangential, two_burn

    sc = build_scenario(req)
    if sc.profile is None:  # pragma: no cover - build_scenario(with_profile=True)
        raise InputError("solar_profile: missing")
    ref, track = sc.ref, sc.track
    a_ref = ref.a_m
    lo, hi = sc.band_m
    width = hi - lo
    opts = req.kuga
    prop = default_truth(sc.satellite, sc.epoch, sc.profile, ref)
    ini = InitialState(sc.y0, sc.mean0, track)
    me = MeanElementPropagator(prop, radius_profile(ref, ini, sc.epoch))
    mass = sc.satellite.mass_kg
    me.set_mass(mass)
    t_max_profile = (sc.profile.end - sc.epoch).total_seconds()
    horizon = sc.horizon_s
    step = max(SAMPLE_MIN_S, horizon / MAX_SERIES_POINTS)
    k_gain = kuga.drift_gain_per_s(a_ref)
    period_s = 2.0 * math.pi / ref.u_dot
    lockout_s = max(opts.min_cycle_days * SECONDS_PER_DAY, period_s)  # no burn sooner after the last one
    skip_until = -1.0

    t = 0.0
    x = sc.x0.copy()
    d_now = float(_drift(track, np.array([0.0]), x[None, :])[0])
    ts: list[float] = [0.0]
    ds: list[float] = [d_now]
    das: list[float] = [float(x[0] - a_ref)]
    maneuvers: list[Maneuver] = []
    cycles: list[dict[str, Any]] = []
    infeasibility: Infeasibility | None = None
    status = PlanStatus.DEGRADED
    limit_hit = False
    while t < horizon - 1e-6 and infeasibility is None:
        t_end = min(horizon, t + CHUNK_S)
        grid = np.arange(t + step, t_end, step)
        grid = np.append(grid[grid < t_end - 1e-6], t_end)
        xs = me.propagate(x, grid, t0_s=t)
        dd = _drift(track, grid, xs)
        prev = np.concatenate(([d_now], dd[:-1]))
        out = (((dd > hi) & (dd > prev)) | ((dd < lo) & (dd < prev))) & (grid > skip_until)
        if not np.any(out):
            ts.extend(grid.tolist())
            ds.extend(dd.tolist())
            das.extend((xs[:, 0] - a_ref).tolist())
            t, x, d_now = float(grid[-1]), xs[-1].copy(), float(dd[-1])
            continue
        k = int(np.argmax(out))
        ts.extend(grid[:k].tolist())
        ds.extend(dd[:k].tolist())
        das.extend((xs[:k, 0] - a_ref).tolist())
        t_prev = float(grid[k - 1]) if k > 0 else t
        x_prev = xs[k - 1].copy() if k > 0 else x
        d_prev = float(prev[k])
        side = "right" if dd[k] > hi else "left"
        bound = hi if side == "right" else lo
        t_c, x_c, d_c = _crossing(me, track, bound, t_prev, x_prev, d_prev, float(grid[k]), float(dd[k]))

        adot, adot_drag = _cycle_decay(me, track, x_c, t_c, t_max_profile, a_ref, width)
        sel = kuga.select_strategy(adot, width, opts.decay_rate_uncertainty, opts.maneuver_accuracy_m, a_ref,
                                   opts.min_cycle_days * SECONDS_PER_DAY, at_left_boundary=side == "left")
        cycle_info: dict[str, Any] = {
            "epoch_s": t_c, "boundary": "east (D_max)" if side == "right" else "west (D_min)",
            "law": sel.strategy, "decay_rate_m_per_day": adot * SECONDS_PER_DAY,
            "drag_decay_rate_m_per_day": adot_drag * SECONDS_PER_DAY, "offset_m": sel.offset_m,
            "guaranteed_cycle_days": None if sel.guaranteed_interval_s is None
            else sel.guaranteed_interval_s / SECONDS_PER_DAY,
            "nominal_cycle_days": sel.optimal.interval_s / SECONDS_PER_DAY,
        }
        cycles.append(cycle_info)
        if not sel.feasible or sel.offset_m is None:
            inf = sel.infeasibility
            infeasibility = Infeasibility(
                constraint=inf.constraint if inf else "kuga_law", epoch_s=t_c,
                shortfall=inf.shortfall if inf else 0.0, unit=inf.unit if inf else "s",
                message=(inf.message if inf else sel.reason) + f" (at {_iso(sc.epoch, t_c).isoformat()})",
            )
            ts.append(t_c)
            ds.append(d_c)
            das.append(float(x_c[0] - a_ref))
            t, x = t_c, x_c
            break
        if len(maneuvers) >= MAX_MANEUVERS:
            limit_hit = True
            break
        a_c = float(x_c[0])
        d_rate = _drift_rate(me, track, t_c, x_c)
        delta_a = float(sel.offset_m + d_rate / k_gain)  # L' = -D' becomes K * offset (Kuga Eq 5)
        skip_until = t_c + lockout_s
        if abs(delta_a) < 1e-3:  # nothing to correct (1 mm of a)
            ts.append(t_c)
            ds.append(d_c)
            das.append(float(x_c[0] - a_ref))
            t, x, d_now = t_c, x_c, d_c
            continue
        e_f = frozen_eccentricity(a_c, float(x_c[3]))
        dev = (float(x_c[1]), float(x_c[2] - e_f))
        v = math.sqrt(MU_EARTH / a_c)
        kind, dex, dey = _eccentricity_correction(dev, delta_a, a_c, sc.eccentricity_tolerance)
        if kind == "single":
            dv1 = single_tangential(delta_a, a_c, v)
            u1 = math.atan2(dey, dex) if delta_a >= 0.0 else math.atan2(-dey, -dex)
            dv2, u2 = 0.0, (u1 + math.pi) % (2.0 * math.pi)
            u1 %= 2.0 * math.pi
        else:
            tb = two_burn(delta_a, dex, dey, a_c, v)
            dv1, dv2, u1, u2 = tb.dv1_mps, tb.dv2_mps, tb.u1_rad, tb.u2_rad
        p1 = propellant_for_dv(mass, abs(dv1), sc.satellite.isp_s)
        p2 = propellant_for_dv(mass - p1, abs(dv2), sc.satellite.isp_s)
        mass -= p1 + p2
        me.set_mass(mass)
        reason = (f"{sel.strategy} law at the {cycle_info['boundary']} boundary: predicted decay "
                  f"{adot * SECONDS_PER_DAY:.3f} m/day for the cycle, offset {sel.offset_m:.1f} m "
                  f"({'Kuga Eq 40' if side == 'left' else 'Kuga Eqs 11-12/18'}), {kind} burn")
        maneuvers.append(Maneuver(epoch_s=t_c, delta_a_m=delta_a, delta_ex=dex, delta_ey=dey, dv1_mps=dv1,
                                  dv2_mps=dv2, u1_rad=u1, u2_rad=u2, propellant_kg=p1 + p2, reason=reason))
        ts.append(t_c)
        ds.append(d_c)
        das.append(a_c - a_ref)
        x = x_c.copy()
        x[0] += delta_a
        x[1] += dex
        x[2] += dey
        t, d_now = t_c, d_c
        ts.append(t_c)
        ds.append(d_c)
        das.append(float(x[0] - a_ref))

    t_arr, d_arr = np.array(ts), np.array(ds)
    outside = bool(np.any((d_arr > hi + 1.0) | (d_arr < lo - 1.0)))
    laws = sorted({c["law"] for c in cycles})
    if infeasibility is not None:
        status = PlanStatus.INFEASIBLE
        message = f"Kuga's laws cannot keep the track in the band: {infeasibility.message}"
    elif limit_hit:
        status = PlanStatus.LIMIT
        message = f"stopped after {MAX_MANEUVERS} maneuvers"
    else:
        message = (f"analytic schedule, {len(maneuvers)} maneuvers (laws: {', '.join(laws) or 'none needed'}); "
                   "usable, not proven optimal over the horizon")
        if outside:
            message += "; the prediction leaves the band between maneuvers (see prediction)"
    plan = Plan(
        strategy="kuga", status=status, horizon_s=horizon, maneuvers=tuple(maneuvers), message=message,
        infeasibility=infeasibility,
        provenance={
            "solver": {"name": "kuga-analytic (planner.kuga.select_strategy per cycle)", "status": status.value,
                       "iterations": len(cycles)},
            "force_model": prop.force_model.describe(),
            "atmosphere": dict(prop.density.provenance),
        },
        diagnostics={"cycles": cycles, "sample_step_s": step,
                     "kuga_inputs": {"xi": opts.decay_rate_uncertainty, "epsilon_m": opts.maneuver_accuracy_m,
                                     "min_cycle_days": opts.min_cycle_days}},
    )
    prediction = DriftPrediction(KUGA_MODEL, t_arr, d_arr, np.array(das))
    return PlanOutcome(plan=plan, scenario=sc, prediction=prediction)


# ==================================================================================================
# presentation (runs in the worker): Plan -> PlanResult, the same for every strategy
# ==================================================================================================
def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("trackkeeper", "numpy", "scipy", "numba", "pymsis", "spaceweather", "pydantic", "fastapi"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "source tree" if pkg == "trackkeeper" else "not installed"
    return out


def request_hash(model: BaseModel) -> str:
    canonical = json.dumps(model.model_dump(mode="json"), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canonical.encode()).hexdigest()


def _finite_json(obj: Any) -> Any:
    """A JSON-ready copy with numpy scalars converted and non-finite floats replaced by None."""
    if isinstance(obj, Mapping):
        return {str(k): _finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite_json(obj.tolist())
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return f if math.isfinite(f) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _iso(epoch: datetime, t_s: float) -> datetime:
    return epoch + timedelta(seconds=float(t_s))


def _downsample(n: int, keep: int) -> np.ndarray:
    if n <= keep:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, keep)).astype(int))


_MANEUVER_FLOATS = ("epoch_s", "delta_a_m", "delta_ex", "delta_ey", "dv1_mps", "dv2_mps", "u1_rad", "u2_rad",
                    "propellant_kg")


def present_plan(req: PlanRequest, outcome: PlanOutcome, sc: Scenario,
                 verification: VerificationOut) -> PlanResult:
    """The response body of a plan: burns timed on the mean argument of latitude, propellant by the
    rocket equation (authoritative, whatever the strategy booked), the fuel-budget check, provenance."""
    plan = outcome.plan
    broken = [m for m in plan.maneuvers if not all(math.isfinite(float(getattr(m, f))) for f in _MANEUVER_FLOATS)]
    if broken:  # a strategy produced NaN/inf: report it, never a number
        plan = replace(plan, status=PlanStatus.NUMERICAL, maneuvers=(),
                       message=f"the {plan.strategy} strategy returned {len(broken)} maneuvers with non-finite values; "
                               f"no maneuver is reported ({plan.message})")
    sat = sc.satellite
    u0, u_rate = float(sc.mean0.u_rad), float(sc.ref.u_dot)
    mass = sat.mass_kg
    rows: list[ManeuverOut] = []
    spent = 0.0
    infeasibility = plan.infeasibility
    status = plan.status
    message = plan.message
    for idx, m in enumerate(sorted(plan.maneuvers, key=lambda mm: mm.epoch_s)):
        u_at = u0 + u_rate * m.epoch_s
        t1 = m.epoch_s + ((m.u1_rad - u_at) % (2.0 * math.pi)) / u_rate
        t2 = t1 + ((m.u2_rad - m.u1_rad) % (2.0 * math.pi)) / u_rate
        burns = []
        used = 0.0
        for tc, dv, u in ((t1, m.dv1_mps, m.u1_rad), (t2, m.dv2_mps, m.u2_rad)):
            if abs(dv) <= 0.0:
                continue
            dm = propellant_for_dv(mass - used, abs(dv), sat.isp_s)
            dur = burn_duration_s(mass - used, abs(dv), sat)
            used += dm
            burns.append({"center_epoch": _iso(sc.epoch, tc), "ignition_epoch": _iso(sc.epoch, tc - dur / 2.0),
                          "u_deg": math.degrees(u % (2.0 * math.pi)), "dv_mps": dv, "duration_s": dur,
                          "propellant_kg": dm})
        mass -= used
        spent += used
        rows.append(ManeuverOut(
            index=idx, epoch=_iso(sc.epoch, m.epoch_s), epoch_s=m.epoch_s,
            kind="single" if (m.dv1_mps == 0.0) != (m.dv2_mps == 0.0) else "two-burn",
            delta_a_m=m.delta_a_m, delta_ex=m.delta_ex, delta_ey=m.delta_ey, dv1_mps=m.dv1_mps, dv2_mps=m.dv2_mps,
            u1_deg=math.degrees(m.u1_rad % (2.0 * math.pi)), u2_deg=math.degrees(m.u2_rad % (2.0 * math.pi)),
            total_dv_mps=m.total_dv_mps, propellant_kg=used, mass_after_kg=mass, reason=m.reason,
            burns=burns,  # type: ignore[arg-type]
        ))
        if (sc.fuel_budget_kg is not None and spent > sc.fuel_budget_kg and infeasibility is None
                and status != PlanStatus.INFEASIBLE):
            status = PlanStatus.INFEASIBLE
            infeasibility = Infeasibility(
                constraint="fuel_budget", epoch_s=m.epoch_s, shortfall=spent - sc.fuel_budget_kg, unit="kg",
                message=(f"maneuver {idx} at {_iso(sc.epoch, m.epoch_s).isoformat()} brings the propellant used to "
                         f"{spent:.3f} kg > fuel_budget_kg {sc.fuel_budget_kg:g} kg"),
            )
            message = f"fuel budget exceeded: {infeasibility.message}; {message}"
    pred = None
    if outcome.prediction is not None:
        p = outcome.prediction
        lo, hi = sc.band_m
        d = np.asarray(p.drift_m, dtype=float)
        tt = np.asarray(p.t_s, dtype=float)
        if d.size and np.all(np.isfinite(d)) and np.all(np.isfinite(tt)):
            bad = (d > hi + 1.0) | (d < lo - 1.0)
            dt = np.diff(tt)
            outside_s = float(np.sum(dt[bad[1:] | bad[:-1]])) if d.size > 1 else 0.0
            keep = _downsample(d.size, MAX_SERIES_POINTS)
            pred = PredictionOut(model=p.model, t_days=(tt[keep] / SECONDS_PER_DAY).tolist(), drift_m=d[keep].tolist(),
                                 mean_a_offset_m=np.asarray(p.mean_a_offset_m, dtype=float)[keep].tolist(),
                                 min_drift_m=float(d.min()), max_drift_m=float(d.max()),
                                 inside_band=not bool(np.any(bad)), days_outside_band=outside_s / SECONDS_PER_DAY)
        else:
            status = PlanStatus.NUMERICAL
            message = f"the drift prediction is not finite; {message}"
    mean = sc.mean0
    initial = InitialStateOut(
        epoch=sc.epoch, position_m=tuple(float(v) for v in sc.y0[:3]),  # type: ignore[arg-type]
        velocity_mps=tuple(float(v) for v in sc.y0[3:]),  # type: ignore[arg-type]
        mean_semi_major_axis_m=mean.a_m, mean_ex=mean.ex, mean_ey=mean.ey,
        mean_inclination_deg=math.degrees(mean.i_rad), mean_raan_deg=math.degrees(mean.raan_rad % (2 * math.pi)),
        mean_argument_of_latitude_deg=math.degrees(mean.u_rad % (2 * math.pi)), mean_u_rate_rad_s=u_rate,
        drift_m=sc.drift0_m,
    )
    profile_prov: dict[str, Any] | None = sc.profile.provenance() if sc.profile is not None else None
    provenance: dict[str, Any] = {
        "versions": _versions(),
        "request_sha256": request_hash(req),
        "strategy": plan.strategy,
        "space_weather": profile_prov or {"kind": req.solar_profile.kind, "note": "profile not used by the strategy"},
        "random_seed": None,
        "computed_at": datetime.now(UTC).isoformat(),
        "api_version": API_VERSION,
        **_finite_json(plan.provenance),
        **_finite_json(outcome.provenance),
    }
    summary = PlanSummaryOut(
        maneuver_count=len(rows), total_dv_mps=float(sum(r.total_dv_mps for r in rows)), propellant_kg=spent,
        initial_mass_kg=sat.mass_kg, final_mass_kg=mass, fuel_budget_kg=sc.fuel_budget_kg,
        fuel_remaining_kg=None if sc.fuel_budget_kg is None else sc.fuel_budget_kg - spent,
        total_delta_a_m=float(sum(r.delta_a_m for r in rows)), horizon_days=req.horizon_days,
    )
    inf_out = None if infeasibility is None else InfeasibilityOut(
        constraint=infeasibility.constraint, epoch_s=infeasibility.epoch_s,
        shortfall=infeasibility.shortfall if math.isfinite(infeasibility.shortfall) else 0.0,
        unit=infeasibility.unit, message=infeasibility.message)
    return PlanResult(
        strategy=req.strategy, status=status.value, message=message, summary=summary,
        satellite=SatelliteOut(name=sat.name, object_id=sc.object_id, mass_kg=sat.mass_kg,
                               drag_area_m2=sat.drag_area_m2, cd=sat.cd, srp_area_m2=sat.srp_area_m2, cr=sat.cr,
                               isp_s=sat.isp_s, thrust_n=sat.thrust_n),
        reference=_finite_json(sc.ref.to_dict()), initial_state=initial, deadband_m=sc.band_m, maneuvers=rows,
        infeasibility=inf_out, count_lower_bound=plan.count_lower_bound, prediction=pred, verification=verification,
        provenance=provenance, diagnostics=_finite_json(plan.diagnostics),
    )


def _not_verified(reason: str) -> VerificationOut:
    return VerificationOut(status="not-available", method="none", message=reason)


def run_strategy(strategy: StrategyFn, verifier: VerifierFn | None, req: PlanRequest) -> PlanResult:
    """Strategy, then verifier, then presentation; numerical failures become a ``numerical`` plan."""
    try:
        outcome = strategy(req)
    except (ArithmeticError, RuntimeError) as exc:  # integration failures, overflow: a status, not a crash
        sc = build_scenario(req, with_profile=False)
        plan = Plan(strategy=req.strategy, status=PlanStatus.NUMERICAL, horizon_s=sc.horizon_s,
                    message=f"numerical failure in the {req.strategy} strategy: {type(exc).__name__}: {exc}")
        outcome = PlanOutcome(plan=plan, scenario=sc)
    sc = outcome.scenario or build_scenario(req, with_profile=False)
    if verifier is None:
        verification = _not_verified("no closed-loop verifier is registered in this build "
                                     "(analytics.closed_loop registers one); the prediction is the planner's model")
    else:
        try:
            verification = verifier(req, outcome)
        except (ArithmeticError, RuntimeError) as exc:
            verification = VerificationOut(status="error", method="closed-loop", message=f"{type(exc).__name__}: {exc}")
    try:
        return present_plan(req, outcome, sc, verification)
    except ValidationError as exc:  # a NaN/inf reached a typed field: never returned as a number
        plan = Plan(strategy=req.strategy, status=PlanStatus.NUMERICAL, horizon_s=sc.horizon_s,
                    message=f"the {req.strategy} strategy produced non-finite values: {exc.error_count()} fields")
        return present_plan(req, PlanOutcome(plan=plan, scenario=sc), sc, verification)


def execute_plan(strategy: StrategyFn, verifier: VerifierFn | None, request_json: str) -> dict[str, Any]:
    """Worker entry point of ``POST /v1/plans``: JSON in, JSON out."""
    req = PlanRequest.model_validate_json(request_json)
    return run_strategy(strategy, verifier, req).model_dump(mode="json")


# ==================================================================================================
# built-in job kinds (run in the worker)
# ==================================================================================================
def _strategy_from(ctx: JobContext, name: str) -> StrategyFn:
    fn = ctx.strategies.get(name)
    if fn is None:
        raise InputError(f"strategy: {name} is not available in this build")
    return fn


def budget_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """Propellant over ``years``: the scenario's strategy planned period after period of ``horizon_days``.

    Each period starts from the reference orbit at the ground-track position where the previous one
    ended (clamped into the band), with the mass left after the previous period. Preset profiles are
    regenerated per period from its start (they are one-period shapes); CelesTrak and inline profiles
    must cover the whole budget (checked at submission).
    """
    req = BudgetRequest.model_validate(inputs["request"])
    sc = req.scenario
    fn = _strategy_from(ctx, sc.strategy)
    total_days = req.years * DAYS_PER_YEAR
    period = sc.horizon_days
    n = int(math.ceil(total_days / period - 1e-9))
    base = sc.model_dump(mode="json")
    sat0, _ = build_satellite(sc)
    mass = sat0.mass_kg
    epoch = sc.epoch
    drift = sc.initial_state.drift_m
    periods: list[dict[str, Any]] = []
    spent = dv_total = 0.0
    count = 0
    exhausted_at: str | None = None
    space_weather: list[dict[str, Any]] = []
    ctx.progress(0.0, f"0/{n} periods")
    for k in range(n):
        days = min(period, total_days - k * period)
        body = dict(base)
        body["horizon_days"] = days
        body["fuel_budget_kg"] = None
        if k > 0:
            body["initial_state"] = {"kind": "on_reference", "epoch": epoch.isoformat(), "drift_m": drift}
        sat = dict(base["satellite"])
        sat["mass_kg"] = mass
        body["satellite"] = sat
        sub = PlanRequest.model_validate(body)
        result = run_strategy(fn, None, sub)
        periods.append({
            "index": k, "start": epoch.isoformat(), "days": days, "status": result.status,
            "maneuvers": result.summary.maneuver_count, "total_dv_mps": result.summary.total_dv_mps,
            "propellant_kg": result.summary.propellant_kg, "mass_start_kg": mass,
            "mass_end_kg": result.summary.final_mass_kg, "message": result.message,
        })
        sw = result.provenance.get("space_weather")
        if isinstance(sw, dict):
            space_weather.append(sw)
        spent += result.summary.propellant_kg
        dv_total += result.summary.total_dv_mps
        count += result.summary.maneuver_count
        mass = result.summary.final_mass_kg
        if sc.fuel_budget_kg is not None and exhausted_at is None and spent > sc.fuel_budget_kg:
            exhausted_at = epoch.isoformat()
        if result.prediction is not None and result.prediction.drift_m:
            drift = min(max(result.prediction.drift_m[-1], sc.deadband.min_m), sc.deadband.max_m)
        epoch = epoch + timedelta(days=days)
        ctx.progress((k + 1) / n, f"{k + 1}/{n} periods")
    return {
        "kind": "budget", "strategy": sc.strategy, "years": req.years, "period_days": period, "periods": periods,
        "maneuver_count": count, "total_dv_mps": dv_total, "total_propellant_kg": spent,
        "propellant_per_year_kg": spent / req.years, "initial_mass_kg": sat0.mass_kg, "final_mass_kg": mass,
        "fuel_budget_kg": sc.fuel_budget_kg,
        "within_budget": None if sc.fuel_budget_kg is None else spent <= sc.fuel_budget_kg,
        "budget_exceeded_in_period_starting": exhausted_at,
        "provenance": {"versions": _versions(), "request_sha256": request_hash(req), "random_seed": None,
                       "space_weather": [space_weather[0], space_weather[-1]] if space_weather else [],
                       "method": "strategy planned per period from the reference orbit; drift carried over; "
                                 "no closed-loop verification"},
    }


def comparison_job(inputs: dict[str, Any], ctx: JobContext) -> dict[str, Any]:
    """The scenario planned by each requested strategy; counts, ΔV, propellant and predicted band use."""
    req = ComparisonRequest.model_validate(inputs["request"])
    rows: list[dict[str, Any]] = []
    for k, name in enumerate(req.strategies):
        sub = PlanRequest.model_validate({**req.scenario.model_dump(mode="json"), "strategy": name})
        result = run_strategy(_strategy_from(ctx, name), ctx.verifier, sub)
        pred = result.prediction
        rows.append({
            "strategy": name, "status": result.status, "message": result.message,
            "maneuver_count": result.summary.maneuver_count, "total_dv_mps": result.summary.total_dv_mps,
            "propellant_kg": result.summary.propellant_kg,
            "predicted_min_drift_m": None if pred is None else pred.min_drift_m,
            "predicted_max_drift_m": None if pred is None else pred.max_drift_m,
            "predicted_inside_band": None if pred is None else pred.inside_band,
            "verification": result.verification.status,
        })
        ctx.progress((k + 1) / len(req.strategies), f"{name} planned")
    return {"kind": "comparison", "level": "plan (each strategy's own prediction; closed loop when a verifier is "
                                          "registered)", "rows": rows,
            "provenance": {"versions": _versions(), "request_sha256": request_hash(req), "random_seed": None}}


# ==================================================================================================
# the service (server side)
# ==================================================================================================
def _plan_links(plan_id: str) -> Links:
    base = f"/v1/plans/{plan_id}"
    return Links(self=base, report=f"{base}/report", opm=f"{base}/opm")


def _plan_response(row: PlanRow) -> PlanResponse:
    return PlanResponse.model_validate({**row.result, "id": row.id, "created": row.created, "request": row.inputs,
                                        "links": _plan_links(row.id).model_dump()})


def _job_response(row: JobRow) -> JobResponse:
    return JobResponse(
        id=row.id, kind=row.kind, status=row.status, progress=row.progress,  # type: ignore[arg-type]
        message=row.message, created=datetime.fromisoformat(row.created),
        started=None if row.started is None else datetime.fromisoformat(row.started),
        finished=None if row.finished is None else datetime.fromisoformat(row.finished), attempts=row.attempts,
        result=row.result, error=None if row.error is None else JobError.model_validate(row.error),
        links=Links(self=f"/v1/jobs/{row.id}"),
    )


class PlanService:
    """Plans, jobs and health over one data directory. ``start()`` before use, ``stop()`` after."""

    def __init__(self, settings: Settings, registry: Registry | None = None) -> None:
        self.settings = settings
        self.registry = registry or default_registry()
        self.registry.load_plugins(settings.plugins)
        self._storage: Storage | None = None
        self._runner: JobRunner | None = None
        self._gate: PlanGate | None = None
        self.recovered: dict[str, int] = {"interrupted": 0, "requeued": 0}

    # --- lifecycle ---------------------------------------------------------------------------------
    def start(self) -> None:
        """Open the database (recovery after a crash), start the engine; queued jobs run again."""
        storage = Storage(self.settings.data_dir)
        before = len(storage.jobs_with_status("running"))
        queued = storage.recover()
        self.recovered = {"interrupted": before, "requeued": len(queued)}
        if before or queued:
            log.warning("start-up recovery: %d interrupted job(s) marked, %d queued job(s) submitted again",
                        before, len(queued))
        try:
            runner = JobRunner(storage, workers=self.settings.workers, scheduler=self.settings.scheduler,
                               task_retries=self.settings.task_retries, job_slots=self.settings.job_slots,
                               resolve=self._resolve)
        except BaseException:
            storage.close()
            raise
        self._storage = storage
        self._runner = runner
        self._gate = PlanGate(runner, storage, self.settings.max_queued_jobs, self.settings.retry_after_s)
        runner.wake()
        atexit.register(self._hand_back_at_exit)

    def begin_drain(self) -> None:
        """Graceful shutdown has begun (SIGTERM): refuse new work (503), let work in flight finish within
        ``shutdown_grace_s``; queued jobs stay queued for the next start."""
        if self._gate is not None:
            self._gate.drain(self.settings.shutdown_grace_s)
        if self._runner is not None:
            self._runner.drain()

    def stop(self) -> None:
        """Stop: running jobs get what is left of the grace period, then are handed back (``queued``)."""
        grace = self.settings.shutdown_grace_s
        if self._gate is not None:
            grace = self._gate.grace_left(grace)
            self._gate.stopping.set()
        if self._runner is not None:
            handed = self._runner.shutdown(grace)
            if handed:
                log.warning("stop: %d running job(s) handed back, queued for the next start", len(handed))
            self._runner = None
        if self._storage is not None:
            self._storage.requeue_running("handed back at a server stop; runs again at the next start")
            self._storage.close()
            self._storage = None
        atexit.unregister(self._hand_back_at_exit)

    def _hand_back_at_exit(self) -> None:
        """A forced exit (a second signal skips the lifespan shutdown): never leave ``running`` rows."""
        if self._storage is not None:
            try:
                self._storage.requeue_running("handed back at a forced server exit; runs again at the next start")
                self._storage.close()
            except Exception:  # pragma: no cover - best effort at interpreter exit
                pass

    def _resolve(self, row: JobRow) -> tuple[JobFn, dict[str, Any]] | None:
        jk = self.registry.job_kinds.get(row.kind)
        if jk is None:
            return None
        return jk.fn, {"strategies": dict(self.registry.strategies), "verifier": self.registry.verifier}

    @property
    def storage(self) -> Storage:
        if self._storage is None:
            raise Unavailable("the service is not started")
        return self._storage

    @property
    def runner(self) -> JobRunner:
        if self._runner is None:
            raise Unavailable("the service is not started")
        return self._runner

    @property
    def gate(self) -> PlanGate:
        if self._gate is None:
            raise Unavailable("the service is not started")
        return self._gate

    # --- checks ------------------------------------------------------------------------------------
    def _strategy(self, name: str, loc: Sequence[str | int]) -> StrategyFn:
        fn = self.registry.strategies.get(name)
        if fn is None:
            avail = sorted(self.registry.strategies)
            raise _rejected(".".join(str(p) for p in loc[1:]), loc, name, avail,
                            f"strategy {name} is not available in this build (available: {', '.join(avail)})",
                            "strategy_unavailable")
        return fn

    def _check_plan_limits(self, req: PlanRequest, loc: Sequence[str | int]) -> None:
        lim = self.settings.max_horizon_days
        if req.horizon_days > lim:
            where = [*loc, "horizon_days"]
            raise _rejected(".".join(str(p) for p in where[1:]), where, req.horizon_days, f"(0, {lim:g}] days",
                            f"horizon_days = {req.horizon_days:g} days is beyond this server's limit {lim:g} days",
                            "limit_exceeded")

    # --- plans -------------------------------------------------------------------------------------
    def create_plan(self, req: PlanRequest, idempotency_key: str | None,
                    gone: threading.Event | None = None) -> tuple[PlanResponse, bool]:
        """Plan (on the engine), store and return ``(plan, replayed)``; nothing is stored if rejected.

        Admission before work: limits, strategy, a plan slot (429 beyond ``max_queued_jobs``) and the
        Idempotency-Key claim (422 at once for a different body; a request with the key of a plan in
        progress waits for that one). The computation is stopped on ``plan_timeout_s`` (503) or when
        ``gone`` is set (the client disconnected)."""
        self._check_plan_limits(req, ["body"])
        fn = self._strategy(req.strategy, ["body", "strategy"])
        h = request_hash(req)
        gate = self.gate
        plan_id = f"pln_{uuid.uuid4().hex}"

        def compute() -> str:
            try:
                raw = gate.run(execute_plan, (fn, self.registry.verifier, req.model_dump_json()),
                               self.settings.plan_timeout_s, gone)
            except InputError as exc:
                raise input_error_rejection(exc) from exc
            result = PlanResult.model_validate(raw)
            return self.storage.insert_plan(plan_id, utc_now(), req.strategy, result.status,
                                            req.model_dump(mode="json"), result.model_dump(mode="json"),
                                            result.provenance, h, idempotency_key)

        if idempotency_key is not None:  # a stored plan is replayed without taking a slot
            try:
                rec = self.storage.idempotency_lookup("plans", idempotency_key)
            except IdempotencyConflict as exc:  # pragma: no cover - lookup never raises it
                raise self._conflict(exc) from exc
            if rec is not None:
                if rec.body_hash != h:
                    raise self._conflict(IdempotencyConflict(idempotency_key, rec.resource_id))
                if self.storage.get_plan(rec.resource_id) is not None:
                    return self.get_plan(rec.resource_id), True
        gate.admit()  # a slot first (429 at once when full), then the case checks that cost
        try:
            self._admit(req, req.horizon_days, ["body"])
            if idempotency_key is None:
                stored, replayed = compute(), False
            else:
                stored, replayed = gate.once("plans", idempotency_key, h, plan_id, compute, (Rejected,))
        except IdempotencyConflict as exc:
            raise self._conflict(exc) from exc
        finally:
            gate.release()
        return self.get_plan(stored), replayed

    def _replay(self, scope: str, key: str, body_hash: str) -> str | None:
        rec = self.storage.idempotency_lookup(scope, key)
        if rec is None:
            return None
        if rec.body_hash != body_hash:
            raise self._conflict(IdempotencyConflict(key, rec.resource_id))
        return rec.resource_id

    @staticmethod
    def _conflict(exc: IdempotencyConflict) -> Rejected:
        return _rejected("Idempotency-Key", ["header", "Idempotency-Key"], exc.key, "a new key for a different body",
                         f"Idempotency-Key {exc.key!r} was already used with a different request body "
                         f"(resource {exc.resource_id})", "idempotency_key_reused")

    def get_plan(self, plan_id: str) -> PlanResponse:
        row = self.storage.get_plan(plan_id)
        if row is None:
            raise NotFound(f"plan {plan_id} not found")
        return _plan_response(row)

    def list_plans(self, limit: int, offset: int) -> PlanPage:
        rows, total = self.storage.list_plans(limit, offset)
        items = [PlanListItem(id=r["id"], created=datetime.fromisoformat(r["created"]), strategy=r["strategy"],
                              status=r["status"], maneuver_count=int(r["maneuver_count"] or 0),
                              propellant_kg=float(r["propellant_kg"] or 0.0),
                              horizon_days=float(r["horizon_days"] or 0.0),
                              links=_plan_links(r["id"])) for r in rows]
        nxt = f"/v1/plans?limit={limit}&offset={offset + limit}" if offset + limit < total else None
        return PlanPage(items=items, total=total, limit=limit, offset=offset, next=nxt)

    def plan_report(self, plan_id: str) -> str:
        from api.report import render_report

        return render_report(self.get_plan(plan_id))

    def plan_opm(self, plan_id: str) -> str:
        from api.opm import plan_to_opm, validate_opm

        text = plan_to_opm(self.get_plan(plan_id))
        problems = validate_opm(text)
        if problems:  # a bug, never a user error
            raise RuntimeError(f"generated OPM does not validate: {'; '.join(problems)}")
        return text

    # --- jobs --------------------------------------------------------------------------------------
    def submit_budget(self, req: BudgetRequest, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        self._check_plan_limits(req.scenario, ["body", "scenario"])
        self._strategy(req.scenario.strategy, ["body", "scenario", "strategy"])
        lim = self.settings.max_budget_years
        if req.years > lim:
            raise _rejected("years", ["body", "years"], req.years, f"(0, {lim}] years",
                            f"years = {req.years:g} is beyond this server's limit {lim} years", "limit_exceeded")
        periods = math.ceil(req.years * DAYS_PER_YEAR / req.scenario.horizon_days)
        if periods > 1000:
            raise _rejected("scenario.horizon_days", ["body", "scenario", "horizon_days"], req.scenario.horizon_days,
                            f">= {req.years * DAYS_PER_YEAR / 1000:.2f} days",
                            f"{periods} planning periods of horizon_days; at most 1000", "limit_exceeded")
        return self._submit_job("budget", req, idempotency_key)

    def submit_comparison(self, req: ComparisonRequest, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        self._check_plan_limits(req.scenario, ["body", "scenario"])
        for k, name in enumerate(req.strategies):
            self._strategy(name, ["body", "strategies", k])
        return self._submit_job("comparison", req, idempotency_key)

    def _submit_job(self, kind: str, req: BaseModel, idempotency_key: str | None) -> tuple[JobResponse, bool]:
        """Queue a job (202): the key and the row in one transaction, at most ``max_queued_jobs`` per kind."""
        jk = self.registry.job_kinds.get(kind)
        if jk is None:
            raise _rejected("kind", ["path"], kind, sorted(self.registry.job_kinds),
                            f"job kind {kind} is not available in this build", "job_kind_unavailable")
        h = request_hash(req)
        if idempotency_key is not None:
            replay = self._replay(f"jobs:{kind}", idempotency_key, h)
            if replay is not None:
                return self.get_job(replay), True
        if isinstance(req, BudgetRequest):
            total_days = req.years * DAYS_PER_YEAR
            if not total_days >= MIN_HORIZON_DAYS:
                lo = MIN_HORIZON_DAYS / DAYS_PER_YEAR
                raise _rejected("years", ["body", "years"], req.years, f"[{lo:.3g}, {self.settings.max_budget_years}] "
                                f"years", f"years = {req.years:g} is shorter than one planning step "
                                f"({MIN_HORIZON_DAYS:g} days = {lo:.3g} years)", "limit_exceeded")
            self._admit(req.scenario, total_days, ["body", "scenario"])
        elif isinstance(req, ComparisonRequest):
            self._admit(req.scenario, req.scenario.horizon_days, ["body", "scenario"])
        if self.gate.draining:
            raise WorkLost("the server is shutting down; retry shortly", self.settings.retry_after_s)
        job_id = f"job_{uuid.uuid4().hex}"
        limit = self.settings.max_queued_jobs
        try:
            stored, created = self.storage.insert_job(job_id, kind, {"request": req.model_dump(mode="json")}, h,
                                                      idempotency_key, max_active=limit)
        except IdempotencyConflict as exc:
            raise self._conflict(exc) from exc
        except ActiveLimit as exc:
            raise QueueFull(f"{exc.active} {kind} jobs are queued or running, the limit of this server "
                            f"(max_queued_jobs = {limit}); retry later or cancel one (DELETE /v1/jobs/{{id}})",
                            self.settings.retry_after_s) from exc
        if created:
            self.runner.wake()
        return self.get_job(stored), not created

    @staticmethod
    def _admit(spec: PlanRequest, span_days: float, loc: Sequence[str | int]) -> None:
        """The checks the worker would make on the case (profile data cover the span, initial state near
        the reference node...), made here so a bad request is a 422 before any work or stored job."""
        try:
            build_scenario(spec, with_profile=False)
            if not isinstance(spec.solar_profile, PresetProfile):  # data that may end before the span does
                build_profile(spec, span_days)
        except InputError as exc:
            raise input_error_rejection(exc, loc) from exc

    def get_job(self, job_id: str) -> JobResponse:
        row = self.storage.get_job(job_id)
        if row is None:
            raise NotFound(f"job {job_id} not found")
        return _job_response(row)

    def cancel_job(self, job_id: str) -> JobResponse:
        """``DELETE /v1/jobs/{id}``: a queued job never runs, a running one is stopped (its worker restarted)."""
        row = self.storage.get_job(job_id)
        if row is None:
            raise NotFound(f"job {job_id} not found")
        if not self.runner.cancel(job_id):
            done = self.storage.get_job(job_id)
            raise Conflict(f"job {job_id} is already {done.status if done else row.status}; only queued or "
                           "running jobs can be cancelled")
        return self.get_job(job_id)

    # --- health ------------------------------------------------------------------------------------
    def health(self) -> HealthResponse:
        ok = self._storage is not None and self._storage.ping()
        avail = sorted(self.registry.strategies)
        return HealthResponse(
            status="ok" if ok else "degraded", version=API_VERSION, database="ok" if ok else "unavailable",
            strategies_available=avail, strategies_unavailable=[s for s in STRATEGY_NAMES if s not in avail],
            job_kinds=sorted(self.registry.job_kinds),
            verifier=None if self.registry.verifier is None else self.registry.verifier.__qualname__,
            limits=self.settings.limits(), auth_required_for_writes=self.settings.token is not None,
        )


# ==================================================================================================
# in-process use (command line, notebooks): the same request, no server
# ==================================================================================================
def plan_local(req: PlanRequest, registry: Registry | None = None, *,
               max_horizon_days: float | None = None) -> PlanResponse:
    """Plan in this process (no storage, no worker pool): what ``trackkeeper plan`` calls.

    Raises :class:`Rejected` (field, value, allowed range in ``.detail``) for requests the service
    would answer with 422, :class:`models.errors.InputError` never escapes.
    """
    reg = registry or default_registry()
    if max_horizon_days is not None and req.horizon_days > max_horizon_days:
        raise _rejected("horizon_days", ["body", "horizon_days"], req.horizon_days, f"(0, {max_horizon_days:g}] days",
                        f"horizon_days = {req.horizon_days:g} days is beyond the limit {max_horizon_days:g}",
                        "limit_exceeded")
    fn = reg.strategies.get(req.strategy)
    if fn is None:
        avail = sorted(reg.strategies)
        raise _rejected("strategy", ["body", "strategy"], req.strategy, avail,
                        f"strategy {req.strategy} is not available in this build", "strategy_unavailable")
    try:
        result = run_strategy(fn, reg.verifier, req)
    except InputError as exc:
        raise input_error_rejection(exc) from exc
    pid = f"local_{request_hash(req)[:16]}"
    return PlanResponse.model_validate({**result.model_dump(mode="json"), "id": pid, "created": utc_now(),
                                        "request": req.model_dump(mode="json"), "links": _plan_links(pid).model_dump()})


def _noop_progress(fraction: float, message: str = "") -> None:
    return None


def run_job_local(kind: str, req: BudgetRequest | ComparisonRequest,
                  progress: Callable[[float, str], None] | None = None,
                  registry: Registry | None = None) -> dict[str, Any]:
    """Run a job kind in this process (``trackkeeper budget`` / ``compare``): the job's result dict.

    ``progress(fraction, message)`` is called as the job advances (e.g. a rich progress bar).
    :class:`Rejected` for a strategy or job kind this build lacks; ``InputError`` is turned into it too.
    """
    reg = registry or default_registry()
    jk = reg.job_kinds.get(kind)
    if jk is None:
        raise _rejected("kind", ["kind"], kind, sorted(reg.job_kinds),
                        f"job kind {kind} is not available in this build", "job_kind_unavailable")
    names = [req.scenario.strategy] if isinstance(req, BudgetRequest) else list(req.strategies)
    for name in names:
        if name not in reg.strategies:
            raise _rejected("strategy", ["body", "strategy"], name, sorted(reg.strategies),
                            f"strategy {name} is not available in this build", "strategy_unavailable")
    ctx = JobContext(job_id=f"local_{kind}", progress=progress or _noop_progress, strategies=dict(reg.strategies),
                     verifier=reg.verifier)
    try:
        return jk.fn({"request": req.model_dump(mode="json")}, ctx)
    except InputError as exc:
        raise input_error_rejection(exc) from exc
