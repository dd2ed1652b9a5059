"""bench/independent_check.py (issue 25, item 5) on an aircraft no bundled case uses: the
openap B738's tables of every kind the bundled cases have, generated here, fitted by
improved and its held-out scenarios predicted and written as metrics.

Slow (115 s on 2 shared cores: the openap generation of 17 tables, each twice for its
convergence check, one improved build and its scenarios); needs the [datasets] extra.
"""

from __future__ import annotations

import json
import math
import sys

import pytest
from conftest import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.datasets]


@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    pytest.importorskip("openap", reason="needs the [datasets] extra (openap==2.6.2) to "
                                         "generate the independent aircraft's tables")
    tmp = tmp_path_factory.mktemp("independent")
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import independent_check as ic
    finally:
        sys.path.remove(str(ROOT / "bench"))
    ic.main(["--aircraft", "b738", "--work", str(tmp / "work"), "--methods", "improved",
             "--no-variant", "--out", str(tmp / "results.md"), "--json",
             str(tmp / "metrics.json")])
    return ic, tmp, json.loads((tmp / "metrics.json").read_text())[0]


def test_every_held_out_scenario_is_predicted_and_written(checked):
    ic, tmp, res = checked
    scen = {s["scenario"]: s for s in res["runs"]["improved"]["scenarios"]}
    # the bundled cases' kinds: 2 schedules, 2 weights, ISA +-15 K; 2 masses, 1 speed
    assert set(scen) == {"climb-300kcas_m078", "climb-270kcas_m074", "climb-47500kg",
                         "climb-77500kg", "climb-isa-plus15", "climb-isa-minus15",
                         "descent-52000kg", "descent-68000kg", "descent-300kcas_m080"}
    levels = {"climb": 26, "descent": 27}  # the start level excluded
    for name, s in scen.items():
        assert not s["stops"], name  # every trajectory reached its last level
        assert s["n"] == levels[s["phase"]] * len(s["weights_kg"]), name
        assert math.isfinite(s["mape_pct"]) and 0.0 < s["mape_pct"] < 10.0, name
        assert s["min_pct"] <= s["max_pct"]
    assert scen["climb-isa-minus15"]["isa_deviation_k"] == -15.0
    # the envelope says what the generator's choices make of each scenario
    env = res["envelope"]
    assert env["climb-300kcas_m078"] == "inside"
    assert "Mach outside" in env["climb-270kcas_m074"]
    assert env["climb-isa-plus15"] == "inside" and "dT -15 K" in env["climb-isa-minus15"]
    assert "weight outside" in env["climb-77500kg"] and "weight outside" in env["descent-52000kg"]
    text = (tmp / "results.md").read_text()
    for name in scen:
        assert f"| {name} |" in text
    assert "Boeing 737-800" in text and "UTC" in text


def test_the_tables_fit_the_new_aircraft(checked):
    _, _, res = checked
    run = res["runs"]["improved"]
    # measured 0.011 % (climb) and 0.076 % (descent), bench/independent_results.md; 0.5 % and
    # 1 % would be real losses
    assert run["in_table"]["climb"]["time"]["mape_pct"] < 0.5
    assert run["in_table"]["descent"]["time"]["mape_pct"] < 1.0
    # issue 13's limits against the truth, as the bundled cases' report.truth_limits
    assert run["truth"]["cd_climb"]["rms_pct"] < 3.0
    assert run["truth"]["thrust_climb"]["rms_pct"] < 5.0
    assert run["truth"]["idle_fraction"]["max_pct"] < 2.0
    # the warm-day table determines the thrust ratio at ISA+20 (truth 0.9025)
    ratio = {r["isa_deviation_k"]: r for r in run["temperature_law"]["thrust_ratio"]}
    assert abs(ratio[20.0]["value"] - 0.9025) < 0.01


def test_the_case_lists_every_extra_table_the_bundled_cases_have(checked):
    ic, tmp, res = checked
    import yaml

    doc = yaml.safe_load((tmp / "work" / "b738" / "b738.yaml").read_text())
    kinds = [(t["phase"], "schedule" in t, t.get("isa_deviation_k", 0)) for t in
             doc["data"]["training"]]
    assert kinds == [("descent", False, 0), ("descent", True, 0), ("descent", True, 0),
                     ("climb", True, 0), ("climb", False, 20.0)]
    assert doc["aircraft"]["wing_area_m2"] == 124.6 and doc["engines"]["name"] == "CFM56-7B26"
