"""Kuga, Lopes & Rao (ISTS 1996) Eqs 46-53 two-burn model and Galski & Orlando Eq 14, checked against
independent minimisations over (u1, u2, ΔV1, ΔV2) using Gauss's equations for tangential impulses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize, minimize_scalar

from models.constants import MU_EARTH
from models.errors import InputError
from planner import two_burn as tb

A = 7148865.0  # m, CBERS mean semi-major axis (DESIGN.md)
V = math.sqrt(MU_EARTH / A)  # m/s, circular speed ≈ 7467 m/s


def gauss(dvs: np.ndarray, us: np.ndarray, a: float = A, v: float = V) -> tuple[float, float, float]:
    """Gauss's equations, tangential impulses, near-circular orbit (written here, not imported):
    Δa = 2aΔV/V, Δe_x = 2(ΔV/V) cos u, Δe_y = 2(ΔV/V) sin u, summed over the burns."""
    x = np.asarray(dvs) / v
    return (
        float(2.0 * a * x.sum()),
        float(2.0 * (x * np.cos(us)).sum()),
        float(2.0 * (x * np.sin(us)).sum()),
    )


def brute_force_min_total(da: float, dex: float, dey: float, a: float = A, v: float = V) -> float:
    """Exact parametrisation of all feasible pairs: for a given u1, Eqs 46-48 force
    x2 = α − x1 and |E e^{iφ} − x1 e^{iu1}| = |x2|, whence x1 = (α² − E²)/(2(α − E cos(φ − u1)))
    (u2 = arg of the remaining vector). Minimise |x1| + |x2| over u1 on a dense grid, then refine."""
    alpha = da / (2.0 * a)
    ez, phi = 0.5 * math.hypot(dex, dey), math.atan2(dey, dex)

    def total(u1: float) -> float:
        den = 2.0 * (alpha - ez * math.cos(phi - u1))
        if den == 0.0:
            return math.inf
        x1 = (alpha * alpha - ez * ez) / den
        x2 = alpha - x1
        # feasibility of the constructed pair (defensive: it holds by construction)
        w = complex(ez * math.cos(phi), ez * math.sin(phi)) - x1 * complex(math.cos(u1), math.sin(u1))
        assert abs(abs(w) - abs(x2)) <= 1e-9 * max(abs(alpha), ez)
        return v * (abs(x1) + abs(x2))

    grid = np.linspace(-math.pi, math.pi, 20001)
    vals = np.array([total(float(u)) for u in grid])
    j = int(np.argmin(vals))
    lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, len(grid) - 1)]
    res = minimize_scalar(total, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
    return float(min(vals[j], res.fun))


def slsqp_min_total(da: float, dex: float, dey: float, starts: int = 40, seed: int = 1) -> float:
    """Multi-start SLSQP over (p1, n1, p2, n2, u1, u2), ΔV_i = p_i − n_i, p, n ≥ 0, with Eqs 46-48 as
    equality constraints (scaled by s = max(|Δa|/2a, |Δe|/2))."""
    s = max(abs(da) / (2 * A), 0.5 * math.hypot(dex, dey))
    target = np.array([da / (2 * A), dex / 2, dey / 2]) / s
    rng = np.random.default_rng(seed)

    def cons(z: np.ndarray) -> np.ndarray:
        x1, x2, u1, u2 = z[0] - z[1], z[2] - z[3], z[4], z[5]
        return (
            np.array([x1 + x2, x1 * math.cos(u1) + x2 * math.cos(u2), x1 * math.sin(u1) + x2 * math.sin(u2)])
            - target
        )

    best = math.inf
    for _ in range(starts):
        z0 = np.concatenate([rng.uniform(0, 1.5, 4), rng.uniform(-math.pi, math.pi, 2)])
        r = minimize(
            lambda z: float(z[:4].sum()),
            z0,
            method="SLSQP",
            constraints=[{"type": "eq", "fun": cons}],
            bounds=[(0, None)] * 4 + [(None, None)] * 2,
            options={"ftol": 1e-15, "maxiter": 500},
        )
        if r.success and np.max(np.abs(cons(r.x))) < 1e-10:
            best = min(best, float(r.x[:4].sum()))
    return best * s * V


def random_case(rng: np.random.Generator, degenerate: bool) -> tuple[float, float, float]:
    da = float(rng.uniform(-300.0, 300.0))
    alpha = abs(da) / (2 * A)
    ratio = rng.uniform(1.05, 4.0) if degenerate else rng.uniform(0.0, 0.95)
    e = 2.0 * alpha * ratio  # |Δe| = 2 E
    ang = rng.uniform(-math.pi, math.pi)
    return da, e * math.cos(ang), e * math.sin(ang)


@pytest.mark.parametrize("degenerate", [False, True])
def test_total_matches_exact_parametrisation_brute_force(degenerate: bool) -> None:
    """Kuga Eqs 51 (S ≥ 0: V|Δa|/2a) and 53 (S < 0: V|Δe|/2) are the true minimum over all
    (u1, u2, ΔV1, ΔV2) satisfying Eqs 46-48."""
    rng = np.random.default_rng(46 + int(degenerate))
    for _ in range(25):
        da, dex, dey = random_case(rng, degenerate)
        burn = tb.two_burn(da, dex, dey, A, V)
        assert burn.degenerate is degenerate
        brute = brute_force_min_total(da, dex, dey)
        assert burn.total_dv_mps == pytest.approx(brute, rel=1e-6)
        assert tb.cost_dv_mps(da, dex, dey, A, V) == pytest.approx(burn.total_dv_mps, rel=1e-15)


@pytest.mark.parametrize(
    ("da", "dex", "dey"),
    [(120.0, 1e-6, -2e-6), (-80.0, 0.0, 0.0), (50.0, 3e-5, 2e-5), (10.0, -1e-5, 4e-5), (0.0, 2e-5, 0.0)],
)
def test_total_matches_multistart_slsqp(da: float, dex: float, dey: float) -> None:
    """Kuga Eqs 46-53 against a constrained multi-start minimisation over (u1, u2, ΔV1, ΔV2)."""
    burn = tb.two_burn(da, dex, dey, A, V)
    assert burn.total_dv_mps == pytest.approx(slsqp_min_total(da, dex, dey), rel=1e-6)


@settings(max_examples=300, deadline=None)
@given(
    da=st.floats(min_value=-500.0, max_value=500.0),
    emag=st.floats(min_value=0.0, max_value=5e-4),
    ang=st.floats(min_value=-math.pi, max_value=math.pi),
)
def test_burns_reproduce_corrections_via_eqs_46_48(da: float, emag: float, ang: float) -> None:
    """Kuga Eqs 46-48: the returned (u1, u2, ΔV1, ΔV2) reproduce (Δa, Δe_x, Δe_y) to 1e-12; Eq 49/50
    for S; Eqs 51/53 for the sign structure and the total."""
    dex, dey = emag * math.cos(ang), emag * math.sin(ang)
    burn = tb.two_burn(da, dex, dey, A, V)
    ra, rx, ry = gauss(np.array([burn.dv1_mps, burn.dv2_mps]), np.array([burn.u1_rad, burn.u2_rad]))
    scale = max(abs(da) / A, emag, 1e-300)
    assert abs(ra - da) / A <= 1e-12 * scale + 1e-15 * abs(da) / A
    assert abs(rx - dex) <= 1e-12 * scale
    assert abs(ry - dey) <= 1e-12 * scale
    alpha, ez = da / (2 * A), emag / 2
    assert burn.S == pytest.approx(alpha**2 - ez**2, rel=1e-9, abs=1e-30)  # Eq 49
    du = burn.u2_rad - burn.u1_rad
    eq50 = (2.0 * math.sin(du / 2.0)) ** 2 * burn.dv1_mps * burn.dv2_mps / V**2
    assert eq50 == pytest.approx(burn.S, rel=1e-9, abs=1e-25)  # Eq 50
    assert 0.0 <= burn.u1_rad < 2 * math.pi and 0.0 <= burn.u2_rad < 2 * math.pi
    # signs compared directly: the product of two ~1e-200 numbers underflows to 0
    same_sign = math.copysign(1.0, burn.dv1_mps) == math.copysign(1.0, burn.dv2_mps) or 0.0 in (burn.dv1_mps,
                                                                                               burn.dv2_mps)
    if not burn.degenerate:
        assert same_sign  # Eq 51 premise
        assert burn.total_dv_mps == pytest.approx(V * abs(da) / (2 * A), rel=1e-12, abs=1e-18)  # Eq 51
    else:
        assert not same_sign
        assert abs(math.cos(du) + 1.0) < 1e-12  # Δu = π
        assert burn.total_dv_mps == pytest.approx(V * emag / 2, rel=1e-12)  # Eq 53
    assert burn.total_dv_mps == pytest.approx(V * max(abs(da) / (2 * A), emag / 2), rel=1e-12, abs=1e-18)


def test_single_tangential_galski_eq14_and_design_magnitude() -> None:
    """Galski Eq 14 ΔV_T = VΔa/(2a); DESIGN.md: 1 m of Δa costs ≈ 0.522 mm/s for CBERS."""
    assert tb.single_tangential(1.0, A, V) == pytest.approx(0.522e-3, abs=0.5e-6)
    dv = tb.single_tangential(-150.0, A, V)
    assert dv == pytest.approx(-150.0 * V / (2 * A), rel=1e-15)
    # Gauss: a single burn changes a by Δa and |e| by |Δa|/a; that e change is "free" (S = 0)
    ra, rx, ry = gauss(np.array([dv]), np.array([0.3]))
    assert ra == pytest.approx(-150.0, rel=1e-12)
    burn = tb.two_burn(ra, rx, ry, A, V)
    assert burn.total_dv_mps == pytest.approx(abs(dv), rel=1e-12)
    assert abs(burn.S) < 1e-12 * (ra / (2 * A)) ** 2


def test_pure_eccentricity_correction_eq53() -> None:
    """Kuga Eq 53 with Δa = 0: burns of opposite sign half an orbit apart, total V|Δe|/2."""
    burn = tb.two_burn(0.0, 0.0, 1e-4, A, V)
    assert burn.degenerate
    assert burn.u1_rad == pytest.approx(math.pi / 2)
    assert burn.u2_rad == pytest.approx(3 * math.pi / 2)
    assert burn.dv1_mps == pytest.approx(-burn.dv2_mps)
    assert burn.total_dv_mps == pytest.approx(V * 1e-4 / 2, rel=1e-14)
    m = burn.to_maneuver(10.0, "e correction")
    assert m.total_dv_mps == pytest.approx(burn.total_dv_mps) and m.delta_ey == 1e-4
    assert burn.to_dict()["total_dv_mps"] == burn.total_dv_mps


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ((math.nan, 0.0, 0.0, A, V), "delta_a_m"),
        ((math.inf, 0.0, 0.0, A, V), "delta_a_m"),
        ((1e6, 0.0, 0.0, A, V), "delta_a_m"),
        ((10.0, 0.1, 0.0, A, V), "delta_e"),
        ((10.0, 0.08, 0.08, A, V), "delta_e"),
        ((10.0, math.nan, 0.0, A, V), "delta_ex"),
        ((10.0, 0.0, -math.inf, A, V), "delta_ey"),
        ((10.0, 0.0, 0.0, 0.0, V), "a_m"),
        ((10.0, 0.0, 0.0, -A, V), "a_m"),
        ((10.0, 0.0, 0.0, A, 0.0), "v_mps"),
        ((10.0, 0.0, 0.0, A, math.nan), "v_mps"),
        ((True, 0.0, 0.0, A, V), "delta_a_m"),
    ],
)
def test_bad_inputs(args: tuple[float, ...], field: str) -> None:
    """Eqs 46-48 are linearised: non-finite input and |Δe| ≥ 0.1 are InputError naming the field."""
    with pytest.raises(InputError, match=field):
        tb.two_burn(*args)
    with pytest.raises(InputError, match=field):
        tb.cost_dv_mps(*args)
    if field in ("delta_a_m", "a_m", "v_mps"):
        with pytest.raises(InputError, match=field):
            tb.single_tangential(args[0], args[3], args[4])
