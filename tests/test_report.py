"""The report stage: Table 2, the Table 2 check, errors.md, figures, report.html, CLI.

The pipeline runs once per session (both methods) through the library into a
temp folder. It uses a light GA profile: the descent throttle fit integrates
the whole descent for every individual, so the default profile would take
minutes; the report does not depend on how well the GA converged.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
import shutil
from pathlib import Path

import pytest
import yaml
from conftest import absolute_data, light_profile, run_stages
from rich.console import Console
from typer.testing import CliRunner

from apm_cli import report
from apm_cli.artefacts import read_json
from apm_cli.cli import app, normalise_argv
from apm_cli.config import load_case
from apm_cli.errors import InputError
from apm_cli.report import table2 as t2

REPO = Path(__file__).resolve().parent.parent
CONFIG = REPO / "configs" / "b737-400.yaml"
PAPER_TABLE = REPO / "datasets" / "paper" / "table2.yaml"
ROW_KEYS = {"name", "mse", "unit", "n", "interval", "paper_mse", "ratio"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
TRUTH_ROWS = ["T", "C_D", "time_to_climb", "time_to_descent", "dhdt_climb", "dhdt_descent"]

def _light_config(folder: Path) -> Path:
    """configs/b737-400.yaml with absolute data paths and the light GA profile."""
    doc = yaml.safe_load(CONFIG.read_text())
    absolute_data(doc["data"], CONFIG.parent)
    doc["ga"]["profile"] = str(light_profile(folder))
    path = folder / "b737-400.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """(config path, case, out, build result) for both methods' artefacts."""
    root = tmp_path_factory.mktemp("report")
    config = _light_config(root)
    case = load_case(config)
    out = root / "build"
    run_stages(dataclasses.replace(case, method="improved"), out)
    run_stages(dataclasses.replace(case, method="paper"), out / "paper")
    return config, case, out, report.build(case, out)


def _doctored_table(folder: Path, mse: float) -> Path:
    doc = yaml.safe_load(PAPER_TABLE.read_text())
    for row in doc["rows"]:
        row["mse"] = mse
    path = folder / f"table2_{mse:g}.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


# --- Table 2 ---------------------------------------------------------------------------


def test_table2_json_has_every_row_with_consistent_ratios(built):
    _, _, out, result = built
    on_disk = read_json(out / "report" / "table2.json")
    assert on_disk == json.loads(json.dumps(result["table2"]))
    for key in ("rows", "paper_method_rows"):
        rows = on_disk[key]
        assert [r["name"] for r in rows] == list(t2.ROW_NAMES)
        for r in rows:
            assert ROW_KEYS <= set(r), r["name"]
            assert r["ratio"] == pytest.approx(r["mse"] / r["paper_mse"], rel=1e-12)
            assert r["mse"] >= 0 and r["n"] > 0
            lo, hi = r["interval"]
            assert lo <= hi
    paper = t2.load_paper_table(PAPER_TABLE)["rows"]
    assert {r["name"]: r["paper_mse"] for r in on_disk["rows"]} == {
        n: paper[n]["mse"] for n in t2.ROW_NAMES}


def test_table2_rows_follow_section_6(built):
    _, _, out, result = built
    rows = {r["name"]: r for r in result["table2"]["rows"]}
    thrust = read_json(out / "thrust.json")["metrics"]
    climb = read_json(out / "climb_errors.json")["errors"]
    descent = read_json(out / "descent_errors.json")["errors"]
    drag = read_json(out / "drag.json")
    assert rows["T"]["mse"] == thrust["mse"] and rows["T"]["unit"] == "lbf^2"
    assert rows["C_D"]["mse"] == drag["polars"][drag["selected"]]["metrics"]["mse"]
    for row, artefact in (("h_climb", "altitude_climb"), ("h_descent", "altitude_descent"),
                          ("V_climb", "velocity_climb"), ("V_descent", "velocity_descent")):
        metrics = read_json(out / f"{artefact}.json")["metrics"]
        assert rows[row]["mse"] == metrics["mse"], row
        assert rows[row]["n"] == metrics["n"] and rows[row]["interval"] == metrics["interval"]
    assert rows["T"]["n"] == thrust["n"] and rows["T"]["interval"] == thrust["interval"]
    assert rows["time_to_climb"]["mse"] == climb["time"]["all"]["mse"]
    assert rows["time_to_descent"]["mse"] == descent["time"]["all"]["mse"]
    assert rows["time_to_descent"]["unit"] == "min^2"
    assert rows["dhdt_climb"]["mse"] == climb["rate_vs_derivation"]["all"]["mse"]
    assert rows["dhdt_descent"]["mse"] == descent["rate_vs_derivation"]["all"]["mse"]


def test_truth_rows_compare_against_the_truth(built):
    _, _, out, result = built
    truth = {r["name"]: r for r in result["table2"]["truth_rows"]}
    assert list(truth) == TRUTH_ROWS
    assert [r["name"] for r in result["table2"]["paper_method_truth_rows"]] == TRUTH_ROWS
    climb = read_json(out / "climb_errors.json")["errors"]
    assert truth["dhdt_climb"]["mse"] == climb["rate_vs_reference"]["all"]["mse"]
    assert truth["T"]["unit"] == "lbf^2" and "per engine" in truth["T"]["compared"]
    for r in truth.values():
        assert ROW_KEYS <= set(r)
        assert r["ratio"] == pytest.approx(r["mse"] / r["paper_mse"], rel=1e-12)


def test_check_table2_fails_every_row_against_tiny_paper_values(built):
    rows = [{**r, "paper_mse": 1e-30, "ratio": r["mse"] / 1e-30}
            for r in built[3]["table2"]["rows"]]
    failing = report.check_table2(rows, 1.0)
    assert [r["name"] for r in failing] == list(t2.ROW_NAMES)
    assert all(r["allowed"] == 1.0 for r in failing)


def test_check_table2_passes_against_huge_paper_values(built):
    rows = [{**r, "paper_mse": 1e30, "ratio": r["mse"] / 1e30}
            for r in built[3]["table2"]["rows"]]
    assert report.check_table2(rows, 1.0) == []


def test_check_table2_honours_per_row_factors():
    rows = [{"name": "T", "mse": 5.0, "paper_mse": 1.0, "ratio": 5.0},
            {"name": "C_D", "mse": 2.0, "paper_mse": 1.0, "ratio": 2.0},
            {"name": "h_climb", "mse": 0.5, "paper_mse": 1.0, "ratio": 0.5}]
    assert [r["name"] for r in report.check_table2(rows, 1.0)] == ["T", "C_D"]
    assert [r["name"] for r in report.check_table2(rows, 1.0, {"T": 5.6})] == ["C_D"]
    assert report.check_table2(rows, 3.0, {"T": 5.6}) == []
    assert [r["name"] for r in report.check_table2(rows, 3.0, {"h_climb": 0.1})] == ["T",
                                                                                     "h_climb"]
    nan_row = [{"name": "T", "mse": float("nan"), "paper_mse": 1.0, "ratio": float("nan")}]
    assert len(report.check_table2(nan_row, 1e9)) == 1


def test_table2_markdown_and_terminal_show_both_sets(built):
    _, _, out, result = built
    md = (out / "report" / "table2.md").read_text()
    for title in ("Improved method", "Paper method", "against the truth"):
        assert title in md
    assert md.count("| Time-to-climb |") == 4  # improved, paper, and their truth rows
    console = Console(record=True, width=200)
    report.print_table2(console, result["table2"])
    text = console.export_text()
    assert "dh/dt (descent)" in text and "Paper method" in text and "truth" in text


# --- errors.md ------------------------------------------------------------------------------


def test_errors_md_has_both_methods_baselines_and_the_published_line(built):
    _, _, out, _ = built
    md = (out / "report" / "errors.md").read_text()
    for text in ("improved method", "paper method", "(baseline) | SCDP", "(baseline) | CCDP",
                 "paper, published (section 6)", "Cavcar", "below crossover",
                 "above crossover", "Time to climb", "Time to descend", "MAPE %"):
        assert text in md, text
    published = [line for line in md.splitlines()
                 if "published" in line and "Time to climb" in line and "| all |" in line]
    assert published and "+0.975" in published[0] and "0.410" in published[0]
    assert (out / "report" / "baselines.json").is_file()


def test_fuel_and_distance_rows_are_marked_as_not_in_the_paper(built):
    _, case, out, result = built
    table2 = read_json(out / "report" / "table2.json")
    for key in ("extra_rows", "paper_method_extra_rows"):
        rows = {r["name"]: r for r in table2[key]}
        assert {"fuel_to_climb", "distance_to_climb", "fuel_to_descend", "fuel_flow_climb",
                "fuel_flow_descent"} <= set(rows)
        for r in rows.values():
            assert r["in_paper"] is False and r["paper_mse"] is None and r["ratio"] is None
            assert r["mse"] >= 0 and r["n"] > 0
    climb = read_json(out / "climb_errors.json")["errors"]
    assert table2["extra_rows"][0]["mse"] == climb["fuel"]["all"]["mse"]
    # the checked rows are still only the paper's
    assert report.check_table2(table2["rows"], 1e12) == []
    md = (out / "report" / "errors.md").read_text()
    assert "## Fuel and distance (not in the paper)" in md and "Distance to climb" in md
    t2_md = (out / "report" / "table2.md").read_text()
    assert "Improved method, fuel and distance (not in the paper)" in t2_md
    assert "fig14_fuel_distance.png" in {p.name for p in result["figures"]}


# --- figures and report.html ------------------------------------------------------------------


def test_every_figure_is_a_small_valid_png_embedded_in_the_page(built):
    _, _, out, result = built
    page = result["html"].read_text()
    figures = result["figures"]
    names = {p.name for p in figures}
    assert {"fig01_thrust.png", "fig04_drag_polar.png", "fig09_rate_of_descent.png",
            "fig10_ga_convergence.png", "fig12_drag_truth.png"} <= names
    assert len(figures) >= 12
    for p in figures:
        data = p.read_bytes()
        assert data[:8] == PNG_SIGNATURE, p.name
        assert 5_000 < len(data) < 1_000_000, (p.name, len(data))
        assert f'data-file="figures/{p.name}"' in page
        assert base64.b64encode(data).decode("ascii") in page, p.name
    assert sorted(x.name for x in (out / "report" / "figures").glob("*.png")) == sorted(names)


def test_report_html_is_self_contained(built):
    page = built[3]["html"].read_text()
    assert page.startswith("<!DOCTYPE html>")
    assert "http://" not in page and "https://" not in page
    for attr in re.findall(r'(?:src|href)\s*=\s*"([^"]*)"', page):
        assert attr.startswith("data:image/png;base64,"), attr[:60]
    assert "<style>" in page and "<link" not in page and "<script" not in page
    for heading in ("Table 2", "Error analysis", "against the truth", "Paper method"):
        assert heading in page


def test_no_temp_files_left(built):
    out = built[2] / "report"
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


# --- errors ---------------------------------------------------------------------------------


def test_missing_artefact_names_the_stage(tmp_path):
    case = load_case(CONFIG)
    with pytest.raises(InputError, match=r"thrust\.json not found: run `apm fit-thrust"):
        report.build(case, tmp_path)
    assert not (tmp_path / "report").exists()


def test_missing_paper_artefact_is_a_failed_column_naming_the_paper_method(built, tmp_path):
    _, case, out, _ = built
    paper = tmp_path / "paper"
    paper.mkdir()
    for p in out.iterdir():
        if p.is_file():
            (tmp_path / p.name).write_bytes(p.read_bytes())
    shutil.copytree(out / ".apm", tmp_path / ".apm")  # the stages' manifests
    # A broken baseline never blocks the report (issue 23): its column is marked failed,
    # with the remedy the error names.
    failed = report.build(case, tmp_path)["table2"]["failed"]
    assert re.search(r"paper.thrust\.json not found: .*--method paper", failed["paper"]), failed


def test_bad_table2_files_are_input_errors(built, tmp_path):
    _, case, out, _ = built
    missing = tmp_path / "nope.yaml"
    with pytest.raises(InputError, match="nope.yaml"):
        report.build(case, out, missing)
    doc = yaml.safe_load(PAPER_TABLE.read_text())
    doc["rows"] = [r for r in doc["rows"] if r["name"] != "C_D"]
    short = tmp_path / "short.yaml"
    short.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match=r"short\.yaml: Table 2 rows missing: C_D"):
        t2.load_paper_table(short)
    doc = yaml.safe_load(PAPER_TABLE.read_text())
    doc["rows"][0]["mse"] = -1.0
    neg = tmp_path / "neg.yaml"
    neg.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match=r"neg\.yaml: rows\[0\]\.mse must be positive"):
        t2.load_paper_table(neg)
    bad = tmp_path / "bad.yaml"
    bad.write_text("rows: [unclosed")
    with pytest.raises(InputError, match="bad.yaml"):
        t2.load_paper_table(bad)


# --- CLI ------------------------------------------------------------------------------------


@pytest.fixture()
def out_copy(built, tmp_path):
    """A copy of the build folder (report caches included), so that the CLI's reports
    with doctored tables leave the session's report as it was."""
    copy = tmp_path / "build"
    shutil.copytree(built[2], copy)
    return copy


def test_cli_check_table2_exits_1_against_a_doctored_table(built, out_copy, tmp_path):
    config, out = built[0], out_copy
    doctored = _doctored_table(tmp_path, 1e-30)
    result = CliRunner().invoke(app, normalise_argv(
        ["report", "--config", str(config), "--out", str(out), "--check-table2", str(doctored)]))
    assert result.exit_code == 1, result.output
    assert "Time-to-climb (improved): MSE" in result.output  # the name the tables show
    assert "time_to_climb" not in result.output


def test_cli_check_table2_exits_0_with_a_generous_table(built, out_copy, tmp_path):
    config, out = built[0], out_copy
    generous = _doctored_table(tmp_path, 1e30)
    result = CliRunner().invoke(app, normalise_argv(
        ["report", "--config", str(config), "--out", str(out), "--check-table2", str(generous)]))
    assert result.exit_code == 0, result.output
    assert "Table 2 check" in result.output


def test_cli_method_selects_the_printed_and_checked_tables(built, out_copy, tmp_path):
    config, out = built[0], out_copy
    base = ["report", "--config", str(config), "--out", str(out), "--method", "paper"]
    generous = CliRunner().invoke(app, normalise_argv(
        [*base, "--check-table2", str(_doctored_table(tmp_path, 1e30))]))
    assert generous.exit_code == 0, generous.output
    assert "Paper method" in generous.stdout and "Improved method" not in generous.stdout
    assert "Table 2 check (paper method)" in generous.stderr
    strict = CliRunner().invoke(app, normalise_argv(
        [*base, "--check-table2", str(_doctored_table(tmp_path, 1e-30))]))
    assert strict.exit_code == 1, strict.output
    failing = [line for line in strict.stderr.splitlines() if ": MSE " in line]
    assert len(failing) == len(t2.ROW_NAMES) and all("(paper): MSE" in f for f in failing)


def test_cli_factor_is_the_allowed_ratio_in_the_table_and_the_check(built, out_copy,
                                                                    tmp_path):
    config, out = built[0], out_copy
    generous = _doctored_table(tmp_path, 1e30)  # the light GA's T is above 4 x the paper's
    result = CliRunner().invoke(app, normalise_argv(
        ["report", "--config", str(config), "--out", str(out), "--method", "improved",
         "--factor", "1e9", "--check-table2", str(generous)]))
    assert result.exit_code == 0, result.output
    rows = {line.split()[0]: line.split() for line in result.stdout.splitlines()
            if line.strip().startswith(("T ", "Time-to-climb"))}
    assert rows["Time-to-climb"][-2] == "1e+09" and rows["Time-to-climb"][-1] == "yes"
    assert rows["T"][-2] == "4"  # the case's per-row factor wins, as in the check
    assert "every row within 1e+09 x the paper's MSE, T within 4 x" in " ".join(
        result.stderr.split())


def test_report_html_names_no_absolute_path_and_has_no_backticks(built):
    _, _, out, _ = built
    page = (out / "report" / "report.html").read_text()
    assert str(out) not in page and str(REPO) not in page
    assert "`" not in page
    assert "<code>report.table2_factors</code>" in page


def test_report_without_the_paper_method(built, tmp_path):
    _, case, out, _ = built
    for p in out.iterdir():
        if p.is_file():
            shutil.copy2(p, tmp_path / p.name)
    shutil.copytree(out / ".apm", tmp_path / ".apm")  # the stages' manifests
    result = report.build(case, tmp_path)
    assert "paper_method_rows" not in result["table2"]
    assert [r["name"] for r in result["table2"]["rows"]] == list(t2.ROW_NAMES)
    names = {p.name for p in result["figures"]}
    assert "fig11_ga_convergence_paper.png" not in names and "fig05_climb_trajectories.png" in names
    assert "paper method" not in (tmp_path / "report" / "errors.md").read_text()
