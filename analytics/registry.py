"""The built-in registry: every strategy, the truth verifier and the job kinds."""

from __future__ import annotations

from analytics.jobs import budget_job, comparison_job
from analytics.plan_path import Registry
from analytics.strategies import constant_strategy, galski_strategy, kuga_strategy, milp_strategy, nlp_strategy
from analytics.verify import open_loop_truth_verifier


def default_registry() -> Registry:
    """The built-ins: the ``kuga`` strategy, ``nlp``/``milp``/``galski``/``constant`` (analytics/strategies.py),
    the open-loop truth verifier (analytics/verify.py) and the ``budget`` and ``comparison`` job kinds."""
    reg = Registry()
    reg.register_strategy("kuga", kuga_strategy)
    reg.register_job_kind("budget", budget_job, "propellant over N years, the scenario's strategy period by period")
    reg.register_job_kind("comparison", comparison_job, "the scenario planned by several strategies (plan level)")
    reg.register_strategy("nlp", nlp_strategy)
    reg.register_strategy("milp", milp_strategy)
    reg.register_strategy("galski", galski_strategy)  # closed loop on the truth: ~50 s per simulated year
    reg.register_strategy("constant", constant_strategy)
    reg.set_verifier(open_loop_truth_verifier)
    return reg
