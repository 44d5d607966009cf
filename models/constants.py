"""Physical constants, each with unit and source. SI throughout."""

from __future__ import annotations

import math

# --- Earth (WGS-84 defining parameters, NIMA TR8350.2, 3rd ed.) ---
MU_EARTH = 3.986004418e14  # m^3/s^2, WGS-84 GM (incl. atmosphere)
R_EARTH = 6378137.0  # m, WGS-84 semi-major axis (mean equatorial radius a_e)
FLATTENING = 1.0 / 298.257223563  # -, WGS-84 flattening
OMEGA_EARTH = 7.292115e-5  # rad/s, WGS-84 angular velocity (sidereal)

# --- Zonal harmonics, EGM-96 (unnormalised J_n = -C_n0 * sqrt(2n+1)), Lemoine et al. 1998 ---
J2 = 1.0826266835531513e-3  # -, EGM-96 C20 = -4.84165371736e-4 (normalised)
J3 = -2.5326564853322355e-6  # -, EGM-96 C30 = 9.57161207093e-7
J4 = -1.6196215913670001e-6  # -, EGM-96 C40 = 5.39965866638e-7
J5 = -2.2729608286701e-7  # -, EGM-96 C50 = 6.86702913736e-8
J6 = 5.406812391e-7  # -, EGM-96 C60 = -1.49953927978e-7
ZONALS = (0.0, 0.0, J2, J3, J4, J5, J6)  # index n -> J_n

# --- Sun and Moon (IERS Conventions 2010 / DE430 values, as in Montenbruck & Gill) ---
MU_SUN = 1.32712440018e20  # m^3/s^2
MU_MOON = 4.9028e12  # m^3/s^2
AU = 1.495978707e11  # m, IAU 2012
SOLAR_PRESSURE_1AU = 4.56e-6  # N/m^2, Montenbruck & Gill 3.4.1
TROPICAL_YEAR_S = 365.2421897 * 86400.0  # s, mean tropical year (Meeus)
SUN_MEAN_MOTION = 2.0 * math.pi / TROPICAL_YEAR_S  # rad/s, required SSO nodal rate

# --- Misc ---
G0 = 9.80665  # m/s^2, standard gravity (rocket equation, ISO 80000-3)
SECONDS_PER_DAY = 86400.0  # s
J2000_JD = 2451545.0  # Julian date of J2000.0 (TT)
