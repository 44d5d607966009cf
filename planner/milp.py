"""Fewest maneuvers, with proof: the window greedy (count-optimal in continuous time), analytic lower
bounds, and an integer formulation on a time grid solved with HiGHS.

The geometry (why the greedy is optimal)
-----------------------------------------
Between burns the drift is a free arc ``D(t) = A + B t + J(t)`` with ``J(t) = E(t, t0)`` the double
integral of D̈ (``planner.prediction``). In the coordinates ``y = D − J(t)`` every free arc is a
*straight line* and a burn is a *breakpoint* (Ḋ jumps by γΔa, any slope change is available). The
dead-band becomes the corridor ``L(t) = D_min − J(t) ≤ y ≤ U(t) = D_max − J(t)``; with D̈ ≥ 0, J is
convex, so both walls are **concave** and the corridor has constant vertical width W = D_max − D_min:
a tube that bends one way, with L the inner wall. The minimum number of burns is the minimum number
of breakpoints of an x-monotone polyline that starts on the given initial line ℓ_0 (fixed by D0, Ḋ0)
and stays in the corridor until T — a minimum-link path. For such paths the windows construction of
Suri (1986) is exact: let S_k be the part of the corridor reachable with ≤ k burns. Its frontier is a
*window*: a chord W_k of the tube from the inner wall L to the outer wall U. Everything reachable with
one more link is what can be seen from W_k; because L is concave, a line of sight from W_k past the
inner wall is at best tangent to L, and the farthest one passes through the end of W_k on the outer
wall U. Hence W_{k+1} is the line through the end point of W_k on U, tangent to L, cut at U again —
in D terms: *coast until D reaches D_max, then burn the Δa whose new arc just touches D_min
tangentially* (Galski Eqs 10-12 / Kuga Eq 11 for time-varying D̈). The minimum count is the first k
whose window reaches T. The first window is special because ℓ_0 is a segment, not a chord: if ℓ_0
leaves through U, the rule is the same; if it leaves through L (Ḋ0 too negative), the window is the
tangent to L with the latest tangency that meets ℓ_0 inside the corridor — found by a search over the
burn time on ℓ_0 (a left-boundary maneuver, Kuga Eqs 37-40).

Consequences used here:

* :func:`count_lower_bound` runs the greedy on the *relaxed* problem (constant margin n σ_D only, no
  windows, no spacing, no ΔV limits): its count is the exact continuous-time optimum of the relaxation,
  hence a valid lower bound for every constrained variant (constraints only remove paths). It needs
  D̈ ≥ 0 on the horizon; otherwise the bound is flagged unproven.
* :func:`kuga_cover_bound` is a weaker, purely analytic bound: a convex arc with D̈ ≥ c on it stays in a
  band of width W for at most ``2 sqrt(2W/c)`` (Kuga Eq 12 with the local D̈), and covering
  ``[t_exit0, T]`` by such intervals greedily is optimal for interval covering.
* :func:`greedy_plan` with the full constraints (windows, spacing, growing robust margins, per-burn
  ΔV) is a feasible plan and the NLP's warm start; it is no longer proven optimal then.
* :func:`milp_plan` is the integer formulation on a grid (binary "burn at grid k", Δa_k = p_k − n_k with
  big-M, D and Ḋ linear recurrences, band at grid points tightened by the largest dip between grid
  points ``max D̈ h²/8``) solved by HiGHS: count first, then ΔV (lexicographic via a weight < 1/ΣΔa).
  It verifies the greedy on short horizons (``tests/planner/test_milp.py``) and is the ``'milp'``
  strategy of :func:`planner.nlp.plan_optimal`, whose NLP then refines epochs and sizes.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import highspy
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp
from scipy.optimize import brentq

from models.errors import InputError
from planner.plan import Infeasibility, PlanStatus
from planner.prediction import ControlProblem, Margins, NumpyOps

__all__ = [
    "ArcKind",
    "GreedyBurn",
    "GreedyResult",
    "LowerBound",
    "MilpResult",
    "count_lower_bound",
    "greedy_plan",
    "kuga_cover_bound",
    "milp_plan",
    "relaxed_problem",
]

FloatArray = npt.NDArray[np.float64]
ArcKind = Literal["interior", "increasing", "decreasing", "sampled"]  # sampled: D'' < 0 on the arc

SECONDS_PER_DAY = 86400.0  # s
_TOL_M = 1e-6  # m, band tolerance of the greedy's exit test
_MAX_BURNS = 20000  # safety stop (10 years at one burn per 4.4 h)
_BOTTOM_CANDIDATES = 96  # burn-time candidates searched when an arc leaves through D_min
_FINE_STEP_MAX_S = 1800.0  # s, greedy evaluation grid (exit/tangent searches are refined continuously)


# --------------------------------------------------------------------------------------------------
# greedy
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GreedyBurn:
    t_s: float
    delta_a_m: float
    delta_ex: float
    delta_ey: float
    dv_mps: float
    d_m: float
    d_dot_before_mps: float
    d_dot_after_mps: float
    tangent_s: float  # time where the new arc's lower envelope touches D_min (nan if not tangent)
    exit_kind: Literal["upper", "lower"]
    capped: bool = False


@dataclass(frozen=True)
class GreedyResult:
    burns: tuple[GreedyBurn, ...]
    feasible: bool
    infeasibility: Infeasibility | None
    arc_kinds: tuple[ArcKind, ...]  # len(burns) + 1: arcs start -> burn0 -> ... -> end
    arc_min_s: tuple[float, ...]  # time of the lower envelope's minimum on each arc (nan if at an end)
    relaxed: bool
    proven: bool  # relaxed and D'' >= 0 on the horizon: the count is the continuous optimum
    wall_s: float

    @property
    def count(self) -> int:
        return len(self.burns)

    @property
    def total_dv_mps(self) -> float:
        return float(sum(b.dv_mps for b in self.burns))


class _Arc:
    """A free arc with its robust envelope, evaluated on the greedy's grid and continuously."""

    def __init__(self, g: _Greedy, t_s: float, d_m: float, v_mps: float, after_burn: bool) -> None:
        self.g = g
        self.t_s, self.d_m, self.v_mps = t_s, d_m, v_mps
        self.m0 = g.margins.offset_m(after_burn)
        self.lo_extra = g.margins.lower_offset_m(after_burn) - self.m0  # the lower reserve after a burn
        self.m1 = g.margins.rate_mps(g.gain, after_burn)
        self.xi = g.margins.xi
        self.i1_0 = float(g.ops.i1(t_s))
        self.i2_0 = float(g.ops.i2(t_s))

    def excess_grid(self, j: slice) -> FloatArray:
        g = self.g
        return np.asarray(g.i2f[j] - self.i2_0 - self.i1_0 * (g.tf[j] - self.t_s))

    def excess(self, t: float) -> float:
        return float(self.g.ops.i2(t)) - self.i2_0 - self.i1_0 * (t - self.t_s)

    def d(self, t: float) -> float:
        return self.d_m + self.v_mps * (t - self.t_s) + self.excess(t)

    def v(self, t: float) -> float:
        return self.v_mps + float(self.g.ops.i1(t)) - self.i1_0

    def margin(self, t: float) -> float:
        return self.m0 + self.m1 * (t - self.t_s) + self.xi * self.excess(t)

    def _d_and_margin(self, t: float) -> tuple[float, float]:
        """``(d(t), margin(t))`` with one evaluation of the excess (the same values as the two methods)."""
        e = self.excess(t)
        return self.d_m + self.v_mps * (t - self.t_s) + e, self.m0 + self.m1 * (t - self.t_s) + self.xi * e

    def upper_violation(self, t: float) -> float:
        d, m = self._d_and_margin(t)
        return d + m - self.g.d_max

    def lower_violation(self, t: float) -> float:
        d, m = self._d_and_margin(t)
        return self.g.d_min - (d - m - self.lo_extra)

    def lower_slope(self, t: float) -> float:
        """d/dt of the lower envelope D − m."""
        return self.v_mps - self.m1 + (1.0 - self.xi) * (float(self.g.ops.i1(t)) - self.i1_0)


class _Greedy:
    def __init__(self, problem: ControlProblem, fine_step_s: float | None) -> None:
        self.p = problem
        m = problem.model
        self.ops = NumpyOps(m.ddot)
        self.gain = m.gain_per_s
        self.margins = problem.margins
        self.d_min, self.d_max = problem.d_min_m, problem.d_max_m
        t0, t1 = problem.t0_s, problem.t_end_s
        width = problem.width_m - 2.0 * self.margins.min_offset_m()
        cmax = max(m.ddot.max_ddot_mps2, 1e-15)
        kuga = math.sqrt(8.0 * max(width, 1.0) / cmax)  # shortest possible full arc (Kuga Eq 12 at max D'')
        step = fine_step_s or min(_FINE_STEP_MAX_S, max(60.0, kuga / 200.0))
        n = max(2, int(math.ceil((t1 - t0) / step)) + 1)
        self.tf = np.linspace(t0, t1, n)
        self.i1f = np.asarray(self.ops.i1(self.tf))
        self.i2f = np.asarray(self.ops.i2(self.tf))
        self.ddf = np.asarray(m.ddot.ddot(self.tf))
        self.cmin = float(np.min(self.ddf))
        self.chunk = max(8, int(math.ceil(2.0 * kuga / step)))

    # ---- searches --------------------------------------------------------------------------------
    def first_exit(self, arc: _Arc, t_from: float) -> tuple[float, Literal["upper", "lower"]] | None:
        """First time ≥ t_from the envelope leaves the band (refined continuously), or None before T."""
        return self.first_exits(arc, t_from, [arc.v_mps])[0]

    def first_exits(self, arc: _Arc, t_from: float,
                    v_starts: Sequence[float] | FloatArray) -> list[tuple[float, Literal["upper", "lower"]] | None]:
        """:meth:`first_exit` of the arcs that differ from ``arc`` only in their initial Ḋ (``v_starts``), scanned
        together on the grid (the same values element by element), each refined continuously on its own."""
        tf = self.tf
        vs = np.asarray(v_starts, dtype=float)
        out: list[tuple[float, Literal["upper", "lower"]] | None] = [None] * vs.size
        todo = np.arange(vs.size)
        j = int(np.searchsorted(tf, t_from, side="right"))
        while j < tf.size and todo.size:
            sl = slice(j, min(tf.size, j + self.chunk))
            e = arc.excess_grid(sl)
            tau = tf[sl] - arc.t_s
            d = arc.d_m + vs[todo, None] * tau + e
            m = arc.m0 + arc.m1 * tau + arc.xi * e
            up = d + m - self.d_max > _TOL_M
            lo = self.d_min - (d - m - arc.lo_extra) > _TOL_M
            bad = up | lo
            hit = np.any(bad, axis=1)
            for r in np.flatnonzero(hit):
                k = int(np.argmax(bad[r]))
                i = int(todo[r])
                a = arc
                if float(vs[i]) != arc.v_mps:
                    a = copy.copy(arc)
                    a.v_mps = float(vs[i])
                t_hi = float(tf[j + k])
                t_lo = max(float(tf[j + k - 1]) if j + k > 0 else a.t_s, t_from)
                kind: Literal["upper", "lower"] = "upper" if up[r, k] else "lower"
                fn = a.upper_violation if kind == "upper" else a.lower_violation
                out[i] = (t_lo, kind) if fn(t_lo) >= 0.0 else (
                    float(brentq(fn, t_lo, t_hi, xtol=1e-3, rtol=1e-12)), kind)
            todo = todo[~hit]
            j = sl.stop
        return out

    def tangent_from(self, t_b: float, d_b: float, v_before: float) -> tuple[float, float]:
        """Lowest new Ḋ after a burn at (t_b, d_b) whose lower envelope stays ≥ D_min up to T:
        ``V+ = max_τ F(τ)/τ`` with ``F = D_min + m0 − d_b + m1 τ − (1 − ξ) E(τ)``. Returns (V+, t_tangent);
        ``t_tangent`` is nan if the maximum sits at the horizon end (the arc only touches D_min at T)."""
        mg = self.margins
        m0, m1, xi = mg.lower_offset_m(True), mg.rate_mps(self.gain, True), mg.xi
        tf = self.tf
        i1b, i2b = float(self.ops.i1(t_b)), float(self.ops.i2(t_b))
        c0 = self.d_min + m0 - d_b
        j = int(np.searchsorted(tf, t_b, side="right"))
        best_ratio, best_t = -math.inf, math.nan
        at_end = False
        # chunks only to stop early past the maximum of a unimodal F/τ (D'' ≥ 0); otherwise one pass over the rest
        # (the first largest ratio either way)
        chunk = self.chunk if self.cmin >= 0.0 else tf.size
        while j < tf.size:
            sl = slice(j, min(tf.size, j + chunk))
            tau = tf[sl] - t_b
            ok = tau > 1.0
            if np.any(ok):
                e = self.i2f[sl][ok] - i2b - i1b * tau[ok]
                ratio = (c0 + m1 * tau[ok] - (1.0 - xi) * e) / tau[ok]
                k = int(np.argmax(ratio))
                if ratio[k] > best_ratio:
                    best_ratio, best_t = float(ratio[k]), float(tf[sl][ok][k])
                    at_end = sl.stop == tf.size and k == int(np.count_nonzero(ok)) - 1
                if self.cmin >= 0.0 and ratio[-1] < best_ratio and k < int(np.count_nonzero(ok)) - 1:
                    break  # F/τ is unimodal for D'' ≥ 0: past the maximum (not so when D'' < 0 somewhere)
            j = sl.stop
        if not math.isfinite(best_ratio):  # burn at the horizon end: nothing to protect
            return v_before, math.nan
        if at_end:
            return best_ratio, math.nan

        def f_ratio(tt: float) -> float:
            tau_ = tt - t_b
            e_ = float(self.ops.i2(tt)) - i2b - i1b * tau_
            return (c0 + m1 * tau_ - (1.0 - xi) * e_) / tau_

        # refine the maximum with Newton on G(τ) = F'(τ)τ − F(τ) (G' = F''τ = −(1 − ξ) D''(t) τ)
        t = best_t
        dt_grid = float(tf[1] - tf[0])
        for _ in range(4):
            tau_ = t - t_b
            e_ = float(self.ops.i2(t)) - i2b - i1b * tau_
            f = c0 + m1 * tau_ - (1.0 - xi) * e_
            fp = m1 - (1.0 - xi) * (float(self.ops.i1(t)) - i1b)
            gval = fp * tau_ - f
            gp = -(1.0 - xi) * float(self.p.model.ddot.ddot(t)) * tau_
            if gp >= 0.0:
                break
            t_new = min(max(t - gval / gp, best_t - dt_grid, t_b + 1.0), best_t + dt_grid, self.p.t_end_s)
            if abs(t_new - t) < 1e-3:
                t = t_new
                break
            t = t_new
        r = f_ratio(t)
        if r >= best_ratio:
            return r, t
        return best_ratio, best_t

    def longest_reach(self, t_b: float, d_b: float, v_low: float, n: int = 48) -> tuple[float, float]:
        """Ḋ⁺ maximising the time the new arc stays in the band (scan of [min(v_low, 0) − 2 sqrt(2 c W),
        max(v_low, 0) + 2 sqrt(2 c W)] and refine; an arc may now leave through D_min and need a left-boundary
        burn), with that reach: the tangent rule is only optimal for D'' ≥ 0."""
        arc = _Arc(self, t_b, d_b, 0.0, after_burn=True)

        def reach(vs: FloatArray) -> FloatArray:  # exit time of each Ḋ⁺ (T + 1 s if none)
            return np.array([self.p.t_end_s + 1.0 if ex is None else ex[0] for ex in self.first_exits(arc, t_b, vs)])

        v_scale = math.sqrt(2.0 * max(abs(self.cmin), float(np.max(self.ddf)), 1e-15) * self.p.width_m)
        lo, hi = min(v_low, 0.0) - 2.0 * v_scale, max(v_low, 0.0) + 2.0 * v_scale  # either sign: D'' < 0 may
        # need a lowering burn at the bottom of the band
        vs = np.linspace(lo, hi, n)
        r = reach(vs)
        k = int(np.argmax(r))
        a, b = float(vs[max(k - 1, 0)]), float(vs[min(k + 1, n - 1)])
        best_v, best_r = float(vs[k]), float(r[k])
        v_fine = np.linspace(a, b, 12)
        for v, rv in zip(v_fine, reach(v_fine), strict=True):
            if rv > best_r:
                best_v, best_r = float(v), float(rv)
        return best_v, best_r

    def highest_until_end(self, t_b: float, d_b: float) -> float | None:
        """Largest Ḋ after a burn at (t_b, d_b) whose upper envelope stays ≤ D_max until T (None if T is
        reached within one grid step): ``min_τ (D_max − m0 − d_b − m1 τ − (1 + ξ) E(τ)) / τ``."""
        mg = self.margins
        m0, m1, xi = mg.offset_m(True), mg.rate_mps(self.gain, True), mg.xi
        tf = self.tf
        j = int(np.searchsorted(tf, t_b, side="right"))
        if j >= tf.size:
            return None
        tau = tf[j:] - t_b
        ok = tau > 1.0
        if not np.any(ok):
            return None
        i1b, i2b = float(self.ops.i1(t_b)), float(self.ops.i2(t_b))
        e = self.i2f[j:][ok] - i2b - i1b * tau[ok]
        ratio = (self.d_max - m0 - d_b - m1 * tau[ok] - (1.0 + xi) * e) / tau[ok]
        return float(np.min(ratio)) - 1e-12

    def latest_allowed(self, lo: float, hi: float) -> float | None:
        """Latest allowed burn time in [lo, hi] (None if there is none)."""
        if hi < lo:
            return None
        best: float | None = None
        for a, b in self.allowed:
            if b < lo or a > hi:
                continue
            best = max(min(b, hi), lo)
        return best

    def allowed_times(self, lo: float, hi: float, n: int) -> list[float]:
        out: list[float] = []
        for a, b in self.allowed:
            c, d = max(a, lo), min(b, hi)
            if d >= c:
                out.extend(np.linspace(c, d, max(2, n)).tolist())
        return sorted(set(out))

    # ---- eccentricity ------------------------------------------------------------------------------
    def e_correction(self, da: float, ex: float, ey: float) -> tuple[float, float]:
        """Δe towards the frozen point: free up to |Δa|/a (two-burn), more only if the tolerance needs it."""
        m = self.p.model
        qx, qy = ex, ey - m.ey_frozen
        q = math.hypot(qx, qy)
        if q == 0.0:
            return 0.0, 0.0
        free = abs(da) / m.a_m
        need = 0.0
        tol = self.p.e_tolerance
        if tol is not None and q > tol:
            need = q - tol
        mag = min(q, max(free, need))
        return -qx / q * mag, -qy / q * mag

    # ---- main loop ---------------------------------------------------------------------------------
    def run(self, relaxed: bool) -> GreedyResult:
        t_wall = time.perf_counter()
        p = self.p
        m = p.model
        self.allowed = [(p.t0_s, p.t_end_s)] if relaxed else p.allowed_intervals()
        spacing = 0.0 if relaxed else p.min_spacing_s
        da_cap = math.inf
        if not relaxed and p.max_dv_per_burn_mps is not None:
            da_cap = p.delta_a_for_dv(p.max_dv_per_burn_mps)
        x = p.x0
        ex, ey = x.ex, x.ey
        arc = _Arc(self, x.t_s, x.d_m, x.d_dot_mps, after_burn=False)
        burns: list[GreedyBurn] = []
        arcs: list[_Arc] = [arc]
        infeas: Infeasibility | None = None
        # initial state outside the band?
        if arc.upper_violation(x.t_s) > _TOL_M or arc.lower_violation(x.t_s) > _TOL_M:
            excess = max(arc.upper_violation(x.t_s), arc.lower_violation(x.t_s))
            infeas = Infeasibility("deadband", x.t_s, excess, "m",
                                   f"the initial drift D0 = {x.d_m:.1f} m (margin {arc.m0:.1f} m) is outside "
                                   f"[{p.d_min_m:.1f}, {p.d_max_m:.1f}] m by {excess:.1f} m")
        t_prev: float | None = None
        t_scan = x.t_s
        while infeas is None:
            ex_ = self.first_exit(arc, t_scan)
            if ex_ is None:
                break
            t_x, kind = ex_
            if relaxed:
                t_lo = p.t0_s if t_prev is None else t_prev
            else:
                t_lo = p.first_burn_s if t_prev is None else t_prev + spacing
            if kind == "upper":
                m_after = self.p.margins.offset_m(True)
                if m_after > arc.margin(t_x) + _TOL_M:  # the new arc starts with a larger reserve (hysteresis):
                    probe = copy.copy(arc)  # burn before D reaches D_max − m_after
                    probe.m0, probe.m1, probe.xi = m_after, 0.0, 0.0
                    ex_p = self.first_exit(probe, t_scan)
                    if ex_p is not None and ex_p[1] == "upper":
                        t_x = min(t_x, ex_p[0])
                t_b = self.latest_allowed(t_lo, t_x)
                cands = [] if t_b is None else [t_b]
            else:
                mg = self.p.margins
                if mg.lower_offset_m(True) > arc.m0 + arc.lo_extra + _TOL_M:  # the same below (lower reserve):
                    probe = copy.copy(arc)  # burn before D falls to D_min + the new arc's lower offset
                    probe.m0, probe.lo_extra, probe.m1, probe.xi = mg.offset_m(True), mg.lower_reserve_m, 0.0, 0.0
                    ex_p = self.first_exit(probe, t_scan)
                    if ex_p is not None and ex_p[1] == "lower":
                        t_x = min(t_x, ex_p[0])
                cands = self.allowed_times(max(t_lo, arc.t_s), t_x, _BOTTOM_CANDIDATES)
            if not cands:
                infeas = self._blocked(arc, t_x, t_lo, kind, t_prev is None)
                break
            best: tuple[float, float, float, float] | None = None  # (score, t_b, v_new, t_tan)
            for t_b in cands:
                d_b = arc.d(t_b)
                v_b = arc.v(t_b)
                v_new, t_tan = self.tangent_from(t_b, d_b, v_b)
                score = t_tan if math.isfinite(t_tan) else math.inf
                if self.cmin < 0.0:  # non-convex corridor: the (t_b, Ḋ⁺) whose arc stays in the band longest
                    v_new, score = self.longest_reach(t_b, d_b, v_new)
                    t_tan = math.nan
                if best is None or score > best[0] or (score == best[0] and t_b > best[1]):
                    best = (score, t_b, v_new, t_tan)
            assert best is not None
            reach, t_b, v_new, t_tan = best
            d_b, v_b = arc.d(t_b), arc.v(t_b)
            if self.cmin < 0.0 and reach <= t_x + 1.0:  # no burn in [t_lo, t_x] gets further: stuck
                infeas = Infeasibility("deadband", t_x, 0.0, "m",
                                       f"D'' < 0 near t = {t_x / 86400:.2f} d: no single burn keeps the drift inside "
                                       f"[{p.d_min_m:.1f}, {p.d_max_m:.1f}] m beyond that time")
                break
            if not relaxed:  # last burn of the horizon: the smallest one that keeps D in the band until T
                v_hi = self.highest_until_end(t_b, d_b)
                if v_hi is not None and v_hi > v_new:
                    probe = _Arc(self, t_b, d_b, v_hi, after_burn=True)
                    if self.first_exit(probe, t_b) is None:
                        v_new, t_tan = v_hi, math.nan
            da = (v_new - v_b) / self.gain
            capped = False
            if abs(da) > da_cap:
                da = math.copysign(da_cap, da)
                v_new = v_b + self.gain * da
                capped = True
                t_tan = math.nan
            # eccentricity at the burn
            qx0, qy0 = ex, ey - m.ey_frozen
            c, s = math.cos(m.argp_rate_rad_s * (t_b - arc.t_s)), math.sin(m.argp_rate_rad_s * (t_b - arc.t_s))
            ex_b, ey_b = c * qx0 - s * qy0, m.ey_frozen + s * qx0 + c * qy0
            dex, dey = (0.0, 0.0) if relaxed else self.e_correction(da, ex_b, ey_b)
            burns.append(GreedyBurn(t_b, da, dex, dey, p.dv_for(da, dex, dey), d_b, v_b, v_new, t_tan, kind,
                                    capped))
            ex, ey = ex_b + dex, ey_b + dey
            new_arc = _Arc(self, t_b, d_b, v_new, after_burn=True)
            arc = new_arc
            arcs.append(arc)
            t_prev = t_b
            t_scan = t_b
            if capped:
                nxt = self.first_exit(arc, t_b)
                if nxt is not None and nxt[0] < t_b + max(spacing, 1.0):
                    need = abs((arc.v(t_b) - v_b) / self.gain)
                    infeas = Infeasibility(
                        "max_dv_per_burn", t_b, p.dv_for(abs(da) + 0.0) - p.dv_for(need) + 0.0, "m/s",
                        f"the largest allowed burn ({p.max_dv_per_burn_mps} m/s) at t = {t_b / 86400:.2f} d "
                        "cannot turn the drift back inside the dead-band before the next allowed burn")
                    break
            if len(burns) > _MAX_BURNS:
                infeas = Infeasibility("max_burns", t_b, float(len(burns)), "burns",
                                       f"more than {_MAX_BURNS} burns needed: the dead-band is too narrow")
                break
        kinds, mins = self._arc_kinds(arcs, [b.t_s for b in burns] + [p.t_end_s])
        proven = relaxed and self.cmin >= 0.0 and infeas is None
        return GreedyResult(tuple(burns), infeas is None, infeas, tuple(kinds), tuple(mins), relaxed, proven,
                            time.perf_counter() - t_wall)

    def _blocked(self, arc: _Arc, t_x: float, t_lo: float, kind: str, first: bool) -> Infeasibility:
        """No allowed burn time in [t_lo, t_x]: the band is violated; shortfall = worst excess until the next
        allowed burn time (or T)."""
        p = self.p
        nxt = None
        for a, b in self.allowed:
            if b >= max(t_lo, t_x):
                nxt = max(a, t_lo, t_x)
                break
        t_stop = p.t_end_s if nxt is None else nxt
        ts = np.linspace(t_x, max(t_x, t_stop), 200)
        viol = max(max(arc.upper_violation(float(t)), arc.lower_violation(float(t))) for t in ts)
        if first and p.first_burn_s > t_x and t_lo >= p.first_burn_s:
            constraint = "earliest_burn"
        elif t_lo > t_x:
            constraint = "min_spacing"
        else:
            constraint = "burn_windows"
        side = "D_max" if kind == "upper" else "D_min"
        return Infeasibility(constraint, float(t_x), float(max(viol, 0.0)), "m",
                             f"the drift crosses {side} at t = {t_x / 86400:.3f} d but no burn is allowed in "
                             f"[{t_lo / 86400:.3f}, {t_x / 86400:.3f}] d ({constraint}); it would exceed the "
                             f"dead-band by {max(viol, 0.0):.1f} m before the next allowed burn")

    def _arc_kinds(self, arcs: Sequence[_Arc], ends: Sequence[float]) -> tuple[list[ArcKind], list[float]]:
        kinds: list[ArcKind] = []
        mins: list[float] = []
        for arc, t_end in zip(arcs, ends, strict=True):
            s0 = arc.lower_slope(arc.t_s)
            s1 = arc.lower_slope(t_end)
            j0, j1 = np.searchsorted(self.tf, [arc.t_s, t_end])
            if j1 > j0 and float(np.min(self.ddf[j0:j1 + 1])) < 0.0:
                kinds.append("sampled")  # not convex: the NLP bounds it at interior samples
                mins.append(math.nan)
            elif s0 >= 0.0:
                kinds.append("increasing")
                mins.append(math.nan)
            elif s1 <= 0.0:
                kinds.append("decreasing")
                mins.append(math.nan)
            else:
                kinds.append("interior")
                mins.append(float(brentq(arc.lower_slope, arc.t_s, t_end, xtol=1e-3)))
        return kinds, mins


def relaxed_problem(problem: ControlProblem) -> ControlProblem:
    """The relaxation whose greedy count is a proven lower bound: constant margin n σ_D only, no windows,
    blackouts, spacing, lock-out or ΔV limits."""
    m = problem.margins
    sd = m.min_offset_m() / m.n_sigma if m.n_sigma > 0.0 else 0.0
    return problem.replace(margins=Margins(0.0, 0.0, sd, 0.0, m.n_sigma), min_spacing_s=0.0,
                           earliest_burn_s=None, windows=None, blackouts=(), max_dv_per_burn_mps=None,
                           dv_budget_mps=None, e_tolerance=None)


def greedy_plan(problem: ControlProblem, relaxed: bool = False, fine_step_s: float | None = None) -> GreedyResult:
    """Coast until the (robust) envelope reaches a boundary, burn at the latest allowed time before that,
    sized so the new arc's lower envelope touches D_min tangentially (module docstring).

    With ``relaxed=True`` the relaxation of :func:`relaxed_problem` is solved (no windows, spacing, caps)."""
    prob = relaxed_problem(problem) if relaxed else problem
    return _Greedy(prob, fine_step_s).run(relaxed)


# --------------------------------------------------------------------------------------------------
# lower bounds
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LowerBound:
    count: int  # proven lower bound on the number of burns (window greedy on the relaxation)
    proven: bool  # False if D'' < 0 somewhere (the greedy's optimality needs D'' ≥ 0)
    kuga_cover: int  # weaker analytic bound (Kuga Eq 12 intervals with the local minimum D'')
    relaxed_greedy: GreedyResult
    notes: str = ""


def kuga_cover_bound(problem: ControlProblem, first_exit_s: float | None) -> int:
    """Interval-cover bound: after the first forced burn (≤ ``first_exit_s``), every arc lasts at most
    ``2 sqrt(2 W'/c)`` with c the minimum D̈ on it and W' the band minus the constant margins."""
    if first_exit_s is None:
        return 0
    p = problem
    w = p.width_m - 2.0 * p.margins.min_offset_m()
    nodes = p.model.ddot.t_s
    nodes = nodes[(nodes > p.t0_s) & (nodes < p.t_end_s)]
    t = np.union1d(np.linspace(p.t0_s, p.t_end_s, max(2, int(p.horizon_s / 3600.0) + 1)), nodes)
    dd = p.model.ddot.ddot(t)  # piecewise linear: its minimum on any interval is at a node or an end
    count = 1
    s = float(first_exit_s)
    j = int(np.searchsorted(t, s, side="right"))
    cmin = float(p.model.ddot.ddot(s))
    t_l, dd_l = t.tolist(), dd.tolist()  # plain floats: the loop runs over every hour of the horizon
    for tj, dj in zip(t_l[j:], dd_l[j:], strict=True):
        cmin = min(cmin, dj)
        if cmin > 0.0 and tj - s > 2.0 * math.sqrt(2.0 * w / cmin):
            # the arc from s ends before t[j] (a safe over-estimate of its reach): next arc starts there
            count += 1
            s = tj
            cmin = dj
    return count


def count_lower_bound(problem: ControlProblem) -> LowerBound:
    """Proven lower bound on the burn count (module docstring)."""
    g = greedy_plan(problem, relaxed=True)
    first = g.burns[0].t_s if g.burns else None
    kc = kuga_cover_bound(relaxed_problem(problem), first)
    notes = "" if g.proven else "D'' < 0 somewhere on the horizon: the window greedy is not proven optimal"
    return LowerBound(g.count, g.proven, kc, g, notes)


# --------------------------------------------------------------------------------------------------
# the integer formulation
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MilpResult:
    status: PlanStatus
    count: int | None
    burns: tuple[tuple[float, float], ...]  # (t_s, delta_a_m)
    dual_bound: float | None  # HiGHS's bound on the count objective
    grid_step_s: float
    n_binaries: int
    wall_s: float
    highs_status: str
    message: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)


def _grid_greedy(tg: FloatArray, i1: FloatArray, i2: FloatArray, cand: Sequence[int], lo: float, hi: float,
                 d0: float, v0: float, gain: float, wlen: int, big_m: FloatArray,
                 lookahead: int = 24) -> list[tuple[int, float]] | None:
    """The greedy on the grid problem itself (band at grid points only, burns at candidate grid points): a
    feasible MILP start: among the last ``lookahead`` allowed grid points before the exit it burns where the
    new (lowest grid-feasible) arc reaches farthest. Returns [(grid index, Δa)] or None if it gets stuck."""
    n = tg.size - 1
    cand_arr = np.asarray(cand, dtype=int)
    pos = {int(j): k for k, j in enumerate(cand)}
    out: list[tuple[int, float]] = []
    j0, d_start, v_start = 0, d0, v0
    last: int | None = None
    while True:
        tau = tg[j0:] - tg[j0]
        d = d_start + v_start * tau + (i2[j0:] - i2[j0] - i1[j0] * tau)
        bad = (d > hi + 1e-9) | (d < lo - 1e-9)
        bad[0] = False
        if not np.any(bad):
            return out
        l_exit = j0 + int(np.argmax(bad))
        first_ok = 0 if last is None else last + max(wlen, 1)
        ok = cand_arr[(cand_arr < l_exit) & (cand_arr >= max(first_ok, j0 if last is None else j0 + 1))]
        if ok.size == 0:
            return None
        best: tuple[int, int, float, float, float] | None = None  # (reach, b, d_b, v_new, da)
        for b_ in ok[-lookahead:][::-1]:
            b = int(b_)
            d_b = float(d[b - j0])
            v_b = v_start + float(i1[b] - i1[j0])
            tau_b = tg[b + 1:] - tg[b]
            if tau_b.size == 0:
                return out
            e_b = i2[b + 1:] - i2[b] - i1[b] * tau_b
            v_new = float(np.max((lo - d_b - e_b) / tau_b))
            da = (v_new - v_b) / gain
            cap = float(big_m[pos[b]])
            if abs(da) > cap:
                da = math.copysign(cap, da)
                v_new = v_b + gain * da
            d_new = d_b + v_new * tau_b + e_b
            bad_new = (d_new > hi + 1e-9) | (d_new < lo - 1e-9)
            reach = b + 1 + int(np.argmax(bad_new)) if np.any(bad_new) else n + 1
            if best is None or reach > best[0]:
                best = (reach, b, d_b, v_new, da)
        assert best is not None
        _, b, d_b, v_new, da = best
        out.append((b, da))
        if len(out) > n:
            return None
        j0, d_start, v_start, last = b, d_b, v_new, b


def milp_plan(problem: ControlProblem, grid_step_s: float = 6 * 3600.0, time_limit_s: float = 30.0,
              tighten: bool = True, mip_rel_gap: float = 1e-6, window_cuts: bool = True) -> MilpResult:
    """Minimum count, then minimum ΣΔa, with burns at grid times ``t0 + j h`` (HiGHS branch and bound).

    Variables per grid point j: pre-burn D_j, Ḋ_j (continuous), and where a burn is allowed b_j ∈ {0,1},
    p_j, n_j ≥ 0 (Δa_j = p_j − n_j, p_j + n_j ≤ M_j b_j). Exact linear recurrences of the prediction
    model between grid points: ``D_{j+1} = D_j + h(Ḋ_j + γΔa_j) + [I2_{j+1} − I2_j − I1_j h]``,
    ``Ḋ_{j+1} = Ḋ_j + γΔa_j + [I1_{j+1} − I1_j]``. Band at grid points, tightened by ``max D̈ h²/8`` (the
    largest dip of a convex arc between two grid points), so every grid plan is feasible in continuous
    time and the grid optimum is an *upper* bound on the continuous optimum. Constant margin n σ_D;
    spacing as ``Σ b ≤ 1`` over every window shorter than ``min_spacing_s``; Δa and budget limits.
    Growing robust margins, ``Margins.lower_reserve_m`` and e-vector targets are the NLP's job (with a
    lower reserve the grid plan may be infeasible; ``solve_problem`` then refines the greedy instead).

    Structure exploited (valid inequalities; the plain big-M relaxation only gives ``ΣΔa/M``):

    * big-M per candidate from the spacing: an arc lasting ≥ s inside a band of width W with
      0 ≤ D̈ ≤ c has ``−W/s ≤ Ḋ ≤ W/s + c s/2`` at its ends, so ``|Δa| ≤ (Ḋ⁻_max + Ḋ⁺_max)/|γ|``;
    * cover cuts (analytic, Kuga Eq 12 with the local minimum D̈): a free arc longer than
      ``2 sqrt(2W/c_min)`` cannot stay in the band, so every such window holds a burn; the interval
      matrix of these rows is totally unimodular, so the LP bound is at least :func:`kuga_cover_bound`;
    * window cuts (``window_cuts``, from the proven window greedy on the relaxation): with k burns the
      track cannot get beyond the k-th window's reach R_k, so ``Σ_{t_j ≤ R_k} b_j ≥ k + 1``. They make the
      LP bound equal to the proven count; switch them off to cross-check the greedy independently.

    Objective ``Σ b_j + w Σ(p_j + n_j)`` with ``w = 0.5 / Σ_j M_j`` so the count is minimised first (it is
    integral and the ΔV term stays below 1/2).
    """
    t_wall = time.perf_counter()
    p = problem
    h = float(grid_step_s)
    if not (60.0 <= h <= 5 * SECONDS_PER_DAY):
        raise InputError(f"grid_step_s = {h!r} s is outside the allowed range [60, 432000] s")
    if not (0.0 < time_limit_s <= 3600.0):
        raise InputError(f"time_limit_s = {time_limit_s!r} s is outside the allowed range (0, 3600] s")
    n = int(math.ceil(p.horizon_s / h - 1e-9))
    if n > 20000:
        raise InputError(f"grid_step_s = {h!r} s gives {n} grid intervals, outside the allowed range 1..20000")
    tg = p.t0_s + h * np.arange(n + 1, dtype=float)
    tg[-1] = min(tg[-1], p.t_end_s)
    ops = NumpyOps(p.model.ddot)
    i1 = np.asarray(ops.i1(tg))
    i2 = np.asarray(ops.i2(tg))
    hs = np.diff(tg)
    c2 = i2[1:] - i2[:-1] - i1[:-1] * hs
    c1 = i1[1:] - i1[:-1]
    g = p.model.gain_per_s
    allowed = p.allowed_intervals()
    cand = [j for j in range(n) if any(a - 1e-6 <= tg[j] <= b + 1e-6 for a, b in allowed)]
    nb = len(cand)
    cmax = max(p.model.ddot.max_ddot_mps2, 0.0)
    m0 = p.margins.min_offset_m()
    mu = (cmax * h * h / 8.0 if tighten else 0.0) + m0
    if p.width_m - 2.0 * mu <= 0.0:
        raise InputError(f"grid_step_s = {h!r} s: the tightening max D'' h^2/8 = {mu:.1f} m leaves no dead-band; "
                         "use a finer grid")
    w_cont = p.width_m - 2.0 * m0
    s_sp = max(p.min_spacing_s, h)
    v_pre_max = max(w_cont / s_sp + cmax * s_sp / 2.0, abs(p.x0.d_dot_mps) + cmax * s_sp)
    big_m = np.empty(nb)
    for k, j in enumerate(cand):
        rest = max(p.t_end_s - tg[j], h)
        s_post = min(s_sp, rest)
        big_m[k] = (v_pre_max + w_cont / s_post + cmax * s_post / 2.0) / abs(g)
    if p.max_dv_per_burn_mps is not None:
        big_m = np.minimum(big_m, p.delta_a_for_dv(p.max_dv_per_burn_mps))
    # layout: [D_0..D_n, V_0..V_n, b (nb), pp (nb), nn (nb)]
    iD, iV = 0, n + 1
    ib, ip, i_n = 2 * (n + 1), 2 * (n + 1) + nb, 2 * (n + 1) + 2 * nb
    ncol = 2 * (n + 1) + 3 * nb
    col_lo = np.full(ncol, -np.inf)
    col_hi = np.full(ncol, np.inf)
    col_lo[iD:iD + n + 1] = p.d_min_m + mu
    col_hi[iD:iD + n + 1] = p.d_max_m - mu
    col_lo[iD] = col_hi[iD] = p.x0.d_m
    col_lo[iV] = col_hi[iV] = p.x0.d_dot_mps
    col_lo[ib:] = 0.0
    col_hi[ib:ib + nb] = 1.0
    col_hi[ip:ip + nb] = big_m
    col_hi[i_n:i_n + nb] = big_m
    w = 0.5 / max(float(np.sum(big_m)), 1e-9)
    cost = np.zeros(ncol)
    cost[ib:ib + nb] = 1.0
    cost[ip:] = w
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    rlo: list[float] = []
    rhi: list[float] = []
    burn_of = {j: k for k, j in enumerate(cand)}

    def add(entries: Sequence[tuple[int, float]], lo: float, hi: float) -> None:
        r = len(rlo)
        for c, v in entries:
            rows.append(r)
            cols.append(c)
            vals.append(v)
        rlo.append(lo)
        rhi.append(hi)

    for j in range(n):
        hj = float(hs[j])
        e_d = [(iD + j + 1, 1.0), (iD + j, -1.0), (iV + j, -hj)]
        e_v = [(iV + j + 1, 1.0), (iV + j, -1.0)]
        if j in burn_of:
            k = burn_of[j]
            e_d += [(ip + k, -hj * g), (i_n + k, hj * g)]
            e_v += [(ip + k, -g), (i_n + k, g)]
        add(e_d, float(c2[j]), float(c2[j]))
        add(e_v, float(c1[j]), float(c1[j]))
    for k in range(nb):
        add([(ip + k, 1.0), (i_n + k, 1.0), (ib + k, -float(big_m[k]))], -np.inf, 0.0)
    wlen = int(math.ceil(p.min_spacing_s / h - 1e-9))
    if wlen >= 2:
        for k in range(nb):
            group = [ib + kk for kk in range(k, nb) if cand[kk] - cand[k] < wlen]
            if len(group) >= 2:
                add([(c, 1.0) for c in group], -np.inf, 1.0)
    if p.dv_budget_mps is not None:
        add([(ip + k, 1.0) for k in range(nb)] + [(i_n + k, 1.0) for k in range(nb)], -np.inf,
            p.delta_a_for_dv(p.dv_budget_mps))
    n_cuts = 0
    # cover cuts: a free arc over [t_j, t_l] with t_l - t_j > 2 sqrt(2 W / min D'') needs a burn strictly inside
    dd = p.model.ddot.ddot(tg)
    cand_arr = np.array(cand, dtype=int)
    for j in range(n):
        cmin = math.inf
        for l_ in range(j + 1, n + 1):
            cmin = min(cmin, float(dd[l_ - 1]), float(dd[l_]))
            if cmin > 0.0 and tg[l_] - tg[j] > 2.0 * math.sqrt(2.0 * w_cont / cmin):
                inside = cand_arr[(cand_arr > j) & (cand_arr < l_)]
                if inside.size:
                    add([(ib + burn_of[int(i)], 1.0) for i in inside], 1.0, np.inf)
                    n_cuts += 1
                break
    g_relaxed: GreedyResult | None = None
    if window_cuts and p.model.ddot.min_ddot_mps2 >= 0.0:
        g_relaxed = greedy_plan(p, relaxed=True)
        for k, b in enumerate(g_relaxed.burns):  # the (k+1)-th burn must come no later than the k-th reach
            inside = cand_arr[tg[cand_arr] <= b.t_s + 1e-6]
            if inside.size:
                add([(ib + burn_of[int(i)], 1.0) for i in inside], float(k + 1), np.inf)
                n_cuts += 1
    a = sp.csc_matrix((vals, (rows, cols)), shape=(len(rlo), ncol))
    lp = highspy.HighsLp()
    lp.num_col_ = ncol
    lp.num_row_ = len(rlo)
    lp.col_cost_ = cost
    lp.col_lower_ = col_lo
    lp.col_upper_ = col_hi
    lp.row_lower_ = np.array(rlo)
    lp.row_upper_ = np.array(rhi)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr.astype(np.int32)
    lp.a_matrix_.index_ = a.indices.astype(np.int32)
    lp.a_matrix_.value_ = a.data.astype(float)
    integ = [highspy.HighsVarType.kContinuous] * ncol
    for k in range(nb):
        integ[ib + k] = highspy.HighsVarType.kInteger
    lp.integrality_ = integ
    hi_ = highspy.Highs()  # type: ignore[no-untyped-call]
    hi_.setOptionValue("output_flag", False)
    hi_.setOptionValue("time_limit", float(time_limit_s))
    hi_.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    hi_.setOptionValue("threads", 1)
    hi_.setOptionValue("mip_abs_gap", 0.5)  # the count is integral and the ΔV term < 1/2: stop once it is proven
    hi_.passModel(lp)
    start = _grid_greedy(tg, i1, i2, cand, p.d_min_m + mu, p.d_max_m - mu, p.x0.d_m, p.x0.d_dot_mps, g, wlen,
                         big_m)
    if start is not None:
        x_start = np.zeros(ncol)
        d_cur, v_cur = p.x0.d_m, p.x0.d_dot_mps
        burns_at = dict(start)
        for j in range(n + 1):
            x_start[iD + j], x_start[iV + j] = d_cur, v_cur
            if j == n:
                break
            da_j = burns_at.get(j, 0.0)
            if j in burns_at:
                k = burn_of[j]
                x_start[ib + k] = 1.0
                x_start[ip + k], x_start[i_n + k] = max(da_j, 0.0), max(-da_j, 0.0)
            v_plus = v_cur + g * da_j
            d_cur = d_cur + float(hs[j]) * v_plus + float(c2[j])
            v_cur = v_plus + float(c1[j])
        sol = highspy.HighsSolution()
        sol.col_value = list(x_start)
        sol.value_valid = True
        hi_.setSolution(sol)
    diag_start = None if start is None else len(start)
    hi_.run()
    ms = hi_.getModelStatus()
    status_str = hi_.modelStatusToString(ms)
    info = hi_.getInfo()
    dual = float(info.mip_dual_bound) if math.isfinite(info.mip_dual_bound) else None
    wall = time.perf_counter() - t_wall
    diag: dict[str, Any] = {"rows": len(rlo), "cols": ncol, "big_m_max_m": float(np.max(big_m)) if nb else 0.0,
                            "tightening_m": mu, "mip_gap": float(info.mip_gap) if math.isfinite(info.mip_gap) else None,
                            "nodes": int(info.mip_node_count),
                            "cuts": n_cuts, "window_cuts": g_relaxed is not None, "grid_greedy_count": diag_start}
    has_sol = info.primal_solution_status == 2  # kSolutionStatusFeasible
    if ms == highspy.HighsModelStatus.kInfeasible:
        return MilpResult(PlanStatus.INFEASIBLE, None, (), dual, h, nb, wall, status_str,
                          "no grid plan keeps D inside the tightened dead-band", diag)
    if not has_sol:
        st = PlanStatus.LIMIT if ms in (highspy.HighsModelStatus.kTimeLimit,
                                        highspy.HighsModelStatus.kIterationLimit) else PlanStatus.NUMERICAL
        return MilpResult(st, None, (), dual, h, nb, wall, status_str, "HiGHS found no feasible grid plan", diag)
    x = np.asarray(hi_.getSolution().col_value)
    bvals = x[ib:ib + nb]
    da = x[ip:ip + nb] - x[i_n:i_n + nb]
    burns = tuple((float(tg[cand[k]]), float(da[k])) for k in range(nb) if bvals[k] > 0.5)
    status = PlanStatus.OPTIMAL if ms == highspy.HighsModelStatus.kOptimal else PlanStatus.DEGRADED
    return MilpResult(status, len(burns), burns, dual, h, nb, wall, status_str, "", diag)
