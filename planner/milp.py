"""The integer formulation of the fewest-maneuvers problem on a time grid, solved with HiGHS.

* :func:`milp_plan` is the integer formulation on a grid (binary "burn at grid k", Δa_k = p_k − n_k with
  big-M, D and Ḋ linear recurrences, band at grid points tightened by the largest dip between grid
  points ``max D̈ h²/8``) solved by HiGHS: count first, then ΔV (lexicographic via a weight < 1/ΣΔa).
  It verifies the greedy on short horizons (``tests/planner/test_milp.py``) and is the ``'milp'``
  strategy of :func:`planner.nlp.plan_optimal`, whose NLP then refines epochs and sizes.

The window greedy is ``planner.greedy``, the count lower bounds ``planner.bounds``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import highspy
import numpy as np
import scipy.sparse as sp

from models.errors import InputError
from planner.greedy import FloatArray, GreedyResult, greedy_plan
from planner.plan import PlanStatus
from planner.prediction import ControlProblem, NumpyOps

SECONDS_PER_DAY = 86400.0  # s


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
