"""Point-mass performance, Eqs. (1)-(3) with the ERRATA's corrections, SI throughout.

The energy equation ``(T - D) V / (m g) = dh/dt * X`` holds for climb and
descent alike, with ``X = 1 + (V/g) dV/dh`` (ERRATA for Eq. 2b).
"""

from __future__ import annotations

import numpy as np

from .atmosphere import G0, energy_share_factor  # noqa: F401  (re-exported)


def flight_path_angle_rad(roc_m_s, tas_m_s):
    """gamma from sin(gamma) = (dh/dt) / V (ERRATA, Eq. 3)."""
    return np.arcsin(np.clip(np.asarray(roc_m_s, float) / np.asarray(tas_m_s, float), -1, 1))


def lift_coefficient(mass_kg, gamma_rad, dynamic_pressure_pa, wing_area_m2):
    """Eq. (3), corrected: C_L = m g cos(gamma) / (q S)."""
    return mass_kg * G0 * np.cos(gamma_rad) / (dynamic_pressure_pa * wing_area_m2)


def drag_from_climb_n(thrust_n, mass_kg, tas_m_s, roc_m_s, factor):
    """Eq. (1) solved for drag: D = T - m g X (dh/dt) / V [N]."""
    return thrust_n - mass_kg * G0 * factor * roc_m_s / tas_m_s


def rate_of_climb_m_s(thrust_n, drag_n, tas_m_s, mass_kg, factor):
    """Eq. (1): dh/dt = (T - D) V / (m g X) [m/s]; negative in descent."""
    return (thrust_n - drag_n) * tas_m_s / (mass_kg * G0 * factor)


def steady_rate_m_s(thrust_n, mass_kg, tas_m_s, factor, q_pa, wing_area_m2, cd_of_cl,
                    iterations=4):
    """Rate of climb [m/s] and C_L, C_D consistent with each other through gamma.

    C_L depends on cos(gamma) and gamma on the rate: a fixed-point iteration
    from level flight converges to machine precision in a few steps because
    cos(gamma) is flat near zero. Level flight is the scalar gamma = 0 (cos 0 = 1
    exactly, so the same numbers as an array of zeros, without its cosines).
    """
    gamma = 0.0
    mg = np.asarray(mass_kg, dtype=float) * G0  # the same operations as the functions above,
    qs = np.asarray(q_pa, dtype=float) * wing_area_m2  # each product formed once
    for _ in range(iterations):
        cl = mg * np.cos(gamma) / qs
        cd = cd_of_cl(cl)
        roc = (thrust_n - cd * q_pa * wing_area_m2) * tas_m_s / (mg * factor)
        gamma = np.arcsin(np.minimum(np.maximum(roc / tas_m_s, -1.0), 1.0))
    return roc, cl, cd
