"""Satellite and propulsion: mass, drag and SRP areas, coefficients, Isp, thrust; rocket equation."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from models.constants import G0
from models.errors import InputError


@dataclass(frozen=True)
class Satellite:
    name: str
    mass_kg: float
    drag_area_m2: float
    cd: float
    srp_area_m2: float
    cr: float
    isp_s: float
    thrust_n: float
    calibration: str = ""

    def __post_init__(self) -> None:
        for fname, lo, hi in (
            ("mass_kg", 1.0, 1e5), ("drag_area_m2", 1e-3, 1e3), ("cd", 0.5, 5.0),
            ("srp_area_m2", 0.0, 1e3), ("cr", 0.0, 2.5), ("isp_s", 10.0, 1e4), ("thrust_n", 1e-4, 1e4),
        ):
            value = getattr(self, fname)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise InputError(f"satellite.{fname}: {value} is outside {lo}..{hi}")

    @property
    def ballistic_m2_per_kg(self) -> float:
        """B = C_D A / m (drag acceleration = 1/2 rho B v^2)."""
        return self.cd * self.drag_area_m2 / self.mass_kg

    def with_mass(self, mass_kg: float) -> Satellite:
        return replace(self, mass_kg=mass_kg)


def propellant_for_dv(mass_kg: float, dv_mps: float, isp_s: float) -> float:
    """Tsiolkovsky: propellant burnt by a mass m0 to gain |dv|: m0 (1 - exp(-|dv| / (g0 Isp)))."""
    if not (math.isfinite(dv_mps) and math.isfinite(mass_kg) and mass_kg > 0 and isp_s > 0):
        raise InputError(f"rocket equation: mass {mass_kg} kg, dv {dv_mps} m/s, Isp {isp_s} s must be finite, > 0")
    return mass_kg * (1.0 - math.exp(-abs(dv_mps) / (G0 * isp_s)))


def burn_duration_s(mass_kg: float, dv_mps: float, satellite: Satellite) -> float:
    """Duration of a constant-thrust burn delivering |dv| (mass flow from Isp)."""
    mdot = satellite.thrust_n / (G0 * satellite.isp_s)
    return propellant_for_dv(mass_kg, dv_mps, satellite.isp_s) / mdot


# CBERS-1/2 (INPE): 1450 kg; body 1.8 x 2.0 x 2.2 m; one solar wing 6.3 x 2.6 m; 2 x 20 N hydrazine.
# Isp not published; 215 s from "a 7 s single 20 N burn raised a by ~200 m" (DESIGN.md).
# C_D = 2.2 (free molecular flow, typical). The physical mean projected area (body 2.0 x 2.2 m plus
# the 6.3 x 2.6 m wing at its mean angle to the flow) is ~12-20 m^2; the *effective* area is
# calibrated ONCE (benchmarks/calibrate_cbers.py) so the natural one-year
# decay under the `moderate` profile equals 2092.4 m (Galski & Orlando, +-3.9 km row). Never retune.
# The result, 47.51 m^2 (B = 0.072 m^2/kg), is ~3x the physical area: NRLMSIS 2.1 at ~630 km under
# the synthetic 165->115 sfu profile is less dense than the model behind the paper's simulations
# (not stated there); the effective area absorbs that difference.
CBERS_CALIBRATED_DRAG_AREA_M2 = 47.51  # m^2 (benchmarks/results/calibration.md, 2026-12-12)
CBERS_CALIBRATION = (
    "drag_area_m2 calibrated once: natural 1-year decay of mean a under the 'moderate' profile "
    "(NRLMSIS 2.1, start 2001-01-01) = 2092.4 m, Galski & Orlando sec. 3; see benchmarks/calibrate_cbers.py"
)


DEFAULT_PRESET = "cbers"  # the reference case of the seed papers: the default satellite and reference orbit
PRESETS = ("cbers",)


def preset(name: str) -> Satellite:
    if name == "cbers":
        return Satellite(
            name="cbers", mass_kg=1450.0, drag_area_m2=CBERS_CALIBRATED_DRAG_AREA_M2, cd=2.2,
            srp_area_m2=20.8, cr=1.3, isp_s=215.0, thrust_n=20.0, calibration=CBERS_CALIBRATION,
        )
    raise InputError(f"satellite: unknown preset '{name}'; known: cbers")
