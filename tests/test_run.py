"""``apm init`` and ``apm run``: a new case from templates, stages skipped by recorded
hashes, and (slow) a non-editable install running a case outside the repo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import CONFIG, ROOT, light_profile
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import run, scaffold
from apm_cli.cli import app
from apm_cli.config import load_case
from apm_cli.run import STAGES

DATASETS = ROOT / "datasets"
TABLES = {"thrust": DATASETS / "jt9d-7a" / "thrust.parquet",
          "climb": DATASETS / "b737-400" / "climb.parquet",
          "descent": DATASETS / "b737-400" / "descent.parquet"}
runner = CliRunner()


def write_csv(parquet: Path, csv: Path, columns: tuple[str, ...]) -> None:
    """The template's columns of a bundled table, as CSV (full float precision)."""
    table = pq.read_table(parquet)
    data = np.column_stack([table.column(c).to_numpy() for c in columns])
    np.savetxt(csv, data, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")


def filled_case(folder: Path, name: str = "my-b737", profile: str | None = None,
                training: bool = True) -> Path:
    """``apm init`` templates filled as a user would: the B737-400 numbers of
    configs/b737-400.yaml and the bundled tables written as CSV (the thrust table is
    the template's bundled JT9D-7A, by name); ``training``: with the manual's other descents
    under data.training, as the template recommends."""
    paths = scaffold.init_case(name, folder)
    case_path = paths[0]
    doc = yaml.safe_load(case_path.read_text())
    ref = yaml.safe_load(CONFIG.read_text())
    doc["aircraft"].update({k: ref["aircraft"][k] for k in
                            ("wing_area_m2", "mtow_kg", "sweep_deg", "thickness_to_chord")})
    doc.pop("improved", None)  # an older template's improved.joint_identification (removed)
    doc["engines"].update({k: ref["engines"][k] for k in
                           ("name", "count", "takeoff_thrust_lbf", "rating_breaks_ft",
                            "reference_engine")})
    doc["schedules"] = ref["schedules"]
    doc["models"] = ref["models"]
    doc["report"] = ref["report"]  # its table2_factors were set for its identification form:
    doc["identification"] = ref["identification"]
    if profile is not None:
        doc["ga"]["profile"] = profile
    if training:  # the manual's other tables under data.training, as the template says
        doc["identification"] = ref["identification"]
        doc["data"]["training"] = []
        for entry in ref["data"]["training"]:
            name = Path(entry["table"]).with_suffix(".csv").name
            write_csv(CONFIG.parent / entry["table"], folder / name,
                      scaffold.template_columns(entry["phase"]))
            doc["data"]["training"].append({**entry, "table": name})
    case_path.write_text(yaml.safe_dump(doc, sort_keys=False))
    for kind, filename in scaffold.TABLE_FILES.items():
        write_csv(TABLES[kind], folder / filename, scaffold.template_columns(kind))
    return case_path


def plain(text: str) -> str:
    """Console text with rich's soft line breaks undone."""
    return " ".join(text.split())


def statuses(result) -> dict[str, str]:
    """stage -> ran | skipped, from ``apm run``'s per-stage lines on stderr."""
    rows = [line.split() for line in result.stderr.splitlines()]
    return {r[0]: r[2] for r in rows if r and r[0] in {s.name for s in STAGES}}


def test_init_writes_templates_that_name_every_empty_key(tmp_path):
    result = runner.invoke(app, ["init", "my-b737", "--dir", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    case = tmp_path / "c" / "my-b737.yaml"
    assert (tmp_path / "c" / "climb.csv").read_text() == \
        "weight_kg,altitude_ft,time_min,tas_kt,roc_ft_min,fuel_kg\n"
    run = runner.invoke(app, ["run", "--config", str(case)])
    assert run.exit_code == 2
    assert f"{case}: aircraft.wing_area_m2: must be float; it is empty (~): fill it in" \
        in run.stderr
    assert "Traceback" not in run.output
    again = runner.invoke(app, ["init", "my-b737", "--dir", str(tmp_path / "c")])
    assert again.exit_code == 2 and "exists" in again.stderr


def test_run_builds_then_skips_what_is_unchanged(tmp_path):
    case = filled_case(tmp_path / "case", profile=str(light_profile(tmp_path)), training=False)
    out = tmp_path / "out"
    args = ["run", "--config", str(case), "--out", str(out), "--method", "improved", "-q"]

    first = runner.invoke(app, args)
    assert first.exit_code == 0, first.output
    assert set(statuses(first).values()) == {"ran"} and len(statuses(first)) == len(STAGES)
    assert (out / "report" / "report.html").is_file()
    before = (out / "thrust.json").read_bytes()

    second = runner.invoke(app, args)
    assert second.exit_code == 0, second.output
    assert set(statuses(second).values()) == {"skipped"}
    assert (out / "thrust.json").read_bytes() == before

    # A changed climb table reruns what read it and everything downstream. Without
    # roc_ft_min the joint identification refuses it: one line naming table and column.
    assert "warning" not in first.stderr
    climb = tmp_path / "case" / "climb.csv"
    cols = scaffold.template_columns("climb")
    write_csv(TABLES["climb"], climb, tuple(c for c in cols if c != "roc_ft_min"))
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2, refused.output
    assert (f"{climb} (data.climb of {case}): method improved fits the table's rates: add "
            "a roc_ft_min column" in plain(refused.stderr)), refused.stderr
    assert "Traceback" not in refused.output
    s = statuses(refused)
    assert s["fit-thrust"] == "skipped" and s["fit-altitude"] == "ran", s
    # The table back: fit-altitude and fit-velocity rerun on it (they ran on the other
    # one), derive-drag and what follows rerun; fit-thrust never read the climb table.
    write_csv(TABLES["climb"], climb, cols)
    third = runner.invoke(app, args)
    assert third.exit_code == 0, third.output
    s = statuses(third)
    assert s["fit-thrust"] == "skipped" and (out / "thrust.json").read_bytes() == before
    assert all(s[n] == "ran" for n in ("fit-altitude", "fit-velocity", "derive-drag",
                                       "fit-drag", "predict-climb", "predict-descent")), s
    # An edited artefact is not up to date: its stage reruns (the same record as the
    # stages' refusal of it as an input).
    (out / "thrust.json").write_bytes(before + b" ")
    fourth = runner.invoke(app, args)
    assert statuses(fourth)["fit-thrust"] == "ran", fourth.stderr

    # Other GA settings rerun the GA stages (through the library: no report needed).
    loaded = load_case(case)
    rows = run.run_method(loaded, out, loaded.ga_settings(seed=7), allow_dropped=True)
    assert {r["stage"]: r["status"] for r in rows}["fit-thrust"] == "ran"
    assert rows[0]["reason"] == "method, GA settings or apm changed"


@pytest.mark.slow
def test_template_defaults_derive_drag_without_table_rates(tmp_path):
    """The template as ``apm init`` writes it (the fast GA profile, the default [-1, 1]
    bounds: no models section) and a climb table without roc_ft_min, by the paper method
    (improved needs the rates): the altitude GA reaches the least-squares optimum, so
    derive-drag, from its derivative, keeps the climb (~20 s)."""
    case = filled_case(tmp_path / "case", training=False)
    doc = yaml.safe_load(case.read_text())
    del doc["models"]
    case.write_text(yaml.safe_dump(doc, sort_keys=False))
    assert doc["ga"]["profile"] == "fast"
    cols = tuple(c for c in scaffold.template_columns("climb") if c != "roc_ft_min")
    write_csv(TABLES["climb"], tmp_path / "case" / "climb.csv", cols)
    out = tmp_path / "out"
    result = runner.invoke(app, ["run", "--config", str(case), "--out", str(out), "--method",
                                 "paper", "-q"])
    assert result.exit_code == 0, result.output
    out = out / "paper"
    assert art.read_json(out / "altitude_climb.json")["solver"]["gap"] <= 1e-6
    _, meta = art.read_parquet(out / "drag_points.parquet")
    assert len(meta["dropped"]) <= 0.05 * meta["points_total"], meta["dropped"][:3]
    assert not any("points dropped" in w for w in meta["warnings"])


@pytest.mark.slow
def test_installed_package_runs_a_case_outside_the_repo(tmp_path):
    """pip install (not editable) into a fresh venv, then `apm run` on a CSV case in a
    temp folder, the GA profile and Table 2 taken from the installed package."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet"]
    subprocess.run([*pip, str(ROOT)], check=True, cwd=tmp_path)
    case = filled_case(tmp_path / "case", profile="fast")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    apm = str(venv / "bin" / "apm")
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import apm_cli; print(apm_cli.__file__)"],
                           capture_output=True, text=True, check=True, cwd=tmp_path, env=env)
    assert str(venv) in where.stdout  # the installed copy, not the repo's
    run = subprocess.run([apm, "run", "--config", str(case), "--method", "improved", "-q"],
                         capture_output=True, text=True, cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    report = tmp_path / "build" / "my-b737" / "report" / "report.html"
    assert report.is_file()
    check = subprocess.run([apm, "report", "--config", str(case), "--check-table2"],
                           capture_output=True, text=True, cwd=tmp_path, env=env)
    assert check.returncode == 0, check.stderr
    assert "Table 2 check (improved method): every row within 1 x" in check.stderr


def test_run_stages_stops_after_until_and_refuses_an_unknown_stage(tmp_path):
    from conftest import CONFIG

    from apm_cli.config import load_case

    case = load_case(CONFIG)
    with pytest.raises(ValueError, match="not a stage"):
        run.run_stages(case, tmp_path, until="fit-everything")
    done = run.run_stages(case, tmp_path, until="fit-thrust")
    assert list(done) == ["fit-thrust"] and (tmp_path / "thrust.json").is_file()
    assert not (tmp_path / "altitude_climb.json").exists()


@pytest.mark.parametrize("name", ["my case", "_x", "-x", ".hidden", "a/b", ""])
def test_init_refuses_a_name_the_case_file_would_refuse(tmp_path, name):
    from apm_cli.config import CASE_NAME
    from apm_cli.errors import InputError

    assert not CASE_NAME.fullmatch(name)
    with pytest.raises(InputError, match="plain name"):
        scaffold.init_case(name, tmp_path)
    assert not any(tmp_path.iterdir())


def test_init_accepts_what_the_case_file_accepts(tmp_path):
    paths = scaffold.init_case("b737.v2_x-1", tmp_path)
    assert paths[0].name == "b737.v2_x-1.yaml"
