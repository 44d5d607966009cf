"""The planner's prediction model of the ground-track drift (not the truth): state ``(D, Ḋ, e_x, e_y)``.

Model (SI inside: s, m, m/s, m/s²):

* ``D̈(t)`` is given as samples on a time grid (from a forecast: :func:`ddot_profile_from_mean_model`
  differentiates Galski's D along a drag-on mean-element run, which yields the decay term and the
  luni-solar inclination-drift term through ``Ω̇(i)`` automatically; :func:`ddot_profile_from_callable`
  samples any ``ddot(t)`` model such as ``planner.ddot.PolynomialDdot``). Between samples D̈ is
  linear, so its first and second integrals ``I1(t) = ∫ D̈``, ``I2(t) = ∫ I1`` are *exact* piecewise
  quadratics and cubics (:class:`DdotProfile`). A free arc from ``(t0, D0, Ḋ0)`` is then the closed form

      D(t) = D0 + Ḋ0 (t − t0) + E(t, t0),   E(t, t0) = I2(t) − I2(t0) − I1(t0)(t − t0) = ∫_{t0}^{t} (t − s) D̈(s) ds
      Ḋ(t) = Ḋ0 + I1(t) − I1(t0).

* A burn changing the mean semi-major axis by Δa makes Ḋ jump by ``γ Δa`` with
  ``γ = dḊ/dΔa = −3π a_e/(T_te a_R)`` (Galski Eq 13 inverted, ``models.drift``); D is continuous.
* The eccentricity vector rotates about the frozen point ``(0, e_f)`` at the J2 perigee rate
  ``ω̇`` (Cook 1966; the same law as ``models.mean_elements``) and jumps by Δe at a burn:
  ``e(t) − e_f = R(ω̇ (t − t0)) (e0 − e_f)``.

Written once: the arc functions (:func:`excess`, :func:`coast`, :func:`rotate_e`, :func:`apply_burn`,
:func:`arc_end`) take an *ops* object and evaluate identically on numpy floats/arrays
(:class:`NumpyOps`) and on CasADi symbols (:class:`CasadiOps`): the integrals are exact piecewise
polynomials evaluated by index lookup (``numpy.searchsorted`` / ``casadi.low``) and a gather from the
same node tables, so epochs are continuous decision variables with exact derivatives.
``tests/planner/test_prediction.py`` checks the two agree to 1e-9 and checks the model against the
Cowell truth propagator over 30 days.

Robust envelopes (:class:`Margins`): Kuga's worst-case envelopes (Eqs 13-16, 37-38) generalised to a
time-varying D̈. ``τ`` after a burn the realised track lies within ``D_nom ± m(τ)`` with
``m(τ) = n σ_D + (|γ| ε + n σ_Ḋ) τ + ξ E(t_k + τ, t_k)``: ε the execution error of Δa (m), ξ the
relative error of the predicted D̈ and σ the navigation uncertainty of the state the burn was computed
from. Both ``D_nom + m`` and ``D_nom − m`` (for ξ < 1) are convex when D̈ ≥ 0, which the planners use.

Size (~900 lines): the prediction model every planner shares, kept together because its parts change
together. The D'' node tables (``DdotProfile``), the numpy / CasADi ops that read them and the closed forms
written once over those ops must stay consistent (tests/planner/test_prediction.py checks numpy and CasADi agree
to 1e-9); ``Margins``, ``PredictionModel`` and ``ControlProblem`` are that model with its envelopes, band and
windows. If it grows, the seams are "D'' from forecasts" (``ddot_profile_from_*``) and ``ControlProblem``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import numpy.typing as npt

from models.drift import drift_rate_change_per_delta_a
from models.errors import InputError
from models.reference import ReferenceOrbit, secular_rates

__all__ = [
    "MAX_ABS_DDOT_MPS2",
    "ArcState",
    "CasadiOps",
    "ControlProblem",
    "DdotProfile",
    "DriftState",
    "Margins",
    "MemoOps",
    "NumpyOps",
    "PredictedTrack",
    "PredictionModel",
    "apply_burn",
    "arc_end",
    "coast",
    "ddot_profile_from_callable",
    "ddot_along_flow",
    "ddot_profile_from_mean_model",
    "drift_gain_from_mean_model",
    "drift_rate_from_mean_model",
    "excess",
    "propagate_nodes",
    "rotate_e",
]

FloatArray = npt.NDArray[np.float64]
Scalar = Any  # float | numpy array | casadi.MX: the generic functions below accept all three

MAX_ABS_DDOT_MPS2 = 1.0e-6  # m/s², |D̈| limit (≈ 7.5 km/day²; CBERS at 300 sfu is ≈ 0.2 km/day²)
MAX_GRID_POINTS = 2_000_000  # samples; a 10-year grid at 3 min is 1.75 M
_PAD_FRACTION = 0.02  # the splines extend 2 % of the span (≥ 1 day) beyond the grid, D̈ held constant
SECONDS_PER_DAY = 86400.0  # s


# --------------------------------------------------------------------------------------------------
# D'' samples and their exact integrals
# --------------------------------------------------------------------------------------------------
def _finite_array(name: str, values: npt.ArrayLike) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} = {values!r} is not an array of real numbers") from exc
    if arr.ndim != 1:
        raise InputError(f"{name}: shape {arr.shape} is outside the allowed shapes (1-D array)")
    bad = ~np.isfinite(arr)
    if np.any(bad):
        raise InputError(f"{name}[{int(np.argmax(bad))}] = {float(arr[bad][0])!r} is not finite; "
                         "finite values are required")
    return arr


@dataclass(frozen=True)
class DdotProfile:
    """D̈ samples (m/s²) at increasing times (s since the plan epoch), linear in between.

    ``i1``/``i2`` are the exact integrals ``∫_{t0}^{t} D̈`` and ``∫_{t0}^{t} I1`` (zero at the first sample).
    They are kept as *node tables* on the (padded) grid: on interval j, with τ = t − t_j,
    ``I1 = I1_j + a_j τ + b_j τ²/2`` and ``I2 = I2_j + I1_j τ + a_j τ²/2 + b_j τ³/6`` (a_j = D̈(t_j), b_j the
    slope) — exact, C¹ / C², and evaluated by index lookup + gather on numpy and CasADi alike
    (``casadi.low``; CasADi's B-spline derivative nodes are avoided: the second derivative of a degree-1
    spline corrupts memory in casadi 3.8.2). The grid is extended by one sample on each side (D̈ held at
    its end values) so evaluation at and slightly beyond the ends is safe; :meth:`check_times` enforces
    the grid domain for user-facing evaluations.
    """

    t_s: FloatArray
    ddot_mps2: FloatArray
    source: str = "samples"
    _tables: FloatArray = field(init=False, repr=False, compare=False)  # rows: t, a, b, I1, I2
    _uniform: bool = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t = _finite_array("t_grid_s", self.t_s)
        d = _finite_array("ddot_mps2", self.ddot_mps2)
        if t.size < 2 or t.size > MAX_GRID_POINTS:
            raise InputError(f"t_grid_s: {t.size} samples is outside the allowed range 2..{MAX_GRID_POINTS}")
        if d.shape != t.shape:
            raise InputError(f"ddot_mps2: {d.size} samples, but t_grid_s has {t.size}; the lengths must match")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise InputError(f"t_grid_s[{k + 1}] = {float(t[k + 1])!r} s is not greater than t_grid_s[{k}] = "
                             f"{float(t[k])!r} s: times must be strictly increasing")
        big = np.abs(d) > MAX_ABS_DDOT_MPS2
        if np.any(big):
            k = int(np.argmax(big))
            raise InputError(f"ddot_mps2[{k}] = {float(d[k])!r} m/s^2 is outside the allowed range "
                             f"[-{MAX_ABS_DDOT_MPS2:g}, {MAX_ABS_DDOT_MPS2:g}] m/s^2")
        t = t.copy()
        d = d.copy()
        t.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "ddot_mps2", d)
        h = float(np.median(steps))
        uniform = bool(np.all(np.abs(steps - h) <= 1e-9 * max(h, 1.0)))
        pad = h if uniform else max(SECONDS_PER_DAY, _PAD_FRACTION * float(t[-1] - t[0]))
        tp = np.concatenate(([t[0] - pad], t, [t[-1] + pad]))
        if uniform:  # exactly equidistant nodes for the arithmetic lookup
            tp = t[0] + h * np.arange(-1, t.size + 1, dtype=float)
        ap = np.concatenate(([d[0]], d, [d[-1]]))
        dt = np.diff(tp)
        bp = np.concatenate((np.diff(ap) / dt, [0.0]))
        i1 = np.concatenate(([0.0], np.cumsum(ap[:-1] * dt + 0.5 * bp[:-1] * dt * dt)))
        i2 = np.zeros_like(i1)
        inc2 = i1[:-1] * dt + 0.5 * ap[:-1] * dt ** 2 + bp[:-1] * dt ** 3 / 6.0
        i2[1:] = np.cumsum(inc2)
        # zero at the first real sample t[0] = tp[1]: subtract the linear function I2(t0) + I1(t0)(t - t0)
        i1_0, i2_0 = i1[1], i2[1]
        i2 = i2 - i2_0 - i1_0 * (tp - tp[1])
        i1 = i1 - i1_0
        tables = np.ascontiguousarray(np.vstack([tp, ap, bp, i1, i2]), dtype=np.float64)
        tables.setflags(write=False)
        object.__setattr__(self, "_tables", tables)
        object.__setattr__(self, "_uniform", uniform)

    # ---- constructors ------------------------------------------------------------------------------
    @classmethod
    def constant(cls, ddot_mps2: float, horizon_s: float, t0_s: float = 0.0) -> DdotProfile:
        """Constant D̈ over ``[t0, t0 + horizon]`` (the setting of Kuga's analytic laws)."""
        if not (math.isfinite(horizon_s) and horizon_s > 0.0):
            raise InputError(f"horizon_s = {horizon_s!r} s is outside the allowed range (0, inf) s")
        return cls(np.array([t0_s, t0_s + horizon_s]), np.array([ddot_mps2, ddot_mps2]), source="constant")

    # ---- properties ---------------------------------------------------------------------------------
    @property
    def t_start_s(self) -> float:
        return float(self.t_s[0])

    @property
    def t_end_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def min_ddot_mps2(self) -> float:
        return float(np.min(self.ddot_mps2))

    @property
    def max_ddot_mps2(self) -> float:
        return float(np.max(self.ddot_mps2))

    @property
    def tables(self) -> FloatArray:
        """``(5, n + 2)`` node tables: padded times, D̈, D̈ slope, I1, I2."""
        return self._tables

    @property
    def uniform(self) -> bool:
        return self._uniform

    def check_times(self, name: str, t_s: npt.ArrayLike) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        if t.size == 0:
            return t
        tol = 1e-9 * max(1.0, abs(self.t_end_s))
        lo, hi = float(np.min(t)), float(np.max(t))
        if not (np.all(np.isfinite(t)) and lo >= self.t_start_s - tol and hi <= self.t_end_s + tol):
            raise InputError(f"{name}: times {lo!r}..{hi!r} s are outside the allowed range "
                             f"[{self.t_start_s!r}, {self.t_end_s!r}] s of the D'' samples")
        return t

    # ---- numpy evaluation ---------------------------------------------------------------------------
    def ddot(self, t_s: npt.ArrayLike) -> FloatArray:
        return np.asarray(np.interp(np.asarray(t_s, dtype=float), self._tables[0], self._tables[1]))

    def i1(self, t_s: npt.ArrayLike) -> FloatArray:
        return np.asarray(NumpyOps(self).i1(np.asarray(t_s, dtype=float)))

    def i2(self, t_s: npt.ArrayLike) -> FloatArray:
        return np.asarray(NumpyOps(self).i2(np.asarray(t_s, dtype=float)))

    def resampled(self, t_grid_s: npt.ArrayLike) -> DdotProfile:
        """The same piecewise-linear D̈ sampled on another grid inside the domain (exact where the
        new grid contains the old nodes)."""
        t = self.check_times("t_grid_s", t_grid_s)
        return DdotProfile(t, self.ddot(t), source=self.source)

    def shifted(self, dt_s: float) -> DdotProfile:
        """Time origin moved: new time = old time − dt_s."""
        return DdotProfile(self.t_s - dt_s, self.ddot_mps2, source=self.source)


# --------------------------------------------------------------------------------------------------
# ops: numpy / CasADi namespace switch
# --------------------------------------------------------------------------------------------------
def _piecewise(ops: NumpyOps | CasadiOps, t: Scalar) -> tuple[Scalar, Scalar]:
    """(I1, I2) at t from the node tables (generic: index lookup + gather + polynomial in τ)."""
    k = ops.lookup(t)
    tau = t - ops.take(0, k)
    a = ops.take(1, k)
    b = ops.take(2, k)
    i1 = ops.take(3, k)
    i2 = ops.take(4, k)
    return i1 + tau * (a + 0.5 * b * tau), i2 + tau * (i1 + tau * (0.5 * a + b * tau / 6.0))


class NumpyOps:
    """Numeric evaluation (floats or arrays)."""

    def __init__(self, profile: DdotProfile) -> None:
        self._tab = profile.tables
        self._n_int = self._tab.shape[1] - 1
        self._times: list[float] | None = None  # the scalar path's tables (built on its first use)
        self._nodes: list[tuple[float, float, float, float, float]] = []

    def lookup(self, t: Scalar) -> Any:
        return np.clip(np.searchsorted(self._tab[0], t, side="right") - 1, 0, self._n_int - 1)

    def take(self, row: int, k: Any) -> Any:
        return self._tab[row][k]

    def _scalar(self, t: float) -> tuple[float, float]:
        """(I1, I2) at one time in plain floats: the same lookup and the same operations as
        :func:`_piecewise` on arrays (identical results), without numpy's per-call overhead (the greedy's
        searches evaluate one time at a time)."""
        if self._times is None:
            self._times = self._tab[0].tolist()
            self._nodes = list(zip(*self._tab.tolist(), strict=True))
        k = min(max(bisect.bisect_right(self._times, t) - 1, 0), self._n_int - 1)
        tk, a, b, i1, i2 = self._nodes[k]
        tau = t - tk
        return i1 + tau * (a + 0.5 * b * tau), i2 + tau * (i1 + tau * (0.5 * a + b * tau / 6.0))

    def i1(self, t: Scalar) -> Scalar:
        if isinstance(t, float):
            return self._scalar(float(t))[0]
        out = _piecewise(self, np.asarray(t, dtype=float))[0]
        return float(out) if np.ndim(out) == 0 else np.asarray(out)

    def i2(self, t: Scalar) -> Scalar:
        if isinstance(t, float):
            return self._scalar(float(t))[1]
        out = _piecewise(self, np.asarray(t, dtype=float))[1]
        return float(out) if np.ndim(out) == 0 else np.asarray(out)

    @staticmethod
    def cos(x: Scalar) -> Scalar:
        return np.cos(x)

    @staticmethod
    def sin(x: Scalar) -> Scalar:
        return np.sin(x)

    @staticmethod
    def sqrt(x: Scalar) -> Scalar:
        return np.sqrt(x)


class _CasadiMath:
    """cos/sin/sqrt on CasADi symbols (shared by :class:`CasadiOps` and :class:`MemoOps`)."""

    @staticmethod
    def cos(x: Scalar) -> Scalar:
        return ca.cos(x)

    @staticmethod
    def sin(x: Scalar) -> Scalar:
        return ca.sin(x)

    @staticmethod
    def sqrt(x: Scalar) -> Scalar:
        return ca.sqrt(x)


class CasadiOps(_CasadiMath):
    """Symbolic evaluation: ``casadi.low`` index lookup (arithmetic on uniform grids) and the node values at
    that index. ``tables`` may be a CasADi symbol of shape ``(5 (n + 2), 1)`` laid out row by row
    (:meth:`DdotProfile.tables` flattened; parametric D̈: one NLP reused for new forecasts on the same
    grid; the values are then gathered from it) or default to the profile's numbers, read through a linear
    ``casadi.interpolant`` over the node index evaluated at the (integer) index: it returns the node values
    exactly, and its sparsity is one entry per call, where a gather with a symbolic index is seen by CasADi's
    sparsity propagation as depending on the whole table (an NLP build over a 5-year 6 h grid spent seconds
    there). With fixed tables on a uniform grid the symbols may be SX as well as MX (the interpolant is a call
    node).

    ``node_values`` (and, on a uniform grid, ``t0``): the same interpolant with its values (and the grid start)
    as symbols, filled by :meth:`node_values` of a profile with the same node count and step. The graph then
    depends only on the node count and step (on a non-uniform grid: on its times), so one NLP serves every
    forecast on such a grid (``planner.nlp``: the receding horizon's re-plans), in SX as well."""

    def __init__(self, profile: DdotProfile, tables: Any = None, node_values: Any = None, t0: Any = None) -> None:
        tab = profile.tables
        self._n = tab.shape[1]
        self._uniform = profile.uniform
        self._t0: Any = float(tab[0][0]) if t0 is None else t0
        self._h = float(tab[0][1] - tab[0][0])
        self._grid = ca.DM(tab[0])
        self._times = ca.MX(self._grid)
        self._flat: Any = None  # parametric tables: the rows a, b, I1, I2 back to back
        self._nodes: Any = None  # fixed tables: node index -> (t, a, b, I1, I2)
        self._values: Any = None  # symbolic node values of the parametric interpolant
        if node_values is not None:
            self._nodes = ca.interpolant("ddot_nodes", "linear", [np.arange(self._n, dtype=float)], 5,
                                         {"lookup_mode": ["exact"]})
            self._values = node_values
        elif tables is None:
            self._nodes = ca.interpolant("ddot_nodes", "linear", [np.arange(self._n, dtype=float)],
                                         self.node_values(profile).tolist(), {"lookup_mode": ["exact"]})
        else:
            self._flat = tables[self._n:]
        self._last: tuple[Any, Any] | None = None  # (index, node values): one interpolant call per lookup

    @staticmethod
    def node_values(profile: DdotProfile) -> FloatArray:
        """The node tables node-major (the 5 rows of node j together): the values behind ``node_values``."""
        return np.ascontiguousarray(profile.tables.T).ravel()

    @property
    def n_params(self) -> int:
        return int(5 * self._n)

    def lookup(self, t: Scalar) -> Any:
        if self._uniform:  # arithmetic index on the equidistant grid (derivative zero, no table needed)
            return ca.fmax(ca.fmin(ca.floor((t - self._t0) / self._h), self._n - 2), 0)
        return ca.fmin(ca.low(self._grid, t, {"lookup_mode": "binary"}), self._n - 2)

    def take(self, row: int, k: Any) -> Any:
        if row == 0 and self._uniform:
            return self._t0 + self._h * k
        if self._nodes is None:
            return self._times[k] if row == 0 else self._flat[k + (row - 1) * self._n]
        if self._last is None or self._last[0] is not k:
            self._last = (k, self._nodes(k) if self._values is None else self._nodes(k, self._values))
        return self._last[1][row]

    def i1(self, t: Scalar) -> Scalar:
        return _piecewise(self, t)[0]

    def i2(self, t: Scalar) -> Scalar:
        return _piecewise(self, t)[1]


class MemoOps(_CasadiMath):
    """Wraps :class:`CasadiOps` so repeated ``i1``/``i2`` calls on the *same* symbol share one lookup and one
    set of gathers (MX graphs do not merge identical sub-expressions by themselves)."""

    def __init__(self, ops: CasadiOps) -> None:
        self._ops = ops
        self._memo: list[tuple[Any, tuple[Any, Any]]] = []

    def _get(self, t: Scalar) -> tuple[Any, Any]:
        for key, val in self._memo:
            if key is t:
                return val
        val = _piecewise(self._ops, t)
        self._memo.append((t, val))
        return val

    def i1(self, t: Scalar) -> Scalar:
        return self._get(t)[0]

    def i2(self, t: Scalar) -> Scalar:
        return self._get(t)[1]


Ops = NumpyOps | CasadiOps | MemoOps


# --------------------------------------------------------------------------------------------------
# generic closed forms (numpy and CasADi alike)
# --------------------------------------------------------------------------------------------------
def excess(ops: Ops, t0: Scalar, t: Scalar) -> Scalar:
    """``E(t, t0) = ∫_{t0}^{t} (t − s) D̈(s) ds = I2(t) − I2(t0) − I1(t0)(t − t0)`` [m]."""
    return ops.i2(t) - ops.i2(t0) - ops.i1(t0) * (t - t0)


def coast(ops: Ops, t0: Scalar, d0: Scalar, v0: Scalar, t: Scalar) -> tuple[Scalar, Scalar]:
    """Free drift from ``(t0, D0, Ḋ0)`` to ``t``: ``(D, Ḋ)``."""
    return d0 + v0 * (t - t0) + excess(ops, t0, t), v0 + ops.i1(t) - ops.i1(t0)


def rotate_e(ops: Ops, w_rad_s: float, ey_frozen: float, ex0: Scalar, ey0: Scalar, dt: Scalar) -> tuple[Scalar, Scalar]:
    """Eccentricity vector after ``dt``: rotation about the frozen point ``(0, e_f)`` at ``ω̇`` (J2)."""
    c, s = ops.cos(w_rad_s * dt), ops.sin(w_rad_s * dt)
    qy = ey0 - ey_frozen
    return c * ex0 - s * qy, ey_frozen + s * ex0 + c * qy


def apply_burn(gain_per_s: float, v: Scalar, ex: Scalar, ey: Scalar, da: Scalar, dex: Scalar,
               dey: Scalar) -> tuple[Scalar, Scalar, Scalar]:
    """Post-burn ``(Ḋ, e_x, e_y)``: ``Ḋ += γ Δa`` (Galski Eq 13), ``e += Δe``."""
    return v + gain_per_s * da, ex + dex, ey + dey


@dataclass(frozen=True)
class ArcState:
    """A state ``(t, D, Ḋ, e_x, e_y)`` of generic scalars (floats or CasADi symbols)."""

    t: Scalar
    d: Scalar
    v: Scalar
    ex: Scalar
    ey: Scalar


def arc_end(ops: Ops, model: PredictionModel, x0: ArcState, t1: Scalar) -> ArcState:
    """State at ``t1`` after a free arc from ``x0``."""
    d, v = coast(ops, x0.t, x0.d, x0.v, t1)
    ex, ey = rotate_e(ops, model.argp_rate_rad_s, model.ey_frozen, x0.ex, x0.ey, t1 - x0.t)
    return ArcState(t1, d, v, ex, ey)


def propagate_nodes(ops: Ops, model: PredictionModel, x0: ArcState, epochs: Sequence[Scalar],
                    da: Sequence[Scalar], dex: Sequence[Scalar], dey: Sequence[Scalar],
                    t_end: Scalar) -> list[ArcState]:
    """Pre-burn states at each epoch and the state at ``t_end`` (generic: a chain of :func:`arc_end`)."""
    out: list[ArcState] = []
    x = x0
    for k, tk in enumerate(epochs):
        x = arc_end(ops, model, x, tk)
        out.append(x)
        v, ex, ey = apply_burn(model.gain_per_s, x.v, x.ex, x.ey, da[k], dex[k], dey[k])
        x = ArcState(tk, x.d, v, ex, ey)
    out.append(arc_end(ops, model, x, t_end))
    return out


# --------------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DriftState:
    """Numeric prediction state at ``t_s``: D (m), Ḋ (m/s) and the mean eccentricity vector."""

    t_s: float
    d_m: float
    d_dot_mps: float
    ex: float
    ey: float

    def __post_init__(self) -> None:
        for name in ("t_s", "d_m", "d_dot_mps", "ex", "ey"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
                raise InputError(f"{name} = {value!r} is not a real number; a finite real number is required")
            if not math.isfinite(float(value)):
                raise InputError(f"{name} = {value!r} is not finite; a finite real number is required")
            object.__setattr__(self, name, float(value))
        if abs(self.d_m) > 2.0e7:
            raise InputError(f"d_m = {self.d_m!r} m is outside the allowed range [-2e7, 2e7] m")
        if abs(self.d_dot_mps) > 10.0:
            raise InputError(f"d_dot_mps = {self.d_dot_mps!r} m/s is outside the allowed range [-10, 10] m/s")
        if math.hypot(self.ex, self.ey) >= 0.1:
            raise InputError(f"|e| = hypot(ex, ey) = {math.hypot(self.ex, self.ey)!r} is outside the allowed "
                             "range [0, 0.1) (near-circular model)")

    def as_arc(self) -> ArcState:
        return ArcState(self.t_s, self.d_m, self.d_dot_mps, self.ex, self.ey)


@dataclass(frozen=True)
class Margins:
    """Robust envelope ``m(τ) = n σ_D + (|γ| ε + n σ_Ḋ) τ + ξ E(t_k + τ, t_k)`` after a burn at ``t_k``.

    ``xi`` relative error of D̈ (Kuga's ξ), ``epsilon_m`` execution error of Δa (Kuga's ε),
    ``sigma_d_m``/``sigma_d_dot_mps`` navigation 1-σ of the state a (future) burn is computed from,
    ``n_sigma`` how many σ (Galski's n, Eqs 6-7). The first arc (from the current estimate, no burn
    yet) uses ``sigma_d0_m``/``sigma_d_dot0_mps`` when given (e.g. a fresh, poorer estimate) and no ε.
    All zero: the nominal (non-robust) problem. Kuga's envelopes restart at each maneuver because each
    maneuver is computed from a new estimate.
    """

    xi: float = 0.0
    epsilon_m: float = 0.0
    sigma_d_m: float = 0.0
    sigma_d_dot_mps: float = 0.0
    n_sigma: float = 3.0
    sigma_d0_m: float | None = None
    sigma_d_dot0_mps: float | None = None
    lower_reserve_m: float = 0.0  # extra offset below arcs after a burn only (receding-horizon hysteresis)

    def __post_init__(self) -> None:
        limits = {"xi": (0.0, 0.9, ""), "epsilon_m": (0.0, 1000.0, "m"), "sigma_d_m": (0.0, 1e5, "m"),
                  "lower_reserve_m": (0.0, 1e5, "m"),
                  "sigma_d_dot_mps": (0.0, 0.1, "m/s"), "n_sigma": (0.0, 10.0, ""), "sigma_d0_m": (0.0, 1e5, "m"),
                  "sigma_d_dot0_mps": (0.0, 0.1, "m/s")}
        for name, (lo, hi, unit) in limits.items():
            value = getattr(self, name)
            if value is None and name in ("sigma_d0_m", "sigma_d_dot0_mps"):
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
                    or not (lo <= value <= hi):
                raise InputError(f"margins.{name} = {value!r} {unit} is outside the allowed range "
                                 f"[{lo:g}, {hi:g}] {unit}")

    @property
    def active(self) -> bool:
        return (self.xi > 0.0 or self.epsilon_m > 0.0 or self.offset_m(True) > 0.0 or self.offset_m(False) > 0.0
                or self.rate_mps(0.0, True) > 0.0 or self.rate_mps(0.0, False) > 0.0)

    def offset_m(self, after_burn: bool = True) -> float:
        sd = self.sigma_d_m if after_burn or self.sigma_d0_m is None else self.sigma_d0_m
        return self.n_sigma * sd

    def lower_offset_m(self, after_burn: bool = True) -> float:
        """The offset below the arc: ``offset_m`` plus ``lower_reserve_m`` after a burn."""
        return self.offset_m(after_burn) + (self.lower_reserve_m if after_burn else 0.0)

    def min_offset_m(self) -> float:
        return min(self.offset_m(True), self.offset_m(False))

    def rate_mps(self, gain_per_s: float, after_burn: bool = True) -> float:
        if after_burn:
            return abs(gain_per_s) * self.epsilon_m + self.n_sigma * self.sigma_d_dot_mps
        sv = self.sigma_d_dot_mps if self.sigma_d_dot0_mps is None else self.sigma_d_dot0_mps
        return self.n_sigma * sv

    def envelope(self, ops: Ops, gain_per_s: float, t_k: Scalar, t: Scalar, after_burn: bool = True) -> Scalar:
        """``m(t − t_k)`` [m] (generic)."""
        return (self.offset_m(after_burn) + self.rate_mps(gain_per_s, after_burn) * (t - t_k)
                + self.xi * excess(ops, t_k, t))


@dataclass(frozen=True)
class PredictedTrack:
    t_s: FloatArray
    d_m: FloatArray
    d_dot_mps: FloatArray
    ex: FloatArray
    ey: FloatArray


BurnLike = Any  # planner.plan.Maneuver or a (t_s, delta_a_m, delta_ex, delta_ey) tuple


def _burn_tuple(b: BurnLike) -> tuple[float, float, float, float]:
    if hasattr(b, "epoch_s"):
        return float(b.epoch_s), float(b.delta_a_m), float(b.delta_ex), float(b.delta_ey)
    t, da, *rest = b
    dex = float(rest[0]) if len(rest) > 0 else 0.0
    dey = float(rest[1]) if len(rest) > 1 else 0.0
    return float(t), float(da), dex, dey


@dataclass(frozen=True)
class PredictionModel:
    """Everything the planners predict with: the D̈ profile, the Galski gain γ, the perigee rate ω̇,
    the frozen eccentricity and the reference a and V (two-burn costs)."""

    ddot: DdotProfile
    gain_per_s: float  # dḊ/dΔa, 1/s (negative: raising a slows the eastward drift)
    argp_rate_rad_s: float  # J2 perigee rate, rad/s
    ey_frozen: float  # frozen e_y (ω = 90°); e_x frozen = 0
    a_m: float
    v_mps: float

    @classmethod
    def from_reference(cls, ref: ReferenceOrbit, ddot: DdotProfile) -> PredictionModel:
        w = secular_rates(ref.a_m, ref.eccentricity, ref.i_rad).argp_dot
        return cls(ddot, drift_rate_change_per_delta_a(ref), w, float(ref.ey), float(ref.a_m), ref.speed_mps)

    def numpy_ops(self) -> NumpyOps:
        return NumpyOps(self.ddot)

    def casadi_ops(self, tables: Any = None) -> CasadiOps:
        return CasadiOps(self.ddot, tables)

    def predict(self, x0: DriftState, burns: Sequence[BurnLike], t_eval_s: npt.ArrayLike,
                ops: NumpyOps | None = None) -> PredictedTrack:
        """Numeric prediction at ``t_eval_s`` (≥ x0.t_s, inside the D̈ grid) with burns applied at their
        epochs (a state at exactly a burn epoch is the pre-burn one)."""
        t = self.ddot.check_times("t_eval_s", t_eval_s)
        if t.size and float(np.min(t)) < x0.t_s - 1e-9:
            raise InputError(f"t_eval_s: {float(np.min(t))!r} s is outside the allowed range [{x0.t_s!r}, ...] s "
                             "(times before the initial state)")
        bl = sorted((_burn_tuple(b) for b in burns), key=lambda b: b[0])
        if bl:
            self.ddot.check_times("burn epochs", [b[0] for b in bl])
        o = ops or self.numpy_ops()
        d = np.empty(t.shape)
        v = np.empty(t.shape)
        ex = np.empty(t.shape)
        ey = np.empty(t.shape)
        x = x0.as_arc()
        edges = [b[0] for b in bl] + [math.inf]
        start = 0
        order = np.argsort(t, kind="stable")
        ts = t[order]
        for k, edge in enumerate(edges):
            stop = int(np.searchsorted(ts, edge, side="right")) if math.isfinite(edge) else ts.size
            if stop > start:
                seg = ts[start:stop]
                y = arc_end(o, self, x, seg)
                idx = order[start:stop]
                d[idx], v[idx], ex[idx], ey[idx] = y.d, y.v, y.ex, y.ey
            start = stop
            if k < len(bl):
                tb, da, dex, dey = bl[k]
                xb = arc_end(o, self, x, tb)
                vb, exb, eyb = apply_burn(self.gain_per_s, xb.v, xb.ex, xb.ey, da, dex, dey)
                x = ArcState(tb, xb.d, vb, exb, eyb)
        return PredictedTrack(t, d, v, ex, ey)


# --------------------------------------------------------------------------------------------------
# D'' from forecasts
# --------------------------------------------------------------------------------------------------
def ddot_profile_from_callable(ddot: Callable[[Any], Any] | Any, t_grid_s: npt.ArrayLike) -> DdotProfile:
    """Sample any D̈ model on ``t_grid_s``: a callable ``ddot(t_s) -> m/s²`` (vectorised or scalar) or an
    object with ``ddot_mps2(t_s)`` (``planner.ddot.DdotModel``)."""
    t = _finite_array("t_grid_s", t_grid_s)
    fn = getattr(ddot, "ddot_mps2", ddot)
    if not callable(fn):
        raise InputError(f"ddot = {ddot!r} is neither callable nor has ddot_mps2(t_s); a D'' model is required")
    values: FloatArray | None = None
    try:
        out = np.asarray(fn(t), dtype=np.float64)
        if out.shape == t.shape:
            values = out
    except (TypeError, ValueError):
        values = None
    if values is None:
        values = np.array([float(fn(float(x))) for x in t], dtype=np.float64)
    return DdotProfile(t, values, source=f"callable {type(ddot).__name__}")


def _drift_rate(mean_prop: Any, ref: ReferenceOrbit, t: float, x: FloatArray) -> float:
    """Ḋ of Galski's D for mean elements x at t: R_e [(Ω̇ − Ω̇_ref) + (u̇ − u̇_ref)/(N + P/Q)]."""
    from models.constants import R_EARTH

    r = mean_prop.rates(t, x)
    return float(R_EARTH * ((r[4] - ref.raan_dot) + (r[5] - ref.u_dot) / ref.revs_per_day))


def ddot_along_flow(mean_prop: Any, ref: ReferenceOrbit, t: float, x: npt.ArrayLike, h_s: float = 600.0) -> float:
    """D̈ (m/s²) of the mean-element model at the mean state x at t: the derivative of Ḋ(t, x) along the flow,
    ``[Ḋ(t + h, x + h ẋ) − Ḋ(t − h, x − h ẋ)] / 2h``. The drag decay term (through u̇(a), Ω̇(a)), the luni-solar
    inclination drift (through Ω̇(i)) and the time change of the luni-solar RAAN and u rates all appear without
    being modelled separately."""
    x = np.asarray(x, dtype=np.float64)
    xdot = np.asarray(mean_prop.rates(float(t), x), dtype=np.float64)
    return (_drift_rate(mean_prop, ref, float(t) + h_s, x + h_s * xdot)
            - _drift_rate(mean_prop, ref, float(t) - h_s, x - h_s * xdot)) / (2.0 * h_s)


def drift_rate_from_mean_model(mean_prop: Any, ini: Any, t_s: float = 0.0) -> float:
    """Ḋ (m/s) of the mean-element model at the initial mean state (the luni-solar RAAN term makes it
    non-zero even on the reference)."""
    ref = ini.track.ref
    return _drift_rate(mean_prop, ref, t_s, np.array(ini.mean.as_array(), dtype=np.float64))


def drift_gain_from_mean_model(mean_prop: Any, ref: ReferenceOrbit, x_mean: npt.ArrayLike, t_s: float = 0.0,
                               h_m: float = 10.0) -> float:
    """dḊ/da (1/s) of the mean-element model at the mean state ``x_mean`` (a, e_x, e_y, i, Ω, u; central
    difference in a, ±h_m): the Ḋ jump per metre of Δa as the model the D̈ forecast comes from sees it.
    It differs from Galski's Eq 13 (``drift_rate_change_per_delta_a``) by the J2 dependence of Ω̇ and u̇ on a
    that Eq 13 omits (+0.48 % for CBERS)."""
    x = np.array(x_mean, dtype=np.float64)
    xp, xm = x.copy(), x.copy()
    xp[0] += h_m
    xm[0] -= h_m
    return (_drift_rate(mean_prop, ref, t_s, xp) - _drift_rate(mean_prop, ref, t_s, xm)) / (2.0 * h_m)


def ddot_profile_from_mean_model(mean_prop: Any, ini: Any, t_grid_s: npt.ArrayLike, hold_reference_a: bool = True,
                                 step_s: float = 600.0) -> DdotProfile:
    """D̈ on ``t_grid_s`` from a drag-on run of the mean-element model from the reference state.

    ``mean_prop`` is a ``models.mean_elements.MeanElementPropagator``, ``ini`` the matching
    ``models.truth.InitialState`` (``mean_element_model(prop, ref)``). At each grid time the mean
    state x(t) of the run is taken and D̈ is the derivative of ``Ḋ(t, x)`` along the flow,
    ``[Ḋ(t + h, x + h ẋ) − Ḋ(t − h, x − h ẋ)] / 2h`` (:func:`ddot_along_flow`) — so the drag decay term,
    the luni-solar inclination drift and the luni-solar RAAN terms all appear.

    ``hold_reference_a``: evaluate at the reference semi-major axis instead of the decayed one (a
    controlled orbit stays at the reference a on average, so its density is the reference altitude's;
    the uncontrolled run is ~2 km lower after a year, ≈ 3 % more drag). ``False`` reproduces the
    natural run's own D̈ (for comparisons with a free drift).
    """
    t = _finite_array("t_grid_s", t_grid_s)
    if t.size < 2 or np.any(np.diff(t) <= 0.0) or t[0] < 0.0:
        raise InputError("t_grid_s: must hold >= 2 strictly increasing times >= 0 s (seconds since the epoch)")
    if not (math.isfinite(step_s) and 1.0 <= step_s <= 86400.0):
        raise InputError(f"step_s = {step_s!r} s is outside the allowed range [1, 86400] s")
    ref = ini.track.ref
    x0 = np.array(ini.mean.as_array(), dtype=np.float64)
    t_eval = t if t[0] == 0.0 else np.concatenate(([0.0], t))
    states = np.asarray(mean_prop.propagate(x0, t_eval))
    if t[0] != 0.0:
        states = states[1:]
    out = np.empty(t.size)
    for j, (tj, xj) in enumerate(zip(t, states, strict=True)):
        x = np.array(xj, dtype=np.float64)
        if hold_reference_a:
            x[0] = x0[0]
        out[j] = ddot_along_flow(mean_prop, ref, float(tj), x, float(step_s))
    tag = "held at reference a" if hold_reference_a else "natural decay"
    return DdotProfile(t, out, source=f"mean-element model ({tag})")


# --------------------------------------------------------------------------------------------------
# the control problem every planner solves
# --------------------------------------------------------------------------------------------------
Interval = tuple[float, float]

MAX_HORIZON_S = 11.0 * 365.25 * SECONDS_PER_DAY  # s, ten years and then some
MAX_SPACING_S = 30.0 * SECONDS_PER_DAY  # s


def _real(name: str, value: object, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{name} = {value!r} is not a real number; a finite real number is required")
    x = float(value)
    if not math.isfinite(x):
        raise InputError(f"{name} = {x!r} {unit} is not finite; a finite real number is required".replace("  ", " "))
    return x


def _intervals(name: str, value: Sequence[Sequence[float]] | None) -> tuple[Interval, ...] | None:
    if value is None:
        return None
    out: list[Interval] = []
    for k, item in enumerate(value):
        try:
            lo, hi = item
        except (TypeError, ValueError) as exc:
            raise InputError(f"{name}[{k}] = {item!r} is not a (start_s, end_s) pair") from exc
        a, b = _real(f"{name}[{k}].start_s", lo, "s"), _real(f"{name}[{k}].end_s", hi, "s")
        if b < a:
            raise InputError(f"{name}[{k}] = ({a!r}, {b!r}) s: end_s is outside the allowed range [start_s, inf) s")
        out.append((a, b))
    return tuple(sorted(out))


def _merge(intervals: Sequence[Interval]) -> list[Interval]:
    merged: list[Interval] = []
    for a, b in sorted(intervals):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


@dataclass(frozen=True)
class ControlProblem:
    """Keep D inside ``[d_min_m, d_max_m]`` from ``x0`` for ``horizon_s`` with as few burns and as
    little ΔV as possible.

    ``windows`` (allowed burn intervals, s since the plan epoch; ``None`` = always allowed) and
    ``blackouts`` (forbidden intervals) are combined into :meth:`allowed_intervals`.
    ``earliest_burn_s`` (default ``x0.t_s``) models a lock-out after a previous burn.
    ``min_spacing_s`` between burns (Galski & Orlando: 24 h). ``max_dv_per_burn_mps`` and
    ``dv_budget_mps`` are two-burn ΔV (Kuga Eqs 51/53) limits; ``e_tolerance`` bounds
    ``|e − e_frozen|`` after every burn (``None``: unconstrained).
    """

    model: PredictionModel
    x0: DriftState
    d_min_m: float
    d_max_m: float
    horizon_s: float
    margins: Margins = field(default_factory=Margins)
    min_spacing_s: float = SECONDS_PER_DAY
    earliest_burn_s: float | None = None
    windows: tuple[Interval, ...] | None = None
    blackouts: tuple[Interval, ...] = ()
    max_dv_per_burn_mps: float | None = None
    dv_budget_mps: float | None = None
    e_tolerance: float | None = None

    def __post_init__(self) -> None:
        lo = _real("d_min_m", self.d_min_m, "m")
        hi = _real("d_max_m", self.d_max_m, "m")
        if not (-1e6 <= lo < hi <= 1e6):
            raise InputError(f"deadband (d_min_m, d_max_m) = ({lo!r}, {hi!r}) m is outside the allowed range: "
                             "-1e6 <= d_min_m < d_max_m <= 1e6 m")
        if hi - lo < 1.0:
            raise InputError(f"deadband width d_max_m - d_min_m = {hi - lo!r} m is outside the allowed range "
                             "[1, 2e6] m")
        h = _real("horizon_s", self.horizon_s, "s")
        if not (0.0 < h <= MAX_HORIZON_S):
            raise InputError(f"horizon_s = {h!r} s is outside the allowed range (0, {MAX_HORIZON_S:.0f}] s")
        t_end = self.x0.t_s + h
        prof = self.model.ddot
        tol = 1e-6 * max(1.0, abs(t_end))
        if self.x0.t_s < prof.t_start_s - tol or t_end > prof.t_end_s + tol:
            raise InputError(f"horizon: [{self.x0.t_s!r}, {t_end!r}] s is outside the allowed range "
                             f"[{prof.t_start_s!r}, {prof.t_end_s!r}] s covered by the D'' samples")
        sp = _real("min_spacing_s", self.min_spacing_s, "s")
        if not (0.0 <= sp <= MAX_SPACING_S):
            raise InputError(f"min_spacing_s = {sp!r} s is outside the allowed range [0, {MAX_SPACING_S:.0f}] s")
        if self.earliest_burn_s is not None:
            e = _real("earliest_burn_s", self.earliest_burn_s, "s")
            if not (self.x0.t_s - tol <= e <= t_end + tol):
                raise InputError(f"earliest_burn_s = {e!r} s is outside the allowed range [{self.x0.t_s!r}, "
                                 f"{t_end!r}] s")
        for name in ("max_dv_per_burn_mps", "dv_budget_mps"):
            value = getattr(self, name)
            if value is not None:
                x = _real(name, value, "m/s")
                if not (0.0 < x <= 1000.0):
                    raise InputError(f"{name} = {x!r} m/s is outside the allowed range (0, 1000] m/s")
        if self.e_tolerance is not None:
            x = _real("e_tolerance", self.e_tolerance)
            if not (0.0 < x < 0.1):
                raise InputError(f"e_tolerance = {x!r} is outside the allowed range (0, 0.1)")
        object.__setattr__(self, "windows", _intervals("windows", self.windows))
        object.__setattr__(self, "blackouts", _intervals("blackouts", self.blackouts) or ())
        mg = self.margins
        m0 = max(mg.offset_m(True) + mg.lower_offset_m(True), mg.offset_m(False) + mg.lower_offset_m(False)) / 2.0
        if 2.0 * m0 >= hi - lo:
            raise InputError(f"margins: n_sigma * sigma_d_m (+ lower_reserve_m / 2) = {m0!r} m is outside the allowed "
                             f"range [0, {(hi - lo) / 2!r}) m (half the dead-band)")

    @property
    def t0_s(self) -> float:
        return self.x0.t_s

    @property
    def t_end_s(self) -> float:
        return self.x0.t_s + self.horizon_s

    @property
    def width_m(self) -> float:
        return self.d_max_m - self.d_min_m

    @property
    def first_burn_s(self) -> float:
        return self.x0.t_s if self.earliest_burn_s is None else float(self.earliest_burn_s)

    def allowed_intervals(self) -> list[Interval]:
        """Merged intervals inside ``[first_burn_s, t_end_s]`` where burns may be placed."""
        lo, hi = self.first_burn_s, self.t_end_s
        base = [(lo, hi)] if self.windows is None else [(max(a, lo), min(b, hi)) for a, b in self.windows
                                                        if b >= lo and a <= hi]
        out = _merge(base)
        for a, b in self.blackouts:
            nxt: list[Interval] = []
            for c, d in out:
                if b <= c or a >= d:
                    nxt.append((c, d))
                    continue
                if a > c:
                    nxt.append((c, a))
                if b < d:
                    nxt.append((b, d))
            out = nxt
        return out

    def delta_a_for_dv(self, dv_mps: float) -> float:
        """|Δa| (m) a purely tangential two-burn ΔV buys: 2 a ΔV / V."""
        return 2.0 * self.model.a_m * dv_mps / self.model.v_mps

    def dv_for(self, delta_a_m: float, delta_ex: float = 0.0, delta_ey: float = 0.0) -> float:
        """Two-burn optimum ``V max(|Δa|/2a, |Δe|/2)`` (Kuga Eqs 51, 53)."""
        m = self.model
        return m.v_mps * max(abs(delta_a_m) / (2.0 * m.a_m), 0.5 * math.hypot(delta_ex, delta_ey))

    def replace(self, **changes: Any) -> ControlProblem:
        from dataclasses import replace as _replace

        return _replace(self, **changes)
