"""The case: satellite, reference orbit, solar profile, epoch, initial state and band, built once from a
plan request (``analytics.schema.PlanRequest``) for the server, the command line, the jobs and the benchmarks.

:func:`build_case` resolves the request into physics (SI inside, UTC epoch); anything the models reject is a
``models.errors.InputError`` naming the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

import numpy as np

from analytics.schema import (
    CartesianState,
    CelestrakProfile,
    ElementsState,
    InlineProfile,
    MeanElementsReference,
    OnReferenceState,
    OpmState,
    PlanRequest,
    PresetProfile,
    ReferenceSpec,
    SatellitePreset,
    SatelliteSpec,
    TleState,
)
from models.constants import OMEGA_EARTH, R_EARTH, SECONDS_PER_DAY
from models.drift import ReferenceTrack, drift_from_grid_m
from models.elements import (
    Keplerian,
    NonSingular,
    cartesian_from_keplerian,
    cartesian_from_nonsingular,
    nonsingular_from_cartesian,
    true_from_mean,
)
from models.errors import InputError
from models.reference import ReferenceOrbit, design_reference, parse_local_time, secular_rates
from models.satellite import Satellite
from models.satellite import preset as satellite_preset
from models.spaceweather import SolarProfile, ValueFlag, ap_from_kp, celestrak_coverage, from_celestrak, from_records
from models.spaceweather import preset as profile_preset

MAX_RAAN_OFFSET_DEG = 1.0  # deg: initial node allowed off the LTDN node (4 min of local time)


@dataclass(frozen=True)
class Case:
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
    def e0_dev(self) -> tuple[float, float]:
        """The initial mean e vector minus the reference's frozen point (the truth runs' e starts there)."""
        return float(self.mean0.ex - self.ref.ex), float(self.mean0.ey - self.ref.ey)

    @property
    def x0(self) -> np.ndarray:
        """Mean state for models.mean_elements: a, e_x, e_y, i, RAAN, u."""
        return np.asarray(self.mean0.as_array(), dtype=float)



# ==================================================================================================
# building the case (shared by every strategy)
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
    return satellite_from_spec(spec.satellite)


def satellite_from_spec(s: SatelliteSpec) -> tuple[Satellite, str]:
    """The satellite and its object id from the request's ``satellite`` member."""
    if isinstance(s, SatellitePreset):
        sat = satellite_preset(s.name)
        if s.mass_kg is not None:
            sat = sat.with_mass(s.mass_kg)
        return sat, s.object_id
    return Satellite(name=s.name, mass_kg=s.mass_kg, drag_area_m2=s.drag_area_m2, cd=s.cd, srp_area_m2=s.srp_area_m2,
                     cr=s.cr, isp_s=s.isp_s, thrust_n=s.thrust_n, calibration="user parameters"), s.object_id


def build_reference(spec: PlanRequest) -> ReferenceOrbit:
    return reference_from_spec(spec.reference)


def reference_from_spec(r: ReferenceSpec) -> ReferenceOrbit:
    """The reference orbit of the request's ``reference`` member."""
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
    if isinstance(p, CelestrakProfile):  # start/end default to the horizon (within the data's coverage)
        last_day = celestrak_coverage()[1]
        first_day = p.start or start.date()
        end_day = p.end or min(last_day, (start + timedelta(days=need - 1)).date())
        prof = from_celestrak(first_day, (end_day - first_day).days + 1)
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
        y0, mean = np.asarray(ini.y0, dtype=float), ini.mean
        if st.mean_a_offset_m:  # the osculating a moved by the offset (short-period terms change by O(J2 da/a))
            osc = nonsingular_from_cartesian(y0[:3], y0[3:])
            r, v = cartesian_from_nonsingular(NonSingular(osc.a_m + st.mean_a_offset_m, *osc.as_array()[1:].tolist()))
            y0 = np.concatenate([r, v])
            mean = NonSingular(mean.a_m + st.mean_a_offset_m, *mean.as_array()[1:].tolist())
        return y0, mean, ReferenceTrack(ref, raan0, u_ref0), d0
    if isinstance(st, ElementsState):
        e = st.eccentricity
        m = math.radians(st.mean_anomaly_deg)
        kep = Keplerian(st.semi_major_axis_m, e, math.radians(st.inclination_deg), math.radians(st.raan_deg),
                        math.radians(st.arg_of_perigee_deg), true_from_mean(m, e))
        r, v = cartesian_from_keplerian(kep)
        y0 = np.concatenate([r, v])
    elif isinstance(st, CartesianState):
        y0 = np.array([*st.position_m, *st.velocity_mps], dtype=float)
    elif isinstance(st, TleState | OpmState):
        from models.initial_state import state_from_opm, state_from_tle

        cs = state_from_tle(st.tle, st.epoch) if isinstance(st, TleState) else state_from_opm(st.opm)
        y0 = np.concatenate([cs.r_eci_m, cs.v_eci_mps])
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
    grid = getattr(spec.reference, "grid_node_longitude_deg", None)
    if grid is not None and "drift_m" not in st.model_fields_set:  # the caller's D, if given, overrides
        d0 = drift_from_grid_m(ref, epoch, mean.raan_rad, mean.u_rad, math.radians(grid))
    u_ref0 = mean.u_rad - (d0 / R_EARTH - d_raan) * revs
    return y0, mean, ReferenceTrack(ref, raan0, u_ref0), d0


def build_case(spec: PlanRequest, *, with_profile: bool = True) -> Case:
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
    return Case(
        satellite=sat, object_id=object_id, ref=ref, epoch=epoch, horizon_s=spec.horizon_days * SECONDS_PER_DAY,
        band_m=(spec.deadband.min_m, spec.deadband.max_m), eccentricity_tolerance=spec.eccentricity_tolerance,
        fuel_budget_kg=spec.fuel_budget_kg, profile=profile, y0=y0, mean0=mean0, track=_anchor(track, mean0),
        drift0_m=d0,
    )


def _anchor(track: ReferenceTrack, mean0: NonSingular) -> ReferenceTrack:
    """The same reference track with its angles within half a turn of the state's (see kuga_schedule.drift_along)."""
    two_pi = 2.0 * math.pi
    raan0 = track.raan0_rad + two_pi * round((mean0.raan_rad - track.raan0_rad) / two_pi)
    u0 = track.u0_rad + two_pi * round((mean0.u_rad - track.u0_rad) / two_pi)
    return ReferenceTrack(track.ref, raan0, u0)
