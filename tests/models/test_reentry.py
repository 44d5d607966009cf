"""A mean orbit whose perigee falls under 100 km is a status, not a math domain error (fuzz, session 4: a kuga plan
on a mean-elements reference with a = 6528 km, e = 0.0625 crashed in sqrt(mu / a^3) with a 500)."""

from __future__ import annotations

import math
from datetime import UTC, datetime

import numpy as np
import pytest

from models.constants import R_EARTH
from models.errors import Reentry
from models.mean_elements import REENTRY_ALTITUDE_M, MeanElementPropagator, RadiusProfile
from models.propagator import ForceModel
from models.reference import design_reference
from models.satellite import preset
from models.truth import default_truth


def test_a_perigee_under_the_floor_raises_reentry_naming_it() -> None:
    ref = design_reference(14, 9, 26, 10.5)
    prop = default_truth(preset("cbers"), datetime(2001, 1, 1, tzinfo=UTC), None, ref, ForceModel(drag="none"))
    mp = MeanElementPropagator(prop, RadiusProfile(np.zeros(24), ref.ex, ref.ey))
    ok = np.array([ref.a_m, ref.ex, ref.ey, ref.i_rad, 0.0, 0.0])
    assert np.all(np.isfinite(mp.rates(0.0, ok)))
    a = R_EARTH + REENTRY_ALTITUDE_M + 50e3  # 150 km mean a, but e = 0.01 puts the perigee 15 km under the floor
    low = np.array([a, 0.01, 0.0, ref.i_rad, 0.0, 0.0])
    assert a * 0.99 < R_EARTH + REENTRY_ALTITUDE_M
    with pytest.raises(Reentry, match="re-enters"):
        mp.rates(86400.0, low)
    with pytest.raises(Reentry):
        mp.rates(0.0, np.array([math.nan, 0.0, 0.0, ref.i_rad, 0.0, 0.0]))
    assert issubclass(Reentry, ArithmeticError)  # the plan path books it as a 'numerical' plan, not a crash
