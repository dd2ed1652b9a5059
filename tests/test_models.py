"""The models of the APM (Eqs. 4, 13-19 and the crossover-aware time model).

Reference values: Table 2 and section 5 of paper.md, read with ERRATA.md
(Eq. 15/18 rate factor 1000 ft/min; Eq. 16/19 altitude normalised by 1e-4).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_pipeline import table2

from apm_cli import store
from apm_cli.errors import RangeError
from apm_cli.models import altitude as alt
from apm_cli.models import drag as dragm
from apm_cli.models import thrust as thr
from apm_cli.models import velocity as vel
from apm_cli.paper import load_published
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m

PUBLISHED = load_published()
CLIMB_SCHEDULE = SpeedSchedule(250, 10000, 280, 0.74)


# --- Issue 5: fitted MSEs in Table 2's units ---------------------------------------------

FIT_ROWS = [  # Table 2 row, stage, fit name
    ("h_climb", "fit-altitude", "altitude_climb"),
    ("V_climb", "fit-velocity", "velocity_climb"),
    ("h_descent", "fit-altitude", "altitude_descent"),
    ("V_descent", "fit-velocity", "velocity_descent"),
]


@pytest.mark.parametrize(("row", "stage", "fit"), FIT_ROWS, ids=[r[0] for r in FIT_ROWS])
def test_improved_fit_mse_at_most_table2(improved, paper_method, row, stage, fit):
    paper_mse = table2()[row]["mse"]
    ours = improved.summary[stage]["fits"][fit]
    theirs = paper_method.summary[stage]["fits"][fit]
    print(f"\n{row}: Table 2 {paper_mse:.6g}, improved {ours['mse']:.6g}, "
          f"paper method {theirs['mse']:.6g} {ours['unit']} (N = {ours['n']})")
    assert ours["mse"] <= paper_mse


def test_thrust_fit_reaches_its_certificate(improved):
    """Eq. (4) cannot reach Table 2's 122,675 lb^2 on this table; the GA reaches its optimum."""
    fit = improved.summary["fit-thrust"]["fits"]["thrust"]
    scale = thr.DEFAULT_SCALES["thrust_lbf"]
    certificate_lb2 = fit["certificate_mse"] / scale**2
    print(f"\nT: Table 2 {table2()['T']['mse']:.6g}, GA {fit['mse']:.6g}, least-squares "
          f"certificate {certificate_lb2:.6g} lb^2, gap {fit['gap']:.2e} (N = {fit['n']})")
    assert fit["gap"] <= 1e-6
    assert fit["mse"] == pytest.approx(certificate_lb2, rel=1e-9)
    assert certificate_lb2 > table2()["T"]["mse"]
    assert fit["n"] == 851


# --- The published coefficients -----------------------------------------------------------


@pytest.mark.parametrize(("mach", "altitude_ft", "thrust_lbf"),
                         [(0.0, 0.0, 39310.0), (0.8, 35000.0, 10709.0)])
def test_published_eq4_thrust(mach, altitude_ft, thrust_lbf):
    """ERRATA: 39,310 lb sea-level static and 10,709 lb at M0.8 / 35,000 ft (one engine)."""
    coef = [PUBLISHED.thrust.coef[i] for i in range(6)]
    direct = thr.thrust_eq4(coef, mach, altitude_ft * 1e-5) / 1e-5
    assert direct == pytest.approx(thrust_lbf, abs=1.0)
    assert PUBLISHED.thrust.reference_thrust_lbf(mach, altitude_ft) == pytest.approx(direct)


def test_published_eq16_follows_the_280kcas_m074_schedule():
    """Within 1.6 m/s of the ISA schedule on each piece's data range, 10,000-36,000 ft."""
    pieces = PUBLISHED.velocity_climb.pieces
    worst = 0.0
    for piece in pieces:
        lo, hi = piece["h_range_m"]
        h_m = np.linspace(lo, hi, 200)
        err = PUBLISHED.velocity_climb.tas_m_s(h_m) - CLIMB_SCHEDULE.tas_m_s(h_m)
        worst = max(worst, float(np.abs(err).max()))
    print(f"\nEq. 16 vs 280 KCAS / M0.74: max |dV| {worst:.3f} m/s")
    assert pieces[0]["h_range_m"][0] == pytest.approx(ft_to_m(10000.0), abs=0.01)
    assert pieces[-1]["h_range_m"][1] == pytest.approx(ft_to_m(36000.0), abs=1.0)  # printed 1.0973
    assert worst <= 1.6
    # With the printed 1e-5 normalisation the model is off by tens of m/s.
    a, b = pieces[0]["coef"]
    h_m = np.linspace(*pieces[0]["h_range_m"], 50)
    printed = vel.velocity_eq16((a, b), h_m * 1e-5) / 1e-3
    assert np.abs(printed - CLIMB_SCHEDULE.tas_m_s(h_m)).max() > 20.0


def test_published_eq18_rate_of_descent_matches_table2():
    """Table 2: 1,849.912-2,183.129 ft/min over 9-23 min."""
    t = np.linspace(9.0, 23.0, 1401)
    rod = PUBLISHED.altitude_descent.roc_at(None, None, t)
    lo, hi = table2()["dhdt_descent"]["interval"]
    assert rod.min() == pytest.approx(lo, abs=0.5)
    assert rod.max() == pytest.approx(hi, abs=0.5)


# --- Analytic derivatives -------------------------------------------------------------------


def _central(f, x, dx):
    return (f(x + dx) - f(x - dx)) / (2 * dx)


def test_eq15_is_the_time_derivative_of_eq14():
    coef = PUBLISHED.altitude_climb.coef
    w_n, t_n = np.meshgrid(np.linspace(0.375, 0.625, 11), np.linspace(0.03, 0.33, 31))
    fd = _central(lambda t: alt.climb_altitude_eq14(coef, w_n, t), t_n, 1e-6)
    np.testing.assert_allclose(alt.climb_rate_eq15(coef, w_n, t_n), fd, rtol=1e-7, atol=1e-9)
    # In ft/min: 1000 x the normalised rate (ERRATA).
    w, t = np.full(31, 50000.0), np.linspace(3.0, 33.0, 31)
    model = PUBLISHED.altitude_climb
    fd_ft_min = _central(lambda x: model.altitude_ft(x, w, allow_extrapolation=True), t, 1e-4)
    np.testing.assert_allclose(model.roc_at(w, None, t), fd_ft_min, rtol=1e-7)
    np.testing.assert_allclose(model.roc_at(w, None, t),
                               1000.0 * alt.climb_rate_eq15(coef, w * 1e-5, t * 1e-2))


def test_eq18_is_the_time_derivative_of_eq17():
    coef = PUBLISHED.altitude_descent.coef
    t_n = np.linspace(0.09, 0.23, 29)
    fd = _central(lambda t: alt.descent_altitude_eq17(coef, t), t_n, 1e-6)
    np.testing.assert_allclose(alt.descent_rate_eq18(coef, t_n), fd, rtol=1e-7)
    model = PUBLISHED.altitude_descent
    t = t_n / 1e-2
    fd_ft_min = _central(lambda x: model.altitude_ft(x, allow_extrapolation=True), t, 1e-4)
    np.testing.assert_allclose(model.roc_at(None, None, t), fd_ft_min, rtol=1e-7)


def _piecewise(seed, weight_degree=2):
    rng = np.random.default_rng(seed)
    low, high = 4, 2
    n = (low + 1) * (weight_degree + 1) + high * (weight_degree + 1)
    coef = rng.uniform(-1, 1, n) * 0.1
    coef[0] += 0.2  # O(1) times in normalised units
    return alt.PiecewiseTime(coef, 29854.6, (10000.0, 36000.0), (37500.0, 62500.0),
                             (2.0, 31.0), low, high, weight_degree)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("weight_degree", [0, 2])
def test_piecewise_dt_dh_is_the_derivative_on_each_side(seed, weight_degree):
    model = _piecewise(seed, weight_degree)
    hx = model.crossover_ft
    w = np.array([37500.0, 50000.0, 62500.0])[:, None]
    below = np.array([10010.0, 15000.0, 22222.0, hx - 500.0, hx - 5.0])[None, :]
    above = np.array([hx + 5.0, hx + 500.0, 33333.0, 35990.0])[None, :]
    for h in (below, above):
        h, ww = np.broadcast_arrays(h, w)
        fd = _central(lambda x, ww=ww: model.time_min(x, ww), h, 1.0)
        np.testing.assert_allclose(model.dt_dh_min_ft(h, ww), fd, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(model.roc_at(ww, h), 1.0 / model.dt_dh_min_ft(h, ww))


@pytest.mark.parametrize("seed", range(4))
def test_piecewise_time_is_continuous_at_the_crossover(seed):
    model = _piecewise(seed)
    hx = model.crossover_ft
    w = np.linspace(37500.0, 62500.0, 11)
    left = model.time_min(np.full(11, hx - 1e-6), w)
    right = model.time_min(np.full(11, hx + 1e-6), w)
    np.testing.assert_allclose(left, right, atol=1e-8)
    # ... while its slope may jump there (the rate of climb does).
    jump = model.dt_dh_min_ft(np.full(11, hx + 1e-6), w) - model.dt_dh_min_ft(
        np.full(11, hx - 1e-6), w)
    assert np.abs(jump).max() > 1e-7


def test_fitted_piecewise_altitude_inverts_time(improved):
    model = store.load_altitude(improved.out, "climb")
    assert isinstance(model, alt.PiecewiseTime)
    h, w = np.meshgrid(np.linspace(10000.0, 36000.0, 53), np.linspace(37500.0, 62500.0, 6))
    np.testing.assert_allclose(model.altitude_ft(model.time_min(h, w), w), h, atol=1e-6)


# --- Ranges ---------------------------------------------------------------------------------


def test_paper_altitude_model_refuses_a_weight_outside_its_data():
    model = PUBLISHED.altitude_climb
    with pytest.raises(RangeError, match=r"weight 70000 kg is outside the fitted range "
                                         r"37500\.\.62500 kg"):
        model.altitude_ft(10.0, 70000.0)
    with pytest.raises(RangeError, match="weight 30000 kg"):
        model.roc_at(30000.0, None, 10.0)
    assert np.isfinite(model.altitude_ft(10.0, 70000.0, allow_extrapolation=True))


def test_piecewise_model_refuses_a_weight_outside_its_data():
    model = _piecewise(1)
    with pytest.raises(RangeError, match=r"weight 65000 kg is outside the fitted range"):
        model.time_min(20000.0, 65000.0)
    with pytest.raises(RangeError, match=r"weight 65000 kg"):
        model.roc_at(65000.0, 20000.0)


def test_fitted_altitude_model_refuses_a_weight_outside_its_data(improved):

    model = store.load_altitude(improved.out, "climb")
    with pytest.raises(RangeError, match=r"weight 70000 kg"):
        model.roc_at(70000.0, 20000.0, 10.0)


# --- Polars ---------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), form=st.sampled_from(["ccdrdp", "ccdp", "scdp"]))
def test_polar_as_quartic_in_cl_equals_its_form(seed, form):
    """``cl_polynomial`` (used by the prediction) is the same polar as ``cd``."""
    rng = np.random.default_rng(seed)
    n = {"ccdrdp": 15, "ccdp": 9, "scdp": 9}[form]
    polar = dragm.DragPolar(form, rng.uniform(-1, 1, n), (0.0, 1.5), (0.3, 0.9))
    cl, mach = rng.uniform(0.0, 1.5, 40), rng.uniform(0.3, 0.9, 40)
    h = rng.uniform(10000.0, 36000.0, 40)
    poly = polar.cl_polynomial(mach, h)
    quartic = sum(poly[:, i] * cl**i for i in range(5))
    np.testing.assert_allclose(quartic, polar.cd(cl, mach, h), rtol=1e-12, atol=1e-12)


def test_thrust_model_names_the_mach_range_it_was_asked_for():
    with pytest.raises(RangeError, match=r"outside its fitted range 0\.\.0\.9"):
        PUBLISHED.thrust.reference_thrust_lbf(np.array([0.3, 0.95]), np.array([0.0, 1e4]))


def test_thrust_range_error_lists_the_mach_range_low_to_high():
    with pytest.raises(RangeError, match=r"Mach 0\.300\.\.0\.950"):
        PUBLISHED.thrust.reference_thrust_lbf(np.array([0.3, 0.95]), np.array([0.0, 1e4]))
