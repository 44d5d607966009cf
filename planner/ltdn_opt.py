"""Optimal out-of-plane maneuvers of an LTDN-band plan: a linear program over the plane changes, for the
optimal strategies (``nlp``, ``milp``) beside their in-plane burns.

Methods
-------
* **Model.** The local-time parabola of ``models.ltdn`` (docs/ltdn.md §1, §9): ``ℓ(t) = ℓ0 + r0 t + l2 t²/2 +
  k Σ_{t_j ≤ t} x_j (t − t_j)``, ``r0 = k δi(0)``, ``l2 = k i̇``, ``x_j`` the change of the bias δi a maneuver
  makes at the decision epoch ``t_j`` (its Δi and the node-rate effect of its tangential compensation,
  ``planner.ltdn_schedule.make_maneuver``). Linear in the ``x_j``: the same structure as ``planner.ltdn_bound``.
* **Transcription.** A uniform grid ``τ_0 = 0 < … < τ_N = T`` (``grid_step_s`` h, default 5 days) on which the
  band is checked (``τ_1 … τ_N``); decision epochs every ``m``-th grid point, ``m = ⌈spacing/h⌉``: the minimum
  spacing between out-of-plane maneuvers holds by construction and the program stays linear (a mixed-integer
  spacing over the fine grid, binaries ``z_j`` with big-M, was tried first: HiGHS did not close the gap of a
  800-point, 2-cycle case in 30 s, the L1 optimum being degenerate in the burn times). The slots restrict the
  burn times, so the optimum is an upper bound on the spaced optimum; ``planner.ltdn_bound`` is the lower one.
  Each maneuver's node burns follow at the first nodes after its epoch (``planner.ltdn_law.split_plane_change``:
  a few half orbits, hours against a grid of days).
* **Cost.** ``Σ 2V sin(|Δi_j|/2)`` is concave in |Δi| (not a convex objective); the program minimises its
  linearisation at 0, ``V Σ|x_j|``. Since ``V x (1 − x²/24) ≤ 2V sin(x/2) ≤ V x``, the plan's impulsive ΔV is
  within a factor ``1 + S²/24`` of the true minimum over the same grid (S the total Δi in rad: 4e-6 for 0.17°).
* **Constraints.** (a) The band at every grid point, for both ends of the drift uncertainty ``i̇ (1 ± ξ)``
  (``ℓ`` is affine in i̇ at fixed burns, so the whole interval is then inside: a robust open-loop plan, as the
  conservative law's ξ), tightened on the curvature's side by the sag ``|l2| (1 + ξ) h²/8`` so the parabola
  between grid points stays inside too (``planner.ltdn_bound``'s upper-bound argument); (b) a per-maneuver cap
  ``|Δi_j| ≤ max_delta_i_rad`` when given; (c) the spacing, by the decision slots; (d) a start outside the band
  (the planning band is the request's less a periodic margin) is brought inside within ``RECOVERY_S`` (30 days, as
  the law; at most the horizon) and goes no further out meanwhile.
* **Fewer maneuvers.** The optimal face is wide (burn times are degenerate, a vertex may carry a 1e-4° dust
  maneuver): up to ``SPARSE_ROUNDS`` re-weighted L1 rounds (Candès, Wakin & Boyd 2008) minimise ``Σ w_j|x_j|``,
  ``w_j = 1/(|x_j| + ε)``, subject to the same constraints and ``Σ|x_j| ≤ (1 + 1e-6) S*``: fewer, larger maneuvers
  at the same total; then a maneuver under ``DUST_FRACTION`` (2 %) of the largest is dropped when the others make
  up for it within ``DUST_TOL`` (0.2 %) more ``Σ|x|`` (``least_total_rad`` keeps the program's own optimum).
* **Scaling.** Days, minutes, Δi in millidegrees (the bias changes are 10–200 mdeg).
* **Solver.** HiGHS (simplex) through cvxpy: a vertex of the optimal face, sparse (an interior-point solver such as
  Clarabel returns the face's centre, a Δi at every slot). Statuses in
  the ``planner.plan.PlanStatus`` vocabulary (``optimal`` / ``degraded`` (inaccurate) / ``infeasible`` / ``limit`` /
  ``numerical``). The result's band check is repeated independently of the solver's claim on a fine sampling
  of the nominal parabola (``max_excursion_min``).
* **Optimality check.** With ξ = 0, no spacing and no cap the program is the ``planner.ltdn_bound`` relaxation
  restricted to grid epochs with a tightened band: its optimum is ≥ the bound's lower ``Σ|Δi|``. Starting on the
  boundary the curvature drives towards, with no bias, the true optimum over a horizon ``T`` no longer than the
  Kuga cycle ``Δt`` is ``|i̇| T/2`` in a single burn at 0 (docs/ltdn.md §9), which the program reaches.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import cvxpy as _cvxpy
import numpy as np

from models.constants import MU_EARTH
from models.errors import InputError
from models.satellite import Satellite
from planner.ltdn_bound import checked_ltdn_inputs
from planner.ltdn_law import conservative
from planner.ltdn_schedule import (
    LtdnSchedule,
    OutOfPlaneManeuver,
    make_maneuver,
    node_burn_geometry,
    piecewise_prediction,
)
from planner.plan import PlanStatus
from planner.validation import real as _real

__all__ = ["OutOfPlaneSolution", "optimise_bias_changes", "plan_out_of_plane"]

DAY = 86400.0
cp: Any = _cvxpy  # cvxpy's atoms are lazy module attributes that mypy cannot see (as planner.fuel_bound)
MDEG = math.radians(1e-3)  # rad per millidegree
DEFAULT_GRID_S = 5 * DAY
DEFAULT_MIN_SPACING_S = 30 * DAY
RECOVERY_S = 30 * DAY  # a start outside the band is back inside within this (planner.ltdn_schedule.RECOVERY_S)
_MAX_POINTS = 4000
_CHECK_TOL_MIN = 1e-4  # min: the hourly check of the band (the grid band holds to the solver's tolerance)
_ZERO_MDEG = 1e-4  # a bias change below 1e-7° is the solver's noise, not a maneuver
SPARSE_ROUNDS = 3
SPARSE_TOL = 1e-6  # the re-weighted rounds may spend this fraction more than the least Σ|Δi|
DUST_FRACTION = 0.02  # a maneuver under 2 % of the largest is dropped ...
DUST_TOL = 2e-3  # ... when the others can make up for it within 0.2 % more Σ|Δi|

_STATUS = {"optimal": PlanStatus.OPTIMAL, "optimal_inaccurate": PlanStatus.DEGRADED,
           "infeasible": PlanStatus.INFEASIBLE, "infeasible_inaccurate": PlanStatus.INFEASIBLE,
           "user_limit": PlanStatus.LIMIT}


@dataclass(frozen=True)
class OutOfPlaneSolution:
    """The program's answer: ``t_s`` the decision epochs of the maneuvers, ``bias_change_rad`` their x_j,
    ``total_rad`` Σ|x_j|, the settings, solver statistics and the independent check of the nominal parabola."""

    status: PlanStatus
    solver_status: str
    solver: str
    t_s: np.ndarray
    bias_change_rad: np.ndarray
    total_rad: float
    least_total_rad: float  # the program's least Σ|x| before the fewer-maneuver rounds (nan if not solved)
    sparsity_rounds: int
    grid_step_s: float
    min_spacing_s: float
    max_delta_i_rad: float | None
    xi: float
    half_band_min: float
    max_excursion_min: float  # nominal parabola with the maneuvers, sampled every hour (nan if not solved)
    wall_s: float
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status.value, "solver_status": self.solver_status, "solver": self.solver,
                "maneuver_days": (self.t_s / DAY).tolist(),
                "bias_change_deg": np.degrees(self.bias_change_rad).tolist(),
                "total_bias_change_deg": math.degrees(self.total_rad),
                "least_total_bias_change_deg": math.degrees(self.least_total_rad),
                "sparsity_rounds": self.sparsity_rounds, "grid_step_days": self.grid_step_s / DAY,
                "min_spacing_days": self.min_spacing_s / DAY,
                "max_delta_i_deg": None if self.max_delta_i_rad is None else math.degrees(self.max_delta_i_rad),
                "xi": self.xi, "half_band_min": self.half_band_min, "max_excursion_min": self.max_excursion_min,
                "wall_s": self.wall_s, "message": self.message}


def optimise_bias_changes(*, offset0_min: float, bias0_rad: float, i_dot_rad_per_s: float,
                          gain_min_per_s_per_rad: float, half_band_min: float, horizon_s: float, xi: float = 0.0,
                          grid_step_s: float = DEFAULT_GRID_S, min_spacing_s: float = DEFAULT_MIN_SPACING_S,
                          max_delta_i_rad: float | None = None) -> OutOfPlaneSolution:
    """The least-Σ|Δi| plane changes that keep ``|ℓ| ≤ half_band_min`` over the horizon (the module)."""
    wall = time.perf_counter()
    ell0, b, hz, step, k_s, idot = checked_ltdn_inputs(offset0_min, half_band_min, horizon_s, grid_step_s,
                                                      gain_min_per_s_per_rad, i_dot_rad_per_s, _MAX_POINTS)
    x_i = _real("xi", xi)
    spacing = _real("min_spacing_s", min_spacing_s)
    if not (0.0 <= x_i < 1.0):
        raise InputError(f"xi = {x_i!r} is outside the allowed range [0, 1) (relative accuracy of the LTDN drift)")
    if not (0.0 <= spacing <= 40 * 365.25 * DAY):
        raise InputError(f"min_spacing_s = {spacing!r} s is outside the allowed range [0, 40 years]")
    cap = None if max_delta_i_rad is None else _real("max_delta_i_rad", max_delta_i_rad)
    if cap is not None and not (0.0 < cap <= math.radians(5.0)):
        raise InputError(f"max_delta_i_rad = {cap!r} rad is outside (0, {math.radians(5.0):.4f}] rad (5°)")
    n = max(1, int(math.ceil(hz / step - 1e-9)))
    h = hz / n / DAY  # days
    tau = np.arange(n + 1) * h  # τ_0..τ_N (days)
    k = k_s * DAY * MDEG  # min/day per mdeg
    r0 = k_s * DAY * _real("bias0_rad", bias0_rad)  # min/day
    l2 = k_s * idot * DAY**2  # min/day²
    # decision epochs: every m-th grid point, m the spacing in grid steps (at least 1): maneuvers are then at least
    # the spacing apart by construction, and the program stays a linear one
    m = max(1, int(math.ceil(spacing / (h * DAY) - 1e-9)))
    dec = np.arange(0, n, m)
    a = np.clip(tau[1:, None] - tau[None, dec], 0.0, None) * k  # ℓ(τ_1..τ_N) per x_j at τ_dec[j]
    x = cp.Variable(dec.size)
    scales = (1.0,) if x_i == 0.0 else (1.0 - x_i, 1.0 + x_i)
    sag = abs(l2) * max(scales) * h * h / 8.0
    # a start outside the band is brought in within RECOVERY_S (the law's 30 days, at most the horizon), going no
    # further out meanwhile
    recovery = min(RECOVERY_S / DAY, tau[-1])
    wide = np.where(tau[1:] < recovery - 1e-9, max(b, abs(ell0)), b)
    lo = -wide + (sag if l2 > 0 else 0.0)
    hi = wide - (sag if l2 < 0 else 0.0)
    # ℓ is monotone in the drift's scale at every t ≥ 0: the top of the band binds for the scale that lifts ℓ most,
    # the bottom for the one that lowers it most (the other two rows are implied)
    s_top, s_bottom = (min(scales), max(scales)) if l2 < 0 else (max(scales), min(scales))
    tt1 = tau[1:]
    cons = [ell0 + r0 * tt1 + 0.5 * l2 * s_bottom * tt1**2 + a @ x >= lo,
            ell0 + r0 * tt1 + 0.5 * l2 * s_top * tt1**2 + a @ x <= hi]
    if cap is not None:
        cons.append(cp.abs(x) <= cap / MDEG)
    prob = cp.Problem(cp.Minimize(cp.sum(cp.abs(x))), cons)
    solver = "HIGHS"
    try:
        prob.solve(solver=cp.HIGHS, threads=1)
        raw = str(prob.status)
    except cp.error.SolverError as exc:
        raw = f"solver error: {exc}"
    status = _STATUS.get(raw, PlanStatus.NUMERICAL)
    rounds = 0
    least = math.nan
    if status == PlanStatus.OPTIMAL and x.value is not None:
        # the least-Σ|Δi| face is wide (burn times are degenerate): among its points, fewer maneuvers by re-weighted
        # L1 (Candès, Wakin & Boyd 2008) at the same total (to SPARSE_TOL of it)
        best = np.asarray(x.value, dtype=float)
        s_min = float(np.sum(np.abs(best)))
        for _ in range(SPARSE_ROUNDS):
            wgt = 1.0 / (np.abs(best) + 1e-3 * max(float(np.max(np.abs(best))), _ZERO_MDEG))
            rw = cp.Problem(cp.Minimize(wgt @ cp.abs(x)), [*cons, cp.sum(cp.abs(x)) <= s_min * (1.0 + SPARSE_TOL)])
            try:
                rw.solve(solver=cp.HIGHS, threads=1)
            except cp.error.SolverError:
                break
            if str(rw.status) != "optimal" or x.value is None:
                break
            cand = np.asarray(x.value, dtype=float)
            if np.count_nonzero(np.abs(cand) > _ZERO_MDEG) > np.count_nonzero(np.abs(best) > _ZERO_MDEG):
                break
            best, rounds = cand, rounds + 1
        dust = (np.abs(best) > _ZERO_MDEG) & (np.abs(best) < DUST_FRACTION * float(np.max(np.abs(best))))
        if dust.any():
            keep_slots = np.abs(best) > _ZERO_MDEG
            keep_slots &= ~dust
            pr = cp.Problem(cp.Minimize(cp.sum(cp.abs(x))), [*cons, x[np.nonzero(~keep_slots)[0]] == 0.0])
            try:
                pr.solve(solver=cp.HIGHS, threads=1)
                if (str(pr.status) == "optimal" and x.value is not None
                        and float(np.sum(np.abs(x.value))) <= s_min * (1.0 + DUST_TOL)):
                    best, rounds = np.asarray(x.value, dtype=float), rounds + 1
            except cp.error.SolverError:
                pass
        x.value = best
        least = s_min * MDEG

    def done(st: PlanStatus, t_s: np.ndarray, xs: np.ndarray, total: float, worst: float, msg: str
             ) -> OutOfPlaneSolution:
        return OutOfPlaneSolution(st, raw, solver, t_s, xs, total, least, rounds, grid_step_s=h * DAY,
                                  min_spacing_s=spacing, max_delta_i_rad=cap, xi=x_i, half_band_min=b,
                                  max_excursion_min=worst, wall_s=time.perf_counter() - wall, message=msg)

    if x.value is None or status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED, PlanStatus.LIMIT):
        return done(status, np.zeros(0), np.zeros(0), math.nan, math.nan, f"out-of-plane program: {raw}")
    xv = np.asarray(x.value, dtype=float)
    keep = np.abs(xv) > _ZERO_MDEG
    t_days, xs = tau[dec][keep], xv[keep]
    # independent check: the nominal parabola with these burns, hourly
    tt = np.linspace(0.0, tau[-1], int(round(tau[-1] * 24)) + 1)
    burns = (np.clip(tt[:, None] - t_days[None, :], 0.0, None) * k) @ xs
    ell = ell0 + r0 * tt + 0.5 * l2 * tt**2 + burns
    # the band after the recovery (in the first step or the recovery no further out than the start, plus the sag)
    allowed = np.where(tt < max(tau[1], recovery - 1e-9), max(b, abs(ell0)) + sag, b)
    worst = max(float(np.max(np.abs(ell0 + r0 * tt + 0.5 * l2 * s * tt**2 + burns) - allowed)) for s in scales)
    total = float(np.sum(np.abs(xs))) * MDEG
    if worst > _CHECK_TOL_MIN:  # the solver's claim is not taken on trust
        return done(PlanStatus.NUMERICAL, np.zeros(0), np.zeros(0), math.nan, worst,
                    f"out-of-plane program: {raw}, but its burns leave the band by {worst:.4f} min in the "
                    "independent check")
    msg = (f"{xs.size} out-of-plane maneuvers by {solver} ({raw}): Σ|Δδi| {math.degrees(total):.4f}°, band ±{b:g} min "
           f"for i̇ × {', '.join(f'{s:g}' for s in scales)}, grid {h:g} days"
           + (f", decisions every {m * h:g} days (spacing {spacing / DAY:g} days)" if m > 1 else "")
           + (f", ≤ {math.degrees(cap):g}° each" if cap is not None else ""))
    return done(status, t_days * DAY, xs * MDEG, total, float(np.max(np.abs(ell))), msg)


def plan_out_of_plane(*, offset0_min: float, bias0_rad: float, i_dot_rad_per_s: float, gain_min_per_s_per_rad: float,
                      d_raan_dot_d_i: float, half_band_min: float, horizon_s: float, a_m: float, nodal_day_s: float,
                      u0_rad: float, u_dot_rad_s: float, mass_kg: float, satellite: Satellite, xi: float = 0.05,
                      sample_s: float = 86400.0, revs_per_day: float = 0.0, d_u_dot_d_i: float = 0.0,
                      d_raan_dot_d_a: float = 0.0, i_rad: float | None = None, phase_t_s: np.ndarray | None = None,
                      phase_rad: np.ndarray | None = None, grid_step_s: float = DEFAULT_GRID_S,
                      min_spacing_s: float = DEFAULT_MIN_SPACING_S,
                      max_delta_i_rad: float | None = None) -> tuple[LtdnSchedule, OutOfPlaneSolution]:
    """The optimised out-of-plane maneuvers as a schedule (``planner.ltdn_schedule.plan_ltdn``'s arguments and
    result type, its node burns made the same way), with the program's solution."""
    if not (math.isfinite(horizon_s) and 0.0 < horizon_s <= 40 * 365.25 * 86400.0):
        raise InputError(f"horizon_s: {horizon_s} s is outside (0, 40 years]")
    law = conservative(i_dot_rad_per_s, gain_min_per_s_per_rad, half_band_min, xi)  # the checks, the law's figures
    k = law.optimal.gain_min_per_s_per_rad
    l2 = k * i_dot_rad_per_s
    geom = node_burn_geometry(offset0_min=offset0_min, bias0_rad=bias0_rad, gain_min_per_s_per_rad=k, l2_min_per_s2=l2,
                              d_raan_dot_d_i=d_raan_dot_d_i, a_m=a_m, nodal_day_s=nodal_day_s, u0_rad=u0_rad,
                              u_dot_rad_s=u_dot_rad_s, satellite=satellite, revs_per_day=revs_per_day,
                              d_u_dot_d_i=d_u_dot_d_i, d_raan_dot_d_a=d_raan_dot_d_a, i_rad=i_rad,
                              phase_t_s=phase_t_s, phase_rad=phase_rad)
    # the cap is on the maneuver's Δi; the program sees its bias change (1 + ρ) Δi
    cap_bias = None if max_delta_i_rad is None else max_delta_i_rad * (1.0 + geom.rho)
    sol = optimise_bias_changes(offset0_min=offset0_min, bias0_rad=bias0_rad, i_dot_rad_per_s=i_dot_rad_per_s,
                                gain_min_per_s_per_rad=k, half_band_min=half_band_min, horizon_s=horizon_s, xi=xi,
                                grid_step_s=grid_step_s, min_spacing_s=min_spacing_s, max_delta_i_rad=cap_bias)
    mans: list[OutOfPlaneManeuver] = []
    pieces = [(0.0, offset0_min, bias0_rad)]
    t, ell, bias, mass = 0.0, offset0_min, bias0_rad, mass_kg
    for tj, xj in zip(sol.t_s, sol.bias_change_rad, strict=True):
        dt = float(tj) - t
        ell, bias, t = ell + k * bias * dt + 0.5 * l2 * dt * dt, bias + i_dot_rad_per_s * dt, float(tj)
        reason = (f"optimal out-of-plane program: bias {math.degrees(bias):+.4f}° → {math.degrees(bias + xj):+.4f}° "
                  f"at LTDN {ell:+.2f} min")
        man = make_maneuver(geom, t, ell, bias, bias + float(xj), mass, reason)
        mass -= man.propellant_kg
        mans.append(man)
        bias += float(xj)
        pieces.append((t, ell, bias))
    if pieces[1:] and pieces[1][0] == 0.0:
        pieces = pieces[1:]
    ts, offs = piecewise_prediction(pieces, k, l2, horizon_s, sample_s)
    msg = sol.message
    if sol.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        msg = f"no out-of-plane plan: {sol.message}"
    sched = LtdnSchedule(maneuvers=tuple(mans), half_band_min=law.optimal.half_band_min, xi=law.xi,
                         epsilon_rad=law.epsilon_rad, law_min_interval_s=law.min_interval_s,
                         law_max_interval_s=law.max_interval_s, law_bias_rad=law.bias_rad, t_s=ts, offset_min=offs,
                         message=msg)
    return sched, sol


def impulsive_dv_mps(schedule: LtdnSchedule, a_m: float) -> float:
    """Σ 2V sin(|Δi|/2) over the schedule's node burns (V from ``a_m``): the impulsive out-of-plane ΔV, the
    figure ``planner.ltdn_bound``'s lower ΔV bounds."""
    v = math.sqrt(MU_EARTH / a_m)
    return float(sum(2.0 * v * math.sin(0.5 * abs(b.delta_i_rad)) for m in schedule.maneuvers for b in m.burns))
