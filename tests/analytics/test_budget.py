"""Fuel budgets (analytics/budget.py) and the fast controlled-drift model (analytics/fast_model.py) against
independent closed forms (Kuga, Lopes & Rao 1996, Eqs 11-12; Tsiolkovsky's rocket equation), Monte Carlo determinism
on a two-worker Dask LocalCluster, percentiles, and input validation before any work.

The fast model against the closed-loop truth simulator is a benchmark (benchmarks/budget.py), not a
test: one simulated year takes ~45 s.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from analytics import budget as B
from analytics import cli_support
from analytics import fast_model as F
from models.constants import G0, SECONDS_PER_DAY
from models.errors import InputError
from models.reference import design_reference
from planner import kuga

REF = design_reference(14, 9, 26, 10.5)
K = kuga.drift_gain_per_s(REF.a_m)  # Kuga Eq 5/7 gain, 1/s
DECAY_MPS = -5.7 / SECONDS_PER_DAY  # m/s, ~ the moderate profile's mean decay (Galski & Orlando sec. 3)
MASS0_KG = 1450.0  # CBERS-1/2 (INPE)
ISP_S = 215.0  # models/satellite.preset('cbers')

# physically named tolerances
one_millisecond = 1e-3  # s
one_micrometre = 1e-6  # m
relative_1e12 = 1e-12

SMALL = {"years": 0.25, "samples": 24, "seed": 7, "start": "2001-01-01", "profile": "moderate", "chunk_size": 5,
         "deadband_m": 500.0}


def constant_basis(decay_mps: float = DECAY_MPS, days: float = 366.0) -> F.DriftBasis:
    """A basis with a constant decay rate and no drag-free D'': the setting of Kuga's analytic laws."""
    n = int(math.ceil(days * SECONDS_PER_DAY / F.BASIS_STEP_S)) + 2
    return F.DriftBasis(step_s=F.BASIS_STEP_S, ddot_g_mps2=np.zeros(n), gain_per_s=-K, ln_scales=np.array([0.0]),
                        adot_mps=np.full((1, n), decay_mps), d0_m=0.0, ddot0_mps=0.0, mass0_kg=MASS0_KG)


def ideal_control(deadband_m: float, strategy: str = "kuga") -> F.FastControl:
    """No lags, no noise, no anticipation, no warm-up, the same gain as Kuga's K, drag not scaled by mass."""
    spec = B.BudgetSpec(years=1.0, samples=1, deadband_m=deadband_m, strategy=strategy, start="2001-01-01",
                        profile="moderate", smoothing_lag=False)
    ctl = B.control_for(spec, noise=False)
    return replace(ctl, anticipation_s=0.0, first_obs_s=0.0, warmup_s=0.0, gain_ctrl_per_s=-K,
                   drag_scales_with_mass=False, isp_s=ISP_S)


def kuga_brute_force(deadband_m: float, horizon_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Burn epochs and Delta a from Kuga's closed forms alone (constant decay rate, dead-band 2 D_max):
    the first arc is the free parabola D = K|a_dot| t^2 / 2 from the centre to D_max; there the offset
    goes from a_dot t1 to the Eq 11 offset da0; every later cycle lasts Eq 12's Delta t = 2 da0/|a_dot|
    and moves the offset from -da0 to +da0."""
    law = kuga.optimal(DECAY_MPS, 2.0 * deadband_m, REF.a_m)
    ddot = K * abs(DECAY_MPS)
    t1 = math.sqrt(2.0 * deadband_m / ddot)
    times = [t1]
    das = [law.offset_m - DECAY_MPS * t1]
    while times[-1] + law.interval_s < horizon_s:
        times.append(times[-1] + law.interval_s)
        das.append(2.0 * law.offset_m)
    return np.array(times), np.array(das)


@pytest.mark.parametrize("deadband_m", [3900.0, 100.0])
def test_fast_model_matches_kuga_closed_forms_for_constant_decay(deadband_m: float) -> None:
    """Kuga Eq 12 count x Eq 11 offsets (independent closed forms) vs the fast model's integration."""
    horizon = B.JULIAN_YEAR_S
    run = F.simulate_fast(constant_basis(), ideal_control(deadband_m), horizon)
    t_ref, da_ref = kuga_brute_force(deadband_m, horizon)
    assert run.maneuver_count == t_ref.size
    np.testing.assert_allclose(run.t_s, t_ref, rtol=0, atol=one_millisecond * 1e3)  # 1 s over a year
    np.testing.assert_allclose(run.delta_a_m, da_ref, rtol=1e-6)
    # the track touches D_min = -D_max once per cycle and never leaves the band
    assert run.min_drift_m >= -deadband_m - 0.1
    assert run.max_drift_m <= deadband_m + 0.1
    assert run.time_outside_band_s == 0.0


def test_galski_equals_kuga_on_the_boundary() -> None:
    """With the burn exactly at D_max, Galski Eq 12 (D-dot+ = -sqrt(2 D-ddot (D_max - D_min))) is
    Kuga's Eq 11 offset: same epochs and sizes."""
    horizon = B.JULIAN_YEAR_S
    a = F.simulate_fast(constant_basis(), ideal_control(3900.0, "kuga"), horizon)
    g = F.simulate_fast(constant_basis(), ideal_control(3900.0, "galski"), horizon)
    np.testing.assert_allclose(g.t_s, a.t_s, atol=1.0)
    np.testing.assert_allclose(g.delta_a_m, a.delta_a_m, rtol=1e-6)


def test_rocket_equation_with_decreasing_mass_matches_hand_computation() -> None:
    """Tsiolkovsky burn by burn: dm_k = m_k (1 - exp(-dV_k / (g0 Isp))), m_{k+1} = m_k - dm_k; the
    total equals m0 (1 - exp(-sum dV / (g0 Isp))) and is below the constant-mass sum."""
    run = F.simulate_fast(constant_basis(), ideal_control(100.0), B.JULIAN_YEAR_S)
    assert run.maneuver_count > 50
    ve = G0 * ISP_S
    m = MASS0_KG
    hand = []
    for k, dv in enumerate(run.dv_mps):
        # Galski Eq 14: dV = V Delta a / (2 a)
        assert dv == pytest.approx(REF.speed_mps * run.delta_a_m[k] / (2.0 * REF.a_m), rel=relative_1e12)
        dm = m * (1.0 - math.exp(-dv / ve))
        hand.append(dm)
        m -= dm
    np.testing.assert_allclose(run.propellant_kg, hand, rtol=relative_1e12)
    total = MASS0_KG * (1.0 - math.exp(-run.total_dv_mps / ve))
    assert run.total_propellant_kg == pytest.approx(total, rel=1e-11)
    constant_mass = float(np.sum(MASS0_KG * (1.0 - np.exp(-run.dv_mps / ve))))
    assert run.total_propellant_kg < constant_mass
    # a worked number: 1 m/s from 1450 kg at 215 s burns 1450 (1 - e^(-1/2108.43)) = 0.68756 kg
    assert MASS0_KG * (1.0 - math.exp(-1.0 / (9.80665 * 215.0))) == pytest.approx(0.68756, abs=1e-5)


def test_drag_grows_as_mass_decreases() -> None:
    """B = C_D A / m: with the mass effect on, the same decay table gives slightly shorter cycles."""
    base = ideal_control(100.0)
    off = F.simulate_fast(constant_basis(), base, B.JULIAN_YEAR_S)
    on = F.simulate_fast(constant_basis(), replace(base, drag_scales_with_mass=True), B.JULIAN_YEAR_S)
    assert on.total_propellant_kg > off.total_propellant_kg
    assert on.total_propellant_kg / off.total_propellant_kg - 1.0 < 1e-3  # < 1 kg of 1450 kg: < 0.1 %


def test_forecast_error_model_from_the_celestrak_record() -> None:
    """Non-decreasing with lead, of the size published for smoothed-cycle predictions (10-30 % in
    F10.7 beyond a year); the monthly scatter about the 13-month smoothed cycle ~ 5-15 %."""
    m = B.forecast_error_model()
    s = m.sigma_level
    assert np.all(np.diff(s) >= 0.0)
    assert 0.02 < s[0] < 0.12
    assert 0.08 < s[12] < 0.3
    assert 0.15 < s[60] < 0.5
    assert 0.05 < m.sigma_month < 0.15
    assert 0.0 < m.phi_month < 0.9
    assert m.cycles >= 5


@pytest.fixture(scope="module")
def clients():  # type: ignore[no-untyped-def]
    with cli_support.dask_client(n_workers=1) as one, cli_support.dask_client(n_workers=2) as two:
        yield one, two


def test_identical_results_whatever_the_worker_count(clients) -> None:  # type: ignore[no-untyped-def]
    """Samples seeded from SeedSequence(seed).spawn only: 1 worker, 2 workers and no Dask agree exactly."""
    one, two = clients
    spec = B.BudgetSpec(**SMALL)  # type: ignore[arg-type]
    r1 = B.run_budget(spec, client=one)
    r2 = B.run_budget(spec, client=two)
    r0 = B.run_budget(replace(spec, chunk_size=24))  # in this process, one chunk
    for key, arr in r1.samples.items():
        assert np.array_equal(arr, r2.samples[key]), key
        assert np.array_equal(arr, r0.samples[key]), key
    assert np.array_equal(r1.nominal.t_s, r2.nominal.t_s)
    d1, d2 = r1.to_dict(), r2.to_dict()
    assert d1["propellant_kg"] == d2["propellant_kg"] and d1["per_year"] == d2["per_year"]

    out = d1
    for key in ("propellant_kg", "dv_mps"):
        p = out[key]
        assert all(math.isfinite(p[q]) for q in ("p50", "p90", "p99"))
        assert 0.0 < p["p50"] <= p["p90"] <= p["p99"] <= p["max"]
    assert out["samples"] == SMALL["samples"]
    assert len(out["per_year"]) == 1
    y = out["per_year"][0]["propellant_kg"]
    assert y["p50"] <= y["p90"] <= y["p99"]
    # a different seed gives different samples (the seed is used)
    r3 = B.run_budget(replace(spec, seed=8), client=two)
    assert not np.array_equal(r3.samples["propellant_kg"], r1.samples["propellant_kg"])
    fan = out["cumulative_propellant_kg"]
    assert fan["t_days"][0] == 0.0 and len(fan["p50"]) == len(fan["t_days"])
    assert np.all(np.diff(fan["p50"]) >= 0.0)


def test_cli_support_budget_and_fan_chart(clients, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, two = clients
    out = cli_support.run_budget(scheduler=two.scheduler.address, progress=False, **SMALL)  # type: ignore[arg-type]
    for key in ("propellant_kg", "dv_mps", "per_year", "samples", "wall_s"):
        assert key in out
    assert set(out["propellant_kg"]) >= {"p50", "p90", "p99"}
    json.dumps(out, allow_nan=False)  # the CLI prints it
    spec = B.BudgetSpec(**{**SMALL, "samples": 8})  # type: ignore[arg-type]
    res = B.run_budget(spec, client=two)
    png = B.fan_chart(res, str(tmp_path / "fan.png"))
    assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("field", "value"), [
    ("samples", 0), ("samples", B.MAX_SAMPLES + 1), ("samples", 2.5), ("years", 0.0), ("years", -1.0),
    ("years", B.MAX_YEARS + 1), ("strategy", "bang-bang"), ("deadband_m", 0.0), ("deadband_m", math.nan),
    ("seed", -1), ("start", "2001-13-01"),
])
def test_bad_inputs_fail_before_any_work(monkeypatch: pytest.MonkeyPatch, field: str, value: object) -> None:
    def no_cluster(*args: object, **kwargs: object) -> None:
        raise AssertionError("a cluster was started before the input was validated")

    monkeypatch.setattr(cli_support, "dask_client", no_cluster)
    kwargs = {"years": 1.0, "samples": 10, "seed": 1, field: value}
    with pytest.raises(InputError) as exc:
        cli_support.run_budget(progress=False, **kwargs)  # type: ignore[arg-type]
    assert field in str(exc.value)


def test_horizon_beyond_the_celestrak_predictions_fails_before_any_work(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli_support, "dask_client", lambda *a, **k: (_ for _ in ()).throw(AssertionError()))
    with pytest.raises(InputError, match="CelesTrak"):
        cli_support.run_budget(years=5.0, samples=10, start="2040-01-01", progress=False)
    with pytest.raises(InputError, match="options"):
        cli_support.run_budget(years=1.0, samples=10, colour="blue", progress=False)
    with pytest.raises(InputError, match="scheduler"):
        cli_support.run_budget(years=1.0, samples=10, scheduler="http://example:80", progress=False)


def test_reduced_density_table_reads_the_truth_table() -> None:
    """The fast model's cut NRLMSIS table (24 u nodes, altitudes >= 700 km) gives the mean-element
    model the same decay rate as models.truth.default_truth's full table (same nodes, trilinear)."""
    from datetime import UTC, datetime

    from models import spaceweather
    from models.mean_elements import MeanElementPropagator
    from models.satellite import preset
    from models.truth import default_truth

    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    prof = spaceweather.preset("moderate", epoch, 25)
    ref, ini, rp = F._reference_setup(epoch.isoformat(), REF)
    full = MeanElementPropagator(default_truth(preset("cbers"), epoch, prof, ref), rp)
    cut = MeanElementPropagator(F.reduced_truth(preset("cbers"), epoch, prof, ref), rp)
    x = np.array(ini.mean.as_array())
    for t in np.linspace(0.0, 20 * SECONDS_PER_DAY, 41):
        x[5] = ref.u_dot * t
        assert cut.rates(float(t), x)[0] == pytest.approx(full.rates(float(t), x)[0], rel=1e-12)


# --------------------------------------------------------------------------------------------------
# nlp / nlp-mpc stand-ins, the uncertainty model, any satellite
# --------------------------------------------------------------------------------------------------
def test_nlp_law_is_kugas_boundary_optimum_for_constant_decay() -> None:
    """With D'' constant the minimum-fuel arc runs from D_max to D_min: Kuga Eq 11 offsets and Eq 12 cycles
    (independent closed forms, ``kuga_brute_force``)."""
    horizon = B.JULIAN_YEAR_S
    run = F.simulate_fast(constant_basis(), ideal_control(3900.0, "nlp"), horizon)
    t_ref, da_ref = kuga_brute_force(3900.0, horizon)
    assert run.maneuver_count == t_ref.size
    np.testing.assert_allclose(run.t_s, t_ref, atol=1.0)
    np.testing.assert_allclose(run.delta_a_m, da_ref, rtol=1e-5)
    assert run.min_drift_m == pytest.approx(-3900.0, abs=0.5) and run.time_outside_band_s == 0.0


def test_constant_decay_budget_is_the_rocket_equation_of_the_decay() -> None:
    """Closed form: over T the burns make up the decay |a_dot| T, to within the offset of the cycle's phase at
    the ends (one Kuga Eq 11 swing 2 da0); propellant = m0 (1 - exp(-V dA / (2 a g0 Isp))) (Galski Eq 14 +
    Tsiolkovsky)."""
    horizon = B.JULIAN_YEAR_S
    run = F.simulate_fast(constant_basis(), ideal_control(100.0, "nlp"), horizon)
    da0 = kuga.optimal(DECAY_MPS, 200.0, REF.a_m).offset_m

    def rocket(delta_a: float) -> float:
        return MASS0_KG * (1.0 - math.exp(-REF.speed_mps * delta_a / (2.0 * REF.a_m) / (G0 * ISP_S)))

    decay = abs(DECAY_MPS) * horizon
    assert rocket(decay - 2.0 * da0) <= run.total_propellant_kg <= rocket(decay + 2.0 * da0)
    assert run.total_propellant_kg == pytest.approx(rocket(decay), rel=0.01)


def test_nlp_mpc_keeps_its_reserves() -> None:
    """nlp-mpc (planner.mpc.MpcSettings): arcs after a burn bottom out 2.5 % of the band width above D_min,
    and the top is lowered by the rise during the 6000 s execution latency."""
    band = 3900.0
    run = F.simulate_fast(constant_basis(), ideal_control(band, "nlp-mpc"), B.JULIAN_YEAR_S)
    assert run.min_drift_m == pytest.approx(-band + 0.025 * 2 * band, abs=1.0)
    ddot = K * abs(DECAY_MPS)
    v_top = math.sqrt(2.0 * ddot * (2.0 * band - 0.025 * 2 * band))  # rise rate at the top of a full arc
    assert run.max_drift_m == pytest.approx(band - v_top * 6000.0, rel=0.002)
    assert run.time_outside_band_s == 0.0


def test_nlp_mpc_corrects_execution_errors_that_galski_leaves_outside() -> None:
    """5 % burn magnitude errors: the re-planning law makes lowering corrections and holds the band; the
    Galski law (no correction) leaves it."""
    basis = constant_basis()
    ctl = replace(ideal_control(3900.0, "nlp-mpc"), magnitude_error_pct=5.0)
    run = F.simulate_fast(basis, ctl, B.JULIAN_YEAR_S, rng=np.random.default_rng(3))
    assert np.any(run.delta_a_m < 0.0)
    assert run.time_outside_band_s == 0.0
    gal = F.simulate_fast(basis, replace(ideal_control(3900.0, "galski"), magnitude_error_pct=5.0), B.JULIAN_YEAR_S,
                          rng=np.random.default_rng(3))
    assert gal.time_outside_band_s > 0.0


def test_drag_and_isp_factors_scale_as_physics_says() -> None:
    """Decay proportional to drag area x C_D: 10 % more drag, 10 % more Delta a over many cycles; Isp only
    enters the rocket equation: the same burns, propellant by hand with 0.97 Isp."""
    basis = constant_basis()
    ctl = ideal_control(100.0, "nlp")
    nom = F.simulate_fast(basis, ctl, B.JULIAN_YEAR_S)
    more = F.simulate_fast(basis, ctl, B.JULIAN_YEAR_S, adot_ln_factor=np.full(basis.n, math.log(1.1)))
    assert more.total_delta_a_m / nom.total_delta_a_m == pytest.approx(1.1, rel=0.01)
    low = F.simulate_fast(basis, ctl, B.JULIAN_YEAR_S, isp_factor=0.97)
    np.testing.assert_allclose(low.dv_mps, nom.dv_mps, rtol=relative_1e12)
    m, hand = MASS0_KG, 0.0
    for dv in nom.dv_mps:
        dm = m * (1.0 - math.exp(-dv / (G0 * ISP_S * 0.97)))
        hand, m = hand + dm, m - dm
    assert low.total_propellant_kg == pytest.approx(hand, rel=1e-11)


def test_storm_factor_is_linear_in_ap_through_the_storm_table() -> None:
    n = 16
    basis = replace(constant_basis(days=1.0), storm_ln_ratio=np.full(n, math.log(2.0))[: constant_basis(days=1.0).n],
                    ap_daily=np.full(4, 15.0))
    ap = np.array([F.STORM_TABLE_AP, np.nan, 57.5, 10.0])  # a table-level storm, quiet, half-way, below nominal
    f = F.storm_ln_factor(basis, ap)
    day = (np.arange(basis.n) * basis.step_s // SECONDS_PER_DAY).astype(int)
    expect = np.array([math.log(2.0), 0.0, 0.5 * math.log(2.0), 0.0])[np.minimum(day, 3)]
    np.testing.assert_allclose(f, expect, atol=1e-15)


def test_any_satellite_decays_with_its_ballistic_coefficient() -> None:
    """Drag acceleration = rho B v^2 / 2, B = C_D A / m: a satellite with twice CBERS's drag area has twice the
    decay rate on the same density table (drag_task with a Satellite object and a ReferenceOrbit)."""
    from datetime import UTC, datetime

    from models import spaceweather
    from models.satellite import preset

    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    prof = spaceweather.preset("moderate", epoch, 6)
    cbers = preset("cbers")
    big = replace(cbers, name="big", drag_area_m2=2.0 * cbers.drag_area_m2)
    span = 2 * SECONDS_PER_DAY
    a1 = F.drag_task(prof, epoch.isoformat(), span, cbers, REF, 0.0)
    a2 = F.drag_task(prof, epoch.isoformat(), span, big, REF, 0.0)
    np.testing.assert_allclose(a2 / a1, 2.0, rtol=1e-9)
    storm = F.drag_task(prof, epoch.isoformat(), span, cbers, REF, 0.0, storm_ap=F.STORM_TABLE_AP)
    assert np.all(storm / a1 > 1.2)  # NRLMSIS: a storm heats the thermosphere, denser at 780 km


def test_budget_spec_takes_a_satellite_and_a_reference() -> None:
    from models.satellite import preset

    sat = replace(preset("cbers"), name="other", isp_s=230.0)
    ref = design_reference(15, 1, 5, 9.5)
    spec = B.BudgetSpec(years=0.1, samples=2, satellite=sat, reference=ref, strategy="nlp-mpc")
    assert spec.sat is sat and spec.ref is ref
    ctl = B.control_for(spec)
    assert ctl.isp_s == 230.0 and ctl.a_ref_m == ref.a_m and ctl.v_ref_mps == ref.speed_mps
    d = spec.to_dict()
    assert d["satellite"]["name"] == "other" and d["reference"]["revs_per_day"] == pytest.approx(15.2)
    with pytest.raises(InputError, match="satellite"):
        B.BudgetSpec(satellite="nonesuch")
    with pytest.raises(InputError, match="drag_sigma_pct"):
        B.BudgetSpec(drag_sigma_pct=-1.0)
