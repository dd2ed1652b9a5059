"""Prediction bands from the identification (issue 26, apm_cli/bands.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import ROOT, build

from apm_cli import artefacts as art
from apm_cli import bands, identify, predict, store, summary
from apm_cli import scenarios as sc
from apm_cli.models import physical as phys
from apm_cli.report import calibration

OFFTABLE = ROOT / "datasets" / "b737-400" / "offtable" / "scenarios.yaml"
BAND = ("time_pred_p05_min", "time_pred_p95_min", "fuel_pred_p05_kg", "fuel_pred_p95_kg",
        "distance_pred_p05_nm", "distance_pred_p95_nm")


@pytest.fixture(scope="module")
def b(tmp_path_factory):
    return build("improved", tmp_path_factory)


def test_ensemble_is_deterministic_and_starts_at_the_identification(b):
    rec = bands.load(b.out)
    ident = store.load_identification(b.out)
    first = rec["members"][0]
    assert first["label"] == "identified"
    assert first["thrust_correction"]["values"] == ident["thrust_correction"]["values"]
    assert first["idle_values"] == ident["idle_values"]
    ref = store.load_reference_thrust(b.case, b.out)
    s = identify.settings_for(b.case)
    src = identify.case_tables(b.case)
    fit = identify.fit_case(b.case, ref, s, src)  # as derive-drag fits it
    again = bands.build(b.case, fit.problem, fit)
    assert again["members"] == rec["members"]  # fixed seed: the same ensemble
    labels = {m["label"] for m in rec["members"]}
    assert {"identified", "idle prior 0.060", "idle prior 0.080"} <= labels
    # every kept form alternative fits the tables about as well as the identification
    rms0 = rec["structures"][0]["rms_ft_min"]
    assert all(r["rms_ft_min"] <= bands.EQUAL_FIT * rms0 for r in rec["structures"]
               if not r["label"].startswith(("identified", "idle prior")))
    assert all(r["variance_inflation"] >= 1.0 for r in rec["structures"])
    assert all(set(r["by_phase"]) == {"climb", "descent"} for r in rec["structures"])


def test_identified_member_flies_the_point_prediction(b):
    """The ensemble's models reproduce the point models (member 0's rates, to rounding:
    the members' corrections are one matrix product), and the ensemble's vectorised
    integrals are predict.integrals'."""
    table = art.read_table(b.case.data.climb, "climb")
    model = predict.ClimbModel.from_stage(b.case, b.out)
    ws = predict._weights(table)
    leg = predict.table_leg(model, ws[0]["altitude_ft"], model.step_ft)
    ens = bands.ensemble(bands.load(b.out), model.thrust, model.polar, model.wing_area_m2,
                         len(ws))
    m = np.stack([predict._mass_levels(model, r) for r in ws])
    fl = predict.fly(ens, leg, np.tile(m, (ens.size, 1)), model.fuel, model.fuel_mass)
    point = predict.climb_paths(model, ws, model.step_ft)[0]["flight"]
    np.testing.assert_allclose(fl.rate_m_s[:len(ws)], point.rate_m_s, rtol=1e-12)
    np.testing.assert_allclose(fl.fuel_flow_kg_s[:len(ws)], point.fuel_flow_kg_s, rtol=1e-12)
    for mine, theirs in zip(bands.integrals(fl), predict.integrals(fl), strict=True):
        np.testing.assert_allclose(mine, theirs, rtol=1e-12)
    assert np.ptp(fl.rate_m_s[::len(ws)], axis=0).max() > 0  # the members differ


@pytest.mark.parametrize("phase", ["climb", "descent"])
def test_table_bands_bracket_the_unchanged_point_prediction(b, phase):
    cols, meta = art.read_parquet(b.out / f"{phase}_prediction.parquet")
    table = art.read_table(getattr(b.case.data, phase), phase)
    if phase == "climb":
        fresh = predict.predict_climb(b.case, predict.ClimbModel.from_stage(b.case, b.out),
                                      table)
    else:
        model = predict.DescentModel.from_stage(b.case, b.out, table)
        fresh = predict.predict_descent(b.case, model, table, store.load_idle_throttle(b.out)[0])
    np.testing.assert_array_equal(fresh["columns"]["time_pred_min"], cols["time_pred_min"])
    assert all(c in cols for c in BAND)
    for q, col, unit in bands.QUANTITIES:
        lo, hi, p = cols[f"{q}_pred_p05_{unit}"], cols[f"{q}_pred_p95_{unit}"], cols[col]
        ok = np.isfinite(p)
        assert np.all(lo[ok] <= p[ok]) and np.all(p[ok] <= hi[ok])
    first = cols["initial_condition"].astype(bool)  # the start: the table's, no band
    if phase == "climb":
        np.testing.assert_array_equal(cols["time_pred_p05_min"][first], cols["time_min"][first])
    st = meta["bands"]["time"]
    assert 0.0 < st["median_half_width_pct"] <= st["max_half_width_pct"]
    assert st["driven_by"]
    assert art.read_json(b.out / f"{phase}_errors.json", None)["bands"] == meta["bands"]


@pytest.mark.xfail(strict=True, reason=(
    "issue 26 not met on B737-400 (bench/band_results.md, 2026-12-25): coverage met, 92.8 % "
    "of the 445 held-out points inside (target 85 %), every scenario sharp but ISA+15: all "
    "inside at +-4.4 % against 3 x 0.128 + 0.2 %: one warm table leaves the corner to the "
    "prior (docs/identification.md, Prediction bands)"))
def test_scenario_bands_and_calibration(b, tmp_path):
    """Bands on the held-out scenarios, and calibration.json's numbers recounted; the
    issue's targets on this case (measured: bench/band_results.md)."""
    out = tmp_path / "out"
    shutil.copytree(b.out, out, ignore=shutil.ignore_patterns("paper", "report", "scenarios"))
    for phase in ("climb", "descent"):
        sc.run(b.case, out, OFFTABLE, phase)
    summary_ = sc.committed_summary(out)
    tables = {ph: art.read_json(out / f"{ph}_errors.json", None)["bands"]["time"]
              for ph in ("climb", "descent")}
    rec = calibration.record(out, summary_, tables)
    inside = points = 0
    for e in summary_["scenarios"]:
        cols, _ = art.read_parquet(out / "scenarios" / e["file"])
        assert all(c in cols for c in BAND[:2] + BAND[4:])
        if "time_min" not in cols:
            continue
        ok = np.isfinite(cols["time_pred_min"]) & (cols["time_min"] > 0)
        r = cols["time_min"][ok]
        inside += int(np.sum((cols["time_pred_p05_min"][ok] <= r)
                             & (r <= cols["time_pred_p95_min"][ok])))
        points += int(ok.sum())
        assert e["bands"]["members"] == len(bands.load(out)["members"])
    assert rec["points"] == points and rec["coverage"] == pytest.approx(inside / points)
    assert {r["scenario"] for r in rec["per_scenario"]} == {
        e["scenario"] for e in summary_["scenarios"] if e["stats"]}
    assert rec["coverage"] >= calibration.COVERAGE_TARGET
    assert all(r["sharp"] for r in rec["per_scenario"])
    assert all(t["median_half_width_pct"] <= calibration.TABLE_WIDTH_PCT
               for t in tables.values())
    # the report's section and calibration.json
    from apm_cli.report._io import Run

    run = Run(out, "improved", "")
    md, page = calibration.build(run, [(run, summary_)], tmp_path / "report")
    assert "## Calibration" in md and "<h2>Calibration</h2>" in page
    saved = art.read_json(tmp_path / "report" / "calibration.json", None)
    assert saved["coverage"] == pytest.approx(rec["coverage"]) and saved["points"] == points
    assert set(saved["per_scenario"][0]) >= {"scenario", "coverage", "median_half_width_pct",
                                             "mape_pct"}
    # the closing summary names the widest band and what drives it
    widest = max(e["bands"]["time"]["max_half_width_pct"] for e in summary_["scenarios"])
    (line,) = summary.band_lines(out)
    assert f"+-{widest:.2g} %" in line and "driven by the " in line


def test_mach_shape_vanishes_on_every_training_schedule(b):
    """The Mach-shape factor is what the training tables cannot see: with one climb
    schedule a slope (per Mach), with two (issue 25's extra climbs) a curvature (per
    Mach^2), zero along each training climb's schedule and not off them; in a descent
    (idle = f x maximum climb thrust, the product fixed by the descent tables) zero along
    the training descents' schedules instead. Its coefficient lies in the Bartel-Young
    range of the record (bands.mach_shape_range)."""
    import dataclasses

    from apm_cli.config import TrainingTable
    from apm_cli.schedule import SpeedSchedule

    ref = store.load_reference_thrust(b.case, b.out)
    model = predict.ClimbModel.from_stage(b.case, b.out)

    def record(case):
        src = identify.case_tables(case)
        problem = identify.case_problem(case, ref, identify.settings_for(case), src[0].table,
                                        src[1].table, src[2:])
        return bands.build(case, problem, identify.fit(problem))

    descents = tuple(t for t in b.case.data.training if t.phase == "descent")
    only_descents = dataclasses.replace(b.case, data=dataclasses.replace(
        b.case.data, training=descents))
    other = SpeedSchedule(250.0, 10000.0, 300.0, 0.78)
    assert other != b.case.climb_schedule
    extra = TrainingTable("climb", b.case.data.climb, other, "data.training[9]")
    two = dataclasses.replace(only_descents, data=dataclasses.replace(
        only_descents.data, training=(*descents, extra)))
    h_m = predict.ft_to_m(np.linspace(2000.0, 37000.0, 30))
    for case, n in ((only_descents, 1), (two, 2)):
        rec = record(case)
        ms = rec["mach_shape"]
        assert len(ms["schedules"]) == n and ms["order"] == n
        assert ms["descent_order"] == 2  # the case's two descent schedules: a curvature
        lo, hi = np.array(ms["climb"])
        a = np.array([m["mach_shape"]["climb"] for m in rec["members"]])
        drawn = a.any(axis=1)  # each structure's own fit: no shape, the point's
        assert drawn.sum() == bands.DRAWS * len(rec["structures"])
        if n == 2:  # the curvature is drawn as is: within the range
            assert np.all(a[drawn] >= lo - 1e-12) and np.all(a[drawn] <= hi + 1e-12)
        ens = bands.ensemble(rec, model.thrust, model.polar, model.wing_area_m2)
        flat = dataclasses.replace(ens.thrust, members=tuple(
            {**m, "mach_shape": 0.0} for m in rec["members"]))
        for sched in (b.case.climb_schedule, other)[:n]:
            m = sched.mach_number(h_m)
            np.testing.assert_allclose(ens.thrust.thrust_n(m, h_m), flat.thrust_n(m, h_m),
                                       rtol=1e-13)
        down = dataclasses.replace(ens.thrust, descent=True)
        for sched in bands.training_schedules(case, "descent"):
            m = sched.mach_number(h_m)
            np.testing.assert_allclose(down.thrust_n(m, h_m),  # idle: no climb Mach terms
                                       dataclasses.replace(flat, descent=True).thrust_n(m, h_m),
                                       rtol=1e-13)
        m = SpeedSchedule(250.0, 10000.0, 260.0, 0.70).mach_number(h_m)
        assert np.ptp(ens.thrust.thrust_n(m, h_m) / flat.thrust_n(m, h_m), axis=0).max() > 1e-4


def test_bartel_young_climb_model_by_hand():
    """bands.bartel_young_climb_ratio against Eqs. 15-19 evaluated by hand, and
    mach_shape_range / mach_shape_quantity against their definitions."""
    from apm_cli import atmosphere as isa

    ft = 0.3048
    # above 30,000 ft at the cruise point: d ln 1 + 1^-0.11 = 1 (Eq. 15)
    assert bands.bartel_young_climb_ratio(0.78, 37000 * ft, 0.78, 37000 * ft, 2500.0) == \
        pytest.approx(1.0, abs=1e-12)
    # 33,000 ft, M0.70, cruise M0.80 at 37,000 ft: (0.875)^-0.11 + (1.0824 - 0.4204 x
    # 0.875) ln(p33 / p37), p from the ISA (26,201 / 21,663 Pa)
    p33, p37 = isa.pressure_pa(33000 * ft), isa.pressure_pa(37000 * ft)
    assert p33 == pytest.approx(26201, rel=2e-3) and p37 == pytest.approx(21663, rel=2e-3)
    hand = 0.875 ** -0.11 + (1.0824 - 0.4204 * 0.875) * np.log(p33 / p37)
    assert bands.bartel_young_climb_ratio(0.70, 33000 * ft, 0.80, 37000 * ft, 2500.0) == \
        pytest.approx(hand, rel=1e-12)
    # 20,000 ft, M0.60, roc 2500 ft/min (n = 0.93), V / V_ref from the ISA (Eqs. 17-18)
    v = float(isa.mach_to_cas(0.60, 20000 * ft) / isa.mach_to_cas(0.80, 37000 * ft))
    assert v == pytest.approx(1.06, abs=0.005)  # 275 kt / 260 kt
    hand = v ** -0.1 * (isa.pressure_pa(20000 * ft) / p37) ** (0.8633 + 2.667e-5 * 2500
                                                                  - 0.355 * v)
    assert bands.bartel_young_climb_ratio(0.60, 20000 * ft, 0.80, 37000 * ft, 2500.0) == \
        pytest.approx(hand, rel=1e-12)
    # Eq. 19 passes through Eq. 17's value at 10,000 ft
    lo = bands.bartel_young_climb_ratio(0.45, 10000 * ft - 1e-6, 0.8, 37000 * ft, 1500.0)
    hi = bands.bartel_young_climb_ratio(0.45, 10000 * ft + 1e-6, 0.8, 37000 * ft, 1500.0)
    assert lo == pytest.approx(hi, rel=1e-6)

    # one engine against a reference of exp(0.3 M): the slope is its d ln T / dM - 0.3,
    # the curvature of R = T e^-0.3M is R'' / 2R, both at a finer step here
    from apm_cli.schedule import SpeedSchedule

    one = {"cruise_mach": (0.8, 0.8), "cruise_altitude_ft": (37000.0, 37000.0),
           "roc_ft_min": (2500.0, 2500.0)}
    sched = SpeedSchedule(250.0, 10000.0, 280.0, 0.74)
    h = 20000.0
    m0 = float(sched.mach_number(np.array(h * ft)))
    ms = np.linspace(m0 - bands.MACH_MARGIN, m0 + bands.MACH_MARGIN, 9)

    def by(m):
        return bands.bartel_young_climb_ratio(m, h * ft, 0.8, 37000 * ft, 2500.0)

    e = 1e-4
    slope = (np.log(by(ms + e)) - np.log(by(ms - e))) / (2 * e) - 0.3
    r = [by(x) * np.exp(-0.3 * x) for x in (ms - e, ms, ms + e)]
    curv = (r[0] - 2 * r[1] + r[2]) / (2 * e ** 2 * r[1])
    for order, q in ((1, slope), (2, curv)):
        lo, hi = bands.mach_shape_range(lambda m, h_m: np.exp(0.3 * m), [sched], order,
                                        knots_ft=(h,), ranges=one)
        assert lo[0] == pytest.approx(q.min(), abs=2e-4)
        assert hi[0] == pytest.approx(q.max(), abs=2e-4)
    # and the reference engine being a Bartel-Young engine of the range: 0 inside it
    lo, hi = bands.mach_shape_range(lambda m, h_m: by(m), [sched], 2, knots_ft=(h,))
    assert lo[0] < 0.0 < hi[0]


def test_warm_table_draws_move_the_corner_along_the_ridge(b):
    """One warm training day (ISA+20) determines one thrust ratio: the members keep it
    within its error while the corner (and so the ratio at other temperatures) spreads
    over what the prior leaves."""
    from apm_cli.models.thrust_temperature import thrust_temperature_factor

    rec = bands.load(b.out)
    t = np.array([[m["temperature"]["corner_k"], m["temperature"]["lapse_per_k"]]
                  for m in rec["members"]])
    law = store.load_identification(b.out)["temperature_law"]
    assert "posterior" in rec["temperature_law"]
    at20 = thrust_temperature_factor(20.0, t[:, 0], t[:, 1])
    at15 = thrust_temperature_factor(15.0, t[:, 0], t[:, 1])
    assert np.std(t[:, 0]) > 0.3 * law["parameters"][0]["se"]
    assert np.std(at20) < 0.1 * np.std(at15)


@pytest.mark.parametrize("form", ["slope", "lapse"])
def test_ensemble_thrust_is_the_point_correction_in_either_mach_form(b, form):
    """A member whose Mach terms multiply the reference engine's own log lapse (the form
    the cross-validation may pick, identify.MACH_FORMS) flies the point model's thrust."""
    base = store.load_reference_thrust(b.case, b.out)
    knots = (0.0, 12000.0, 24000.0, 36000.0)
    point = phys.CorrectedThrust(base, knots, (1.02, 0.97, 1.01, 0.99), 0.0, 0.7,
                                 (0.3, -0.2, 0.1, 0.4), form)
    member = {"thrust_correction": {"knots_ft": list(knots), "values": list(point.knot_values),
                                    "mach_slope": 0.0, "mach_values": list(point.mach_values),
                                    "mach_ref": 0.7, "mach_form": form},
              "mach_shape": 0.0}
    ens = bands.EnsembleThrust(base, (member,), 1, (b.case.climb_schedule,))
    h_m = np.linspace(1000.0, 11000.0, 9)
    mach = np.linspace(0.45, 0.8, 9)
    np.testing.assert_allclose(ens.thrust_n(mach, h_m)[0], point.thrust_n(mach, h_m),
                               rtol=1e-13)


def test_ensemble_descent_thrust_is_the_point_idle_thrust(b):
    """In a descent the members' thrust is the point prediction's idle thrust: the
    correction without the climb rating's Mach terms (physical.CorrectedThrust.for_idle)."""
    base = store.load_reference_thrust(b.case, b.out)
    knots = (0.0, 12000.0, 24000.0, 36000.0)
    point = phys.CorrectedThrust(base, knots, (1.02, 0.97, 1.01, 0.99), 0.0, 0.7,
                                 (0.3, -0.2, 0.1, 0.4))
    member = {"thrust_correction": {"knots_ft": list(knots), "values": list(point.knot_values),
                                    "mach_slope": 0.0, "mach_values": list(point.mach_values),
                                    "mach_ref": 0.7}, "mach_shape": 0.0}
    ens = bands.EnsembleThrust(base, (member,), 1, (b.case.climb_schedule,), descent=True)
    h_m = np.linspace(1000.0, 11000.0, 9)
    mach = np.linspace(0.45, 0.8, 9)
    np.testing.assert_allclose(ens.thrust_n(mach, h_m)[0],
                               point.for_idle().thrust_n(mach, h_m), rtol=1e-13)
