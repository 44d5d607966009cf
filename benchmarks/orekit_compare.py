"""trackkeeper's Cowell truth propagator side by side with Orekit (issue 2, section 4).

Same case in both, 30 days from the same initial Cartesian state (the CBERS reference state of
models/truth.initial_state_on_reference, epoch 2001-01-01):
  * central body + J2 only, with trackkeeper's mu, R_e and J2 (models/constants.py); Orekit's
    J2OnlyPerturbation in EME2000 (no harmonics data needed);
  * drag with one exponential layer, Vallado Table 8-4's 700 km row (rho0 = 3.614e-14 kg/m^3 at
    h0 = 700 km, H = 88.667 km), applied at every altitude (the orbit stays within 760-800 km):
    Orekit's SimpleExponentialAtmosphere, trackkeeper's exponential drag given a one-row table
    (DensitySource(expo=...)); altitude above the WGS-84 ellipsoid in both;
  * an atmosphere co-rotating at the constant rate omega_E about the z axis of the inertial frame
    (trackkeeper's model: EME2000 with no precession, nutation or polar motion). In Orekit the body
    frame is a child of EME2000 with a fixed transform carrying the rotation rate omega_E z: the
    atmosphere's velocity is omega_E z x r exactly, and with an axisymmetric ellipsoid and an
    altitude-only density the missing rotation angle changes nothing;
  * CBERS preset ballistic coefficient (IsotropicDrag with area and C_D, mass 1450 kg);
  * Dormand-Prince 8(5,3) with the same scalar tolerances on the Cartesian state, at trackkeeper's
    defaults (rtol 1e-10, atol 1e-4) and tight (rtol 1e-12, atol 1e-7) to measure each tool's own
    integration error; trackkeeper with both its integrators (``cyrk``: CyRK's compiled DOP853, the
    default; ``dop853``: scipy's, stepped from Python), timed in the same process as Orekit;
  * a work-precision comparison: each tool at several tolerances, run time against the error in
    mean a and D after 30 days relative to the tool's own reference run at rtol 1e-13, atol 1e-8, and
    trackkeeper's run time interpolated (log-log) at each Orekit run's error ("equal accuracy").
Orekit needs no orekit-data files for this case: it uses TAI, EME2000 and a user frame only.

    pip install -r benchmarks/requirements-orekit.txt
    PYTHONPATH=. python -m benchmarks.orekit_compare

Writes benchmarks/results/orekit.md (or, if Orekit cannot be run, why).
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import sys
import time
import traceback
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from models import forces as F
from models.constants import FLATTENING, J2, MU_EARTH, OMEGA_EARTH, R_EARTH
from models.elements import nonsingular_arrays
from models.propagator import DensitySource, ForceModel, TruthPropagator, orbit_average
from models.reference import design_reference
from models.satellite import preset
from models.truth import InitialState, initial_state_on_reference

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
DAYS = 30
DAY_S = 86400.0
SAMPLE_S = 60.0  # s, output sampling for orbit averaging
# Vallado (2013) Table 8-4, 700 km row: base altitude m, density kg/m^3, scale height m
LAYER = (700e3, 3.614e-14, 88.667e3)
TOLERANCES = {"default": (1e-10, 1e-4), "tight": (1e-12, 1e-7)}  # rtol, atol (m, m/s)
# work-precision ladder (rtol, atol) and the reference each tool's error is measured against
LADDER = ((1e-8, 1e-2), (1e-9, 1e-3), (1e-10, 1e-4), (1e-11, 1e-5), (1e-12, 1e-7))
REFERENCE_TOL = (1e-13, 1e-8)
TIMING_RUNS = 5
TOOLS = ("cyrk", "dop853", "orekit")  # trackkeeper's two integrators, then Orekit
LABEL = {"cyrk": "trackkeeper cyrk", "dop853": "trackkeeper scipy dop853", "orekit": "Orekit"}
RESULTS = Path(__file__).parent / "results" / "orekit.md"
COMMAND = "PYTHONPATH=. python -m benchmarks.orekit_compare"


# --- trackkeeper -----------------------------------------------------------------------------------


def trackkeeper_propagator(rtol: float, atol: float, integrator: str = "cyrk") -> TruthPropagator:
    fm = ForceModel(zonal_degree=2, drag="exponential", third_body=False, srp=False)
    density = DensitySource(np.zeros((1, 2, 2)), np.ascontiguousarray([LAYER], dtype=float))
    return TruthPropagator(fm, preset("cbers"), EPOCH, density=density, rtol=rtol, atol=atol, integrator=integrator)


def trackkeeper_run(y0: np.ndarray, t_s: np.ndarray, rtol: float, atol: float,
                    integrator: str = "cyrk") -> tuple[float, np.ndarray, int]:
    """Wall time, states at t_s, integrator steps."""
    st = trackkeeper_propagator(rtol, atol, integrator).stepper(y0)
    t0 = time.perf_counter()
    out = st.states_at(t_s)
    return time.perf_counter() - t0, out, st.n_steps


# --- Orekit ----------------------------------------------------------------------------------------


class Orekit:
    """The Orekit side, built once per process (JVM started in __init__)."""

    def __init__(self) -> None:
        import orekit_jpype

        orekit_jpype.initVM()
        from org.hipparchus.geometry.euclidean.threed import Rotation, Vector3D
        from org.orekit.bodies import OneAxisEllipsoid
        from org.orekit.frames import FixedTransformProvider, Frame, FramesFactory, Transform
        from org.orekit.models.earth.atmosphere import SimpleExponentialAtmosphere
        from org.orekit.time import AbsoluteDate, TimeScalesFactory

        self.V = Vector3D
        tai = TimeScalesFactory.getTAI()
        # the epoch only labels the arc: no force in this case depends on absolute time
        self.date0 = AbsoluteDate(EPOCH.year, EPOCH.month, EPOCH.day, 0, 0, 0.0, tai)
        self.eme = FramesFactory.getEME2000()
        spin = Transform(self.date0, Rotation.IDENTITY, Vector3D(0.0, 0.0, OMEGA_EARTH))
        self.body_frame = Frame(self.eme, FixedTransformProvider(spin), "rotating at omega_E about z", False)
        self.shape = OneAxisEllipsoid(R_EARTH, FLATTENING, self.body_frame)
        self.atmosphere = SimpleExponentialAtmosphere(self.shape, LAYER[1], LAYER[0], LAYER[2])

    def propagator(self, y0: np.ndarray, rtol: float, atol: float) -> Any:
        from org.hipparchus.ode.nonstiff import DormandPrince853Integrator
        from org.orekit.forces.drag import DragForce, IsotropicDrag
        from org.orekit.forces.gravity import J2OnlyPerturbation
        from org.orekit.orbits import CartesianOrbit, OrbitType
        from org.orekit.propagation import SpacecraftState
        from org.orekit.propagation.numerical import NumericalPropagator
        from org.orekit.utils import PVCoordinates

        sat = preset("cbers")
        V = self.V
        pv = PVCoordinates(V(*map(float, y0[:3])), V(*map(float, y0[3:])))
        orbit = CartesianOrbit(pv, self.eme, self.date0, MU_EARTH)
        integrator = DormandPrince853Integrator(1e-3, DAYS * DAY_S, atol, rtol)
        prop = NumericalPropagator(integrator)
        prop.setOrbitType(OrbitType.CARTESIAN)
        prop.setMu(MU_EARTH)
        prop.addForceModel(J2OnlyPerturbation(MU_EARTH, R_EARTH, J2, self.eme))
        prop.addForceModel(DragForce(self.atmosphere, IsotropicDrag(sat.drag_area_m2, sat.cd)))
        prop.setInitialState(SpacecraftState(orbit, sat.mass_kg))
        return prop

    def end_state(self, y0: np.ndarray, t_end_s: float, rtol: float, atol: float) -> tuple[float, np.ndarray]:
        prop = self.propagator(y0, rtol, atol)
        t0 = time.perf_counter()
        state = prop.propagate(self.date0.shiftedBy(float(t_end_s)))
        wall = time.perf_counter() - t0
        return wall, self._pv(state.getPVCoordinates(self.eme))

    def sampled(self, y0: np.ndarray, t_s: np.ndarray, rtol: float, atol: float) -> tuple[float, float, np.ndarray]:
        """(propagation wall with the ephemeris generator, sampling wall, states at t_s)."""
        prop = self.propagator(y0, rtol, atol)
        gen = prop.getEphemerisGenerator()
        t0 = time.perf_counter()
        prop.propagate(self.date0.shiftedBy(float(t_s[-1])))
        eph = gen.getGeneratedEphemeris()
        wall = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = np.array([self._pv(eph.getPVCoordinates(self.date0.shiftedBy(float(t)), self.eme)) for t in t_s])
        return wall, time.perf_counter() - t0, out

    def steps(self, y0: np.ndarray, t_end_s: float, rtol: float, atol: float) -> int:
        from jpype import JImplements, JOverride

        @JImplements("org.orekit.propagation.sampling.OrekitStepHandler")
        class Counter:
            def __init__(self) -> None:
                self.n = 0

            @JOverride
            def handleStep(self, interpolator: Any) -> None:  # Java interface method name
                self.n += 1

            @JOverride
            def init(self, s0: Any, t: Any) -> None:
                pass

            @JOverride
            def finish(self, s: Any) -> None:
                pass

        prop = self.propagator(y0, rtol, atol)
        counter = Counter()
        prop.setStepHandler(counter)
        prop.propagate(self.date0.shiftedBy(float(t_end_s)))
        return counter.n

    def geodetic_altitude(self, r_m: np.ndarray) -> float:
        gp = self.shape.transform(self.V(*map(float, r_m)), self.eme, self.date0)
        return float(gp.getAltitude())

    @staticmethod
    def _pv(pv: Any) -> np.ndarray:
        p, v = pv.getPosition(), pv.getVelocity()
        return np.array([p.getX(), p.getY(), p.getZ(), v.getX(), v.getY(), v.getZ()])


# --- analysis --------------------------------------------------------------------------------------


def mean_a_and_drift(t: np.ndarray, states: np.ndarray, ini: InitialState, period_s: float) -> tuple[np.ndarray, ...]:
    el = nonsingular_arrays(states)
    avg = {k: orbit_average(t, el[k], period_s) for k in ("a", "raan", "u")}
    return avg["a"], np.asarray(ini.track.drift_m(t, avg["raan"], avg["u"]))


def versions() -> str:
    out = []
    for n in ("orekit-jpype", "jpype1", "numpy", "scipy", "numba"):
        try:
            out.append(f"{n} {metadata.version(n)}")
        except metadata.PackageNotFoundError:
            out.append(f"{n} (not installed)")
    return ", ".join(out) + f", Python {platform.python_version()}"


def java_version() -> str:
    try:
        from java.lang import System

        return f"Java {System.getProperty('java.version')} ({System.getProperty('java.vm.name')})"
    except Exception:  # best effort, for the report header
        return "Java (unknown)"


def orekit_version() -> str:
    """From the bundled jar's name (the jar's manifest carries no Implementation-Version)."""
    import orekit_jpype

    jars = sorted((Path(orekit_jpype.__file__).parent / "jars").glob("orekit-*.jar"))
    return jars[0].stem.removeprefix("orekit-") if jars else "unknown"


def main() -> None:
    lines: list[str] = []

    def emit(s: str = "") -> None:
        print(s, flush=True)
        lines.append(s)

    header = [
        "# trackkeeper vs Orekit: J2 + exponential atmosphere, 30 days (issue 2, section 4)",
        "",
        f"Command: `{COMMAND}` ({datetime.now(UTC):%Y-%m-%d %H:%M} UTC, 2-core machine, "
        f"1-minute load average at the start {os.getloadavg()[0]:.2f})",
        "",
    ]
    try:
        orekit = Orekit()
    except Exception as exc:  # the reason goes into the report
        text = "\n".join(header) + (
            "\nOrekit could not be started, so there is no comparison.\n\n```\n"
            + "".join(traceback.format_exception(exc)) + "```\n"
        )
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(text)
        print(text, file=sys.stderr)
        raise SystemExit(1) from exc

    for s in header:
        emit(s)
    sat = preset("cbers")
    ref = design_reference(14, 9, 26, 10.5)
    ini = initial_state_on_reference(ref, EPOCH)
    y0 = ini.y0
    t_end = DAYS * DAY_S
    t = np.arange(0.0, t_end + 0.5 * SAMPLE_S, SAMPLE_S)
    period = 2 * math.pi / ref.u_dot

    emit(f"Versions: Orekit {orekit_version()}, {java_version()}; {versions()}.")
    emit()
    emit(f"Case: initial state = CBERS reference state (osculating, EME2000), r0 = "
         f"({y0[0]:.3f}, {y0[1]:.3f}, {y0[2]:.3f}) m, v0 = ({y0[3]:.6f}, {y0[4]:.6f}, {y0[5]:.6f}) m/s; "
         f"mu = {MU_EARTH:.9e} m^3/s^2, R_e = {R_EARTH:.1f} m, J2 = {J2:.16e}, f = 1/{1 / FLATTENING:.9f}, "
         f"omega_E = {OMEGA_EARTH:.6e} rad/s; one exponential layer rho0 = {LAYER[1]:.4g} kg/m^3 at "
         f"h0 = {LAYER[0] / 1e3:.0f} km, H = {LAYER[2] / 1e3:.3f} km (Vallado Table 8-4, 700 km row); "
         f"C_D = {sat.cd}, A = {sat.drag_area_m2} m^2, m = {sat.mass_kg} kg (B = {sat.ballistic_m2_per_kg:.5f} "
         f"m^2/kg). Orekit: NumericalPropagator, OrbitType.CARTESIAN, DormandPrince853Integrator "
         f"(min step 1 ms, scalar tolerances), J2OnlyPerturbation, DragForce + IsotropicDrag, "
         f"SimpleExponentialAtmosphere on a OneAxisEllipsoid whose frame co-rotates with omega_E about z. "
         f"trackkeeper: TruthPropagator(ForceModel(zonal_degree=2, drag='exponential', third_body=False), "
         f"DensitySource(expo=one row)) with integrator='cyrk' (CyRK's compiled C++ DOP853, the default) and "
         f"integrator='dop853' (scipy's DOP853 stepped from Python).")
    emit()
    emit("The machine (2 cores) was shared with other engineers' jobs during the run: every time is the median of "
         f"{TIMING_RUNS} runs, the tools alternating run by run in this one process, so the ratios are meaningful "
         "even where the absolute times are inflated.")
    emit()

    def run_end(tool: str, rtol: float, atol: float) -> tuple[float, np.ndarray, int]:
        if tool == "orekit":
            w, ye = orekit.end_state(y0, t_end, rtol, atol)
            return w, ye, -1
        w, out, n = trackkeeper_run(y0, np.array([t_end]), rtol, atol, tool)
        return w, out[0], n

    def run_series(tool: str, rtol: float, atol: float) -> tuple[np.ndarray, float, float]:
        """States every SAMPLE_S, wall of the run, wall of sampling (Orekit: ephemeris sampled from Python)."""
        if tool == "orekit":
            w, ws, out = orekit.sampled(y0, t, rtol, atol)
            return out, w, ws
        w, out, _ = trackkeeper_run(y0, t, rtol, atol, tool)
        return out, w, 0.0

    # warm-up: numba kernels, CyRK's callback and the JVM's JIT (one full 30-day run each, untimed)
    for tool in TOOLS:
        run_end(tool, *TOLERANCES["default"])

    # --- timing: integration only, state at day 30, same process, alternating -----------------------
    tols = sorted(set(LADDER) | set(TOLERANCES.values()), reverse=True)
    walls: dict[tuple[str, tuple[float, float]], list[float]] = {(k, tol): [] for k in TOOLS for tol in tols}
    end_states: dict[tuple[str, tuple[float, float]], np.ndarray] = {}
    steps: dict[tuple[str, tuple[float, float]], int] = {}
    load_start = os.getloadavg()[0]
    for _ in range(TIMING_RUNS):
        for tol in tols:
            for tool in TOOLS:
                w, ye, n = run_end(tool, *tol)
                walls[(tool, tol)].append(w)
                end_states[(tool, tol)], steps[(tool, tol)] = ye, n
    for tol in tols:
        steps[("orekit", tol)] = orekit.steps(y0, t_end, *tol)
    med = {k: statistics.median(v) for k, v in walls.items()}
    for tool in TOOLS:  # references (untimed)
        end_states[(tool, REFERENCE_TOL)] = run_end(tool, *REFERENCE_TOL)[1]

    # --- sampled series (60 s) for mean a and D --------------------------------------------------
    series: dict[tuple[str, tuple[float, float]], np.ndarray] = {}
    sampled_walls: dict[tuple[str, tuple[float, float]], tuple[float, float]] = {}
    for tol in [*tols, REFERENCE_TOL]:
        for tool in TOOLS:
            series[(tool, tol)], w, ws = run_series(tool, *tol)
            sampled_walls[(tool, tol)] = (w, ws)
    derived = {k: mean_a_and_drift(t, s, ini, period) for k, s in series.items()}
    load_end = os.getloadavg()[0]

    dflt, tight = TOLERANCES["default"], TOLERANCES["tight"]
    emit("## Run time (same process, warm: one untimed 30-day run of each first)")
    emit()
    emit(f"Integration only, 30 days to the final state, median of {TIMING_RUNS} alternating runs (1-minute load "
         f"average {load_start:.2f} before the timed runs, {load_end:.2f} after).")
    emit()
    emit("| tolerances (rtol / atol) | cyrk s | scipy dop853 s | Orekit s | cyrk / Orekit | scipy dop853 / Orekit | "
         "cyrk steps | scipy steps | Orekit steps |")
    emit("|---|---|---|---|---|---|---|---|---|")
    for name, tol in TOLERANCES.items():
        wc, ws_, wo = med[("cyrk", tol)], med[("dop853", tol)], med[("orekit", tol)]
        emit(f"| {name} ({tol[0]:g} / {tol[1]:g}) | {wc:.3f} | {ws_:.3f} | {wo:.3f} | {wc / wo:.2f} | {ws_ / wo:.2f} | "
             f"{steps[('cyrk', tol)]} | {steps[('dop853', tol)]} | {steps[('orekit', tol)]} |")
    emit()
    emit("Single-threaded integrations; the JVM's JIT compiler and garbage collector may use the second core. cyrk "
         "integrates in solves from 3 h doubling to 1 day and may run up to a day past the last sample: its step "
         "count includes that look-ahead (the 30-day case ends inside its last 1-day solve).")
    emit()
    emit(f"With output every {SAMPLE_S:.0f} s ({t.size} samples): trackkeeper dense output inside the run; "
         "Orekit's ephemeris generator during the run, then sampled from Python (JPype call per sample). One run each.")
    emit()
    emit("| tolerances | cyrk s | scipy dop853 s | Orekit propagation + ephemeris s | Orekit sampling from Python s |")
    emit("|---|---|---|---|---|")
    for name, tol in TOLERANCES.items():
        emit(f"| {name} | {sampled_walls[('cyrk', tol)][0]:.3f} | {sampled_walls[('dop853', tol)][0]:.3f} | "
             f"{sampled_walls[('orekit', tol)][0]:.3f} | {sampled_walls[('orekit', tol)][1]:.3f} |")
    emit()

    def diffs(ka: tuple[str, tuple[float, float]], kb: tuple[str, tuple[float, float]]) -> tuple[float, ...]:
        a_a, d_a = derived[ka]
        a_b, d_b = derived[kb]
        dpos = float(np.linalg.norm(end_states[ka][:3] - end_states[kb][:3]))
        dvel = float(np.linalg.norm(end_states[ka][3:] - end_states[kb][3:]))
        return (float(a_a[-1] - a_b[-1]), float(d_a[-1] - d_b[-1]), float(np.max(np.abs(d_a - d_b))), dpos, dvel)

    def diff_row(label: str, ka: tuple[str, tuple[float, float]], kb: tuple[str, tuple[float, float]]) -> str:
        da, dd, dmax, dpos, dvel = diffs(ka, kb)
        return f"| {label} | {da:+.4f} | {dd:+.4f} | {dmax:.4f} | {dpos:.3f} | {dvel * 1e3:.3f} |"

    a_tk, d_tk = derived[("cyrk", REFERENCE_TOL)]
    emit("## Differences after 30 days")
    emit()
    emit(f"Mean a: orbit-averaged osculating a (one-orbit window, one-sided at the end of the series); D: Galski "
         f"Eq 1 from orbit-averaged RAAN and u against models.drift.ReferenceTrack of the reference state. "
         f"Over the 30 days the (reference-tolerance trackkeeper) mean a changes by {a_tk[-1] - a_tk[0]:+.2f} m and D "
         f"by {d_tk[-1] - d_tk[0]:+.1f} m (J2 only: the reference state is tuned for J2..J6, hence the D trend).")
    emit()
    emit("| comparison | mean a m | D m | max abs D diff over 30 d m | position m | velocity mm/s |")
    emit("|---|---|---|---|---|---|")
    for name, tol in TOLERANCES.items():
        emit(diff_row(f"trackkeeper cyrk - Orekit, {name} tolerances", ("cyrk", tol), ("orekit", tol)))
    emit(diff_row("trackkeeper cyrk - Orekit, reference tolerances (1e-13 / 1e-8)", ("cyrk", REFERENCE_TOL),
                  ("orekit", REFERENCE_TOL)))
    for name, tol in TOLERANCES.items():
        emit(diff_row(f"trackkeeper cyrk - scipy dop853, {name} tolerances", ("cyrk", tol), ("dop853", tol)))
    for tool in TOOLS:
        emit(diff_row(f"{LABEL[tool]} default - {LABEL[tool]} tight (own integration error)", (tool, dflt),
                      (tool, tight)))
    emit()

    # --- work-precision ---------------------------------------------------------------------------
    err: dict[tuple[str, tuple[float, float]], tuple[float, ...]] = {
        (tool, tol): diffs((tool, tol), (tool, REFERENCE_TOL)) for tool in TOOLS for tol in tols}
    emit("## Work-precision: run time against own integration error")
    emit()
    emit(f"Error of each run against the same tool at the reference tolerances (rtol {REFERENCE_TOL[0]:g}, atol "
         f"{REFERENCE_TOL[1]:g}) after 30 days: |D| and |mean a| as above, position at day 30; time = integration "
         f"only, median of {TIMING_RUNS}.")
    emit()
    emit("| rtol / atol | tool | s | steps | us per step | abs D error m | abs mean a error m | position error m |")
    emit("|---|---|---|---|---|---|---|---|")
    for tol in tols:
        for tool in TOOLS:
            e = err[(tool, tol)]
            emit(f"| {tol[0]:g} / {tol[1]:g} | {LABEL[tool]} | {med[(tool, tol)]:.3f} | {steps[(tool, tol)]} | "
                 f"{1e6 * med[(tool, tol)] / steps[(tool, tol)]:.1f} | {abs(e[1]):.4f} | {abs(e[0]):.5f} | "
                 f"{e[3]:.3f} |")
    emit()

    def time_at_error(tool: str, target: float, k: int) -> float:
        """Run time of ``tool`` at error ``target`` (column k of diffs), log-log interpolation of its ladder."""
        pts = sorted((max(abs(err[(tool, tol)][k]), 1e-12), med[(tool, tol)]) for tol in tols)
        le = np.log([p[0] for p in pts])
        lt = np.log([p[1] for p in pts])
        x = float(np.log(max(target, 1e-12)))
        if x <= le[0] or x >= le[-1]:
            return math.nan  # outside the measured range: no extrapolation
        return float(np.exp(np.interp(x, le, lt)))

    emit("### trackkeeper time at Orekit's accuracy")
    emit()
    emit("For each Orekit run: the time trackkeeper needs for the same error (its own ladder, log-log interpolation; "
         "'-' where Orekit's error lies outside trackkeeper's measured range), by position error after 30 days and "
         "by |D| error after 30 days.")
    emit()
    emit("| Orekit rtol / atol | Orekit s | Orekit position error m | cyrk s at that error | cyrk / Orekit | "
         "scipy s at that error | scipy / Orekit | Orekit abs D error m | cyrk / Orekit at that D error |")
    emit("|---|---|---|---|---|---|---|---|---|")
    ratios: list[float] = []
    for tol in tols:
        wo = med[("orekit", tol)]
        e_pos, e_d = err[("orekit", tol)][3], abs(err[("orekit", tol)][1])
        tc, tsp, tcd = time_at_error("cyrk", e_pos, 3), time_at_error("dop853", e_pos, 3), time_at_error("cyrk", e_d, 1)

        def fmt(x: float, nd: int = 3) -> str:
            return "-" if math.isnan(x) else f"{x:.{nd}f}"

        emit(f"| {tol[0]:g} / {tol[1]:g} | {wo:.3f} | {e_pos:.3f} | {fmt(tc)} | {fmt(tc / wo, 2)} | {fmt(tsp)} | "
             f"{fmt(tsp / wo, 2)} | {e_d:.4f} | {fmt(tcd / wo, 2)} |")
        ratios += [r for r in (tc / wo, tcd / wo) if not math.isnan(r)]
    emit()

    # --- geodetic altitude: trackkeeper's Bowring iteration vs Orekit's transform ---------------
    idx = np.linspace(0, t.size - 1, 2000).astype(int)
    st = series[("cyrk", tight)]
    tk_params = trackkeeper_propagator(*tight).params
    dh = np.array([F.geodetic_altitude(st[k, :3], tk_params) - orekit.geodetic_altitude(st[k, :3]) for k in idx])
    emit("## Geodetic altitude: trackkeeper vs Orekit")
    emit()
    emit(f"trackkeeper computes the height above the ellipsoid with two Bowring iterations "
         f"(models/forces.geodetic_altitude); Orekit with its OneAxisEllipsoid transform. Along this orbit (2000 "
         f"samples) trackkeeper - Orekit = {dh.min() * 1e3:+.3f} .. {dh.max() * 1e3:+.3f} mm.")
    emit()
    # --- where trackkeeper's time goes -----------------------------------------------------------
    p_vec, tk_dens = tk_params, trackkeeper_propagator(*dflt).density
    F.rhs(0.0, y0, p_vec, tk_dens.logrho, tk_dens.expo)
    n_calls = 20000
    t0 = time.perf_counter()
    for _ in range(n_calls):
        F.rhs(0.0, y0, p_vec, tk_dens.logrho, tk_dens.expo)
    per_call = (time.perf_counter() - t0) / n_calls
    us = {tool: 1e6 * med[(tool, dflt)] / steps[(tool, dflt)] for tool in TOOLS}
    met = bool(ratios) and max(ratios) <= 1.0
    emit("## Where the time goes (default tolerances)")
    emit()
    emit(f"Per DOP853 step: trackkeeper cyrk {us['cyrk']:.1f} us, scipy dop853 {us['dop853']:.1f} us, Orekit "
         f"{us['orekit']:.1f} us. The force model costs {1e6 * per_call:.2f} us per call from Python (12 calls "
         f"per step); scipy's DOP853 adds its per-step Python and small-array numpy work on top, while cyrk's C++ "
         f"DOP853 calls the compiled force model directly (numba C callback), so no Python runs per step.")
    emit()
    emit(f"Target 'no slower than Orekit for equal accuracy' (issue 2): {'met' if met else 'NOT met'} with the "
         f"default integrator cyrk (largest cyrk / Orekit time ratio at matched error above: "
         f"{max(ratios) if ratios else math.nan:.2f}; at equal tolerances cyrk / Orekit = "
         f"{med[('cyrk', dflt)] / med[('orekit', dflt)]:.2f} (default) and "
         f"{med[('cyrk', tight)] / med[('orekit', tight)]:.2f} (tight), with the same own integration error).")
    emit()
    emit("Notes: `orekitdata` (the orekit-data bundle on PyPI named in the brief) is not installable here: "
         "`pip install orekitdata` -> `ERROR: Could not find a version that satisfies the requirement orekitdata "
         "(from versions: none)`. This case needs no Orekit data (TAI, EME2000, J2OnlyPerturbation with explicit "
         "constants, a user-defined rotating frame). A co-rotating ITRF frame (IERS conventions, EOP) would need "
         "that data; it is not used, which is also what matches trackkeeper's model.")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text("\n".join(lines) + "\n")
    print(f"\nwritten to {RESULTS}")


if __name__ == "__main__":
    main()
