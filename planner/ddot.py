"""D-ddot models: the second time derivative of Galski's ground-track drift D (Eq 5), m/s^2.

Under drag the semi-major axis decays (a_dot < 0) and D accelerates eastward: D-ddot > 0.

* :class:`PhysicsDdot` - straight from density: the orbit-averaged drag decay rate of the mean-element
  propagator at the reference mean state, converted by the inverse of Galski Eq 13
  (``models.drift.drift_acceleration_from_decay``).
* :class:`PolynomialDdot` - the method of Orlando, Kuga & Galski (ISSFD 2009, ref [2] of Galski &
  Orlando): D-ddot as one polynomial in F10.7 per Kp value (:class:`DdotTable`), evaluated with
  the forecast F10.7 and Kp at t.
* :class:`ConstantDdot` - a fixed value (synthetic tests, what-if runs).

The table is fitted by :func:`fit_ddot_table` from runs of the truth simulator (full force model,
NRLMSIS 2.1 drag, constant activity) started on the reference state: for each (F10.7, Kp) a short
arc of orbit-averaged D is computed, and D-ddot is twice the quadratic coefficient of a
least-squares fit. The coefficients of the 2009 paper are not published; this reproduces its method.
Over a 3-4 day arc the lunar periodic terms add a few m/day^2 that depend on the epoch and average
out over a month, so the same arc is also run without drag and subtracted: the table holds the
drag-induced (activity-dependent) D-ddot; the drag-free value of the arc is kept in the provenance.

Regenerate the shipped table with ``python -m planner.ddot --satellite cbers --out
planner/data/ddot_cbers.json``.

Layering note: DESIGN.md says planner/ never runs the truth simulator; the table fit is an offline
data-generation step that does, on request of the project (it could move to analytics/ later).
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from models.drift import ReferenceTrack, drift_acceleration_from_decay
from models.errors import InputError
from models.reference import ReferenceOrbit, reference_preset
from models.satellite import DEFAULT_PRESET, Satellite
from models.satellite import preset as satellite_preset
from models.spaceweather import SolarProfile, kp_from_ap
from models.versions import package_versions
from planner.prediction import ddot_along_flow

FloatArray = npt.NDArray[np.float64]

SECONDS_PER_DAY = 86400.0  # s
MPS2_PER_M_PER_DAY2 = 1.0 / SECONDS_PER_DAY**2  # (m/s^2) per (m/day^2)
F107_VALIDITY_SFU = (70.0, 300.0)  # sfu, Galski & Orlando sec. 3: the polynomials stop at 300 sfu
DEFAULT_F107_SFU: tuple[float, ...] = (70.0, 90.0, 110.0, 130.0, 150.0, 170.0, 190.0, 210.0, 230.0, 250.0,
                                       270.0, 290.0, 300.0)
DEFAULT_KP: tuple[float, ...] = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
DEFAULT_EPOCH = datetime(2001, 1, 1, tzinfo=UTC)  # the presets' start (models.spaceweather)
DEFAULT_ARC_DAYS = 3.0  # d, arc per (F10.7, Kp) run
DEFAULT_SAMPLE_S = 180.0  # s, Galski's dt_C
DEFAULT_DEGREE = 4
TABLE_FORMAT = "trackkeeper.ddot_table/1"
DATA_DIR = Path(__file__).resolve().parent / "data"
CBERS_TABLE_PATH = DATA_DIR / "ddot_cbers.json"


@runtime_checkable
class DdotModel(Protocol):
    """Second derivative of D at ``t_s`` (seconds since the simulation epoch), m/s^2; > 0 under drag."""

    def ddot_mps2(self, t_s: float) -> float: ...


# --------------------------------------------------------------------------------------------------
# Simple models
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ConstantDdot:
    """A fixed D-ddot (m/s^2)."""

    value_mps2: float

    def __post_init__(self) -> None:
        if not math.isfinite(self.value_mps2):
            raise InputError(f"value_mps2: {self.value_mps2!r} is outside the allowed range: finite m/s^2")

    def ddot_mps2(self, t_s: float) -> float:
        return self.value_mps2


class SumDdot:
    """The sum of D-ddot models: e.g. the polynomial's drag D-ddot plus the luni-solar D-ddot of a drag-free
    ``PhysicsDdot(luni_solar=True)`` (the polynomial table holds the drag-induced part only)."""

    def __init__(self, *models: DdotModel) -> None:
        if not models:
            raise InputError("models: at least one D-ddot model is required")
        self.models = models

    def ddot_mps2(self, t_s: float) -> float:
        return float(sum(m.ddot_mps2(t_s) for m in self.models))


class TabulatedDdot:
    """Any DdotModel sampled once on a uniform grid and interpolated linearly (the closed loop asks
    every 180 s; the underlying models cost 20-60 us a call, D-ddot changes on time scales of hours).

    The model is evaluated every ``sample_step_s`` (a whole number of steps, default 3 h = 3 steps) and the
    ``step_s`` table between those samples is their linear interpolation: the physics D-ddot costs ~0.4 ms an
    evaluation (three mean-element rate calls), 3.4 s CPU for an hourly year. Its content: daily F10.7 and
    3-hourly ap steps (kinks at whole 3 h from a midnight epoch, where the samples are) and the half-month lunar
    and 27-day solar terms. Measured against the hourly evaluation over a year (moderate and critical presets, the
    CBERS preset from 2001-01-01 as analytics.scenario): linear from 3 h samples is within 5.3e-5 of max |D''|
    (cubic spline 3.9e-4: the kinks), from 6 h 2.4e-4; CelesTrak 2003 (3-hourly ap storms) 1.3e-3; the model's
    3 % arc error against the truth is far larger. ``sample_step_s=None`` (or ``step_s``): every node evaluated."""

    def __init__(self, model: DdotModel, t0_s: float, t1_s: float, step_s: float = 3600.0,
                 sample_step_s: float | None = 3 * 3600.0) -> None:
        if not (math.isfinite(t0_s) and math.isfinite(t1_s) and t1_s > t0_s and step_s > 0):
            raise InputError(f"span: {t0_s!r}..{t1_s!r} s with step {step_s!r} s must be finite, increasing")
        every = 1 if sample_step_s is None else int(round(sample_step_s / step_s))
        if sample_step_s is not None and not (math.isfinite(sample_step_s) and every >= 1
                                              and abs(every * step_s - sample_step_s) <= 1e-9 * sample_step_s):
            raise InputError(f"sample_step_s = {sample_step_s!r} s is outside the allowed values: a whole number "
                             f"(>= 1) of steps of {step_s!r} s, or None")
        n = int(math.ceil((t1_s - t0_s) / step_s)) + 1
        self.t_s = t0_s + step_s * np.arange(n)
        idx = np.unique(np.append(np.arange(0, n, every), n - 1))  # the evaluated nodes (always the last)
        vals = np.array([model.ddot_mps2(float(t)) for t in self.t_s[idx]])
        self.values = vals if idx.size == n else np.interp(self.t_s, self.t_s[idx], vals)
        if not np.all(np.isfinite(self.values)):
            raise InputError("ddot model: non-finite D-ddot on the tabulation grid")
        self.source = model
        self._t: list[float] = self.t_s.tolist()  # plain floats for the scalar path
        self._v: list[float] = self.values.tolist()

    def ddot_mps2(self, t_s: float) -> float:
        """``numpy.interp`` at one time, in plain floats (the same operations, bit for bit: the closed loop asks
        every 180 s and numpy's per-call overhead was most of the cost)."""
        x = float(t_s)
        xp, fp = self._t, self._v
        if not x == x:  # NaN: numpy's answer
            return float(np.interp(x, self.t_s, self.values))
        if x >= xp[-1]:
            return fp[-1]
        if x < xp[0]:
            return fp[0]
        j = bisect.bisect_right(xp, x) - 1
        if xp[j] == x:
            return fp[j]
        slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
        res = slope * (x - xp[j]) + fp[j]
        if res != res:
            res = slope * (x - xp[j + 1]) + fp[j + 1]
            if res != res and fp[j] == fp[j + 1]:
                res = fp[j]
        return res


class _RatesSource(Protocol):
    def rates(self, t: float, x: FloatArray) -> FloatArray: ...


def reference_mean_state(ref: ReferenceOrbit, raan0_rad: float = 0.0, u0_rad: float = 0.0) -> FloatArray:
    """Mean state [a, e_x, e_y, i, RAAN, u] of the reference orbit at t = 0."""
    return np.array([ref.a_m, ref.ex, ref.ey, ref.i_rad, raan0_rad, u0_rad], dtype=np.float64)


class PhysicsDdot:
    """D-ddot of the mean-element model at the reference mean state moved along the reference to t (RAAN
    and u advance at the reference rates; a, e, i stay the reference's).

    ``luni_solar=False``: drag only, ``drift_acceleration_from_decay(a_dot)`` with a_dot the drag decay rate
    of ``MeanElementPropagator.rates``. ``luni_solar=True``: the whole D-ddot of the model, the derivative of
    Ḋ along the mean flow (``planner.prediction.ddot_along_flow``), which adds the luni-solar inclination
    drift (through dΩ̇/di) and the time change of the luni-solar RAAN and u rates to the drag term. Measured
    against the truth's D-ddot (twice the quadratic coefficient of the orbit-averaged D of each arc
    ≥ 1.5 days between the burns of a closed-loop year, seed 1, ±100 m): drag only is 3.0 % low with a
    9.9 % scatter (moderate profile, 77 arcs) and 3.9 % low with 12.3 % (critical, 78 arcs), mostly the
    half-month lunar term; the whole D-ddot (with the mean model's luni-solar u-dot) is 0.5 % low with
    2.9 % (moderate, 69 arcs of the run it controlled) and 1.0 % low with 3.7 % (critical, 79 arcs)."""

    def __init__(self, mean_propagator: _RatesSource, ref: ReferenceOrbit, x_ref: npt.ArrayLike,
                 luni_solar: bool = False) -> None:
        x = np.asarray(x_ref, dtype=np.float64)
        if x.shape != (6,) or not np.all(np.isfinite(x)):
            raise InputError(f"x_ref: shape {x.shape} must be (6,) finite [a, ex, ey, i, raan, u]")
        if not (6.3e6 < x[0] < 8.5e6):
            raise InputError(f"x_ref[0] (a): {x[0]!r} m is outside the allowed range 6.3e6..8.5e6 m (LEO)")
        if not isinstance(luni_solar, bool):
            raise InputError(f"luni_solar = {luni_solar!r} is not a bool")
        self.mean_propagator = mean_propagator
        self.ref = ref
        self.x_ref = x
        self.luni_solar = luni_solar

    def _state(self, t_s: float) -> FloatArray:
        x = self.x_ref.copy()
        x[4] += self.ref.raan_dot * t_s
        x[5] += self.ref.u_dot * t_s
        return x

    def decay_rate_mps(self, t_s: float) -> float:
        return float(self.mean_propagator.rates(float(t_s), self._state(t_s))[0])

    def ddot_mps2(self, t_s: float) -> float:
        if self.luni_solar:
            return float(ddot_along_flow(self.mean_propagator, self.ref, float(t_s), self._state(t_s)))
        return float(drift_acceleration_from_decay(self.decay_rate_mps(t_s), self.ref))


# --------------------------------------------------------------------------------------------------
# The polynomial table
# --------------------------------------------------------------------------------------------------


def _horner(coeffs: Sequence[float], x: float) -> float:
    acc = 0.0
    for c in reversed(coeffs):
        acc = acc * x + c
    return acc


def _floats(name: str, values: Any) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: {values!r} must be a sequence of numbers") from exc
    if not all(math.isfinite(v) for v in out):
        raise InputError(f"{name}: {out!r} must all be finite")
    return out


def _pair(values: Any) -> tuple[float, float]:
    v = _floats("f107_range_sfu", values)
    if len(v) != 2:
        raise InputError(f"f107_range_sfu: {v!r} must be (low, high)")
    return v[0], v[1]


@dataclass(frozen=True)
class DdotTable:
    """D-ddot(F10.7, Kp) polynomials, one per Kp row (Orlando, Kuga & Galski 2009 method).

    ``coefficients[j]`` are the polynomial of row ``kp_values[j]`` in *ascending* powers of F10.7 in
    sfu, giving D-ddot in m/day^2: ``sum_i c_i F^i``. Between rows the value is interpolated linearly
    in Kp. Residuals of each row's fit (m/day^2): RMS and max absolute over the fitted F10.7 values.
    ``fit_f107_sfu`` / ``fit_ddot_m_per_day2`` keep the simulator samples the rows were fitted to.
    """

    satellite: str
    kp_values: tuple[float, ...]
    coefficients: tuple[tuple[float, ...], ...]
    rms_residual_m_per_day2: tuple[float, ...]
    max_residual_m_per_day2: tuple[float, ...]
    f107_range_sfu: tuple[float, float] = F107_VALIDITY_SFU
    fit_f107_sfu: tuple[float, ...] = ()
    fit_ddot_m_per_day2: tuple[tuple[float, ...], ...] = ()
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        kp = _floats("kp_values", self.kp_values)
        coeffs = tuple(_floats(f"coefficients[{j}]", row) for j, row in enumerate(self.coefficients))
        rms = _floats("rms_residual_m_per_day2", self.rms_residual_m_per_day2)
        mx = _floats("max_residual_m_per_day2", self.max_residual_m_per_day2)
        rng = _floats("f107_range_sfu", self.f107_range_sfu)
        fit_f = _floats("fit_f107_sfu", self.fit_f107_sfu)
        fit_d = tuple(_floats(f"fit_ddot_m_per_day2[{j}]", row) for j, row in enumerate(self.fit_ddot_m_per_day2))
        if len(kp) < 1 or any(b <= a for a, b in zip(kp, kp[1:], strict=False)):
            raise InputError(f"kp_values: {kp!r} must be a non-empty strictly increasing sequence")
        if kp[0] < 0.0 or kp[-1] > 9.0:
            raise InputError(f"kp_values: {kp!r} is outside the allowed range 0..9")
        for name, seq in (("coefficients", coeffs), ("rms_residual_m_per_day2", rms),
                          ("max_residual_m_per_day2", mx)):
            if len(seq) != len(kp):
                raise InputError(f"{name}: {len(seq)} rows must equal the number of kp_values ({len(kp)})")
        if any(not 1 <= len(row) <= 8 for row in coeffs):
            raise InputError("coefficients: every row must hold 1..8 coefficients (degree 0..7)")
        if len(rng) != 2 or not (0.0 < rng[0] < rng[1]):
            raise InputError(f"f107_range_sfu: {rng!r} must be (low, high) with 0 < low < high sfu")
        if fit_d and (len(fit_d) != len(kp) or any(len(r) != len(fit_f) for r in fit_d)):
            raise InputError("fit_ddot_m_per_day2: must have one row per kp value, one value per fit_f107_sfu")
        object.__setattr__(self, "kp_values", kp)
        object.__setattr__(self, "coefficients", coeffs)
        object.__setattr__(self, "rms_residual_m_per_day2", rms)
        object.__setattr__(self, "max_residual_m_per_day2", mx)
        object.__setattr__(self, "f107_range_sfu", (rng[0], rng[1]))
        object.__setattr__(self, "fit_f107_sfu", fit_f)
        object.__setattr__(self, "fit_ddot_m_per_day2", fit_d)
        object.__setattr__(self, "provenance", dict(self.provenance))

    @property
    def degree(self) -> int:
        return max(len(row) for row in self.coefficients) - 1

    def check_f107(self, f107_sfu: float) -> float:
        f = float(f107_sfu)
        lo, hi = self.f107_range_sfu
        if not (math.isfinite(f) and lo <= f <= hi):
            raise InputError(f"f107_sfu: {f107_sfu:g} is outside the polynomial's validity range {lo:g}..{hi:g} sfu")
        return f

    def check_kp(self, kp: float) -> float:
        k = float(kp)
        lo, hi = self.kp_values[0], self.kp_values[-1]
        if not (math.isfinite(k) and lo - 1e-9 <= k <= hi + 1e-9):
            raise InputError(f"kp: {kp:g} is outside the table's Kp range {lo:g}..{hi:g}")
        return min(max(k, lo), hi)

    def row_value(self, j: int, f107_sfu: float) -> float:
        """D-ddot (m/day^2) of Kp row ``j`` at F10.7 (validated)."""
        return _horner(self.coefficients[j], self.check_f107(f107_sfu))

    def evaluate(self, f107_sfu: float, kp: float) -> float:
        """D-ddot in m/day^2 at (F10.7, Kp); linear in Kp between rows. InputError outside the ranges."""
        f = self.check_f107(f107_sfu)
        k = self.check_kp(kp)
        kps = self.kp_values
        if len(kps) == 1:
            return _horner(self.coefficients[0], f)
        j = int(np.searchsorted(np.asarray(kps), k, side="right")) - 1
        j = min(max(j, 0), len(kps) - 2)
        w = (k - kps[j]) / (kps[j + 1] - kps[j])
        lo = _horner(self.coefficients[j], f)
        hi = _horner(self.coefficients[j + 1], f)
        return (1.0 - w) * lo + w * hi

    def evaluate_mps2(self, f107_sfu: float, kp: float) -> float:
        """D-ddot in m/s^2 at (F10.7, Kp)."""
        return self.evaluate(f107_sfu, kp) * MPS2_PER_M_PER_DAY2

    # --- JSON --------------------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        return {
            "format": TABLE_FORMAT,
            "satellite": self.satellite,
            "quantity": "D-ddot, second time derivative of Galski's ground-track drift D (Eq 5), m/day^2",
            "polynomial": "per Kp row: D-ddot = sum_i coefficients[i] * F10.7^i (ascending powers, F10.7 in sfu)",
            "kp_interpolation": "linear in Kp between rows",
            "f107_range_sfu": list(self.f107_range_sfu),
            "kp_values": list(self.kp_values),
            "coefficients": [list(r) for r in self.coefficients],
            "rms_residual_m_per_day2": list(self.rms_residual_m_per_day2),
            "max_residual_m_per_day2": list(self.max_residual_m_per_day2),
            "fit_f107_sfu": list(self.fit_f107_sfu),
            "fit_ddot_m_per_day2": [list(r) for r in self.fit_ddot_m_per_day2],
            "provenance": dict(self.provenance),
        }

    @classmethod
    def from_json_dict(cls, obj: Mapping[str, Any]) -> DdotTable:
        if not isinstance(obj, Mapping):
            raise InputError(f"ddot table: a JSON object is required, got {type(obj).__name__}")
        fmt = obj.get("format")
        if fmt != TABLE_FORMAT:
            raise InputError(f"ddot table format: {fmt!r} is not {TABLE_FORMAT!r}")
        try:
            return cls(
                satellite=str(obj["satellite"]),
                kp_values=tuple(obj["kp_values"]),
                coefficients=tuple(tuple(r) for r in obj["coefficients"]),
                rms_residual_m_per_day2=tuple(obj["rms_residual_m_per_day2"]),
                max_residual_m_per_day2=tuple(obj["max_residual_m_per_day2"]),
                f107_range_sfu=_pair(obj.get("f107_range_sfu", F107_VALIDITY_SFU)),
                fit_f107_sfu=tuple(obj.get("fit_f107_sfu", ())),
                fit_ddot_m_per_day2=tuple(tuple(r) for r in obj.get("fit_ddot_m_per_day2", ())),
                provenance=dict(obj.get("provenance", {})),
            )
        except KeyError as exc:
            raise InputError(f"ddot table: missing field {exc.args[0]!r}") from exc
        except TypeError as exc:
            raise InputError(f"ddot table: malformed field ({exc})") from exc

    def save(self, path: str | Path) -> None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(p.suffix + ".tmp")
        tmp.write_text(json.dumps(self.to_json_dict(), indent=1) + "\n", encoding="utf-8")
        tmp.replace(p)

    @classmethod
    def load(cls, path: str | Path) -> DdotTable:
        p = Path(path)
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise InputError(f"ddot table path: {str(p)!r} does not exist") from exc
        except json.JSONDecodeError as exc:
            raise InputError(f"ddot table path: {str(p)!r} is not valid JSON ({exc})") from exc
        return cls.from_json_dict(obj)


def load_cbers_table() -> DdotTable:
    """The shipped CBERS table (planner/data/ddot_cbers.json)."""
    return DdotTable.load(CBERS_TABLE_PATH)


F107Source = Literal["daily", "previous_day", "centred_81d"]
KpSource = Literal["daily_ap", "3-hourly"]


class PolynomialDdot:
    """D-ddot from a :class:`DdotTable` with the (forecast) profile's F10.7 and Kp at t.

    ``t_s`` counts from ``epoch`` (default: the profile start). F10.7: the daily value of the day
    (``"daily"``, the paper's on-board input), the previous day's (``"previous_day"``, what NRLMSIS
    reads), or the centred 81-day mean (``"centred_81d"``). Kp: ``"daily_ap"`` (default) is the Kp
    whose ap equals the day's daily Ap - the index the density model sees, and the one the table was
    fitted with (constant Kp); ``"3-hourly"`` the slot's Kp. Outside the table's ranges the call
    raises InputError (e.g. F10.7 above 300 sfu)."""

    def __init__(self, table: DdotTable, profile: SolarProfile, epoch: datetime | None = None,
                 f107_source: F107Source = "daily", kp_source: KpSource = "daily_ap") -> None:
        if f107_source not in ("daily", "previous_day", "centred_81d"):
            raise InputError(f"f107_source: {f107_source!r} is not one of daily, previous_day, centred_81d")
        if kp_source not in ("daily_ap", "3-hourly"):
            raise InputError(f"kp_source: {kp_source!r} is not one of daily_ap, 3-hourly")
        if epoch is not None and (epoch.tzinfo is None or epoch.utcoffset() is None):
            raise InputError(f"epoch: {epoch.isoformat()} must be timezone-aware (UTC)")
        self.table = table
        self.profile = profile
        self.offset_s = 0.0 if epoch is None else (epoch - profile.start).total_seconds()
        self.f107_source = f107_source
        self.kp_source = kp_source

    def inputs_at(self, t_s: float) -> tuple[float, float]:
        """(F10.7 in sfu, Kp) used at ``t_s``."""
        tp = float(t_s) + self.offset_s
        prof = self.profile
        if self.f107_source == "daily":
            f = prof.f107_at(tp)
        elif self.f107_source == "previous_day":
            f = prof.f107_at(max(tp - SECONDS_PER_DAY, 0.0))
        else:
            f = prof.f107a_at(tp)
        if self.kp_source == "3-hourly":
            k = prof.kp_at(tp)
        else:
            k = float(kp_from_ap(prof.ap_daily_mean[prof.day_index(tp)]))
        return f, k

    def ddot_mps2(self, t_s: float) -> float:
        f, k = self.inputs_at(t_s)
        return self.table.evaluate_mps2(f, k)


# --------------------------------------------------------------------------------------------------
# Fitting from the truth simulator
# --------------------------------------------------------------------------------------------------


def _midnight(t: datetime) -> datetime:
    t = t.astimezone(UTC)
    return datetime(t.year, t.month, t.day, tzinfo=UTC)


def quadratic_ddot(t_s: FloatArray, d_m: FloatArray) -> tuple[float, float]:
    """Least-squares D(t) = c0 + c1 t + c2 t^2 (t in days): returns (D-ddot = 2 c2 in m/day^2, RMS residual m)."""
    td = np.asarray(t_s, dtype=np.float64) / SECONDS_PER_DAY
    d = np.asarray(d_m, dtype=np.float64)
    c = np.polynomial.polynomial.polyfit(td - td.mean(), d, 2)
    res = d - np.polynomial.polynomial.polyval(td - td.mean(), c)
    return float(2.0 * c[2]), float(np.sqrt(np.mean(res * res)))


class DdotSimulator:
    """Runs the truth simulator (full ForceModel(): J2..J6, NRLMSIS 2.1 drag, Sun and Moon) from the
    reference state at constant activity and measures D-ddot by a quadratic fit of orbit-averaged D.

    The initial state on the reference and the drag-free series are computed once; each
    :meth:`ddot_m_per_day2` call then costs one ``days``-long drag run (~0.2 s for 3 days)."""

    def __init__(self, satellite: Satellite | str = DEFAULT_PRESET, ref: ReferenceOrbit | None = None,
                 epoch: datetime = DEFAULT_EPOCH, days: float = DEFAULT_ARC_DAYS,
                 sample_s: float = DEFAULT_SAMPLE_S, drag: str = "msis") -> None:
        from models.propagator import ForceModel
        from models.truth import initial_state_on_reference

        if not (math.isfinite(days) and 1.0 <= days <= 30.0):
            raise InputError(f"days: {days!r} is outside the allowed range 1..30 days")
        if not (math.isfinite(sample_s) and 10.0 <= sample_s <= 600.0):
            raise InputError(f"sample_s: {sample_s!r} is outside the allowed range 10..600 s")
        if epoch.tzinfo is None or epoch.utcoffset() is None:
            raise InputError(f"epoch: {epoch.isoformat()} must be timezone-aware (UTC)")
        if drag not in ("msis", "msis00"):
            raise InputError(f"drag: {drag!r} is not one of msis, msis00")
        self.satellite = satellite_preset(satellite) if isinstance(satellite, str) else satellite
        if ref is None and not isinstance(satellite, str):
            raise InputError("ref: a satellite given by its parameters needs its reference orbit")
        self.ref = ref if ref is not None else reference_preset(str(satellite))
        self.epoch = epoch
        self.days = float(days)
        self.sample_s = float(sample_s)
        self.drag = drag
        self.force_model = ForceModel(drag=drag)
        ini = initial_state_on_reference(self.ref, epoch)
        self.y0: FloatArray = np.asarray(ini.y0, dtype=np.float64)
        self.track: ReferenceTrack = ini.track
        self.t_s: FloatArray = np.arange(0.0, self.days * SECONDS_PER_DAY + 0.5 * self.sample_s, self.sample_s)
        self.period_s = 2.0 * math.pi / self.ref.u_dot
        # inner window: orbit averages not clipped at the ends
        self.mask = (self.t_s >= 0.5 * self.period_s) & (self.t_s <= self.t_s[-1] - 0.5 * self.period_s)
        self.gravity_drift_m = self._drift(ForceModel(zonal_degree=self.force_model.zonal_degree, drag="none",
                                                      third_body=self.force_model.third_body,
                                                      srp=self.force_model.srp), None)
        self.gravity_ddot_m_per_day2, _ = quadratic_ddot(self.t_s[self.mask], self.gravity_drift_m[self.mask])

    def _drift(self, force_model: Any, profile: SolarProfile | None) -> FloatArray:
        from models.elements import nonsingular_arrays
        from models.propagator import orbit_average
        from models.truth import default_truth

        prop = default_truth(self.satellite, self.epoch, profile, self.ref, force_model)
        states = prop.stepper(self.y0).states_at(self.t_s)
        el = nonsingular_arrays(states)
        raan = orbit_average(self.t_s, el["raan"], self.period_s)
        u = orbit_average(self.t_s, el["u"], self.period_s)
        return np.asarray(self.track.drift_m(self.t_s, raan, u), dtype=np.float64)

    def profile(self, f107_sfu: float, kp: float) -> SolarProfile:
        from models.spaceweather import constant

        start = _midnight(self.epoch)
        days = int(math.ceil((self.epoch - start).total_seconds() / SECONDS_PER_DAY + self.days)) + 2
        return constant(f107_sfu, kp, start=start, days=days)

    def drift_m(self, f107_sfu: float, kp: float) -> FloatArray:
        """Orbit-averaged D (m) of the drag run at t_s (no subtraction)."""
        return self._drift(self.force_model, self.profile(f107_sfu, kp))

    def ddot_m_per_day2(self, f107_sfu: float, kp: float) -> float:
        """Drag-induced D-ddot (m/day^2): quadratic fit of D(drag run) - D(drag-free run)."""
        d = self.drift_m(f107_sfu, kp) - self.gravity_drift_m
        return quadratic_ddot(self.t_s[self.mask], d[self.mask])[0]

    def __call__(self, pair: tuple[float, float]) -> float:
        return self.ddot_m_per_day2(*pair)


def fit_rows(f107_sfu: Sequence[float], ddot_rows: Sequence[Sequence[float]], degree: int,
             relative: bool = True) -> tuple[list[tuple[float, ...]], list[float], list[float]]:
    """Per-row least-squares polynomials in F10.7 (ascending powers) and their RMS / max residuals.

    ``relative``: minimise the *relative* residuals (weights 1/|D-ddot|). D-ddot spans 9..1700 m/day^2
    over 70..300 sfu; an unweighted degree-4 fit leaves ~3 % errors at 70 sfu, the relative fit < 1 %
    everywhere (what the controller's amplitude, ~ sqrt(D-ddot), is sensitive to)."""
    f = np.asarray(f107_sfu, dtype=np.float64)
    coeffs, rms, mx = [], [], []
    for row in ddot_rows:
        y = np.asarray(row, dtype=np.float64)
        w = 1.0 / np.maximum(np.abs(y), 1e-12) if relative else None
        p = np.polynomial.Polynomial.fit(f, y, degree, w=w)  # scaled domain for conditioning
        raw = np.asarray(p.convert().coef, dtype=np.float64)  # ascending powers of F10.7 in sfu
        c = tuple(float(v) for v in np.pad(raw, (0, degree + 1 - raw.size)))
        res = y - np.array([_horner(c, float(x)) for x in f])
        coeffs.append(c)
        rms.append(float(np.sqrt(np.mean(res * res))))
        mx.append(float(np.max(np.abs(res))))
    return coeffs, rms, mx


def _versions() -> dict[str, str]:
    return package_versions("numpy", "scipy", "numba", "pymsis")


def fit_ddot_table(satellite: Satellite | str = DEFAULT_PRESET, ref: ReferenceOrbit | None = None,
                   f107_values: Sequence[float] = DEFAULT_F107_SFU, kp_values: Sequence[float] = DEFAULT_KP,
                   days: float = DEFAULT_ARC_DAYS, degree: int = DEFAULT_DEGREE, epoch: datetime = DEFAULT_EPOCH,
                   sample_s: float = DEFAULT_SAMPLE_S, workers: int = 2, relative: bool = True,
                   progress: Callable[[str], None] | None = None) -> DdotTable:
    """Fit the D-ddot(F10.7, Kp) table by the method of Orlando, Kuga & Galski (2009).

    One truth run per (F10.7, Kp) of ``days`` days from the reference state (constant activity from
    ``spaceweather.constant``), D-ddot from a quadratic fit of orbit-averaged D minus the drag-free
    run, then one polynomial of ``degree`` (3 or 4 in the paper) in F10.7 per Kp (relative least
    squares unless ``relative=False``). ``workers`` > 1 runs the (F10.7, Kp) cases in that many
    processes.
    """
    f = _floats("f107_values", f107_values)
    k = _floats("kp_values", kp_values)
    if len(f) < 2 or any(b <= a for a, b in zip(f, f[1:], strict=False)):
        raise InputError(f"f107_values: {f!r} must be strictly increasing with at least 2 values")
    lo, hi = F107_VALIDITY_SFU
    if f[0] < 50.0 or f[-1] > 400.0:
        raise InputError(f"f107_values: {f[0]:g}..{f[-1]:g} is outside the allowed range 50..400 sfu (NRLMSIS)")
    if not k or any(b <= a for a, b in zip(k, k[1:], strict=False)) or k[0] < 0.0 or k[-1] > 9.0:
        raise InputError(f"kp_values: {k!r} is outside the allowed range: strictly increasing values in 0..9")
    if not (isinstance(degree, int) and 1 <= degree <= 7 and degree < len(f)):
        raise InputError(f"degree: {degree!r} is outside the allowed range 1..min(7, len(f107_values) - 1)")
    if not (isinstance(workers, int) and 1 <= workers <= 64):
        raise InputError(f"workers: {workers!r} is outside the allowed range 1..64")
    t0 = time.perf_counter()
    sim = DdotSimulator(satellite, ref, epoch, days, sample_s)
    pairs = [(fv, kv) for kv in k for fv in f]
    if workers > 1:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork")) as pool:
            values = list(pool.map(sim, pairs, chunksize=max(1, len(pairs) // (4 * workers))))
    else:
        values = [sim(p) for p in pairs]
    rows = [values[j * len(f):(j + 1) * len(f)] for j in range(len(k))]
    coeffs, rms, mx = fit_rows(f, rows, degree, relative=relative)
    rel = max(abs(_horner(c, fv) / y - 1.0) for c, row in zip(coeffs, rows, strict=True)
              for fv, y in zip(f, row, strict=True))
    elapsed = time.perf_counter() - t0
    if progress is not None:
        progress(f"{len(pairs)} truth runs of {days:g} d in {elapsed:.1f} s")
    sat = sim.satellite
    provenance: dict[str, Any] = {
        "method": ("Orlando, Kuga & Galski (ISSFD 2009): truth runs at constant F10.7 per Kp, "
                   "D-ddot = 2 x quadratic coefficient of a least-squares fit of orbit-averaged D, "
                   f"one degree-{degree} polynomial in F10.7 per Kp"),
        "gravity_subtracted": ("the same arc without drag is subtracted before the fit (removes the "
                               "lunar/solar periodic D-ddot of the arc)"),
        "gravity_ddot_m_per_day2": sim.gravity_ddot_m_per_day2,
        "force_model": sim.force_model.describe(),
        "atmosphere": "NRLMSIS 2.1 (pymsis), per-day table along the SSO (models.truth.build_density_source)",
        "space_weather": "constant F10.7 = F10.7a, constant Kp (ap from the Bartels table), "
                         "models.spaceweather.constant",
        "epoch": epoch.isoformat(),
        "arc_days": days,
        "sample_s": sample_s,
        "fit_window": "orbit averages not clipped at the ends: [T/2, end - T/2]",
        "fit_weighting": "relative (weights 1/D-ddot)" if relative else "unweighted",
        "max_relative_residual": rel,
        "satellite": {"name": sat.name, "mass_kg": sat.mass_kg, "drag_area_m2": sat.drag_area_m2,
                      "cd": sat.cd, "ballistic_m2_per_kg": sat.ballistic_m2_per_kg},
        "reference": {"N": sim.ref.N, "P": sim.ref.P, "Q": sim.ref.Q, "ltdn_h": sim.ref.ltdn_h,
                      "a_m": float(sim.ref.a_m), "i_deg": math.degrees(float(sim.ref.i_rad))},
        "versions": _versions(),
        "generated": datetime.now(UTC).replace(microsecond=0).isoformat(),
        "runtime_s": round(elapsed, 2),
        "workers": workers,
    }
    return DdotTable(satellite=sat.name, kp_values=k, coefficients=tuple(coeffs),
                     rms_residual_m_per_day2=tuple(rms), max_residual_m_per_day2=tuple(mx),
                     f107_range_sfu=(lo, hi), fit_f107_sfu=f,
                     fit_ddot_m_per_day2=tuple(tuple(float(v) for v in r) for r in rows), provenance=provenance)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m planner.ddot",
                                 description="Fit the D-ddot(F10.7, Kp) polynomial table from the truth simulator.")
    ap.add_argument("--satellite", default=DEFAULT_PRESET, help=f"satellite preset (default {DEFAULT_PRESET})")
    ap.add_argument("--out", type=Path, default=CBERS_TABLE_PATH, help="output JSON path")
    ap.add_argument("--days", type=float, default=DEFAULT_ARC_DAYS, help="arc per run, days (default 3)")
    ap.add_argument("--degree", type=int, default=DEFAULT_DEGREE, help="polynomial degree (default 4)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes (default 2)")
    ap.add_argument("--epoch", default=DEFAULT_EPOCH.isoformat(), help="UTC epoch, ISO-8601 (default 2001-01-01)")
    ap.add_argument("--f107", default=",".join(f"{v:g}" for v in DEFAULT_F107_SFU),
                    help="comma-separated F10.7 grid, sfu (default 70,90,...,290,300)")
    ap.add_argument("--kp", default=",".join(f"{v:g}" for v in DEFAULT_KP),
                    help="comma-separated Kp rows (default 0,1,...,9)")
    args = ap.parse_args(argv)
    try:
        epoch = datetime.fromisoformat(args.epoch)
        if epoch.tzinfo is None:
            epoch = epoch.replace(tzinfo=UTC)
        f107 = [float(v) for v in str(args.f107).split(",") if v.strip()]
        kp = [float(v) for v in str(args.kp).split(",") if v.strip()]
        table = fit_ddot_table(args.satellite, f107_values=f107, kp_values=kp, days=args.days,
                               degree=args.degree, epoch=epoch, workers=args.workers,
                               progress=lambda s: print(s, file=sys.stderr))
    except (InputError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table.save(args.out)
    print(f"wrote {args.out}: Kp {table.kp_values[0]:g}..{table.kp_values[-1]:g}, degree {table.degree}, "
          f"max residual {max(table.max_residual_m_per_day2):.3f} m/day^2", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "CBERS_TABLE_PATH", "ConstantDdot", "DdotModel", "DdotSimulator", "DdotTable", "F107_VALIDITY_SFU",
    "PhysicsDdot", "PolynomialDdot", "SumDdot", "fit_ddot_table", "fit_rows", "load_cbers_table", "quadratic_ddot",
    "reference_mean_state",
]
