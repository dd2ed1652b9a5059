"""The fuel-flow model (apm fit-fuel) and fuel and distance in the predictions."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
from scipy.integrate import quad
from test_cli import case_dict, invoke, write_case
from test_physics import exact_rate_m_s
from test_pipeline import case_for
from test_predict import known_model

from apm_cli import artefacts as art
from apm_cli import lineage, predict, stages
from apm_cli.errors import InputError
from apm_cli.models import fuel as fuelm
from apm_cli.units import FT_M, NM_M, ft_to_m, lbf_to_n

# A fuel model of the right size for a twin-jet (per engine, kg/s), not the fitted one.
KNOWN_CLIMB = np.array([2.3, -1.0, 1.2, -0.8, 0.05])
KNOWN_DESCENT = np.array([0.11, -0.06, 0.025])
# Targets of issue 14 on the bundled B737-400 (improved, in-table), in percent.
FUEL_MAPE, FUEL_MAX = 1.0, 2.0
DISTANCE_MAPE, DISTANCE_MAX = 0.5, 1.5


def _copy_build(b, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(b.out, out)
    (out / "fuel.json").unlink()
    return out


# --- the form -----------------------------------------------------------------------------


def test_climb_design_is_the_corrected_parameter_form():
    """ff / (n delta sqrt(theta)) = Fc (k1 + k2 M + k3 h + k4 Fc) + k5 roc, by hand."""
    t_n, mach, h_m, roc, n, f_to = 60_000.0, 0.7, 7_000.0, 8.0, 2, 100_000.0
    delta, theta = 0.405238, 0.842096  # ISA at 7,000 m: p = 41,061 Pa, T = 242.65 K
    fc = t_n / (n * delta * f_to)
    hand = n * delta * np.sqrt(theta) * (fc * (2.3 - 1.0 * mach + 1.2 * 0.7 - 0.8 * fc)
                                         + 0.05 * 0.8)
    model = fuelm.FuelModel(KNOWN_CLIMB, None, n, f_to)
    assert model.climb_kg_s(t_n, mach, h_m, roc) == pytest.approx(hand, rel=2e-6)
    with pytest.raises(InputError, match="no descent fuel model"):
        model.descent_kg_s(h_m)


def test_fuel_and_distance_match_adaptive_quadrature():
    """The reusable integration against scipy's quad on a known APM (constant mass)."""
    m = known_model()
    w, h = 55_000.0, np.arange(10_000.0, 36_001.0, 1_000.0)
    nodes, wts, segs = predict.quadrature_nodes(h, predict.breaks_ft(m), 50.0)
    state = predict.flight_state(m.velocity, m.thrust, nodes, w)
    rate, *_ = predict.rates(state, 1.0, m.polar, m.wing_area_m2)

    def ff(h_ft):  # any smooth fuel flow of altitude [kg/s]
        return 1.2 - 1.5e-5 * h_ft

    fd = predict.fuel_and_distance(state, rate, wts, segs, h.size, ff(nodes), 20.0, 1.5)

    def tas(h_ft):
        return m.velocity.tas_m_s(ft_to_m(np.atleast_1d(h_ft)))[0]

    def integrand(h_ft, what):
        r = exact_rate_m_s(w, ft_to_m(h_ft))
        dt_dh = FT_M / r  # s per ft
        if what == "fuel":
            return ff(h_ft) * dt_dh
        return tas(h_ft) * np.sqrt(1 - (r / tas(h_ft)) ** 2) * dt_dh / NM_M

    for what, start, got in (("fuel", 20.0, fd["fuel_kg"]), ("distance", 1.5, fd["distance_nm"])):
        ref = [start]
        for a, b in zip(h[:-1], h[1:], strict=True):
            cuts = [a] + [x for x in predict.breaks_ft(m) if a < x < b] + [b]
            ref.append(ref[-1] + sum(quad(integrand, lo, hi, args=(what,), epsabs=1e-10,
                                          epsrel=1e-11)[0]
                                     for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)))
        np.testing.assert_allclose(got, ref, rtol=1e-8, err_msg=what)


# --- recovery of a known model --------------------------------------------------------------


def test_fit_fuel_recovers_a_known_model_from_synthetic_tables(improved, tmp_path):
    """Tables whose fuel a known model burnt along the APM's own paths: fit-fuel gives the
    model back to 1e-6 (the certificate; the GA within its gap)."""
    with lineage.forcing():
        _recovers_a_known_model(improved, tmp_path)


def _recovers_a_known_model(improved, tmp_path):
    out = _copy_build(improved, tmp_path)
    # Constant mass so that the synthetic paths and the fit see the very same states; the
    # build's artefacts were made with the case's flags and tables, so used under --force.
    case = dataclasses.replace(case_for("improved"), improvements=dataclasses.replace(
        case_for("improved").improvements, fuel_burn=False, fuel_model=False))
    known = fuelm.FuelModel(KNOWN_CLIMB, KNOWN_DESCENT, case.engines.count,
                            float(lbf_to_n(case.engines.takeoff_thrust_lbf)))
    model = dataclasses.replace(predict.ClimbModel.from_stage(case, out), fuel=known)
    table = art.read_table(case.data.climb, "climb")
    cols = {k: [] for k in ("weight_kg", "altitude_ft", "time_min", "fuel_kg")}
    for w in np.unique(table["weight_kg"]):
        rows = {k: v[table["weight_kg"] == w] for k, v in table.items() if k != "fuel_kg"}
        rows["time_min"] = rows["time_min"][:1].repeat(rows["altitude_ft"].size)
        p = predict.climb_path(model, rows, model.step_ft)
        cols["weight_kg"].append(rows["weight_kg"])
        cols["altitude_ft"].append(rows["altitude_ft"])
        cols["time_min"].append(p["time_min"])
        cols["fuel_kg"].append(30.0 + p["fuel_kg"])  # burnt before the first level, too
    synthetic = {k: np.concatenate(v) for k, v in cols.items()}
    # The descent: weights from the known idle model over the table's own times.
    descent = art.read_table(case.data.descent, "descent")
    dd = stages.fuel_descent_intervals(case, {**descent, "weight_kg": descent["altitude_ft"]})
    burn = case.engines.count * (dd["X"] @ KNOWN_DESCENT) * dd["dt_s"]
    d_weight = 50_000.0 - np.concatenate([np.cumsum(burn[::-1])[::-1], [0.0]])
    art.write_parquet(tmp_path / "climb.parquet", synthetic)
    art.write_parquet(tmp_path / "descent.parquet", {**descent, "weight_kg": d_weight})
    # (without the case's training climbs, whose fuel the known model did not burn)
    case = dataclasses.replace(case, data=dataclasses.replace(
        case.data, climb=tmp_path / "climb.parquet", descent=tmp_path / "descent.parquet",
        training=()))
    summary = stages.fit_fuel(case, out, case.ga_settings(solver="lsq"))
    rec = art.read_json(out / "fuel.json")
    got = np.array([rec["climb"]["coefficients"][n] for n in fuelm.CLIMB_NAMES])
    np.testing.assert_allclose(got, KNOWN_CLIMB, rtol=1e-6, atol=1e-9)
    got_d = np.array([rec["descent"]["coefficients"][n] for n in fuelm.DESCENT_NAMES])
    np.testing.assert_allclose(got_d, KNOWN_DESCENT, rtol=1e-6, atol=1e-9)
    assert summary["fits"]["fuel_climb"]["rmse"] < 1e-9  # kg/s
    # The GA (the case's profile) on the same synthetic data: within its gap of the optimum.
    summary = stages.fit_fuel(case, out, case.ga_settings())
    rec = art.read_json(out / "fuel.json")
    assert rec["climb"]["solver"]["solver"] != "lsq"
    ga_coef = np.array([rec["climb"]["coefficients"][n] for n in fuelm.CLIMB_NAMES])
    np.testing.assert_allclose(ga_coef, KNOWN_CLIMB, rtol=1e-3)


# --- the bundled case ----------------------------------------------------------------------


def test_fuel_json_records_form_bounds_certificate_and_provenance(improved):
    rec = art.read_json(improved.out / "fuel.json")
    assert rec["stage"] == "fit-fuel" and rec["engine_count"] == 2
    for part, names in (("climb", fuelm.CLIMB_NAMES), ("descent", fuelm.DESCENT_NAMES)):
        p = rec[part]
        assert set(p["coefficients"]) == set(names) == set(p["bounds"])
        assert all(p["bounds"][n] == [-10.0, 10.0] for n in names)  # models.fuel.bounds
        assert p["solver"]["certificate_mse"] <= p["solver"]["mse"] * (1 + 1e-12)
        assert p["solver"]["gap"] < 1e-6
        assert p["metrics"]["unit"] == "(kg/s)^2" and p["metrics"]["n"] > 20
    assert "Senzig" in rec["climb"]["source"] and "BADA" in rec["descent"]["source"]
    names = {i["path"].split("/")[-1] for i in rec["provenance"]["inputs"]}
    assert {"climb.parquet", "descent.parquet", "thrust.json", "drag.json"} <= names
    # the case's other ISA climb schedule with fuel is fitted too; the warm day is not (the
    # fuel form has no temperature term)
    tables = [p.split("/")[-1] for p in rec["climb_tables"]]
    assert tables == ["climb.parquet", "climb-310kcas_m079.parquet"]
    assert "climb-310kcas_m079.parquet" in names and "climb-isa_plus20.parquet" not in names


def test_improved_fuel_and_distance_meet_the_targets(improved):
    e = improved.summary["predict-climb"]["errors"]
    fuel, dist = e["fuel"]["all"], e["distance"]["all"]
    assert fuel["n"] == dist["n"] == 297 - 11  # every level but each weight's start
    assert fuel["mape_pct"] <= FUEL_MAPE
    assert max(-fuel["min_pct"], fuel["max_pct"]) <= FUEL_MAX
    assert dist["mape_pct"] <= DISTANCE_MAPE
    assert max(-dist["min_pct"], dist["max_pct"]) <= DISTANCE_MAX
    assert e["time"]["all"]["mape_pct"] <= 0.2  # the time target, mass from the fuel model


def test_improved_mass_comes_from_the_predicted_fuel(improved):
    cols, meta = art.read_parquet(improved.out / "climb_prediction.parquet")
    assert meta["mass_source"] == "fuel model"
    np.testing.assert_allclose(cols["mass_kg"], cols["weight_kg"] - cols["fuel_pred_kg"],
                               rtol=1e-12)
    assert not np.allclose(cols["fuel_pred_kg"], cols["fuel_kg"], rtol=1e-6)  # not the table's
    c = meta["convergence"]
    assert c["mass_passes"] < predict.MASS_PASSES
    assert c["mass_last_change_kg"] < predict.MASS_TOLERANCE_KG
    d, dmeta = art.read_parquet(improved.out / "descent_prediction.parquet")
    assert dmeta["mass_source"] == "fuel model"
    np.testing.assert_allclose(d["weight_kg"], d["weight_kg"][-1] - d["fuel_pred_kg"],
                               rtol=1e-12)
    assert dmeta["errors"]["fuel"]["all"]["mape_pct"] < 1.0


def test_paper_method_keeps_its_constant_weight_and_gets_fuel_as_output(paper_method):
    cols, meta = art.read_parquet(paper_method.out / "climb_prediction.parquet")
    assert meta["mass_source"] == "initial weight"
    np.testing.assert_array_equal(cols["mass_kg"], cols["weight_kg"])
    assert np.all(np.isfinite(cols["fuel_pred_kg"])) and "fuel" in meta["errors"]


# --- tables without fuel --------------------------------------------------------------------


def _table_without_fuel(tmp_path):
    climb = art.read_table(case_for("improved").data.climb, "climb")
    path = tmp_path / "climb_no_fuel.parquet"
    art.write_parquet(path, {k: v for k, v in climb.items() if k != "fuel_kg"})
    return path


def test_fit_fuel_without_fuel_column_exits_2_with_one_line(improved, tmp_path):
    out = _copy_build(improved, tmp_path)
    raw = case_dict()
    raw["data"]["climb"] = str(_table_without_fuel(tmp_path))
    result = invoke("fit-fuel", "--config", write_case(tmp_path, raw), "--out", out)
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and "climb_no_fuel.parquet: no fuel_kg column" in lines[0], lines
    assert "Traceback" not in result.output and not (out / "fuel.json").exists()


def test_predictions_without_fuel_run_on_and_say_so_once(improved, tmp_path):
    out = _copy_build(improved, tmp_path)
    raw = case_dict()
    raw["data"]["climb"] = str(_table_without_fuel(tmp_path))
    # The build was fitted on the table with fuel_kg: used anyway (--force, recorded).
    result = invoke("predict-climb", "--config", write_case(tmp_path, raw), "--out", out,
                    "--force")
    assert result.exit_code == 0, result.output
    note = "the climb table has no fuel_kg and there is no fuel model: predictions without fuel"
    assert result.stderr.count(note) == 1, result.stderr
    cols, meta = art.read_parquet(out / "climb_prediction.parquet")
    assert not {"fuel_kg", "fuel_pred_kg"} & set(cols)
    assert np.all(np.isfinite(cols["distance_pred_nm"]))
    assert meta["mass_source"] == "initial weight"  # fuel_burn has no fuel_kg to use


def test_config_rejects_bad_fuel_bounds(tmp_path):
    raw = case_dict()
    raw["models"]["fuel"] = {"bounds": [1, -1]}
    result = invoke("fit-fuel", "--config", write_case(tmp_path, raw), "--out", tmp_path / "o")
    assert result.exit_code == 2
    assert "models.fuel.bounds: low must be < high" in result.stderr


def test_fit_fuel_needs_the_drag_fit_first(tmp_path):
    result = invoke("fit-fuel", "--config", write_case(tmp_path, case_dict()),
                    "--out", tmp_path / "empty")
    assert result.exit_code == 2
    assert len(result.stderr.splitlines()) == 1 and "fit-" in result.stderr


def test_fuel_rows_name_each_run_so_paper_ga_is_not_the_paper_column(both):
    """A third run (make paper-ga: method paper, label paper-ga) gets its own source label
    in the fuel and distance rows, as in the time rows."""
    from apm_cli.report import fuel
    from apm_cli.report._io import Run

    paper = both["paper"]
    runs = [Run(both["improved"].out, "improved", case=both["improved"].case),
            Run(paper.out, "paper", case=paper.case),
            Run(paper.out, "paper", label="paper-ga", case=paper.case)]
    sources = {r["source"] for r in fuel.error_rows(runs)}
    assert sources == {"improved method", "paper method (case's GA profile)",
                       "paper method, paper's GA"}


def test_fit_fuel_reports_its_bound_warnings_like_every_fit_stage(improved, tmp_path):
    """A fuel coefficient held by its bound is a warning in the stage's summary (what the
    CLI shows and `apm run` collects), the same as the artefact's bound_warnings."""
    import dataclasses
    import shutil

    from apm_cli import artefacts as art
    from apm_cli import stages

    out = tmp_path / "out"
    shutil.copytree(improved.out, out, ignore=shutil.ignore_patterns("paper*", "report"))
    case = improved.case
    tight = dataclasses.replace(case.models["fuel"], bounds=(-0.01, 0.01))
    case = dataclasses.replace(case, models={**case.models, "fuel": tight})
    summary = stages.fit_fuel(case, out, case.ga_settings())
    record = art.read_json(out / "fuel.json")
    assert record["bound_warnings"] and summary["warnings"] == record["bound_warnings"]
