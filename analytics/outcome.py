"""What a strategy returns and the callable types of the plan path (no logic: every floor above imports it)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from analytics.case import Case
from analytics.schema import LtdnOut, PlanRequest, VerificationOut
from planner.ltdn_schedule import LtdnSchedule
from planner.plan import Plan

ProgressFn = Callable[[float, str], None]


@dataclass(frozen=True)
class JobContext:
    """What a job function gets besides its inputs: progress reporting and the registry's callables."""

    job_id: str
    progress: ProgressFn
    strategies: Mapping[str, Callable[..., Any]] = field(default_factory=dict)
    verifier: Callable[..., Any] | None = None


JobFn = Callable[[dict[str, Any], JobContext], dict[str, Any]]


@dataclass(frozen=True)
class DriftPrediction:
    """Ground-track position predicted with the planned maneuvers by a named model (SI, s since epoch)."""

    model: str
    t_s: np.ndarray
    drift_m: np.ndarray
    mean_a_offset_m: np.ndarray


@dataclass(frozen=True)
class PlanOutcome:
    """What a strategy returns: the plan, the scenario it planned, and optionally a drift prediction."""

    plan: Plan
    scenario: Case | None = None
    prediction: DriftPrediction | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    # the strategy's own open-loop truth run of exactly ``plan.maneuvers`` (analytics.targeting.TruthRun); the
    # verifier reuses it only when its burns are bit for bit the ones it would execute
    truth_run: Any = None
    ltdn: LtdnPlan | None = None  # out-of-plane maneuvers and the LTDN check (request.ltdn_band_min)


@dataclass(frozen=True)
class LtdnPlan:
    """The out-of-plane part of a plan (analytics.ltdn_plan): the schedule and the presented LTDN block."""

    schedule: LtdnSchedule
    report: LtdnOut


StrategyFn = Callable[[PlanRequest], PlanOutcome]
VerifierFn = Callable[[PlanRequest, PlanOutcome], VerificationOut]
