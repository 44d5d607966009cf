"""The optimal planner: CasADi + IPOPT over the horizon, warm-started by the window greedy
(``planner.greedy``, ``planner.milp``), with the count fixed at the greedy's (or the MILP's) minimum.

Transcription ("free arc durations with exact arc evaluation"): the decision variables per maneuver k are
its epoch t_k (continuous, bounded to the allowed window it was assigned to), Δa_k, Δe_{x,k}, Δe_{y,k},
the two-burn cost slack s_k and the pre-burn state (D, Ḋ, e_x − 0, e_y − e_f) at t_k (multiple shooting:
one state per node, continuity constraints between nodes). Inside each arc the prediction model of
``planner.prediction`` is evaluated in closed form (exact integrals of the piecewise-linear D̈ from node
tables, ``planner.prediction.CasadiOps``), so the arcs need no integration grid. The dead-band is imposed
*exactly* along every arc using convexity (D̈ ≥ 0): the upper bound on a convex arc only binds at its
ends, and the lower bound at the arc's minimum, which is a decision variable t_m with ``d/dt(D − m)(t_m) = 0``,
``t_k ≤ t_m ≤ t_{k+1}`` and ``D(t_m) − m ≥ D_min`` ("interior" arcs), or at an end node (arcs whose
envelope is monotone: ``Ḋ⁺ − ṁ ≥ 0`` "increasing", or ``≤ 0`` at the end "decreasing"). The kinds come
from the warm start and only change bounds, so one NLP structure (and its IPOPT solver object) per count is
built and cached (:class:`SolverCache`, keyed by everything the structure embeds: the count, the sampled arcs,
the D̈ grid's node count and step, the e rotation, a, V, the solver options). The D̈ node tables, the grid
start, the gain dḊ/dΔa and max |D̈| are parameters, so a new forecast on a grid of the same size and step (a
receding horizon's re-plan) or a learnt gain reuses the solver. By default (``fixed_tables``) the tables are
read through a parametric linear interpolant over the node index (SX arc functions on a uniform grid); with
``fixed_tables=False`` they are gathered with a symbolic index (MX, slower derivatives).

Cost (Kuga Eqs 51/53): ``Σ V·max(|Δa_k|/2a, |Δe_k|/2)`` through the smooth epigraph
``s_k ≥ ±V Δa_k/2a``, ``s_k ≥ (V/2)(sqrt(|Δe_k|² + η²) − η)`` (a smooth second-order cone, η = 1e-8),
``s_k ≥ 0`` — no ``max``/``abs`` reaches IPOPT.
Constraints: band (with robust margins ``m(τ)`` of ``planner.prediction.Margins``), ``|e − e_f| ≤ tol``
after each burn, ``Σ s_k ≤ budget``, ``s_k ≤ per-burn limit``, spacing ``t_{k+1} − t_k ≥ 24 h``, epochs
inside allowed windows (blackouts removed). Scaling: days, km, km/day, Δa in 10 m, e in 1e-5, ΔV in mm/s.

Solver: IPOPT with L-BFGS Hessian approximation first (fast to build, robust on this problem) and the
exact Hessian as a retry (directly from ``PlanOptions.exact_hessian_min_count`` burns on when some arcs are
non-convex, D̈ < 0; an exact-Hessian solve chosen that way that does not converge is retried with L-BFGS); the arc
functions are SX graphs on uniform D̈ grids (MX otherwise) mapped over the arcs; the warm start is
feasible, so ``mu_init`` is small and bounds are not pushed.
Without an e tolerance Δe is fixed at the warm start's (towards the frozen point, free inside the two-burn
cone |Δe| ≤ |Δa|/a): left free it only adds flat directions that stall IPOPT. A small secondary objective
(ρ Σ s², a pull of e towards the frozen point) makes the optimum unique.

Statuses come from IPOPT's ``stats()['return_status']`` (never ``unified_return_status``), and every
claimed solution is re-checked numerically on a fine grid by the numpy prediction (cvxpy practice:
feasibility is checked independently of the solver's claim). A solve that does not converge but whose
last iterate (or the warm start) passes that check is returned as ``degraded``. An infeasible request
triggers an elastic phase-1 (resources elastic with the band hard, then the band elastic too) that names
the binding constraint, its epoch and the shortfall in physical units.

D̈ < 0 somewhere (luni-solar terms at low solar activity): arcs are no longer convex, so interior sample
points bound D as well and the count lower bound is flagged unproven.

Size (~1230 lines): one transcription, kept in one module on purpose. The NLP structure and its cache
(``_Layout``, ``_build``, ``SolverCache``), the warm start and bounds (``_x0_vector``, ``_params``, ``_bounds``)
and the solve with its retries, phase 1 and independent re-check (``solve_problem``) all index the same private
decision-vector layout (``_Layout``); split apart, that layout and ``_Built`` would become a cross-module
interface that only this planner uses. If it grows, the seam is the structure and cache (the "NLP structure"
section) into a module of their own. Sections: scaling and options, the NLP structure, warm starts, solving,
the top-level request.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import casadi as ca
import numpy as np
import numpy.typing as npt

from models.constants import G0
from models.errors import InputError
from models.reference import ReferenceOrbit
from models.satellite import Satellite, propellant_for_dv
from models.versions import package_versions
from planner.bounds import LowerBound, count_lower_bound
from planner.greedy import GreedyResult, greedy_plan
from planner.milp import milp_plan
from planner.plan import Infeasibility, Maneuver, Plan, PlanStatus
from planner.prediction import (
    ArcState,
    CasadiOps,
    ControlProblem,
    DdotProfile,
    DriftState,
    Margins,
    MemoOps,
    NumpyOps,
    PredictionModel,
    arc_end,
    excess,
    propagate_nodes,
)
from planner.two_burn import two_burn

__all__ = ["PlanOptions", "SolverCache", "Verification", "WarmStart", "map_ipopt_status", "plan_optimal",
           "solve_problem", "verify_schedule"]

FloatArray = npt.NDArray[np.float64]
Vec = Sequence[float] | FloatArray

# ---- scaling (explicit: rockit / do-mpc practice) ---------------------------------------------------
TD = 86400.0  # s per time unit (day)
DS = 1000.0  # m per drift unit (km)
VS = DS / TD  # m/s per drift-rate unit (km/day)
AS = 10.0  # m per Δa unit
ES = 1e-5  # eccentricity unit
SS = 1e-3  # m/s per cost unit (mm/s)
_BIG = 1e19  # IPOPT's infinity
MAX_DELTA_A_M = 5000.0  # m, bound on a single Δa in the NLP
_ETA = 1e-3  # Δe units (1e-5): smoothing of the eccentricity cone
E_TRACK_WEIGHT = 1e-2  # (mm/s) per (1e-5)² of |e − e_frozen|² after a burn: secondary objective
_VERIFY_TOL_M = 0.5  # m, allowed band violation in the independent check (plus 1e-4 of the band width)

# IPOPT return_status -> one status vocabulary (DESIGN.md; Ipopt's ApplicationReturnStatus names)
_IPOPT_STATUS: dict[str, PlanStatus] = {
    "Solve_Succeeded": PlanStatus.OPTIMAL,
    "Solved_To_Acceptable_Level": PlanStatus.DEGRADED,
    "Feasible_Point_Found": PlanStatus.DEGRADED,
    "Infeasible_Problem_Detected": PlanStatus.INFEASIBLE,
    "Maximum_Iterations_Exceeded": PlanStatus.LIMIT,
    "Maximum_CpuTime_Exceeded": PlanStatus.LIMIT,
    "Maximum_WallTime_Exceeded": PlanStatus.LIMIT,
    "User_Requested_Stop": PlanStatus.LIMIT,
    "Search_Direction_Becomes_Too_Small": PlanStatus.NUMERICAL,
    "Diverging_Iterates": PlanStatus.NUMERICAL,
    "Restoration_Failed": PlanStatus.NUMERICAL,
    "Error_In_Step_Computation": PlanStatus.NUMERICAL,
    "Invalid_Number_Detected": PlanStatus.NUMERICAL,
    "Internal_Error": PlanStatus.NUMERICAL,
    "Insufficient_Memory": PlanStatus.NUMERICAL,
    "Unrecoverable_Exception": PlanStatus.NUMERICAL,
    "NonIpopt_Exception_Thrown": PlanStatus.NUMERICAL,
    "Not_Enough_Degrees_Of_Freedom": PlanStatus.INVALID_INPUT,
    "Invalid_Problem_Definition": PlanStatus.INVALID_INPUT,
    "Invalid_Option": PlanStatus.INVALID_INPUT,
}


def map_ipopt_status(return_status: str) -> PlanStatus:
    """IPOPT's ``stats()['return_status']`` in the plan vocabulary (unknown strings are numerical)."""
    return _IPOPT_STATUS.get(return_status, PlanStatus.NUMERICAL)


# --------------------------------------------------------------------------------------------------
# options
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlanOptions:
    """Everything optional of a planning request (SI; times in s since the plan epoch).

    ``strategy``: ``'nlp'`` (window greedy count, NLP refinement) or ``'milp'`` (HiGHS grid count,
    NLP refinement). ``propellant_budget_kg`` is converted to ΔV with the rocket equation at the
    initial mass (exact for any split into burns); the smaller of the two budgets applies.
    ``n_starts`` deterministic warm starts (the greedy, then greedy plans on slightly narrower bands
    with the same count).

    Solver knobs: ``hessian`` (``'limited-memory'`` L-BFGS first, retried with the exact Hessian when it
    fails, and the exact Hessian directly from ``exact_hessian_min_count`` burns on if D'' < 0 somewhere (then
    retried with L-BFGS when it fails); ``'exact'`` only);
    ``regularization`` ρ of the secondary objective ρ Σ(s² + (c_a Δa)²)/s_ref that
    removes the flat directions of the min-ΔV problem (the horizon ΔV only depends on the final drift rate);
    ``terminal``: ``'free'`` (minimise the ΔV spent inside the horizon, the literal request) or
    ``'drift_rate'`` (add the Δa still owed for Ḋ(T), Ḋ(T)/|γ|, so nothing is gained by leaving the track
    at the top of the band at T — the receding-horizon setting); ``first_burn_late_weight`` rewards a late
    first burn (mm/s per day; MPC: coast as long as possible); ``samples_per_arc`` interior band checks per
    arc, used only when D'' < 0 somewhere (non-convex arcs); ``fixed_tables``: D'' tables read through a
    parametric interpolant (SX arc functions on a uniform grid, fast) instead of gathered (MX, slower
    derivatives); either way they are parameters of one structure per grid size and step.
    """

    strategy: Literal["nlp", "milp"] = "nlp"
    dv_budget_mps: float | None = None
    propellant_budget_kg: float | None = None
    max_dv_per_burn_mps: float | None = None
    min_spacing_s: float = 86400.0
    earliest_burn_s: float | None = None
    windows: Sequence[tuple[float, float]] | None = None
    blackouts: Sequence[tuple[float, float]] = ()
    margins: Margins = field(default_factory=Margins)
    e_tolerance: float | None = None
    n_starts: int = 2
    max_iter: int = 500
    time_limit_s: float = 60.0
    tol: float = 1e-8
    milp_grid_step_s: float = 6 * 3600.0
    milp_time_limit_s: float = 30.0
    verify_step_s: float | None = None
    fixed_tables: bool = True
    hessian: Literal["limited-memory", "exact"] = "limited-memory"
    # from this count on 'limited-memory' starts with the exact Hessian: L-BFGS ran out of its 150 iterations on
    # every measured plan with >= 100 burns and non-convex arcs (2-5 years at ±100/±300 m; the retry then
    # rebuilt and re-solved), while the 1-year plans (10-70 burns) converge as fast or faster with it. Only with
    # non-convex arcs (D'' < 0): on convex ones (solar maximum, ±100 m, 114-147 burns a year) the exact Hessian is
    # strongly indefinite, IPOPT's inertia correction (lg rg 3.5-4.9) shrinks every step and 500 iterations end in
    # Maximum_Iterations_Exceeded (CelesTrak 1991: 21 s, degraded), where L-BFGS converges in 40 (1.3 s)
    exact_hessian_min_count: int = 100
    regularization: float = 1e-3
    first_burn_late_weight: float = 0.0
    terminal: Literal["free", "drift_rate"] = "free"
    samples_per_arc: int = 16
    # IPOPT's barrier update. 'monotone' (Fiacco-McCormick) is the receding horizon's (planner.mpc): its re-plans
    # start from a feasible greedy close to the optimum, where the adaptive rule's extra quality-function solves
    # cost more than they save (moderate ±100 m, 45 days, seed 1: 1632 -> 1087 iterations over 48 solves, 4.8 ->
    # 3.1 s CPU, the same 11 burns)
    mu_strategy: Literal["adaptive", "monotone"] = "adaptive"

    def __post_init__(self) -> None:
        if self.strategy not in ("nlp", "milp"):
            raise InputError(f"options.strategy = {self.strategy!r} is outside the allowed values 'nlp', 'milp'")
        if not (isinstance(self.n_starts, int) and 1 <= self.n_starts <= 8):
            raise InputError(f"options.n_starts = {self.n_starts!r} is outside the allowed range 1..8")
        if not (isinstance(self.max_iter, int) and 1 <= self.max_iter <= 100000):
            raise InputError(f"options.max_iter = {self.max_iter!r} is outside the allowed range 1..100000")
        if not (math.isfinite(self.time_limit_s) and 0.0 < self.time_limit_s <= 3600.0):
            raise InputError(f"options.time_limit_s = {self.time_limit_s!r} s is outside the allowed range (0, 3600] s")
        if not (math.isfinite(self.tol) and 1e-12 <= self.tol <= 1e-2):
            raise InputError(f"options.tol = {self.tol!r} is outside the allowed range [1e-12, 1e-2]")
        if self.mu_strategy not in ("adaptive", "monotone"):
            raise InputError(f"options.mu_strategy = {self.mu_strategy!r} is outside the allowed values "
                             "'adaptive', 'monotone'")
        if self.hessian not in ("limited-memory", "exact"):
            raise InputError(f"options.hessian = {self.hessian!r} is outside the allowed values "
                             "'limited-memory', 'exact'")
        if self.terminal not in ("free", "drift_rate"):
            raise InputError(f"options.terminal = {self.terminal!r} is outside the allowed values 'free', 'drift_rate'")
        for name, lo, hi in (("regularization", 0.0, 1.0), ("first_burn_late_weight", 0.0, 1e3),
                             ("milp_grid_step_s", 60.0, 432000.0), ("milp_time_limit_s", 0.01, 3600.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                raise InputError(f"options.{name} = {v!r} is outside the allowed range [{lo:g}, {hi:g}]")
        if not (isinstance(self.exact_hessian_min_count, int) and 0 <= self.exact_hessian_min_count <= 100000):
            raise InputError(f"options.exact_hessian_min_count = {self.exact_hessian_min_count!r} is outside the "
                             "allowed range 0..100000")
        if not (isinstance(self.samples_per_arc, int) and 0 <= self.samples_per_arc <= 100):
            raise InputError(f"options.samples_per_arc = {self.samples_per_arc!r} is outside the allowed range 0..100")
        if self.propellant_budget_kg is not None and not (
                math.isfinite(self.propellant_budget_kg) and self.propellant_budget_kg > 0.0):
            raise InputError(f"options.propellant_budget_kg = {self.propellant_budget_kg!r} kg is outside the "
                             "allowed range (0, mass) kg")


# --------------------------------------------------------------------------------------------------
# the NLP structure (one per count and spline grid), cached
# --------------------------------------------------------------------------------------------------
@dataclass
class _Layout:
    K: int
    n_x: int
    tb: slice
    da: slice
    dex: slice
    dey: slice
    s: slice
    D: slice  # K + 1 nodes (pre-burn, last = horizon end)
    V: slice
    qx: slice
    qy: slice
    tm: slice  # K + 1 arcs
    z: slice  # K + 1 band slacks (km)
    zb: slice  # 1 budget slack (mm/s)
    zc: slice  # K per-burn slacks (mm/s)
    ze: slice  # K eccentricity slacks (1e-10)
    g: dict[str, slice]
    n_g: int
    n_tab: int
    sampled: tuple[int, ...] = ()
    node_major: bool = True  # the table parameters node by node (parametric interpolant), else row by row


@dataclass
class _Built:
    solver: Any
    layout: _Layout
    build_s: float


class SolverCache:
    """NLP structures (with their solver objects) by (count, sampled arcs, model constants: the D̈ grid's size
    and step, ω̇, e_y frozen, a, V; solver options); reuse across calls that share them (re-plans, benchmarks,
    repeated requests). D̈ values, grid start and γ are parameters of the structure.
    Explicit object, no module state. Solvers are not thread-safe (MUMPS): one cache per process."""

    def __init__(self, max_entries: int = 32) -> None:
        self._store: dict[tuple[Any, ...], _Built] = {}
        self.max_entries = max_entries
        self.hits = 0
        self.misses = 0

    def get(self, key: tuple[Any, ...]) -> _Built | None:
        b = self._store.get(key)
        if b is not None:
            self.hits += 1
        return b

    def put(self, key: tuple[Any, ...], built: _Built) -> None:
        self.misses += 1
        if len(self._store) >= self.max_entries:
            self._store.pop(next(iter(self._store)))
        self._store[key] = built


def _model_key(model: PredictionModel, options: PlanOptions) -> tuple[Any, ...]:
    """Everything ``_build`` embeds as a constant: the model's scalars (the e rotation, a, V) and the D̈ grid —
    on a uniform grid only its node count and step (its start is a parameter), else its times. The D̈ values,
    the grid start, the gain dḊ/dΔa and max |D̈| are parameters: a new forecast or a learnt gain reuses the
    structure and its solver (the receding horizon's re-plans)."""
    tab = model.ddot.tables
    if model.ddot.uniform:
        grid: tuple[Any, ...] = ("uniform", int(tab.shape[1]), float(tab[0][1] - tab[0][0]))
    else:
        grid = ("grid", hashlib.sha1(tab[0].tobytes()).hexdigest())
    return (grid, model.argp_rate_rad_s, model.ey_frozen, model.a_m, model.v_mps)


def _ipopt_opts(options: PlanOptions) -> dict[str, Any]:
    return {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.tol": options.tol,
        "ipopt.acceptable_tol": 1e-5,
        "ipopt.acceptable_iter": 10,
        # L-BFGS gets a shorter leash: on failure the exact-Hessian solver takes over (solve_problem)
        "ipopt.max_iter": options.max_iter if options.hessian == "exact" else min(options.max_iter, 150),
        "ipopt.max_wall_time": options.time_limit_s,
        "ipopt.linear_solver": "mumps",
        "ipopt.mu_strategy": options.mu_strategy,
        "ipopt.hessian_approximation": options.hessian,
        "ipopt.mu_init": 1e-5,  # the warm start is feasible and close: do not push it to the centre
        "ipopt.bound_push": 1e-8,
        "ipopt.bound_frac": 1e-8,
        "ipopt.fixed_variable_treatment": "make_parameter",
    }


def _samples_per_arc(profile: DdotProfile, options: PlanOptions) -> int:
    """Interior sample points per arc: none when D'' ≥ 0 (convex arcs are bounded exactly), else the option."""
    return 0 if profile.min_ddot_mps2 >= 0.0 else options.samples_per_arc


class _GivenOps:
    """I1/I2 of ``planner.prediction`` at symbols whose node values (t_k, a, b, I1, I2) are handed in
    (:func:`_node_values`): the formulas of ``prediction._piecewise`` with the lookup done outside."""

    def __init__(self) -> None:
        self._given: list[tuple[Any, Any]] = []
        self._memo: list[tuple[Any, tuple[Any, Any]]] = []

    def give(self, t: Any, values: Any) -> None:
        self._given.append((t, values))

    def _get(self, t: Any) -> tuple[Any, Any]:
        for key, val in self._memo:
            if key is t:
                return val
        for key, nv in self._given:
            if key is t:
                tk, a, b, i1, i2 = (nv[r] for r in range(5))
                tau = t - tk
                val = (i1 + tau * (a + 0.5 * b * tau), i2 + tau * (i1 + tau * (0.5 * a + b * tau / 6.0)))
                self._memo.append((t, val))
                return val
        raise RuntimeError("planner.nlp: no D'' node values were handed in for this lookup time")

    def i1(self, t: Any) -> Any:
        return self._get(t)[0]

    def i2(self, t: Any) -> Any:
        return self._get(t)[1]

    @staticmethod
    def cos(x: Any) -> Any:
        return ca.cos(x)

    @staticmethod
    def sin(x: Any) -> Any:
        return ca.sin(x)

    @staticmethod
    def sqrt(x: Any) -> Any:
        return ca.sqrt(x)


def _node_values(prof: DdotProfile, t_row_s: Any, tab: Any, grid_t0: Any) -> Any:
    """(5, m) node values (t_k, a, b, I1, I2) of the interval holding each time of the (1, m) MX row
    ``t_row_s`` (s): the index by arithmetic on a uniform grid (start ``grid_t0``, a parameter) or
    ``casadi.low`` on the grid, the values from the node-major parameter ``tab`` through a parametric linear
    interpolant at that integer index (exact). The index is piecewise constant, so the values' derivatives are
    zero, and declared so (``casadi.stop_diff``): no derivative of the NLP runs through the tables."""
    tables = prof.tables
    n = int(tables.shape[1])
    m = int(t_row_s.numel())
    if prof.uniform:
        h = float(tables[0][1] - tables[0][0])
        k = ca.fmax(ca.fmin(ca.floor((t_row_s - grid_t0) / h), n - 2), 0)
    else:
        k = ca.fmin(ca.low(ca.DM(tables[0]), t_row_s.T, {"lookup_mode": "binary"}).T, n - 2)
    f = ca.interpolant("ddot_nodes", "linear", [np.arange(n, dtype=float)], 5, {"lookup_mode": ["exact"]})
    vals = f.map(m, [False, True], [False], {})(k, tab)
    return ca.stop_diff(vals, 1)


def _build(model: PredictionModel, K: int, options: PlanOptions, sampled: tuple[int, ...] = ()) -> _Built:
    """Symbolic NLP for K burns (module docstring)."""
    t_build = time.perf_counter()
    prof = model.ddot
    n_tab = int(prof.tables.size)
    tab = ca.MX.sym("tables", n_tab)
    # the arc functions in SX (scalar graphs: their derivatives evaluate several times faster than MX) unless
    # they gather the tables with a symbolic index (``fixed_tables=False``). By default the D̈ node values at
    # each arc's lookup times are looked up outside them (:func:`_node_values`, derivatives declared zero: the
    # node index is piecewise constant) and handed in as inputs (:class:`_GivenOps`)
    given = options.fixed_tables
    sym: Any = ca.SX if given else ca.MX
    tab_a = sym.sym("tables", n_tab)
    t0_a = sym.sym("grid_t0")  # first node of a uniform grid (a parameter: the structure fits any start)
    nv_arc = sym.sym("nodes", 15)  # node values (t_k, a, b, I1, I2) at the arc's start, end and minimum
    ops: Any = _GivenOps() if given else MemoOps(CasadiOps(prof, tab_a, t0=t0_a if prof.uniform else None))
    eyf = model.ey_frozen
    # ---- the arc function (mapped over the K + 1 arcs) ----
    a_in = sym.sym("a_in", 13)  # ta, Da, Va, qxa, qya, tb, tm, Dn, Vn, qxn, qyn, m1, xi  (scaled units)
    ta, Da, Va, qxa, qya, tb_, tm_, Dn, Vn, qxn, qyn, m1, xi = ca.vertsplit(a_in)
    ta_s, tb_s, tm_s = TD * ta, TD * tb_, TD * tm_
    if given:
        for j, t_ in enumerate((ta_s, tb_s, tm_s)):
            ops.give(t_, nv_arc[5 * j:5 * j + 5])
    x_a = ArcState(ta_s, DS * Da, VS * Va, ES * qxa, eyf + ES * qya)
    x_b = arc_end(ops, model, x_a, tb_s)
    h_d = tb_ - ta
    e_b = excess(ops, ta_s, tb_s) / DS
    m_end = m1 * h_d + xi * e_b  # km, growing part of the margin at the end node (m0 goes into the bounds)
    d_tm = x_a.d + x_a.v * (tm_s - ta_s) + excess(ops, ta_s, tm_s)
    m_tm = m1 * (tm_ - ta) + xi * excess(ops, ta_s, tm_s) / DS
    slope_a = Va - m1  # km/day, lower-envelope slope at the arc start
    slope_tm = Va - m1 + (1.0 - xi) * (ops.i1(tm_s) - ops.i1(ta_s)) / VS
    slope_b = Va - m1 + (1.0 - xi) * (ops.i1(tb_s) - ops.i1(ta_s)) / VS
    out = ca.vertcat(
        Dn - x_b.d / DS,
        Vn - x_b.v / VS,
        qxn - x_b.ex / ES,
        qyn - (x_b.ey - eyf) / ES,
        Dn + m_end,  # ≤ D_max − m0 (+ z)
        Dn - m_end,  # ≥ D_min + m0 (− z)
        tm_ - ta,  # ≥ 0
        tb_ - tm_,  # ≥ 0
        slope_tm,  # = 0
        d_tm / DS - m_tm,  # ≥ D_min + m0 (− z)
        slope_a,  # ≥ 0 (increasing arcs)
        slope_b,  # ≤ 0 (decreasing arcs)
    )
    n_samp = _samples_per_arc(prof, options) if sampled else 0
    c_abs = sym.sym("max_abs_ddot")  # m/s², the samples' bulge bound (a parameter)
    nv_samp = sym.sym("nodes_samples", 5 * n_samp)  # node values at the samples
    f_samp = None
    if n_samp:  # non-convex arcs (D'' < 0 on them): bound D at interior samples, only for those arcs
        rows_up, rows_lo = [], []
        for i in range(n_samp):
            frac = (i + 1.0) / (n_samp + 1.0)
            ts = ta_s + frac * (tb_s - ta_s)
            if given:
                ops.give(ts, nv_samp[5 * i:5 * i + 5])
            e_s = excess(ops, ta_s, ts)
            d_s = (x_a.d + x_a.v * (ts - ta_s) + e_s) / DS
            m_s = m1 * frac * h_d + xi * e_s / DS
            # between two samples a non-convex arc can bulge by at most max|D''| (h/(n+1))²/8
            dip = c_abs * (TD * h_d / (n_samp + 1.0)) ** 2 / 8.0 / DS
            rows_up.append(d_s + m_s + dip)
            rows_lo.append(d_s - m_s - dip)
        f_samp = ca.Function("arc_samples", [a_in, tab_a, t0_a, c_abs, nv_arc, nv_samp],
                             [ca.vertcat(*rows_up, *rows_lo)])
    f_arc = ca.Function("arc", [a_in, tab_a, t0_a, nv_arc], [out])
    # the tables are shared, not repeated per arc
    f_map = f_arc.map(K + 1, [False, True, True, False], [False], {})
    # ---- decision vector ----
    sizes = {"tb": K, "da": K, "dex": K, "dey": K, "s": K, "D": K + 1, "V": K + 1, "qx": K + 1, "qy": K + 1,
             "tm": K + 1, "z": K + 1, "zb": 1, "zc": K, "ze": K}
    sl: dict[str, slice] = {}
    pos = 0
    for name, size in sizes.items():
        sl[name] = slice(pos, pos + size)
        pos += size
    x = ca.MX.sym("x", pos)
    # x0 (5), T_end, m1_burn, m1_init, xi, weights (5), rho, s_ref, late, terminal, e tracking, grid start,
    # gain dḊ/dΔa (1/s), max |D̈| (m/s²)
    p_other = ca.MX.sym("p", 5 + 1 + 3 + 5 + 5 + 3)
    p = ca.vertcat(tab, p_other)
    (t0, D0, V0, qx0, qy0, t_end, m1b, m1i, xi_p, w_obj, w_band, w_bud, w_cap, w_e, rho, s_ref,
     w_late, w_term, w_q, p_grid_t0, gain, p_cabs) = ca.vertsplit(p_other)
    X = {name: x[s] for name, s in sl.items()}
    cg = gain * AS / VS  # km/day per Δa unit
    if K > 0:
        v_post = X["V"][:K] + cg * X["da"]
        qx_post = X["qx"][:K] + X["dex"]
        qy_post = X["qy"][:K] + X["dey"]
        ta_row = ca.horzcat(t0, X["tb"].T)
        Da_row = ca.horzcat(D0, X["D"][:K].T)
        Va_row = ca.horzcat(V0, v_post.T)
        qxa_row = ca.horzcat(qx0, qx_post.T)
        qya_row = ca.horzcat(qy0, qy_post.T)
        tb_row = ca.horzcat(X["tb"].T, t_end)
    else:
        ta_row, Da_row, Va_row, qxa_row, qya_row, tb_row = t0, D0, V0, qx0, qy0, t_end
    m1_row = ca.horzcat(m1i, ca.repmat(m1b, 1, K)) if K > 0 else m1i
    xi_row = ca.repmat(xi_p, 1, K + 1)
    arg = ca.vertcat(ta_row, Da_row, Va_row, qxa_row, qya_row, tb_row, X["tm"].T, X["D"].T, X["V"].T, X["qx"].T,
                     X["qy"].T, m1_row, xi_row)
    if given:
        ta_sec, tb_sec = TD * ta_row, TD * tb_row
        nodes_arc = ca.vertcat(*(_node_values(prof, tt, tab, p_grid_t0) for tt in (ta_sec, tb_sec, TD * X["tm"].T)))
    else:
        nodes_arc = ca.MX.zeros(15, K + 1)
    arcs = f_map(arg, tab, p_grid_t0, nodes_arc)  # 12 x (K + 1)
    z_row = X["z"].T
    groups: list[tuple[str, Any]] = [
        ("cont", ca.vec(arcs[0:4, :])),
        ("upper", ca.vec(arcs[4, :] - z_row)),
        ("lower", ca.vec(arcs[5, :] + z_row)),
        ("tm_lo", ca.vec(arcs[6, :])),
        ("tm_hi", ca.vec(arcs[7, :])),
        ("slope_tm", ca.vec(arcs[8, :])),
        ("low_tm", ca.vec(arcs[9, :] + z_row)),
        ("slope_a", ca.vec(arcs[10, :])),
        ("slope_b", ca.vec(arcs[11, :])),
    ]
    if f_samp is not None:
        idx = list(sampled)
        if given:
            ta_i, tb_i = ta_sec[:, idx], tb_sec[:, idx]
            nodes_s = ca.vertcat(*(_node_values(prof, ta_i + ((i + 1.0) / (n_samp + 1.0)) * (tb_i - ta_i), tab,
                                                p_grid_t0) for i in range(n_samp)))
        else:
            nodes_s = ca.MX.zeros(5 * n_samp, len(idx))
        smp = f_samp.map(len(idx), [False, True, True, True, False, False], [False], {})(
            arg[:, idx], tab, p_grid_t0, p_cabs, nodes_arc[:, idx], nodes_s)  # 2 n_samp x |S|
        z_s = z_row[:, idx]
        groups += [("samp_up", ca.vec((smp[0:n_samp, :] - ca.repmat(z_s, n_samp, 1)).T)),
                   ("samp_lo", ca.vec((smp[n_samp:2 * n_samp, :] + ca.repmat(z_s, n_samp, 1)).T))]
    ca_cost = model.v_mps / (2.0 * model.a_m) * AS / SS  # mm/s per Δa unit
    ce_cost = 0.5 * model.v_mps * ES / SS  # mm/s per Δe unit
    if K > 0:
        s_ = X["s"]
        groups += [
            ("epi_pos", s_ - ca_cost * X["da"]),
            ("epi_neg", s_ + ca_cost * X["da"]),
            # smooth second-order cone: s ≥ c_e sqrt(|Δe|² + η²) − c_e η (η = 1e-8 in e: ≤ 4e-7 mm/s of slack),
            # unlike s² ≥ c_e²|Δe|² it keeps a gradient at s = Δe = 0 (tiny burns)
            ("epi_e", s_ - ce_cost * (ca.sqrt(X["dex"] ** 2 + X["dey"] ** 2 + _ETA ** 2) - _ETA)),
            ("cap", s_ - X["zc"]),
            ("etol", (qx_post ** 2 + qy_post ** 2) - X["ze"]),
            ("budget", ca.sum1(s_) - X["zb"]),
        ]
        if K > 1:
            groups.append(("spacing", X["tb"][1:] - X["tb"][:-1]))
    g_parts = []
    g_sl: dict[str, slice] = {}
    gpos = 0
    for name, expr in groups:
        n = int(expr.numel())
        g_sl[name] = slice(gpos, gpos + n)
        gpos += n
        g_parts.append(expr)
    g = ca.vertcat(*g_parts)
    k_norm = max(K, 1)
    # terminal cost: the Δa still owed for the final drift rate, Ḋ(T)/|γ| (makes ΣΔa + owed = the drag's demand)
    term = (model.v_mps / (2.0 * model.a_m) / SS) * (X["V"][K] * VS / ca.fabs(gain))
    # e tracking: a small pull of the post-burn e towards the frozen point; it also removes the flat directions of
    # Δe inside the free cone |Δe| ≤ |Δa|/a (IPOPT stalls on them otherwise)
    # rho also weighs (c_a Δa)²: when an e-correction dominates a burn's cost, Δa is otherwise free in its cone
    f_dv = ((ca.sum1(X["s"]) + rho * (ca.sumsqr(X["s"]) + ca.sumsqr(ca_cost * X["da"])) / s_ref + w_term * term
             + w_q * (ca.sumsqr(qx_post) + ca.sumsqr(qy_post))) / k_norm - w_late * X["tb"][0]
            if K > 0 else 0.0)
    f = w_obj * f_dv + w_band * ca.sum1(X["z"]) * 1000.0 \
        + w_bud * X["zb"] + w_cap * ca.sum1(X["zc"]) + w_e * ca.sum1(X["ze"])
    solver = ca.nlpsol("plan", "ipopt", {"x": x, "p": p, "f": f, "g": g}, _ipopt_opts(options))
    lay = _Layout(K, pos, sl["tb"], sl["da"], sl["dex"], sl["dey"], sl["s"], sl["D"], sl["V"], sl["qx"], sl["qy"],
                  sl["tm"], sl["z"], sl["zb"], sl["zc"], sl["ze"], g_sl, gpos, n_tab, tuple(sampled) if n_samp else (),
                  options.fixed_tables)
    return _Built(solver, lay, time.perf_counter() - t_build)


# --------------------------------------------------------------------------------------------------
# warm starts
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WarmStart:
    """A burn schedule to start from: epochs, Δa, Δe and the arc kinds/minimum times."""

    epochs_s: tuple[float, ...]
    delta_a_m: tuple[float, ...]
    delta_ex: tuple[float, ...]
    delta_ey: tuple[float, ...]
    arc_kinds: tuple[str, ...]
    arc_min_s: tuple[float, ...]
    source: str

    @classmethod
    def from_greedy(cls, g: GreedyResult, source: str = "greedy") -> WarmStart:
        return cls(tuple(b.t_s for b in g.burns), tuple(b.delta_a_m for b in g.burns),
                   tuple(b.delta_ex for b in g.burns), tuple(b.delta_ey for b in g.burns), g.arc_kinds,
                   g.arc_min_s, source)

    @property
    def count(self) -> int:
        return len(self.epochs_s)


def _classify(problem: ControlProblem, epochs: Vec, da: Vec, dex: Vec,
              dey: Vec) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """Arc kinds / minimum times of a schedule under the prediction model (for non-greedy warm starts)."""
    m = problem.model
    ops = NumpyOps(m.ddot)
    mg = problem.margins
    nodes = propagate_nodes(ops, m, problem.x0.as_arc(), list(epochs), list(da), list(dex), list(dey),
                            problem.t_end_s)
    kinds: list[str] = []
    mins: list[float] = []
    starts = [problem.t0_s, *epochs]
    ends = [*epochs, problem.t_end_s]
    for j, (ta, tb) in enumerate(zip(starts, ends, strict=True)):
        v_a = problem.x0.d_dot_mps if j == 0 else nodes[j - 1].v + m.gain_per_s * da[j - 1]
        m1 = mg.rate_mps(m.gain_per_s, after_burn=j > 0)

        def slope(t: float, v_a: float = v_a, ta: float = ta, m1: float = m1) -> float:
            return v_a - m1 + (1.0 - mg.xi) * (float(ops.i1(t)) - float(ops.i1(ta)))

        if float(np.min(m.ddot.ddot(np.linspace(ta, tb, 64)))) < 0.0:
            kinds.append("sampled")
            mins.append(math.nan)
        elif slope(ta) >= 0.0:
            kinds.append("increasing")
            mins.append(math.nan)
        elif slope(tb) <= 0.0:
            kinds.append("decreasing")
            mins.append(math.nan)
        else:
            from scipy.optimize import brentq

            kinds.append("interior")
            mins.append(float(brentq(slope, ta, tb, xtol=1e-3)))
    return tuple(kinds), tuple(mins)


def _window_bounds(problem: ControlProblem, epochs: Sequence[float]) -> list[tuple[float, float]]:
    """Each warm-start epoch is kept inside the allowed interval it lies in (or the nearest one)."""
    allowed = problem.allowed_intervals()
    out: list[tuple[float, float]] = []
    for t in epochs:
        best = min(allowed, key=lambda iv: 0.0 if iv[0] <= t <= iv[1] else min(abs(t - iv[0]), abs(t - iv[1])))
        out.append(best)
    return out


def _x0_vector(problem: ControlProblem, lay: _Layout, ws: WarmStart) -> FloatArray:
    m = problem.model
    ops = NumpyOps(m.ddot)
    K = lay.K
    nodes = propagate_nodes(ops, m, problem.x0.as_arc(), list(ws.epochs_s), list(ws.delta_a_m),
                            list(ws.delta_ex), list(ws.delta_ey), problem.t_end_s)
    x = np.zeros(lay.n_x)
    x[lay.tb] = np.array(ws.epochs_s) / TD
    x[lay.da] = np.array(ws.delta_a_m) / AS
    x[lay.dex] = np.array(ws.delta_ex) / ES
    x[lay.dey] = np.array(ws.delta_ey) / ES
    if K:
        dv = np.array([problem.dv_for(a, b, c) for a, b, c in zip(ws.delta_a_m, ws.delta_ex, ws.delta_ey,
                                                                   strict=True)])
        x[lay.s] = dv / SS * 1.0001 + 1e-6
    x[lay.D] = np.array([n.d for n in nodes]) / DS
    x[lay.V] = np.array([n.v for n in nodes]) / VS
    x[lay.qx] = np.array([n.ex for n in nodes]) / ES
    x[lay.qy] = (np.array([n.ey for n in nodes]) - m.ey_frozen) / ES
    starts = [problem.t0_s, *ws.epochs_s]
    tm = [ws.arc_min_s[j] if math.isfinite(ws.arc_min_s[j]) else starts[j] for j in range(K + 1)]
    x[lay.tm] = np.array(tm) / TD
    return x


def _params(problem: ControlProblem, lay: _Layout, weights: tuple[float, float, float, float, float],
            regularization: float, s_ref: float, late_weight: float = 0.0,
            terminal_weight: float = 0.0) -> FloatArray:
    m = problem.model
    mg = problem.margins
    x0 = problem.x0
    # margin rates m1 in km/day: (m/s) / VS
    other = [x0.t_s / TD, x0.d_m / DS, x0.d_dot_mps / VS, x0.ex / ES, (x0.ey - m.ey_frozen) / ES,
             problem.t_end_s / TD, mg.rate_mps(m.gain_per_s, True) / VS, mg.rate_mps(m.gain_per_s, False) / VS,
             mg.xi, *weights, regularization, s_ref, late_weight, terminal_weight, E_TRACK_WEIGHT,
             float(m.ddot.tables[0][0]), m.gain_per_s, float(np.max(np.abs(m.ddot.ddot_mps2)))]
    tab = CasadiOps.node_values(m.ddot) if lay.node_major else m.ddot.tables.ravel()
    return np.concatenate((tab, np.array(other, dtype=float)))


def _bounds(problem: ControlProblem, lay: _Layout, ws: WarmStart, elastic: Literal["none", "resources", "all"],
            x_start: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    K = lay.K
    lbx = np.full(lay.n_x, -_BIG)
    ubx = np.full(lay.n_x, _BIG)
    if K:
        wins = _window_bounds(problem, ws.epochs_s)
        lbx[lay.tb] = np.array([w[0] for w in wins]) / TD
        ubx[lay.tb] = np.array([w[1] for w in wins]) / TD
        lbx[lay.da] = -MAX_DELTA_A_M / AS
        ubx[lay.da] = MAX_DELTA_A_M / AS
        lbx[lay.s] = 0.0
        if problem.e_tolerance is None:
            # no e requirement: Δe is the warm start's (towards the frozen point, free inside |Δe| ≤ |Δa|/a);
            # left free it only adds flat directions that stall IPOPT
            for sl_ in (lay.dex, lay.dey):
                lbx[sl_] = ubx[sl_] = x_start[sl_]
    # arc-minimum times: free for interior arcs, fixed otherwise
    for j, kind in enumerate(ws.arc_kinds):
        i = lay.tm.start + j
        if kind == "interior":
            lbx[i], ubx[i] = problem.t0_s / TD, problem.t_end_s / TD
        else:
            lbx[i] = ubx[i] = x_start[i]
    zero = 0.0
    lbx[lay.z] = zero
    ubx[lay.z] = _BIG if elastic == "all" else zero
    for s_ in (lay.zb, lay.zc, lay.ze):
        lbx[s_] = zero
        ubx[s_] = _BIG if elastic != "none" else zero
    lbg = np.full(lay.n_g, -_BIG)
    ubg = np.full(lay.n_g, _BIG)
    G = lay.g
    sampled = lay.sampled
    m0 = problem.margins.offset_m(True) / DS
    m0_init = problem.margins.offset_m(False) / DS
    m0_arc = np.full(K + 1, m0)
    m0_arc[0] = m0_init  # node 0 ends the first arc (from the estimate, its own σ)
    m0_lo = m0_arc + np.where(np.arange(K + 1) > 0, problem.margins.lower_reserve_m / DS, 0.0)
    lbg[G["cont"]] = 0.0
    ubg[G["cont"]] = 0.0
    ubg[G["upper"]] = problem.d_max_m / DS - m0_arc
    lbg[G["lower"]] = problem.d_min_m / DS + m0_lo
    for j, kind in enumerate(ws.arc_kinds):
        if kind == "sampled" and j in sampled:  # non-convex arc (D'' < 0 on it): samples with their bulge bound
            p_ = sampled.index(j)
            n_s = (G["samp_up"].stop - G["samp_up"].start) // len(sampled)
            idx = G["samp_up"].start + p_ + len(sampled) * np.arange(n_s)
            ubg[idx] = problem.d_max_m / DS - m0_arc[j]
            idx = G["samp_lo"].start + p_ + len(sampled) * np.arange(n_s)
            lbg[idx] = problem.d_min_m / DS + m0_lo[j]
        elif kind == "interior":
            lbg[G["tm_lo"].start + j] = 0.0
            lbg[G["tm_hi"].start + j] = 0.0
            lbg[G["slope_tm"].start + j] = 0.0
            ubg[G["slope_tm"].start + j] = 0.0
            lbg[G["low_tm"].start + j] = problem.d_min_m / DS + m0_lo[j]
        elif kind == "increasing":
            lbg[G["slope_a"].start + j] = 0.0
        elif kind == "decreasing":
            ubg[G["slope_b"].start + j] = 0.0
        # "sampled" without samples (samples_per_arc = 0): only the end nodes are bounded
    if K:
        lbg[G["epi_pos"]] = 0.0
        lbg[G["epi_neg"]] = 0.0
        lbg[G["epi_e"]] = 0.0
        if problem.max_dv_per_burn_mps is not None:
            ubg[G["cap"]] = problem.max_dv_per_burn_mps / SS
        if problem.e_tolerance is not None:
            ubg[G["etol"]] = (problem.e_tolerance / ES) ** 2
        if problem.dv_budget_mps is not None:
            ubg[G["budget"]] = problem.dv_budget_mps / SS
        if K > 1:
            lbg[G["spacing"]] = problem.min_spacing_s / TD
    return lbx, ubx, lbg, ubg


# --------------------------------------------------------------------------------------------------
# solving
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Solution:
    status: PlanStatus
    return_status: str
    x: FloatArray
    f: float
    iterations: int
    solve_s: float
    warm: WarmStart
    lay: _Layout


def _solve_once(problem: ControlProblem, built: _Built, ws: WarmStart, elastic: Literal["none", "resources", "all"],
                weights: tuple[float, float, float, float, float], regularization: float = 1e-3,
                late_weight: float = 0.0, terminal_weight: float = 0.0) -> _Solution:
    lay = built.layout
    x_start = _x0_vector(problem, lay, ws)
    lbx, ubx, lbg, ubg = _bounds(problem, lay, ws, elastic, x_start)
    x_start = np.clip(x_start, lbx, ubx)
    s_ref = float(np.mean(x_start[lay.s])) if lay.K else 1.0
    par = _params(problem, lay, weights, regularization, max(s_ref, 1e-3), late_weight, terminal_weight)
    t = time.perf_counter()
    res = built.solver(x0=x_start, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    solve_s = time.perf_counter() - t
    st = built.solver.stats()
    rs = str(st.get("return_status", "unknown"))
    x = np.asarray(res["x"]).ravel()
    f = float(res["f"])
    status = map_ipopt_status(rs)
    if not (np.all(np.isfinite(x)) and math.isfinite(f)):
        status = PlanStatus.NUMERICAL
    return _Solution(status, rs, x, f, int(st.get("iter_count", -1)), solve_s, ws, lay)


_RECLASSIFIED = "NLP solution, arcs re-classified"


def _sampled(ws: WarmStart) -> tuple[int, ...]:
    return tuple(j for j, k in enumerate(ws.arc_kinds) if k == "sampled")


def _get_built(problem: ControlProblem, K: int, options: PlanOptions, cache: SolverCache,
               sampled: tuple[int, ...] = ()) -> _Built:
    n_samp = _samples_per_arc(problem.model.ddot, options)
    key = (K, _model_key(problem.model, options), options.fixed_tables, options.tol, options.max_iter,
           options.time_limit_s, options.hessian, options.mu_strategy, n_samp, sampled)
    built = cache.get(key)
    if built is None:
        built = _build(problem.model, K, options, sampled)
        cache.put(key, built)
    return built


def _extract(sol: _Solution) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    lay, x = sol.lay, sol.x
    return x[lay.tb] * TD, x[lay.da] * AS, x[lay.dex] * ES, x[lay.dey] * ES


@dataclass(frozen=True)
class Verification:
    """Independent numeric check of a schedule with the numpy prediction on a fine grid."""

    max_drift_m: float
    min_drift_m: float
    band_violation_m: float
    worst_epoch_s: float
    e_violation: float
    spacing_violation_s: float
    budget_violation_mps: float
    cap_violation_mps: float
    window_violation_s: float

    @property
    def ok(self) -> bool:
        return (self.band_violation_m <= 0.0 and self.e_violation <= 1e-9 and self.spacing_violation_s <= 1.0
                and self.budget_violation_mps <= 1e-6 and self.cap_violation_mps <= 1e-6
                and self.window_violation_s <= 1.0)

    def to_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def verify_schedule(problem: ControlProblem, epochs: Vec, da: Vec, dex: Vec, dey: Vec,
                    step_s: float | None = None) -> Verification:
    """Dense check of the band (with margins), e tolerance, spacing, windows and ΔV limits."""
    m = problem.model
    ops = NumpyOps(m.ddot)
    mg = problem.margins
    step = step_s or min(1800.0, problem.horizon_s / 2000.0)
    t = np.union1d(np.arange(problem.t0_s, problem.t_end_s, step), np.array([*epochs, problem.t_end_s]))
    t = t[(t >= problem.t0_s) & (t <= problem.t_end_s)]
    burns = list(zip(epochs, da, dex, dey, strict=True))
    tr = m.predict(problem.x0, burns, t, ops)
    # margin since the last burn (or the start)
    last = np.full(t.shape, problem.t0_s)
    after = np.zeros(t.shape, dtype=bool)
    for tb in sorted(epochs):
        sel = t > tb
        last[sel] = tb
        after[sel] = True
    marg = np.where(after, mg.offset_m(True), mg.offset_m(False)) + np.where(
        after, mg.rate_mps(m.gain_per_s, True), mg.rate_mps(m.gain_per_s, False)) * (
        t - last) + mg.xi * (np.asarray(ops.i2(t)) - np.asarray(ops.i2(last)) - np.asarray(ops.i1(last)) * (t - last))
    over = tr.d_m + marg - problem.d_max_m
    under = problem.d_min_m - (tr.d_m - marg - np.where(after, mg.lower_reserve_m, 0.0))
    viol = np.maximum(over, under)
    tol = _VERIFY_TOL_M + 1e-4 * problem.width_m
    k = int(np.argmax(viol))
    e_viol = 0.0
    if problem.e_tolerance is not None and len(epochs):
        nodes = propagate_nodes(ops, m, problem.x0.as_arc(), list(epochs), list(da), list(dex), list(dey),
                                problem.t_end_s)
        q = [math.hypot(n.ex + a, n.ey + b - m.ey_frozen) for n, a, b in zip(nodes[:-1], dex, dey, strict=True)]
        e_viol = max(0.0, max(q) - problem.e_tolerance)
    ep = np.sort(np.asarray(epochs, dtype=float))
    sp_v = float(max(0.0, np.max(problem.min_spacing_s - np.diff(ep)))) if ep.size > 1 else 0.0
    dvs = [problem.dv_for(a, b, c) for a, b, c in zip(da, dex, dey, strict=True)]
    bud_v = max(0.0, sum(dvs) - problem.dv_budget_mps) if problem.dv_budget_mps is not None else 0.0
    cap_v = max([0.0] + [d - problem.max_dv_per_burn_mps for d in dvs]) if problem.max_dv_per_burn_mps else 0.0
    allowed = problem.allowed_intervals()
    win_v = 0.0
    for te in epochs:
        dist = min(0.0 if a <= te <= b else min(abs(te - a), abs(te - b)) for a, b in allowed) if allowed else math.inf
        win_v = max(win_v, dist)
    return Verification(float(np.max(tr.d_m)), float(np.min(tr.d_m)), float(max(0.0, viol[k] - tol)), float(t[k]),
                        e_viol, sp_v, bud_v, cap_v, win_v)


def _extra_starts(problem: ControlProblem, base: GreedyResult, n: int) -> list[WarmStart]:
    """Deterministic extra starts: greedy plans on bands narrowed by 2 %, 5 %, ... keeping the count."""
    out: list[WarmStart] = []
    for frac in (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4)[: max(0, n - 1)]:
        dw = frac * problem.width_m / 2.0
        try:
            g = greedy_plan(problem.replace(d_min_m=problem.d_min_m + dw, d_max_m=problem.d_max_m - dw))
        except InputError:
            continue
        if g.feasible and g.count == base.count:
            out.append(WarmStart.from_greedy(g, f"greedy, band narrowed by {100 * frac:g} %"))
    return out


def _phase1(problem: ControlProblem, built: _Built, ws: WarmStart) -> tuple[Infeasibility | None, _Solution | None]:
    """Elastic phase 1: resources elastic with the band hard, then everything elastic. Names the binding
    constraint, its epoch and the shortfall in physical units."""
    m = problem.model
    sol = _solve_once(problem, built, ws, "resources", (1e-3, 0.0, 1.0, 1.0, 1e-2))
    lay = built.layout
    if sol.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and lay.K:
        x = sol.x
        zb = float(x[lay.zb][0]) * SS
        zc = x[lay.zc] * SS
        ze = x[lay.ze]
        tb = x[lay.tb] * TD
        s = x[lay.s] * SS
        cands: list[tuple[float, Infeasibility]] = []
        if problem.dv_budget_mps is not None and zb > 1e-6:
            cum = np.cumsum(s)
            k = int(np.argmax(cum > problem.dv_budget_mps)) if np.any(cum > problem.dv_budget_mps) else len(s) - 1
            need = float(np.sum(s))
            cands.append((zb / max(problem.dv_budget_mps, 1e-9), Infeasibility(
                "fuel_budget", float(tb[k]), zb, "m/s",
                f"keeping D inside [{problem.d_min_m:.0f}, {problem.d_max_m:.0f}] m for "
                f"{problem.horizon_s / 86400:.1f} days against the predicted drag needs at least {need:.4f} m/s; "
                f"the budget {problem.dv_budget_mps:.4f} m/s is exhausted at burn {k + 1} "
                f"(t = {tb[k] / 86400:.2f} d): short by {zb:.4f} m/s")))
        if problem.max_dv_per_burn_mps is not None and np.max(zc) > 1e-6:
            k = int(np.argmax(zc))
            cands.append((float(zc[k]) / problem.max_dv_per_burn_mps, Infeasibility(
                "max_dv_per_burn", float(tb[k]), float(zc[k]), "m/s",
                f"burn {k + 1} at t = {tb[k] / 86400:.2f} d needs {s[k]:.4f} m/s, "
                f"{float(zc[k]):.4f} m/s above the per-burn limit {problem.max_dv_per_burn_mps:.4f} m/s")))
        if problem.e_tolerance is not None and np.max(ze) > 1e-9:
            k = int(np.argmax(ze))
            tol_u = problem.e_tolerance / ES
            short = (math.sqrt(tol_u ** 2 + float(ze[k])) - tol_u) * ES
            cands.append((short / problem.e_tolerance, Infeasibility(
                "e_tolerance", float(tb[k]), short, "-",
                f"after burn {k + 1} (t = {tb[k] / 86400:.2f} d) |e - e_frozen| exceeds the tolerance "
                f"{problem.e_tolerance:g} by {short:.3g}")))
        if cands:
            return max(cands, key=lambda c: c[0])[1], sol
    sol2 = _solve_once(problem, built, ws, "all", (1e-3, 1.0, 1.0, 1.0, 1e-2))
    if sol2.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        z = sol2.x[lay.z] * DS
        if np.max(z) > 1e-3:
            j = int(np.argmax(z))
            t_node = problem.t_end_s if j == lay.K else float(sol2.x[lay.tb][j] * TD)
            return Infeasibility(
                "deadband", t_node, float(z[j]), "m",
                f"with {lay.K} burns the drift leaves the dead-band by {float(z[j]):.2f} m around "
                f"t = {t_node / 86400:.2f} d (spacing, windows or ΔV limits)"), sol2
    del m
    return None, None


def solve_problem(problem: ControlProblem, options: PlanOptions | None = None, cache: SolverCache | None = None,
                  satellite: Satellite | None = None, lower_bound: LowerBound | None = None,
                  warm_start: WarmStart | None = None, strategy_label: str | None = None,
                  with_lower_bound: bool = True) -> Plan:
    """Plan for a :class:`~planner.prediction.ControlProblem` (see :func:`plan_optimal`). ``with_lower_bound=False``
    skips the count lower bound (``planner.bounds``, a diagnostic: the plan's ``count_lower_bound`` is then None),
    for re-plans whose plan may never be used (the receding horizon computes it for the decisions that command)."""
    opts = options or PlanOptions()
    cache = cache if cache is not None else SolverCache()
    t_wall = time.perf_counter()
    diag: dict[str, Any] = {}
    lb = lower_bound if lower_bound is not None else count_lower_bound(problem) if with_lower_bound else None
    if lb is not None:
        diag["lower_bound"] = {"count": lb.count, "proven": lb.proven, "kuga_cover": lb.kuga_cover,
                               "wall_s": lb.relaxed_greedy.wall_s, "notes": lb.notes}
    strategy = strategy_label or f"optimal-{opts.strategy}"
    greedy = greedy_plan(problem)
    diag["greedy"] = {"count": greedy.count, "feasible": greedy.feasible, "total_dv_mps": greedy.total_dv_mps,
                      "wall_s": greedy.wall_s}
    ws: WarmStart | None = warm_start
    if ws is None and opts.strategy == "milp":
        mr = milp_plan(problem, opts.milp_grid_step_s, opts.milp_time_limit_s)
        diag["milp"] = {"status": str(mr.status), "count": mr.count, "dual_bound": mr.dual_bound,
                        "highs_status": mr.highs_status, "wall_s": mr.wall_s, "grid_step_s": mr.grid_step_s,
                        "n_binaries": mr.n_binaries, **mr.diagnostics}
        if mr.count is not None and greedy.feasible and greedy.count < mr.count:
            diag["milp"]["note"] = (f"the grid optimum ({mr.count}) exceeds the continuous greedy's count "
                                    f"({greedy.count}): the greedy schedule is refined instead")
        elif mr.count is not None and mr.burns:
            ep_m = [b[0] for b in mr.burns]
            da_m = [b[1] for b in mr.burns]
            zeros = [0.0] * len(ep_m)
            kinds, mins = _classify(problem, ep_m, da_m, zeros, zeros)
            ws = WarmStart(tuple(ep_m), tuple(da_m), tuple(zeros), tuple(zeros), kinds, mins, "milp")
        elif mr.count == 0:
            ws = WarmStart((), (), (), (), ("increasing",), (math.nan,), "milp")
    if ws is None:
        if not greedy.feasible:
            return _finish(problem, opts, strategy, PlanStatus.INFEASIBLE, (), greedy.infeasibility,
                           "the constrained greedy found no schedule: " + (greedy.infeasibility.message
                                                                           if greedy.infeasibility else ""),
                           lb, diag, t_wall, satellite)
        ws = WarmStart.from_greedy(greedy)
    K = ws.count
    if K == 0:
        ver = verify_schedule(problem, [], [], [], [], opts.verify_step_s)
        diag["verification"] = ver.to_dict()
        st = PlanStatus.OPTIMAL if ver.ok else PlanStatus.INFEASIBLE
        inf = None if ver.ok else Infeasibility("deadband", ver.worst_epoch_s, ver.band_violation_m, "m",
                                                "the free drift leaves the dead-band and no burn is planned")
        return _finish(problem, opts, strategy, st, (), inf, "no burn needed over the horizon", lb, diag, t_wall,
                       satellite)
    s_opts = opts  # the solver's options: the exact Hessian directly for large counts with non-convex arcs
    convex = _samples_per_arc(problem.model.ddot, opts) == 0
    if opts.hessian == "limited-memory" and K >= opts.exact_hessian_min_count and not convex:
        s_opts = replace(opts, hessian="exact")
    built = _get_built(problem, K, s_opts, cache, _sampled(ws))
    diag["nlp_build_s"] = built.build_s
    diag["hessian"] = s_opts.hessian
    starts = [ws]
    if ws.source == "greedy":
        starts += _extra_starts(problem, greedy, opts.n_starts)
    elif opts.n_starts > 1 and greedy.feasible and greedy.count == K:
        starts.append(WarmStart.from_greedy(greedy))
    best: _Solution | None = None
    best_ver: Verification | None = None  # its independent check (of the same snapped schedule)
    last_sol: _Solution | None = None
    tried: list[dict[str, Any]] = []
    # the arc kinds (convex with an interior minimum, monotone, or sampled where D'' < 0) are the warm start's. When
    # the solution's burns move a D'' < 0 stretch into an arc bounded as convex, the independent check catches it;
    # the solution is then re-classified and solved again from itself (another NLP structure), at most twice
    reclassify_left = 2 if _samples_per_arc(problem.model.ddot, opts) else 0
    queue = list(starts[: opts.n_starts])
    while queue:
        w = queue.pop(0)
        b_w = built
        if _sampled(w) != built.layout.sampled:
            if w.source != _RECLASSIFIED:
                continue  # another start with other non-convex arcs would need another NLP structure
            b_w = _get_built(problem, K, s_opts, cache, _sampled(w))
        weights = (opts.regularization, opts.first_burn_late_weight, 1.0 if opts.terminal == "drift_rate" else 0.0)
        sol = _solve_once(problem, b_w, w, "none", (1.0, 0.0, 0.0, 0.0, 0.0), *weights)
        if sol.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and s_opts.hessian == "limited-memory":
            # L-BFGS misses the curvature of strongly nonlinear e-constraints: retry with the exact Hessian
            built_x = _get_built(problem, K, replace(s_opts, hessian="exact"), cache, _sampled(w))
            sol_x = _solve_once(problem, built_x, w, "none", (1.0, 0.0, 0.0, 0.0, 0.0), *weights)
            obj0 = float(np.sum(sol.x[sol.lay.s]) * SS)
            tried.append({"source": w.source, "return_status": sol.return_status, "status": str(sol.status),
                          "objective_mps": obj0 if math.isfinite(obj0) else None, "iterations": sol.iterations,
                          "solve_s": sol.solve_s, "verified": False, "hessian": "limited-memory (retried)"})
            sol = sol_x
        elif sol.status not in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and opts.hessian == "limited-memory":
            # the exact Hessian chosen for a large count stalled (strongly indefinite: IPOPT's inertia correction
            # shrinks every step): retry with L-BFGS, which needs no correction
            built_l = _get_built(problem, K, opts, cache, _sampled(w))
            sol_l = _solve_once(problem, built_l, w, "none", (1.0, 0.0, 0.0, 0.0, 0.0), *weights)
            obj0 = float(np.sum(sol.x[sol.lay.s]) * SS)
            tried.append({"source": w.source, "return_status": sol.return_status, "status": str(sol.status),
                          "objective_mps": obj0 if math.isfinite(obj0) else None, "iterations": sol.iterations,
                          "solve_s": sol.solve_s, "verified": False, "hessian": "exact (retried)"})
            if sol_l.status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) or sol_l.f < sol.f:
                sol = sol_l
        ep, da, dex, dey = _extract(sol)
        finite = bool(np.all(np.isfinite(sol.x))) and math.isfinite(sol.f)
        if finite:  # IPOPT relaxes bounds by 1e-8: snap the epochs back inside their windows
            wins = _window_bounds(problem, sol.warm.epochs_s)
            ep = np.array([min(max(e, lo), hi) for e, (lo, hi) in zip(ep, wins, strict=True)])
        # a non-finite iterate is a solver fault, never verified (nor reported as bad input)
        ver_k = verify_schedule(problem, ep, da, dex, dey, opts.verify_step_s) if finite else None
        ok = ver_k is not None and ver_k.ok
        status = sol.status if finite else PlanStatus.NUMERICAL
        if status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and not ok:
            status = (PlanStatus.DEGRADED if ver_k is not None and ver_k.band_violation_m < 0.01 * problem.width_m
                      else PlanStatus.NUMERICAL)
        objective = float(np.sum(sol.x[sol.lay.s]) * SS)
        tried.append({"source": w.source, "return_status": sol.return_status, "status": str(status),
                      "objective_mps": objective if math.isfinite(objective) else None, "iterations": sol.iterations,
                      "solve_s": sol.solve_s, "verified": ok})
        good = status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED) and ok
        if finite and not ok and reclassify_left and ver_k is not None and ver_k.band_violation_m > 0.0:
            kinds, mins = _classify(problem, ep, da, dex, dey)
            if kinds != w.arc_kinds:
                reclassify_left -= 1
                queue.insert(0, WarmStart(tuple(ep), tuple(da), tuple(dex), tuple(dey), kinds, mins, _RECLASSIFIED))
        if good and (best is None or sol.f < best.f - 1e-9):
            best, best_ver = sol, ver_k
        if ok and sol.status == PlanStatus.LIMIT:
            last_sol = sol
    diag["starts"] = tried
    if best is not None:
        ep, da, dex, dey = _extract(best)
        wins = _window_bounds(problem, best.warm.epochs_s)  # IPOPT relaxes bounds by 1e-8: snap back inside
        ep = np.array([min(max(e, lo), hi) for e, (lo, hi) in zip(ep, wins, strict=True)])
        ver = best_ver if best_ver is not None else verify_schedule(problem, ep, da, dex, dey, opts.verify_step_s)
        diag["verification"] = ver.to_dict()
        diag["ipopt"] = {"return_status": best.return_status, "iterations": best.iterations, "solve_s": best.solve_s}
        status = map_ipopt_status(best.return_status)
        mans = _maneuvers(problem, ep, da, dex, dey, satellite, strategy)
        return _finish(problem, opts, strategy, status, mans, None, f"IPOPT {best.return_status}", lb, diag, t_wall,
                       satellite)
    # no start converged. A usable plan is still returned as "degraded" when one passes the independent check:
    # the solver's last iterate if it improves on the warm start, else the (feasible) warm start itself.
    fallbacks: list[tuple[_Solution | None, str]] = [(last_sol, "IPOPT's last iterate")] if last_sol else []
    for sol_c, label in [*fallbacks, (None, "the warm start")]:
        if sol_c is not None:
            ep, da, dex, dey = _extract(sol_c)
            wins = _window_bounds(problem, sol_c.warm.epochs_s)
            ep = np.array([min(max(e, lo), hi) for e, (lo, hi) in zip(ep, wins, strict=True)])
        else:
            w0 = starts[0]
            ep, da, dex, dey = (np.array(w0.epochs_s), np.array(w0.delta_a_m), np.array(w0.delta_ex),
                                np.array(w0.delta_ey))
        if len(ep) == 0:
            continue
        ver = verify_schedule(problem, ep, da, dex, dey, opts.verify_step_s)
        if ver.ok and not (sol_c is not None and float(np.sum(sol_c.x[sol_c.lay.s]) * SS)
                           > sum(problem.dv_for(a, b, c) for a, b, c in zip(starts[0].delta_a_m, starts[0].delta_ex,
                                                                            starts[0].delta_ey, strict=True))):
            diag["verification"] = ver.to_dict()
            diag["fallback"] = label
            mans = _maneuvers(problem, ep, da, dex, dey, satellite, f"{strategy} ({label})")
            return _finish(problem, opts, strategy, PlanStatus.DEGRADED, mans, None,
                           f"IPOPT {tried[-1]['return_status']}: returning {label}, verified feasible but not "
                           "proven optimal", lb, diag, t_wall, satellite)
    # phase 1
    first = tried[0]
    inf, sol1 = _phase1(problem, built, starts[0])
    if inf is not None:
        diag["phase1"] = {"constraint": inf.constraint, "shortfall": inf.shortfall, "unit": inf.unit}
        mans_p1: tuple[Maneuver, ...] = ()
        if sol1 is not None:
            ep, da, dex, dey = _extract(sol1)
            mans_p1 = _maneuvers(problem, ep, da, dex, dey, satellite, strategy + " (phase-1, violates " +
                                 inf.constraint + ")")
        return _finish(problem, opts, strategy, PlanStatus.INFEASIBLE, mans_p1, inf, inf.message, lb, diag, t_wall,
                       satellite)
    status = PlanStatus(first["status"])
    if status in (PlanStatus.OPTIMAL, PlanStatus.DEGRADED):
        status = PlanStatus.NUMERICAL
    return _finish(problem, opts, strategy, status, (), None,
                   f"IPOPT {first['return_status']}; elastic phase 1 found no explanation", lb, diag, t_wall,
                   satellite)


def _maneuvers(problem: ControlProblem, ep: Vec, da: Vec, dex: Vec, dey: Vec, satellite: Satellite | None,
               reason: str) -> tuple[Maneuver, ...]:
    m = problem.model
    mass = satellite.mass_kg if satellite is not None else math.nan
    out: list[Maneuver] = []
    order = np.argsort(np.asarray(ep))
    for i, k in enumerate(order):
        tb = two_burn(float(da[k]), float(dex[k]), float(dey[k]), m.a_m, m.v_mps)
        prop_kg = 0.0
        if satellite is not None:
            prop_kg = propellant_for_dv(mass, tb.total_dv_mps, satellite.isp_s)
            mass -= prop_kg
        out.append(Maneuver(float(ep[k]), tb.delta_a_m, tb.delta_ex, tb.delta_ey, tb.dv1_mps, tb.dv2_mps, tb.u1_rad,
                            tb.u2_rad, prop_kg, f"{reason}: burn {i + 1} of {len(order)}"))
    return tuple(out)


def _versions() -> dict[str, str]:
    """Package versions for the provenance (looked up once per process)."""
    out = package_versions("casadi", "highspy", "numpy", "scipy")
    out["ipopt"] = "3.14 (bundled with casadi), linear solver MUMPS"
    return out





def _finish(problem: ControlProblem, opts: PlanOptions, strategy: str, status: PlanStatus,
            mans: tuple[Maneuver, ...], inf: Infeasibility | None, message: str, lb: LowerBound | None,
            diag: dict[str, Any], t_wall: float, satellite: Satellite | None) -> Plan:
    diag["wall_s"] = time.perf_counter() - t_wall
    if mans and lb is not None and status not in (PlanStatus.INFEASIBLE,):
        diag["count_gap"] = len(mans) - lb.count
    prov = {
        "versions": _versions(),
        "prediction": {"ddot_source": problem.model.ddot.source, "ddot_samples": int(problem.model.ddot.t_s.size),
                       "ddot_range_mps2": [problem.model.ddot.min_ddot_mps2, problem.model.ddot.max_ddot_mps2]},
        "strategy": strategy,
        "satellite": None if satellite is None else satellite.name,
    }
    return Plan(strategy=strategy, status=status, horizon_s=problem.horizon_s, maneuvers=mans, message=message,
                infeasibility=inf, count_lower_bound=None if lb is None else lb.count, provenance=prov,
                diagnostics=diag)


# --------------------------------------------------------------------------------------------------
# the top-level request
# --------------------------------------------------------------------------------------------------
def plan_optimal(ref: ReferenceOrbit, t_grid_s: npt.ArrayLike, ddot_mps2: npt.ArrayLike, d0_m: float,
                 d_dot0_mps: float, deadband_m: tuple[float, float], horizon_s: float,
                 satellite: Satellite | None = None, options: PlanOptions | None = None, t0_s: float = 0.0,
                 ex0: float | None = None, ey0: float | None = None, cache: SolverCache | None = None,
                 gain_per_s: float | None = None) -> Plan:
    """The optimal plan for one request (CLI / API entry point).

    ``t_grid_s``/``ddot_mps2``: predicted D̈ samples (s since the plan epoch, m/s²); ``d0_m``,
    ``d_dot0_mps``: the drift and its rate at ``t0_s``; ``deadband_m = (D_min, D_max)``; the plan covers
    ``[t0_s, t0_s + horizon_s]``. ``ex0``/``ey0`` default to the frozen eccentricity; ``gain_per_s``
    (dḊ/dΔa) to Galski's Eq 13 for ``ref`` (``planner.prediction.drift_gain_from_mean_model`` is the model's own).
    Propellant uses
    ``satellite`` (mass decreasing burn by burn, rocket equation). Bad input raises
    ``models.errors.InputError``; infeasible requests return a plan with status ``infeasible`` and its
    :class:`~planner.plan.Infeasibility`. The plan reports ``maneuver_count``, ``count_lower_bound``
    (proven, ``planner.bounds``) and ``count_gap``.
    """
    opts = options or PlanOptions()
    try:
        lo, hi = deadband_m
    except (TypeError, ValueError) as exc:
        raise InputError(f"deadband_m = {deadband_m!r} is not a (d_min_m, d_max_m) pair") from exc
    profile = DdotProfile(np.asarray(t_grid_s, dtype=float), np.asarray(ddot_mps2, dtype=float), source="forecast")
    model = PredictionModel.from_reference(ref, profile)
    if gain_per_s is not None:
        model = replace(model, gain_per_s=float(gain_per_s))
    x0 = DriftState(t0_s, d0_m, d_dot0_mps, ref.ex if ex0 is None else ex0, ref.ey if ey0 is None else ey0)
    budget = opts.dv_budget_mps
    if opts.propellant_budget_kg is not None:
        if satellite is None:
            raise InputError("options.propellant_budget_kg: a satellite (mass, Isp) is required to convert it to ΔV")
        if opts.propellant_budget_kg >= satellite.mass_kg:
            raise InputError(f"options.propellant_budget_kg = {opts.propellant_budget_kg!r} kg is outside the "
                             f"allowed range (0, {satellite.mass_kg}) kg (the satellite mass)")
        dv_prop = G0 * satellite.isp_s * math.log(satellite.mass_kg / (satellite.mass_kg - opts.propellant_budget_kg))
        budget = dv_prop if budget is None else min(budget, dv_prop)
    problem = ControlProblem(model, x0, float(lo), float(hi), horizon_s, margins=opts.margins,
                             min_spacing_s=opts.min_spacing_s, earliest_burn_s=opts.earliest_burn_s,
                             windows=None if opts.windows is None else tuple(tuple(w) for w in opts.windows),  # type: ignore[misc]
                             blackouts=tuple(tuple(b) for b in opts.blackouts),  # type: ignore[misc]
                             max_dv_per_burn_mps=opts.max_dv_per_burn_mps, dv_budget_mps=budget,
                             e_tolerance=opts.e_tolerance)
    return solve_problem(problem, opts, cache, satellite)

