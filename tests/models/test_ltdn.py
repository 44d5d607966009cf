"""Local time of the descending node and its drift (models/ltdn.py).

Outside references: the equation of time of the Astronomical Almanac (USNO; Meeus, *Astronomical
Algorithms* ch. 28: +16.4 min on 3 November, −14.2 min on 11 February); the Cowell truth
(models.propagator.TruthPropagator with the Sun and Moon) over a year; the ground track of a two-body orbit
(Vallado COE2RV, Alg. 10) under the Earth's rotation, found by root finding on the latitude.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest
from scipy.optimize import brentq

from models import ltdn as L
from models.elements import Keplerian, NonSingular, cartesian_from_keplerian, nonsingular_arrays
from models.ephemeris import sun_position_m
from models.errors import InputError
from models.propagator import ForceModel
from models.reference import design_reference
from models.satellite import preset
from models.truth import default_truth, initial_state_on_reference

DAY = 86400.0
five_percent = 0.05
half_a_minute = 0.5  # min


@pytest.fixture(scope="module")
def ref():  # CBERS: 14 + 9/26 rev/day, 10:30 descending node (DESIGN.md)
    return design_reference(14, 9, 26, 10.5)


@pytest.mark.parametrize(("date", "eot_min"), [(datetime(2001, 11, 3, tzinfo=UTC), 16.4),
                                               (datetime(2001, 2, 11, tzinfo=UTC), -14.2)])
def test_mean_sun_gives_the_almanac_equation_of_time(date, eot_min):
    jd = L.jd_tt(date)
    s = sun_position_m(jd)
    true_ra = math.atan2(s[1], s[0])
    mean_ra = L.mean_sun_right_ascension_rad(jd)
    eot = ((mean_ra - true_ra + math.pi) % (2 * math.pi) - math.pi) * L.MINUTES_PER_RAD
    assert abs(eot - eot_min) < half_a_minute


def _two_body_track_longitude(i_rad: float, lat_rad: float, revs: float, a_m: float) -> float:
    """Longitude from the descending node of the descending pass at ``lat_rad``: COE2RV positions on a circular
    orbit with the node fixed, the Earth turning by u/revs (relative to the plane) since the node."""
    def pos(u: float) -> np.ndarray:
        r, _ = cartesian_from_keplerian(Keplerian(a_m, 0.0, i_rad, 0.0, 0.0, u))
        return r

    def lat(u: float) -> float:
        r = pos(u)
        return math.asin(r[2] / np.linalg.norm(r)) - lat_rad

    u = brentq(lat, math.pi / 2 + 1e-9, 3 * math.pi / 2 - 1e-9)
    r = pos(u)
    lon = math.atan2(r[1], r[0]) - (u - math.pi) / revs  # the node (u = pi) is at right ascension pi
    return lon % (2 * math.pi) - math.pi  # wrap(lon - pi) to ±pi


@pytest.mark.parametrize("lat_deg", [-60.0, -20.0, 0.0, 35.0, 70.0])
def test_inclination_offset_moves_the_track_as_the_two_body_geometry_does(ref, lat_deg):
    lat = math.radians(lat_deg)
    di = math.radians(0.01)
    exact = (_two_body_track_longitude(ref.i_rad + di, lat, ref.revs_per_day, ref.a_m)
             - _two_body_track_longitude(ref.i_rad - di, lat, ref.revs_per_day, ref.a_m)) / (2 * di)
    lin = L.d_longitude_d_inclination(lat, ref.i_rad, ref.revs_per_day, descending=True)
    assert lin == pytest.approx(exact, rel=1e-5, abs=1e-9)
    absolute = L.track_longitude_from_node_rad(lat, ref.i_rad, ref.revs_per_day)
    assert absolute == pytest.approx(_two_body_track_longitude(ref.i_rad, lat, ref.revs_per_day, ref.a_m), abs=1e-9)
    if lat_deg == 0.0:
        assert abs(L.ground_track_offset_m(lat, ref, delta_i_rad=di)) < 1e-9  # m: Galski's D does not see δi


def test_track_offset_in_a_band_is_zero_at_the_equator_and_grows_with_latitude(ref):
    di = math.radians(0.02)
    eq, _ = L.band_offset_m(0.0, ref, delta_i_rad=di)
    mid, _ = L.band_offset_m(math.radians(40.0), ref, delta_i_rad=di)
    high, where = L.band_offset_m(math.radians(75.0), ref, delta_i_rad=di)
    assert eq < 1e-9 < mid < high
    # a node shift alone moves every latitude by R cos(phi) dOmega
    d_raan = 1e-5
    off = L.ground_track_offset_m(math.radians(50.0), ref, delta_raan_rad=d_raan)
    assert off == pytest.approx(6378137.0 * math.cos(math.radians(50.0)) * d_raan, rel=1e-12)
    with pytest.raises(InputError, match="latitude"):
        L.ground_track_offset_m(math.radians(82.0), ref, delta_i_rad=di)


def test_bad_input_names_the_field(ref):
    with pytest.raises(InputError, match="a_m"):
        L.node_rate_sensitivity(1.0, 0.0, ref.i_rad)
    with pytest.raises(InputError, match="i_rad"):
        L.node_rate_sensitivity(ref.a_m, 0.0, 0.0)


def test_node_rate_sensitivity_is_j2s_first_order_partial(ref):
    # Vallado Eq 9-41 (first order): dOmega_dot/di = -Omega_dot tan i, dOmega_dot/da = -(7/2) Omega_dot / a
    s = L.node_rate_sensitivity(ref.a_m, ref.eccentricity, ref.i_rad)
    assert s.d_raan_dot_d_i == pytest.approx(-s.raan_dot * math.tan(ref.i_rad), rel=3e-3)
    assert s.d_raan_dot_d_a == pytest.approx(-3.5 * s.raan_dot / ref.a_m, rel=3e-3)


def test_year_of_ltdn_drift_from_mean_element_rates_matches_the_cowell_truth(ref):
    """Issue 21 target: the LTDN drift of a CBERS orbit over a year from the mean-element rate within 5 % of
    the Cowell truth's (J2..J6 + Sun + Moon, no drag: a stays on the reference)."""
    epoch = datetime(2001, 1, 1, tzinfo=UTC)
    ini = initial_state_on_reference(ref, epoch)
    prop = default_truth(preset("cbers"), epoch, None, ref, ForceModel(drag="none", third_body=True))
    period = 2 * math.pi / ref.u_dot
    days = np.array([0.0, 91.0, 182.0, 273.0, 365.0])
    per = 61
    t = np.concatenate([d * DAY + np.linspace(0.0, period, per) for d in days])
    el = nonsingular_arrays(prop.stepper(ini.y0).states_at(t))
    raan = el["raan"].reshape(days.size, per)[:, :-1].mean(axis=1)  # one-orbit means
    inc = el["i"].reshape(days.size, per)[:, :-1].mean(axis=1)
    mid = days * DAY + period / 2
    lt_truth = np.asarray(L.ltdn_h(raan, L.jd_tt(epoch) + mid / DAY))
    truth_change_min = (lt_truth - lt_truth[0]) * 60.0
    mean = NonSingular(*ini.mean.as_array())
    drift = L.ltdn_drift(prop, mean, span_s=365.0 * DAY)
    model_change_min = drift.ltdn_change_min(days[-1] * DAY)
    assert abs(truth_change_min[-1]) > 1.0  # min: a real drift (measured -2.71 min)
    assert model_change_min == pytest.approx(truth_change_min[-1], rel=five_percent)
    di_truth = inc[-1] - inc[0]
    assert drift.i_dot_rad_per_s * days[-1] * DAY == pytest.approx(di_truth, rel=five_percent)
    # the sampled mean-element rates integrated (not the parabola) follow the truth through the year
    integrated = L.integrated_ltdn_change_min(drift, days * DAY)
    assert np.max(np.abs(integrated - truth_change_min)) < five_percent * abs(truth_change_min[-1])
    # L0: the mean local time of the state; the truth's node was placed 10:30 on the *true* Sun
    assert drift.ltdn0_h == pytest.approx(float(lt_truth[0]), abs=1.0 / 60.0)
