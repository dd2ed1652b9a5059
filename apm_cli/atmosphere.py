"""International Standard Atmosphere and airspeed kinematics, SI throughout.

Troposphere with a lapse rate of -6.5 K/km up to 11,000 m, isothermal
stratosphere above, valid to 20,000 m (ICAO Doc 7488). Altitudes are
geopotential pressure altitudes in metres, speeds in m/s. Every function is
vectorised over numpy arrays.
"""

from __future__ import annotations

import numpy as np

from .errors import RangeError
from .units import FT_M, KT_M_S, MIN_S, ft_to_m, kt_to_m_s, m_s_to_kt, m_to_ft  # noqa: F401

G0 = 9.80665  # m/s^2, standard gravity
R_AIR = 287.05287  # J/(kg K), specific gas constant of dry air
GAMMA = 1.4  # ratio of specific heats
T0 = 288.15  # K, sea-level temperature
P0 = 101_325.0  # Pa, sea-level pressure
RHO0 = P0 / (R_AIR * T0)  # 1.225 kg/m^3
A0 = float(np.sqrt(GAMMA * R_AIR * T0))  # 340.294 m/s
LAPSE = -0.0065  # K/m, troposphere
H_TROP = 11_000.0  # m, tropopause
T_TROP = T0 + LAPSE * H_TROP  # 216.65 K
P_TROP = P0 * (T_TROP / T0) ** (-G0 / (LAPSE * R_AIR))  # 22,632 Pa
H_MIN = -1_000.0
H_MAX = 20_000.0


def _altitude(h_m) -> np.ndarray:
    h = np.asarray(h_m, dtype=float)
    # NaN fails both comparisons: one pass over h for the min and one for the max.
    if h.size and not (h.min() >= H_MIN and h.max() <= H_MAX):
        bad = h[~((h >= H_MIN) & (h <= H_MAX))].ravel()[0]
        raise RangeError(
            f"altitude {bad:.1f} m is outside the ISA model's range "
            f"[{H_MIN:.0f}, {H_MAX:.0f}] m"
        )
    return h


def temperature_k(h_m):
    """Static temperature [K] at pressure altitude ``h_m`` [m]."""
    h = _altitude(h_m)
    return np.where(h <= H_TROP, T0 + LAPSE * h, T_TROP)


def temperature_gradient_k_m(h_m):
    """dT/dh [K/m]: the lapse rate in the troposphere, zero above."""
    h = _altitude(h_m)
    return np.where(h <= H_TROP, LAPSE, 0.0)


def pressure_pa(h_m):
    """Static pressure [Pa] at pressure altitude ``h_m`` [m]."""
    h = _altitude(h_m)
    t_low = T0 + LAPSE * np.minimum(h, H_TROP)
    p_low = P0 * (t_low / T0) ** (-G0 / (LAPSE * R_AIR))
    p_high = P_TROP * np.exp(-G0 * (np.maximum(h, H_TROP) - H_TROP) / (R_AIR * T_TROP))
    return np.where(h <= H_TROP, p_low, p_high)


def density_kg_m3(h_m):
    """Air density [kg/m^3] at pressure altitude ``h_m`` [m]."""
    return pressure_pa(h_m) / (R_AIR * temperature_k(h_m))


def speed_of_sound_m_s(h_m):
    """Speed of sound [m/s] at pressure altitude ``h_m`` [m]."""
    return np.sqrt(GAMMA * R_AIR * temperature_k(h_m))


def altitude_from_pressure_m(p_pa):
    """Inverse of :func:`pressure_pa`: pressure altitude [m] for a pressure [Pa]."""
    p = np.asarray(p_pa, dtype=float)
    h_low = T0 / LAPSE * ((p / P0) ** (-LAPSE * R_AIR / G0) - 1.0)
    h_high = H_TROP - R_AIR * T_TROP / G0 * np.log(p / P_TROP)
    return np.where(p >= P_TROP, h_low, h_high)


# Compressible (isentropic, subsonic) airspeed relations.
_EXP = GAMMA / (GAMMA - 1.0)  # 3.5


def _impact_pressure_from_mach(mach, p_pa):
    return p_pa * ((1.0 + 0.2 * np.asarray(mach, dtype=float) ** 2) ** _EXP - 1.0)


def _mach_from_impact_pressure(qc_pa, p_pa):
    return np.sqrt(5.0 * ((qc_pa / p_pa + 1.0) ** (1.0 / _EXP) - 1.0))


def cas_to_mach(cas_m_s, h_m):
    """Mach number for a calibrated airspeed [m/s] at altitude [m]."""
    qc = _impact_pressure_from_mach(np.asarray(cas_m_s, dtype=float) / A0, P0)
    return _mach_from_impact_pressure(qc, pressure_pa(h_m))


def mach_to_cas(mach, h_m):
    """Calibrated airspeed [m/s] for a Mach number at altitude [m]."""
    qc = _impact_pressure_from_mach(mach, pressure_pa(h_m))
    return A0 * _mach_from_impact_pressure(qc, P0)


def mach_to_tas(mach, h_m):
    """True airspeed [m/s] for a Mach number at altitude [m]."""
    return np.asarray(mach, dtype=float) * speed_of_sound_m_s(h_m)


def tas_to_mach(tas_m_s, h_m):
    """Mach number for a true airspeed [m/s] at altitude [m]."""
    return np.asarray(tas_m_s, dtype=float) / speed_of_sound_m_s(h_m)


def cas_to_tas(cas_m_s, h_m):
    """True airspeed [m/s] for a calibrated airspeed [m/s] at altitude [m]."""
    return mach_to_tas(cas_to_mach(cas_m_s, h_m), h_m)


def tas_to_cas(tas_m_s, h_m):
    """Calibrated airspeed [m/s] for a true airspeed [m/s] at altitude [m]."""
    return mach_to_cas(tas_to_mach(tas_m_s, h_m), h_m)


def dynamic_pressure_pa(mach, h_m):
    """q = 0.5 rho V^2 = 0.7 p M^2 [Pa] (ERRATA, Eq. 3)."""
    return 0.5 * GAMMA * pressure_pa(h_m) * np.asarray(mach, dtype=float) ** 2


def crossover_altitude_m(cas_m_s, mach):
    """Altitude [m] where the calibrated airspeed ``cas_m_s`` equals ``mach``.

    Both give the same impact pressure there: p / p0 = qc(CAS) / (p0 f(M)).
    """
    qc = _impact_pressure_from_mach(np.asarray(cas_m_s, dtype=float) / A0, P0)
    p = qc / ((1.0 + 0.2 * np.asarray(mach, dtype=float) ** 2) ** _EXP - 1.0)
    return altitude_from_pressure_m(p)


def dtas_dh_constant_mach(mach, h_m):
    """dV/dh [1/s] climbing at constant Mach: M da/dh."""
    a = speed_of_sound_m_s(h_m)
    da_dh = GAMMA * R_AIR * temperature_gradient_k_m(h_m) / (2.0 * a)
    return np.asarray(mach, dtype=float) * da_dh


def dtas_dh_constant_cas(cas_m_s, h_m):
    """dV/dh [1/s] climbing at constant calibrated airspeed.

    With the impact pressure qc fixed, M^2 = 5((qc/p + 1)^(2/7) - 1) and
    dp/dh = -rho g0, so dM/dh follows in closed form; V = M a adds M da/dh.
    """
    p = pressure_pa(h_m)
    rho = density_kg_m3(h_m)
    a = speed_of_sound_m_s(h_m)
    qc = _impact_pressure_from_mach(np.asarray(cas_m_s, dtype=float) / A0, P0)
    mach = _mach_from_impact_pressure(qc, p)
    dm2_dh = 5.0 / _EXP * (qc / p + 1.0) ** (1.0 / _EXP - 1.0) * qc * rho * G0 / p**2
    da_dh = GAMMA * R_AIR * temperature_gradient_k_m(h_m) / (2.0 * a)
    return a * dm2_dh / (2.0 * mach) + mach * da_dh


def energy_share_factor(tas_m_s, dtas_dh_1_s):
    """Climb/descent factor X = 1 + (V/g) dV/dh (Eq. 2a; ERRATA for Eq. 2b).

    Used as ``(T - D) V / W = dh/dt * X`` for climb and descent alike.
    """
    return 1.0 + np.asarray(tas_m_s, dtype=float) / G0 * np.asarray(dtas_dh_1_s, dtype=float)
