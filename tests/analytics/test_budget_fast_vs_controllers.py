"""The fast model's laws (analytics/fast_model.py) against the closed loop's own controllers and closed forms.

Outside references: ``planner.kuga_control.KugaController`` (the closed loop's Kuga law: Eq 11 offset for the mean
decay over the cycle it predicts from the *whole* D'' forecast, drag and luni-solar, ``planner.ddot.PhysicsDdot``),
Galski & Orlando Eq 12 (``planner.galski.galski_delta_a_m``) with that D'', and the closed-form arc of a
receding-horizon minimum-fuel plan (``planner.mpc``: 90-day horizon, the Δa owed for the final drift rate) when a
full-depth arc outlasts the horizon. The fast model against closed-loop truth runs of every law is in
benchmarks/budget.py (results: benchmarks/results/budget.md); ``FAST_MODEL_ERROR`` must be that table's figures.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from analytics import fast_model as F
from models.constants import SECONDS_PER_DAY
from planner import kuga
from planner.galski import DriftEstimate, galski_delta_a_m
from planner.kuga_control import KugaController
from planner.mpc import MpcSettings
from tests.analytics.test_budget import MASS0_KG, REF, K, ideal_control

DAY = SECONDS_PER_DAY
one_centimetre = 0.01  # m
BUDGET_MD = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "budget.md"


def linear_basis(adot0_mps: float, tau_s: float, ddot_g_mps2: float, days: float = 400.0) -> F.DriftBasis:
    """Decay a_dot0 (1 + t/tau) (linear: the fast model's interpolation is exact) and a constant drag-free D''."""
    n = int(math.ceil(days * DAY / F.BASIS_STEP_S)) + 2
    t = np.arange(n) * F.BASIS_STEP_S
    return F.DriftBasis(step_s=F.BASIS_STEP_S, ddot_g_mps2=np.full(n, ddot_g_mps2), gain_per_s=-K,
                        ln_scales=np.array([0.0]), adot_mps=(adot0_mps * (1.0 + t / tau_s))[None, :], d0_m=0.0,
                        ddot0_mps=0.0, mass0_kg=MASS0_KG)


class LinearDdot:
    """The same D'' as a ``planner.ddot.DdotModel`` (what the closed loop's controllers read)."""

    def __init__(self, adot0_mps: float, tau_s: float, ddot_g_mps2: float) -> None:
        self.adot0, self.tau, self.g = adot0_mps, tau_s, ddot_g_mps2

    def ddot_mps2(self, t_s: float) -> float:
        return self.g + (-K) * self.adot0 * (1.0 + t_s / self.tau)

    def ddot_dot(self) -> float:
        return -K * self.adot0 / self.tau


def first_arc(ddot: LinearDdot, band: float) -> tuple[float, float]:
    """Closed form of the free first arc from D = 0, D' = 0: D(t) = c0 t²/2 + c1 t³/6 (D'' = c0 + c1 t); the
    time it reaches ``band`` (bisection on the cubic) and D' there."""
    c0, c1 = ddot.ddot_mps2(0.0), ddot.ddot_dot()
    lo, hi = 0.0, 400 * DAY
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if c0 * mid**2 / 2 + c1 * mid**3 / 6 < band:
            lo = mid
        else:
            hi = mid
    return lo, c0 * lo + c1 * lo**2 / 2


# a low-drag case (2019-like: drag D'' ~ 9 m/day², the luni-solar part -1.5 m/day²), D'' growing 50 % in 60 days
ADOT0 = -1.1 / DAY  # m/s
TAU = 120 * DAY
DDOT_G = -1.5 / DAY**2  # m/s²


@pytest.mark.parametrize("strategy", ["kuga", "galski"])
def test_first_burn_is_the_closed_loop_controllers(strategy: str) -> None:
    """The first burn's Δa is what the closed loop's controller commands at the same state: KugaController
    (Eq 11 for the mean decay over its predicted cycle, from the whole D'' forecast) and Galski Eq 12 with the
    whole D'' at the burn. The old fast model sized both from the drag D'' at the burn only (3-25 % too large
    here: the drag-free part is -1.5 of ~9 m/day², and Kuga's cycle sees D'' grow)."""
    band = 3900.0
    basis = linear_basis(ADOT0, TAU, DDOT_G)
    ctl = replace(ideal_control(band, strategy), gain_ctrl_per_s=-K)
    run = F.simulate_fast(basis, ctl, 200 * DAY)
    dd = LinearDdot(ADOT0, TAU, DDOT_G)
    t1, v1 = first_arc(dd, band)
    assert run.t_s[0] == pytest.approx(t1, abs=60.0)  # the trigger: D = D_max (no lags, no anticipation)
    t1 = float(run.t_s[0])
    v1 = dd.ddot_mps2(0.0) * t1 + dd.ddot_dot() * t1**2 / 2
    if strategy == "kuga":
        law = KugaController(REF, dd, -band, band, 3600.0, 3600.0)
        law._gain = -K  # the gain the fast control uses (ideal_control: Kuga's K)
        est = DriftEstimate(t_s=t1, d_bar_m=band, d_dot_bar_mps=v1, d_ddot_mps2=dd.ddot_mps2(t1), sigma_m=0.0,
                            predicted_next_m=math.nan, n_d_samples=100, n_ddot_samples=100)
        cmd = law._command(t1, est, "test")
        assert cmd is not None
        expected = cmd.delta_a_m
        drag_only = kuga.optimal(ADOT0 * (1.0 + t1 / TAU), 2 * band, REF.a_m).offset_m - v1 / -K
    else:
        expected = galski_delta_a_m(band, v1, dd.ddot_mps2(t1), -band, REF)
        drag_only = galski_delta_a_m(band, v1, -K * ADOT0 * (1.0 + t1 / TAU), -band, REF)
    assert run.delta_a_m[0] == pytest.approx(expected, abs=one_centimetre)
    assert abs(drag_only / expected - 1.0) > 0.02  # the case tells the two apart


def test_nlp_mpc_arc_is_cut_at_the_receding_horizon() -> None:
    """Constant D'' so low that a full-depth arc (top to bottom + reserve and back) outlasts nlp-mpc's 90-day
    horizon: one burn then holds the band over the whole horizon and the plan's smallest such burn (its cost is
    ΣΔa + the Δa owed for the final drift rate, the same for every plan; the regularisation picks the smallest
    burn) brings the arc back to the top at the horizon's end. Closed form for a parabola that leaves the top at
    -v⁺ and returns at the horizon H: v⁺ = D'' H / 2, depth D'' H² / 8, Δa = 2 v⁺ / |γ|; the cycle is H less the
    execution latency's share (the next top is lowered by the rise in 6000 s). The old fast model ran every arc
    to the bottom (cycles of 2 sqrt(2 depth / D'') ~ 116 days here)."""
    band = 3900.0
    decay = -0.53 / DAY  # m/s: D'' = K |a_dot| ~ 4.5 m/day², apex 4556 m below the top
    basis = linear_basis(decay, 1e12, 0.0)
    ctl = ideal_control(band, "nlp-mpc")
    run = F.simulate_fast(basis, ctl, 400 * DAY)
    ddot = K * abs(decay)
    h = MpcSettings(d_min_m=-band, d_max_m=band).horizon_s  # the closed loop's receding horizon
    full = 2 * math.sqrt(2 * (2 * band - ctl.bottom_reserve_m) / ddot)
    assert full > 1.2 * h
    v_top = ddot * h / 2
    cycles = np.diff(run.t_s)
    assert cycles.size >= 3
    np.testing.assert_allclose(cycles, h - ctl.top_latency_s, atol=0.1 * DAY)
    np.testing.assert_allclose(run.delta_a_m[1:], 2 * v_top / K, rtol=0.003)
    assert run.min_drift_m == pytest.approx(band - ddot * h**2 / 8, abs=0.01 * band)
    assert run.time_outside_band_s == 0.0


def _table_rows() -> dict[tuple[str, str], tuple[float, int, int]]:
    """(case, law) -> (propellant diff %, count CL, count fast) of budget.md's 'every strategy' table."""
    text = BUDGET_MD.read_text()
    sec = text.split("## Fast model vs closed-loop truth, every strategy", 1)[1].split("\n## ", 1)[0]
    out = {}
    for line in sec.splitlines():
        m = re.match(r"\| (.+?) \| (\S+) \| (\d+) / (\d+) \| [\d.]+ / [\d.]+ \| ([+-][\d.]+) % \|", line)
        if m:
            out[(m.group(1), m.group(2))] = (float(m.group(5)), int(m.group(3)), int(m.group(4)))
    return out


def test_fast_model_error_is_the_benchmark_table() -> None:
    """The error every budget states (FAST_MODEL_ERROR, in its provenance) is the benchmark's current table."""
    rows = _table_rows()
    assert rows, "no 'every strategy' table in benchmarks/results/budget.md"
    law_name = {"constant": "constant-amplitude"}
    for law, err in F.FAST_MODEL_ERROR.items():
        if law == "nlp":
            continue
        for case, prop, count in zip(err["cases"], err["propellant_diff_pct"], err["count_diff"], strict=True):
            row = rows.get((case, law_name.get(law, law)))
            if prop is None:
                assert row is None
                continue
            assert row is not None, (case, law)
            assert prop == pytest.approx(row[0], abs=0.005), (case, law)
            assert count == row[2] - row[1], (case, law)


def test_basis_drift_follows_the_cowell_truth_from_the_closed_loops_initial_state() -> None:
    """The fast model's free drift (D'_0 t + the double integral of D''_g + γ' a_dot) against the orbit-averaged D
    of the Cowell truth (J2..J6, NRLMSIS 2.1, Sun and Moon) from the closed loop's initial state
    (``initial_state_on_reference``), 10 days from 2019-01-01: the mean-element model's D'_0 alone is 5.9 m/day
    off (60 m at day 10; the first burn of 2019 then came 0.8 days late in every law); with the truth's initial
    rate (``truth_rate_offset``) the two stay within 5 m."""
    from analytics import targeting
    from analytics.budget import BudgetSpec, build_basis, load_budget_profile
    from analytics.scenario import load_profile
    from models.truth import default_truth, initial_state_on_reference

    days = 10.0
    prof = load_profile("2019", None, days)
    spec = BudgetSpec(years=days * DAY / 365.25 / DAY, samples=1, seed=1, start=prof.start, profile=prof,
                      deadband_m=3900.0, strategy="galski", solar_uncertainty=False, geomagnetic_storms=False)
    basis = build_basis(spec, load_budget_profile(spec), np.array([0.0]))
    ini = initial_state_on_reference(spec.ref, prof.start)
    truth = default_truth(spec.sat, prof.start, prof, spec.ref)
    run = targeting.execute(truth, ini.y0, ini.track, float(ini.mean.u_rad), (), days * DAY, sample_s=600.0)
    tb = np.arange(basis.n) * basis.step_s
    dd = basis.ddot_g_mps2 + basis.gain_per_s * F.sample_adot(basis, None)
    h = basis.step_s
    i1 = np.concatenate(([0.0], np.cumsum(0.5 * h * (dd[:-1] + dd[1:]))))
    i2 = np.concatenate(([0.0], np.cumsum(h * i1[:-1] + h * h * (2.0 * dd[:-1] + dd[1:]) / 6.0)))
    model = basis.d0_m + basis.ddot0_mps * run.t_s + np.interp(run.t_s, tb, i2)
    late = run.t_s >= 2 * DAY  # the first orbit-average window is one-sided
    assert np.max(np.abs(run.drift_m[late] - model[late])) < 5.0
