"""Proven lower bounds on the maneuver count (see ``planner.greedy`` for the geometry).

* :func:`count_lower_bound` runs the greedy on the *relaxed* problem (constant margin n σ_D only, no
  windows, no spacing, no ΔV limits): its count is the exact continuous-time optimum of the relaxation,
  hence a valid lower bound for every constrained variant (constraints only remove paths). It needs
  D̈ ≥ 0 on the horizon; otherwise the bound is flagged unproven.
* :func:`kuga_cover_bound` is a weaker, purely analytic bound: a convex arc with D̈ ≥ c on it stays in a
  band of width W for at most ``2 sqrt(2W/c)`` (Kuga Eq 12 with the local D̈), and covering
  ``[t_exit0, T]`` by such intervals greedily is optimal for interval covering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.greedy import GreedyResult, greedy_plan, relaxed_problem
from planner.prediction import ControlProblem

SECONDS_PER_DAY = 86400.0  # s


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
