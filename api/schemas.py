"""HTTP envelopes of the API (links, pages, jobs, health, errors) and the error-text helpers.

The plan data model itself (requests and the plan result) is ``analytics.schema``, re-exported here so
the edge has one module to import from. :func:`describe_field` finds the allowed range of the field at
an error location; the server uses it to answer every 422 with the field path, the value and the
allowed range.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import types
from collections.abc import Sequence
from datetime import datetime
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel, Field
from pydantic.fields import FieldInfo

from analytics.schema import (  # noqa: F401 - re-exported: the plan data model
    DAYS_PER_YEAR,
    DEFAULT_EPOCH,
    EPOCH_MAX,
    EPOCH_MIN,
    LEO_MAX_M,
    LEO_MIN_M,
    MAX_DRIFT_M,
    MAX_PROFILE_DAYS,
    MIN_HORIZON_DAYS,
    R_EARTH_M,
    STRATEGY_NAMES,
    BudgetRequest,
    BurnOut,
    CartesianState,
    CelestrakProfile,
    ComparisonRequest,
    DeadBand,
    ElementsState,
    Finite,
    InfeasibilityOut,
    InitialStateOut,
    InitialStateSpec,
    InlineDay,
    InlineProfile,
    JobStatusName,
    KugaOptions,
    ManeuverOut,
    MeanElementsReference,
    OnReferenceState,
    PlanRequest,
    PlanResult,
    PlanStatusName,
    PlanSummaryOut,
    PredictionOut,
    PresetProfile,
    PresetProfileName,
    ProfileSpec,
    ReferenceSpec,
    RepeatReference,
    SatelliteOut,
    SatelliteParameters,
    SatellitePreset,
    SatelliteSpec,
    StrategyName,
    VerificationOut,
    _Response,
    check_profile_covers,
    phys,
    profile_span,
)

__all__ = [
    "BudgetRequest",
    "BurnOut",
    "CartesianState",
    "CelestrakProfile",
    "ComparisonRequest",
    "DAYS_PER_YEAR",
    "DEFAULT_EPOCH",
    "DeadBand",
    "EPOCH_MAX",
    "EPOCH_MIN",
    "ElementsState",
    "ErrorItem",
    "ErrorResponse",
    "Finite",
    "HealthResponse",
    "InfeasibilityOut",
    "InitialStateOut",
    "InitialStateSpec",
    "InlineDay",
    "InlineProfile",
    "JobError",
    "JobResponse",
    "JobStatusName",
    "KugaOptions",
    "LEO_MAX_M",
    "LEO_MIN_M",
    "Links",
    "MAX_DRIFT_M",
    "MAX_PROFILE_DAYS",
    "MIN_HORIZON_DAYS",
    "ManeuverOut",
    "MeanElementsReference",
    "OnReferenceState",
    "PlanListItem",
    "PlanPage",
    "PlanRequest",
    "PlanResponse",
    "PlanResult",
    "PlanStatusName",
    "PlanSummaryOut",
    "PredictionOut",
    "PresetProfile",
    "PresetProfileName",
    "ProfileSpec",
    "R_EARTH_M",
    "ReferenceSpec",
    "RepeatReference",
    "STRATEGY_NAMES",
    "SatelliteOut",
    "SatelliteParameters",
    "SatellitePreset",
    "SatelliteSpec",
    "StrategyName",
    "VerificationOut",
    "check_profile_covers",
    "describe_field",
    "error_items",
    "explain",
    "echo_value",
    "field_of_message",
    "json_safe",
    "phys",
    "profile_span",
    "value_text",
]


class Links(_Response):
    self: str
    report: str | None = None
    opm: str | None = None


class PlanResponse(PlanResult):
    id: str
    created: datetime
    request: PlanRequest
    links: Links


class PlanListItem(_Response):
    id: str
    created: datetime
    strategy: str
    status: str
    maneuver_count: int
    propellant_kg: Finite
    horizon_days: Finite
    links: Links


class PlanPage(_Response):
    items: list[PlanListItem]
    total: int
    limit: int
    offset: int
    next: str | None


class JobError(_Response):
    type: str
    message: str


class JobResponse(_Response):
    id: str
    kind: str
    status: JobStatusName
    progress: Finite = Field(ge=0.0, le=1.0)
    message: str
    created: datetime
    started: datetime | None
    finished: datetime | None
    attempts: int
    result: dict[str, Any] | None
    error: JobError | None
    links: Links


class HealthResponse(_Response):
    status: Literal["ok", "degraded"]
    version: str
    database: str
    strategies_available: list[str]
    strategies_unavailable: list[str]
    job_kinds: list[str]
    verifier: str | None
    limits: dict[str, float | int]
    auth_required_for_writes: bool


class ErrorItem(_Response):
    field: str
    loc: list[str | int]
    value: Any = None
    allowed: Any = None
    message: str
    type: str


class ErrorResponse(_Response):
    error: str
    message: str
    detail: list[ErrorItem] = Field(default_factory=list)


# --------------------------------------------------------------------------------------------------
# allowed ranges for error messages
# --------------------------------------------------------------------------------------------------
def _fmt_num(x: object) -> str:
    return f"{x:.10g}" if isinstance(x, float) else str(x)


def _bounds_text(metadata: Sequence[object], unit: str | None) -> str | None:
    lo: Any = None
    hi: Any = None
    lo_open = hi_open = False
    min_len = max_len = None
    for m in metadata:
        if isinstance(m, at.Gt):
            lo, lo_open = m.gt, True
        elif isinstance(m, at.Ge):
            lo, lo_open = m.ge, False
        elif isinstance(m, at.Lt):
            hi, hi_open = m.lt, True
        elif isinstance(m, at.Le):
            hi, hi_open = m.le, False
        elif isinstance(m, at.MinLen):
            min_len = m.min_length
        elif isinstance(m, at.MaxLen):
            max_len = m.max_length
    suffix = "" if unit in (None, "-") else f" {unit}"
    if lo is not None or hi is not None:
        left = "(-inf" if lo is None else f"{'(' if lo_open else '['}{_fmt_num(lo)}"
        right = "inf)" if hi is None else f"{_fmt_num(hi)}{')' if hi_open else ']'}"
        return f"{left}, {right}{suffix}"
    if min_len is not None or max_len is not None:
        return f"{min_len or 0} to {max_len if max_len is not None else 'any number of'} items"
    return None


def _unit_of(info: FieldInfo | None) -> str | None:
    extra = None if info is None else info.json_schema_extra
    if isinstance(extra, dict):
        u = extra.get("x-unit")
        return u if isinstance(u, str) else None
    return None


def _strip(tp: Any) -> tuple[Any, list[object], FieldInfo | None]:
    """Remove Annotated/Optional wrappers; collect constraint metadata and the innermost FieldInfo."""
    meta: list[object] = []
    info: FieldInfo | None = None
    while True:
        origin = get_origin(tp)
        if origin is Annotated:
            args = get_args(tp)
            for a in args[1:]:
                if isinstance(a, FieldInfo):
                    info = a
                    meta.extend(a.metadata)
                else:
                    meta.append(a)
            tp = args[0]
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in get_args(tp) if a is not type(None)]
            if len(members) == 1:
                tp = members[0]
                continue
        return tp, meta, info


def _allowed_for(tp: Any) -> Any:
    if get_origin(tp) is Literal:
        return list(get_args(tp))
    return None


def describe_field(root: type[BaseModel], loc: Sequence[str | int]) -> tuple[str, Any]:
    """``(dotted field path, allowed values or range)`` for a validation error at ``loc`` in ``root``.

    Discriminator tags in ``loc`` (e.g. ``satellite.parameters.mass_kg``) are dropped from the path.
    """
    tp: Any = root
    path: list[str] = []
    allowed: Any = None
    for part in loc:
        tp, meta, info = _strip(tp)
        if isinstance(part, int):
            path[-1:] = [f"{path[-1]}[{part}]"] if path else [f"[{part}]"]
            args = get_args(tp)
            if get_origin(tp) is tuple and args:
                tp = args[min(part, len(args) - 1)]
            else:
                tp = args[0] if args else Any
            continue
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            f = tp.model_fields.get(part)
            if f is None:
                path.append(part)
                allowed = f"known fields: {', '.join(tp.model_fields)}"
                return ".".join(path), allowed
            path.append(part)
            tp = Annotated[f.annotation, f] if f.metadata or f.json_schema_extra else f.annotation
            continue
        members = [a for a in get_args(tp) if isinstance(a, type) and issubclass(a, BaseModel)]
        tagged = [m for m in members if "kind" in m.model_fields and m.model_fields["kind"].default == part]
        if tagged:
            tp = tagged[0]
            continue
        path.append(str(part))
        tp = Any
    tp, meta, info = _strip(tp)
    allowed = _bounds_text(meta, _unit_of(info)) or _allowed_for(tp)
    if allowed is None:
        members = [a for a in get_args(tp) if isinstance(a, type) and issubclass(a, BaseModel)]
        kinds = [m.model_fields["kind"].default for m in members if "kind" in m.model_fields]
        if kinds:
            allowed = {"kind": kinds}
    return ".".join(path), allowed


_FIELD_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_.\[\]]*)\s*(?:=|:)")


def field_of_message(message: str) -> str:
    """The field an ``InputError`` message starts with (``"satellite.mass_kg: ..."`` -> satellite.mass_kg)."""
    m = _FIELD_PREFIX.match(message)
    return m.group(1) if m else ""


# --------------------------------------------------------------------------------------------------
# error items (HTTP 422 bodies and the command line's messages)
# --------------------------------------------------------------------------------------------------
ECHO_MAX_CHARS = 200  # an offending value longer than this (as JSON) is described, not echoed back


def echo_value(v: Any) -> Any:
    """What an error item shows of an offending value: the value itself when short, else a description of it
    (a whole solar profile or a raw body is never sent back: the client has it)."""
    safe = json_safe(v)
    whole = not isinstance(v, list | tuple | dict) or len(v) <= 10  # json_safe keeps 10 items: no silent cut
    if whole and len(json.dumps(safe)) <= ECHO_MAX_CHARS:
        return safe
    if isinstance(v, dict):
        keys = ", ".join(str(k)[:40] for k in list(v)[:12]) + (", …" if len(v) > 12 else "")
        return f"an object with {len(v)} fields ({keys}); not echoed"
    if isinstance(v, list | tuple):
        return f"an array of {len(v)} items; not echoed"
    if isinstance(v, bytes | bytearray):
        return f"{len(v)} bytes; not echoed"
    if isinstance(v, str):
        return f"a string of {len(v)} characters; not echoed"
    return f"a {type(v).__name__}; not echoed"


# Order of the items of one answer: a misspelt or unknown field first (it often explains the rest: the field
# meant was left at its default), then each field's own errors, then the checks across fields (a solar profile
# against the horizon, the initial drift against the band), which may only follow from the others.
_CROSS_FIELD_TYPES = frozenset({"profile_coverage", "drift_outside_band"})


def _rank(item: ErrorItem) -> int:
    if item.type == "extra_forbidden":
        return 0
    rel = item.loc[1:] if item.loc and item.loc[0] in ("body", "query", "header", "path") else item.loc
    if item.type in _CROSS_FIELD_TYPES or not rel:
        return 2
    return 1


def _did_you_mean(name: str, allowed: Any) -> str | None:
    if not (isinstance(allowed, str) and allowed.startswith("known fields: ")):
        return None
    known = allowed[len("known fields: "):].split(", ")
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    return close[0] if close else None


def json_safe(v: Any, depth: int = 0) -> Any:
    """A short, strictly JSON-serialisable echo of an offending value (NaN/inf as strings)."""
    if isinstance(v, bool) or v is None or isinstance(v, int):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else str(v)
    if isinstance(v, str):
        return v if len(v) <= 200 else v[:200] + "…"
    if depth < 2 and isinstance(v, list | tuple):
        return [json_safe(x, depth + 1) for x in list(v)[:10]]
    if depth < 2 and isinstance(v, dict):
        return {str(k)[:60]: json_safe(x, depth + 1) for k, x in list(v.items())[:10]}
    text = repr(v)
    return text if len(text) <= 200 else text[:200] + "…"


_ALLOWED_BY_TYPE = {
    "timezone_aware": "an ISO-8601 date-time with a UTC offset, e.g. 2001-01-01T00:00:00Z",
    "datetime_parsing": "an ISO-8601 date-time with a UTC offset, e.g. 2001-01-01T00:00:00Z",
    "datetime_type": "an ISO-8601 date-time with a UTC offset, e.g. 2001-01-01T00:00:00Z",
    "date_parsing": "an ISO-8601 date YYYY-MM-DD", "date_from_datetime_parsing": "an ISO-8601 date YYYY-MM-DD",
    "float_type": "a JSON number", "int_type": "a JSON integer", "string_type": "a JSON string",
    "bool_type": "true or false", "model_type": "a JSON object", "dict_type": "a JSON object",
    "model_attributes_type": "a JSON object", "list_type": "a JSON array", "tuple_type": "a JSON array",
    "missing": "required", "union_tag_not_found": "an object with a 'kind' field",
}


def error_items(errors: Sequence[Any], root: type[BaseModel] | None) -> list[ErrorItem]:
    """Pydantic/FastAPI error dicts -> :class:`ErrorItem` (field path, value, allowed range, message).

    ``errors`` from ``ValidationError.errors()`` (locations relative to ``root``) or from FastAPI's
    ``RequestValidationError.errors()`` (locations starting with ``"body"``, ``"query"``, ``"header"``).
    """
    items = []
    for err in errors:
        loc: list[str | int] = [p if isinstance(p, int) else str(p) for p in err.get("loc", ())]
        rel = loc[1:] if loc and loc[0] in ("body", "query", "header", "path") else loc
        in_body = not loc or loc[0] not in ("query", "header", "path")
        ctx = err.get("ctx") or {}
        if root is not None and in_body and rel:
            field, allowed = describe_field(root, rel)
        else:
            field, allowed = (".".join(str(p) for p in rel) or "body"), None
        etype = str(err.get("type", "invalid"))
        raw_msg = str(err.get("msg", "invalid"))
        if etype == "json_invalid":
            field, allowed = "body", "a JSON document (RFC 8259; NaN and Infinity are read as numbers and rejected)"
            where = next((p for p in loc[1:] if isinstance(p, int)), None)  # FastAPI: ("body", char offset)
            raw_msg = f"body: not a JSON document: {ctx.get('error') or raw_msg}" + (
                "" if where is None else f" at character {where}")
        if "allowed" in ctx:
            allowed = ctx["allowed"]
        elif allowed is None and "expected" in ctx:
            allowed = ctx["expected"]
        elif allowed is None and "pattern" in ctx:
            allowed = f"text matching {ctx['pattern']}"
        elif allowed is None and "max_length" in ctx:
            allowed = f"at most {ctx['max_length']} characters" if etype.startswith("string") else \
                f"at most {ctx['max_length']} items"
        elif allowed is None and "min_length" in ctx:
            allowed = f"at least {ctx['min_length']} characters" if etype.startswith("string") else \
                f"at least {ctx['min_length']} items"
        elif allowed is None:
            allowed = _ALLOWED_BY_TYPE.get(etype)
        if etype == "extra_forbidden":
            guess = _did_you_mean(str(rel[-1]) if rel else "", allowed)
            raw_msg = "unknown field" + (f" (did you mean {guess}?)" if guess else "")
        hidden = etype in ("missing", "json_invalid")  # no value, or FastAPI's placeholder for it
        # a validator that names the offending value itself (e.g. a profile's date span) is quoted, not its input
        raw_value = ctx["value"] if "value" in ctx else err.get("input")
        value = None if hidden else echo_value(raw_value)
        msg = explain(field, raw_msg, None if hidden else value_text(raw_value), allowed)
        items.append(ErrorItem(field=field, loc=loc, value=value, allowed=json_safe(allowed), message=msg,
                               type=etype))
    return sorted(items, key=_rank)  # stable: pydantic's order within a rank


def value_text(v: Any) -> str | None:
    """How an offending value is quoted in a message (JSON spelling; NaN/inf as nan/inf; long values omitted)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else str(v)
    if v is None:
        return "null"
    if isinstance(v, str):
        return json.dumps(v if len(v) <= 60 else v[:60] + "…")
    if isinstance(v, list | tuple | dict):
        text = json.dumps(json_safe(v))
        return text if len(text) <= 80 else None
    return None


def explain(field: str, message: str, shown_value: str | None, allowed: Any) -> str:
    """``message`` completed to name the field, the value and the allowed range (each once)."""
    msg = message
    has_value = shown_value is None or any(
        re.search(rf"(?<![\w.]){re.escape(t)}(?![\w.])", msg) for t in {shown_value, shown_value.strip('"')} if t
    )  # a whole token: 0.0 is not named by "0.001", inf not by "info"
    if field and not msg.startswith(field):
        msg = f"{field}{'' if has_value else ' = ' + str(shown_value)}: {msg}"
    elif not has_value:
        msg += f" (got {shown_value})"
    if allowed is not None and "allowed range" not in msg:
        shown = json.dumps(allowed) if isinstance(allowed, list | dict) else str(allowed)
        if shown not in msg:
            msg += f" (allowed: {shown})"
    return msg
