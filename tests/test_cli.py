"""The ``apm`` command line through Typer's CliRunner: help, version, exit codes, messages,
artefacts. GA runs use the fast default profile (well under a second per fit)."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import case_dict, write_case
from typer.testing import CliRunner

import apm_cli
from apm_cli import cli
from apm_cli.cli import app, normalise_argv

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
DATA = Path(__file__).resolve().parent / "data"
COMMANDS = (
    "fit-thrust",
    "fit-altitude",
    "fit-velocity",
    "derive-drag",
    "fit-drag",
    "fit-fuel",
    "predict-climb",
    "predict-descent",
    "report",
    "run",
)
TRACEBACK = "Traceback (most recent call last)"

runner = CliRunner()


def invoke(*args: str):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture
def good_case(tmp_path) -> Path:
    return write_case(tmp_path, case_dict())


@pytest.fixture
def bad_case(tmp_path) -> Path:
    raw = case_dict()
    raw["aircraft"]["wing_area_m2"] = -3.5
    raw["engines"]["colour"] = "red"
    return write_case(tmp_path, raw, "bad.yaml")


def bounded_case(tmp_path: Path) -> Path:
    """A case whose bound on a1 excludes the thrust optimum (a1 = 0.42)."""
    raw = case_dict()
    raw["models"]["thrust"]["coefficient_bounds"]["a1"] = [-0.01, 0.01]
    return write_case(tmp_path, raw, "bounded.yaml")


def no_mach_case(tmp_path: Path) -> Path:
    raw = case_dict()
    raw["data"]["thrust"] = str(DATA / "thrust_no_mach.csv")
    return write_case(tmp_path, raw, "no_mach.yaml")


def plain(text: str) -> str:
    """Help text without rich's box characters and line breaks."""
    return " ".join(re.sub(r"[│╭╮╰╯─]", " ", text).split())


# --- help and version -------------------------------------------------------------------


def test_help_lists_every_subcommand():
    result = invoke("--help")
    assert result.exit_code == 0, result.output
    listed = re.findall(r"^│ ([a-z][a-z-]+) ", result.stdout, flags=re.MULTILINE)
    assert tuple(listed) == (*COMMANDS, "init", "export", "validate")


@pytest.mark.parametrize("command", COMMANDS)
def test_subcommand_help_shows_config_and_out(command):
    result = invoke(command, "--help")
    assert result.exit_code == 0, result.output
    text = plain(result.stdout)
    for option in ("--config", "--out", "--json", "--debug", "--method"):
        assert option in text
    assert "[default: configs/b737-400.yaml]" in text


def test_out_help_shows_its_default():
    text = plain(invoke("fit-thrust", "--help").stdout)
    assert "[default: build/<case>/]" in text


def test_version():
    result = invoke("--version")
    assert result.exit_code == 0
    assert result.stdout == f"apm {apm_cli.__version__}\n"
    assert apm_cli.__version__ == "0.1.0"


def test_console_script_entry_point(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["apm", "--version"])
    with pytest.raises(SystemExit) as info:
        cli.main()
    assert info.value.code in (0, None)
    assert capsys.readouterr().out == f"apm {apm_cli.__version__}\n"


def test_unknown_command_is_a_usage_error():
    result = invoke("fit-everything")
    assert result.exit_code == 2
    assert "No such command" in result.stderr


# --- normalise_argv ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["report", "--check-table2"], ["report", "--check-table2"]),
        (["report", "--check-table2", "t2.yaml"],
         ["report", "--check-table2", "--table2", "t2.yaml"]),
        (["report", "--check-table2", "--factor", "2"],
         ["report", "--check-table2", "--factor", "2"]),
        (["report", "--check-table2", "t.yaml", "--json"],
         ["report", "--check-table2", "--table2", "t.yaml", "--json"]),
        (["fit-thrust", "-c", "x.yaml"], ["fit-thrust", "-c", "x.yaml"]),
        ([], []),
    ],
)
def test_normalise_argv(argv, expected):
    assert normalise_argv(argv) == expected


# --- bad input: exit 2, one red line per problem, no traceback --------------------------


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(
            c,
            marks=pytest.mark.skipif(
                c == "report" and importlib.util.find_spec("apm_cli.report") is None,
                reason="apm_cli/report.py is not written yet",
            ),
        )
        for c in COMMANDS
    ],
)
def test_bad_config_exits_2_with_one_line_per_problem(command, bad_case, tmp_path):
    result = invoke(command, "--config", bad_case, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert result.stderr.splitlines() == [
        f"{bad_case}: aircraft.wing_area_m2: must be > 0, got -3.5",
        f"{bad_case}: engines.colour: unknown key; allowed here: count, max_climb_thrust_lbf, "
        "name, rating_breaks_ft, "
        "reference_engine, reference_point, reference_point_thrust_lbf, scaling, "
        "takeoff_thrust_lbf, temperature",
    ]
    assert result.stdout == ""
    assert TRACEBACK not in result.output
    assert not (tmp_path / "out").exists()


def test_bad_config_with_json_prints_nothing_on_stdout(bad_case):
    result = invoke("fit-thrust", "--config", bad_case, "--json")
    assert result.exit_code == 2
    assert result.stdout == ""
    assert "aircraft.wing_area_m2: must be > 0" in result.stderr


def test_debug_shows_the_traceback(bad_case):
    result = invoke("fit-thrust", "--config", bad_case, "--debug")
    assert result.exit_code == 2
    assert TRACEBACK in result.stderr
    assert "ConfigError" in result.stderr
    assert f"{bad_case}: aircraft.wing_area_m2: must be > 0, got -3.5" in result.stderr


def test_missing_config_file(tmp_path):
    result = invoke("fit-thrust", "--config", tmp_path / "nope.yaml")
    assert result.exit_code == 2
    assert result.stderr.strip() == f"{tmp_path / 'nope.yaml'}: config file not found"


def test_invalid_yaml_config():
    result = invoke("fit-thrust", "--config", DATA / "config" / "invalid.yaml")
    assert result.exit_code == 2
    assert f"{DATA / 'config' / 'invalid.yaml'}: not valid YAML" in result.stderr
    assert TRACEBACK not in result.output


def test_unknown_method(good_case):
    result = invoke("fit-thrust", "--config", good_case, "--method", "best")
    assert result.exit_code == 2
    assert result.stderr.strip() == "--method: must be one of paper, improved, got 'best'"


def test_error_text_with_brackets_is_printed_verbatim(tmp_path):
    raw = case_dict()
    raw["models"]["thrust"]["bounds"] = [-1]
    raw["method"] = "[red]"
    path = write_case(tmp_path, raw)
    result = invoke("fit-thrust", "--config", path)
    assert result.exit_code == 2
    assert result.stderr.splitlines() == [
        f"{path}: method: must be one of paper, improved, got '[red]'",
        f"{path}: models.thrust.bounds: must be a list [low, high] of two numbers, got [-1]",
    ]


def test_thrust_table_without_mach(tmp_path):
    result = invoke("fit-thrust", "--config", no_mach_case(tmp_path), "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{DATA / 'thrust_no_mach.csv'}: missing required column 'mach'")
    assert TRACEBACK not in result.output
    assert not (tmp_path / "out" / "thrust.json").exists()


def test_stderr_has_no_blank_line_when_not_a_terminal(tmp_path):
    result = invoke("fit-thrust", "--config", no_mach_case(tmp_path), "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert result.stderr.startswith(str(DATA / "thrust_no_mach.csv"))


def test_a_bound_hit_is_a_recorded_warning_with_exit_0(tmp_path):
    result = invoke("fit-thrust", "--config", bounded_case(tmp_path), "-q",
                    "--out", tmp_path / "out")
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.stderr.splitlines() if "a1 at its bound" in ln]
    assert len(lines) == 2  # one per rating band (the case has a break at 30,000 ft)
    assert lines[0].startswith("warning: thrust, 0..30000 ft: coefficient a1 at its bound +0.01")
    assert "models.thrust.coefficient_bounds.a1" in lines[0]  # the remedy names the key
    record = json.loads((tmp_path / "out" / "thrust.json").read_text())
    assert record["coefficients"]["a1"] == pytest.approx(0.01, abs=1e-6)
    warnings = [w for w in record["bound_warnings"] if "a1" in w]
    assert [f"warning: {w}" for w in warnings] == lines
    assert "the unconstrained optimum is +0.4" in warnings[0]
    assert TRACEBACK not in result.output


def test_the_paper_method_bounds_every_coefficient_to_one(tmp_path):
    """method paper: [-1, 1] whatever the case's bounds; Eq. (17)'s c11 (3.3 free) pins at
    +1 as in the paper, a warning recorded in the artefact and shown, exit 0."""
    result = invoke("fit-altitude", "--config", CONFIGS / "b737-400.yaml", "--method", "paper",
                    "-q", "--out", tmp_path / "out")
    assert result.exit_code == 0, result.output
    record = json.loads((tmp_path / "out" / "altitude_descent.json").read_text())
    assert set(map(tuple, record["bounds"].values())) == {(-1.0, 1.0)}
    assert record["coefficients"]["c11"] == pytest.approx(1.0, abs=1e-5)
    [warning] = [w for w in record["bound_warnings"] if "c11" in w]
    assert f"warning: {warning}" in result.stderr


def test_derive_drag_before_fit_thrust(good_case, tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    result = invoke("derive-drag", "--config", good_case, "--out", out)
    assert result.exit_code == 2, result.output
    assert "run `apm fit-thrust` first" in result.stderr
    assert str(out / "thrust.json") in result.stderr
    assert TRACEBACK not in result.output
    assert list(out.iterdir()) == []


def test_internal_failure_exits_1_without_traceback(good_case, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr("apm_cli.stages.fit_thrust", boom)
    result = invoke("fit-thrust", "--config", good_case, "-q")
    assert result.exit_code == 1
    assert result.stderr.strip() == "internal error: RuntimeError: boom"
    assert TRACEBACK not in result.output

    result = invoke("fit-thrust", "--config", good_case, "-q", "--debug")
    assert result.exit_code == 1
    assert TRACEBACK in result.stderr and "RuntimeError: boom" in result.stderr


# --- a successful fit-thrust ------------------------------------------------------------


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """One fit-thrust --json run: (result, out folder, config)."""
    tmp = tmp_path_factory.mktemp("fit")
    case = write_case(tmp, case_dict())
    out = tmp / "out"
    result = invoke("fit-thrust", "--config", case, "--out", out, "--json")
    return result, out, case


def test_fit_thrust_json_summary(fitted):
    result, out, _ = fitted
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["stage"] == "fit-thrust"
    fit = summary["fits"]["thrust"]
    assert fit["mse"] > 0 and fit["unit"] == "lbf^2"
    assert fit["rmse"] == pytest.approx(fit["mse"] ** 0.5)
    assert fit["gap"] <= 1e-6
    record = json.loads((out / "thrust.json").read_text())
    assert record["metrics"]["mse"] == pytest.approx(fit["mse"], rel=1e-12)
    assert fit["n"] == record["metrics"]["n"]


def test_fit_thrust_writes_its_artefacts(fitted):
    result, out, case = fitted
    assert result.exit_code == 0, result.output
    assert {"thrust.json", "thrust_residuals.parquet"} <= {p.name for p in out.iterdir()}
    record = json.loads((out / "thrust.json").read_text())
    assert record["stage"] == "fit-thrust"
    assert set(record["coefficients"]) == {"a1", "b1", "a2", "b2", "a3", "b3"}
    b2 = case_dict()["models"]["thrust"].get("coefficient_bounds", {}).get("b2", [-1.0, 1.0])
    assert record["bounds"]["b2"] == [float(x) for x in b2]
    residuals = pq.read_table(out / "thrust_residuals.parquet")
    assert residuals.num_rows == record["metrics"]["n"]
    assert {"mach", "altitude_ft", "thrust_lbf", "thrust_model_lbf", "residual_lbf"} <= set(
        residuals.column_names
    )
    # no temp file or staging folder left; .apm holds the stages' manifests
    assert not [p for p in out.iterdir()
                if p.name != ".apm" and (p.name.startswith(".") or ".tmp" in p.name)]
    assert sorted(p.name for p in (out / ".apm").iterdir()) == ["fit-thrust.json"]


def test_fit_thrust_is_deterministic(fitted, tmp_path):
    _, out, case = fitted
    again = invoke("fit-thrust", "--config", case, "--out", tmp_path, "-q")
    assert again.exit_code == 0, again.output
    first = json.loads((out / "thrust.json").read_text())["coefficients"]
    assert json.loads((tmp_path / "thrust.json").read_text())["coefficients"] == first


def test_fit_thrust_table_summary_on_stdout(fitted, tmp_path):
    _, _, case = fitted
    result = invoke("fit-thrust", "--config", case, "--out", tmp_path, "-q")
    assert result.exit_code == 0, result.output
    assert "apm fit-thrust" in result.stdout
    assert re.search(r"^thrust +\S+ lbf\^2 +\S+ 851 ", result.stdout, re.MULTILINE), \
        result.stdout
    assert result.stderr == ""


def test_failed_rerun_leaves_the_previous_artefacts_intact(fitted, tmp_path, bad_case):
    result, out, _ = fitted
    assert result.exit_code == 0, result.output
    def files():
        return {str(p.relative_to(out)): p.read_bytes() for p in out.rglob("*") if p.is_file()}

    before = files()
    for config in (bad_case, no_mach_case(tmp_path)):  # (a bound hit is only a warning)
        failed = invoke("fit-thrust", "--config", config, "--out", out, "-q")
        assert failed.exit_code == 2, failed.output
        after = files()
        assert after.keys() == before.keys()  # no partial or temporary file left behind
        assert after["thrust.json"] == before["thrust.json"]
        assert after == before
