"""D-ddot models: the Orlando, Kuga & Galski (ISSFD 2009) polynomial table, reproduced by its method
(truth runs at constant F10.7 per Kp, 3rd-4th degree polynomials in F10.7 valid up to 300 sfu;
Galski & Orlando sec. 1 and 3), and the density-based model (inverse of Galski Eq 13)."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime

import numpy as np
import pytest

from models.errors import InputError
from models.propagator import ForceModel
from models.reference import design_reference
from models.spaceweather import constant, preset
from models.truth import default_truth, mean_element_model
from planner.ddot import (
    CBERS_TABLE_PATH,
    ConstantDdot,
    DdotModel,
    DdotSimulator,
    DdotTable,
    PhysicsDdot,
    PolynomialDdot,
    fit_ddot_table,
    load_cbers_table,
    main,
    quadratic_ddot,
)

DAY = 86400.0  # s
M_PER_DAY2 = 1.0 / DAY**2  # m/s^2 per m/day^2
two_percent = 0.02
three_percent = 0.03


@pytest.fixture(scope="module")
def ref():  # CBERS 14 + 9/26 rev/day, 10:30 descending node (DESIGN.md)
    return design_reference(14, 9, 26, 10.5)


@pytest.fixture(scope="module")
def table() -> DdotTable:
    return load_cbers_table()


@pytest.fixture(scope="module")
def sim(ref) -> DdotSimulator:
    return DdotSimulator("cbers", ref, days=3.0)


# --- the shipped table -----------------------------------------------------------------------------


def test_shipped_table_covers_the_papers_range(table):
    assert table.satellite == "cbers"
    assert table.f107_range_sfu == (70.0, 300.0)  # Galski & Orlando sec. 3: 300 sfu maximum
    assert table.kp_values == tuple(float(k) for k in range(10))
    assert table.degree in (3, 4)  # "third to fourth degree polynomials"
    assert table.fit_f107_sfu[0] == 70.0 and table.fit_f107_sfu[-1] == 300.0
    assert "Orlando, Kuga & Galski" in table.provenance["method"]
    # D-ddot grows with solar and geomagnetic activity, and is positive under drag
    for f in (70.0, 150.0, 300.0):
        row = [table.evaluate(f, k) for k in table.kp_values]
        assert all(v > 0 for v in row) and all(b > a for a, b in zip(row, row[1:], strict=False))
    for k in table.kp_values:
        col = [table.evaluate(f, k) for f in range(70, 301, 10)]
        assert all(b > a for a, b in zip(col, col[1:], strict=False))


def test_stored_residuals_match_the_stored_samples(table):
    for j, kp in enumerate(table.kp_values):
        res = [table.evaluate(f, kp) - y for f, y in zip(table.fit_f107_sfu, table.fit_ddot_m_per_day2[j],
                                                        strict=True)]
        assert max(abs(r) for r in res) == pytest.approx(table.max_residual_m_per_day2[j], rel=1e-9, abs=1e-9)
        assert math.sqrt(np.mean(np.square(res))) == pytest.approx(table.rms_residual_m_per_day2[j], rel=1e-9)
    assert table.provenance["max_relative_residual"] < 0.01  # < 1 % at every fitted point


def test_refuses_f107_outside_the_validity_range(table):
    with pytest.raises(InputError, match=r"f107_sfu: 320 is outside the polynomial's validity range 70\.\.300 sfu"):
        table.evaluate(320.0, 3.0)
    with pytest.raises(InputError, match="f107_sfu: 69.5"):
        table.evaluate(69.5, 3.0)
    with pytest.raises(InputError, match="f107_sfu: nan"):
        table.evaluate(float("nan"), 3.0)
    with pytest.raises(InputError, match=r"kp: 9\.5 is outside the table's Kp range 0\.\.9"):
        table.evaluate(150.0, 9.5)
    assert table.evaluate(300.0, 9.0) > 0  # both ends are inside


def test_kp_is_interpolated_linearly_between_rows(table):
    f = 173.0
    lo, hi = table.evaluate(f, 2.0), table.evaluate(f, 3.0)
    assert table.evaluate(f, 2.25) == pytest.approx(0.75 * lo + 0.25 * hi, rel=1e-12)
    assert table.evaluate_mps2(f, 2.0) == pytest.approx(lo * M_PER_DAY2, rel=1e-12)


def test_json_round_trip(table, tmp_path):
    p = tmp_path / "t.json"
    table.save(p)
    back = DdotTable.load(p)
    assert back == table
    assert json.loads(p.read_text())["format"] == "trackkeeper.ddot_table/1"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "trackkeeper.ddot_table/1", "satellite": "x"}))
    with pytest.raises(InputError, match="missing field 'kp_values'"):
        DdotTable.load(bad)
    with pytest.raises(InputError, match="does not exist"):
        DdotTable.load(tmp_path / "nope.json")
    with pytest.raises(InputError, match="kp_values"):
        DdotTable("x", (3.0, 1.0), ((1.0,), (2.0,)), (0.0, 0.0), (0.0, 0.0))


# --- against the truth simulator -------------------------------------------------------------------


def test_quadratic_fit_recovers_a_known_parabola():
    t = np.arange(0.0, 3 * DAY, 180.0)
    d = 12.0 + 300.0 * t / DAY + 0.5 * 47.0 * (t / DAY) ** 2
    ddot, rms = quadratic_ddot(t, d)
    assert ddot == pytest.approx(47.0, rel=1e-9) and rms < 1e-8


def test_shipped_table_reproduces_the_simulator_at_held_out_points(table, sim):
    """New truth runs at F10.7 values (and a Kp) that were not fitted: within the row's stated max
    residual (m/day^2) and 2 %."""
    for f, kp in ((100.0, 0.0), (185.0, 3.0), (265.0, 5.0), (80.0, 2.0), (235.0, 2.5)):
        truth = sim.ddot_m_per_day2(f, kp)
        poly = table.evaluate(f, kp)
        j = min(int(kp) + 1, len(table.kp_values) - 1)
        stated = max(table.max_residual_m_per_day2[int(kp)], table.max_residual_m_per_day2[j])
        assert abs(poly - truth) <= stated, (f, kp, poly, truth)
        assert abs(poly / truth - 1.0) < two_percent


def test_refit_from_the_simulator(ref, sim, table):
    """fit_ddot_table on a small grid (one Kp row): the refit reproduces held-out simulator values
    within its own stated residual (plus 1 %), and agrees with the shipped row."""
    f_grid = (70.0, 110.0, 150.0, 190.0, 230.0, 270.0, 300.0)
    small = fit_ddot_table("cbers", ref, f107_values=f_grid, kp_values=(2.0,), days=3.0, degree=4, workers=1)
    assert small.kp_values == (2.0,)
    for f in (90.0, 170.0, 250.0):
        truth = sim.ddot_m_per_day2(f, 2.0)
        assert abs(small.evaluate(f, 2.0) - truth) <= small.max_residual_m_per_day2[0] + 0.01 * truth
        assert small.evaluate(f, 2.0) == pytest.approx(table.evaluate(f, 2.0), rel=two_percent)
    with pytest.raises(InputError, match="f107_sfu: 301"):
        small.evaluate(301.0, 2.0)
    with pytest.raises(InputError, match="f107_values"):
        fit_ddot_table("cbers", ref, f107_values=(300.0, 70.0), kp_values=(2.0,), workers=1)
    with pytest.raises(InputError, match="degree"):
        fit_ddot_table("cbers", ref, f107_values=(70.0, 300.0), kp_values=(2.0,), degree=4, workers=1)


def test_physics_and_polynomial_agree(ref, table):
    """D-ddot from the mean-element drag rate (inverse Eq 13) vs the polynomial: within 3 %."""
    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    for f, kp in ((70.0, 0.0), (150.0, 3.0), (300.0, 5.0)):
        prof = constant(f, kp, start=epoch, days=5)
        prop = default_truth(prop_sat(), epoch, prof, ref, ForceModel())
        mp, ini = mean_element_model(prop, ref)
        phys = PhysicsDdot(mp, ref, ini.mean.as_array())
        poly = PolynomialDdot(table, prof)
        for t in (0.5 * DAY, 1.5 * DAY):
            a, b = phys.ddot_mps2(t), poly.ddot_mps2(t)
            assert a > 0 and b > 0
            assert a == pytest.approx(b, rel=three_percent), (f, kp, t, a / M_PER_DAY2, b / M_PER_DAY2)
        assert isinstance(phys, DdotModel) and isinstance(poly, DdotModel)


def prop_sat():
    from models.satellite import preset as sat_preset

    return sat_preset("cbers")


# --- PolynomialDdot on a varying profile -----------------------------------------------------------


def test_polynomial_ddot_reads_the_profile_and_refuses_360_sfu(table):
    prof = preset("critical_360")  # the earlier study's profile: ~360 sfu maximum
    poly = PolynomialDdot(table, prof)
    day = 10
    f, kp = poly.inputs_at(day * DAY + 3600.0)
    assert f == prof.f107_sfu[day]
    assert kp == pytest.approx(3.0, abs=1e-9)  # Ap 15 -> Kp 3o = 3.0 (Bartels table)
    assert poly.ddot_mps2(day * DAY) == pytest.approx(table.evaluate_mps2(prof.f107_sfu[day], kp))
    peak = int(np.argmax(prof.f107_sfu))
    with pytest.raises(InputError, match="f107_sfu: .* is outside the polynomial's validity range 70..300 sfu"):
        poly.ddot_mps2(peak * DAY)
    # the 81-day mean and an epoch offset
    mean = PolynomialDdot(table, prof, epoch=datetime(2001, 1, 3, tzinfo=UTC), f107_source="centred_81d")
    assert mean.inputs_at(0.0)[0] == prof.f107a_sfu[2]
    with pytest.raises(InputError, match="f107_source"):
        PolynomialDdot(table, prof, f107_source="weekly")  # type: ignore[arg-type]


def test_constant_ddot():
    assert ConstantDdot(1e-9).ddot_mps2(123.0) == 1e-9
    with pytest.raises(InputError, match="value_mps2"):
        ConstantDdot(float("inf"))


def test_command_line_entry_point(tmp_path):
    out = tmp_path / "ddot.json"
    rc = main(["--satellite", "cbers", "--out", str(out), "--days", "2", "--degree", "3", "--workers", "2",
               "--f107", "70,150,230,300", "--kp", "1,4"])
    assert rc == 0
    t = DdotTable.load(out)
    assert t.kp_values == (1.0, 4.0) and t.degree == 3 and t.provenance["workers"] == 2
    assert main(["--out", str(tmp_path / "x.json"), "--f107", "70,150", "--kp", "12", "--degree", "1"]) == 2  # Kp > 9
    assert CBERS_TABLE_PATH.exists()


def test_shipped_table_matches_the_current_satellite_calibration(table):
    """The table scales with C_D A / m: if models/satellite.py is recalibrated the table is stale."""
    sat = prop_sat()
    stored = table.provenance["satellite"]["ballistic_m2_per_kg"]
    assert stored == pytest.approx(sat.ballistic_m2_per_kg, rel=1e-9), (
        "planner/data/ddot_cbers.json is stale: regenerate with "
        "`python -m planner.ddot --satellite cbers --out planner/data/ddot_cbers.json`")


def test_physics_ddot_with_luni_solar_terms_matches_the_drag_free_truth(ref):
    """Without drag, the truth's D-ddot over a 3-day arc is the Sun and Moon's (the lunar half-month term
    changes its size and sign with the epoch). PhysicsDdot(luni_solar=True) of a drag-free mean-element model
    must reproduce it arc by arc; the drag-only PhysicsDdot is identically zero there.
    Reference: the Cowell truth propagator (J2..J6, Sun and Moon), D-ddot from a quadratic fit of its
    orbit-averaged D (``DdotSimulator.gravity_ddot_m_per_day2``)."""
    sat = prop_sat()
    truth_vals, model_vals = [], []
    for day in (0, 4, 8, 11):
        epoch = datetime(2001, 1, 1 + day, tzinfo=UTC)
        truth = DdotSimulator(sat, ref, epoch=epoch, days=3.0).gravity_ddot_m_per_day2
        mp, ini = mean_element_model(default_truth(sat, epoch, None, ref, ForceModel(drag="none")), ref)
        phys = PhysicsDdot(mp, ref, ini.mean.as_array(), luni_solar=True)
        drag_only = PhysicsDdot(mp, ref, ini.mean.as_array())
        ts = np.linspace(0.0, 3.0 * DAY, 25)
        model = float(np.mean([phys.ddot_mps2(t) for t in ts])) / M_PER_DAY2
        assert drag_only.ddot_mps2(1.5 * DAY) == 0.0
        truth_vals.append(truth)
        model_vals.append(model)
    truth_a, model_a = np.array(truth_vals), np.array(model_vals)
    assert np.ptp(truth_a) > 2.0, truth_a  # the lunar term is several m/day^2 and changes with the epoch
    # measured: truth 4.2 / -4.4 / -5.3 / 4.3 m/day^2, model within 0.45; without the luni-solar u-dot term of
    # models.mean_elements (mean radial tidal pull) the model was off by up to 2.1 m/day^2
    assert np.max(np.abs(model_a - truth_a)) < 0.12 * np.max(np.abs(truth_a)), (truth_a, model_a)
    with pytest.raises(InputError, match="luni_solar"):
        PhysicsDdot(mp, ref, ini.mean.as_array(), luni_solar=1)  # type: ignore[arg-type]


def test_polynomial_and_physics_forecasts_carry_the_same_luni_solar_term(ref):
    """The closed loop's two D-ddot routes (analytics.scenario.ddot_model): the polynomial table (drag only,
    fitted to truth runs at constant activity) plus the drag-free luni-solar D-ddot, and the mean-element
    model's whole D-ddot. At constant activity (where the table is valid: it reads the daily F10.7, NRLMSIS
    the 81-day mean too) they must agree day by day over a month to a few per cent (measured: ≤ 5.8 %, the
    table has no seasonal change of density); the lunar half-month term (+4 to -9 m/day² on ~50 m/day² at
    150 sfu) left out of one route puts them up to 25 % apart. The table's own accuracy against the truth is
    the 3 % of test_physics_and_polynomial_agree."""
    from analytics.scenario import ddot_model

    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    prof = constant(150.0, 3.0, start=epoch, days=32)
    sat = prop_sat()
    poly = ddot_model("polynomial", prof, sat, ref, epoch, 30.0)
    phys = ddot_model("physics", prof, sat, ref, epoch, 30.0)
    ts = np.arange(0.5, 30.0, 0.5) * DAY
    p = np.array([poly.ddot_mps2(t) for t in ts])
    f = np.array([phys.ddot_mps2(t) for t in ts])
    drag_only = np.array([poly.source.models[0].ddot_mps2(t) for t in ts])
    rel = np.abs(p / f - 1.0)
    assert np.max(rel) < 0.07, np.max(rel)
    assert np.max(np.abs(drag_only / f - 1.0)) > 0.15  # without the luni-solar term the routes part


def test_tabulated_ddot_is_numpy_interp_bit_for_bit() -> None:
    """The scalar path of TabulatedDdot against numpy.interp (the reference it replaces): identical floats at
    random times, at the nodes, between them and outside the table."""
    from planner.ddot import TabulatedDdot

    class _Wavy:
        def ddot_mps2(self, t_s: float) -> float:
            return 2e-7 * (1.0 + 0.3 * math.sin(t_s / 86400.0) + 0.01 * math.cos(t_s / 977.0))

    tab = TabulatedDdot(_Wavy(), 0.0, 40 * 86400.0)
    rng = np.random.default_rng(3)
    times = np.concatenate([rng.uniform(-5e3, 41 * 86400.0, 2000), tab.t_s[::7], tab.t_s[:50] + 0.5,
                            [tab.t_s[-1], tab.t_s[0], -1.0, 1e9]])
    for t in times:
        assert tab.ddot_mps2(float(t)) == float(np.interp(float(t), tab.t_s, tab.values))


def test_tabulated_physics_ddot_from_3_hour_samples_matches_the_hourly_table(ref):
    """TabulatedDdot evaluates the model every 3 h and fills its hourly nodes linearly. Reference: the same table
    with every hourly node evaluated (``sample_step_s=None``), for the physics D-ddot (drag + luni-solar) of the
    moderate preset (daily F10.7, the 27-day oscillation, the half-month lunar term) over 30 days: within 1e-4 of
    max |D''| (measured 5.3e-5 over a year); the evaluated nodes are the model's values exactly."""
    from planner.ddot import TabulatedDdot

    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    prof = preset("moderate", start=epoch, days=33)
    mp, ini = mean_element_model(default_truth(prop_sat(), epoch, prof, ref), ref)
    phys = PhysicsDdot(mp, ref, ini.mean.as_array(), luni_solar=True)
    hourly = TabulatedDdot(phys, 0.0, 30 * DAY, sample_step_s=None)
    fast = TabulatedDdot(phys, 0.0, 30 * DAY)
    assert np.array_equal(fast.t_s, hourly.t_s)
    assert np.array_equal(fast.values[::3], hourly.values[::3]) and fast.values[-1] == hourly.values[-1]
    scale = float(np.max(np.abs(hourly.values)))
    err = float(np.max(np.abs(fast.values - hourly.values)))
    assert 0.0 < err <= 1e-4 * scale, err / scale
    # a model with content faster than the samples is not what this table is for: 3 h samples of a 10 h wave
    class _Fast:
        def ddot_mps2(self, t_s: float) -> float:
            return 1e-8 * (1.0 + 0.5 * math.sin(2 * math.pi * t_s / 36000.0))

    bad = TabulatedDdot(_Fast(), 0.0, DAY)
    good = TabulatedDdot(_Fast(), 0.0, DAY, sample_step_s=None)
    assert float(np.max(np.abs(bad.values - good.values))) > 0.05 * 1e-8
    with pytest.raises(InputError, match="sample_step_s"):
        TabulatedDdot(_Fast(), 0.0, DAY, sample_step_s=5400.0)
