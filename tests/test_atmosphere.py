"""ISA, airspeed conversions, crossover, schedule kinematics and the unit factors.

Reference values: ICAO Doc 7488 (Manual of the ICAO Standard Atmosphere) and
the U.S. Standard Atmosphere 1976, at geopotential altitudes. The energy-share
factors are checked against the closed forms of the BADA 3 user manual
(EUROCONTROL, section 3.1, ISA without temperature deviation), which are
derived independently of the library's dV/dh.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apm_cli import atmosphere as isa
from apm_cli import units
from apm_cli.errors import InputError, RangeError
from apm_cli.schedule import SpeedSchedule

REL = 1e-4  # published tables give 5-6 significant figures
ROUND_TRIP = 1e-9

altitudes_m = st.floats(0.0, 20_000.0, allow_nan=False)
cas_kt = st.floats(50.0, 400.0, allow_nan=False)
machs = st.floats(0.1, 0.9, allow_nan=False)


# --- ISA against published values -------------------------------------------------------


@pytest.mark.parametrize(
    ("h_m", "t_k", "p_pa"),
    [
        (0.0, 288.15, 101_325.0),
        (3048.0, 268.338, 69_682.0),  # 10,000 ft
        (5000.0, 255.65, 54_019.9),
        (11_000.0, 216.65, 22_632.0),
        (15_000.0, 216.65, 12_044.6),
        (20_000.0, 216.65, 5_474.9),
    ],
)
def test_isa_temperature_and_pressure_match_published_tables(h_m, t_k, p_pa):
    assert isa.temperature_k(h_m) == pytest.approx(t_k, rel=REL)
    assert isa.pressure_pa(h_m) == pytest.approx(p_pa, rel=REL)


def test_isa_sea_level_density_and_speed_of_sound():
    assert isa.density_kg_m3(0.0) == pytest.approx(1.225, rel=REL)
    assert isa.speed_of_sound_m_s(0.0) == pytest.approx(340.294, rel=REL)
    assert isa.RHO0 == pytest.approx(1.225, rel=REL)
    assert isa.A0 == pytest.approx(340.294, rel=REL)


@pytest.mark.parametrize(
    ("h_m", "rho", "a"),
    [(11_000.0, 0.36392, 295.070), (20_000.0, 0.088035, 295.070), (5000.0, 0.73612, 320.529)],
)
def test_isa_density_and_speed_of_sound_aloft(h_m, rho, a):
    assert isa.density_kg_m3(h_m) == pytest.approx(rho, rel=REL)
    assert isa.speed_of_sound_m_s(h_m) == pytest.approx(a, rel=REL)


def test_tropopause_constants():
    assert isa.T_TROP == pytest.approx(216.65, rel=1e-12)
    assert isa.P_TROP == pytest.approx(22_632.0, rel=REL)


def test_pressure_is_continuous_at_the_tropopause():
    below, above = isa.pressure_pa([11_000.0 - 1e-6, 11_000.0 + 1e-6])
    assert below == pytest.approx(above, rel=1e-9)


def test_temperature_gradient_is_the_lapse_rate_below_and_zero_above_the_tropopause():
    np.testing.assert_array_equal(
        isa.temperature_gradient_k_m([0.0, 10_999.0, 11_001.0, 20_000.0]),
        [-0.0065, -0.0065, 0.0, 0.0],
    )


def test_functions_are_vectorised_and_keep_the_shape():
    h = np.linspace(0.0, 20_000.0, 12).reshape(3, 4)
    for f in (isa.temperature_k, isa.pressure_pa, isa.density_kg_m3, isa.speed_of_sound_m_s):
        assert f(h).shape == (3, 4)
    assert isa.cas_to_tas(np.full((3, 4), 150.0), h).shape == (3, 4)
    np.testing.assert_allclose(isa.pressure_pa(h)[1], [isa.pressure_pa(x) for x in h[1]])


@settings(max_examples=200, deadline=None)
@given(h=altitudes_m)
def test_altitude_from_pressure_inverts_pressure(h):
    assert isa.altitude_from_pressure_m(isa.pressure_pa(h)) == pytest.approx(h, abs=1e-6)


# --- airspeed conversions ---------------------------------------------------------------


def test_cas_equals_tas_and_mach_is_v_over_a0_at_sea_level():
    v = units.kt_to_m_s(250.0)
    assert isa.cas_to_tas(v, 0.0) == pytest.approx(v, rel=1e-12)
    assert isa.cas_to_mach(v, 0.0) == pytest.approx(v / isa.A0, rel=1e-12)


def test_known_conversions():
    # Low-speed expansion of the isentropic relations: EAS / CAS = 1 + Mc^2 (1 - 1/delta) / 8
    # + O(Mc^4), Mc = CAS / a0, delta = p / p0, EAS = TAS sqrt(rho / rho0).
    h, cas = 6000.0, 10.0
    eas = isa.cas_to_tas(cas, h) * math.sqrt(isa.density_kg_m3(h) / isa.RHO0)
    delta = isa.pressure_pa(h) / isa.P0
    expected = 1.0 + (cas / isa.A0) ** 2 * (1.0 - 1.0 / delta) / 8.0
    assert eas / cas == pytest.approx(expected, rel=1e-6)
    # M0.8 at 11,000 m: TAS = 0.8 * 295.07 m/s.
    assert isa.mach_to_tas(0.8, 11_000.0) == pytest.approx(0.8 * 295.0695, rel=1e-6)


def test_tas_exceeds_cas_aloft():
    h = np.array([1000.0, 5000.0, 11_000.0, 20_000.0])
    tas = isa.cas_to_tas(np.full(4, 150.0), h)
    assert np.all(tas > 150.0)
    assert np.all(np.diff(tas) > 0)


def test_dynamic_pressure_is_half_rho_v_squared():
    h, mach = 9000.0, 0.78
    v = isa.mach_to_tas(mach, h)
    assert isa.dynamic_pressure_pa(mach, h) == pytest.approx(
        0.5 * isa.density_kg_m3(h) * v**2, rel=1e-12
    )


@settings(max_examples=300, deadline=None)
@given(h=altitudes_m, v_kt=cas_kt)
def test_cas_tas_cas_round_trip(h, v_kt):
    cas = units.kt_to_m_s(v_kt)
    back = isa.tas_to_cas(isa.cas_to_tas(cas, h), h)
    assert back == pytest.approx(cas, rel=ROUND_TRIP)


@settings(max_examples=300, deadline=None)
@given(h=altitudes_m, mach=machs)
def test_mach_cas_mach_round_trip(h, mach):
    back = isa.cas_to_mach(isa.mach_to_cas(mach, h), h)
    assert back == pytest.approx(mach, rel=ROUND_TRIP)


@settings(max_examples=200, deadline=None)
@given(h=altitudes_m, mach=machs)
def test_mach_tas_mach_round_trip(h, mach):
    assert isa.tas_to_mach(isa.mach_to_tas(mach, h), h) == pytest.approx(mach, rel=ROUND_TRIP)


# --- crossover --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("v_kt", "mach", "h_ft"), [(280.0, 0.74, 29_855.0), (250.0, 0.74, 34_923.0)]
)
def test_crossover_altitude(v_kt, mach, h_ft):
    h_m = isa.crossover_altitude_m(units.kt_to_m_s(v_kt), mach)
    assert units.m_to_ft(h_m) == pytest.approx(h_ft, abs=0.5)
    # There the CAS and the Mach number describe the same speed.
    assert isa.cas_to_mach(units.kt_to_m_s(v_kt), h_m) == pytest.approx(mach, rel=1e-9)
    assert isa.mach_to_cas(mach, h_m) == pytest.approx(units.kt_to_m_s(v_kt), rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(h=st.floats(1000.0, 19_000.0), mach=st.floats(0.3, 0.9))
def test_crossover_inverts_mach_to_cas(h, mach):
    cas = isa.mach_to_cas(mach, h)
    assert isa.crossover_altitude_m(cas, mach) == pytest.approx(h, abs=1e-5)


# --- dV/dh along constant CAS and constant Mach -----------------------------------------


def _central_difference(f, h, step=0.5):
    return (f(h + step) - f(h - step)) / (2.0 * step)


@pytest.mark.parametrize("h_m", [500.0, 3048.0, 7000.0, 10_500.0, 11_500.0, 15_000.0, 19_500.0])
@pytest.mark.parametrize("v_kt", [150.0, 250.0, 280.0, 340.0])
def test_dtas_dh_constant_cas_matches_finite_difference(h_m, v_kt):
    cas = units.kt_to_m_s(v_kt)
    fd = _central_difference(lambda h: isa.cas_to_tas(cas, h), h_m)
    assert isa.dtas_dh_constant_cas(cas, h_m) == pytest.approx(fd, rel=1e-7)


@pytest.mark.parametrize("h_m", [500.0, 3048.0, 7000.0, 10_500.0])
@pytest.mark.parametrize("mach", [0.3, 0.74, 0.85])
def test_dtas_dh_constant_mach_matches_finite_difference_in_the_troposphere(h_m, mach):
    fd = _central_difference(lambda h: isa.mach_to_tas(mach, h), h_m)
    exact = isa.dtas_dh_constant_mach(mach, h_m)
    assert exact < 0  # the speed of sound falls with the temperature
    assert exact == pytest.approx(fd, rel=1e-7)


@pytest.mark.parametrize("h_m", [11_000.5, 12_000.0, 15_000.0, 19_999.0])
def test_dtas_dh_constant_mach_is_zero_in_the_stratosphere(h_m):
    fd = _central_difference(lambda h: isa.mach_to_tas(0.78, h), h_m, step=0.4)
    assert fd == pytest.approx(0.0, abs=1e-12)
    assert isa.dtas_dh_constant_mach(0.78, h_m) == 0.0


@settings(max_examples=100, deadline=None)
@given(h=st.floats(100.0, 19_900.0).filter(lambda h: abs(h - 11_000.0) > 2.0), v_kt=cas_kt)
def test_dtas_dh_constant_cas_property(h, v_kt):
    cas = units.kt_to_m_s(v_kt)
    fd = _central_difference(lambda x: isa.cas_to_tas(cas, x), h)
    assert isa.dtas_dh_constant_cas(cas, h) == pytest.approx(fd, rel=1e-6)


def _bada_factor_constant_cas(mach, troposphere):
    """1/f{M} of BADA 3 Eq. 3.1-11 (constant CAS), ISA, no temperature deviation."""
    k = isa.GAMMA
    beta = isa.LAPSE if troposphere else 0.0
    base = 1.0 + (k - 1.0) / 2.0 * mach**2
    return (
        1.0
        + k * isa.R_AIR * beta / (2.0 * isa.G0) * mach**2
        + base ** (-1.0 / (k - 1.0)) * (base ** (k / (k - 1.0)) - 1.0)
    )


def _bada_factor_constant_mach(mach, troposphere):
    """1/f{M} of BADA 3 Eq. 3.1-10 (constant Mach), ISA, no temperature deviation."""
    beta = isa.LAPSE if troposphere else 0.0
    return 1.0 + isa.GAMMA * isa.R_AIR * beta / (2.0 * isa.G0) * mach**2


@pytest.mark.parametrize("h_m", [2000.0, 8000.0, 13_000.0, 18_000.0])
def test_energy_share_factor_matches_bada_closed_forms(h_m):
    trop = h_m < isa.H_TROP
    cas = units.kt_to_m_s(280.0)
    mach = float(isa.cas_to_mach(cas, h_m))
    x_cas = isa.energy_share_factor(isa.cas_to_tas(cas, h_m), isa.dtas_dh_constant_cas(cas, h_m))
    assert x_cas == pytest.approx(_bada_factor_constant_cas(mach, trop), rel=1e-9)
    x_mach = isa.energy_share_factor(
        isa.mach_to_tas(0.74, h_m), isa.dtas_dh_constant_mach(0.74, h_m)
    )
    assert x_mach == pytest.approx(_bada_factor_constant_mach(0.74, trop), rel=1e-9)


def test_energy_share_factor_definition():
    assert isa.energy_share_factor(200.0, 0.0) == 1.0
    assert isa.energy_share_factor(200.0, 0.01) == pytest.approx(1.0 + 200.0 * 0.01 / isa.G0)
    np.testing.assert_allclose(
        isa.energy_share_factor(np.array([100.0, 200.0]), np.array([-0.01, 0.02])),
        1.0 + np.array([100.0, 200.0]) * np.array([-0.01, 0.02]) / isa.G0,
    )


# --- range ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "f",
    [
        isa.temperature_k,
        isa.pressure_pa,
        isa.density_kg_m3,
        isa.speed_of_sound_m_s,
        isa.temperature_gradient_k_m,
        lambda h: isa.cas_to_tas(150.0, h),
        lambda h: isa.mach_to_cas(0.8, h),
        lambda h: isa.dtas_dh_constant_cas(150.0, h),
        lambda h: isa.dtas_dh_constant_mach(0.8, h),
    ],
)
def test_out_of_range_altitude_raises_range_error_naming_it(f):
    with pytest.raises(RangeError, match=r"altitude 25000\.0 m is outside .*\[-1000, 20000\] m"):
        f(25_000.0)


def test_range_error_names_the_bad_element_of_an_array():
    with pytest.raises(RangeError, match=r"altitude -1500\.0 m"):
        isa.pressure_pa(np.array([0.0, 5000.0, -1500.0, 30_000.0]))


def test_non_finite_altitude_raises_range_error():
    with pytest.raises(RangeError, match="altitude nan m"):
        isa.temperature_k([1000.0, math.nan])


def test_range_error_is_an_input_error():
    assert issubclass(RangeError, InputError)
    assert RangeError.exit_code == 2


def test_range_edges_are_valid():
    assert (isa.H_MIN, isa.H_MAX) == (-1000.0, 20000.0)
    np.testing.assert_allclose(isa.pressure_pa([isa.H_MIN, isa.H_MAX]), [113_929.0, 5_474.9],
                               rtol=REL)


# --- SpeedSchedule ----------------------------------------------------------------------

CLIMB = SpeedSchedule(low_cas_kt=250.0, transition_altitude_ft=10_000.0, cas_kt=280.0, mach=0.74)
DESCENT = SpeedSchedule(low_cas_kt=250.0, transition_altitude_ft=10_000.0, cas_kt=250.0, mach=0.74)


@pytest.mark.parametrize("schedule", [CLIMB, DESCENT])
def test_schedule_tas_and_mach_are_continuous_at_the_crossover(schedule):
    hx = schedule.crossover_altitude_m
    below, above = hx - 1e-7, hx + 1e-7
    assert not schedule.on_mach(below) and schedule.on_mach(above) and schedule.on_mach(hx)
    tas = schedule.tas_m_s(np.array([below, above]))
    assert tas[0] == pytest.approx(tas[1], rel=1e-9)
    mach = schedule.mach_number(np.array([below, above]))
    assert mach[0] == pytest.approx(mach[1], rel=1e-9)
    assert mach[1] == schedule.mach


def test_schedule_crossover_altitudes():
    assert units.m_to_ft(CLIMB.crossover_altitude_m) == pytest.approx(29_855.0, abs=5.0)
    assert units.m_to_ft(DESCENT.crossover_altitude_m) == pytest.approx(34_923.0, abs=5.0)


def test_schedule_switches_cas_at_the_transition_altitude():
    ht = units.ft_to_m(10_000.0)
    h = np.array([0.0, ht - 1e-6, ht, ht + 1.0, 8000.0])
    np.testing.assert_allclose(
        CLIMB.cas_m_s(h), units.kt_to_m_s(np.array([250.0, 250.0, 280.0, 280.0, 280.0]))
    )
    tas = CLIMB.tas_m_s(h)
    assert tas[1] == pytest.approx(isa.cas_to_tas(units.kt_to_m_s(250.0), ht), rel=1e-9)
    assert tas[2] == pytest.approx(isa.cas_to_tas(units.kt_to_m_s(280.0), ht), rel=1e-9)
    assert tas[2] - tas[1] > units.kt_to_m_s(30.0)  # the jump is real: 30 KCAS and more in TAS


def test_schedule_tas_follows_cas_then_mach():
    h = np.array([1000.0, 5000.0, 8000.0, 10_000.0, 12_000.0])
    tas = CLIMB.tas_m_s(h)
    cas = units.kt_to_m_s(np.array([250.0, 280.0, 280.0]))
    np.testing.assert_allclose(tas[:3], isa.cas_to_tas(cas, h[:3]), rtol=1e-12)
    np.testing.assert_allclose(tas[3:], isa.mach_to_tas(0.74, h[3:]), rtol=1e-12)
    np.testing.assert_allclose(CLIMB.mach_number(h[3:]), 0.74)


@pytest.mark.parametrize("h_m", [1000.0, 4000.0, 8000.0, 9500.0, 10_500.0, 12_000.0, 16_000.0])
def test_schedule_dtas_dh_matches_finite_difference_of_its_tas(h_m):
    fd = _central_difference(CLIMB.tas_m_s, h_m)
    assert CLIMB.dtas_dh(h_m) == pytest.approx(fd, rel=1e-6, abs=1e-12)


def test_schedule_dtas_dh_sign_changes_at_the_crossover():
    hx = CLIMB.crossover_altitude_m
    assert CLIMB.dtas_dh(hx - 1.0) > 0  # constant CAS: TAS grows with altitude
    assert CLIMB.dtas_dh(hx + 1.0) < 0  # constant Mach in the troposphere: TAS falls


def test_schedule_is_frozen():
    with pytest.raises(AttributeError):
        CLIMB.mach = 0.8  # type: ignore[misc]


# --- units ------------------------------------------------------------------------------


def test_unit_factors_are_the_exact_definitions():
    assert units.ft_to_m(1.0) == 0.3048
    assert units.kt_to_m_s(3600.0) == pytest.approx(1852.0, rel=1e-15)
    assert units.lbf_to_n(1.0) == pytest.approx(0.45359237 * 9.80665, rel=1e-13)
    assert units.ft_min_to_m_s(1000.0) == pytest.approx(5.08, rel=1e-15)
    assert units.min_to_s(2.5) == 150.0


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-1e6, 1e6, allow_nan=False))
def test_unit_round_trips(x):
    for there, back in [
        (units.ft_to_m, units.m_to_ft),
        (units.kt_to_m_s, units.m_s_to_kt),
        (units.lbf_to_n, units.n_to_lbf),
        (units.ft_min_to_m_s, units.m_s_to_ft_min),
        (units.min_to_s, units.s_to_min),
    ]:
        assert back(there(x)) == pytest.approx(x, rel=1e-14, abs=1e-9)
