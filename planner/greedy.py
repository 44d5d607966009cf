"""The window greedy: fewest maneuvers in continuous time (count-optimal on the relaxed problem) and the
feasible plan that warm-starts the NLP.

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

:func:`greedy_plan` with the full constraints (windows, spacing, growing robust margins, per-burn ΔV) is a
feasible plan and the NLP's warm start; it is no longer proven optimal then.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq

from planner.plan import Infeasibility
from planner.prediction import ControlProblem, Margins, NumpyOps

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
