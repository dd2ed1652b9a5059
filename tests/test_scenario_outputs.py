"""Scenario outputs are one committed set with lineage (issue 24.4): a run that fails
leaves the previous set, a phase without scenarios changes nothing, a rerun of one phase
replaces its files and keeps the other's, and scenario results copied from another build
are left out of the report with the reason."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import scenarios as sc
from apm_cli.cli import app
from apm_cli.errors import ApmError, ConfigError, InputError
from apm_cli.report import offtable
from apm_cli.report._io import Run

SCHEDULE = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280, "mach": 0.74}


def item(name, phase="climb", **extra):
    levels = ({"from": 10000, "to": 30000, "step": 2000} if phase == "climb" else
              {"from": 30000, "to": 10000, "step": 2000})
    return {"name": name, "phase": phase, "schedule": dict(SCHEDULE),
            "start": {"weights_kg": [50000.0]}, "levels_ft": levels, **extra}


def write(path: Path, items) -> Path:
    path.write_text(yaml.safe_dump({"scenarios": items}, sort_keys=False))
    return path


@pytest.fixture
def build(improved, tmp_path):
    """A copy of the improved build with both phases' scenarios committed."""
    out = tmp_path / "out"
    shutil.copytree(improved.out, out, ignore=shutil.ignore_patterns("scenarios", "report"))
    f = write(tmp_path / "both.yaml", [item("c1"), item("c2"), item("d1", "descent")])
    sc.run(improved.case, out, f, "climb")
    sc.run(improved.case, out, f, "descent")
    return improved.case, out


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_the_committed_set_lists_both_phases(build):
    case, out = build
    summary = sc.committed_summary(out)
    assert [(e["scenario"], e["phase"]) for e in summary["scenarios"]] == [
        ("c1", "climb"), ("c2", "climb"), ("d1", "descent")]
    manifest = art.read_manifest(out / "scenarios", sc.STAGE)
    assert set(manifest["files"]) == {"summary.json", *(f"{n}.{x}" for n in ("c1", "c2", "d1")
                                                         for x in ("parquet", "csv"))}
    assert set(manifest["build"]) == {"climb", "descent"}


def test_a_too_long_name_is_refused_before_anything_is_written(build, tmp_path):
    case, out = build
    before = snapshot(out / "scenarios")
    f = write(tmp_path / "long.yaml", [item("c1"), item("x" * 300)])
    with pytest.raises(ConfigError, match=r"#2: name: must be a file-name-safe word of at most 64"):
        sc.run(case, out, f, "climb")
    res = CliRunner().invoke(app, ["predict-climb", "--config", str(case.path), "--out",
                                   str(out), "--scenario", str(f), "--quiet"])
    assert res.exit_code == 2
    assert snapshot(out / "scenarios") == before


def test_a_newline_in_a_name_is_refused(tmp_path):
    f = write(tmp_path / "nl.yaml", [item("abc\n")])
    with pytest.raises(ConfigError) as err:
        sc.load_scenarios(f)
    assert "file-name-safe" in str(err.value) and "\n" not in str(err.value).split(":")[1]


def test_a_phase_without_scenarios_changes_nothing(build, tmp_path):
    case, out = build
    before = snapshot(out / "scenarios")
    f = write(tmp_path / "climb-only.yaml", [item("c9")])
    res = CliRunner().invoke(app, ["predict-descent", "--config", str(case.path), "--out",
                                   str(out), "--scenario", str(f), "--quiet"])
    assert res.exit_code == 2
    assert "no descent scenarios" in res.output
    assert snapshot(out / "scenarios") == before


def test_a_run_that_fails_midway_leaves_the_previous_set(build, tmp_path, monkeypatch):
    case, out = build
    before = snapshot(out / "scenarios")
    real = art.write_parquet
    calls = []

    def failing(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(36, "File name too long")
        return real(path, *args, **kwargs)

    monkeypatch.setattr(art, "write_parquet", failing)
    f = write(tmp_path / "new.yaml", [item("n1"), item("n2")])
    with pytest.raises(OSError):
        sc.run(case, out, f, "climb")
    assert snapshot(out / "scenarios") == before
    assert not [p for p in (out / "scenarios").iterdir() if p.name.startswith(".apm-")]


def test_a_rerun_of_one_phase_replaces_its_files_and_keeps_the_others(build, tmp_path):
    case, out = build
    d1 = (out / "scenarios" / "d1.parquet").read_bytes()
    sc.run(case, out, write(tmp_path / "c3.yaml", [item("c3")]), "climb")
    names = sorted(p.name for p in (out / "scenarios").iterdir() if p.is_file())
    assert names == ["c3.csv", "c3.parquet", "d1.csv", "d1.parquet", "summary.json"]
    assert (out / "scenarios" / "d1.parquet").read_bytes() == d1
    assert [e["scenario"] for e in sc.committed_summary(out)["scenarios"]] == ["d1", "c3"]


def test_scenarios_from_another_build_are_left_out_of_the_report(build, tmp_path):
    case, out = build
    other = tmp_path / "other"
    shutil.copytree(out, other)
    drag = art.read_json(other / "drag.json")
    drag["note"] = "another build"
    art.write_json(other / "drag.json", drag)  # not the drag.json the scenarios flew
    with pytest.raises(InputError, match=r"climb scenarios made from other build artefacts "
                                         r"than those in .*other \(drag.json\)"):
        sc.committed_summary(other)
    found, notes = offtable.summaries([Run(other, "improved")])
    assert found == [] and "left out" in notes[0]
    found, notes = offtable.summaries([Run(out, "improved")])
    assert len(found) == 1 and notes == []
    (out / "scenarios" / "c1.parquet").write_bytes(b"not the file")
    with pytest.raises(ApmError, match="c1.parquet: differs"):
        sc.committed_summary(out)


def test_a_ragged_climb_reference_takes_each_weight_to_its_own_top(build, tmp_path):
    """A manual's climb table whose heavy weights stop lower (issue 23.11): each weight is
    compared up to its own top, with the numbers of the full table there."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    case, out = build
    full = art.read_table(case.data.climb, "climb")
    heavy = full["weight_kg"] >= 60000.0
    cut = ~(heavy & (full["altitude_ft"] > 30000.0))
    ragged = tmp_path / "ragged.parquet"
    pq.write_table(pa.table({k: v[cut] for k, v in full.items()}), ragged)
    shutil.copy(case.data.climb, tmp_path / "full.parquet")
    items = [{**item(name), "levels_ft": {"from": 10000, "to": 36000, "step": 1000},
              "reference": str(tmp_path / ref)} for name, ref in
             (("ragged", "ragged.parquet"), ("full", "full.parquet"))]
    for i in items:
        i.pop("start")
    summary = sc.run(case, out, write(tmp_path / "r.yaml", items), "climb")
    assert summary["failures"] == []
    a, _ = art.read_parquet(out / "scenarios" / "ragged.parquet")
    b, _ = art.read_parquet(out / "scenarios" / "full.parquet")
    tops = {w: a["altitude_ft"][a["weight_kg"] == w].max() for w in np.unique(a["weight_kg"])}
    assert sorted(set(tops.values())) == [30000.0, 36000.0]
    assert sum(t == 30000.0 for t in tops.values()) == int(np.unique(full["weight_kg"][heavy]).size)
    mine = np.isin(b["altitude_ft"], a["altitude_ft"]) & (
        (b["altitude_ft"] <= 30000.0) | np.isin(b["weight_kg"], [w for w, t in tops.items()
                                                                 if t == 36000.0]))
    assert mine.sum() == a["altitude_ft"].size
    for col in ("time_pred_min", "time_min", "error_pct"):
        np.testing.assert_allclose(a[col], b[col][mine], rtol=1e-12, atol=1e-12, err_msg=col)


def test_the_csv_holds_the_parquet_columns_and_the_summary_the_last_levels(build):
    import numpy as np

    case, out = build
    cols, _ = art.read_parquet(out / "scenarios" / "c1.parquet")
    lines = (out / "scenarios" / "c1.csv").read_text().splitlines()
    assert lines[0].split(",") == list(cols)
    data = np.array([[float(x) if x else np.nan for x in ln.split(",")] for ln in lines[1:]])
    for j, name in enumerate(cols):
        np.testing.assert_array_equal(data[:, j], cols[name], err_msg=name)
    (entry,) = [e for e in sc.committed_summary(out)["scenarios"] if e["scenario"] == "c1"]
    (last,) = entry["last_level"]
    assert last["altitude_ft"] == 30000.0
    assert last["time_pred_min"] == cols["time_pred_min"][-1]
    assert last["fuel_pred_kg"] == cols["fuel_pred_kg"][-1] > 0
