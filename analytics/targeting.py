"""One executor of planned maneuvers in the truth, and the truth targeting of a plan's burns.

The executor (:func:`burn_times`, :func:`execute`)
---------------------------------------------------
A maneuver's prediction-model jump is at its ``epoch_s``. Its burns (``u1``, then ``u2`` half an orbit
later for a two-burn pair) are placed so that the pair is centred on that epoch: the first burn at the
pass of ``u1`` (mean argument of latitude, ``u0 + u̇ t``) nearest to ``epoch − Δt12/2``. The report,
the OPM and the truth runs all use these times. (Before: the API executed each pair at the first
passes *after* the epoch, on average ¾ of an orbit late, and the planner benchmark centred the halves
at ``t ± P/4``; the two agreed to 0.7 km after a year. What made the API's check drift *west* to
−17.8 km while the benchmark's drifted *east* to +6.8 km was not the execution but the plan: the API
planned with Galski's Eq 13 gain, 0.48 % below the mean-element model's dḊ/dΔa, so every burn was
0.48 % (≈ 1 m) too large, and the excess accumulated burn after burn; it also started from Ḋ = 0.)

Targeting (:func:`target_in_truth`)
-----------------------------------
After the NLP solves on its prediction model, each burn's size is corrected in order against the truth
propagator with the request's own solar profile (perfect knowledge of the state at each burn, the way a
ground segment computes the burn it uploads): the truth is run from the burn to the next one with trial
sizes, and the size kept makes the orbit-averaged truth D reach the plan's D at the next burn (secant on
∂D/∂Δa, three truth runs per arc) unless that leaves less than ``min_clear_m`` to the band inside the
arc; then the size maximises the arc's smallest clearance. Epochs and count are the plan's.
:func:`identify` fits the truth run's D(t) for the D̈ profile and dḊ/dΔa the plan should have used
(the prediction-model bias the plan path reports, and the model of a second planning round).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from models.drift import ReferenceTrack
from models.elements import nonsingular_arrays
from models.propagator import Burn, TruthPropagator, orbit_average
from planner.plan import Maneuver
from planner.prediction import DdotProfile

DAY = 86400.0
SAMPLE_S = 120.0  # s, truth sampling of D (orbit-averaged)
IDENTIFY_STEP_S = 1800.0  # s, the samples of D the identification fits (daily D'' nodes)
TARGET_TOL_M = 1.0  # m: a size correction that moves D by less than this at the arc's end is not re-run
TWO_PI = 2.0 * math.pi
ANCHOR_S = 86400.0  # s: the burn-free run that gives the orbit-averaged Ω and i at t = 0 when a burn is that early


def burn_times(m: Maneuver, u0_rad: float, u_rate: float) -> tuple[float, float]:
    """Times (s since the plan epoch) of the maneuver's two burns, the pair centred on ``m.epoch_s``."""
    sep = ((m.u2_rad - m.u1_rad) % TWO_PI) / u_rate if m.dv2_mps != 0.0 and m.dv1_mps != 0.0 else 0.0
    nominal = m.epoch_s - 0.5 * sep
    if m.dv1_mps == 0.0 and m.dv2_mps != 0.0:  # a single burn booked as the second one
        u_first = m.u2_rad
    else:
        u_first = m.u1_rad
    du = (u_first - (u0_rad + u_rate * nominal) + math.pi) % TWO_PI - math.pi
    t1 = nominal + du / u_rate
    while t1 < 0.0:
        t1 += TWO_PI / u_rate
    return t1, t1 + sep


def centre_free_pairs(maneuvers: Sequence[Maneuver], u0_rad: float, u_rate: float) -> tuple[Maneuver, ...]:
    """Pairs with Δe = 0 (equal halves, u2 = u1 + π) may sit at any phase (Kuga Eqs 46-48, the degenerate
    direction): put their first burn a quarter orbit before the epoch, so the pair is centred exactly on the
    model's jump time instead of at the nearest pass of the solver's u1 (up to half an orbit away)."""
    out = []
    for m in maneuvers:
        free = (m.delta_ex == 0.0 and m.delta_ey == 0.0 and m.dv1_mps == m.dv2_mps and m.dv1_mps != 0.0
                and abs(((m.u2_rad - m.u1_rad) % TWO_PI) - math.pi) < 1e-9)
        if free:
            u1 = (u0_rad + u_rate * (m.epoch_s - 0.5 * math.pi / u_rate)) % TWO_PI
            m = replace(m, u1_rad=u1, u2_rad=(u1 + math.pi) % TWO_PI)
        out.append(m)
    return tuple(out)


def maneuver_burns(m: Maneuver, u0_rad: float, u_rate: float, scale: float = 1.0) -> list[Burn]:
    """The maneuver's tangential burns (RTN ΔV), sizes scaled by ``scale`` (a targeting correction)."""
    t1, t2 = burn_times(m, u0_rad, u_rate)
    out = []
    if m.dv1_mps != 0.0:
        out.append(Burn(t1, np.array([0.0, m.dv1_mps * scale, 0.0])))
    if m.dv2_mps != 0.0:
        out.append(Burn(t2 if m.dv1_mps != 0.0 else t1, np.array([0.0, m.dv2_mps * scale, 0.0])))
    return out


@dataclass(frozen=True)
class TruthRun:
    t_s: np.ndarray
    drift_m: np.ndarray
    mean_a_m: np.ndarray
    e_dev: np.ndarray  # |e − e_frozen| of the orbit-averaged e vector (the mean-element theory's frozen point)
    burns: tuple[Burn, ...]
    ex: np.ndarray | None = None  # orbit-averaged e cos w, e sin w of the truth
    ey: np.ndarray | None = None
    raan_rad: np.ndarray | None = None  # orbit-averaged right ascension of the node (unwrapped) and inclination
    i_rad: np.ndarray | None = None
    # the extra (out-of-plane) burns among ``burns``, and the truth's true argument of latitude at each (rad)
    extra_burns: tuple[Burn, ...] = ()
    extra_burn_u_rad: tuple[float, ...] = ()
    # orbit-averaged Ω and i at t = 0 of the burn-free orbit (the first sample's average window may hold a burn)
    raan0_avg_rad: float | None = None
    i0_avg_rad: float | None = None


def _averaged(track: ReferenceTrack, t: np.ndarray, states: np.ndarray, period: float,
              e0_dev: tuple[float, float] = (0.0, 0.0), el: dict[str, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Orbit-averaged D, a and |e − e_frozen|. The averaged e of the osculating truth carries a bias against the
    mean-element theory's (as a does: models.truth); it is removed by starting the deviation at the initial
    state's mean deviation ``e0_dev`` (from the case's mean elements) and following the averaged e from there."""
    el = nonsingular_arrays(states) if el is None else el
    d = track.drift_m(t, orbit_average(t, el["raan"], period), orbit_average(t, el["u"], period))
    a = orbit_average(t, el["a"], period)
    ex = orbit_average(t, el["ex"], period)
    ey = orbit_average(t, el["ey"], period)
    return d, a, np.hypot(ex - ex[0] + e0_dev[0], ey - ey[0] + e0_dev[1]), ex, ey


def true_argument_of_latitude_rad(y: np.ndarray) -> float:
    """Angle (rad, 0..2π) of the position from the ascending node in the orbit plane of a Cartesian state."""
    r, v = np.asarray(y[:3], dtype=float), np.asarray(y[3:6], dtype=float)
    h = np.cross(r, v)
    node = np.array([-h[1], h[0], 0.0])  # z × h
    node /= np.linalg.norm(node)
    q = np.cross(h / np.linalg.norm(h), node)
    return float(math.atan2(float(r @ q), float(r @ node)) % TWO_PI)


def execute(prop: TruthPropagator, y0: np.ndarray, track: ReferenceTrack, u0_rad: float,
            maneuvers: Sequence[Maneuver], horizon_s: float, scales: Sequence[float] | None = None,
            sample_s: float = SAMPLE_S, e0_dev: tuple[float, float] = (0.0, 0.0),
            extra_burns: Sequence[Burn] = ()) -> TruthRun:
    """The maneuvers executed open loop in the truth (the one executor); orbit-averaged D, a, e, Ω and i.

    ``extra_burns``: impulses executed in the same run beside the maneuvers' (the out-of-plane node burns of
    ``analytics.ltdn_plan.out_of_plane_burns``); the truth's true argument of latitude at each is recorded
    (a node burn meant for u = 0 or π that lands elsewhere changes Ω instead of i)."""
    ref = track.ref
    period = TWO_PI / ref.u_dot
    sc = list(scales) if scales is not None else [1.0] * len(maneuvers)
    extra = tuple(sorted(extra_burns, key=lambda b: b.t_s))
    burns = sorted([*(b for m, s in zip(maneuvers, sc, strict=True) for b in maneuver_burns(m, u0_rad, ref.u_dot, s)),
                    *extra], key=lambda b: b.t_s)
    t_all = np.arange(0.0, horizon_s + period + sample_s, sample_s)
    if extra:  # the states at the extra burns' times too (just after the impulse: the position is the burn's)
        t_prop = np.union1d(t_all, [b.t_s for b in extra if 0.0 <= b.t_s <= t_all[-1]])
        states_p, _ = prop.propagate(y0, t_prop, burns)
        at = {float(t): k for k, t in enumerate(t_prop)}
        u_at = tuple(true_argument_of_latitude_rad(states_p[at[float(b.t_s)]]) if float(b.t_s) in at else math.nan
                     for b in extra)
        states = states_p[np.searchsorted(t_prop, t_all)]
    else:
        states, _ = prop.propagate(y0, t_all, burns)
        u_at = ()
    anchor = None
    if extra and extra[0].t_s < period + sample_s:  # the first average window holds a node burn: a burn-free orbit
        t0 = np.arange(0.0, max(ANCHOR_S, 2.0 * period), sample_s)  # long enough for the trend fit not to bias it
        anchor = t0, prop.propagate(y0, t0)[0]
    return truth_run(track, t_all, states, horizon_s, tuple(burns), e0_dev, extra, u_at, anchor)


def truth_run(track: ReferenceTrack, t_all: np.ndarray, states: np.ndarray, horizon_s: float,
              burns: tuple[Burn, ...], e0_dev: tuple[float, float] = (0.0, 0.0), extra: tuple[Burn, ...] = (),
              u_at: tuple[float, ...] = (), anchor: tuple[np.ndarray, np.ndarray] | None = None) -> TruthRun:
    """Orbit-averaged elements of truth states sampled at ``t_all`` (to a period past the horizon), kept to the
    horizon. ``anchor``: times and states of a burn-free run whose averages give Ω and i at t = 0."""
    period = TWO_PI / track.ref.u_dot
    el = nonsingular_arrays(states)
    d, a, e, ex, ey = _averaged(track, t_all, states, period, e0_dev, el)
    raan = orbit_average(t_all, el["raan"], period)
    inc = orbit_average(t_all, el["i"], period)
    raan0, inc0 = float(raan[0]), float(inc[0])
    if anchor is not None:
        el0 = nonsingular_arrays(anchor[1])
        raan0 = float(orbit_average(anchor[0], el0["raan"], period)[0])
        inc0 = float(orbit_average(anchor[0], el0["i"], period)[0])
    keep = t_all <= horizon_s + 1e-6
    return TruthRun(t_all[keep], d[keep], a[keep], e[keep], burns, ex[keep], ey[keep], raan[keep], inc[keep],
                    extra, u_at, raan0, inc0)


@dataclass(frozen=True)
class Targeting:
    scales: tuple[float, ...]  # executed / planned size of each maneuver
    clearance_m: tuple[float, ...]  # each arc's smallest distance to the band in the truth (m; < 0: outside)
    truth_runs: int
    run: TruthRun | None = None  # the kept arcs joined: the truth run of the targeted maneuvers (see target_in_truth)

    def to_dict(self) -> dict[str, object]:
        return {"size_corrections": [s - 1.0 for s in self.scales], "arc_clearance_m": list(self.clearance_m),
                "truth_runs": self.truth_runs}


def target_in_truth(prop: TruthPropagator, y0: np.ndarray, track: ReferenceTrack, u0_rad: float,
                    maneuvers: Sequence[Maneuver], d_next_m: Sequence[float] | np.ndarray, horizon_s: float,
                    band_m: tuple[float, float], gain_per_s: float, min_clear_m: float,
                    tol_m: float = TARGET_TOL_M, e0_dev: tuple[float, float] = (0.0, 0.0),
                    extra_burns: Sequence[Burn] = ()) -> Targeting:
    """Each maneuver's size re-aimed, in order, in the truth (see the module docstring).

    ``d_next_m[k]``: the plan's D just before maneuver k+1 (D(T) for the last one). A run whose D at the arc's end
    is within ``tol_m`` of the aim is kept (the next arc starts from the state it left, so the miss is taken up
    there). Every run samples the states on :func:`execute`'s grid; the kept runs, each from the state the
    previous one left at its next burn, join into the truth run of the targeted maneuvers (``Targeting.run``:
    the same integration as :func:`execute`'s, restarted at each maneuver's first burn). ``extra_burns``:
    impulses executed in the same truth beside the maneuvers' (the out-of-plane node burns of an LTDN band,
    ``analytics.ltdn_plan``), at their times, not re-aimed: each arc's trials include the ones inside it."""
    ref = track.ref
    period = TWO_PI / ref.u_dot
    lo_b, hi_b = band_m
    ms = sorted(maneuvers, key=lambda m: m.epoch_s)
    starts = [maneuver_burns(m, u0_rad, ref.u_dot)[0].t_s if (m.dv1_mps or m.dv2_mps) else m.epoch_s for m in ms]
    grid = np.arange(0.0, horizon_s + period + SAMPLE_S, SAMPLE_S)  # execute's samples
    st = prop.stepper(y0, 0.0)
    y, mass = None, prop.satellite.mass_kg
    scales: list[float] = []
    clear: list[float] = []
    pieces: list[np.ndarray] = []  # the kept runs' states on the grid, in order
    burns: list[Burn] = []
    runs = 0
    half_w, mid = 0.5 * (hi_b - lo_b), 0.5 * (hi_b + lo_b)

    extra = sorted(extra_burns, key=lambda b: b.t_s)

    def on_grid(t_a: float, t_b: float) -> np.ndarray:
        return grid[(grid >= t_a) & (grid < t_b)]

    def run(y: np.ndarray, mass: float, t1: float, m: Maneuver, scale: float, t_stop: float,
            t_next: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, float, np.ndarray, list[Burn]]:
        """The arc from the maneuver's first burn: its D from its last burn to ``t_stop`` (what the targeting
        reads), the state at the next maneuver's first burn, the mass, the grid states before that burn (the
        joined run's) and the impulses executed."""
        s = prop.stepper(y, t1, mass)
        own = maneuver_burns(m, u0_rad, ref.u_dot, scale)
        t_keep = t_next if t_next is not None else math.inf  # the next arc starts there
        # the node burns up to the next maneuver's first burn (that arc starts there), or to the end for the last
        seq = sorted([*own, *(b for b in extra if t1 <= b.t_s < (t_keep if t_next is not None else t_stop))],
                     key=lambda b: b.t_s)
        ts_parts, x_parts = [], []  # grid samples between the impulses
        for b in seq:
            tg = on_grid(s.t, b.t_s)
            ts_parts.append(tg)
            x_parts.append(s.states_at(tg))
            s.advance_to(b.t_s)
            s.apply_impulse(b.dv_rtn_mps)
        tail = grid[(grid >= s.t) & (grid < t_stop)]
        if t_next is not None:
            tail = np.union1d(tail, [t_next])
        ts = np.concatenate([*ts_parts, tail])
        x = np.concatenate([*x_parts, s.states_at(tail)])
        t_from = own[-1].t_s if own else t1
        w = ts >= t_from
        d = _averaged(track, ts[w], x[w], period)[0]
        y_next = x[int(np.searchsorted(ts, t_next))] if t_next is not None else None
        kept = np.isin(ts, grid) & (ts < t_keep)
        return ts[w], d, y_next, s.mass_kg, x[kept], seq

    for k, m in enumerate(ms):
        t1 = float(starts[k])
        if y is None:
            for b in (b for b in extra if b.t_s < t1):  # node burns before the first maneuver
                pieces.append(st.states_at(on_grid(st.t, b.t_s)))
                st.advance_to(b.t_s)
                st.apply_impulse(b.dv_rtn_mps)
                burns.append(b)
            pieces.append(st.states_at(on_grid(st.t, t1)))
            y = st.advance_to(t1)
            mass = st.mass_kg
        last = k == len(ms) - 1
        t_e = horizon_s if last else float(ms[k + 1].epoch_s)
        t_next = None if last else float(starts[k + 1])
        t_stop = max(min(horizon_s, t_e + (period / 2 if not last else 0.0)), t1 + 2.5 * period)
        if last:  # the joined run goes a period past the horizon (execute's averaging windows)
            t_stop = max(t_stop, float(grid[-1]) + 1.0)
        scale, sens = 1.0, None
        trials: list[tuple[float, np.ndarray]] = []
        da = float(m.delta_a_m)
        for it in range(3):
            ts, d, y_n, m_n, kept, bs = run(y, mass, t1, m, scale, t_stop, t_next)
            runs += 1
            w = (ts > m.epoch_s + period) & (ts <= t_e)
            trials.append((scale, d))
            if it == 2 or not np.any(w) or da == 0.0:
                break
            if sens is None:
                sens = gain_per_s * da * (ts - m.epoch_s)  # ∂D/∂scale
            else:
                (s0, d0), (s1, d1) = trials[-2], trials[-1]
                sens = (d1 - d0) / (s1 - s0) if abs(s1 - s0) > 1e-9 else sens
            dw, sw = d[w] - mid, sens[w]

            def clearance(x: float, dw: np.ndarray = dw, sw: np.ndarray = sw, x0: float = scale) -> float:
                dd = dw + sw * (x - x0)
                return float(min(half_w - np.max(dd), np.min(dd) + half_w))

            j_end = int(np.argmin(np.abs(ts - t_e)))
            x_end = scale + (float(d_next_m[k]) - float(d[j_end])) / float(sens[j_end]) if sens[j_end] else scale
            if clearance(x_end) >= min_clear_m:
                if abs((x_end - scale) * float(sens[j_end])) < tol_m and clearance(scale) >= min_clear_m:
                    break  # the run just made is within tol_m of the aim: keep it, no further truth run
                scale = x_end
                continue
            x_lo, x_hi = scale - 0.3 * abs(scale) - 0.05, scale + 0.3 * abs(scale) + 0.05
            for _ in range(80):  # ternary search on the concave clearance
                m1, m2 = x_lo + (x_hi - x_lo) / 3, x_hi - (x_hi - x_lo) / 3
                if clearance(m1) < clearance(m2):
                    x_lo = m1
                else:
                    x_hi = m2
            scale = 0.5 * (x_lo + x_hi)
        w = (ts > m.epoch_s + period) & (ts <= t_e)
        clear.append(float(min(hi_b - np.max(d[w]), np.min(d[w]) - lo_b)) if np.any(w) else math.nan)
        scales.append(scale)
        pieces.append(kept)
        burns.extend(bs)
        if y_n is None:
            break
        y, mass = y_n, m_n
    joined = None
    states = np.concatenate(pieces) if pieces else np.empty((0, 6))
    if len(scales) == len(ms) and states.shape[0] == grid.size and not extra:  # (extra: execute records their u)
        joined = truth_run(track, grid, states, horizon_s, tuple(burns), e0_dev)
    return Targeting(tuple(scales), tuple(clear), runs, joined)


def scaled(maneuvers: Sequence[Maneuver], scales: Sequence[float], note: str = "") -> tuple[Maneuver, ...]:
    """The maneuvers with their sizes (Δa, Δe, ΔV) scaled by the targeting corrections."""
    out = []
    for m, s in zip(sorted(maneuvers, key=lambda x: x.epoch_s), scales, strict=False):
        out.append(replace(m, delta_a_m=m.delta_a_m * s, delta_ex=m.delta_ex * s, delta_ey=m.delta_ey * s,
                           dv1_mps=m.dv1_mps * s, dv2_mps=m.dv2_mps * s, propellant_kg=m.propellant_kg * s,
                           reason=f"{m.reason}; targeted in the truth: size x{s:.5f}{note}"))
    return tuple(out)


def identify(t: np.ndarray, d: np.ndarray, epochs: np.ndarray, da: np.ndarray, t_end: float,
             lam: float = 1e3) -> tuple[DdotProfile, float, float, float, float]:
    """Least squares of a truth run's D(t) = d0 + v0 t + Σ c_j Φ_j(t) + γ Σ Δa_k (t − t_k)+: daily
    piecewise-linear D'' nodes c_j (second differences regularised, weight ``lam``) and one dḊ/dΔa γ for
    all burns (a free jump per burn is nearly collinear with the D'' nodes). Returns (D'' profile, d0, v0,
    γ, rms of the fit)."""
    step = float(t[1] - t[0]) if t.size > 1 else IDENTIFY_STEP_S
    sel = slice(None, None, max(1, int(round(IDENTIFY_STEP_S / step))))  # D is orbit-averaged: smooth at 2 h
    tt, dd = t[sel], d[sel]
    grid = np.arange(0.0, t_end + DAY, DAY)
    cols = [np.ones_like(tt), tt / DAY]
    for j in range(grid.size):
        e = np.zeros(grid.size)
        e[j] = 1.0 / DAY**2
        cols.append(DdotProfile(grid, e).i2(tt))
    g_col = sum((np.maximum(tt - ep, 0.0) * a_k for ep, a_k in zip(epochs, da, strict=True)), np.zeros_like(tt))
    g_scale = float(np.max(np.abs(g_col))) or 1.0  # columns of comparable size for the SVD
    cols.append(g_col / g_scale)
    a = np.column_stack(cols)
    n = grid.size
    pen = np.zeros((n - 2, a.shape[1]))
    for j in range(n - 2):
        pen[j, 2 + j:5 + j] = (1.0, -2.0, 1.0)
    x, *_ = np.linalg.lstsq(np.vstack([a, math.sqrt(lam) * pen]), np.concatenate([dd, np.zeros(n - 2)]),
                            rcond=None)
    rms = float(np.sqrt(np.mean((dd - a @ x) ** 2)))
    return (DdotProfile(grid, x[2:2 + n] / DAY**2, source="identified from the truth"), float(x[0]),
            float(x[1]) / DAY, float(x[2 + n]) / g_scale, rms)
