"""Descent tables of several weights (issue 23): one table, each weight one descent from
its top down, accepted under data.training (the identification as if the descents were
listed one by one) and as a scenario reference (each start mass against its own
descent); refused as data.descent with one line; each descent validated on its own."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import case_dict, write_case
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import identify as idf
from apm_cli import plausibility
from apm_cli import scenarios as sc
from apm_cli.cli import app
from apm_cli.config import TrainingTable
from apm_cli.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "datasets" / "b737-400"
HEAVY = DATA / "descent-290kcas_m070.parquet"  # 50,000 kg at the top
LIGHT = DATA / "descent-290kcas_m070-45000kg.parquet"
M070 = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 290, "mach": 0.70}


def concat(path: Path, *tables, edit=None) -> Path:
    cols = [pq.read_table(t).to_pydict() for t in tables]
    joined = {k: sum((c[k] for c in cols), []) for k in cols[0]}
    if edit is not None:
        edit(joined)
    pq.write_table(pa.table(joined), path)
    return path


def test_the_table_reads_as_its_descents_each_bit_for_bit(tmp_path):
    both = art.read_table(concat(tmp_path / "m.parquet", HEAVY, LIGHT), "descent")
    parts = art.descents(both)
    assert [p["weight_kg"].max() for p in parts] == [45000.0, 50000.0]  # lightest first
    for part, single in zip(parts, (LIGHT, HEAVY), strict=True):
        one = art.read_table(single, "descent")
        assert part.keys() == one.keys()
        for k in one:
            np.testing.assert_array_equal(part[k], one[k], err_msg=k)
    assert len(art.descents(art.read_table(HEAVY, "descent"))) == 1

    def shuffled(c):  # the rows in any order: altitude first, as a manual's page may be
        order = np.lexsort((c["weight_kg"], c["altitude_ft"]))
        for k in c:
            c[k] = [c[k][i] for i in order]
    again = art.read_table(concat(tmp_path / "s.parquet", HEAVY, LIGHT, edit=shuffled),
                           "descent")
    for k in both:
        np.testing.assert_array_equal(again[k], both[k], err_msg=k)

    def constant(c):  # each descent's weight on every row (the manual's form)
        c["weight_kg"] = [50000.0] * 28 + [45000.0] * 28
    parts = art.descents(art.read_table(concat(tmp_path / "c.parquet", HEAVY, LIGHT,
                                               edit=constant), "descent"))
    assert [np.unique(p["weight_kg"]).tolist() for p in parts] == [[45000.0], [50000.0]]
    np.testing.assert_array_equal(parts[0]["time_min"], art.read_table(LIGHT, "descent")[
        "time_min"])


def _bad_time(c):  # the second descent's 15,000 ft row no later than its 13,000 ft row
    c["time_min"][28 + 5] = c["time_min"][28 + 3]


def _overlapping(c):  # the second descent's masses inside the first's range
    c["weight_kg"][28:] = [w + 80.0 for w in c["weight_kg"][:28]]


def _one_weight(c):  # two descents (two speeds) at the same weight
    c["weight_kg"] = [50000.0] * 56


@pytest.mark.parametrize(("edit", "words"), [
    (_bad_time, ["column 'time_min', row 34", "in the descent from 45000 kg",
                 "must increase strictly with altitude"]),
    (_overlapping, ["column 'weight_kg': altitude 10000 ft is in 2 rows, but by weight the "
                    "rows make", "each descent's weight_kg sets it apart"]),
    (_one_weight, ["row 29: duplicate of row 1 (weight_kg 50000, altitude_ft 10000)",
                   "(two descents at one weight? give each its own table)"]),
], ids=["time-not-increasing-in-one-descent", "weights-do-not-tell-the-descents-apart",
        "two-descents-at-one-weight"])
def test_each_descent_is_checked_on_its_own(tmp_path, edit, words):
    with pytest.raises(InputError) as e:
        art.read_table(concat(tmp_path / "m.parquet", HEAVY, LIGHT, edit=edit), "descent")
    for w in words:
        assert w in str(e.value), (w, str(e.value))
    with pytest.raises(InputError, match=r"row 29: duplicate of row 1 \(weight_kg "):
        art.read_table(concat(tmp_path / "d.parquet", HEAVY, HEAVY), "descent")


def test_too_few_rows_in_one_descent_names_it(tmp_path, case):
    def short(c):  # the light descent keeps its 4 lowest rows (10,000 .. 13,000 ft)
        for k in c:
            c[k] = c[k][:28] + c[k][28:32]
    path = concat(tmp_path / "m.parquet", HEAVY, LIGHT, edit=short)
    c = dataclasses.replace(case, data=dataclasses.replace(case.data, training=(
        TrainingTable("descent", path, case.descent_schedule, "data.training[0]"),)))
    with pytest.raises(InputError, match="the descent from 44,891 kg has 4 row"):
        plausibility.check_tables(c, ["training"])


def _training(case, *entries):
    return dataclasses.replace(case, data=dataclasses.replace(case.data, training=tuple(
        TrainingTable("descent", p, s, f"data.training[{i}]")
        for i, (p, s) in enumerate(entries))))


def test_a_training_entry_fits_like_its_descents_listed_one_by_one(tmp_path, case, reference):
    """The bundled case with its two 290 kt / M0.70 descents as one table: the same rows
    in the problem and bit-identical parameters as the two tables listed (lightest
    first); in the case file's order (heavy first) the rows' order moves the optimiser's
    stopping point: 4.3e-10 relative measured, within 1e-8."""
    fast = case.data.training[1].schedule
    own = case.data.training[0]
    multi = _training(case, (own.table, own.schedule),
                      (concat(tmp_path / "m.parquet", HEAVY, LIGHT), fast))
    warnings = plausibility.check_tables(multi, ["training"])
    assert not any("m.parquet" in w for w in warnings)
    listed = _training(case, (own.table, own.schedule), (LIGHT, fast), (HEAVY, fast))
    settings = idf.settings_for(case)
    p_multi = idf.case_problem(multi, reference, settings)
    p_listed = idf.case_problem(listed, reference, settings)
    assert [r.size for r in p_multi.rows] == [r.size for r in p_listed.rows]
    assert [r.key for r in p_multi.rows[2:]] == ["data.training[0]", "data.training[1]",
                                                 "data.training[1]"]
    a, b = idf.fit(p_multi), idf.fit(p_listed)
    np.testing.assert_array_equal(a.theta, b.theta)
    # the case file's descents, in its order (its climbs left out: issue 25's other
    # schedule adds Mach parameters)
    as_case = idf.fit(idf.case_problem(
        _training(case, *((t.table, t.schedule) for t in case.data.training[:3])),
        reference, settings))
    np.testing.assert_allclose(a.theta, as_case.theta, rtol=1e-8, atol=0)


def test_refused_as_data_descent_with_one_line(tmp_path):
    raw = case_dict()
    raw["data"]["descent"] = str(concat(tmp_path / "m.parquet", HEAVY, LIGHT))
    path = write_case(tmp_path, raw)
    result = CliRunner().invoke(app, ["fit-altitude", "--config", str(path), "--out",
                                      str(tmp_path / "out"), "-q"])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    msg = " ".join(lines[0].split())
    for w in ("m.parquet: 2 descents in one table", "45,000, 50,000 kg",
              "split the file, keep one descent under data.descent", "under data.training"):
        assert w in msg, (w, msg)
    assert not (tmp_path / "out" / "altitude_climb.json").exists()


def test_a_scenario_reference_compares_each_weight_with_its_descent(tmp_path_factory,
                                                                   tmp_path):
    from test_pipeline import build

    b = build("improved", tmp_path_factory)
    multi = concat(tmp_path / "m.parquet", HEAVY, LIGHT)
    levels = {"from": 37000, "to": 10000, "step": 1000}

    def item(name, ref, **more):
        return {"name": name, "phase": "descent", "schedule": dict(M070), "levels_ft": dict(levels),
                "reference": str(ref), **more}
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({"scenarios": [
        item("both", multi), item("light", LIGHT), item("heavy", HEAVY)]}, sort_keys=False))
    out = tmp_path / "out"
    shutil.copytree(b.out, out)
    sc.run(b.case, out, f, "descent")
    both, _ = art.read_parquet(out / "scenarios" / "both.parquet")
    assert both["time_min"].size == 2 * 28
    for name, w in (("light", 45000.0), ("heavy", 50000.0)):
        one, _ = art.read_parquet(out / "scenarios" / f"{name}.parquet")
        rows = np.flatnonzero(np.isclose(both["weight_kg"], w, rtol=0, atol=0.5))
        assert rows.size == 28, name
        for col in one:
            np.testing.assert_array_equal(both[col][rows], one[col], err_msg=(name, col))
    f.write_text(yaml.safe_dump({"scenarios": [
        item("odd", multi, start={"altitude_ft": 37000, "weights_kg": [45000, 47000]})]}))
    with pytest.raises(InputError) as e:
        sc.run(b.case, out, f, "descent")
    assert ("scenario odd: start.weights_kg: 47,000.0 kg is not a start mass of the "
            "reference m.parquet (its masses at 37,000 ft: 45,000.0, 50,000.0)") in str(e.value)
