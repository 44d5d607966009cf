"""A plan's maneuvers as a CCSDS Orbit Parameter Message (OPM, CCSDS 502.0-B-3, ODM v3) in KVN.

Library choice: the maintained Python NDM library on PyPI, ``ccsds-ndm`` (3.1.x, reads and writes
OPM KVN and XML), is GPL-3.0 licensed and would be a new dependency of the service; ``ccsds-ndm-py``
is a 0.0.x release. Neither fits, so the KVN is written here (a few dozen lines) and checked by
:func:`validate_opm`, which enforces the structure of 502.0-B-3 section 3 for what an OPM may hold:

* header: ``CCSDS_OPM_VERS`` first, then ``CLASSIFICATION`` (optional), ``CREATION_DATE``,
  ``ORIGINATOR``, ``MESSAGE_ID`` (optional);
* metadata: ``OBJECT_NAME``, ``OBJECT_ID``, ``CENTER_NAME``, ``REF_FRAME``, ``REF_FRAME_EPOCH``
  (optional), ``TIME_SYSTEM``;
* data: the state vector (``EPOCH``, ``X`` .. ``Z_DOT``, mandatory); osculating Keplerian elements
  (optional block, all keywords when present, one of ``TRUE_ANOMALY`` / ``MEAN_ANOMALY``, ``GM``);
  spacecraft parameters (optional); maneuver parameters (optional, repeated, all seven keywords in
  order: ``MAN_EPOCH_IGNITION``, ``MAN_DURATION``, ``MAN_DELTA_MASS`` (< 0), ``MAN_REF_FRAME``,
  ``MAN_DV_1..3``); user-defined parameters (``USER_DEFINED_*``);
* keywords in this order only, each once per block; ``COMMENT`` lines only at the start of the header
  (after the version line), of the metadata and of a data block; values of the right type (finite
  numbers, CCSDS ASCII time code A or B), units in brackets equal to the standard's; lines of at most
  254 characters.

Each tangential burn becomes one maneuver block, in the RTN frame (ΔV along T), ignition half a burn
before the burn's centre on the planned argument of latitude; the mass change is the rocket equation's.
The state vector is the osculating EME2000 state at the plan epoch.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime

from api.schemas import PlanResponse

OPM_VERSION = "3.0"
ORIGINATOR = "TRACKKEEPER"
MAX_LINE = 254  # characters per KVN line
GM_EARTH_KM3_S2 = 398600.4418  # km^3/s^2, WGS-84 GM (models/constants.py)

_TIME_A = re.compile(r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z?$")
_TIME_B = re.compile(r"^\d{4}-\d{3}T\d{2}:\d{2}:\d{2}(\.\d+)?Z?$")
_LINE = re.compile(r"^([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*(?:\[([^\]]*)\])?\s*$")
TIME_SYSTEMS = {"GMST", "GPS", "MET", "MRT", "SCLK", "TAI", "TCB", "TDB", "TCG", "TT", "UT1", "UTC"}
REF_FRAMES = {"EME2000", "GCRF", "GRC", "ICRF", "ITRF2000", "ITRF-93", "ITRF-97", "MCI", "TDR", "TEME", "TOD",
              "J2000", "ITRF", "ICRF3"}
MAN_FRAMES = REF_FRAMES | {"RTN", "RSW", "TNW"}


# --------------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------------
def _t(dt: datetime) -> str:
    return dt.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]


def _kv(key: str, value: str, unit: str | None = None) -> str:
    return f"{key:<20} = {value}" + (f" [{unit}]" if unit else "")


def _num(x: float, fmt: str) -> str:
    if not math.isfinite(x):
        raise ValueError(f"OPM value {x!r} is not finite")
    return format(x, fmt)


def _comment(text: str) -> str:
    clean = " ".join(text.replace("\r", " ").replace("\n", " ").split())
    return ("COMMENT " + clean)[:MAX_LINE]


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9 _.\-]", "_", text).strip() or "UNKNOWN"


def plan_to_opm(plan: PlanResponse, creation_date: datetime | None = None) -> str:
    """The plan's initial state, spacecraft and every burn as an OPM (KVN text, trailing newline)."""
    from analytics.commands import osculating_elements

    created = creation_date or datetime.now(UTC)
    st = plan.initial_state
    sat = plan.satellite
    lines = [
        _kv("CCSDS_OPM_VERS", OPM_VERSION),
        _comment(f"trackkeeper maneuver plan {plan.id}: strategy {plan.strategy}, status {plan.status}, "
                 f"truth check {plan.verification.status}, closed-loop rehearsal {plan.rehearsal.status}"),
        _comment(plan.message),
        _kv("CREATION_DATE", _t(created)),
        _kv("ORIGINATOR", ORIGINATOR),
        _kv("MESSAGE_ID", _safe(plan.id)),
        "",
        _comment("ground-track maintenance burns; dead-band "
                 f"[{plan.deadband_m[0]:g}, {plan.deadband_m[1]:g}] m at the equator"),
        _kv("OBJECT_NAME", _safe(sat.name).upper()),
        _kv("OBJECT_ID", _safe(sat.object_id)),
        _kv("CENTER_NAME", "EARTH"),
        _kv("REF_FRAME", "EME2000"),
        _kv("TIME_SYSTEM", "UTC"),
        "",
        _comment("osculating state at the plan epoch"),
        _kv("EPOCH", _t(st.epoch)),
    ]
    for key, v in zip(("X", "Y", "Z"), st.position_m, strict=True):
        lines.append(_kv(key, _num(v / 1e3, ".6f"), "km"))
    for key, v in zip(("X_DOT", "Y_DOT", "Z_DOT"), st.velocity_mps, strict=True):
        lines.append(_kv(key, _num(v / 1e3, ".9f"), "km/s"))
    kep = osculating_elements(st.position_m, st.velocity_mps)
    lines += [
        "",
        _comment("osculating Keplerian elements at EPOCH"),
        _kv("SEMI_MAJOR_AXIS", _num(kep.a_m / 1e3, ".6f"), "km"),
        _kv("ECCENTRICITY", _num(kep.e, ".9f")),
        _kv("INCLINATION", _num(math.degrees(kep.i_rad), ".9f"), "deg"),
        _kv("RA_OF_ASC_NODE", _num(math.degrees(kep.raan_rad), ".9f"), "deg"),
        _kv("ARG_OF_PERICENTER", _num(math.degrees(kep.argp_rad), ".9f"), "deg"),
        _kv("TRUE_ANOMALY", _num(math.degrees(kep.nu_rad), ".9f"), "deg"),
        _kv("GM", _num(GM_EARTH_KM3_S2, ".4f"), "km**3/s**2"),
        "",
        _comment("spacecraft at EPOCH"),
        _kv("MASS", _num(sat.mass_kg, ".3f"), "kg"),
        _kv("SOLAR_RAD_AREA", _num(sat.srp_area_m2, ".4f"), "m**2"),
        _kv("SOLAR_RAD_COEFF", _num(sat.cr, ".4f")),
        _kv("DRAG_AREA", _num(sat.drag_area_m2, ".4f"), "m**2"),
        _kv("DRAG_COEFF", _num(sat.cd, ".4f")),
    ]
    for m in plan.maneuvers:
        for j, b in enumerate(m.burns):
            lines += [
                "",
                _comment(f"maneuver {m.index} burn {j + 1}/{len(m.burns)} ({m.kind}): delta a {m.delta_a_m:.3f} m, "
                         f"u {b.u_deg:.3f} deg, centre {_t(b.center_epoch)}"),
                _kv("MAN_EPOCH_IGNITION", _t(b.ignition_epoch)),
                _kv("MAN_DURATION", _num(b.duration_s, ".3f"), "s"),
                _kv("MAN_DELTA_MASS", _num(-b.propellant_kg, ".6e"), "kg"),
                _kv("MAN_REF_FRAME", "RTN"),
                _kv("MAN_DV_1", _num(0.0, ".9f"), "km/s"),
                _kv("MAN_DV_2", _num(b.dv_mps / 1e3, ".12f"), "km/s"),
                _kv("MAN_DV_3", _num(0.0, ".9f"), "km/s"),
            ]
    lines += [
        "",
        _comment("trackkeeper plan summary"),
        _kv("USER_DEFINED_PLAN_ID", _safe(plan.id)),
        _kv("USER_DEFINED_STRATEGY", _safe(plan.strategy)),
        _kv("USER_DEFINED_STATUS", _safe(plan.status)),
        _kv("USER_DEFINED_TOTAL_DV_MPS", _num(plan.summary.total_dv_mps, ".6f")),
        _kv("USER_DEFINED_PROPELLANT_KG", _num(plan.summary.propellant_kg, ".6f")),
    ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------
# validator
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Key:
    name: str
    kind: str  # "text" | "time" | "num" | "version" | "frame" | "man_frame" | "time_system"
    unit: str | None = None
    mandatory: bool = True
    lo: float | None = None
    lo_open: bool = False


@dataclass(frozen=True)
class _Block:
    name: str
    keys: tuple[_Key, ...]
    optional: bool = False
    repeated: bool = False


_KM, _KMS, _DEG = "km", "km/s", "deg"
_BLOCKS: tuple[_Block, ...] = (
    _Block("header", (
        _Key("CCSDS_OPM_VERS", "version"),
        _Key("CLASSIFICATION", "text", mandatory=False),
        _Key("CREATION_DATE", "time"),
        _Key("ORIGINATOR", "text"),
        _Key("MESSAGE_ID", "text", mandatory=False),
    )),
    _Block("metadata", (
        _Key("OBJECT_NAME", "text"),
        _Key("OBJECT_ID", "text"),
        _Key("CENTER_NAME", "text"),
        _Key("REF_FRAME", "frame"),
        _Key("REF_FRAME_EPOCH", "time", mandatory=False),
        _Key("TIME_SYSTEM", "time_system"),
    )),
    _Block("state vector", (
        _Key("EPOCH", "time"),
        _Key("X", "num", _KM), _Key("Y", "num", _KM), _Key("Z", "num", _KM),
        _Key("X_DOT", "num", _KMS), _Key("Y_DOT", "num", _KMS), _Key("Z_DOT", "num", _KMS),
    )),
    _Block("osculating Keplerian elements", (
        _Key("SEMI_MAJOR_AXIS", "num", _KM, lo=0.0, lo_open=True),
        _Key("ECCENTRICITY", "num", None, lo=0.0),
        _Key("INCLINATION", "num", _DEG),
        _Key("RA_OF_ASC_NODE", "num", _DEG),
        _Key("ARG_OF_PERICENTER", "num", _DEG),
        _Key("TRUE_ANOMALY|MEAN_ANOMALY", "num", _DEG),
        _Key("GM", "num", "km**3/s**2", lo=0.0, lo_open=True),
    ), optional=True),
    _Block("spacecraft parameters", (
        _Key("MASS", "num", "kg", mandatory=False, lo=0.0, lo_open=True),
        _Key("SOLAR_RAD_AREA", "num", "m**2", mandatory=False, lo=0.0),
        _Key("SOLAR_RAD_COEFF", "num", None, mandatory=False, lo=0.0),
        _Key("DRAG_AREA", "num", "m**2", mandatory=False, lo=0.0),
        _Key("DRAG_COEFF", "num", None, mandatory=False, lo=0.0),
    ), optional=True),
    _Block("maneuver parameters", (
        _Key("MAN_EPOCH_IGNITION", "time"),
        _Key("MAN_DURATION", "num", "s", lo=0.0),
        _Key("MAN_DELTA_MASS", "num", "kg"),
        _Key("MAN_REF_FRAME", "man_frame"),
        _Key("MAN_DV_1", "num", _KMS), _Key("MAN_DV_2", "num", _KMS), _Key("MAN_DV_3", "num", _KMS),
    ), optional=True, repeated=True),
)


@dataclass(frozen=True)
class _Tok:
    line: int
    key: str
    value: str
    unit: str | None
    comments_before: int


def _tokens(text: str, problems: list[str]) -> list[_Tok]:
    toks: list[_Tok] = []
    pending_comments = 0
    for n, raw in enumerate(text.splitlines(), start=1):
        if len(raw) > MAX_LINE:
            problems.append(f"line {n}: {len(raw)} characters > {MAX_LINE}")
        line = raw.strip()
        if not line:
            continue
        if line == "COMMENT" or line.startswith("COMMENT "):
            pending_comments += 1
            continue
        m = _LINE.match(line)
        if m is None:
            problems.append(f"line {n}: not 'KEYWORD = value [unit]': {line[:60]!r}")
            continue
        toks.append(_Tok(n, m.group(1), m.group(2), m.group(3), pending_comments))
        pending_comments = 0
    return toks


def _check_value(tok: _Tok, spec: _Key, problems: list[str]) -> None:
    where = f"line {tok.line}: {tok.key}"
    v = tok.value
    if v == "":
        problems.append(f"{where} has no value")
        return
    if spec.kind == "version" and v != OPM_VERSION:
        problems.append(f"{where} = {v!r}; this validator checks version {OPM_VERSION}")
    elif spec.kind == "time" and not (_TIME_A.match(v) or _TIME_B.match(v)):
        problems.append(f"{where} = {v!r} is not a CCSDS ASCII time (YYYY-MM-DDThh:mm:ss[.d])")
    elif spec.kind == "frame" and v not in REF_FRAMES:
        problems.append(f"{where} = {v!r} is not a reference frame of the standard")
    elif spec.kind == "man_frame" and v not in MAN_FRAMES:
        problems.append(f"{where} = {v!r} is not a maneuver reference frame (RTN, TNW, RSW or inertial)")
    elif spec.kind == "time_system" and v not in TIME_SYSTEMS:
        problems.append(f"{where} = {v!r} is not a time system of the standard")
    elif spec.kind == "num":
        try:
            x = float(v)
        except ValueError:
            problems.append(f"{where} = {v!r} is not a number")
            return
        if not math.isfinite(x):
            problems.append(f"{where} = {v!r} is not finite")
        elif spec.lo is not None and (x <= spec.lo if spec.lo_open else x < spec.lo):
            problems.append(f"{where} = {v} must be {'>' if spec.lo_open else '>='} {spec.lo:g}")
        if tok.key == "MAN_DELTA_MASS" and not x < 0.0:
            problems.append(f"{where} = {v} must be negative (mass is spent)")
    if tok.unit is not None and spec.unit is not None and tok.unit != spec.unit:
        problems.append(f"{where} unit [{tok.unit}] should be [{spec.unit}]")
    if tok.unit is not None and spec.unit is None:
        problems.append(f"{where} takes no unit (got [{tok.unit}])")


def validate_opm(text: str) -> list[str]:
    """Problems found in an OPM KVN text (empty list: valid per CCSDS 502.0-B-3 structure)."""
    problems: list[str] = []
    toks = _tokens(text, problems)
    if not toks or toks[0].key != "CCSDS_OPM_VERS":
        problems.append("the first keyword must be CCSDS_OPM_VERS")
        return problems
    if toks[0].comments_before:
        problems.append("COMMENT before CCSDS_OPM_VERS")
    i = 0
    for block in _BLOCKS:
        first_names = set()
        for k in block.keys:
            first_names.update(k.name.split("|"))
            if k.mandatory:
                break
        while True:
            if block.optional and (i >= len(toks) or toks[i].key not in first_names):
                break
            start = i
            for spec in block.keys:
                names = spec.name.split("|")
                if i < len(toks) and toks[i].key in names:
                    if i != start and toks[i].comments_before and not (block.name == "header" and i == 1):
                        problems.append(f"line {toks[i].line}: COMMENT inside the {block.name} block")
                    _check_value(toks[i], spec, problems)
                    i += 1
                elif spec.mandatory:
                    got = toks[i].key if i < len(toks) else "end of message"
                    problems.append(f"{block.name}: missing mandatory {spec.name} (found {got})")
            if not block.repeated or i == start:
                break
    while i < len(toks) and toks[i].key.startswith("USER_DEFINED_"):
        if toks[i].value == "":
            problems.append(f"line {toks[i].line}: {toks[i].key} has no value")
        i += 1
    for t in toks[i:]:
        problems.append(f"line {t.line}: keyword {t.key} is unknown here or out of order")
    return problems
