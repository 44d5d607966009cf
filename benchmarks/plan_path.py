"""The plan path as an operator calls it (issue 15): one-year nlp plans through ``api.service.plan_local`` (the
same path as ``trackkeeper plan`` and ``POST /v1/plans``), with truth targeting, the open-loop truth check and
the closed-loop nlp-mpc rehearsal, on the four Galski & Orlando cases and from two states off the reference.

    PYTHONPATH=. python -m benchmarks.plan_path [--quick] [--days 365]

Writes benchmarks/results/plan_path.md. Columns: the plan's status and count against the proven bound, its
ΔV, the truth check (days outside), the rehearsal (nlp-mpc in the closed loop with GPS noise, the navigator,
2 % burn errors, seed 1: count, days outside, ΔV), the plan's ΔV over the rehearsal's, and the wall time of
each part (first solve, truth targeting, verification, rehearsal).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from analytics.schema import PlanRequest
from api.service import plan_local
from models.elements import Keplerian, cartesian_from_keplerian, keplerian_from_cartesian

DAY = 86400.0
CASES = (("moderate", 3900.0), ("moderate", 100.0), ("critical", 3900.0), ("critical", 100.0))
OUT = Path(__file__).resolve().parent / "results" / "plan_path.md"


def _body(profile: str, half: float, days: float, state: dict[str, Any] | None = None) -> dict[str, Any]:
    body: dict[str, Any] = {"horizon_days": days, "strategy": "nlp", "deadband": {"min_m": -half, "max_m": half},
                            "solar_profile": {"kind": "preset", "name": profile}}
    if state is not None:
        body["initial_state"] = state
    return body


def off_states(days: float) -> list[tuple[str, dict[str, Any]]]:
    """Mean a +300 m (velocity scaled, Δv/v = Δa/2a) and e = 1.5e-3 at ω = 60° (same a, node and u)."""
    ref = plan_local(PlanRequest.model_validate({**_body("moderate", 3900.0, 1.0), "rehearsal": {"enabled": False},
                                                 "truth_targeting": False}))
    st = ref.initial_state
    k = 1.0 + 300.0 / (2.0 * st.mean_semi_major_axis_m)
    high = {"kind": "cartesian", "epoch": st.epoch.isoformat(), "frame": "EME2000", "position_m": list(st.position_m),
            "velocity_mps": [v * k for v in st.velocity_mps]}
    kep = keplerian_from_cartesian(np.array(st.position_m), np.array(st.velocity_mps))
    u = kep.argp_rad + kep.nu_rad
    w = math.radians(60.0)
    ecc = Keplerian(kep.a_m, 1.5e-3, kep.i_rad, kep.raan_rad, w, (u - w) % (2 * math.pi))
    r, v = cartesian_from_keplerian(ecc)
    e_state = {"kind": "cartesian", "epoch": st.epoch.isoformat(), "frame": "EME2000", "position_m": list(r),
               "velocity_mps": list(v)}
    return [("moderate ±3900, mean a +300 m", high), ("moderate ±3900, e 1.5e-3 at ω 60°", e_state)]


def row(label: str, body: dict[str, Any]) -> list[Any]:
    wall = time.perf_counter()
    res = plan_local(PlanRequest.model_validate(body))
    wall = time.perf_counter() - wall
    s, v, r = res.summary, res.verification, res.rehearsal
    prov = res.provenance
    tt = prov.get("truth_targeting", {})
    tm = prov.get("timing_s", {})
    lb = res.count_lower_bound
    r_dv = r.total_dv_mps
    first = res.maneuvers[0] if res.maneuvers else None
    return [label, res.status, s.maneuver_count, lb, round(s.total_dv_mps, 4), v.status,
            round(float(v.summary.get("days_outside_band", math.nan)), 3),
            f"{v.summary.get('eccentricity_deviation_end', math.nan):.2e}",
            r.status, r.maneuver_count,
            None if r.time_outside_band_s is None else round(r.time_outside_band_s / DAY, 3),
            None if r_dv is None else round(r_dv, 4), None if not r_dv else round(s.total_dv_mps / r_dv, 4),
            None if first is None else f"{first.reference_epoch_s / DAY:.2f} d, {first.delta_a_m:+.1f} m",
            len(tt.get("rounds", [])), round(float(tt.get("first_solve_s", math.nan)), 2),
            round(float(tt.get("wall_s", math.nan)), 1), round(float(tm.get("verification_s", math.nan)), 1),
            round(float(tm.get("rehearsal_s", math.nan)), 1), round(wall, 1)]


def md_table(headers: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join("–" if x is None else str(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the first case and one off-reference state only")
    ap.add_argument("--days", type=float, default=365.0)
    args = ap.parse_args(argv)
    cases = [(f"{p} ±{h:.0f}", _body(p, h, args.days)) for p, h in CASES[: 1 if args.quick else 4]]
    cases += [(lbl, _body("moderate", 3900.0, args.days, st)) for lbl, st in off_states(args.days)[: 1 if args.quick
                                                                                                   else 2]]
    rows = []
    for label, body in cases:
        rows.append(row(label, body))
        print(rows[-1], flush=True)
    head = ["case", "status", "count", "bound", "ΔV m/s", "truth check", "days outside", "e dev end", "rehearsal",
            "rehearsal count", "rehearsal days outside", "rehearsal ΔV m/s", "plan ΔV / rehearsal ΔV",
            "first burn", "targeting rounds", "first solve s", "targeting s", "verification s", "rehearsal s",
            "total s"]
    text = "\n".join([
        "## The plan path: one-year nlp plans as an operator gets them (issue 15)", "",
        f"`PYTHONPATH=. python -m benchmarks.plan_path{' --quick' if args.quick else ''}`, {args.days:g} days; "
        f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at the end "
        "(other jobs running: the wall times are upper bounds).", "",
        md_table(head, rows), "",
        "The truth check is the open-loop truth run of the returned (targeted) burns; the rehearsal is nlp-mpc "
        "re-planning in the closed loop with noise, so its count and ΔV are the process's, not the plan's.", ""])
    OUT.write_text(text, encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
