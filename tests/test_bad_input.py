"""Bad input of every kind: exit code 2, one line naming the problem, nothing changed.

Each kind runs one CLI command in-process (Typer's CliRunner) on a copy of the
session's improved build (tests/test_pipeline.py) and checks that it exits 2 with
exactly one line on stderr that names the file, key or row and says what would
be right, that no traceback or "internal error" appears, and that the output
folder is byte-identical afterwards (hidden manifests included). Most kinds fail
before any GA runs. The interruption tests (SIGKILL, SIGTERM, SIGINT during a
fit with two worker processes, in a subprocess of its own session) are slow.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import case_dict
from test_pipeline import build
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli.cli import app
from apm_cli.config import COEFFICIENT_NAMES
from apm_cli.yamlfile import MAX_YAML_BYTES

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SECRET = "sk-SECRET-0123456789abcdef"


# --- helpers -------------------------------------------------------------------------------


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


class Kit:
    """What a kind needs: a temp folder, the build copy, writers of cases and tables."""

    def __init__(self, tmp: Path, out: Path):
        self.tmp, self.out = tmp, out

    def case(self, edit=None, name="case.yaml") -> Path:
        raw = case_dict()
        if edit is not None:
            edit(raw)
        path = self.tmp / name
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        return path

    def text(self, text: str | bytes, name="case.yaml") -> Path:
        path = self.tmp / name
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
        return path

    def yaml_with(self, extra: str, name="case.yaml") -> Path:
        """The real case file's text with ``extra`` appended (raw YAML)."""
        raw = yaml.safe_dump(case_dict(), sort_keys=False)
        return self.text(raw + extra, name)

    def table(self, kind: str, change, suffix=".parquet") -> Path:
        """A modified copy of the case's ``kind`` table; returns a case using it."""
        raw = case_dict()
        cols = pq.read_table(raw["data"][kind]).to_pydict()
        cols = change(cols)
        path = self.tmp / f"{kind}{suffix}"
        if suffix == ".parquet":
            pq.write_table(pa.table(cols), path)
        else:
            names = list(cols)
            lines = [",".join(names)] + [",".join(str(c[i]) for c in cols.values())
                                         for i in range(len(cols[names[0]]))]
            path.write_text("\n".join(lines) + "\n")
        return self.case(lambda r: r["data"].__setitem__(kind, str(path)))

    def data_file(self, kind: str, text: str, suffix: str) -> Path:
        path = self.tmp / f"{kind}{suffix}"
        path.write_text(text)
        return self.case(lambda r: r["data"].__setitem__(kind, str(path)))

    def profile(self, text: str | bytes) -> Path:
        return self.text(text, "profile.yaml")

    def edit_json(self, name: str, change) -> None:
        path = self.out / name
        rec = json.loads(path.read_text())
        rec = change(rec)
        path.write_text(json.dumps(rec))


def scaled(column: str, factor: float):
    def change(cols):
        cols[column] = [x * factor for x in cols[column]]
        return cols
    return change


def first_rows(n: int):
    return lambda cols: {k: v[:n] for k, v in cols.items()}


def one_weight(cols):
    keep = [w == cols["weight_kg"][0] for w in cols["weight_kg"]]
    return {k: [x for x, y in zip(v, keep, strict=True) if y] for k, v in cols.items()}


def dropped(*columns):
    return lambda cols: {k: v for k, v in cols.items() if k not in columns}


def set_(path: str, value):
    def edit(raw):
        *parents, last = path.split(".")
        d = raw
        for p in parents:
            d = d.setdefault(p, {})
        d[last] = value
    return edit


def delete(path: str):
    def edit(raw):
        *parents, last = path.split(".")
        d = raw
        for p in parents:
            d = d[p]
        del d[last]
    return edit


def coefficient(value):
    def change(rec):
        rec["bands"][0]["coefficients"]["a1"] = value
        return rec
    return change


BILLION_LAUGHS = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
    for p, c in zip("abcdefgh", "bcdefghi", strict=True))


# --- the kinds: (id, stage, arguments from the kit, words the message must contain) ---------
# ``{out}`` and ``{tmp}`` in the words stand for the build copy and the temp folder.

KINDS = [
    # The case file as YAML
    ("yaml-not-utf8", "fit-thrust", lambda k: ["--config", k.text(b"case: b\xe9\n")],
     ["case.yaml", "not UTF-8", "save the config file as UTF-8"]),
    ("yaml-latin1-comment", "derive-drag",
     lambda k: ["--config", k.text(yaml.safe_dump(case_dict()).encode() + b"# caf\xe9\n")],
     ["case.yaml", "not UTF-8"]),
    ("yaml-alias", "fit-thrust", lambda k: ["--config", k.yaml_with("x: *anchor\n")],
     ["case.yaml", "alias", "write the value out"]),
    ("yaml-anchor", "fit-thrust",
     lambda k: ["--config", k.text("case: &n b737\naircraft: {}\n")],
     ["case.yaml", "line 1", "anchor &n is not accepted"]),
    ("yaml-billion-laughs", "fit-thrust", lambda k: ["--config", k.text(BILLION_LAUGHS)],
     ["case.yaml", "anchor &a is not accepted"]),
    ("yaml-merge-key", "fit-thrust",
     lambda k: ["--config", k.text("base: &b {x: 1}\nother:\n  <<: *b\n")],
     ["case.yaml", "anchor &b"]),
    ("yaml-duplicate-top-key", "fit-thrust", lambda k: ["--config", k.yaml_with("case: other\n")],
     ["case.yaml", "duplicate key 'case'", "keep one"]),
    ("yaml-duplicate-nested-key", "fit-thrust",
     lambda k: ["--config", k.text("case: b\naircraft:\n  name: x\n  name: y\n")],
     ["case.yaml", "line 4", "duplicate key 'name' (first at line 3)"]),
    ("yaml-too-large", "fit-thrust",
     lambda k: ["--config", k.text("# " + "x" * MAX_YAML_BYTES + "\n")],
     ["case.yaml", "larger than 1024 KiB"]),
    ("yaml-syntax", "fit-thrust", lambda k: ["--config", k.text("case: [b737\naircraft: 1\n")],
     ["case.yaml", "not valid YAML", "line 2"]),
    ("yaml-deep-nesting", "fit-thrust",
     lambda k: ["--config", k.text("a: " + "[" * 200 + "]" * 200 + "\n")],
     ["case.yaml", "nested more than 32 levels"]),
    ("yaml-python-tag", "fit-thrust",
     lambda k: ["--config", k.text("case: !!python/object/apply:os.system ['true']\n")],
     ["case.yaml", "not valid YAML"]),
    ("yaml-top-level-list", "fit-thrust", lambda k: ["--config", k.text("- 1\n- 2\n")],
     ["case.yaml", "(top level): must be a mapping, got list"]),
    ("config-missing", "fit-thrust", lambda k: ["--config", k.tmp / "nope.yaml"],
     ["nope.yaml", "config file not found"]),
    # The case file's content
    ("case-dotdot", "fit-thrust", lambda k: ["--config", k.case(set_("case", ".."))],
     ["case.yaml: case: must be a plain name", "build folder"]),
    ("case-slash", "fit-thrust", lambda k: ["--config", k.case(set_("case", "a/b"))],
     ["case.yaml: case: must be a plain name"]),
    ("case-empty", "fit-thrust", lambda k: ["--config", k.case(set_("case", ""))],
     ["case.yaml: case: must be a plain name"]),
    ("unknown-top-key", "fit-thrust", lambda k: ["--config", k.case(set_("colour", "red"))],
     ["case.yaml: colour: unknown key"]),
    ("missing-section", "fit-thrust", lambda k: ["--config", k.case(delete("aircraft"))],
     ["case.yaml: aircraft: missing required key"]),
    ("wing-area-negative", "fit-thrust",
     lambda k: ["--config", k.case(set_("aircraft.wing_area_m2", -3))],
     ["aircraft.wing_area_m2: must be > 0, got -3"]),
    ("wing-area-string", "fit-thrust",
     lambda k: ["--config", k.case(set_("aircraft.wing_area_m2", "big"))],
     ["aircraft.wing_area_m2: must be float"]),
    ("wing-area-null", "fit-thrust",
     lambda k: ["--config", k.case(set_("aircraft.wing_area_m2", None))],
     ["aircraft.wing_area_m2: must be float", "empty (~)"]),
    ("max-climb-scaling-without-its-thrust", "fit-thrust",
     lambda k: ["--config", k.case(set_("engines.scaling", "max_climb"))],
     ["engines.max_climb_thrust_lbf: required when engines.scaling is 'max_climb'"]),
    ("mzfw-above-mtow", "fit-thrust",
     lambda k: ["--config", k.case(set_("aircraft.mzfw_kg", 90000))],
     ["aircraft.mzfw_kg: must be < aircraft.mtow_kg"]),
    ("unknown-coefficient-bound", "fit-thrust",
     lambda k: ["--config", k.case(set_("models.thrust.coefficient_bounds.zz9", [-2, 2]))],
     ["models.thrust.coefficient_bounds.zz9: not a coefficient"]),
    ("misspelt-coefficient-bound", "fit-altitude",
     lambda k: ["--config", k.case(set_("models.altitude_climb.coefficient_bounds.c99x", [-1, 1]))],
     ["models.altitude_climb.coefficient_bounds.c99x: not a coefficient"]),
    ("bounds-reversed", "fit-thrust",
     lambda k: ["--config", k.case(set_("models.thrust.coefficient_bounds.b2", [2, -2]))],
     ["models.thrust.coefficient_bounds.b2: low must be < high"]),
    ("unknown-model", "fit-thrust", lambda k: ["--config", k.case(set_("models.wings", {}))],
     ["models.wings: unknown key"]),
    ("method-unknown", "fit-thrust", lambda k: ["--config", k.case(set_("method", "magic"))],
     ["method: must be one of paper, improved"]),
    ("method-option-unknown", "fit-thrust", lambda k: ["--config", k.case(), "--method", "x"],
     ["--method: must be one of paper, improved"]),
    ("data-missing", "fit-thrust",
     lambda k: ["--config", k.case(set_("data.climb", "/nonexistent/climb.parquet"))],
     ["data.climb: file not found"]),
    ("data-folder", "fit-altitude",
     lambda k: ((k.tmp / "d.parquet").mkdir(),
                ["--config", k.case(set_("data.climb", str(k.tmp / "d.parquet")))])[1],
     ["d.parquet is not a file"]),
    ("profile-missing", "fit-thrust",
     lambda k: ["--config", k.case(set_("ga.profile", "/nonexistent/ga.yaml"))],
     ["ga.profile: file not found"]),
    ("schedule-mach", "fit-thrust",
     lambda k: ["--config", k.case(set_("schedules.climb.mach", 2.0))],
     ["schedules.climb.mach: must be between 0.1 and 0.95"]),
    ("engine-count-zero", "fit-thrust",
     lambda k: ["--config", k.case(set_("engines.count", 0))],
     ["engines.count: must be between 1 and 8"]),
    ("improved-flag-not-bool", "fit-thrust",
     lambda k: ["--config", k.case(set_("improved.fuel_burn", 9))],
     ["improved.fuel_burn: must be bool"]),
    ("seed-negative", "fit-thrust", lambda k: ["--config", k.case(set_("ga.seed", -1))],
     ["ga.seed: must be >= 0"]),
    # GA profiles
    ("profile-not-utf8", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile(b"population: 10 # \xff\n")],
     ["profile.yaml", "not UTF-8", "GA profile"]),
    ("profile-alias", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("a: &p 10\npopulation: *p\n")],
     ["profile.yaml", "anchor &p is not accepted"]),
    ("profile-duplicate", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("runs: 2\nruns: 3\n")],
     ["profile.yaml", "duplicate key 'runs'"]),
    ("profile-unknown-key", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("popsize: 10\n")],
     ["profile.yaml: popsize: unknown key"]),
    ("profile-population-huge", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("population: 200000000\n")],
     ["population 200000000 needs about", "GiB", "lower `population`"]),
    ("profile-population-negative", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("population: -5\n")],
     ["profile.yaml: population: must be >= 2"]),
    ("profile-list", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.profile("- 1\n")],
     ["profile.yaml: must be a mapping of GA settings"]),
    ("profile-missing-option", "fit-thrust",
     lambda k: ["--config", k.case(), "--profile", k.tmp / "none.yaml"],
     ["none.yaml: GA profile not found"]),
    # Input tables
    ("climb-one-row", "fit-altitude", lambda k: ["--config", k.table("climb", first_rows(1))],
     ["climb.parquet", "a climb table needs at least 2 weights"]),
    ("descent-one-row", "fit-altitude",
     lambda k: ["--config", k.table("descent", first_rows(1))],
     ["descent.parquet", "1 row(s); a descent table needs at least 8 altitudes"]),
    ("descent-three-rows", "predict-descent",
     lambda k: ["--config", k.table("descent", first_rows(3))],
     ["descent.parquet", "3 row(s)"]),
    ("climb-one-weight", "fit-velocity",
     lambda k: ["--config", k.table("climb", one_weight)],
     ["climb.parquet", "1 initial weight(s)"]),
    ("climb-metres-as-feet", "fit-altitude",
     lambda k: ["--config", k.table("climb", scaled("altitude_ft", 0.3048))],
     ["climb.parquet", "column 'altitude_ft'", "altitudes in metres"]),
    ("descent-metres-as-feet", "fit-altitude",
     lambda k: ["--config", k.table("descent", scaled("altitude_ft", 0.3048))],
     ["descent.parquet", "altitudes in metres"]),
    ("climb-metres-paper-no-tas", "fit-altitude",
     lambda k: ["--config", k.table("climb", lambda c: dropped("tas_kt")(
         scaled("altitude_ft", 0.3048)(c))), "--method", "paper"],
     ["climb.parquet", "0.305 x the table's roc_ft_min", "altitudes in metres"]),
    ("thrust-times-1e300", "fit-thrust",
     lambda k: ["--config", k.table("thrust", scaled("thrust_lbf", 1e300))],
     ["thrust.parquet", "column 'thrust_lbf'", "take-off thrust", "lbf per engine"]),
    ("thrust-in-newtons-as-lbf", "fit-thrust",
     lambda k: ["--config", k.table("thrust", scaled("thrust_lbf", 4.448))],
     ["thrust.parquet", "more than 1.5 x the reference engine's take-off thrust"]),
    ("thrust-inf", "fit-thrust",
     lambda k: ["--config", k.table("thrust", lambda c: {**c, "thrust_lbf": [
         float("inf")] + c["thrust_lbf"][1:]})],
     ["thrust.parquet", "column 'thrust_lbf', row 1", "not finite"]),
    ("mach-in-knots", "fit-thrust",
     lambda k: ["--config", k.table("thrust", scaled("mach", 600))],
     ["thrust.parquet", "column 'mach'", "not a Mach number"]),
    ("weights-3x-mtow", "fit-altitude",
     lambda k: ["--config", k.table("climb", scaled("weight_kg", 3 * 68038 / 62500))],
     ["climb.parquet", "column 'weight_kg'", "aircraft.mtow_kg"]),
    ("weights-0.2x-mzfw", "derive-drag",
     lambda k: ["--config", k.table("climb", scaled("weight_kg", 0.2 * 53070 / 62500))],
     ["climb.parquet", "column 'weight_kg'", "aircraft.mzfw_kg"]),
    ("weights-in-lb-as-kg", "predict-climb",
     lambda k: ["--config", k.table("climb", scaled("weight_kg", 2.20462))],
     ["climb.parquet", "column 'weight_kg'", "outside what a Boeing 737-400 can weigh"]),
    ("descent-weight-3x-mtow", "fit-altitude",
     lambda k: ["--config", k.table("descent", scaled("weight_kg", 4.0))],
     ["descent.parquet", "descent weight"]),
    ("csv-secret-header", "fit-altitude",
     lambda k: ["--config", k.data_file("climb", f"api_key={SECRET}\n1\n", ".csv")],
     ["climb.csv", "missing required columns", "1 other field(s) not shown"]),
    ("csv-secret-line", "fit-altitude",
     lambda k: ["--config", k.data_file(
         "climb", f"weight_kg,altitude_ft,time_min\n1,2,3\n{SECRET}\n", ".csv")],
     ["climb.csv", "not a readable CSV file", "got 1"]),
    ("csv-secret-cell", "fit-altitude",
     lambda k: ["--config", k.data_file(
         "climb", f"weight_kg,altitude_ft,time_min\n50000,10000,x{SECRET}\n", ".csv")],
     ["climb.csv", "column 'time_min', row 1: non-numeric value"]),
    ("table-missing-column", "fit-altitude",
     lambda k: ["--config", k.table("climb", dropped("time_min"))],
     ["climb.parquet", "missing required column 'time_min'"]),
    ("table-wrong-suffix", "fit-altitude",
     lambda k: ["--config", k.data_file("climb", "a,b\n", ".txt")],
     ["climb.txt", "unsupported file type '.txt'"]),
    ("table-not-parquet", "fit-thrust",
     lambda k: ["--config", k.data_file("thrust", "not parquet", ".parquet")],
     ["thrust.parquet", "not a readable Parquet file"]),
    ("table-duplicate-rows", "fit-altitude",
     lambda k: ["--config", k.table("climb", lambda c: {n: v + v[:1] for n, v in c.items()})],
     ["climb.parquet", "duplicate of row 1"]),
    ("table-time-negative", "fit-altitude",
     lambda k: ["--config", k.table("climb", lambda c: {**c, "time_min": [
         -x for x in c["time_min"]]})],
     ["climb.parquet", "column 'time_min'", "negative value"]),
    ("table-unknown-unit", "fit-altitude",
     lambda k: ["--config", k.table("climb", lambda c: {
         ("altitude_furlong" if n == "altitude_ft" else n): v for n, v in c.items()})],
     ["climb.parquet", "unknown unit 'furlong'"]),
    # Artefacts of the build folder
    ("artefact-missing", "derive-drag",
     lambda k: (os.unlink(k.out / "thrust.json"), ["--config", k.case()])[1],
     ["thrust.json not found", "apm fit-thrust"]),
    ("artefact-not-json", "derive-drag",
     lambda k: ((k.out / "thrust.json").write_text("{oops"), ["--config", k.case()])[1],
     ["thrust.json", "differs from the file `apm fit-thrust` last wrote"]),
    ("artefact-not-json-forced", "derive-drag",
     lambda k: ((k.out / "thrust.json").write_text("{oops"),
                ["--config", k.case(), "--force"])[1],
     ["thrust.json: not valid JSON", "rerun `apm fit-thrust`"]),
    ("artefact-coefficient-string", "derive-drag",
     lambda k: (k.edit_json("thrust.json", coefficient("big")), ["--config", k.case()])[1],
     ["thrust.json", "differs from the file", "--force"]),
    ("artefact-coefficient-string-forced", "derive-drag",
     lambda k: (k.edit_json("thrust.json", coefficient("big")),
                ["--config", k.case(), "--force"])[1],
     ["thrust.json: bands[0].coefficients.a1: must be a finite number, got 'big'"]),
    ("artefact-coefficient-null-forced", "derive-drag",
     lambda k: (k.edit_json("thrust.json", coefficient(None)),
                ["--config", k.case(), "--force"])[1],
     ["thrust.json: bands[0].coefficients.a1: must be a finite number, got 'None'"]),
    ("artefact-key-deleted-forced", "derive-drag",
     lambda k: (k.edit_json("altitude_climb.json", lambda r: {x: v for x, v in r.items()
                                                              if x != "valid"}),
                ["--config", k.case(), "--force"])[1],
     ["altitude_climb.json: not a fit-altitude artefact this version can read",
      "missing key 'valid'", "rerun"]),
    ("artefact-list-forced", "predict-climb",
     lambda k: (k.edit_json("drag.json", lambda r: [r]), ["--config", k.case(), "--force"])[1],
     ["drag.json: expected a JSON object"]),
    ("artefact-polar-missing-forced", "predict-climb",
     lambda k: (k.edit_json("drag.json", lambda r: {**r, "polars": {}}),
                ["--config", k.case(), "--force"])[1],
     ["--polar physical: not a polar of", "drag.json"]),
    ("polar-option-unknown", "predict-climb", lambda k: ["--config", k.case(), "--polar", "x"],
     ["--polar: must be one of ccdrdp, scdp, ccdp, physical, got 'x'"]),
    ("polar-not-in-this-build", "predict-climb",
     lambda k: (k.edit_json("drag.json", lambda r: {**r, "polars": {
         n: v for n, v in r["polars"].items() if n != "physical"}}),
                ["--config", k.case(), "--polar", "physical", "--force"])[1],
     ["--polar physical: not a polar of", "it has ccdp, ccdrdp"]),
    ("case-edited-after-fit", "predict-climb",
     lambda k: ["--config", k.case(set_("aircraft.wing_area_m2", 120.0))],
     # the first artefact predict-climb reads that the airframe made: the identification
     ["identification.json: made from other case content", "config section aircraft changed",
      "rerun `apm derive-drag`", "--force"]),
    ("engines-edited-after-fit", "derive-drag",
     lambda k: ["--config", k.case(set_("engines.takeoff_thrust_lbf", 25000))],
     ["thrust.json: made from other case content", "config section engines"]),
    ("table-edited-after-fit", "predict-climb",
     lambda k: ["--config", k.table("climb", lambda c: {**c, "time_min": [
         x * 1.01 for x in c["time_min"]]})],
     ["made from other case content", "the data.climb table changed"]),
    ("method-switched", "derive-drag", lambda k: ["--config", k.case(), "--method", "paper"],
     ["thrust.json: made from other case content", "method 'improved' (now 'paper')"]),
    ("case-renamed", "predict-climb", lambda k: ["--config", k.case(set_("case", "other"))],
     ["made from other case content", "case 'b737-400' (now 'other')"]),
    ("artefact-copied-in", "fit-drag",
     lambda k: (shutil.copy(k.out / "drag_points.parquet", k.tmp / "x.parquet"),
                art.write_parquet(k.out / "drag_points.parquet", {"cl": np.ones(3)}),
                ["--config", k.case()])[2],
     ["drag_points.parquet: differs from the file `apm derive-drag` last wrote"]),
    ("manifests-deleted", "predict-climb",
     lambda k: (shutil.rmtree(k.out / ".apm"), ["--config", k.case()])[1],
     ["velocity_climb.json: not listed in any stage manifest", "apm fit-velocity"]),
    ("upstream-refit", "fit-drag",
     lambda k: (_refit_thrust(k), ["--config", k.case()])[1],
     ["drag_points.parquet: made from an earlier thrust.json", "rerun `apm derive-drag`"]),
    ("out-under-a-file", "predict-climb",
     lambda k: ["--config", k.case(), "--out", (k.out / "drag.json" / "sub")],
     ["--out", "drag.json is a file, not a folder"]),
]


def _refit_thrust(kit: Kit) -> None:
    """A new thrust.json (another seed) after derive-drag: the derived points are stale."""
    result = CliRunner().invoke(app, ["fit-thrust", "--config", str(kit.case(name="seed.yaml")),
                                      "--out", str(kit.out), "-q", "--seed", "7"])
    assert result.exit_code == 0, result.output


@pytest.fixture(scope="module")
def prebuilt(tmp_path_factory) -> Path:
    return build("improved", tmp_path_factory).out


# Kinds whose set-up changes the build folder get a copy of their own; the others share
# one (each still checks that the folder is byte-identical after its own command).
CHANGES_THE_FOLDER = ("artefact-", "manifests-", "upstream-")


@pytest.fixture(scope="module")
def shared_out(prebuilt, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("shared") / "out"
    shutil.copytree(prebuilt, out)
    return out


@pytest.mark.parametrize(("kind", "stage", "make", "words"), KINDS, ids=[k[0] for k in KINDS])
def test_bad_input_exits_2_with_one_line_and_changes_nothing(prebuilt, shared_out, tmp_path,
                                                             kind, stage, make, words):
    if kind.startswith(CHANGES_THE_FOLDER):
        out = tmp_path / "out"
        shutil.copytree(prebuilt, out)
    else:
        out = shared_out
    kit = Kit(tmp_path, out)
    args = [str(a) for a in make(kit)]
    if "--out" not in args:
        args += ["--out", str(out)]
    before = snapshot(out)
    result = CliRunner().invoke(app, [stage, *args, "-q"])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert len(lines) == 1, result.stderr
    message = lines[0]
    assert "Traceback" not in result.output and "internal error" not in message
    assert len(message) < 600, message
    for word in words:
        assert word in message, (word, message)
    assert SECRET not in result.output
    assert snapshot(out) == before


def test_at_least_60_kinds():
    assert len(KINDS) >= 60 and len({k[0] for k in KINDS}) == len(KINDS)


def test_the_coefficient_name_patterns_cover_every_model_form():
    """The names config.py accepts in coefficient_bounds are the models' own."""
    from apm_cli.models import altitude, drag, thrust

    forms = {
        "thrust": thrust.NAMES + thrust.thrust_names((3, 2)),
        "altitude_climb": altitude.CLIMB_NAMES + altitude._piecewise_names(4, 2, 2),
        "altitude_descent": altitude.DESCENT_NAMES + altitude._piecewise_names(4, 2, 0),
        "velocity_climb": ["a10", "b10"],
        "velocity_descent": ["a12", "b12"],
        "drag": drag.CCDRDP_NAMES + drag.CCDP_NAMES + drag.SCDP_NAMES,
        "throttle": ["p0", "p1"],
    }
    for model, names in forms.items():
        for name in names:
            assert re.fullmatch(COEFFICIENT_NAMES[model], name), (model, name)
    # the removed forms' names (polar altitude terms, throttle hinge) are refused
    assert not re.fullmatch(COEFFICIENT_NAMES["drag"], "d1")
    assert not re.fullmatch(COEFFICIENT_NAMES["throttle"], "p2")


def _refused(out: Path, stage: str, *args: str) -> str:
    before = snapshot(out)
    result = CliRunner().invoke(app, [stage, "--out", str(out), "-q", *args])
    assert result.exit_code == 2, result.output
    [line] = result.stderr.strip().splitlines()
    assert snapshot(out) == before
    return line


def test_a_paper_drag_json_with_its_manifest_in_the_improved_folder(prebuilt, tmp_path,
                                                                     tmp_path_factory):
    paper = build("paper", tmp_path_factory).out
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    for name in ("drag.json", ".apm/fit-drag.json"):
        shutil.copy(paper / name, out / name)
    line = _refused(out, "predict-climb", "--config", str(CONFIGS / "b737-400.yaml"))
    assert line.startswith(f"{out / 'drag.json'}: made from other case content")
    assert "method 'paper' (now 'improved')" in line


def test_a320_artefacts_copied_into_a_b737_folder(prebuilt, tmp_path):
    """The copies come with their manifest, so only the lineage tells them apart."""
    from apm_cli import stages
    from apm_cli.config import load_case

    a320 = load_case(CONFIGS / "a320.yaml")
    other = tmp_path / "a320"
    stages.fit_velocity(a320, other, a320.ga_settings())
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    for name in ("velocity_climb.json", ".apm/fit-velocity.json"):
        shutil.copy(other / name, out / name)
    line = _refused(out, "derive-drag", "--config", str(CONFIGS / "b737-400.yaml"))
    assert line.startswith(f"{out / 'velocity_climb.json'}: made from other case content")
    assert "case 'a320' (now 'b737-400')" in line and "the data.climb table" in line


def test_force_uses_a_stale_artefact_and_records_it(prebuilt, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    raw = case_dict()
    raw["aircraft"]["wing_area_m2"] = 92.0
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(raw))
    result = CliRunner().invoke(app, ["predict-climb", "--config", str(case), "--out", str(out),
                                      "-q", "--force"])
    assert result.exit_code == 0, result.output
    assert "--force: used anyway" in result.stderr and "config section aircraft" in result.stderr
    manifest = art.read_manifest(out, "predict-climb")
    assert any("drag.json: made from other case content" in f for f in manifest["forced"])
    assert manifest["lineage"]["aircraft"] != art.read_manifest(out, "fit-drag")["lineage"][
        "aircraft"]


CONSUMERS = {"thrust.json": "derive-drag", "altitude_climb.json": "derive-drag",
             "velocity_climb.json": "derive-drag", "drag.json": "predict-climb",
             "altitude_descent.json": "predict-descent", "velocity_descent.json": "predict-descent"}


# Keys whose damage once gave an internal error, and a few more the models read.
DAMAGED_KEYS = [("altitude_descent.json", "form"), ("altitude_descent.json", "crossover_ft"),
                ("altitude_climb.json", "coefficients"), ("altitude_climb.json", "degrees"),
                ("velocity_climb.json", "schedule"), ("thrust.json", "bands"),
                ("thrust.json", "breaks_ft"), ("drag.json", "polars")]


FULL_SWEEP = bool(os.environ.get("APM_FULL_SWEEP"))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CONSUMERS) if FULL_SWEEP else
                         list(dict.fromkeys(n for n, _ in DAMAGED_KEYS)))
def test_every_top_level_key_of_an_artefact_deleted_or_damaged(prebuilt, tmp_path, name):
    """Under --force (past the lineage check): each key deleted, set to a string, set to
    null. The stage either copes (exit 0) or exits 2 with one line naming the file.
    Every key of every artefact (237 runs, ~3 min) with APM_FULL_SWEEP=1, else the
    keys of DAMAGED_KEYS."""
    record = json.loads((prebuilt / name).read_text())
    keys = list(record) if FULL_SWEEP else [k for n, k in DAMAGED_KEYS if n == name]
    assert set(keys) <= set(record) and keys
    failures = []
    for key in keys:
        for mode, value in (("deleted", None), ("string", "zzz"), ("null", None)):
            out = tmp_path / f"{key}-{mode}"
            shutil.copytree(prebuilt, out)
            damaged = {k: v for k, v in record.items() if not (k == key and mode == "deleted")}
            if mode != "deleted":
                damaged[key] = value
            (out / name).write_text(json.dumps(damaged))
            before = snapshot(out)
            result = CliRunner().invoke(app, [CONSUMERS[name], "--out", str(out), "-q",
                                              "--force"])
            lines = result.stderr.strip().splitlines()
            ok = result.exit_code == 0 or (
                result.exit_code == 2 and len(lines) == 1 and name in lines[0]
                and snapshot(out) == before)
            if not ok:
                failures.append((key, mode, result.exit_code, result.stderr[-200:]))
            shutil.rmtree(out)
    assert failures == []


# --- all-or-nothing outputs ------------------------------------------------------------------


def test_a_failed_stage_leaves_the_previous_set_and_no_staging(prebuilt, tmp_path, monkeypatch):
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    before = snapshot(out)
    real = art.write_parquet

    def fail_on_second(path, *a, **k):  # thrust.json is staged, then the residuals fail
        if Path(path).name == "thrust_residuals.parquet":
            raise OSError(28, "No space left on device")
        return real(path, *a, **k)

    monkeypatch.setattr(art, "write_parquet", fail_on_second)
    result = CliRunner().invoke(app, ["fit-thrust", "--config", str(CONFIGS / "b737-400.yaml"),
                                      "--out", str(out), "-q"])
    assert result.exit_code == 1 and "No space left on device" in result.stderr
    assert snapshot(out) == before


def test_a_read_only_output_folder_is_named_and_not_hidden_by_the_clean_up(tmp_path,
                                                                           monkeypatch):
    """As root no folder is read-only, so the OS's refusal is simulated."""
    real_open = os.open

    def refuse(path, flags, *a):
        if str(path).endswith(".tmp"):
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *a)

    monkeypatch.setattr(art.os, "open", refuse)
    with pytest.raises(art.InputError, match=r"cannot write .*x\.json: Permission denied; "
                       r"choose a writable --out folder"):
        art.write_json(tmp_path / "x.json", {"a": 1})
    assert list(tmp_path.iterdir()) == []


def test_an_output_folder_without_write_permission_exits_2_before_any_work(tmp_path,
                                                                           monkeypatch):
    from apm_cli import cli

    out = tmp_path / "out"
    out.mkdir()
    real_access = os.access
    monkeypatch.setattr(cli.os, "access", lambda path, mode: real_access(path, mode) and not (
        Path(path) == out and mode & os.W_OK))
    result = CliRunner().invoke(app, ["fit-thrust", "--config", str(CONFIGS / "b737-400.yaml"),
                                      "--out", str(out), "-q"])
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"--out {out}: {out} is not writable; choose a writable "
                                     "--out folder")
    assert list(out.iterdir()) == []


def test_a_set_committed_but_not_moved_is_rolled_forward(prebuilt, tmp_path):
    """Killed between the commit rename and the moves: the next reader completes it."""
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    committed = out / f"{art.COMMIT_PREFIX}fit-thrust-0000abcd"
    committed.mkdir()
    new = b'{"new": true}\n'
    (committed / "thrust.json").write_bytes(new)
    manifest = {"stage": "fit-thrust", "files": {"thrust.json": art.sha256_file(
        committed / "thrust.json")}, "removed": ["thrust_history.parquet"]}
    (committed / art.MANIFEST_NAME).write_text(json.dumps(manifest))
    art.recover(out)
    assert (out / "thrust.json").read_bytes() == new
    assert not (out / "thrust_history.parquet").exists() and not committed.exists()
    assert json.loads(art.manifest_path(out, "fit-thrust").read_text()) == manifest


def test_a_dead_process_staging_folder_and_old_temp_files_are_removed(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    staging = tmp_path / f"{art.STAGING_PREFIX}fit-thrust-{dead.stdout.strip()}-0000abcd"
    staging.mkdir()
    (staging / "thrust.json").write_text("{}")
    live = tmp_path / f"{art.STAGING_PREFIX}fit-drag-{os.getpid()}-0000abcd"
    live.mkdir()
    old_tmp = tmp_path / ".thrust.json.0123abcd.tmp"
    old_tmp.write_text("x")
    os.utime(old_tmp, (time.time() - 3600, time.time() - 3600))
    art.recover(tmp_path)
    assert not staging.exists() and not old_tmp.exists() and live.exists()


# --- interruption: SIGKILL, SIGTERM, SIGINT during a fit with two workers --------------------


SLOW_PROFILE = "population: 400\ngenerations: 4000\nruns: 4\nstall_generations: 0\n"


def _session_members(sid: int) -> list[int]:
    pids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat", encoding="ascii") as fh:
                fields = fh.read().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            pids.append(int(d))
    return pids


def _interrupt(out: Path, profile: Path, sig: int, delay_s: float, workers_up: bool = False):
    """Run a two-worker fit in a session of its own and send it ``sig`` after
    ``delay_s`` (with ``workers_up``: once its pool is running, however loaded the
    machine). Returns (exit code, stderr, processes before, processes 5 s after)."""
    apm = Path(sys.executable).with_name("apm")
    proc = subprocess.Popen(
        [str(apm), "fit-thrust", "--config", str(CONFIGS / "b737-400.yaml"), "--out", str(out),
         "-q", "--workers", "2", "--profile", str(profile)],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        # a background job of a shell (make test &) inherits SIGINT ignored, and Python
        # then keeps it ignored: give apm the default a terminal would
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(delay_s)
    deadline = time.time() + 60.0
    while workers_up and len(_session_members(proc.pid)) < 3 and time.time() < deadline:
        time.sleep(0.1)
    alive = _session_members(proc.pid)
    os.kill(proc.pid, sig)
    code = proc.wait(timeout=60)
    stderr = proc.stderr.read().decode()
    deadline = time.time() + 5.0
    while _session_members(proc.pid) and time.time() < deadline:
        time.sleep(0.1)
    return code, stderr, alive, _session_members(proc.pid)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("delay_s", [0.5, 2.0, 4.0])
def test_sigkill_during_a_multi_worker_fit(prebuilt, tmp_path, delay_s):
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    before = snapshot(out)
    profile = tmp_path / "slow.yaml"
    profile.write_text(SLOW_PROFILE)
    code, _, alive, left = _interrupt(out, profile, signal.SIGKILL, delay_s)
    assert code == -signal.SIGKILL
    assert left == [], f"{len(left)} of {len(alive)} processes still alive 5 s after SIGKILL"
    staged = {k: v for k, v in snapshot(out).items() if not k.startswith(art.STAGING_PREFIX)}
    assert staged == before  # the old set, whole; a staging folder at most
    art.recover(out)  # what the next run does first
    assert snapshot(out) == before


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize(("sig", "code", "word"), [(signal.SIGTERM, 143, "terminated"),
                                                   (signal.SIGINT, 130, "interrupted")])
def test_sigterm_and_sigint_clean_up(prebuilt, tmp_path, sig, code, word):
    out = tmp_path / "out"
    shutil.copytree(prebuilt, out)
    before = snapshot(out)
    profile = tmp_path / "slow.yaml"
    profile.write_text(SLOW_PROFILE)
    got, stderr, alive, left = _interrupt(out, profile, sig, 0.5, workers_up=True)
    assert len(alive) >= 3  # apm, the forkserver and the workers were running
    assert got == code, stderr
    assert stderr.strip().splitlines()[-1].startswith(word), stderr
    assert "Traceback" not in stderr and left == []
    assert snapshot(out) == before  # no staging folder or temp file either
