"""Issue 15: what is reported is what it means.

Copied start rows out of every time statistic (counted), the paper method's
[-1, 1] bounds and its throttle direction, clipping recorded, derive-drag's
dropped points. Reuses the session builds of test_pipeline.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import absolute_data
from test_pipeline import CONFIG, build
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import stages
from apm_cli.cli import app
from apm_cli.config import load_case
from apm_cli.predict import error_stats

CLIMB_WEIGHTS, CLIMB_LEVELS, DESCENT_LEVELS = 11, 27, 28


# --- 1. the copied start rows ------------------------------------------------------------------


def test_error_stats_leave_the_initial_condition_out_and_count_it():
    pred = np.array([10.0, 11.0, 12.5, 20.0])
    ref = np.array([10.0, 10.0, 12.0, 20.0])
    copied = np.array([True, False, False, True])
    s = error_stats(pred, ref, np.array([1e4, 2e4, 3e4, 1e4]), 25000.0, copied)
    assert s["excluded_initial_condition"] == 2
    assert s["all"]["n"] == 2
    assert s["all"]["mse"] == pytest.approx((1.0**2 + 0.5**2) / 2)
    assert s["all"]["mape_pct"] == pytest.approx((10.0 + 100 * 0.5 / 12) / 2)
    assert s["below_crossover"]["n"] == 1 and s["above_crossover"]["n"] == 1
    every = error_stats(pred, ref, np.array([1e4, 2e4, 3e4, 1e4]), 25000.0)
    assert every["all"]["n"] == 4 and every["excluded_initial_condition"] == 0


@pytest.mark.parametrize("method", ["improved", "paper"])
def test_the_copied_start_rows_are_out_of_every_time_statistic(tmp_path_factory, method):
    b = build(method, tmp_path_factory)
    for phase, n_rows, n_copied in (("climb", CLIMB_WEIGHTS * CLIMB_LEVELS, CLIMB_WEIGHTS),
                                    ("descent", DESCENT_LEVELS, 1)):
        cols, meta = art.read_parquet(b.out / f"{phase}_prediction.parquet")
        copied = cols["initial_condition"].astype(bool)
        assert copied.size == n_rows and int(copied.sum()) == n_copied
        # They are the start of each integration: the table's time, zero error.
        assert np.all(cols["error_min"][copied] == 0.0)
        if phase == "climb":
            first = {w: cols["altitude_ft"][cols["weight_kg"] == w].min()
                     for w in np.unique(cols["weight_kg"])}
            assert all(cols["altitude_ft"][i] == first[cols["weight_kg"][i]]
                       for i in np.flatnonzero(copied))
        else:
            assert cols["altitude_ft"][copied].tolist() == [cols["altitude_ft"].min()]
        time = art.read_json(b.out / f"{phase}_errors.json")["errors"]["time"]
        assert time["excluded_initial_condition"] == n_copied
        e = (cols["time_pred_min"] - cols["time_min"])[~copied]
        pct = 100 * e / cols["time_min"][~copied]
        assert time["all"]["n"] == n_rows - n_copied
        assert time["all"]["mse"] == pytest.approx(np.mean(e**2), rel=1e-12)
        assert time["all"]["mape_pct"] == pytest.approx(np.mean(np.abs(pct)), rel=1e-12)
        assert meta["errors"]["time"] == time
        # The rates there are predicted, not copied: every row counts.
        assert art.read_json(b.out / f"{phase}_errors.json")["errors"]["rate_vs_reference"][
            "all"]["n"] == n_rows


# --- 3. bounds --------------------------------------------------------------------------------


def test_the_paper_method_ignores_the_cases_wider_bounds():
    case = load_case(CONFIG)
    assert case.models["thrust"].coefficient_bounds["b2"] == (-2.0, 2.0)
    for method, wide in (("paper", (-1.0, 1.0)), ("improved", (-2.0, 2.0))):
        c = case.__class__(**{**case.__dict__, "method": method})
        lo, hi = c.model("thrust").bounds_for(["b2"])
        assert (lo[0], hi[0]) == wide, method
    import dataclasses

    narrow = dataclasses.replace(case, improvements=dataclasses.replace(
        case.improvements, wide_bounds=False))
    assert narrow.model("thrust").bounds_for(["b2"]) == ([-1.0], [1.0])


def test_paper_method_artefacts_record_their_bound_warnings(tmp_path_factory):
    b = build("paper", tmp_path_factory)
    climb = art.read_json(b.out / "altitude_climb.json")
    assert set(map(tuple, climb["bounds"].values())) == {(-1.0, 1.0)}
    pinned = [n for n, c in climb["coefficients"].items() if abs(abs(c) - 1.0) < 1e-5]
    assert pinned and all(any(f"coefficient {n} at its bound" in w
                              for w in climb["bound_warnings"]) for n in pinned)
    assert all(w in b.summary["fit-altitude"]["warnings"] for w in climb["bound_warnings"])


# --- 5. descent throttle ------------------------------------------------------------------------


def test_paper_throttle_falls_as_the_altitude_falls_and_its_clipping_is_recorded(
        tmp_path_factory):
    b = build("paper", tmp_path_factory)
    cols, meta = art.read_parquet(b.out / "descent_prediction.parquet")
    thr = meta["throttle"]
    assert thr["bounds"]["p1"][0] == 0.0 and thr["coefficients"]["p1"] >= 0.0
    order = np.argsort(cols["altitude_ft"])
    assert np.all(np.diff(cols["throttle"][order]) >= 0.0)  # never rises as h falls
    h = cols["altitude_ft"]
    line = thr["coefficients"]["p0"] + thr["coefficients"]["p1"] * h * 1e-5
    outside = (line < 0) | (line > 1)
    assert thr["clipping"]["n_outside_0_1"] == int(outside.sum())
    assert thr["clipping"]["altitude_ft"] == h[outside].tolist()
    assert thr["clipping"]["clipped"] == bool(outside.any())
    np.testing.assert_allclose(cols["throttle"], np.clip(line, 0, 1), atol=1e-12)
    if outside.any():
        assert any("clipped to [0, 1]" in w for w in thr["bound_warnings"])


# --- 6. dropped points -------------------------------------------------------------------------


def _case_with_climb_rates(tmp_path: Path, n_bad: int) -> Path:
    """The bundled case with the first ``n_bad`` rows' roc_ft_min made negative."""
    case = load_case(CONFIG)
    table = pq.read_table(case.data.climb)
    roc = table.column("roc_ft_min").to_numpy().copy()
    roc[:n_bad] = -100.0
    table = table.set_column(table.schema.get_field_index("roc_ft_min"), "roc_ft_min",
                             pa.array(roc))
    pq.write_table(table, tmp_path / "climb.parquet")
    raw = yaml.safe_load(CONFIG.read_text())
    absolute_data(raw["data"], CONFIG.parent)
    raw["data"]["climb"] = str(tmp_path / "climb.parquet")
    raw["ga"]["profile"] = str((CONFIG.parent / raw["ga"]["profile"]).resolve())
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


@pytest.mark.parametrize("n_bad, fails", [(74, False), (75, True)], ids=["24.9%", "25.3%"])
def test_more_than_a_quarter_dropped_is_an_error_unless_allowed(tmp_path_factory, tmp_path,
                                                                n_bad, fails):
    improved = build("improved", tmp_path_factory)
    out = tmp_path / "build"
    shutil.copytree(improved.out, out)
    (out / "drag_points.parquet").unlink()
    config = _case_with_climb_rates(tmp_path, n_bad)
    runner = CliRunner()
    # The build was fitted on the unchanged table: used anyway (--force, recorded).
    result = runner.invoke(app, ["derive-drag", "--config", str(config), "--out", str(out),
                                 "--force"])
    if fails:
        assert result.exit_code == 2, result.output
        [line] = result.stderr.splitlines()
        assert f"would drop {n_bad} of 297 points" in line and "--allow-dropped" in line
        assert str(tmp_path / "climb.parquet") in line
        assert not (out / "drag_points.parquet").exists()
        result = runner.invoke(app, ["derive-drag", "--config", str(config), "--out", str(out),
                                     "--force", "--allow-dropped"])
    assert result.exit_code == 0, result.output
    assert f"derive-drag: dropped {n_bad} of 297 points ({100 * n_bad / 297:.1f}%)" in (
        result.stderr)
    cols, meta = art.read_parquet(out / "drag_points.parquet")
    assert cols["cd"].size == 297 - n_bad and len(meta["dropped"]) == n_bad


def test_the_dropped_count_is_printed_in_yellow(tmp_path_factory, tmp_path, monkeypatch):
    from rich.console import Console

    from apm_cli import cli

    improved = build("improved", tmp_path_factory)
    out = tmp_path / "build"
    shutil.copytree(improved.out, out)
    console = Console(stderr=True, force_terminal=True, color_system="standard", width=200)
    monkeypatch.setattr(cli, "err_console", console)
    config = _case_with_climb_rates(tmp_path, 3)
    with console.capture() as cap:
        result = CliRunner().invoke(app, ["derive-drag", "--config", str(config),
                                          "--out", str(out), "--force"])
    assert result.exit_code == 0, result.output
    [line] = [ln for ln in cap.get().splitlines() if "derive-drag: dropped 3 of 297" in ln]
    assert line.startswith("\x1b[33m")  # yellow
    assert stages.MAX_DROPPED_FRACTION == 0.25
