"""The plan data model: requests (a case and what to do with it) and the plan result, split by direction.

Below the API on purpose: the case is built from these models by ``analytics.case`` for the server, the
command line, the jobs and the benchmarks alike; ``api.schemas`` adds the HTTP envelopes (links, pages,
jobs, health, errors) and re-exports these.

Requests (``*Request`` and their parts) forbid unknown fields, accept only finite numbers
(``allow_inf_nan=False``), take numbers strictly (no ``"1.5"`` strings, no booleans) and bound every
number physically; the unit is in the field name and in the OpenAPI schema (``x-unit``). Cross-field
rules (dead-band order, profile coverage, consecutive dates) are field validators so the error names
the field. Responses (``*Out``, ``*Response``) are what the service returns and stores; their floats
are finite too.

:func:`describe_field` finds the allowed range of the field at an error location; the server uses it
to answer every 422 with the field path, the value and the allowed range.

Size (~900 lines): one module on purpose. The request models cross-reference each other in their validators
(the band against the state's D, the profile against the state's epoch and the horizon, the budget against the
satellite's mass), and the response models mirror the requests; split files would import each other in a
circle. Sections: satellite, reference, initial state, solar profile, constraints, requests, responses.
"""

from __future__ import annotations

import json
import math
import re
from datetime import UTC, date, datetime, timedelta
from typing import Annotated, Any, Literal, Union, get_args

from pydantic import (
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError, PydanticUndefined

from models.errors import InputError
from models.satellite import preset as satellite_preset
from models.spaceweather import celestrak_coverage

ABSOLUTE_MAX_HORIZON_DAYS = 3660.0  # days: hard schema bound (10 years); settings may only lower it

R_EARTH_M = 6378137.0  # m, WGS-84 (models/constants.py)
LEO_MIN_M = R_EARTH_M + 150e3  # m, lowest mean semi-major axis planned (150 km altitude)
LEO_MAX_M = R_EARTH_M + 2000e3  # m, highest (2000 km altitude)
MAX_DRIFT_M = 1.0e5  # m, |D| bound: about one equatorial track spacing of a 26-day/373-rev grid (106 km)
EPOCH_MIN = datetime(1958, 1, 1, tzinfo=UTC)  # CelesTrak space weather starts 1957-10-01
EPOCH_MAX = datetime(2100, 1, 1, tzinfo=UTC)
MAX_PROFILE_DAYS = 40_000  # days (~110 years), inline series length bound
DAYS_PER_YEAR = 365.25
MIN_CLOSED_LOOP_DAYS = 0.1  # days: analytics.closed_loop.SimulationConfig's shortest run (galski, constant)
MIN_HORIZON_DAYS = 0.01  # days (14.4 min): shortest planning horizon; shorter plans nothing

StrategyName = Literal["nlp", "milp", "kuga", "galski", "constant"]
STRATEGY_NAMES: tuple[str, ...] = get_args(StrategyName)
PresetProfileName = Literal["moderate", "critical", "critical_360", "quiet"]
PlanStatusName = Literal["optimal", "degraded", "infeasible", "limit", "numerical", "invalid-input", "unverified"]
JobStatusName = Literal["queued", "running", "succeeded", "failed", "cancelled", "interrupted"]


def phys(
    default: Any,
    lo: float,
    hi: float,
    unit: str,
    description: str,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    validate_default: bool = False,
) -> Any:
    """A finite, strictly numeric, physically bounded float field (``unit`` "-" for dimensionless)."""
    rng = f"{'(' if lo_open else '['}{lo:.10g}, {hi:.10g}{')' if hi_open else ']'}"
    suffix = "" if unit == "-" else f" {unit}"
    kwargs: dict[str, Any] = dict(
        default=PydanticUndefined if default is ... else default,
        strict=True,
        allow_inf_nan=False,
        description=f"{description}; allowed range {rng}{suffix}",
        json_schema_extra={"x-unit": unit},
        gt=lo if lo_open else None,
        ge=None if lo_open else lo,
        lt=hi if hi_open else None,
        le=None if hi_open else hi,
    )
    if validate_default:  # only ever set: pydantic warns about the attribute inside Annotated
        kwargs["validate_default"] = True
    return Field(**kwargs)


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _kind_required(schema: dict[str, Any]) -> None:
    """``kind`` is the discriminator of its union: the server needs it, so the schema says it is required
    (OpenAPI 3.1, Discriminator Object: the property must be required in every member schema)."""
    req = schema.setdefault("required", [])
    if isinstance(req, list) and "kind" not in req:
        req.insert(0, "kind")


class _Tagged(_Request):
    """A member of a discriminated union (``kind`` selects it)."""

    model_config = ConfigDict(json_schema_extra=_kind_required)


class _Response(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


_ISO_WITH_OFFSET = re.compile(
    r"^\d{4}-\d{2}-\d{2}[Tt ]\d{2}:\d{2}(:\d{2}(\.\d{1,9})?)?([Zz]|[+-]\d{2}:?\d{2})$")
ISO_EPOCH_ALLOWED = "an ISO-8601 date-time with a UTC offset, e.g. 2001-01-01T00:00:00Z"


def _iso_text_only(v: Any) -> Any:
    """Epochs only as ISO-8601 text with an offset: never a number read as Unix time (0, "1000000000")."""
    if isinstance(v, datetime):  # constructed in Python (defaults, the command line)
        return v
    if not isinstance(v, str) or not _ISO_WITH_OFFSET.match(v.strip()):
        shown = v if isinstance(v, str | int | float | bool) or v is None else str(v)
        raise PydanticCustomError("datetime_parsing", "{shown} is not {allowed}",
                                  {"value": shown, "shown": json.dumps(shown), "allowed": ISO_EPOCH_ALLOWED})
    return v


IsoEpoch = Annotated[AwareDatetime, BeforeValidator(_iso_text_only)]


def _utc_epoch(v: datetime, field: str) -> datetime:
    t = v.astimezone(UTC)
    if not (EPOCH_MIN <= t < EPOCH_MAX):
        raise PydanticCustomError(
            "epoch_range",
            "{field} = {value} is outside the allowed range {allowed}",
            {"field": field, "value": t.isoformat(), "allowed": f"[{EPOCH_MIN.isoformat()}, {EPOCH_MAX.isoformat()})"},
        )
    return t


# --------------------------------------------------------------------------------------------------
# satellite
# --------------------------------------------------------------------------------------------------
MIN_THRUST_ACCEL_MPS2 = 1e-6  # thrust / mass: a 0.1 m/s drag make-up burn within 1.2 days of thrusting
_NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,63}$"
_OBJECT_ID_RE = r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,31}$"


class SatellitePreset(_Tagged):
    """A satellite of ``models.satellite.preset`` (CBERS: 1450 kg, calibrated drag area, Isp 215 s)."""

    kind: Literal["preset"] = "preset"
    name: Literal["cbers"] = Field(description="preset name; allowed: cbers")
    mass_kg: float | None = phys(None, 1.0, 1e5, "kg", "override of the preset's current mass")
    object_id: str = Field(default="UNKNOWN", pattern=_OBJECT_ID_RE, description="e.g. COSPAR ID 2014-079A")


class SatelliteParameters(_Tagged):
    """A satellite given by its parameters (bounds of ``models.satellite.Satellite``)."""

    kind: Literal["parameters"] = "parameters"
    name: str = Field(pattern=_NAME_RE, description="object name (letters, digits, space, _ . -)")
    object_id: str = Field(default="UNKNOWN", pattern=_OBJECT_ID_RE, description="e.g. COSPAR ID")
    mass_kg: float = phys(..., 1.0, 1e5, "kg", "wet mass at the plan epoch")
    drag_area_m2: float = phys(..., 1e-3, 1e3, "m^2", "effective drag area")
    cd: float = phys(2.2, 0.5, 5.0, "-", "drag coefficient")
    srp_area_m2: float = phys(0.0, 0.0, 1e3, "m^2", "solar radiation pressure area")
    cr: float = phys(1.3, 0.0, 2.5, "-", "radiation pressure coefficient")
    isp_s: float = phys(..., 10.0, 1e4, "s", "specific impulse")
    thrust_n: float = phys(..., 1e-4, 1e4, "N", "thrust of the orbit-control thrusters")

    @field_validator("thrust_n")
    @classmethod
    def _thrust_moves_the_mass(cls, thrust: float, info: ValidationInfo) -> float:
        """Thrust over mass at least ``MIN_THRUST_ACCEL_MPS2``: below it one drag make-up burn (~0.1 m/s) lasts
        more than a day of thrusting, which no maintenance law here models (a burn is split into arcs of at most
        a fraction of an orbit, so such a plan runs to millions of impulses and past any timeout)."""
        mass = info.data.get("mass_kg")
        if isinstance(mass, float) and thrust < MIN_THRUST_ACCEL_MPS2 * mass:
            raise PydanticCustomError(
                "thrust_too_low",
                "satellite.thrust_n = {value} N gives {acc:.2g} m/s^2 on {mass:g} kg, below the {lim:g} m/s^2 "
                "a maintenance burn needs (a 0.1 m/s burn would last {days:.1f} days)",
                {"value": thrust, "acc": thrust / mass, "mass": mass, "lim": MIN_THRUST_ACCEL_MPS2,
                 "days": 0.1 * mass / thrust / 86400.0, "allowed": f"[{MIN_THRUST_ACCEL_MPS2 * mass:.3g}, 1e4] N"},
            )
        return thrust


SatelliteSpec = Annotated[Union[SatellitePreset, SatelliteParameters], Field(discriminator="kind")]  # noqa: UP007


# --------------------------------------------------------------------------------------------------
# reference orbit
# --------------------------------------------------------------------------------------------------
_LTDN_RE = r"^([01][0-9]|2[0-3]):[0-5][0-9]$"


class RepeatReference(_Tagged):
    """Phased sun-synchronous frozen orbit of N + P/Q revolutions per nodal day (models.reference)."""

    kind: Literal["repeat"] = "repeat"
    N: int = Field(default=14, ge=10, le=17, strict=True, description="integer revolutions per day")
    Q: int = Field(default=26, ge=1, le=200, strict=True, description="repeat cycle [days]")
    P: int = Field(default=9, ge=0, le=199, strict=True, validate_default=True,  # checked against a given Q
                   description="numerator of the daily fraction, P < Q")
    ltdn: str = Field(default="10:30", pattern=_LTDN_RE, description="local time of the descending node HH:MM")
    grid_node_longitude_deg: float | None = phys(
        None, -180.0, 360.0, "deg", "Earth-fixed longitude of one descending node of the reference ground-track grid "
        "(e.g. path 1's); with it, D at epoch of an elements/cartesian/tle/opm state is computed from the state")

    @field_validator("P")
    @classmethod
    def _p_below_q(cls, p: int, info: ValidationInfo) -> int:
        q = info.data.get("Q")  # Q is declared (so validated) before P
        if isinstance(q, int):
            if p >= q:
                raise PydanticCustomError(
                    "repeat_fraction", "P = {value} must satisfy 0 <= P < Q = {q}",
                    {"value": p, "q": q, "allowed": f"[0, {q - 1}]"},
                )
            if p and math.gcd(p, q) != 1:
                raise PydanticCustomError(
                    "repeat_fraction",
                    "P/Q = {value}/{q} is not in lowest terms (gcd {g}); the repeat cycle would be shorter",
                    {"value": p, "q": q, "g": math.gcd(p, q), "allowed": "P coprime with Q"},
                )
        return p


class MeanElementsReference(_Tagged):
    """An explicit reference given by mean (Brouwer) elements; the repeat ratio follows from the rates."""

    kind: Literal["mean_elements"] = "mean_elements"
    semi_major_axis_m: float = phys(..., LEO_MIN_M, LEO_MAX_M, "m", "mean semi-major axis")
    inclination_deg: float = phys(..., 1.0, 179.0, "deg", "mean inclination (a defined node)")
    eccentricity_x: float = phys(0.0, -0.1, 0.1, "-", "mean e cos(argument of perigee)")
    eccentricity_y: float = phys(0.0, -0.1, 0.1, "-", "mean e sin(argument of perigee)")
    ltdn: str = Field(default="10:30", pattern=_LTDN_RE, description="local time of the descending node HH:MM")

    @model_validator(mode="after")
    def _perigee_above_the_floor(self) -> MeanElementsReference:
        """The perigee a(1 − e) at least LEO_MIN_M (150 km altitude), as the semi-major axis itself: a = 6528 km with
        e = 0.0625 put the perigee 258 km under the surface and the mean-element propagation failed (fuzz)."""
        e = math.hypot(self.eccentricity_x, self.eccentricity_y)
        perigee = self.semi_major_axis_m * (1.0 - e)
        if perigee < LEO_MIN_M:
            raise PydanticCustomError(
                "perigee_range",
                "reference perigee a(1 - e) = {value:.0f} m (a = {a} m, e = {e:.4g}) is below {floor:.0f} m "
                "(150 km altitude)",
                {"value": perigee, "a": self.semi_major_axis_m, "e": e, "floor": LEO_MIN_M,
                 "allowed": f"a(1 - e) >= {LEO_MIN_M:.0f} m"},
            )
        return self


ReferenceSpec = Annotated[Union[RepeatReference, MeanElementsReference], Field(discriminator="kind")]  # noqa: UP007


# --------------------------------------------------------------------------------------------------
# initial state
# --------------------------------------------------------------------------------------------------
DEFAULT_EPOCH = datetime(2001, 1, 1, tzinfo=UTC)


def _drift_field() -> Any:
    return phys(0.0, -MAX_DRIFT_M, MAX_DRIFT_M, "m", "ground-track position D (Galski Eq 1) at the epoch")


class OnReferenceState(_Tagged):
    """The satellite on the reference orbit at ``epoch`` (numerically averaged osculating state)."""

    kind: Literal["on_reference"] = "on_reference"
    epoch: IsoEpoch = Field(default=DEFAULT_EPOCH, description="ISO-8601 with offset; converted to UTC")
    argument_of_latitude_deg: float = phys(0.0, 0.0, 360.0, "deg", "mean argument of latitude", hi_open=True)
    drift_m: float = _drift_field()
    mean_a_offset_m: float = phys(0.0, -5000.0, 5000.0, "m", "mean semi-major axis above the reference's (the "
                                  "state a previous period left; D-dot follows from it)")

    @field_validator("epoch")
    @classmethod
    def _epoch(cls, v: datetime) -> datetime:
        return _utc_epoch(v, "epoch")


class ElementsState(_Tagged):
    """Osculating Keplerian elements in EME2000 at ``epoch`` (mean elements by numerical averaging)."""

    kind: Literal["elements"] = "elements"
    epoch: IsoEpoch
    semi_major_axis_m: float = phys(..., LEO_MIN_M, LEO_MAX_M, "m", "osculating semi-major axis")
    eccentricity: float = phys(..., 0.0, 0.1, "-", "osculating eccentricity", hi_open=True)
    inclination_deg: float = phys(..., 1.0, 179.0, "deg", "inclination (a defined node)")
    raan_deg: float = phys(..., 0.0, 360.0, "deg", "right ascension of the ascending node", hi_open=True)
    arg_of_perigee_deg: float = phys(..., 0.0, 360.0, "deg", "argument of perigee", hi_open=True)
    mean_anomaly_deg: float = phys(..., 0.0, 360.0, "deg", "mean anomaly", hi_open=True)
    drift_m: float = _drift_field()

    @field_validator("epoch")
    @classmethod
    def _epoch(cls, v: datetime) -> datetime:
        return _utc_epoch(v, "epoch")


def _state_epoch(data: Any, kind: str, parse: Any) -> Any:
    """Fill ``epoch`` of a TLE / OPM state from its text when not given (an InputError names the line)."""
    if isinstance(data, dict) and data.get("kind", kind) == kind and data.get("epoch") is None:
        text = data.get(kind)
        if isinstance(text, str):
            try:
                data = {**data, "epoch": parse(text)}
            except InputError as exc:
                raise PydanticCustomError("state_text", "{field}: {reason}", {
                    "field": kind, "reason": str(exc), "allowed": f"a valid {kind.upper()}"}) from exc
    return data


class TleState(_Tagged):
    """A two-line element set (optionally with its name line), propagated by SGP4 to ``epoch`` (default: the
    element set's own epoch) and converted TEME -> EME2000 (models.initial_state)."""

    kind: Literal["tle"] = "tle"
    tle: str = Field(min_length=138, max_length=240, description="the two (or three, with a name) TLE lines")
    epoch: IsoEpoch = Field(description="plan epoch (default: the element set's epoch)")
    drift_m: float = _drift_field()

    @model_validator(mode="before")
    @classmethod
    def _default_epoch(cls, data: Any) -> Any:
        from models.initial_state import state_from_tle

        return _state_epoch(data, "tle", lambda t: state_from_tle(t).epoch.isoformat())

    @field_validator("epoch")
    @classmethod
    def _epoch(cls, v: datetime) -> datetime:
        return _utc_epoch(v, "epoch")


class OpmState(_Tagged):
    """A CCSDS OPM (KVN text, the format trackkeeper writes): its state vector (EME2000, GCRF or TEME; UTC, TAI,
    TT or GPS time) at its EPOCH."""

    kind: Literal["opm"] = "opm"
    opm: str = Field(min_length=40, max_length=100_000, pattern=r"\n", description="the OPM text (KVN), not a path")
    epoch: IsoEpoch = Field(description="the OPM's EPOCH (filled from the text)")
    drift_m: float = _drift_field()

    @model_validator(mode="before")
    @classmethod
    def _default_epoch(cls, data: Any) -> Any:
        from models.initial_state import state_from_opm

        return _state_epoch(data, "opm", lambda t: state_from_opm(t if "\n" in t else t + "\n").epoch.isoformat())

    @field_validator("epoch")
    @classmethod
    def _epoch(cls, v: datetime) -> datetime:
        return _utc_epoch(v, "epoch")


_POS = phys(..., -1e8, 1e8, "m", "EME2000 position component")
_VEL = phys(..., -2e4, 2e4, "m/s", "EME2000 velocity component")


class CartesianState(_Tagged):
    """Osculating Cartesian state in EME2000 (m, m/s) at ``epoch``."""

    kind: Literal["cartesian"] = "cartesian"
    epoch: IsoEpoch
    frame: Literal["EME2000"] = "EME2000"
    position_m: tuple[Annotated[float, _POS], Annotated[float, _POS], Annotated[float, _POS]]
    velocity_mps: tuple[Annotated[float, _VEL], Annotated[float, _VEL], Annotated[float, _VEL]]
    drift_m: float = _drift_field()

    @field_validator("epoch")
    @classmethod
    def _epoch(cls, v: datetime) -> datetime:
        return _utc_epoch(v, "epoch")

    @field_validator("position_m")
    @classmethod
    def _leo_radius(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        r = math.sqrt(sum(x * x for x in v))
        if not (LEO_MIN_M - 100e3 <= r <= LEO_MAX_M + 100e3):
            raise PydanticCustomError(
                "radius_range",
                "|position_m| = {value} m is outside the allowed range {allowed}",
                {"value": r, "allowed": f"[{LEO_MIN_M - 100e3:.0f}, {LEO_MAX_M + 100e3:.0f}] m (LEO)"},
            )
        return v

    @field_validator("velocity_mps")
    @classmethod
    def _bound_near_circular(cls, v: tuple[float, float, float], info: ValidationInfo) -> tuple[float, float, float]:
        r = info.data.get("position_m")
        if r is None:
            return v
        mu = 3.986004418e14  # m^3/s^2, WGS-84 GM (models/constants.py)
        rn = math.sqrt(sum(x * x for x in r))
        v2 = sum(x * x for x in v)
        energy = v2 / 2.0 - mu / rn
        hx, hy, hz = r[1] * v[2] - r[2] * v[1], r[2] * v[0] - r[0] * v[2], r[0] * v[1] - r[1] * v[0]
        h2 = hx * hx + hy * hy + hz * hz
        e = math.sqrt(max(0.0, 1.0 + 2.0 * energy * h2 / (mu * mu))) if energy < 0.0 else math.inf
        a = -mu / (2.0 * energy) if energy < 0.0 else math.inf
        inc = math.degrees(math.acos(max(-1.0, min(1.0, hz / math.sqrt(h2))))) if h2 > 0.0 else 0.0
        if not (e < 0.1 and LEO_MIN_M <= a <= LEO_MAX_M and 1.0 <= inc <= 179.0):
            raise PydanticCustomError(
                "orbit_range",
                "velocity_mps gives a = {a} m, e = {e}, i = {inc} deg with this position_m; allowed {allowed}",
                {"a": f"{a:.0f}", "e": f"{e:.4g}", "inc": f"{inc:.2f}", "value": list(v),
                 "allowed": f"a in [{LEO_MIN_M:.0f}, {LEO_MAX_M:.0f}] m, e < 0.1, i in [1, 179] deg"},
            )
        return v


InitialStateSpec = Annotated[
    Union[OnReferenceState, ElementsState, CartesianState, TleState, OpmState],  # noqa: UP007
    Field(discriminator="kind"),
]


# --------------------------------------------------------------------------------------------------
# dead-band and strategy options
# --------------------------------------------------------------------------------------------------
DEFAULT_HALF_BAND_M = 3900.0  # m: Galski & Orlando's +-3.9 km CBERS band, the default of every command and endpoint


class DeadBand(_Request):
    """Allowed ground-track positions ``min_m <= D <= max_m`` at the equator (Galski D_min, D_max)."""

    min_m: float = phys(-DEFAULT_HALF_BAND_M, -MAX_DRIFT_M, MAX_DRIFT_M, "m", "west (lower) boundary D_min")
    max_m: float = phys(DEFAULT_HALF_BAND_M, -MAX_DRIFT_M, MAX_DRIFT_M, "m", "east (upper) boundary D_max",
                        validate_default=True)  # the order is checked against a given min_m too

    @field_validator("max_m")
    @classmethod
    def _ordered(cls, hi: float, info: ValidationInfo) -> float:
        lo = info.data.get("min_m")
        if isinstance(lo, float) and not hi - lo >= 10.0:
            raise PydanticCustomError(
                "deadband_order",
                "dead-band max_m = {value} m must exceed min_m = {lo} m by at least 10 m (inverted or zero band)",
                {"value": hi, "lo": lo, "allowed": f"[{lo + 10.0:g}, {MAX_DRIFT_M:g}] m"},
            )
        return hi


class KugaOptions(_Request):
    """Inputs of Kuga's laws (planner.kuga.select_strategy)."""

    decay_rate_uncertainty: float = phys(
        0.3, 0.0, 0.9, "-",
        "ξ: relative accuracy of the predicted decay rate (Kuga Eq 13); 0.3 covers the 27-day solar-rotation "
        "modulation of the decay inside one cycle",
    )
    maneuver_accuracy_m: float = phys(0.0, 0.0, 500.0, "m", "ε: accuracy of a realised offset (Kuga Eq 14)")
    min_cycle_days: float = phys(1.0, 0.0, 365.0, "days", "shortest acceptable maneuver cycle")


class BurnInterval(_Request):
    """An interval of time, UTC (ISO-8601 with offset), inside the horizon."""

    start: IsoEpoch
    end: IsoEpoch

    @field_validator("end")
    @classmethod
    def _ordered(cls, end: datetime, info: ValidationInfo) -> datetime:
        start = info.data.get("start")
        if start is not None and not end > start:
            raise PydanticCustomError(
                "interval_order", "end = {value} must be after start = {start}",
                {"value": end.isoformat(), "start": start.isoformat(), "allowed": f"({start.isoformat()}, ...)"},
            )
        return end


class PlanConstraints(_Request):
    """The optimal planners' operational constraints (planner.prediction.ControlProblem): burn windows,
    blackouts, spacing, a per-burn ΔV cap and robust margins (Kuga's ξ, ε; Galski's n σ)."""

    windows: list[BurnInterval] | None = Field(
        default=None, max_length=10000,
        description="burns only inside these intervals (UTC); null: any time")
    blackouts: list[BurnInterval] = Field(default_factory=list, max_length=10000,
                                          description="no burn inside these intervals (UTC)")
    min_spacing_hours: float = phys(24.0, 0.0, 2400.0, "h", "minimum time between two maneuvers (Galski: 24 h)")
    max_dv_per_burn_mps: float | None = phys(None, 0.0, 10.0, "m/s", "largest two-burn ΔV of one maneuver",
                                             lo_open=True)
    navigation_sigma_m: float = phys(0.0, 0.0, 1000.0, "m", "1-σ of the along-track position D a burn is computed from")
    decay_uncertainty: float = phys(0.0, 0.0, 0.9, "-", "ξ: relative error of the D'' forecast (Kuga Eq 13)")
    execution_error_m: float = phys(0.0, 0.0, 500.0, "m", "ε: execution error of a burn's Δa (Kuga Eq 14)")
    n_sigma: float = phys(3.0, 0.0, 10.0, "-", "how many σ of navigation error the band keeps free")
    out_of_plane_min_spacing_days: float = phys(
        30.0, 0.0, 3650.0, "days", "nlp/milp with ltdn_band_min: minimum time between two out-of-plane maneuvers "
        "(planner.ltdn_opt)")
    out_of_plane_max_delta_i_deg: float | None = phys(
        None, 0.0, 5.0, "deg", "nlp/milp with ltdn_band_min: largest inclination change of one out-of-plane maneuver",
        lo_open=True)


class RehearsalOptions(_Request):
    """The closed-loop rehearsal of a plan: nlp-mpc re-planning on the truth with GPS noise, the navigator,
    execution errors and a controller forecast that differs from the truth by a stated, seeded error."""

    enabled: bool | None = Field(
        default=None, strict=True,
        description="run the rehearsal; null (default): on for the optimal planners nlp and milp, whose plan is a "
                    "model solution, off for kuga and for galski/constant, whose plan is itself a closed-loop run")
    seed: int = Field(default=1, ge=0, le=2**31 - 1, strict=True, description="random seed of noise and errors")
    forecast_scale: float = phys(1.0, 0.5, 2.0, "-", "the controller's F10.7 forecast = truth x this")
    forecast_shift_days: float = phys(0.0, -27.0, 27.0, "days", "the controller's forecast shifted by this")
    magnitude_error_pct: float = phys(2.0, 0.0, 20.0, "%", "1-σ burn magnitude execution error")

    def wanted(self, strategy: str) -> bool:
        return self.enabled if self.enabled is not None else strategy in ("nlp", "milp")


# --------------------------------------------------------------------------------------------------
# solar profile
# --------------------------------------------------------------------------------------------------
class PresetProfile(_Tagged):
    """A synthetic profile of Galski & Orlando sec. 3 (models.spaceweather.preset), starting at the epoch."""

    kind: Literal["preset"] = "preset"
    name: PresetProfileName = "moderate"


class CelestrakProfile(_Tagged):
    """Real history and forecasts shipped with the ``spaceweather`` package, ``start`` to ``end`` inclusive;
    either defaults to the plan's horizon (the epoch's day, the horizon's last day)."""

    kind: Literal["celestrak"] = "celestrak"
    start: date | None = None
    end: date | None = None

    @field_validator("start", "end")
    @classmethod
    def _in_range(cls, d: date | None, info: ValidationInfo) -> date | None:
        if d is None:
            return d
        first, last = celestrak_coverage()
        if not (first <= d <= last):
            raise PydanticCustomError(
                "date_range", "{field} = {value} is outside the CelesTrak data's range {allowed}",
                {"field": info.field_name, "value": d.isoformat(), "allowed": f"[{first}, {last}]"},
            )
        return d

    @field_validator("end")
    @classmethod
    def _ordered(cls, end: date | None, info: ValidationInfo) -> date | None:
        start = info.data.get("start")
        if isinstance(start, date) and end is not None and end < start:
            raise PydanticCustomError(
                "date_order", "end = {value} comes before start = {start} (unordered dates)",
                {"value": end.isoformat(), "start": start.isoformat(), "allowed": f">= {start.isoformat()}"},
            )
        return end


_AP = phys(..., 0.0, 400.0, "-", "3-hourly ap")


class InlineDay(_Request):
    """One day of an inline series: F10.7 and one of ``ap`` (daily), ``kp`` (daily) or ``ap_3h``."""

    date: date
    f107_sfu: float = phys(..., 50.0, 400.0, "sfu", "daily F10.7")
    f107a_sfu: float | None = phys(None, 50.0, 400.0, "sfu", "centred 81-day mean (computed if omitted)")
    ap: float | None = phys(None, 0.0, 400.0, "-", "daily Ap (all 8 slots)")
    kp: float | None = phys(None, 0.0, 9.0, "-", "daily Kp (all 8 slots; ap from the table)")
    ap_3h: list[Annotated[float, _AP]] | None = Field(default=None, min_length=8, max_length=8, validate_default=True)

    @field_validator("ap_3h")
    @classmethod
    def _one_geomagnetic(cls, v: list[float] | None, info: ValidationInfo) -> list[float] | None:
        given = [k for k in ("ap", "kp") if info.data.get(k) is not None] + (["ap_3h"] if v is not None else [])
        if len(given) != 1:
            raise PydanticCustomError(
                "geomagnetic_index",
                "give exactly one of ap, kp, ap_3h for each day (got {value})",
                {"value": ", ".join(given) or "none", "allowed": "one of ap [0, 400], kp [0, 9], ap_3h 8 x [0, 400]"},
            )
        return v


class InlineProfile(_Tagged):
    """A user series of consecutive days (e.g. a forecast); values flagged ``flag`` in the provenance."""

    kind: Literal["inline"] = "inline"
    name: str = Field(default="inline", pattern=_NAME_RE)
    flag: Literal["predicted", "observed"] = "predicted"
    days: list[InlineDay] = Field(min_length=1, max_length=MAX_PROFILE_DAYS)

    @field_validator("days")
    @classmethod
    def _consecutive(cls, days: list[InlineDay]) -> list[InlineDay]:
        for k in range(1, len(days)):
            prev, d = days[k - 1].date, days[k].date
            if d != prev + timedelta(days=1):
                what = "is duplicated" if d == prev else ("comes before" if d < prev else "leaves a gap after")
                raise PydanticCustomError(
                    "date_sequence",
                    "days[{index}].date = {value} {what} days[{prev_index}].date = {prev}; dates must be "
                    "consecutive days in increasing order",
                    {"index": k, "value": d.isoformat(), "what": what, "prev_index": k - 1, "prev": prev.isoformat(),
                     "allowed": (prev + timedelta(days=1)).isoformat()},
                )
        return days

    @property
    def first_day(self) -> date:
        return self.days[0].date

    @property
    def last_day(self) -> date:
        return self.days[-1].date


ProfileSpec = Annotated[
    Union[PresetProfile, CelestrakProfile, InlineProfile], Field(discriminator="kind")  # noqa: UP007
]


def profile_span(profile: PresetProfile | CelestrakProfile | InlineProfile) -> tuple[date, date] | None:
    """First and last day (inclusive) of an explicit profile; None for a preset (made to measure)."""
    if isinstance(profile, CelestrakProfile):
        if profile.start is None or profile.end is None:
            first, last = celestrak_coverage()
            return profile.start or first, profile.end or last
        return profile.start, profile.end
    if isinstance(profile, InlineProfile):
        return profile.first_day, profile.last_day
    return None


def check_profile_covers(
    profile: PresetProfile | CelestrakProfile | InlineProfile, epoch: datetime, span_days: float, what: str
) -> None:
    """PydanticCustomError unless the profile covers ``epoch`` .. ``epoch + span_days`` (whole days)."""
    span = profile_span(profile)
    if span is None:
        return
    need_first = epoch.astimezone(UTC).date()
    need_last = (epoch + timedelta(days=span_days)).astimezone(UTC).date()
    if span[0] > need_first or span[1] < need_last:
        raise PydanticCustomError(
            "profile_coverage",
            "the solar profile covers {first}..{last} but the {what} needs {need_first}..{need_last}",
            {"first": span[0].isoformat(), "last": span[1].isoformat(), "what": what,
             "need_first": need_first.isoformat(), "need_last": need_last.isoformat(),
             "value": f"{span[0].isoformat()}..{span[1].isoformat()}",
             "allowed": f"a range covering {need_first.isoformat()}..{need_last.isoformat()}"},
        )


# --------------------------------------------------------------------------------------------------
# requests
# --------------------------------------------------------------------------------------------------
class PlanRequest(_Request):
    """A planning problem: who, where, from which state, inside which band, for how long, on which Sun."""

    satellite: SatelliteSpec = Field(default_factory=lambda: SatellitePreset(name="cbers"))
    reference: ReferenceSpec = Field(default_factory=RepeatReference)
    initial_state: InitialStateSpec = Field(default_factory=OnReferenceState)
    horizon_days: float = phys(  # >= 15 min: a denormal horizon overflowed the budget's period count
        365.0, MIN_HORIZON_DAYS, ABSOLUTE_MAX_HORIZON_DAYS, "days",
        "planning horizon (the server's limit may be lower)",
    )
    deadband: DeadBand = Field(default_factory=DeadBand, validate_default=True)
    eccentricity_tolerance: float = phys(
        2e-4, 0.0, 0.01, "-", "allowed |e - e_frozen| of the mean eccentricity vector", lo_open=True
    )
    fuel_budget_kg: float | None = phys(None, 0.0, 1e5, "kg", "propellant available for the horizon", lo_open=True)
    strategy: StrategyName = "kuga"
    kuga: KugaOptions = Field(default_factory=KugaOptions)
    constraints: PlanConstraints = Field(default_factory=PlanConstraints)
    rehearsal: RehearsalOptions = Field(default_factory=RehearsalOptions)
    truth_targeting: bool = Field(default=True, strict=True,
                                  description="nlp/milp: correct each burn against the truth propagator")
    solar_profile: ProfileSpec = Field(default_factory=PresetProfile, validate_default=True)
    ltdn_band_min: float | None = phys(
        None, 0.0, 120.0, "min", "half-width of the band on the mean local time of the descending node about the "
        "reference's; when set the plan adds out-of-plane (inclination) maneuvers; off when absent", lo_open=True)
    ltdn_drift_uncertainty: float = phys(
        0.05, 0.0, 0.9, "-", "ξ of the LTDN law: relative error of the luni-solar inclination drift (Kuga Eq 13)")

    @field_validator("deadband")
    @classmethod
    def _drift_inside(cls, band: DeadBand, info: ValidationInfo) -> DeadBand:
        st = info.data.get("initial_state")
        if st is not None and not band.min_m <= st.drift_m <= band.max_m:
            raise PydanticCustomError(
                "drift_outside_band",
                "initial_state.drift_m = {value} m is outside the dead-band [{lo}, {hi}] m",
                {"value": st.drift_m, "lo": band.min_m, "hi": band.max_m,
                 "allowed": f"[{band.min_m:g}, {band.max_m:g}] m"},
            )
        return band

    @field_validator("fuel_budget_kg")
    @classmethod
    def _budget_below_mass(cls, v: float | None, info: ValidationInfo) -> float | None:
        sat = info.data.get("satellite")
        mass = None if sat is None else (sat.mass_kg if sat.mass_kg is not None else satellite_preset(sat.name).mass_kg)
        if v is not None and mass is not None and v > mass:
            raise PydanticCustomError(
                "budget_above_mass", "fuel_budget_kg = {value} kg exceeds the satellite mass {mass} kg",
                {"value": v, "mass": mass, "allowed": f"[0, {mass:g}] kg"},
            )
        return v

    @field_validator("solar_profile")
    @classmethod
    def _covers_horizon(
        cls, prof: PresetProfile | CelestrakProfile | InlineProfile, info: ValidationInfo
    ) -> PresetProfile | CelestrakProfile | InlineProfile:
        st, horizon = info.data.get("initial_state"), info.data.get("horizon_days")
        if st is not None and isinstance(horizon, float):
            check_profile_covers(prof, st.epoch, horizon, "plan horizon")
        return prof

    @field_validator("strategy")
    @classmethod
    def _closed_loop_horizon(cls, strategy: str, info: ValidationInfo) -> str:
        horizon = info.data.get("horizon_days")
        if strategy in ("galski", "constant") and isinstance(horizon, float) and horizon < MIN_CLOSED_LOOP_DAYS:
            raise PydanticCustomError(
                "closed_loop_horizon",
                "horizon_days = {value} days is too short for the closed-loop law {law}; allowed {allowed}",
                {"value": horizon, "law": strategy, "allowed": f"[{MIN_CLOSED_LOOP_DAYS:g}, ...] days"},
            )
        return strategy

    @property
    def epoch(self) -> datetime:
        return self.initial_state.epoch


BudgetStrategyName = Literal["nlp", "milp", "kuga", "galski", "constant", "nlp-mpc"]
MAX_BUDGET_SAMPLES = 10_000  # Monte Carlo samples per budget (analytics.budget.MAX_SAMPLES; the server's may be lower)


class BudgetUncertainty(_Request):
    """The Monte Carlo's uncertainty model (analytics.budget); every field is in the result's provenance."""

    solar_forecast_error: bool = Field(default=True, strict=True, description=(
        "F10.7 forecast error by lead time, sized by a hindcast over the CelesTrak observed record"))
    geomagnetic_storms: bool = Field(default=True, strict=True, description=(
        "storm days (daily Ap >= 30) drawn on forecast days, their Ap from the CelesTrak record's storm days"))
    storm_rate_per_year: float | None = phys(None, 0.0, 365.0, "days/year",
                                             "storm days per year (null: the CelesTrak record's rate)")
    drag_area_cd_sigma_pct: float = phys(10.0, 0.0, 30.0, "%", "1-σ of drag area × C_D per sample")
    isp_sigma_pct: float = phys(3.0, 0.0, 30.0, "%", "1-σ of the specific impulse per sample")
    magnitude_error_pct: float = phys(2.0, 0.0, 50.0, "%", "1-σ burn magnitude execution error")
    pointing_sigma_deg: float = phys(1.0, 0.0, 30.0, "deg", "1-σ per axis of a burn's thrust direction")
    navigation_sigma_d_m: float | None = phys(None, 0.0, 1e4, "m",
                                              "1-σ of the D a decision uses (null: the strategy's default)")
    navigation_sigma_d_dot_m_per_day: float | None = phys(
        None, 0.0, 1e4, "m/day", "1-σ of the D-dot a decision uses (null: the strategy's default)")


class BudgetRequest(_Request):
    """Propellant over ``years``. ``samples`` = 0: the scenario's strategy planned period after period of
    ``horizon_days``, each period from the state the previous one left. ``samples`` >= 1: a Monte Carlo
    budget (the fast model of analytics.budget, one continuous run per sample over the whole mission) of
    ``strategy`` (default the scenario's) under ``uncertainty``, deterministic for ``seed``."""

    scenario: PlanRequest = Field(default_factory=PlanRequest)
    years: float = Field(
        default=5.0, gt=0.0, le=30.0, strict=True, allow_inf_nan=False, validate_default=True,
        description="length of the budget (the server's limit may be lower); allowed range (0, 30] years",
        json_schema_extra={"x-unit": "years"},
    )
    samples: int = Field(default=0, ge=0, le=MAX_BUDGET_SAMPLES, strict=True, description=(
        "Monte Carlo samples (0: the deterministic period-by-period plans; the server's limit may be lower)"))
    seed: int = Field(default=1, ge=0, le=2**31 - 1, strict=True, description="random seed of the Monte Carlo")
    strategy: BudgetStrategyName | None = Field(default=None, description=(
        "the Monte Carlo's law (null: the scenario's strategy); nlp, milp and nlp-mpc run the fast model's "
        "minimum-fuel stand-in, not a solve per sample"))
    uncertainty: BudgetUncertainty = Field(default_factory=BudgetUncertainty)

    @field_validator("years")
    @classmethod
    def _covers(cls, years: float, info: ValidationInfo) -> float:
        sc = info.data.get("scenario")
        if sc is not None:
            check_profile_covers(sc.solar_profile, sc.epoch, years * DAYS_PER_YEAR, "budget")
        return years


class ComparisonRequest(_Request):
    """The same scenario planned by several strategies, summarised side by side."""

    scenario: PlanRequest = Field(default_factory=PlanRequest)
    strategies: list[StrategyName] = Field(default=["kuga"], min_length=1, max_length=5)

    @field_validator("strategies")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise PydanticCustomError(
                "duplicate_strategy", "strategies = {shown} lists a strategy twice",
                {"value": v, "shown": json.dumps(v), "allowed": f"distinct names from {', '.join(STRATEGY_NAMES)}"},
            )
        return v


# --------------------------------------------------------------------------------------------------
# responses
# --------------------------------------------------------------------------------------------------
Finite = Annotated[float, Field(allow_inf_nan=False)]


class BurnOut(_Response):
    """One tangential burn, centred on the argument of latitude ``u_deg`` (finite duration from thrust)."""

    center_epoch: datetime
    ignition_epoch: datetime
    u_deg: Finite
    dv_mps: Finite = Field(description="signed tangential ΔV (positive along-track)")
    dv_rtn_mps: tuple[Finite, Finite, Finite] = Field(description="ΔV in the RTN frame (radial, along-track, normal)")
    duration_s: Finite
    propellant_kg: Finite


class ManeuverOut(_Response):
    """One correction. ``reference_epoch`` is where the prediction model puts the change of mean a (the pair of
    burns is centred on it); it is not an ignition time: each burn's ``ignition_epoch`` is."""

    index: int
    reference_epoch: datetime = Field(description="the correction's model epoch (UTC); not an ignition time")
    reference_epoch_s: Finite = Field(description="reference_epoch in seconds since the plan epoch")
    kind: Literal["in-plane", "out-of-plane"] = "in-plane"
    burn_pattern: Literal["single", "two-burn", "node-burns"] = Field(
        description="single / two-burn: tangential (in-plane); node-burns: equal burns at successive nodes")
    delta_i_deg: Finite = Field(default=0.0, description="out-of-plane: the inclination change")
    delta_a_m: Finite
    delta_ex: Finite
    delta_ey: Finite
    dv1_mps: Finite
    dv2_mps: Finite
    u1_deg: Finite
    u2_deg: Finite
    total_dv_mps: Finite
    propellant_kg: Finite
    mass_after_kg: Finite
    reason: str
    burns: list[BurnOut]


class InfeasibilityOut(_Response):
    constraint: str
    epoch_s: Finite
    shortfall: Finite
    unit: str
    message: str


class PredictionOut(_Response):
    """Ground-track position predicted with the planned maneuvers (a model, not a closed-loop check)."""

    model: str
    t_days: list[Finite]
    drift_m: list[Finite]
    mean_a_offset_m: list[Finite]
    min_drift_m: Finite
    max_drift_m: Finite
    inside_band: bool
    days_outside_band: Finite


class VerificationOut(_Response):
    """Closed-loop verification (analytics' simulator) or why there is none."""

    status: Literal["passed", "failed", "not-available", "error"]
    method: str
    summary: dict[str, Any] = Field(default_factory=dict)
    message: str = ""


class RehearsalOut(_Response):
    """The closed-loop rehearsal of the plan (analytics.closed_loop.simulate with nlp-mpc) or why there is none."""

    status: Literal["passed", "failed", "not-run", "error"]
    method: str
    seed: int | None = None
    maneuver_count: int | None = None
    time_outside_band_s: Finite | None = None
    propellant_kg: Finite | None = None
    total_dv_mps: Finite | None = None
    min_drift_m: Finite | None = None
    max_drift_m: Finite | None = None
    wall_s: Finite | None = None
    message: str = ""


class InitialStateOut(_Response):
    epoch: datetime
    frame: Literal["EME2000"] = "EME2000"
    position_m: tuple[Finite, Finite, Finite]
    velocity_mps: tuple[Finite, Finite, Finite]
    mean_semi_major_axis_m: Finite
    mean_ex: Finite
    mean_ey: Finite
    mean_inclination_deg: Finite
    mean_raan_deg: Finite
    mean_argument_of_latitude_deg: Finite
    mean_u_rate_rad_s: Finite
    drift_m: Finite


class PlanSummaryOut(_Response):
    """Fuel figures; ``propellant_lower_bound_kg`` is the proven minimum for the planned problem's forecast
    (nlp/milp only, planner.fuel_bound) and ``propellant_gap_to_bound_fraction`` the plan's excess over it."""

    maneuver_count: int
    total_dv_mps: Finite
    propellant_kg: Finite
    initial_mass_kg: Finite
    final_mass_kg: Finite
    fuel_budget_kg: Finite | None
    fuel_remaining_kg: Finite | None
    total_delta_a_m: Finite
    horizon_days: Finite
    propellant_lower_bound_kg: Finite | None = None
    propellant_gap_to_bound_fraction: Finite | None = None
    in_plane_count: int = 0
    in_plane_dv_mps: Finite = 0.0
    in_plane_propellant_kg: Finite = 0.0
    out_of_plane_count: int = 0
    out_of_plane_dv_mps: Finite = 0.0
    out_of_plane_propellant_kg: Finite = 0.0
    out_of_plane_count_lower_bound: int | None = None
    out_of_plane_dv_lower_bound_mps: Finite | None = None


class LtdnOut(_Response):
    """The local-time band of the plan (``ltdn_band_min``): the drift model, the law, and the LTDN excursion the
    mean-element model gives with the planned maneuvers (``t_days``, ``offset_min``, ``max_excursion_min``,
    ``days_outside_band``, ``inside_band``); when the open-loop truth verification executed the out-of-plane burns,
    ``check`` is ``truth`` and the ``truth_*`` fields are its figures (analytics.ltdn_plan.with_truth_check)."""

    half_band_min: Finite
    nominal_ltdn_h: Finite
    initial_ltdn_h: Finite
    initial_offset_min: Finite
    inclination_rate_deg_per_year: Finite
    ltdn_acceleration_min_per_day2: Finite
    law: dict[str, Any]
    method: str
    t_days: list[Finite]
    offset_min: list[Finite]
    max_excursion_min: Finite
    days_outside_band: Finite
    inside_band: bool
    message: str = ""
    check: Literal["mean-element model", "truth"] = "mean-element model"
    truth_min_excursion_min: Finite | None = None
    truth_max_excursion_min: Finite | None = None
    truth_days_outside_band: Finite | None = None
    truth_inside_band: bool | None = None


class SatelliteOut(_Response):
    name: str
    object_id: str
    mass_kg: Finite
    drag_area_m2: Finite
    cd: Finite
    srp_area_m2: Finite
    cr: Finite
    isp_s: Finite
    thrust_n: Finite


class PlanResult(_Response):
    """Everything a strategy run produces (computed in a worker process)."""

    strategy: StrategyName
    status: PlanStatusName
    message: str
    summary: PlanSummaryOut
    satellite: SatelliteOut
    reference: dict[str, Any]
    initial_state: InitialStateOut
    deadband_m: tuple[Finite, Finite]
    maneuvers: list[ManeuverOut]
    infeasibility: InfeasibilityOut | None
    count_lower_bound: int | None = None
    prediction: PredictionOut | None
    verification: VerificationOut
    rehearsal: RehearsalOut = Field(default_factory=lambda: RehearsalOut(status="not-run", method="none"))
    ltdn: LtdnOut | None = None
    provenance: dict[str, Any]
    diagnostics: dict[str, Any]

