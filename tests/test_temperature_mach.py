"""Training climbs at ISA deviations and at other speed schedules (issue 25): the rows of a
warm-day table follow the ISA-deviation physics, and the identification recovers a known
model from them; the entry key is validated."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_training_tables import (
    KNOTS,
    S_TRUE,
    SETTINGS,
    THETA,
    steady_rate_m_s,
    synthetic_climb,
    synthetic_descent,
)

from apm_cli import artefacts as art
from apm_cli import atmosphere as isa
from apm_cli import identify as idf
from apm_cli import isa_deviation as dev
from apm_cli.models import physical as phys
from apm_cli.models.thrust_temperature import thrust_temperature_factor
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m, m_s_to_ft_min, m_s_to_kt

FAST = SpeedSchedule(250.0, 10000.0, 310.0, 0.79)


def known_correction(thrust_model, h_ft, mach, mach_values, mach_ref, form="slope"):
    """The known model's s(h, M): S_TRUE with the Mach terms ``mach_values`` of ``form``."""
    lapse = (phys.lapse_log(thrust_model, mach, h_ft, mach_ref)
             if form == "lapse" and len(mach_values) else None)
    return phys.thrust_correction(h_ft, mach, S_TRUE, KNOTS, 0.0, mach_ref, mach_values, lapse)


def warm_climb(case, thrust_model, dt, law, weights_kg, schedule=None, mach_values=(),
               mach_ref=0.0, form="slope") -> dict:
    """The bundled climb's states at ``weights_kg`` flown by the known model at ISA + dt
    with the temperature law ``law`` (corner K, lapse 1/K), straight from the physics of
    apm_cli/isa_deviation.py: the table's rate is the pressure-altitude rate."""
    schedule = schedule or case.climb_schedule
    t = dict(art.read_table(case.data.climb, "climb"))
    keep = np.isin(t["weight_kg"], weights_kg)
    t = {k: v[keep] for k, v in t.items()}
    h_ft = t["altitude_ft"]
    h_m = ft_to_m(h_ft)
    mass = t["weight_kg"] - t["fuel_kg"]
    mach = dev.schedule_mach(schedule, h_m)
    tas = mach * dev.speed_of_sound_m_s(h_m, dt)
    x = dev.energy_share_factor(tas, dev.schedule_dtas_dhp(schedule, h_m, dt, mach), h_m, dt)
    q = isa.dynamic_pressure_pa(mach, h_m)
    thrust = (known_correction(thrust_model, h_ft, mach, mach_values, mach_ref, form)
              * thrust_model.thrust_n(mach, h_m, 1.0) * thrust_temperature_factor(dt, *law))
    rate = steady_rate_m_s(case, thrust, mass, tas, mach, q, x)
    t["roc_ft_min"] = m_s_to_ft_min(rate * dev.temperature_ratio(h_m, dt))
    t["tas_kt"] = m_s_to_kt(tas)
    return t


def test_a_warm_day_climb_on_the_known_law_recovers_the_known_model(case, reference):
    """ISA+20 climbs at three weights with the case's law: the known model fits exactly
    (the rows' TAS, X and rate conversion are the warm day's), and is recovered."""
    law = (case.engines.temperature_corner_k, case.engines.temperature_lapse_per_k)
    weights = np.unique(art.read_table(case.data.climb, "climb")["weight_kg"])[[1, 5, 9]]
    warm = warm_climb(case, reference, 20.0, law, weights)
    extra = [idf.TableSource("climb", warm, case.climb_schedule, "warm", "data.training[0]",
                             20.0),
             idf.TableSource("descent", synthetic_descent(case, reference,
                                                          case.descent_schedule, 56000.0),
                             case.descent_schedule, "heavy", "data.training[1]")]
    settings = idf.Settings(**{**SETTINGS.__dict__, "temperature": law})
    p = idf.case_problem(case, reference, settings, synthetic_climb(case, reference),
                         synthetic_descent(case, reference, case.descent_schedule, 50000.0),
                         extra)
    assert p.data_rms_ft_min(THETA) < 1e-8
    np.testing.assert_allclose(idf.fit(p).theta, THETA, rtol=1e-6)
    # the same table taken as ISA: the thrust and kinematics are wrong, and it shows
    as_isa = [dataclasses.replace(extra[0], isa_deviation_k=0.0), extra[1]]
    wrong = idf.fit(idf.case_problem(case, reference, settings, synthetic_climb(
        case, reference), synthetic_descent(case, reference, case.descent_schedule, 50000.0),
        as_isa))
    assert idf.table_records(wrong)[2]["rms_ft_min"] > 20.0
    assert idf.table_records(wrong)[2]["isa_deviation_k"] == 0.0


class Shaped:
    """The reference engine times the known Mach shape's share of the correction (what
    test_training_tables' climbs would fly with it; the descents' idle does not)."""

    def __init__(self, base, mach_values, mach_ref, form="slope"):
        self.base, self.m, self.ref, self.form = base, mach_values, mach_ref, form

    def thrust_n(self, mach, h_m, throttle=1.0):
        h_ft = np.asarray(h_m) / 0.3048
        full = known_correction(self.base, h_ft, mach, self.m, self.ref, self.form)
        return self.base.thrust_n(mach, h_m, throttle) * full / phys.thrust_correction(
            h_ft, mach, S_TRUE, KNOTS)


M_TRUE = (-0.3, -0.1, 0.2, 0.4)  # a Mach shape unlike the reference engine's
TRUE_LAW = (4.0, 0.009)  # not the case's prior (10 K, 0.006 /K)


def tables(case, reference, dts, mach_values=(), mach_ref=0.0, fast=True, form="slope"):
    """The known model's tables: the primary climb and descent, a descent at another
    mass, ISA + dT climbs on the case's schedule and (``fast``) a climb at 310 kt / M0.79,
    all at three weights, flown with TRUE_LAW and the Mach shape ``mach_values`` (of
    ``form``); the descents' idle thrust is f x S_TRUE(h) x the reference, without it."""
    w = np.unique(art.read_table(case.data.climb, "climb")["weight_kg"])
    engine = reference
    def climb(dt, sched=None, weights=w):
        return warm_climb(case, reference, dt, TRUE_LAW, weights, sched, mach_values, mach_ref,
                          form)
    extra = [idf.TableSource("descent", synthetic_descent(case, engine, case.descent_schedule,
                                                          56000.0),
                             case.descent_schedule, "heavy", "data.training[0]")]
    extra += [idf.TableSource("climb", climb(dt, None, w[[1, 5, 9]]), case.climb_schedule,
                              f"isa{dt:+g}", f"data.training[{i + 1}]", dt)
              for i, dt in enumerate(dts)]
    if fast:
        extra.append(idf.TableSource("climb", climb(0.0, FAST, w[[2, 8]]), FAST, "fast",
                                     "data.training[9]"))
    return climb(0.0), synthetic_descent(case, engine, case.descent_schedule, 50000.0), extra


def build(case, reference, settings, sources):
    return idf.fit_case(case, reference, settings, [
        idf.TableSource("climb", sources[0], case.climb_schedule, "c", "data.climb"),
        idf.TableSource("descent", sources[1], case.descent_schedule, "d", "data.descent"),
        *sources[2]])


def law_of(fit):
    return {p["name"]: p for p in fit.study["temperature"]["parameters"]}


def test_two_warm_days_determine_the_temperature_law(case, reference):
    """ISA+10 and ISA+20 (both above the corner): the known corner and lapse, from the
    tables (their share of the precision near 1), the prior (10 K, 0.006) left behind."""
    fit = build(case, reference, SETTINGS, tables(case, reference, (10.0, 20.0), fast=False))
    law = law_of(fit)
    # (the outer fit's finite differences over inner fits: a few 0.01 K)
    assert law["corner_k"]["value"] == pytest.approx(TRUE_LAW[0], abs=0.05)
    assert law["lapse_per_k"]["value"] == pytest.approx(TRUE_LAW[1], rel=5e-3)
    assert {p["determined_by"] for p in law.values()} == {"tables"}
    assert fit.problem.data_rms_ft_min(fit.theta) < 0.5
    rec = idf.record(fit, with_study=False)
    assert idf.temperature_law(rec) == pytest.approx(TRUE_LAW, rel=5e-3)


def test_one_warm_day_determines_one_thrust_ratio_and_the_prior_the_rest(case, reference):
    """ISA+20 alone: the tables fix T(ISA+20)/T(ISA) (to 1e-5) but not corner and lapse
    apart; the record says so (tables and prior), and the ratio is the truth's."""
    fit = build(case, reference, SETTINGS, tables(case, reference, (20.0,), fast=False))
    law = law_of(fit)
    ratio = fit.study["temperature"]["thrust_ratio"][0]
    assert ratio["value"] == pytest.approx(thrust_temperature_factor(20.0, *TRUE_LAW), abs=1e-5)
    assert {p["determined_by"] for p in law.values()} == {"tables and prior"}
    assert law["corner_k"]["value"] != pytest.approx(TRUE_LAW[0], abs=0.5)
    # an ISA-only case keeps the case's law, as the prior
    isa = idf.record(build(case, reference, SETTINGS, tables(case, reference, (), fast=False)),
                     with_study=False)
    assert idf.temperature_law(isa) == pytest.approx(idf.Settings().temperature)
    assert {p["determined_by"] for p in isa["temperature_law"]["parameters"]} == {"prior"}


def test_a_second_schedule_determines_the_mach_shape(case, reference):
    """A climb at 310 kt / M0.79 besides the case's 280 / M0.74, the known thrust with its
    own Mach slope per knot: recovered (cross-validation keeps the shrinkage negligible),
    with the known law from two warm days; one schedule only: no Mach slopes."""
    ref_mach = 0.6  # the problem's M_ref is the middle of its Mach range: read it first
    srcs = tables(case, reference, (10.0, 20.0), M_TRUE, ref_mach)
    p = idf.case_problem(case, reference, SETTINGS, srcs[0], srcs[1], srcs[2])
    srcs = tables(case, reference, (10.0, 20.0), M_TRUE, p.mach_ref)
    fit = build(case, reference, SETTINGS, srcs)
    assert fit.problem.mach_knots
    sm = fit.study["mach_smoothing"]
    # folds: the primary climb's 11 weights, 2 descents, 3 + 3 warm and 2 fast climbs
    assert sm["lambda"] <= 1e-4 and sm["folds"] == 11 + 2 + 3 + 3 + 2
    np.testing.assert_allclose(fit.problem.mach_values(fit.theta), M_TRUE, atol=2e-3)
    np.testing.assert_allclose(fit.theta[:4], S_TRUE, atol=1e-3)
    assert sm["mach_form"] == "slope"  # the cross-validation's choice of the two forms
    one = build(case, reference, SETTINGS, tables(case, reference, (20.0,), fast=False))
    assert not one.problem.mach_knots and "mach_smoothing" not in one.study


def test_the_cross_validation_picks_a_lapse_shape_and_the_prediction_flies_it(case,
                                                                              reference):
    """The known engine's Mach lapse a power of the reference's (mach_form lapse, e.g. an
    engine whose thrust does not depend on Mach): the cross-validation picks that form over
    the slope, recovers it, and the thrust model the prediction reads flies the same s."""
    p = idf.case_problem(case, reference, SETTINGS, *tables(case, reference, (), fast=True))
    srcs = tables(case, reference, (), L_TRUE, p.mach_ref, form="lapse")
    fit = build(case, reference, SETTINGS, srcs)
    sm = fit.study["mach_smoothing"]
    forms = {f["mach_form"]: f["cv_rms_ft_min"] for f in sm["forms"]}
    assert sm["mach_form"] == "lapse" and forms["lapse"] < 0.5 * forms["slope"]
    np.testing.assert_allclose(fit.problem.mach_values(fit.theta), L_TRUE, atol=2e-3)
    rec = idf.record(fit, with_study=False)["thrust_correction"]
    assert rec["mach_form"] == "lapse"
    thrust = fit.problem.thrust(fit.theta, reference)
    r = fit.problem.rows[-1]  # the fast climb
    np.testing.assert_allclose(thrust.correction(r.mach, r.altitude_ft),
                               fit.problem.correction(fit.theta, r), rtol=1e-12)
    np.testing.assert_allclose(thrust.correction(r.mach, r.altitude_ft),
                               known_correction(reference, r.altitude_ft, r.mach, L_TRUE,
                                                fit.problem.mach_ref, "lapse"), atol=1e-3)


L_TRUE = (-0.6, -0.9, -1.0, -0.8)  # ~ -1: a thrust almost without Mach dependence


def test_the_report_says_what_determined_each_parameter(case, reference):
    from apm_cli.report import identification as rep

    fit = build(case, reference, SETTINGS, tables(case, reference, (20.0,)))
    rec = idf.record(fit, with_study=False)
    text = rep.markdown(rec)
    assert "Parameters:" in text and "ISA+20 K" in text
    cells = {c[0]: c for c in rep.param_cells(rec)}
    assert cells["corner_k"][3] == "tables and prior" and cells["s_10000ft"][3] == "tables"
    assert "T(ISA+20 K) / T(ISA)" in cells and "leave-one-table-out" in rep.summary_line(rec)


def test_the_jacobian_is_exact_and_the_idle_rows_see_no_mach_terms(case, reference):
    """Two climb schedules (Mach terms per knot, both forms): the analytic Jacobian is the
    residual's finite differences, and the descents' rows depend on no m_j (their idle
    thrust is f(h) x s(h) x the reference, the model the descent prediction flies)."""
    srcs = tables(case, reference, (20.0,), M_TRUE, 0.6)
    rng = np.random.default_rng(3)
    for form in ("slope", "lapse"):
        p = idf.case_problem(case, reference, dataclasses.replace(
            SETTINGS, mach_form=form, mach_smoothing=1e-3), *srcs)
        assert p.mach_knots and p.mach_variable == form
        theta = np.r_[S_TRUE, M_TRUE, THETA[4:]] * (1 + 0.1 * rng.standard_normal(
            len(p.names)))
        J = p.jacobian(theta)
        step = 1e-6 * np.maximum(np.abs(theta), 1e-3)
        fd = np.column_stack([(p.residual(theta + e) - p.residual(theta - e)) / (2 * e[i])
                              for i, e in enumerate(np.diag(step))])
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())
        idle = np.concatenate([np.full(r.size, r.idle) for r in p.rows])
        nk = len(p.knots_ft)
        assert not np.any(J[:p.n_data()][idle, nk:2 * nk])
        assert np.all(np.abs(J[:p.n_data()][~idle, nk:2 * nk]).sum(axis=0) > 0)
        thrust = p.thrust(theta, reference).for_idle()
        r = next(r for r in p.rows if r.idle)
        np.testing.assert_allclose(thrust.correction(r.mach, r.altitude_ft),
                                   p.correction(theta, r), rtol=1e-14)
