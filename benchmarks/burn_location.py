"""How much mean semi-major axis a commanded Δa buys, by where the burn is (noticed in issue 5's closed loop).

The closed loop turns a command Δa into tangential ΔV with Galski Eq 14, ``ΔV = V Δa / (2a)`` (V the
estimated speed at the burn, a the reference). The orbit-averaged a then changes by slightly more or less
than Δa, depending on the argument of latitude u of the burn: the frozen eccentricity (perigee near
u = 90°) and the J2 short-period terms make the local ``a V²/μ`` differ from 1 by a few 1e-3.

1. Drag-free truth (J2..J6, Sun, Moon; 2001-01-01 CBERS reference state): one tangential burn commanded at
   Δa = 10 m at u = 0°, 30°, ..., 330°, and a two-burn pair of two equal halves at u and u + 180° (Δe = 0);
   realised Δa = the median change of the orbit-averaged a from 1.5 to 5 orbits after the burn (against the
   same run without it).
2. Closed-loop year (moderate ±3900 m, seed 1, as in benchmarks/results/planner_closed_loop.md): Σ realised
   Δa (the simulator's mean a just after the last impulse less just before the first) against Σ commanded
   for the Galski law (single burns where it triggers) and nlp-mpc (two-burn pairs).

    PYTHONPATH=. python -m benchmarks.burn_location

Writes benchmarks/results/burn_location.md.
"""

from __future__ import annotations

import math
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.planner import closed_loop_scenario, md_table
from models.elements import nonsingular_arrays
from models.propagator import Burn, ForceModel, orbit_average
from models.reference import design_reference
from models.satellite import preset
from models.truth import default_truth, mean_element_model
from planner.two_burn import single_tangential

EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
DELTA_A_M = 10.0


def _sweep() -> list[list[Any]]:
    ref = design_reference(14, 9, 26, 10.5)
    prop = default_truth(preset("cbers"), EPOCH, None, ref, ForceModel(drag="none"))
    _, ini = mean_element_model(prop, ref)
    period = 2 * math.pi / ref.u_dot
    t = np.arange(0.0, 9 * period, 20.0)
    st0, _ = prop.propagate(ini.y0, t, [])
    el0 = nonsingular_arrays(st0)
    a0 = orbit_average(t, el0["a"], period)
    u0 = np.mod(el0["u"], 2 * math.pi)

    def realised(burns: list[Burn], t_last: float) -> float:
        st, _ = prop.propagate(ini.y0, t, burns)
        a1 = orbit_average(t, nonsingular_arrays(st)["a"], period)
        sel = (t > t_last + 1.5 * period) & (t < t_last + 5 * period)
        return float(np.median(a1[sel] - a0[sel]))

    def burn_at(u_deg: float, t_after: float, fraction: float) -> tuple[Burn, float]:
        phase = np.mod(u0 - math.radians(u_deg), 2 * math.pi)  # first sample at or past u after t_after
        k = int(np.argmax((t > t_after) & (phase < 20.0 * ref.u_dot * 1.01)))
        v = float(np.linalg.norm(st0[k, 3:6]))
        return Burn(float(t[k]), np.array([0.0, fraction * single_tangential(DELTA_A_M, ref.a_m, v), 0.0])), t[k]

    rows = []
    for u in range(0, 360, 30):
        b, tb = burn_at(u, 3 * period, 1.0)
        single = realised([b], tb)
        b1, t1 = burn_at(u, 3 * period, 0.5)
        b2, t2 = burn_at(u + 180.0, t1 + 0.25 * period, 0.5)
        pair = realised([b1, b2], t2)
        rows.append([u, f"{single / DELTA_A_M:.5f}", f"{pair / DELTA_A_M:.5f}"])
    return rows


def _closed_loop(law: str) -> list[Any]:
    from analytics.scenario import run_scenario

    res = run_scenario(closed_loop_scenario(law, "moderate", 3900.0, 1))
    ms = res.maneuvers
    cmd = sum(m.delta_a_cmd_m for m in ms)
    real = sum(m.realised_delta_a_m for m in ms)
    dv = sum(m.dv_exec_mps for m in ms)
    return [law, len(ms), ", ".join(sorted({m.kind for m in ms})), f"{cmd:.1f}", f"{real:.1f}", f"{real / cmd:.5f}",
            f"{dv:.4f}", f"{real / dv:.1f}"]


def main() -> None:
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=2) as ex:
        loops = ex.map(_closed_loop, ("galski", "nlp-mpc"))
        sweep = _sweep()
        loop_rows = list(loops)
    text = "\n".join([
        "# Realised mean-a change per commanded Δa, by burn location", "",
        "Command: `PYTHONPATH=. python -m benchmarks.burn_location`", "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; run "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}, wall {time.perf_counter() - t0:.0f} s.", "",
        __doc__.split("\n\n")[1], "",
        f"## Drag-free truth, commanded Δa = {DELTA_A_M:g} m", "",
        md_table(["u of the (first) burn deg", "single burn: realised / commanded",
                  "pair at u, u + 180°: realised / commanded"], sweep), "",
        "## Closed-loop year, moderate ±3900 m, seed 1", "",
        md_table(["law", "burns", "kind", "Σ commanded Δa m", "Σ realised Δa m", "realised / commanded",
                  "ΣΔV m/s", "realised Δa per ΔV m/(m/s)"], loop_rows), "",
        "A pair's realised Δa includes the drag during its half orbit between the burns (about 0.1 % of a "
        "burn at ±3900 m); a single burn's does not.", ""])
    print(text)
    out = Path(__file__).resolve().parent / "results" / "burn_location.md"
    out.write_text(text + "\n")


if __name__ == "__main__":
    main()
