"""Assembling the truth model for a scenario: density table along the orbit, the reference track and
the osculating initial state that sits on the reference (numerical averaging)."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from models.constants import J2, MU_EARTH, R_EARTH
from models.drift import ReferenceTrack
from models.elements import NonSingular, cartesian_from_nonsingular, nonsingular_arrays
from models.ephemeris import sun_position_m
from models.errors import InputError
from models.mean_elements import MeanElementPropagator, RadiusProfile
from models.propagator import (
    DensitySource,
    ForceModel,
    TruthPropagator,
    julian_date,
    orbit_average,
    vallado_exponential_table,
)
from models.reference import ReferenceOrbit, secular_rates
from models.satellite import Satellite

# The zonal-only propagators below (no drag, no Sun/Moon, no SRP) never read the satellite's parameters.
GRAVITY_ONLY = Satellite(name="gravity field only", mass_kg=1000.0, drag_area_m2=1.0, cd=2.2, srp_area_m2=0.0,
                         cr=1.3, isp_s=200.0, thrust_n=1.0, calibration="placeholder: no force reads it")

if TYPE_CHECKING:
    from models.spaceweather import SolarProfile

U_GRID = np.linspace(0.0, 2 * math.pi, 72, endpoint=False)  # 72: table within 0.35 % of direct NRLMSIS
ALT_STEP_M = 25e3  # altitude nodes of the NRLMSIS table: multiples of 25 km (log-density linear between them)


def alt_grid_m(ref: ReferenceOrbit) -> np.ndarray:
    """Altitude nodes of the density table for a reference orbit: from 270 km below its equatorial altitude
    a - R_E (room for years of uncontrolled decay) to 35 km above it (the geodetic altitude over the poles is
    ~21 km above a - R_E, and e ~ 1e-3 adds ~7 km), on the 25 km lattice so that any two references share
    the nodes they both span."""
    h = ref.a_m - R_EARTH
    lo = max(ALT_STEP_M, math.floor((h - 270e3) / ALT_STEP_M) * ALT_STEP_M)
    hi = math.ceil((h + 35e3) / ALT_STEP_M) * ALT_STEP_M
    return np.arange(lo, hi + 1.0, ALT_STEP_M)


DENSITY_TABLE_CACHE = 4  # tables kept per process: a plan's strategy, verifier and rehearsal build the same one
_DENSITY_TABLES: dict[tuple[object, ...], Any] = {}


def _table_key(profile: SolarProfile, ref: ReferenceOrbit, alt: np.ndarray, version: float) -> tuple[object, ...]:
    """Everything the NRLMSIS table depends on: the profile's days (values, not its name), the orbit's
    inclination and local time, the grids and the model version."""
    h = hashlib.blake2b(digest_size=16)
    for arr in (profile.f107_sfu, profile.f107a_sfu, profile.ap, alt, U_GRID):
        h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    return (profile.start.isoformat(), h.hexdigest(), float(ref.i_rad), float(ref.ltan_h), float(version))


def build_density_source(profile: SolarProfile, ref: ReferenceOrbit, epoch: datetime,
                         drag: str = "msis") -> DensitySource:
    """Per-day NRLMSIS log-density on (u, altitude) along the sun-synchronous reference geometry."""
    from models.atmosphere import build_density_table

    version = 0 if drag == "msis00" else 2.1
    alt = alt_grid_m(ref)
    key = _table_key(profile, ref, alt, version)
    table = _DENSITY_TABLES.get(key)
    if table is None:
        table = build_density_table(profile, ref.i_rad, ref.ltan_h, U_GRID, alt, version=version)
        table.log_rho.flags.writeable = False  # shared by every propagator built on it
        if len(_DENSITY_TABLES) >= DENSITY_TABLE_CACHE:
            _DENSITY_TABLES.pop(next(iter(_DENSITY_TABLES)))
        _DENSITY_TABLES[key] = table
    return DensitySource(
        logrho=np.ascontiguousarray(table.log_rho, dtype=float),
        expo=vallado_exponential_table(),
        table_t0_s=(epoch - profile.start).total_seconds(),
        du=float(U_GRID[1] - U_GRID[0]),
        alt0_m=float(alt[0]),
        dalt_m=float(alt[1] - alt[0]),
        provenance=table.provenance(),
    )


def node_raan_for_local_time(ref: ReferenceOrbit, epoch: datetime) -> float:
    """RAAN putting the ascending node at local solar time LTAN: RA_node = RA_sun + (LTAN - 12 h)."""
    s = sun_position_m(julian_date(epoch))
    ra_sun = math.atan2(s[1], s[0])
    return (ra_sun + (ref.ltan_h - 12.0) * math.pi / 12.0) % (2 * math.pi)


@dataclass(frozen=True)
class InitialState:
    y0: np.ndarray
    mean: NonSingular
    track: ReferenceTrack


def mean_elements_numerical(prop: TruthPropagator, y0: np.ndarray, n_samples: int = 97) -> NonSingular:
    """Mean non-singular elements at t = 0 by averaging the osculating ones over one orbit centred on
    t = 0 (propagated forwards and backwards with the conservative part of the force model)."""
    period = 2 * math.pi * math.sqrt(nonsingular_arrays(y0[None, :])["a"][0] ** 3 / MU_EARTH)
    half = np.linspace(0.0, period / 2, n_samples // 2 + 1)
    fwd, _ = prop.propagate(y0, half)
    bwd = _propagate_backwards(prop, y0, half)
    states = np.vstack([bwd[::-1][:-1], fwd])
    t = np.concatenate([-half[::-1][:-1], half])
    el = nonsingular_arrays(states)
    lin = {k: np.polyfit(t, el[k], 1)[1] for k in ("raan", "u")}  # value of the secular line at t=0
    # trapezoid-free mean over a full period of samples (endpoints share a phase: drop one)
    avg = {k: float(np.mean(el[k][:-1])) for k in ("a", "ex", "ey", "i")}
    return NonSingular(avg["a"], avg["ex"], avg["ey"], avg["i"], float(lin["raan"] % (2 * math.pi)),
                       float(lin["u"] % (2 * math.pi)))


def _propagate_backwards(prop: TruthPropagator, y0: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Backward propagation by time reversal of a conservative system (flip velocity)."""
    yr = y0.copy()
    yr[3:] *= -1
    out, _ = prop.propagate(yr, times)
    out[:, 3:] *= -1
    return out


def initial_state_on_reference(ref: ReferenceOrbit, epoch: datetime, u0_rad: float = 0.0,
                               zonal_degree: int = 6, iterations: int = 3) -> InitialState:
    """Osculating state on the reference: orbit-averaged e, i as designed, and mean rates of node and
    argument of latitude equal to the reference's, so D has no secular drift in the J2..J6 field.

    Step 1: fixed-point iteration so the one-orbit averages of the osculating elements equal the
    reference mean elements. Step 2: the averaged osculating a differs from Brouwer's mean a at
    O(J2^2) and through J3..J6 (measured: +19.2 m for CBERS, i.e. ~160 m/day of drift if ignored;
    never difference truth mean a against ref.a_m), and J3..J6 add small rate terms the design
    omits, so a and i are corrected until the measured one-day mean rates match ref.u_dot and
    ref.raan_dot (d u_dot/d a = -3n/2a, d raan_dot/d i = 3/2 n J2 (R/p)^2 sin i)."""
    cons = TruthPropagator(ForceModel(zonal_degree=zonal_degree, drag="none", third_body=False),
                           GRAVITY_ONLY, epoch)
    raan0 = node_raan_for_local_time(ref, epoch)
    target = NonSingular(ref.a_m, ref.ex, ref.ey, ref.i_rad, raan0, u0_rad)
    guess = np.array(target.as_array())
    for _ in range(iterations):
        m = mean_elements_numerical(cons, np.concatenate(cartesian_from_nonsingular(NonSingular(*guess))))
        d = np.array(target.as_array()) - np.array(m.as_array())
        d[4:] = (d[4:] + math.pi) % (2 * math.pi) - math.pi
        guess = guess + d
    n = ref.u_dot
    t = np.linspace(0.0, 86400.0, 1441)
    for _ in range(iterations):
        y = np.concatenate(cartesian_from_nonsingular(NonSingular(*guess)))
        states, _ = cons.propagate(y, t)
        el = nonsingular_arrays(states)
        period = 2 * math.pi / n
        inner = (t > period / 2) & (t < t[-1] - period / 2)  # windows not clipped at the ends
        u_rate = np.polyfit(t[inner], orbit_average(t, el["u"], period)[inner], 1)[0]
        raan_rate = np.polyfit(t[inner], orbit_average(t, el["raan"], period)[inner], 1)[0]
        guess[0] += (u_rate - ref.u_dot) / (1.5 * n / ref.a_m)
        guess[3] += (ref.raan_dot - raan_rate) / (1.5 * n * J2 * (R_EARTH / ref.a_m) ** 2 * math.sin(ref.i_rad))
    y0 = np.concatenate(cartesian_from_nonsingular(NonSingular(*guess)))
    return InitialState(y0, target, ReferenceTrack(ref, raan0, u0_rad))


def default_truth(sat: Satellite, epoch: datetime, profile: SolarProfile | None, ref: ReferenceOrbit,
                  force_model: ForceModel | None = None) -> TruthPropagator:
    fm = force_model or ForceModel()
    density = None
    if fm.drag in ("msis", "msis00"):
        if profile is None:
            raise InputError("profile: an NRLMSIS drag model needs a solar profile")
        density = build_density_source(profile, ref, epoch, fm.drag)
    return TruthPropagator(fm, sat, epoch, density)



@dataclass(frozen=True)
class NaturalRun:
    """A free (uncontrolled) truth arc from the reference state, sampled uniformly."""

    t_s: np.ndarray
    drift_m: np.ndarray  # Galski D from orbit-averaged RAAN and u
    mean_a_m: np.ndarray  # orbit-averaged osculating a
    ex: np.ndarray
    ey: np.ndarray
    i_rad: np.ndarray
    raw_drift_m: np.ndarray  # D from the osculating elements (with short-period ripple)
    steps: int


def natural_run(prop: TruthPropagator, ref: ReferenceOrbit, days: float, sample_s: float = 60.0) -> NaturalRun:
    if not (0 < days <= 3660):
        raise InputError(f"days: {days} is outside (0, 3660]")
    ini = initial_state_on_reference(ref, prop.epoch)
    period = 2 * math.pi / ref.u_dot
    # one extra orbit past the end so the last averaging windows are centred
    t_all = np.arange(0.0, days * 86400.0 + period + 0.5 * sample_s, sample_s)
    st = prop.stepper(ini.y0)
    states = st.states_at(t_all)
    el_all = nonsingular_arrays(states)
    keep = t_all <= days * 86400.0 + 0.5 * sample_s
    t = t_all[keep]
    el = {k: v[keep] for k, v in el_all.items()}
    avg = {k: orbit_average(t_all, el_all[k], period)[keep] for k in ("a", "ex", "ey", "i", "raan", "u")}
    return NaturalRun(
        t_s=t,
        drift_m=ini.track.drift_m(t, avg["raan"], avg["u"]),
        mean_a_m=avg["a"], ex=avg["ex"], ey=avg["ey"], i_rad=avg["i"],
        raw_drift_m=ini.track.drift_m(t, el["raan"], el["u"]),
        steps=st.n_steps,
    )


@lru_cache(maxsize=16)
def frozen_point_averaged(ref: ReferenceOrbit, epoch: datetime) -> tuple[float, float]:
    """The truth's frozen eccentricity vector (e cos w, e sin w) in orbit-averaged osculating elements, the
    space the truth runs' e is measured in. The J2..J6 field turns a near-frozen e vector on a circle about
    its frozen point at the apsidal rate; the state on the reference is propagated (zonal field only) over
    half a turn of that circle at least and the circle's centre is fitted (algebraic least squares, Kasa
    1976). For CBERS the centre lies 1.1e-4 above the mean-element theory's frozen e (J2/J3 design): the
    reference state's averaged e circles at that radius."""
    ini = initial_state_on_reference(ref, epoch)
    argp_dot = secular_rates(ref.a_m, math.hypot(ref.ex, ref.ey), ref.i_rad).argp_dot
    span = min(200.0 * 86400.0, max(30.0 * 86400.0, math.pi / max(abs(argp_dot), 1e-12)))
    period = 2 * math.pi / ref.u_dot
    t = np.arange(0.0, span, 300.0)
    prop = TruthPropagator(ForceModel(zonal_degree=6, drag="none", third_body=False), GRAVITY_ONLY, epoch)
    states, _ = prop.propagate(ini.y0, t)
    el = nonsingular_arrays(states)
    ex, ey = orbit_average(t, el["ex"], period), orbit_average(t, el["ey"], period)
    c = np.linalg.lstsq(np.column_stack([ex, ey, np.ones_like(ex)]), ex**2 + ey**2, rcond=None)[0]
    return float(c[0] / 2.0), float(c[1] / 2.0)


def radius_profile(ref: ReferenceOrbit, ini: InitialState, epoch: datetime, n_u: int = 24) -> RadiusProfile:
    """Mean radius minus mean a versus argument of latitude, from one orbit of the J2..J6 field."""
    cons = TruthPropagator(ForceModel(drag="none", third_body=False), GRAVITY_ONLY, epoch)
    period = 2 * math.pi / ref.u_dot
    t = np.linspace(0.0, period, 721)
    states, _ = cons.propagate(ini.y0, t)
    el = nonsingular_arrays(states)
    r = np.linalg.norm(states[:, :3], axis=1)
    u = np.mod(el["u"], 2 * math.pi)
    grid = np.linspace(0.0, 2 * math.pi, n_u, endpoint=False)
    order = np.argsort(u)
    dr = np.interp(grid, u[order], r[order] - float(np.mean(el["a"][:-1])), period=2 * math.pi)
    return RadiusProfile(np.ascontiguousarray(dr), ini.mean.ex, ini.mean.ey)


def mean_element_model(prop: TruthPropagator, ref: ReferenceOrbit) -> tuple[MeanElementPropagator, InitialState]:
    """The mean-element propagator sharing ``prop``'s configuration, and the reference initial state."""
    ini = initial_state_on_reference(ref, prop.epoch)
    return MeanElementPropagator(prop, radius_profile(ref, ini, prop.epoch)), ini
