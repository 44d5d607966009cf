"""One-time calibration of the `cbers` preset's effective drag area (issue 2).

Target: the natural (uncontrolled) one-year decay of mean a under the `moderate` profile equals the
accumulated Delta a of Galski & Orlando's +-3.9 km moderate run, 2092.4 m
(../shared/reference/galski_orlando_results.csv). Secant iterations on the fast mean-element model,
then one correction and a confirmation with the Cowell truth model (full force model, NRLMSIS 2.1).
The result is written by hand into models/satellite.py (CBERS_CALIBRATED_DRAG_AREA_M2) and never
retuned for other scenarios.

    python -m benchmarks.calibrate_cbers
"""

from __future__ import annotations

import dataclasses
import time
from datetime import UTC, datetime

import numpy as np

from models import spaceweather
from models.reference import design_reference
from models.satellite import preset
from models.truth import default_truth, mean_element_model, natural_run

TARGET_DECAY_M = 2092.4
EPOCH = datetime(2001, 1, 1, tzinfo=UTC)
DAYS = 365


def decay_mean(area: float) -> float:
    sat = dataclasses.replace(preset("cbers"), drag_area_m2=area)
    ref = design_reference(14, 9, 26, 10.5)
    prof = spaceweather.preset("moderate", start=EPOCH, days=DAYS + 2)
    mp, ini = mean_element_model(default_truth(sat, EPOCH, prof, ref), ref)
    x = mp.propagate(np.array(ini.mean.as_array()), np.array([0.0, DAYS * 86400.0]))
    return float(x[0, 0] - x[-1, 0])


def decay_truth(area: float) -> float:
    sat = dataclasses.replace(preset("cbers"), drag_area_m2=area)
    ref = design_reference(14, 9, 26, 10.5)
    prof = spaceweather.preset("moderate", start=EPOCH, days=DAYS + 2)
    run = natural_run(default_truth(sat, EPOCH, prof, ref), ref, DAYS, sample_s=120.0)
    return float(run.mean_a_m[0] - run.mean_a_m[-1])


def main() -> None:
    t0 = time.perf_counter()
    a0, a1 = 10.0, 30.0
    f0, f1 = decay_mean(a0) - TARGET_DECAY_M, decay_mean(a1) - TARGET_DECAY_M
    for _ in range(6):
        a0, a1, f0 = a1, a1 - f1 * (a1 - a0) / (f1 - f0), f1
        f1 = decay_mean(a1) - TARGET_DECAY_M
        if abs(f1) < 0.05:
            break
    area_mean = a1
    d_truth = decay_truth(area_mean)
    area = area_mean * TARGET_DECAY_M / d_truth
    d_check = decay_truth(area)
    print("| step | drag area m^2 | one-year decay m |")
    print("|---|---|---|")
    print(f"| mean-element secant | {area_mean:.4f} | {TARGET_DECAY_M + f1:.1f} |")
    print(f"| truth at that area | {area_mean:.4f} | {d_truth:.1f} |")
    print(f"| truth, corrected area | {area:.4f} | {d_check:.1f} |")
    print(f"target {TARGET_DECAY_M} m; wall {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
