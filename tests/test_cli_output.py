"""What the CLI prints: help without type placeholders on flags, choices shown, summary
tables off a terminal with full values, method in every title, units, no dicts."""

from __future__ import annotations

import json
import shutil

import pytest
from typer.testing import CliRunner

from apm_cli.cli import app

runner = CliRunner()
HELP_COMMANDS = ("fit-thrust", "fit-altitude", "fit-velocity", "derive-drag", "fit-drag",
                 "predict-climb", "predict-descent", "report", "run", "init")


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.mark.parametrize("command", HELP_COMMANDS)
def test_help_has_no_type_placeholder_on_flags(command):
    result = invoke(command, "--help")
    assert result.exit_code == 0, result.output
    assert "<bool>" not in result.stdout


@pytest.mark.parametrize("command,option,choices", [
    ("fit-thrust", "--method", "<paper|improved>"),
    ("fit-thrust", "--executor", "<local|dask>"),
    ("predict-climb", "--polar", "<ccdrdp|scdp|ccdp|physical>"),
    ("run", "--method", "<both|improved|paper>"),
])
def test_help_shows_the_choices(command, option, choices):
    lines = invoke(command, "--help").stdout.splitlines()
    assert any(option in line and choices in line for line in lines), "\n".join(lines)


def test_unknown_polar_is_bad_input(tmp_path):
    result = invoke("predict-climb", "--out", tmp_path, "--polar", "foo")
    assert result.exit_code == 2
    assert result.stderr.strip() == ("--polar: must be one of ccdrdp, scdp, ccdp, physical, "
                                     "got 'foo'")


@pytest.fixture(scope="module")
def build_copy(both, tmp_path_factory):
    """The session's improved build copied (the stages below rewrite their artefacts)."""
    out = tmp_path_factory.mktemp("cli-output") / "b737-400"
    shutil.copytree(both["improved"].out, out, ignore=shutil.ignore_patterns("paper", "report"))
    return both["improved"].case.path, out


def test_predict_summary_off_a_terminal_has_full_values_and_units(build_copy):
    config, out = build_copy
    result = invoke("predict-climb", "--config", config, "--out", out)
    assert result.exit_code == 0, result.output
    assert "…" not in result.stdout
    assert "apm predict-climb (improved), polar physical" in result.stdout
    rows = [line.split() for line in result.stdout.splitlines() if line.startswith("time ")]
    assert len(rows) == 3 and all("min" in r for r in rows), rows
    summary = json.loads(invoke("predict-climb", "--config", config, "--out", out,
                                "--json").stdout)
    mse = summary["errors"]["time"]["all"]["mse"]
    assert f"{mse:.4g}" in rows[0]
    assert max(len(line) for line in result.stdout.splitlines()) <= 100  # a pipe: <= 100


def test_derive_drag_prints_a_table_not_a_dict(build_copy):
    config, out = build_copy
    result = invoke("derive-drag", "--config", config, "--out", out)
    assert result.exit_code == 0, result.output
    assert "apm derive-drag (improved)" in result.stdout
    assert "{" not in result.stdout and "\ndrag points " in result.stdout


def test_fit_drag_title_names_the_method_and_a_negative_gap_is_explained(build_copy):
    config, out = build_copy
    result = invoke("fit-drag", "--config", config, "--out", out, "-q")
    assert result.exit_code == 0, result.output
    assert "apm fit-drag (improved)" in result.stdout
    gaps = [f.get("gap") for f in json.loads(invoke("fit-drag", "--config", config, "--out", out,
                                                "-q", "--json").stdout)["fits"].values()]
    negative = any(g is not None and g < 0 for g in gaps)
    assert ("GA gap < 0: the GA's MSE is below the certificate's" in result.stdout) == negative


def test_profile_by_bundled_name(tmp_path, monkeypatch):
    from conftest import CONFIG

    monkeypatch.chdir(tmp_path)  # no fast.yaml here: the bundled one is meant
    result = invoke("fit-thrust", "--config", CONFIG, "--out", tmp_path / "out",
                    "--profile", "fast.yaml", "--json", "-q")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["fits"]["thrust"]["solver"] == "ga-improved"
    missing = invoke("fit-thrust", "--config", CONFIG, "--out", tmp_path / "out",
                     "--profile", "nope", "-q")
    assert missing.exit_code == 2
    assert missing.stderr.strip() == ("nope: GA profile not found; give a file or a bundled "
                                      "profile's name: fast, paper, paper-quick, paper-small")


def test_fleet_scheduler_implies_dask_as_in_apm(monkeypatch):
    from apm_cli import fleet

    seen = {}

    def fake_run_fleet(configs, out, executor, scheduler, methods, workers=None, display=True):
        seen.update(executor=executor, scheduler=scheduler)
        return []

    monkeypatch.setattr(fleet, "run_fleet", fake_run_fleet)
    assert fleet.main(["x.yaml", "--scheduler", "tcp://h:8786", "-q"]) == 0
    assert seen == {"executor": "dask", "scheduler": "tcp://h:8786"}
    assert fleet.main(["x.yaml", "-q"]) == 0 and seen["executor"] == "local"


@pytest.mark.parametrize("stage", ["fit-thrust", "fit-altitude", "fit-velocity", "fit-drag",
                                   "derive-drag", "predict-climb", "predict-descent"])
def test_summary_tables_fit_80_columns_without_cutting_a_value(build_copy, monkeypatch,
                                                               stage):
    """On an 80-column terminal every table line fits and no value is cut (issue 23: the
    fit tables showed 0.001… and -10.7…); the values are the --json summary's."""
    from rich.console import Console

    from apm_cli import cli

    config, out = build_copy
    monkeypatch.setattr(cli, "out_console", Console(width=80, force_terminal=True,
                                                    color_system=None, record=True))
    # --force: the stages before this one rewrote the copy's artefacts
    result = invoke(stage, "--config", config, "--out", out, "-q", "--force")
    assert result.exit_code == 0, result.output
    text = cli.out_console.export_text()
    assert "…" not in text and text.strip()
    assert max(len(line) for line in text.splitlines()) <= 80, text
    summary = json.loads(invoke(stage, "--config", config, "--out", out, "-q", "--json",
                                "--force").stdout)
    for name, fit in summary.get("fits", {}).items():
        row = next(line.split() for line in text.splitlines() if line.startswith(name + " "))
        assert f"{fit['mse']:.4g}" in row and str(fit["n"]) in row, (name, row)
