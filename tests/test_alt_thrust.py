"""The generated case whose thrust has no Mach dependence at all (BADA 3's altitude-only
jet law, datasets/README.md): the same pipeline, unchanged, must still find a drag polar
close to the truth (issue 13: C_D within 10 % RMS), from one climb and one descent table."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import CONFIGS, ROOT, run_stages

from apm_cli import truth
from apm_cli.config import load_case

CASE = ROOT / "datasets" / "b737-alt-thrust"
CONFIG = CONFIGS / "b737-alt-thrust.yaml"


def _read(rel):
    t = pq.read_table(CASE / rel)
    return {n: t.column(n).to_numpy() for n in t.column_names}


def test_truth_thrust_has_no_mach_dependence_and_one_table_each():
    grid = _read("truth/thrust.parquet")
    for h in np.unique(grid["altitude_ft"]):
        sel = grid["altitude_ft"] == h
        np.testing.assert_allclose(grid["thrust_climb_n"][sel], grid["thrust_climb_n"][sel][0],
                                   rtol=1e-12)
        np.testing.assert_allclose(grid["thrust_idle_n"][sel] / grid["thrust_climb_n"][sel],
                                   grid["thrust_idle_n"][sel][0] / grid["thrust_climb_n"][sel][0],
                                   rtol=1e-12)
    law = yaml.safe_load((CASE / "truth" / "aircraft.yaml").read_text())["climb_thrust"]
    assert law["law"] == "altitude_only"
    h = grid["altitude_ft"]
    bada = law["c1_n"] * (1 - h / law["c2_ft"] + law["c3_per_ft2"] * h**2) / 2  # per engine
    np.testing.assert_allclose(grid["thrust_climb_n"], bada, rtol=1e-9)
    case = load_case(CONFIG)
    # one descent table; besides its climb the manual-like other climbs (issue 25): another
    # schedule and ISA+20
    assert [(t.phase, t.isa_deviation_k) for t in case.data.training] == [("climb", 0.0),
                                                                          ("climb", 20.0)]
    assert case.uses("joint_identification")
    # the same case file as the B737-400's, but for its data
    base = yaml.safe_load((CONFIGS / "b737-400.yaml").read_text())
    this = yaml.safe_load(CONFIG.read_text())
    for raw in (base, this):
        raw.pop("case"), raw.pop("data")
    assert this == base


@pytest.mark.slow
def test_same_pipeline_finds_the_polar_within_10_percent(tmp_path):
    case = load_case(CONFIG)
    summary = run_stages(case, tmp_path)
    climb, descent = summary["predict-climb"], summary["predict-descent"]
    rows = {r["quantity"]: r for r in truth.build_rows(case, tmp_path, "improved")}
    print({q: round(r["rms_pct"], 3) for q, r in rows.items()})
    assert rows["cd_climb"]["rms_pct"] <= 10.0 and rows["cd_descent"]["rms_pct"] <= 10.0
    assert climb["errors"]["time"]["all"]["mape_pct"] <= 0.2
    assert descent["errors"]["time"]["all"]["mape_pct"] <= 0.4
