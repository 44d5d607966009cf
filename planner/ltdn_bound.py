"""Proven bounds on the out-of-plane part of an LTDN-band plan: the least total |Δi| (hence ΔV) *any* plan of
plane changes needs to hold the local time of the descending node in ``±B`` over the horizon, a feasible plan's
total (upper bound), and the least number of maneuvers.

Methods
-------
* **Model.** The local-time parabola of ``models.ltdn`` (docs/ltdn.md §1): ``ℓ(t) = ℓ0 + k ∫ δi + …``, with the
  bias ``δi(t) = δi0 + i̇ t + Σ_{t_k ≤ t} Δi_k``, so a plane change Δi_k at t_k adds ``k Δi_k (t − t_k)`` to every
  later ℓ(t): linear in the burns, the same structure as the ground track's ``γ Δa_k (t − t_k)`` in
  ``planner.fuel_bound``. The long-period luni-solar terms the parabola averages out and the law's drift
  uncertainty ξ are not in it: the bounds are the nominal model's.
* **Lower bound** (``planner.fuel_bound``'s argument, 1-D): on a grid ``τ_0 < … < τ_N``, replace a burn at
  ``t ∈ [τ_i, τ_{i+1}]`` by ``λΔi`` at τ_i and ``(1 − λ)Δi`` at τ_{i+1}, ``λ = (τ_{i+1} − t)/(τ_{i+1} − τ_i)``:
  ℓ at every later grid point is unchanged and the cost ``|Δi|`` is homogeneous, so every plan that keeps the band
  at all times maps to a grid plan of the same ``Σ|Δi|`` that keeps it at the grid points. The linear program
  ``min Σ|Δi_j|`` with the band at the grid points only is therefore a relaxation: its optimum ``S`` is a lower
  bound on every plan's ``Σ|Δi|``. The ΔV of a plane change, ``2V sin(|Δi|/2)`` (Vallado Eq 6-23), is concave
  and zero at 0, hence subadditive: ``Σ 2V sin(|Δi_k|/2) ≥ 2V sin(S/2)`` (S ≤ π), a lower bound on the
  impulsive ΔV; finite-burn losses (``planner.ltdn_law``: ``1/sinc``) only add to it.
* **Upper bound.** Between grid points ℓ is the chord plus the sag of the constant curvature ``ℓ̈ = k i̇``, at
  most ``|k i̇| h²/8`` on the side the curvature bulges (above the chord for ``k i̇ < 0``): the band tightened by it
  on that side makes every chord, hence every ℓ(t), stay inside; that program's optimum is a feasible plan.
* **Count.** Zero plane changes suffice iff the free parabola stays inside the band; otherwise at least one.
  A stronger count bound (as ``planner.milp``'s for the in-plane burns) would need the largest Δi a single
  maneuver can make, which the band does not limit on its own (a second maneuver soon after may take the bias
  back): not derived here.

Scaling: days, minutes, Δi in millidegrees. Solver: Clarabel through cvxpy (an LP); the lower bound is reported
less ``1e-6`` of itself (as ``planner.fuel_bound``), statuses in the ``planner.plan.PlanStatus`` vocabulary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cvxpy as _cvxpy
import numpy as np

from models.constants import MU_EARTH
from models.errors import InputError
from planner.plan import PlanStatus
from planner.validation import real as _real

DAY = 86400.0
cp: Any = _cvxpy  # cvxpy's atoms are lazy module attributes that mypy cannot see (as planner.fuel_bound)
MDEG = math.radians(1e-3)  # rad per millidegree
_MAX_POINTS = 20000
_LOWER_SLACK = 1e-6


@dataclass(frozen=True)
class OutOfPlaneBounds:
    status: PlanStatus
    lower_delta_i_rad: float  # Σ|Δi| no plan can go below
    upper_delta_i_rad: float  # Σ|Δi| of a feasible grid plan (nan if none found)
    lower_dv_mps: float  # 2V sin(S/2): impulsive ΔV no plan can go below
    upper_dv_mps: float  # impulsive ΔV of the upper plan's burns (each 2V sin(|Δi|/2))
    min_maneuvers: int
    grid_step_s: float
    free_inside_band: bool
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {"status": self.status.value, "lower_delta_i_deg": math.degrees(self.lower_delta_i_rad),
                "upper_delta_i_deg": math.degrees(self.upper_delta_i_rad), "lower_dv_mps": self.lower_dv_mps,
                "upper_dv_mps": self.upper_dv_mps, "min_maneuvers": self.min_maneuvers,
                "grid_step_days": self.grid_step_s / DAY, "free_inside_band": self.free_inside_band,
                "message": self.message}


_STATUS = {"optimal": PlanStatus.OPTIMAL, "optimal_inaccurate": PlanStatus.DEGRADED,
           "infeasible": PlanStatus.INFEASIBLE, "infeasible_inaccurate": PlanStatus.INFEASIBLE,
           "user_limit": PlanStatus.LIMIT}


def _solve(ell0: float, r0: float, l2: float, k: float, h: np.ndarray, lo: np.ndarray, hi: np.ndarray
           ) -> tuple[str, np.ndarray | None]:
    """min Σ|x| (x: Δi in mdeg at τ_0..τ_{N−1}) with ℓ_j in [lo_j, hi_j] at τ_1..τ_N (days, min, min/day)."""
    n = h.size
    x = cp.Variable(n)
    ell = cp.Variable(n + 1)  # ℓ at τ_0..τ_N
    r = cp.Variable(n + 1)  # pre-burn rate dℓ/dt at τ_0..τ_N (min/day)
    post = r[:-1] + k * x
    cons = [ell[0] == ell0, r[0] == r0, r[1:] == post + l2 * h,
            ell[1:] == ell[:-1] + cp.multiply(h, post) + 0.5 * l2 * h**2, ell[1:] >= lo, ell[1:] <= hi]
    prob = cp.Problem(cp.Minimize(cp.sum(cp.abs(x))), cons)
    try:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-9, tol_feas=1e-9, max_iter=200)
    except cp.error.SolverError as exc:
        return f"solver error: {exc}", None
    return str(prob.status), (np.asarray(x.value, dtype=float) if x.value is not None else None)


def checked_ltdn_inputs(offset0_min: float, half_band_min: float, horizon_s: float, grid_step_s: float,
                        gain_min_per_s_per_rad: float, i_dot_rad_per_s: float, max_points: int
                        ) -> tuple[float, float, float, float, float, float]:
    """The inputs every out-of-plane program here shares (this module's bounds, ``planner.ltdn_opt``), checked:
    (ℓ0 min, B min, horizon s, grid step s, k min/s per rad, i̇ rad/s); InputError naming the field otherwise."""
    ell0 = _real("offset0_min", offset0_min)
    b = _real("half_band_min", half_band_min)
    hz = _real("horizon_s", horizon_s)
    step = _real("grid_step_s", grid_step_s)
    k_s = _real("gain_min_per_s_per_rad", gain_min_per_s_per_rad)
    idot = _real("i_dot_rad_per_s", i_dot_rad_per_s)
    if not (0.0 < b <= 120.0):
        raise InputError(f"half_band_min = {b!r} min is outside the allowed range (0, 120] min")
    if not (0.0 < hz <= 40 * 365.25 * DAY):
        raise InputError(f"horizon_s = {hz!r} s is outside the allowed range (0, 40 years]")
    if not (3600.0 <= step):
        raise InputError(f"grid_step_s = {step!r} s is below the allowed minimum 3600 s")
    if hz / min(step, hz) > max_points:
        raise InputError(f"grid_step_s = {step!r} s gives more than {max_points} grid points over {hz:g} s")
    if not (0.0 < abs(k_s) < 1.0):
        raise InputError(f"gain_min_per_s_per_rad = {k_s!r} is outside 0 < |k| < 1 min/s per rad")
    return ell0, b, hz, step, k_s, idot


def out_of_plane_bounds(*, offset0_min: float, bias0_rad: float, i_dot_rad_per_s: float,
                        gain_min_per_s_per_rad: float, half_band_min: float, horizon_s: float, a_m: float,
                        grid_step_s: float = 5 * DAY) -> OutOfPlaneBounds:
    """Bounds on the out-of-plane part (the module): ``offset0_min`` ℓ(0), ``bias0_rad`` δi(0), ``i_dot_rad_per_s``
    the luni-solar drift, ``gain_min_per_s_per_rad`` k, ``half_band_min`` B, over ``horizon_s``, V from ``a_m``."""
    ell0, b, hz, step, k_s, idot = checked_ltdn_inputs(offset0_min, half_band_min, horizon_s, grid_step_s,
                                                      gain_min_per_s_per_rad, i_dot_rad_per_s, _MAX_POINTS)
    step = min(step, hz)  # a horizon shorter than one step: one interval
    if abs(ell0) > b:
        return OutOfPlaneBounds(PlanStatus.INFEASIBLE, math.nan, math.nan, math.nan, math.nan, 1, step, False,
                                f"ℓ(0) = {ell0:+.3f} min is outside ±{b:g} min at the epoch: no plan is inside")
    v = math.sqrt(MU_EARTH / _real("a_m", a_m))
    n = max(1, int(math.ceil(hz / step - 1e-9)))
    h_s = np.full(n, hz / n)
    h = h_s / DAY
    k = k_s * DAY * MDEG  # min/day per mdeg
    r0 = k_s * DAY * bias0_rad  # min/day
    l2 = k_s * idot * DAY**2  # min/day²
    tau = np.concatenate(([0.0], np.cumsum(h)))
    tt = np.linspace(0.0, tau[-1], 4 * n + 1)
    free = ell0 + r0 * tt + 0.5 * l2 * tt**2
    inside = bool(np.all(np.abs(free) <= b))
    if inside:
        return OutOfPlaneBounds(PlanStatus.OPTIMAL, 0.0, 0.0, 0.0, 0.0, 0, step, True,
                                "the free parabola stays inside the band: no plane change is needed")
    lo = np.full(n, -b)
    hi = np.full(n, b)
    st_lo, x_lo = _solve(ell0, r0, l2, k, h, lo, hi)
    sag = abs(l2) * h**2 / 8.0  # bulge between grid points, on the curvature's side
    lo_t, hi_t = (lo, hi - sag) if l2 < 0 else (lo + sag, hi)
    st_up, x_up = _solve(ell0, r0, l2, k, h, lo_t, hi_t)
    status = _STATUS.get(st_lo, PlanStatus.NUMERICAL)
    if x_lo is None or status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        return OutOfPlaneBounds(status, math.nan, math.nan, math.nan, math.nan, 1, step, False,
                                f"lower-bound LP: {st_lo}")
    s_lo = max(0.0, float(np.sum(np.abs(x_lo))) * (1.0 - _LOWER_SLACK)) * MDEG
    if x_up is not None and _STATUS.get(st_up) in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        s_up = float(np.sum(np.abs(x_up))) * MDEG
        dv_up = float(np.sum(2.0 * v * np.sin(0.5 * np.abs(x_up) * MDEG)))
    else:
        s_up, dv_up = math.nan, math.nan
    dv_lo = 2.0 * v * math.sin(0.5 * min(s_lo, math.pi))
    return OutOfPlaneBounds(status, s_lo, s_up, dv_lo, dv_up, 1, step, False,
                            f"grid {step / DAY:g} days: Σ|Δi| ≥ {math.degrees(s_lo):.4f}° (ΔV ≥ {dv_lo:.3f} m/s); "
                            f"a feasible grid plan {math.degrees(s_up):.4f}° ({dv_up:.3f} m/s); ≥ 1 maneuver "
                            f"(the free LTDN leaves ±{b:g} min)")
