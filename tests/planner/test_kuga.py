"""Kuga, Lopes & Rao (ISTS 1996) dead-band laws, checked against the paper's own equations, direct
numerical integration of Eq 7 and brute-force searches that do not use the closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from models.constants import OMEGA_EARTH, R_EARTH, SUN_MEAN_MOTION
from models.errors import InputError
from planner import kuga

DAY = 86400.0
A_CBERS = 7148865.0  # m, CBERS-3/4 mean semi-major axis (DESIGN.md)
EXAMPLE_DECAY = -5.7 / DAY  # m/s
EXAMPLE_DEADBAND = 7800.0  # m
REL = 1e-9
K_CBERS = 1.5 * (OMEGA_EARTH - SUN_MEAN_MOTION) * R_EARTH / A_CBERS

decays = st.floats(min_value=-60.0, max_value=-0.05).map(lambda d: d / DAY)
deadbands = st.floats(min_value=500.0, max_value=40000.0)
xis = st.floats(min_value=0.0, max_value=0.9)
epsilons = st.floats(min_value=0.0, max_value=80.0)
fractions = st.floats(min_value=0.0, max_value=1.0)


def track(t: np.ndarray | float, delta_a: float, adot: float, k: float = K_CBERS) -> np.ndarray:
    """Kuga Eq 7, written out here (not taken from the code under test)."""
    return k * (delta_a * np.asarray(t) + adot * np.asarray(t) ** 2 / 2.0)


def first_exit(delta_a: float, adot: float, deadband: float, horizon: float, n: int = 4001) -> float:
    """Brute force: first t > 0 where Eq 7 leaves [0, ΔL] (dense sampling + brentq); inf if never.

    Grazing the left boundary (the conservative corner touches ΔL exactly) is not an exit: the left
    boundary counts as crossed only beyond ΔL(1 + 1e-9), well above rounding."""
    deadband = deadband * (1.0 + 1e-9)
    ts = np.linspace(0.0, horizon, n)[1:]
    lv = track(ts, delta_a, adot)
    out = (lv < 0.0) | (lv > deadband)
    if not out.any():
        return math.inf
    j = int(np.argmax(out))
    lo = 0.0 if j == 0 else ts[j - 1]
    hi = ts[j]
    if lv[j] < 0.0:
        if delta_a <= 0.0:  # leaves at once through the right boundary
            return 0.0
        return brentq(lambda t: float(track(t, delta_a, adot)), max(lo, 1e-9 * hi), hi, xtol=1e-9, rtol=1e-13)
    return brentq(lambda t: float(track(t, delta_a, adot)) - deadband, lo, hi, xtol=1e-9, rtol=1e-13)


# --------------------------------------------------------------------------------------------------
# Eq 5/7 gain and the optimal law (Eqs 9-12)
# --------------------------------------------------------------------------------------------------
def test_drift_gain_matches_design_magnitude() -> None:
    # DESIGN.md: "1 m of semi-major-axis offset drifts the equator crossing ≈ 8.41 m/day" (Kuga Eq 5)
    assert kuga.drift_gain_per_s(A_CBERS) * DAY == pytest.approx(8.41, abs=0.005)
    assert kuga.drift_gain_per_s(A_CBERS) == pytest.approx(K_CBERS, rel=1e-15)


@pytest.mark.parametrize(
    ("decay_m_per_day", "deadband_m"),
    [(-5.7, 7800.0), (-1.0, 10000.0), (-25.0, 4000.0), (-0.2, 7800.0)],
)
def test_optimal_eq7_integrated_reaches_deadband_and_returns(
    decay_m_per_day: float, deadband_m: float
) -> None:
    """Kuga Eqs 7-12: integrate dL/dt = K(δa0 + ȧt) (Eq 5 with Eq 6) with the Eq 11 offset."""
    adot = decay_m_per_day / DAY
    law = kuga.optimal(adot, deadband_m, A_CBERS)

    def rhs(t: float, y: np.ndarray) -> list[float]:
        return [K_CBERS * (law.offset_m + adot * t)]

    def back_at_right(t: float, y: np.ndarray) -> float:
        return float(y[0])

    back_at_right.terminal = True  # type: ignore[attr-defined]
    back_at_right.direction = -1  # type: ignore[attr-defined]
    t_end = 1.5 * law.interval_s
    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        [0.0],
        method="DOP853",
        rtol=1e-13,
        atol=1e-9 * deadband_m,
        events=back_at_right,
        dense_output=True,
    )
    # ignore the t = 0 start (L = 0) if reported
    returns = [t for t in sol.t_events[0] if t > 1.0]
    assert returns, "track never returned to the right boundary"
    assert returns[0] == pytest.approx(law.interval_s, rel=REL)  # Eq 12
    ts = np.linspace(0.0, returns[0], 200001)
    lv = sol.sol(ts)[0]
    assert lv.max() == pytest.approx(deadband_m, rel=REL)  # Eq 10: max drift equals ΔL
    assert ts[int(np.argmax(lv))] == pytest.approx(law.peak_time_s, rel=1e-4)  # Eq 9
    assert lv.min() >= -1e-9 * deadband_m


def test_optimal_matches_printed_eq11_eq12() -> None:
    """Kuga Eq 11 δa0 = sqrt(−(4/3) ā ȧ ΔL/(Ω R)) and Eq 12 Δt = 2 sqrt(−(4/3) ā ΔL/(ȧ Ω R))."""
    om = OMEGA_EARTH - SUN_MEAN_MOTION
    adot, dl = EXAMPLE_DECAY, EXAMPLE_DEADBAND
    law = kuga.optimal(adot, dl, A_CBERS)
    assert law.offset_m == pytest.approx(
        math.sqrt(-4.0 / 3.0 * A_CBERS * adot * dl / (om * R_EARTH)), rel=1e-14
    )
    assert law.interval_s == pytest.approx(
        2.0 * math.sqrt(-4.0 / 3.0 * A_CBERS * dl / (adot * om * R_EARTH)), rel=1e-14
    )
    assert law.peak_time_s == pytest.approx(-law.offset_m / adot, rel=1e-14)  # Eq 9


def test_example_figures() -> None:
    """Example decay −5.7 m/day, dead-band 7800 m (CBERS ā): δa0 ≈ 102.83 m, Δt ≈ 36.08 days (Eqs 11, 12)."""
    law = kuga.optimal(EXAMPLE_DECAY, EXAMPLE_DEADBAND, A_CBERS)
    assert law.offset_m == pytest.approx(102.834, abs=1e-3)
    assert law.interval_s / DAY == pytest.approx(36.082, abs=1e-3)
    d = law.to_dict()
    assert d["offset_m"] == law.offset_m and d["interval_days"] == pytest.approx(36.082, abs=1e-3)


# --------------------------------------------------------------------------------------------------
# conservative law (Eqs 13-20)
# --------------------------------------------------------------------------------------------------
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(adot=decays, dl=deadbands, xi=xis, eps=epsilons, fa=fractions, fd=fractions)
def test_conservative_track_inside_deadband_and_cycle_within_bounds(
    adot: float, dl: float, xi: float, eps: float, fa: float, fd: float
) -> None:
    """Kuga Eqs 13-19: any ȧ_eff ∈ [ȧ(1+ξ), ȧ(1−ξ)], δa_eff ∈ [δa_c−ε, δa_c+ε] keeps L in [0, ΔL]
    (Eq 17) and its cycle in [Δt_min, Δt_max] (Eq 20 as re-derived)."""
    law = kuga.conservative(adot, dl, xi, eps, A_CBERS)
    assume(not law.degenerate and law.offset_m - eps > 1e-6 * law.offset_m)
    a_eff = adot * (1.0 - xi + 2.0 * xi * fa)
    d_eff = law.offset_m - eps + 2.0 * eps * fd
    t_ret = brentq(lambda t: float(track(t, d_eff, a_eff)), -d_eff / a_eff, -4.0 * d_eff / a_eff, rtol=1e-14)
    ts = np.linspace(0.0, t_ret, 20001)
    lv = track(ts, d_eff, a_eff)
    assert lv.max() <= dl * (1.0 + 1e-9)
    assert lv.min() >= -1e-9 * dl
    assert law.min_interval_s * (1.0 - 1e-9) <= t_ret <= law.max_interval_s * (1.0 + 1e-9)


@settings(max_examples=100, deadline=None)
@given(adot=decays, dl=deadbands, xi=xis, eps=epsilons)
def test_conservative_bounds_attained_at_corners(adot: float, dl: float, xi: float, eps: float) -> None:
    """Kuga Eq 20 (corrected, DESIGN.md): Δt_min = (√(1−ξ) − 2ε/δa0)/(1+ξ)·Δt at (δa_c−ε, ȧ(1+ξ)),
    Δt_max = Δt/√(1−ξ) at (δa_c+ε, ȧ(1−ξ)), where the peak equals ΔL (Eq 16)."""
    law = kuga.conservative(adot, dl, xi, eps, A_CBERS)
    opt = kuga.optimal(adot, dl, A_CBERS)
    assume(not law.degenerate and law.offset_m - eps > 1e-6 * law.offset_m)
    assert law.offset_m == pytest.approx(math.sqrt(1.0 - xi) * opt.offset_m - eps, rel=1e-12)  # Eq 18
    design_min = (math.sqrt(1.0 - xi) - 2.0 * eps / opt.offset_m) / (1.0 + xi) * opt.interval_s
    assert law.min_interval_s == pytest.approx(design_min, rel=1e-9, abs=1e-6)
    assert law.max_interval_s == pytest.approx(opt.interval_s / math.sqrt(1.0 - xi), rel=1e-12)
    # corners, by root finding on Eq 7 itself
    d_lo, a_fast = law.offset_m - eps, adot * (1.0 + xi)
    t_min = brentq(lambda t: float(track(t, d_lo, a_fast)), -d_lo / a_fast, -3.0 * d_lo / a_fast, rtol=1e-14)
    assert t_min == pytest.approx(law.min_interval_s, rel=1e-9)
    d_hi, a_slow = law.offset_m + eps, adot * (1.0 - xi)
    t_max = brentq(lambda t: float(track(t, d_hi, a_slow)), -d_hi / a_slow, -3.0 * d_hi / a_slow, rtol=1e-14)
    assert t_max == pytest.approx(law.max_interval_s, rel=1e-9)
    ts = np.linspace(0.0, t_max, 200001)
    assert track(ts, d_hi, a_slow).max() == pytest.approx(dl, rel=1e-9)


def test_conservative_degenerate_is_flagged_not_negative() -> None:
    """Kuga (after Eq 20): δa0√(1−ξ) < 2ε degenerates; Δt_min would be negative."""
    opt = kuga.optimal(EXAMPLE_DECAY, EXAMPLE_DEADBAND, A_CBERS)
    xi = 0.3
    eps = 0.6 * math.sqrt(1.0 - xi) * opt.offset_m  # 2ε > δa0√(1−ξ)
    law = kuga.conservative(EXAMPLE_DECAY, EXAMPLE_DEADBAND, xi, eps, A_CBERS)
    assert law.degenerate
    assert law.min_interval_s == 0.0
    assert law.max_interval_s > 0.0 and math.isfinite(law.max_interval_s)
    # the worst realisation really does leave through the right boundary at once
    assert (
        first_exit(law.offset_m - eps, EXAMPLE_DECAY * (1 + xi), EXAMPLE_DEADBAND, law.max_interval_s) == 0.0
    )
    assert not kuga.conservative(
        EXAMPLE_DECAY, EXAMPLE_DEADBAND, xi, 0.4 * math.sqrt(0.7) * opt.offset_m, A_CBERS
    ).degenerate


# --------------------------------------------------------------------------------------------------
# left-boundary law (Eqs 37-43)
# --------------------------------------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(adot=decays, dl=deadbands, xi=xis, eps=epsilons, fa=fractions, fd=fractions)
def test_left_boundary_never_overshoots_and_cycle_bounds(
    adot: float, dl: float, xi: float, eps: float, fa: float, fd: float
) -> None:
    """Kuga Eqs 37-43: with δa_L = −ε (Eq 40) no realisation passes the left boundary, and the time to
    cross the dead-band to the right boundary (L' = −ΔL) lies in [Δt_L,min, Δt_L,max]."""
    law = kuga.left_boundary(adot, dl, xi, eps, A_CBERS)
    assert law.offset_m == -eps  # Eq 40
    a_eff = adot * (1.0 - xi + 2.0 * xi * fa)
    d_eff = law.offset_m - eps + 2.0 * eps * fd

    def lprime(t: float) -> float:
        return float(track(t, d_eff, a_eff))

    t_cross = brentq(lambda t: lprime(t) + dl, 0.0, 2.0 * law.max_interval_s, rtol=1e-14)
    ts = np.linspace(0.0, t_cross, 20001)
    assert track(ts, d_eff, a_eff).max() <= 1e-9 * dl  # never beyond the left boundary
    assert law.min_interval_s * (1 - 1e-9) <= t_cross <= law.max_interval_s * (1 + 1e-9)


@settings(max_examples=100, deadline=None)
@given(adot=decays, dl=deadbands, xi=xis, eps=epsilons)
def test_left_boundary_eq42_eq43(adot: float, dl: float, xi: float, eps: float) -> None:
    """Printed Eq 42 value and Eq 43 value Δt/(2√(1−ξ)) = Δt_max/2, with the conditions L' = −ΔL."""
    law = kuga.left_boundary(adot, dl, xi, eps, A_CBERS)
    opt = kuga.optimal(adot, dl, A_CBERS)
    cons = kuga.conservative(adot, dl, xi, eps, A_CBERS)
    r = eps / opt.offset_m
    eq42 = (math.sqrt(r * r + (1.0 + xi) / 4.0) - r) / (1.0 + xi) * opt.interval_s
    assert law.min_interval_s == pytest.approx(eq42, rel=1e-9)
    assert law.max_interval_s == pytest.approx(opt.interval_s / (2.0 * math.sqrt(1.0 - xi)), rel=1e-12)
    assert law.max_interval_s == pytest.approx(cons.max_interval_s / 2.0, rel=1e-12)
    # corner realisations, by root finding on Eqs 37/38
    t_fast = brentq(
        lambda t: float(track(t, -2.0 * eps, adot * (1 + xi))) + dl, 0.0, 2.0 * law.max_interval_s, rtol=1e-14
    )
    t_slow = brentq(
        lambda t: float(track(t, 0.0, adot * (1 - xi))) + dl, 0.0, 2.0 * law.max_interval_s, rtol=1e-14
    )
    assert t_fast == pytest.approx(law.min_interval_s, rel=1e-9)
    assert t_slow == pytest.approx(law.max_interval_s, rel=1e-9)


# --------------------------------------------------------------------------------------------------
# relaxed law (Eqs 21-36 reconstructed; Eqs 44, 45)
# --------------------------------------------------------------------------------------------------
def guaranteed_cycle_brute(delta_r: float, adot: float, dl: float, xi: float, eps: float) -> float:
    """Worst first-exit time over a 5 x 5 grid of realisations (incl. the corners) of the uncertainty box."""
    worst = math.inf
    for fa in np.linspace(0.0, 1.0, 5):
        for fd in np.linspace(0.0, 1.0, 5):
            a_eff = adot * (1.0 - xi + 2.0 * xi * fa)
            d_eff = delta_r - eps + 2.0 * eps * fd
            horizon = max(2.5 * abs(d_eff / a_eff), 1.0)
            worst = min(worst, first_exit(d_eff, a_eff, dl, horizon))
    return worst


RELAXED_CASES = [
    # (decay m/day, deadband m, ξ, ε m): case B (relaxation helps) and case A (conservative is best)
    (-5.7, 7800.0, 0.5, 20.0),
    (-5.7, 7800.0, 0.3, 60.0),  # degenerate conservative
    (-0.5, 7800.0, 0.2, 10.0),
    (-5.7, 7800.0, 0.4, 0.0),  # ε = 0, ξ > 1/3: case B
    (-5.7, 7800.0, 0.1, 2.0),  # case A
    (-20.0, 5000.0, 0.2, 5.0),  # case A
]


@pytest.mark.parametrize(("decay_m_per_day", "dl", "xi", "eps"), RELAXED_CASES)
def test_relaxed_offset_is_the_maximiser_by_grid_search(
    decay_m_per_day: float, dl: float, xi: float, eps: float
) -> None:
    """Reconstructed Eqs 27-32: δa_r maximises the guaranteed cycle min(t_R, t_L); grid search on
    brute-force exit times over the uncertainty box."""
    adot = decay_m_per_day / DAY
    law = kuga.relaxed(adot, dl, xi, eps, A_CBERS)
    opt = kuga.optimal(adot, dl, A_CBERS)
    grid = np.linspace(eps, 1.6 * opt.offset_m + 2.0 * eps, 321)
    values = np.array([guaranteed_cycle_brute(float(d), adot, dl, xi, eps) for d in grid])
    step = grid[1] - grid[0]
    best = float(values.max())
    # no grid offset beats the law's guaranteed cycle (up to the root-finding tolerance)
    assert best <= law.interval_s * (1.0 + 1e-7)
    # the law's own offset achieves its claimed cycle (brute force), and the grid optimum is close
    assert guaranteed_cycle_brute(law.offset_m, adot, dl, xi, eps) == pytest.approx(law.interval_s, rel=1e-6)
    assert abs(float(grid[int(values.argmax())]) - law.offset_m) <= 1.01 * step
    assert best >= law.interval_s * (1.0 - 0.05)
    cons = kuga.conservative(adot, dl, xi, eps, A_CBERS)
    assert law.interval_s >= cons.min_interval_s * (1.0 - 1e-12)
    if law.relaxes_conservative:
        assert law.offset_m > cons.offset_m
        assert law.right_return_s == pytest.approx(law.left_reach_s, rel=1e-12)
    else:
        assert law.offset_m == cons.offset_m and law.interval_s == cons.min_interval_s


@settings(max_examples=200, deadline=None)
@given(adot=decays, dl=deadbands, xi=xis, eps=epsilons)
def test_eq44_left_boundary_cycle_shorter_than_relaxed(adot: float, dl: float, xi: float, eps: float) -> None:
    """Kuga Eq 44: Δt_L,min < Δt_r; and the closed form satisfies |ȧ|ξT² + 2εT = ΔL/K (case B)."""
    assume(xi > 0.0 or eps > 0.0)
    rel = kuga.relaxed(adot, dl, xi, eps, A_CBERS)
    lb = kuga.left_boundary(adot, dl, xi, eps, A_CBERS)
    assert lb.min_interval_s < rel.interval_s
    if rel.relaxes_conservative:
        t = rel.interval_s
        d = dl / K_CBERS
        assert -adot * xi * t * t + 2.0 * eps * t == pytest.approx(d, rel=1e-9)
        assert t <= rel.infinite_limit_s * (1 + 1e-12)
        opt = kuga.optimal(adot, dl, A_CBERS)
        if xi > 1e-3:  # normalised form of docs/relaxed_strategy.md (cancels for tiny ξ)
            r = eps / opt.offset_m
            assert t / opt.interval_s == pytest.approx(
                (math.sqrt(r * r + xi / 2.0) - r) / (2.0 * xi), rel=1e-7
            )


@pytest.mark.parametrize(("xi", "eps"), [(0.2, 5.0), (0.5, 20.0), (0.05, 1.0), (0.0, 3.0)])
def test_eq45_limits_as_decay_vanishes(xi: float, eps: float) -> None:
    """Kuga Eq 45: as ȧ → 0, Δt_L,min → Δt_inf = ΔL/(2Kε); the relaxed Δt_r tends to the same limit."""
    dl = EXAMPLE_DEADBAND
    dt_inf = dl / (2.0 * K_CBERS * eps)
    errs_l, errs_r = [], []
    for scale in [1.0, 1e-2, 1e-4, 1e-6, 1e-8]:
        adot = EXAMPLE_DECAY * scale
        lb = kuga.left_boundary(adot, dl, xi, eps, A_CBERS)
        rel = kuga.relaxed(adot, dl, xi, eps, A_CBERS)
        assert lb.infinite_limit_s == pytest.approx(dt_inf, rel=1e-12)
        assert rel.infinite_limit_s == pytest.approx(dt_inf, rel=1e-12)
        errs_l.append(abs(lb.min_interval_s / dt_inf - 1.0))
        errs_r.append(abs(rel.interval_s / dt_inf - 1.0))
    assert errs_l[-1] < 1e-5
    assert errs_r[-1] < 1e-5
    assert all(b <= a for a, b in zip(errs_l, errs_l[1:], strict=False))
    assert all(b <= a + 1e-15 for a, b in zip(errs_r, errs_r[1:], strict=False))


# --------------------------------------------------------------------------------------------------
# selection
# --------------------------------------------------------------------------------------------------
def test_select_optimal_when_exact() -> None:
    """Kuga Eqs 11-12: with ξ = ε = 0 the optimal law is the choice."""
    sel = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.0, 0.0, A_CBERS, 10 * DAY)
    assert sel.strategy == "optimal" and sel.feasible
    assert sel.offset_m == pytest.approx(sel.optimal.offset_m)
    assert sel.guaranteed_interval_s == pytest.approx(sel.optimal.interval_s)
    too_long = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.0, 0.0, A_CBERS, 40 * DAY)
    assert too_long.strategy == "none" and not too_long.feasible and too_long.infeasibility is not None
    assert too_long.infeasibility.shortfall == pytest.approx(40 * DAY - sel.optimal.interval_s)


def test_select_conservative_then_relaxed_then_none() -> None:
    """Kuga Eqs 18-20 (conservative), Eq 44 (relaxed is bounded by Δt_L,min)."""
    sel = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.1, 2.0, A_CBERS, 20 * DAY)
    assert sel.strategy == "conservative"
    assert sel.offset_m == sel.conservative.offset_m
    assert sel.guaranteed_interval_s == sel.conservative.min_interval_s

    # ξ = 0.5, ε = 20 m: conservative Δt_min ≈ 7.7 d, relaxed Δt_r ≈ 12.3 d, Δt_L,min ≈ 10.8 d
    sel = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.5, 20.0, A_CBERS, 10 * DAY)
    assert sel.strategy == "relaxed"
    assert sel.offset_m == sel.relaxed.offset_m
    assert sel.guaranteed_interval_s == pytest.approx(sel.left_boundary.min_interval_s)
    assert "Eq 44" in sel.reason

    sel = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.5, 20.0, A_CBERS, 11.5 * DAY)
    assert sel.strategy == "none" and sel.infeasibility is not None
    assert sel.infeasibility.constraint == "left_boundary_min_cycle"
    assert sel.offset_m is None and sel.guaranteed_interval_s is None

    sel = kuga.select_strategy(
        EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.5, 20.0, A_CBERS, 11.5 * DAY, at_left_boundary=True
    )
    assert sel.strategy == "none"
    sel = kuga.select_strategy(
        EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.5, 20.0, A_CBERS, 10 * DAY, at_left_boundary=True
    )
    assert sel.strategy == "left-boundary" and sel.offset_m == -20.0


def test_select_huge_epsilon_is_explicit_no_feasible() -> None:
    """Kuga (after Eq 20): a huge ε degenerates every right-boundary law; result, not exception."""
    sel = kuga.select_strategy(EXAMPLE_DECAY, EXAMPLE_DEADBAND, 0.2, 5000.0, A_CBERS, 1 * DAY)
    assert sel.strategy == "none" and not sel.feasible
    assert sel.conservative.degenerate
    assert "degenerate" in sel.reason
    text = json.dumps(sel.to_dict(), allow_nan=False)
    assert "NaN" not in text


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"decay_rate_mps": 0.0}, "decay_rate_mps"),
        ({"decay_rate_mps": 1e-5}, "decay_rate_mps"),
        ({"decay_rate_mps": math.nan}, "decay_rate_mps"),
        ({"decay_rate_mps": -math.inf}, "decay_rate_mps"),
        ({"deadband_m": 0.0}, "deadband_m"),
        ({"deadband_m": -10.0}, "deadband_m"),
        ({"deadband_m": math.inf}, "deadband_m"),
        ({"xi": 1.0}, "xi"),
        ({"xi": 1.5}, "xi"),
        ({"xi": -0.01}, "xi"),
        ({"epsilon_m": -1.0}, "epsilon_m"),
        ({"epsilon_m": 1e7}, "epsilon_m"),
        ({"a_ref_m": 6.0e6}, "a_ref_m"),
        ({"a_ref_m": math.nan}, "a_ref_m"),
        ({"min_cycle_s": -1.0}, "min_cycle_s"),
        ({"min_cycle_s": math.nan}, "min_cycle_s"),
        ({"xi": True}, "xi"),
        ({"epsilon_m": "5"}, "epsilon_m"),
    ],
)
def test_bad_inputs_raise_input_error_naming_the_field(kwargs: dict[str, object], field: str) -> None:
    """Bad input is an exception (DESIGN.md conventions), naming field, value and range."""
    args: dict[str, object] = {
        "decay_rate_mps": EXAMPLE_DECAY,
        "deadband_m": EXAMPLE_DEADBAND,
        "xi": 0.1,
        "epsilon_m": 2.0,
        "a_ref_m": A_CBERS,
        "min_cycle_s": DAY,
    }
    args.update(kwargs)
    with pytest.raises(InputError, match=field):
        kuga.select_strategy(**args)  # type: ignore[arg-type]
    assert issubclass(InputError, ValueError)


@settings(max_examples=300, deadline=None)
@given(
    adot=decays,
    dl=deadbands,
    xi=xis,
    eps=st.floats(min_value=0.0, max_value=5000.0),
    min_cycle_days=st.floats(min_value=0.0, max_value=200.0),
)
def test_never_nan_never_negative(
    adot: float, dl: float, xi: float, eps: float, min_cycle_days: float
) -> None:
    """No law (Eqs 11-45) returns NaN or a negative interval; every dict is strict JSON."""
    sel = kuga.select_strategy(adot, dl, xi, eps, A_CBERS, min_cycle_days * DAY)
    laws = [sel.optimal, sel.conservative, sel.relaxed, sel.left_boundary]
    for law in laws:
        for name, value in vars(law).items():
            if isinstance(value, float):
                assert not math.isnan(value), name
                if name.endswith("_s"):
                    assert value >= 0.0, name
    json.dumps(sel.to_dict(), allow_nan=False)
    if sel.feasible:
        assert sel.guaranteed_interval_s is not None and sel.guaranteed_interval_s >= min_cycle_days * DAY
    else:
        assert sel.infeasibility is not None and sel.infeasibility.shortfall >= 0.0
