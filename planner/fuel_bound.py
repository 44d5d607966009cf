"""A proven minimum-fuel bound for a forecast: the least propellant *any* plan needs (lower bound) and a feasible
plan's propellant (upper bound), from one convex program on a grid of epochs solved with cvxpy.

Why it is a bound. The prediction model of ``planner.prediction`` is linear in the burns: a burn Δa_k at t_k adds
``γ Δa_k (t − t_k)`` to every later D(t), and a Δe_k adds ``R(ω̇ (t − t_k)) Δe_k`` to the later ``e − e_f``
(rotation about the frozen point). The two-burn cost ``c(Δa, Δe) = V max(|Δa|/2a, |Δe|/2)`` (Kuga Eqs 51/53,
``planner.two_burn``) is convex, positively homogeneous and depends on |Δe| only. Take any plan (any count, any
epochs) with that forecast and a grid ``τ_0 = t0 < τ_1 < … < τ_N = t0 + H``. Replace a burn at
``t ∈ [τ_i, τ_{i+1}]`` by two burns at the grid epochs, ``λ(Δa, R(ω̇(τ_i − t))Δe)`` at τ_i and
``(1 − λ)(Δa, R(ω̇(τ_{i+1} − t))Δe)`` at τ_{i+1}, with ``λ = (τ_{i+1} − t)/(τ_{i+1} − τ_i)``. Since
``λ τ_i + (1 − λ) τ_{i+1} = t``, the drift ``γ Δa (τ_j − t)`` and the rotated Δe at every grid point
τ_j ≥ τ_{i+1} are unchanged (D(τ_j) and the post-burn state at τ_j are the same), and by homogeneity the cost is
``λ c + (1 − λ) c = c``. So every plan that keeps the band at all times maps to a grid plan of equal cost that
keeps it at the grid points: the grid program with the band imposed at the grid points only is a relaxation,
and its optimum is a **lower bound** on the ΔV — hence, through the rocket equation, the propellant — of every
plan on that forecast. For nested grids the bound rises monotonically as the grid is refined (a fine-grid plan
splits onto the coarse grid the same way).

Upper bound. Between two grid epochs a grid plan coasts: D is the chord between its end values plus the sag
``−∫ G(t, s) D̈(s) ds`` (G ≥ 0 the Green's function of ``d²/dt²`` on the interval, ``∫ G = (t − τ_j)(τ_{j+1} − t)/2
≤ h²/8``). So ``D − chord ∈ [−h² max(D̈, 0)/8, h² max(−D̈, 0)/8]`` on the interval (the maxima over it: D̈ is
piecewise linear, so they are at the interval's ends or at forecast nodes inside). Tightening the band at each
grid point by the largest such bulge of its two intervals (the lower edge by the D̈ > 0 sag, the upper edge by
the D̈ < 0 one) makes every chord, hence every D(t), stay inside the band: the same program's optimum is a
feasible plan, an **upper bound**. The chord carries the drift rate exactly (burns sit on the grid), so no
separate Ḋ term is needed. The gap is O(h): both programs converge to the continuous optimum as the grid is
refined. The upper plan is checked independently on a dense grid with the numpy prediction (cvxpy practice:
feasibility is checked apart from the solver's claim). It is a witness for the bound, not an operator plan: it
keeps no minimum spacing between burns, no windows or budgets, and an interior-point solver spreads burns over
the optimal face (many small burns at neighbouring epochs).

Transcription: grid epochs ``τ_j`` (step ``grid_step_s``, last step shortened to end at T); burns at
``τ_0 … τ_{N−1}`` (a burn at T changes nothing inside the horizon); states ``D_j``, pre-burn ``Ḋ_j`` and, with an
e tolerance, pre-burn ``q_j = e_j − (0, e_f)``; recurrences
``Ḋ_{j+1} = Ḋ_j + γ Δa_j + I1(τ_{j+1}) − I1(τ_j)``, ``D_{j+1} = D_j + (Ḋ_j + γ Δa_j) h_j + E(τ_{j+1}, τ_j)`` (exact
integrals of the piecewise-linear D̈, ``planner.prediction.DdotProfile``) and ``q_{j+1} = R(ω̇ h_j)(q_j + Δe_j)``.
Sparse, O(N) rows.

Cost: ``Σ_j max(c_a |Δa_j|, c_e |Δe_j|)`` with ``c_a = V/2a``, ``c_e = V/2`` (a second-order cone per burn);
without an e tolerance Δe is dropped (it only adds cost), which leaves ``c_a Σ|Δa_j|``, a linear program.

Constraints: band ``[D_min + b⁻_j, D_max − b⁺_j]`` at τ_1 … τ_N (b = 0 for the lower bound; D_0 is given).
With an e tolerance the lower bound imposes ``|q_j + Δe_j| ≤ tol`` (post-burn) only at grid epochs from the first
one at which the free drift is outside the band: every plan must have burnt before, and its ``|e − e_f|`` is
constant between burns (pure rotation), so every later post-burn state of the plan — and of its grid image —
satisfies it. The upper plan imposes it at every grid epoch after its first permitted burn: from τ_0 if
``|e0 − e_f| ≤ tol``, else burns before the latest grid epoch at which the tightened free drift is still inside
the band are forbidden (the first burn is then at that epoch and must correct e).

Scaling: days, km, km/day, Δa in 10 m, e in 1e-5, ΔV in mm/s (as ``planner.nlp``).

Solver: Clarabel (interior point, SOCP; default) or OSQP (QP, only without an e tolerance: the cone needs
Clarabel) through cvxpy. The lower bound takes the solver's optimum less ``1e-6`` of it (100 times Clarabel's
relative duality-gap tolerance) so a converged interior-point value never overstates the true optimum; OSQP's
looser tolerances are reported as they are.

Statuses: cvxpy's status strings in the :class:`~planner.plan.PlanStatus` vocabulary (``optimal`` → optimal,
``optimal_inaccurate`` → degraded, ``infeasible*`` → infeasible, ``user_limit`` → limit, anything else or a
solver error → numerical); the upper bound is additionally ``numerical`` if the dense check finds the band
violated, and ``infeasible`` when the tightened band leaves no room (grid too coarse). Bad input raises
``models.errors.InputError``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import cvxpy as _cvxpy
import numpy as np
import numpy.typing as npt

from models.errors import InputError
from models.reference import ReferenceOrbit
from models.satellite import Satellite, propellant_for_dv
from models.versions import package_versions
from planner.plan import Maneuver, PlanStatus
from planner.prediction import DdotProfile, DriftState, NumpyOps, PredictionModel, excess
from planner.two_burn import two_burn

__all__ = ["FuelBound", "map_cvxpy_status", "propellant_bounds"]

FloatArray = npt.NDArray[np.float64]
cp: Any = _cvxpy  # cvxpy's atoms are lazy module attributes that mypy cannot see

# ---- scaling (as planner/nlp.py) ----
TD = 86400.0  # s per time unit (day)
DS = 1000.0  # m per drift unit (km)
VS = DS / TD  # m/s per drift-rate unit (km/day)
AS = 10.0  # m per Δa unit
ES = 1e-5  # eccentricity unit
SS = 1e-3  # m/s per cost unit (mm/s)

MIN_GRID_STEP_S = 600.0  # s
MAX_GRID_POINTS = 40_000  # grid epochs (a 10-year horizon at 3 h is 29 220)
LOWER_DEFLATION = 1e-6  # relative: the lower bound is the solver's optimum less this fraction
_BURN_FLOOR_MPS = 1e-7  # m/s: grid burns below this ΔV are left out of the upper schedule's count
_VERIFY_TOL_M = 0.5  # m, allowed band violation of the upper plan's dense check (plus 1e-4 of the band width)
_VERIFY_PER_STEP = 8  # dense check points per grid interval (plus the forecast nodes)

_CVXPY_STATUS: dict[str, PlanStatus] = {
    "optimal": PlanStatus.OPTIMAL,
    "optimal_inaccurate": PlanStatus.DEGRADED,
    "infeasible": PlanStatus.INFEASIBLE,
    "infeasible_inaccurate": PlanStatus.INFEASIBLE,
    "user_limit": PlanStatus.LIMIT,
    "unbounded": PlanStatus.NUMERICAL,
    "unbounded_inaccurate": PlanStatus.NUMERICAL,
}


def map_cvxpy_status(status: str | None) -> PlanStatus:
    """cvxpy's ``Problem.status`` in the plan vocabulary (unknown strings and ``None`` are numerical)."""
    return _CVXPY_STATUS.get(status or "", PlanStatus.NUMERICAL)


@dataclass(frozen=True)
class FuelBound:
    """Propellant bounds for one forecast and band (SI; ``None`` where a program found no solution).

    ``lower_kg``: no plan on this forecast keeps the band with less propellant (any count, any epochs).
    ``upper_kg``: the propellant of a verified feasible plan (``upper_maneuvers``, burns on the grid).
    ``gap_kg = upper − lower``, ``gap_fraction = upper/lower − 1`` (``None`` if lower is 0).
    ``status`` is the lower program's, ``upper_status`` the upper plan's (after the dense check).
    ``bulge_m``: the largest band tightening of the upper program; ``upper_max_violation_m`` its dense check.
    """

    lower_kg: float | None
    upper_kg: float | None
    lower_dv_mps: float | None
    upper_dv_mps: float | None
    status: PlanStatus
    upper_status: PlanStatus
    grid_step_s: float
    n_grid: int
    bulge_m: float
    solver: str
    solve_s: float
    upper_maneuvers: tuple[Maneuver, ...] = ()
    upper_max_violation_m: float | None = None
    message: str = ""
    provenance: dict[str, Any] | None = None

    @property
    def gap_kg(self) -> float | None:
        if self.lower_kg is None or self.upper_kg is None:
            return None
        return self.upper_kg - self.lower_kg

    @property
    def gap_fraction(self) -> float | None:
        if self.lower_kg is None or self.upper_kg is None or self.lower_kg <= 0.0:
            return None
        return self.upper_kg / self.lower_kg - 1.0

    def ratio_to_lower(self, propellant_kg: float) -> float | None:
        """``propellant_kg / lower_kg`` (how far a plan is from the proven minimum)."""
        if self.lower_kg is None or self.lower_kg <= 0.0:
            return None
        return float(propellant_kg) / self.lower_kg

    def to_dict(self) -> dict[str, Any]:
        return {
            "propellant_lower_bound_kg": self.lower_kg, "propellant_upper_bound_kg": self.upper_kg,
            "gap_kg": self.gap_kg, "gap_fraction": self.gap_fraction, "dv_lower_bound_mps": self.lower_dv_mps,
            "dv_upper_bound_mps": self.upper_dv_mps, "status": str(self.status), "upper_status": str(self.upper_status),
            "grid_step_s": self.grid_step_s, "n_grid": self.n_grid, "bulge_m": self.bulge_m, "solver": self.solver,
            "solve_s": self.solve_s, "upper_burns": len(self.upper_maneuvers),
            "upper_max_violation_m": self.upper_max_violation_m, "message": self.message,
        }


# --------------------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------------------
def _real(name: str, value: object, unit: str = "") -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InputError(f"{name} = {value!r} is not a real number; a finite real number is required")
    x = float(value)
    if not math.isfinite(x):
        raise InputError(f"{name} = {x!r} {unit} is not finite; a finite real number is required")
    return x


def _grid(t0: float, horizon: float, step: float) -> FloatArray:
    n = int(math.floor(horizon / step + 1e-9))
    tau = t0 + step * np.arange(n + 1, dtype=float)
    if t0 + horizon - tau[-1] > 1e-6 * step:
        tau = np.append(tau, t0 + horizon)
    else:
        tau[-1] = t0 + horizon
    return tau


def _ddot_extremes(profile: DdotProfile, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Max and min of the piecewise-linear D̈ on each grid interval (ends and forecast nodes inside)."""
    d_ends = profile.ddot(tau)
    hi = np.maximum(d_ends[:-1], d_ends[1:])
    lo = np.minimum(d_ends[:-1], d_ends[1:])
    nodes = profile.t_s
    inside = (nodes > tau[0]) & (nodes < tau[-1])
    if np.any(inside):
        tn = nodes[inside]
        dn = profile.ddot_mps2[inside]
        k = np.searchsorted(tau, tn, side="right") - 1
        np.maximum.at(hi, k, dn)
        np.minimum.at(lo, k, dn)
    return hi, lo


def _first_interval(d0: float, lo: float, hi: float, h: float, s_lo: float, s_hi: float) -> tuple[float, float]:
    """Tightenings (m) of the lower and upper edge at τ_1 that keep the first interval inside the band.

    D0 is known, so only the right end is a variable: with ``s = max D̈⁺`` on ``[τ_0, τ_1]``,
    ``D(τ_0 + u) ≥ D0 + (D1 − D0) u/h − s u (h − u)/2`` and that is ``≥ D_min`` for all ``u ∈ [0, h]`` iff
    ``D1 ≥ sup_u [D0 − h δ/u + s h (h − u)/2]`` (δ = D0 − D_min ≥ 0). The supremum is at ``u* = sqrt(2δ/s)``:
    ``D0 + s h²/2 − h sqrt(2 s δ)`` when ``u* < h``, else ``D_min`` (no tightening). The upper edge is the mirror
    image with ``max D̈⁻``. At ``δ = s h²/8`` this equals the generic tightening ``s h²/8``; closer to the edge it
    asks for more (at the edge itself, ``s h²/2``: the arc must leave it fast enough), farther away less.
    """
    def tightening(delta: float, s: float) -> float:  # D1 − edge ≥ δ + s h²/2 − h sqrt(2 s δ) when u* < h
        if s <= 0.0 or delta >= 0.5 * s * h * h:
            return 0.0
        return max(0.0, delta + 0.5 * s * h * h - h * math.sqrt(2.0 * s * delta))

    return tightening(d0 - lo, s_lo), tightening(hi - d0, s_hi)


# --------------------------------------------------------------------------------------------------
# the program
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Grid:
    tau: FloatArray
    h: FloatArray  # s
    dv_free: FloatArray  # Ḋ increment of the free drift over each interval, m/s
    e_free: FloatArray  # E(τ_{j+1}, τ_j), m
    cos_w: FloatArray
    sin_w: FloatArray
    bulge_lo: FloatArray  # at τ_0..τ_N, m (tightening of the lower edge)
    bulge_hi: FloatArray


@dataclass(frozen=True)
class _Solved:
    status: PlanStatus
    raw_status: str
    dv_mps: float | None
    da_m: FloatArray | None
    dex: FloatArray | None
    dey: FloatArray | None
    solve_s: float


def _solve(model: PredictionModel, x0: DriftState, g: _Grid, lo: float, hi: float, tightened: bool,
           e_tol: float | None, e_from: int, first_burn: int, solver: str) -> _Solved:
    n = g.tau.size - 1  # intervals = burn epochs
    gain_c = model.gain_per_s * AS / VS  # km/day per Δa unit
    h_d = g.h / TD
    da = cp.Variable(n)
    d = cp.Variable(n + 1)
    v = cp.Variable(n + 1)
    cons: list[Any] = [d[0] == x0.d_m / DS, v[0] == x0.d_dot_mps / VS]
    v_post = v[:-1] + gain_c * da
    cons += [v[1:] == v_post + g.dv_free / VS, d[1:] == d[:-1] + cp.multiply(h_d, v_post) + g.e_free / DS]
    b_lo = g.bulge_lo[1:] if tightened else np.zeros(n)
    b_hi = g.bulge_hi[1:] if tightened else np.zeros(n)
    cons += [d[1:] >= (lo + b_lo) / DS, d[1:] <= (hi - b_hi) / DS]
    if first_burn > 0:
        cons.append(da[:first_burn] == 0.0)
    c_a = model.v_mps / (2.0 * model.a_m) * AS / SS  # mm/s per Δa unit
    dex = dey = None
    if e_tol is None:
        cost = c_a * cp.sum(cp.abs(da))
    else:
        c_e = 0.5 * model.v_mps * ES / SS  # mm/s per Δe unit
        dex, dey = cp.Variable(n), cp.Variable(n)
        qx, qy = cp.Variable(n + 1), cp.Variable(n + 1)
        cons += [qx[0] == x0.ex / ES, qy[0] == (x0.ey - model.ey_frozen) / ES]
        px, py = qx[:-1] + dex, qy[:-1] + dey
        cons += [qx[1:] == cp.multiply(g.cos_w, px) - cp.multiply(g.sin_w, py),
                 qy[1:] == cp.multiply(g.sin_w, px) + cp.multiply(g.cos_w, py)]
        if first_burn > 0:
            cons += [dex[:first_burn] == 0.0, dey[:first_burn] == 0.0]
        tol = e_tol / ES
        if e_from < n:
            cons.append(cp.norm(cp.vstack([px[e_from:], py[e_from:]]), 2, axis=0) <= tol)
        if e_from <= n:  # the final state (no burn at T)
            cons.append(cp.norm(cp.hstack([qx[n], qy[n]]), 2) <= tol)
        cost = cp.sum(cp.maximum(c_a * cp.abs(da), c_e * cp.norm(cp.vstack([dex, dey]), 2, axis=0)))
    prob = cp.Problem(cp.Minimize(cost), cons)
    t_start = time.perf_counter()
    try:
        if solver == "CLARABEL":
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, max_iter=200)
        else:
            prob.solve(solver=cp.OSQP, eps_abs=1e-7, eps_rel=1e-7, max_iter=200_000, polishing=True)
        raw = str(prob.status)
    except cp.error.SolverError as exc:
        raw = f"solver error: {exc}"
    solve_s = time.perf_counter() - t_start
    status = map_cvxpy_status(raw)
    if status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) or prob.value is None or da.value is None:
        return _Solved(status if status != PlanStatus.OPTIMAL else PlanStatus.NUMERICAL, raw, None, None, None, None,
                       solve_s)
    da_m = np.asarray(da.value, dtype=float) * AS
    ex_v = np.zeros(n) if dex is None else np.asarray(dex.value, dtype=float) * ES
    ey_v = np.zeros(n) if dey is None else np.asarray(dey.value, dtype=float) * ES
    return _Solved(status, raw, float(prob.value) * SS, da_m, ex_v, ey_v, solve_s)


def _verify(model: PredictionModel, x0: DriftState, tau: FloatArray, burns: Sequence[Maneuver], lo: float,
            hi: float) -> float:
    """Largest excursion (m) of the predicted D outside [lo, hi] on a dense grid (0 inside)."""
    dense = np.linspace(tau[:-1], tau[1:], _VERIFY_PER_STEP + 1, endpoint=False, axis=1).ravel()
    nodes = model.ddot.t_s[(model.ddot.t_s > tau[0]) & (model.ddot.t_s < tau[-1])]
    t = np.union1d(np.append(dense, tau[-1]), nodes)
    d = model.predict(x0, burns, t).d_m
    return float(max(0.0, np.max(d - hi), np.max(lo - d)))


def _propellant(satellite: Satellite | None, dv_mps: float | None) -> float | None:
    if dv_mps is None:
        return None
    if satellite is None:
        return math.nan
    return propellant_for_dv(satellite.mass_kg, dv_mps, satellite.isp_s)


def _versions() -> dict[str, str]:
    return package_versions("cvxpy", "clarabel", "osqp", "numpy")


def propellant_bounds(ref: ReferenceOrbit, t_grid_s: npt.ArrayLike, ddot_mps2: npt.ArrayLike, d0_m: float,
                      d_dot0_mps: float, band_m: tuple[float, float], horizon_s: float, *, satellite: Satellite,
                      e0: tuple[float, float] | None = None, e_tolerance: float | None = None,
                      grid_step_s: float = 6 * 3600.0, t0_s: float = 0.0,
                      solver: Literal["CLARABEL", "OSQP"] = "CLARABEL", gain_per_s: float | None = None) -> FuelBound:
    """Lower and upper bounds on the propellant of keeping D in ``band_m = (D_min, D_max)`` over
    ``[t0_s, t0_s + horizon_s]`` on the forecast ``(t_grid_s, ddot_mps2)`` (module docstring).

    Arguments as :func:`planner.nlp.plan_optimal`: ``d0_m``, ``d_dot0_mps`` the drift and its rate at ``t0_s``;
    ``e0 = (e_x, e_y)`` the mean eccentricity vector (default the reference's frozen one); ``e_tolerance`` bounds
    ``|e − e_frozen|`` after every burn (``None``: unconstrained, as ``PlanOptions.e_tolerance``). ΔV is Kuga's
    two-burn optimum with the reference's V and a; propellant the rocket equation at ``satellite.mass_kg``, exact
    for any split into burns (as ``plan_optimal``'s burn-by-burn mass). ``grid_step_s`` is the epoch grid of the
    program (not the forecast's); the gap between the bounds shrinks as it is refined.
    """
    t_start = time.perf_counter()
    if not isinstance(satellite, Satellite):
        raise InputError(f"satellite = {satellite!r} is not a models.satellite.Satellite (mass and Isp are needed)")
    try:
        lo_in, hi_in = band_m
    except (TypeError, ValueError) as exc:
        raise InputError(f"band_m = {band_m!r} is not a (d_min_m, d_max_m) pair") from exc
    lo, hi = _real("band_m[0]", lo_in, "m"), _real("band_m[1]", hi_in, "m")
    if not (-1e6 <= lo and lo + 1.0 <= hi <= 1e6):
        raise InputError(f"band_m = ({lo!r}, {hi!r}) m is outside the allowed range: -1e6 <= d_min_m, "
                         "d_min_m + 1 <= d_max_m <= 1e6 m")
    h = _real("horizon_s", horizon_s, "s")
    step = _real("grid_step_s", grid_step_s, "s")
    if not (h > 0.0):
        raise InputError(f"horizon_s = {h!r} s is outside the allowed range (0, inf) s")
    if not (MIN_GRID_STEP_S <= step <= h):
        raise InputError(f"grid_step_s = {step!r} s is outside the allowed range [{MIN_GRID_STEP_S:g}, {h!r}] s "
                         "(at most the horizon)")
    if h / step > MAX_GRID_POINTS:
        raise InputError(f"grid_step_s = {step!r} s gives {h / step:.0f} grid epochs over horizon_s = {h!r} s: "
                         f"outside the allowed range 1..{MAX_GRID_POINTS} (use a coarser grid)")
    if solver not in ("CLARABEL", "OSQP"):
        raise InputError(f"solver = {solver!r} is outside the allowed values 'CLARABEL', 'OSQP'")
    if e_tolerance is not None:
        tol = _real("e_tolerance", e_tolerance)
        if not (0.0 < tol < 0.1):
            raise InputError(f"e_tolerance = {tol!r} is outside the allowed range (0, 0.1)")
        if solver == "OSQP":
            raise InputError("solver = 'OSQP' with e_tolerance: the eccentricity cost is a second-order cone, "
                             "which OSQP (a QP solver) cannot take; use solver = 'CLARABEL'")
    t0 = _real("t0_s", t0_s, "s")
    profile = DdotProfile(np.asarray(t_grid_s, dtype=float), np.asarray(ddot_mps2, dtype=float), source="forecast")
    model = PredictionModel.from_reference(ref, profile)
    if gain_per_s is not None:  # the planner's dḊ/dΔa (e.g. the mean-element model's), as plan_optimal takes it
        model = dataclasses.replace(model, gain_per_s=float(gain_per_s))
    if e0 is None:
        ex0, ey0 = float(ref.ex), float(ref.ey)
    else:
        try:
            ex_in, ey_in = e0
        except (TypeError, ValueError) as exc:
            raise InputError(f"e0 = {e0!r} is not an (e_x, e_y) pair") from exc
        ex0, ey0 = _real("e0[0]", ex_in), _real("e0[1]", ey_in)
    x0 = DriftState(t0, d0_m, d_dot0_mps, ex0, ey0)
    profile.check_times("horizon [t0_s, t0_s + horizon_s]", [t0, t0 + h])

    tau = _grid(t0, h, step)
    ops = NumpyOps(profile)
    i1 = np.asarray(ops.i1(tau))
    hs = np.diff(tau)
    e_free = np.asarray(excess(ops, tau[:-1], tau[1:]))
    dd_hi, dd_lo = _ddot_extremes(profile, tau)
    n_int = tau.size - 1
    sag_lo = np.maximum(dd_hi, 0.0) * hs ** 2 / 8.0  # D below the chord (D̈ > 0)
    sag_hi = np.maximum(-dd_lo, 0.0) * hs ** 2 / 8.0  # D above the chord (D̈ < 0)
    pad = np.zeros(1)
    b_lo = np.maximum(np.concatenate((pad, sag_lo)), np.concatenate((sag_lo, pad)))
    b_hi = np.maximum(np.concatenate((pad, sag_hi)), np.concatenate((sag_hi, pad)))
    # the first interval starts from the known D0, not from a tightened grid value (_first_interval)
    b_lo[0] = b_hi[0] = 0.0
    first_lo, first_hi = _first_interval(float(d0_m), lo, hi, float(hs[0]), float(max(dd_hi[0], 0.0)),
                                         float(max(-dd_lo[0], 0.0)))
    b_lo[1] = max(sag_lo[1] if n_int > 1 else 0.0, first_lo)
    b_hi[1] = max(sag_hi[1] if n_int > 1 else 0.0, first_hi)
    w = model.argp_rate_rad_s * hs
    g = _Grid(tau, hs, np.diff(i1), e_free, np.cos(w), np.sin(w), b_lo, b_hi)
    bulge = float(max(np.max(b_lo), np.max(b_hi)))
    n = tau.size - 1
    prov = {"versions": _versions(), "forecast": {"ddot_samples": int(profile.t_s.size),
                                                  "ddot_range_mps2": [profile.min_ddot_mps2, profile.max_ddot_mps2]}}

    # free drift at the grid points: where it first leaves the band (exact and tightened)
    free = model.predict(x0, [], tau).d_m
    outside = (free < lo) | (free > hi)
    outside_t = (free < lo + b_lo) | (free > hi - b_hi)
    if not (lo <= x0.d_m <= hi):
        msg = f"d0_m = {x0.d_m!r} m is outside the band [{lo!r}, {hi!r}] m: no plan can hold it"
        return FuelBound(None, None, None, None, PlanStatus.INFEASIBLE, PlanStatus.INFEASIBLE, step, tau.size, bulge,
                         solver, time.perf_counter() - t_start, message=msg, provenance=prov)
    q0 = math.hypot(x0.ex, x0.ey - model.ey_frozen)
    msgs: list[str] = []
    # ---- lower bound ----
    if not np.any(outside):
        low = _Solved(PlanStatus.OPTIMAL, "free drift inside the band at every grid point", 0.0, np.zeros(n),
                      np.zeros(n), np.zeros(n), 0.0)
    else:
        e_from = int(np.argmax(outside))  # the first grid point where the free drift is out: a burn came before
        low = _solve(model, x0, g, lo, hi, False, e_tolerance, e_from, 0, solver)
    lower_dv = None if low.dv_mps is None else max(0.0, low.dv_mps * (1.0 - LOWER_DEFLATION))
    msgs.append(f"lower: {low.raw_status}")
    # ---- upper bound ----
    upper_dv: float | None = None
    mans: tuple[Maneuver, ...] = ()
    viol: float | None = None
    if not np.any(outside_t):
        up = _Solved(PlanStatus.OPTIMAL, "tightened free drift inside the band", 0.0, np.zeros(n), np.zeros(n),
                     np.zeros(n), 0.0)
    else:
        first = 0
        if e_tolerance is not None and q0 > e_tolerance:
            first = max(0, int(np.argmax(outside_t)) - 1)  # latest epoch the tightened free drift is still inside
        up = _solve(model, x0, g, lo, hi, True, e_tolerance, first, first, solver)
    msgs.append(f"upper: {up.raw_status}")
    up_status = up.status
    if up.da_m is not None and up.dex is not None and up.dey is not None:
        keep = []
        for j in range(n):
            tb = two_burn(float(up.da_m[j]), float(up.dex[j]), float(up.dey[j]), model.a_m, model.v_mps)
            if tb.total_dv_mps > 0.0:
                keep.append((j, tb))
        mass = satellite.mass_kg
        out: list[Maneuver] = []
        dv_sum = 0.0
        for j, tb in keep:
            prop = propellant_for_dv(mass, tb.total_dv_mps, satellite.isp_s)
            mass -= prop
            dv_sum += tb.total_dv_mps
            out.append(Maneuver(float(tau[j]), tb.delta_a_m, tb.delta_ex, tb.delta_ey, tb.dv1_mps, tb.dv2_mps,
                                tb.u1_rad, tb.u2_rad, prop, "fuel upper bound: grid burn"))
        viol = _verify(model, x0, tau, out, lo, hi)
        e_ok = True
        if e_tolerance is not None and out:
            post = model.predict(x0, out, [t0 + h]).ex[0], model.predict(x0, out, [t0 + h]).ey[0]
            e_ok = math.hypot(post[0], post[1] - model.ey_frozen) <= e_tolerance * (1.0 + 1e-6)
        if viol > _VERIFY_TOL_M + 1e-4 * (hi - lo) or not e_ok:
            up_status = PlanStatus.NUMERICAL
            msgs.append(f"upper plan fails the dense check (band violation {viol:.3g} m, e ok {e_ok})")
        else:
            upper_dv = dv_sum
            significant = sum(1 for m in out if m.total_dv_mps >= _BURN_FLOOR_MPS)
            mans = tuple(out)
            msgs.append(f"upper plan: {significant} grid burns >= {_BURN_FLOOR_MPS:g} m/s, dense check "
                        f"{viol:.3g} m outside")
    lower_kg = _propellant(satellite, lower_dv)
    upper_kg = _propellant(satellite, upper_dv)
    if lower_kg is not None and upper_kg is not None and upper_kg < lower_kg:
        # cannot happen for exact solutions (the upper program is a restriction of the lower one)
        msgs.append("upper < lower: solver tolerances exceed the gap")
    return FuelBound(lower_kg, upper_kg, lower_dv, upper_dv, low.status, up_status, step, tau.size, bulge, solver,
                     time.perf_counter() - t_start, mans, viol, "; ".join(msgs), prov)
