"""Issue 23's pieces that need no new aircraft: what `apm run` says at the end, a failed or
stale baseline in the report, the bundled reference table, the maximum-climb scaling,
another aircraft's Table 2, the template's recommended setup."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest
import yaml
from conftest import CONFIG, ROOT

from apm_cli import artefacts as art
from apm_cli import report, scaffold, summary
from apm_cli.config import load_case
from apm_cli.models.thrust import ThrustModel
from apm_cli.report import table2 as t2
from apm_cli.resources import bundled_table


def test_the_bundled_reference_table_is_the_datasets_one_and_found_by_name(tmp_path):
    assert bundled_table("jt9d-7a").read_bytes() == \
        (ROOT / "datasets" / "jt9d-7a" / "thrust.parquet").read_bytes()
    assert bundled_table("jt9d-7a.parquet") == bundled_table("jt9d-7a")
    assert bundled_table("../jt9d-7a") is None and bundled_table("nope") is None
    doc = yaml.safe_load(CONFIG.read_text())
    doc["data"] = {k: str((CONFIG.parent / v).resolve()) for k, v in doc["data"].items()
                   if k in ("climb", "descent")} | {"thrust": "jt9d-7a"}
    doc["ga"]["profile"] = "fast"
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert load_case(path).data.thrust == bundled_table("jt9d-7a")


def test_the_template_is_the_recommended_setup():
    doc = yaml.safe_load(scaffold.CASE_TEMPLATE.format(name="x"))
    assert doc["method"] == "improved" and not doc.get("improved")  # its one path
    assert doc["data"]["thrust"] == "jt9d-7a"
    assert doc["engines"]["reference_engine"] == {"name": "JT9D-7A", "takeoff_thrust_lbf": 46150}
    assert "training:" in scaffold.CASE_TEMPLATE and "max_climb_thrust_lbf" in \
        scaffold.CASE_TEMPLATE
    assert set(scaffold.TABLE_FILES) == {"climb", "descent"}


def _engines(**kw):
    case = load_case(CONFIG)
    return dataclasses.replace(case.engines, **kw)


def test_max_climb_scaling_compares_sea_level_climb_thrusts():
    """An engine with only a maximum climb rating: the ratio of its sea-level thrust to
    the reference engine's Eq. (4) at sea level at the climb's sea-level Mach, so the
    scaled model gives that thrust there (the take-off ratio would give far less)."""
    model = ThrustModel(coef=np.array([1.0, -1.0, -0.8, 0.5, 0.4, 0.2]) * 0.45,
                        scales={"thrust_lbf": 1e-5, "altitude_ft": 1e-5},
                        mach_range=(0.0, 0.9), altitude_range_ft=(0.0, 45000.0),
                        scaling="takeoff", ratio_takeoff=1.0, ratio_reference=1.0,
                        reference_altitude_ft=35000.0, engine_count=1)
    eng = _engines(scaling="max_climb", takeoff_thrust_lbf=None, max_climb_thrust_lbf=9000.0)
    assert eng.max_climb_mach == pytest.approx(250 * 1852 / 3600 / 340.294, rel=1e-4)
    scaled = model.for_engines(eng)
    at_sea_level = scaled.reference_thrust_lbf(eng.max_climb_mach, 0.0) * scaled.ratio(0.0)
    assert at_sea_level == pytest.approx(9000.0, rel=1e-12)
    assert scaled.ratio(30000.0) == scaled.ratio(0.0)
    assert scaled.scaling_record()["how"].startswith("ratio of sea-level maximum climb")
    assert eng.rated_thrust_lbf == 9000.0


def _ident(tmp_path, idle, corr):
    art.write_json(tmp_path / "identification.json",
                   {"idle": {"fixed": None, "bounds": [0.0, 0.15]}, "idle_values": idle,
                    "thrust_correction": {"knots_ft": [10000.0, 35000.0], "values": corr,
                                          "bounds": [0.5, 2.0]}})
    return summary.identification_warnings(tmp_path)


def test_a_part_identified_at_its_bound_is_a_warning(tmp_path):
    assert _ident(tmp_path, [0.07], [1.0, 1.1]) == []
    idle = _ident(tmp_path, [0.0], [1.0, 1.1])
    assert len(idle) == 1 and "idle fraction 0.0000 is at its bound [0, 0.15]" in idle[0]
    assert "no thrust at all in the descents" in idle[0]
    corr = _ident(tmp_path, [0.07], [2.0, 1.1])
    assert len(corr) == 1 and "thrust correction 2.000 at 10,000 ft is at its bound" in corr[0]
    assert summary.identification_warnings(tmp_path / "nowhere") == []


def test_accuracy_lines_fit_80_columns_and_name_a_failure(both):
    out = both["improved"].out
    lines = summary.accuracy_lines(out, ("improved", "paper"), failures={
        "paper": "predict-descent: weight 42,000 kg: no descent at 10,006 ft (thrust at "
                 "or above drag)"})
    assert lines[0].startswith("accuracy") and all(len(line) <= 80 for line in lines), lines
    mape = art.read_json(out / "climb_errors.json")["errors"]["time"]["all"]["mape_pct"]
    assert f"improved  climb {mape:.3g} %" in lines[1]
    assert any(line.startswith("  paper     failed: predict-descent") for line in lines)


@pytest.fixture(scope="module")
def copied(both, tmp_path_factory):
    """The session's builds (improved, paper/ and the report's caches) copied."""
    out = tmp_path_factory.mktemp("failed-baseline") / "b737-400"
    shutil.copytree(both["improved"].out, out)
    return both["improved"].case, out


def test_a_failed_baseline_is_a_failed_column_not_an_error(copied):
    case, out = copied
    (out / "paper" / "descent_errors.json").unlink()
    summary.record_failure(out / "paper", "predict-descent", "no descent at 10,006 ft")
    built = report.build(case, out)
    table2 = built["table2"]
    assert table2["failed"] == {"paper": "predict-descent: no descent at 10,006 ft"}
    assert "paper_method_rows" not in table2 and table2["rows"]
    assert table2["same_aircraft"] is True  # the paper's own aircraft: checked as before
    html = built["html"].read_text()
    assert "failed, not shown: predict-descent: no descent at 10,006 ft" in html
    assert "failed, not shown" in (out / "report" / "table2.md").read_text()
    summary.clear_failure(out / "paper")
    again = report.build(case, out)["table2"]["failed"]["paper"]  # the real cause now
    assert "descent_errors.json" in again


def test_another_aircrafts_rows_are_not_marked_against_the_b737s(copied):
    case, _ = copied
    other = dataclasses.replace(case, aircraft=dataclasses.replace(case.aircraft,
                                                                   wing_area_m2=124.0))
    assert t2.same_aircraft(case, None) and not t2.same_aircraft(other, None)
    own = ROOT / "datasets" / "paper" / "table2.yaml"
    assert t2.same_aircraft(other, own) is False  # the bundled table by another path
    rows = [{"name": "T", "mse": 5.0, "unit": "lbf^2", "n": 3, "interval": [1, 2],
             "interval_unit": "lbf", "paper_mse": 1.0, "paper_n": 3, "ratio": 5.0}]
    assert t2.table_cells(rows, {})[0][-1] == "NO"
    assert t2.table_cells(rows, {}, compare=False)[0][-1] == "-"


@pytest.mark.parametrize("method,given,expected", [
    ("improved", None, "physical"), ("paper", None, "ccdrdp"),
    ("improved", "physical", "physical"), ("improved", "ccdrdp", "ccdrdp")])
def test_drag_model_physical_is_accepted_and_the_default_with_the_identification(
        tmp_path, method, given, expected):
    doc = yaml.safe_load(CONFIG.read_text())
    doc["data"] = {k: str((CONFIG.parent / v).resolve()) for k, v in doc["data"].items()
                   if k in ("thrust", "climb", "descent")}
    doc["ga"]["profile"] = "fast"
    doc["method"] = method
    doc["drag"] = {} if given is None else {"model": given}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert load_case(path).drag_model == expected


def test_an_engine_described_by_a_reference_point_only(tmp_path):
    """No take-off rating and no sea-level figure: the reference point's thrust alone."""
    doc = yaml.safe_load(CONFIG.read_text())
    doc["data"] = {k: str((CONFIG.parent / v).resolve()) for k, v in doc["data"].items()
                   if k in ("thrust", "climb", "descent")}
    doc["ga"]["profile"] = "fast"
    del doc["engines"]["takeoff_thrust_lbf"]
    doc["engines"]["scaling"] = "reference_point"
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    eng = load_case(path).engines
    assert eng.takeoff_thrust_lbf is None and eng.rated_thrust_lbf == 5040
    model = ThrustModel(coef=np.array([1.0, -1.0, -0.8, 0.5, 0.4, 0.2]) * 0.45,
                        scales={"thrust_lbf": 1e-5, "altitude_ft": 1e-5},
                        mach_range=(0.0, 0.9), altitude_range_ft=(0.0, 45000.0),
                        scaling="takeoff", ratio_takeoff=1.0, ratio_reference=1.0,
                        reference_altitude_ft=35000.0, engine_count=1).for_engines(eng)
    at_point = model.reference_thrust_lbf(0.8, 35000.0) * model.ratio(35000.0)
    assert at_point == pytest.approx(5040.0, rel=1e-12)
