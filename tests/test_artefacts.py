"""Input tables (read_table) and artefacts (atomic JSON/Parquet, provenance)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from apm_cli import __version__, artefacts
from apm_cli.artefacts import (
    TABLE_SCHEMAS,
    provenance,
    read_json,
    read_parquet,
    read_table,
    sha256_file,
    write_json,
    write_parquet,
)
from apm_cli.errors import ApmError, InputError

DATA = Path(__file__).parent / "data"


def write_csv(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text.strip() + "\n")
    return path


def raises(path: Path | str, *parts: str):
    """``pytest.raises(InputError)`` matching the file name then each part, in order."""
    pattern = ".*".join(re.escape(p) for p in (str(path), *parts))
    return pytest.raises(InputError, match=pattern)


# --------------------------------------------------------------------------
# Reading good tables
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "kind", "rows"),
    [
        ("thrust_ok.csv", "thrust", 11),
        ("climb_ok.csv", "climb", 8),
        ("descent_ok.csv", "descent", 5),
    ],
)
def test_good_tables_read_as_float64_columns(name, kind, rows):
    table = read_table(DATA / name, kind)
    schema = TABLE_SCHEMAS[kind]
    assert set(schema.required) <= set(table)
    assert set(table) <= set(schema.columns)
    for values in table.values():
        assert values.dtype == np.float64
        assert values.shape == (rows,)


def test_climb_is_sorted_by_weight_then_altitude():
    table = read_table(DATA / "climb_ok.csv", "climb")
    np.testing.assert_array_equal(table["weight_kg"], [60000.0] * 4 + [70000.0] * 4)
    np.testing.assert_array_equal(table["altitude_ft"], [1500, 10000, 20000, 30000] * 2)
    np.testing.assert_array_equal(table["time_min"], [0, 4.0, 9.5, 17.5, 0, 4.8, 11.5, 21.8])
    np.testing.assert_array_equal(table["distance_nm"], [0, 18, 50, 105, 0, 21, 60, 128])


def test_thrust_is_sorted_by_altitude_then_mach(tmp_path):
    path = write_csv(
        tmp_path,
        "thrust.csv",
        """
mach,altitude_ft,thrust_lbf
0.4,10000,29900
0.0,10000,36900
0.2,0,40100
0.0,0,46300
""",
    )
    table = read_table(path, "thrust")
    np.testing.assert_array_equal(table["altitude_ft"], [0, 0, 10000, 10000])
    np.testing.assert_array_equal(table["mach"], [0.0, 0.2, 0.0, 0.4])
    np.testing.assert_array_equal(table["thrust_lbf"], [46300, 40100, 36900, 29900])


def test_descent_is_sorted_by_altitude(tmp_path):
    path = write_csv(tmp_path, "descent.csv", "altitude_ft,time_min\n20000,10\n1500,0\n10000,5")
    table = read_table(path, "descent")
    np.testing.assert_array_equal(table["altitude_ft"], [1500, 10000, 20000])
    np.testing.assert_array_equal(table["time_min"], [0, 5, 10])


def test_unsorted_table_reads_equal_to_sorted_one():
    ok = read_table(DATA / "climb_ok.csv", "climb")
    shuffled = read_table(DATA / "climb_unsorted.csv", "climb")
    assert list(shuffled) == list(ok)
    for name in ok:
        np.testing.assert_array_equal(shuffled[name], ok[name])


def test_parquet_reads_equal_to_csv():
    csv = read_table(DATA / "climb_ok.csv", "climb")
    parquet = read_table(DATA / "climb_ok.parquet", "climb")
    assert list(parquet) == list(csv)
    for name in csv:
        assert parquet[name].dtype == np.float64  # int64 columns in the file
        np.testing.assert_array_equal(parquet[name], csv[name])


def test_unknown_extra_columns_are_ignored(tmp_path):
    path = write_csv(
        tmp_path,
        "climb.csv",
        """
weight_kg,altitude_ft,time_min,source,thrust_lbf
60000,1500,0,manual p.12,1
60000,10000,4,manual p.12,2
""",
    )
    assert set(read_table(path, "climb")) == {"weight_kg", "altitude_ft", "time_min"}


def test_column_names_are_matched_without_case_or_padding(tmp_path):
    path = write_csv(tmp_path, "descent.csv", " Altitude_FT , TIME_min\n1500,0\n10000,5")
    np.testing.assert_array_equal(read_table(path, "descent")["time_min"], [0, 5])


# --------------------------------------------------------------------------
# Unit alternatives
# --------------------------------------------------------------------------


def test_si_climb_table_converts_to_the_canonical_one():
    ok = read_table(DATA / "climb_ok.csv", "climb")
    si = read_table(DATA / "climb_si.csv", "climb")
    assert set(si) == {"weight_kg", "altitude_ft", "time_min"}
    # Seconds are whole numbers: dividing by 60 rounds to the same double as
    # the decimal minutes. Metres are decimal fractions: within one ulp.
    np.testing.assert_array_equal(si["time_min"], ok["time_min"])
    np.testing.assert_array_max_ulp(si["altitude_ft"], ok["altitude_ft"], maxulp=1)
    np.testing.assert_array_equal(si["weight_kg"], ok["weight_kg"])


# Factors written out here independently of the module's constants.
FT = 0.3048  # m
KT = 1852 / 3600  # m/s
LBF = 4.4482216152605  # N
LB = 0.45359237  # kg


CLIMB = "weight_kg,altitude_ft,time_min"


@pytest.mark.parametrize(
    ("kind", "header", "column", "raw", "expected"),
    [
        ("climb", "weight_kg,altitude_m,time_min", "altitude_ft", [0.3048, 3048.0], [1, 10000]),
        ("climb", "weight_kg,altitude_ft,time_s", "time_min", [60.0, 600.0], [1, 10]),
        ("climb", "weight_lb,altitude_ft,time_min", "weight_kg", [1.0, 2.0], [LB, 2 * LB]),
        ("climb", f"{CLIMB},tas_m_s", "tas_kt", [KT, 100.0], [1, 100 / KT]),
        ("climb", f"{CLIMB},roc_m_s", "roc_ft_min", [FT / 60, 10.0], [1, 10 * 60 / FT]),
        ("climb", f"{CLIMB},fuel_lb", "fuel_kg", [1.0, 1000.0], [LB, 1000 * LB]),
        ("climb", f"{CLIMB},distance_km", "distance_nm", [1.852, 100.0], [1, 100 / 1.852]),
        ("descent", "altitude_ft,time_min,rod_m_s", "rod_ft_min", [FT / 60, 10.0], [1, 600 / FT]),
        ("thrust", "mach,altitude_ft,thrust_n", "thrust_lbf", [LBF, 1e5], [1, 1e5 / LBF]),
    ],
)
def test_unit_alternatives_convert_with_exact_factors(
    tmp_path, kind, header, column, raw, expected
):
    # Every column holds 1, 2 (valid keys, increasing times) except the one
    # under test, which holds ``raw``.
    names = header.split(",")
    stem = column.split("_")[0]
    rows = [
        ",".join(repr(raw[i]) if n.startswith(stem + "_") else str(i + 1) for n in names)
        for i in range(2)
    ]
    path = write_csv(tmp_path, f"{kind}.csv", "\n".join([header, *rows]))
    table = read_table(path, kind)
    # rtol of two ulp: x / (a / b) and x * b / a may round differently.
    np.testing.assert_allclose(table[column], expected, rtol=4.5e-16, atol=0)


# --------------------------------------------------------------------------
# Errors, each named by file, column and row
# --------------------------------------------------------------------------


def test_file_not_found(tmp_path):
    path = tmp_path / "climb.csv"
    with raises(path, "not found"):
        read_table(path, "climb")


def test_unsupported_suffix_names_the_accepted_ones(tmp_path):
    path = write_csv(tmp_path, "climb.xlsx", "x")
    with raises(path, "unsupported file type '.xlsx'; accepted: .parquet, .csv"):
        read_table(path, "climb")


def test_directory_is_not_a_table(tmp_path):
    path = tmp_path / "tables.csv"
    path.mkdir()
    with raises(path, "is not a file"):
        read_table(path, "climb")


def test_not_parquet(tmp_path):
    path = write_csv(tmp_path, "climb.parquet", "weight_kg,altitude_ft,time_min\n1,2,3")
    with raises(path, "not a readable Parquet file"):
        read_table(path, "climb")


def test_ragged_csv_is_unreadable(tmp_path):
    path = write_csv(tmp_path, "climb.csv", "weight_kg,altitude_ft,time_min\n1,2,3\n1,2")
    with raises(path, "not a readable CSV file", "Expected 3 columns, got 2"):
        read_table(path, "climb")


def test_unknown_kind_names_the_kinds():
    message = "unknown table kind 'cruise'; accepted: thrust, climb, descent$"
    with pytest.raises(InputError, match=message):
        read_table(DATA / "climb_ok.csv", "cruise")


def test_missing_required_column_lists_columns_found():
    path = DATA / "climb_missing_column.csv"
    with raises(
        path,
        "missing required column 'time_min' (or time_s) for a climb table; "
        "columns found: weight_kg, altitude_ft, tas_kt",
    ):
        read_table(path, "climb")


def test_thrust_without_mach():
    path = DATA / "thrust_no_mach.csv"
    with raises(path, "missing required column 'mach'", "columns found: altitude_ft, thrust_lbf"):
        read_table(path, "thrust")


def test_non_numeric_value():
    path = DATA / "climb_non_numeric.csv"
    with raises(path, "column 'time_min', row 3: non-numeric value 'fast'", "decimal number"):
        read_table(path, "climb")


def test_nan():
    path = DATA / "climb_nan.csv"
    with raises(path, "column 'time_min', row 3: value NaN is not finite", "no NaN or inf"):
        read_table(path, "climb")


@pytest.mark.parametrize("cell", ["inf", "-Infinity"])
def test_inf(tmp_path, cell):
    path = write_csv(tmp_path, "climb.csv", f"weight_kg,altitude_ft,time_min\n1,2,3\n1,3,{cell}")
    with raises(path, f"column 'time_min', row 2: value {cell} is not finite"):
        read_table(path, "climb")


@pytest.mark.parametrize("cell", ["", "NA", "null"])
def test_empty_cell(tmp_path, cell):
    path = write_csv(tmp_path, "climb.csv", f"weight_kg,altitude_ft,time_min\n1,2,3\n1,{cell},4")
    with raises(path, "column 'altitude_ft', row 2: missing value"):
        read_table(path, "climb")


def test_negative_time():
    path = DATA / "climb_negative_time.csv"
    with raises(path, "column 'time_min', row 5: negative value -0.5", "zero or positive"):
        read_table(path, "climb")


@pytest.mark.parametrize(
    ("kind", "text", "column", "row"),
    [
        ("climb", "weight_kg,altitude_ft,time_min\n60000,0,0\n-60000,1000,1", "weight_kg", 2),
        ("climb", "weight_lb,altitude_ft,time_min\n-1,0,0", "weight_lb", 1),
        ("thrust", "mach,altitude_ft,thrust_lbf\n0,0,100\n-0.2,0,90", "mach", 2),
        ("thrust", "mach,altitude_ft,thrust_lbf\n0,0,100\n0.2,0,-90", "thrust_lbf", 2),
        ("descent", "altitude_ft,time_s\n0,0\n1000,-60", "time_s", 2),
    ],
)
def test_negative_values(tmp_path, kind, text, column, row):
    path = write_csv(tmp_path, f"{kind}.csv", text)
    with raises(path, f"column {column!r}, row {row}: negative value"):
        read_table(path, kind)


def test_negative_altitude_is_allowed(tmp_path):
    path = write_csv(tmp_path, "descent.csv", "altitude_ft,time_min\n-500,0\n1000,2")
    np.testing.assert_array_equal(read_table(path, "descent")["altitude_ft"], [-500, 1000])


def test_empty_table():
    path = DATA / "climb_empty.csv"
    with raises(path, "no data rows"):
        read_table(path, "climb")


def test_empty_parquet(tmp_path):
    path = tmp_path / "climb.parquet"
    pq.write_table(
        pa.table({c: pa.array([], pa.float64()) for c in TABLE_SCHEMAS["climb"].required}), path
    )
    with raises(path, "no data rows"):
        read_table(path, "climb")


def test_duplicate_climb_rows():
    path = DATA / "climb_duplicate.csv"
    with raises(
        path,
        "column 'altitude_ft', row 6: duplicate of row 2 (weight_kg 60000, altitude_ft 10000)",
        "may appear only once",
    ):
        read_table(path, "climb")


def test_duplicate_thrust_rows(tmp_path):
    path = write_csv(
        tmp_path, "thrust.csv", "mach,altitude_ft,thrust_lbf\n0,0,100\n0.2,0,90\n0,0,101"
    )
    with raises(path, "row 3: duplicate of row 1 (altitude_ft 0, mach 0)"):
        read_table(path, "thrust")


def test_duplicate_descent_rows(tmp_path):
    path = write_csv(tmp_path, "descent.csv", "altitude_ft,time_min\n0,0\n1000,2\n1000,2")
    with raises(path, "column 'altitude_ft', row 3: duplicate of row 2"):
        read_table(path, "descent")


def test_wrong_unit_names_the_accepted_units():
    path = DATA / "climb_wrong_unit.csv"
    with pytest.raises(InputError) as info:
        read_table(path, "climb")
    assert str(info.value) == (
        f"{path}: column 'altitude_furlong': unknown unit 'furlong' for altitude; accepted: ft, m"
    )


@pytest.mark.parametrize(
    ("header", "column", "unit", "accepted"),
    [
        ("weight_kg,altitude_km,time_min", "altitude_km", "km", "ft, m"),
        ("weight_kg,altitude_ft,time_hr", "time_hr", "hr", "min, s"),
        ("weight_kg,altitude,time_min", "altitude", "(none)", "ft, m"),
        ("weight_kg,altitude_ft,time_min,tas_mph", "tas_mph", "mph", "kt, m_s"),
    ],
)
def test_unknown_units(tmp_path, header, column, unit, accepted):
    path = write_csv(tmp_path, "climb.csv", header)
    with raises(path, f"column {column!r}: unknown unit {unit!r}", f"accepted: {accepted}"):
        read_table(path, "climb")


def test_canonical_and_alternative_together(tmp_path):
    path = write_csv(tmp_path, "climb.csv", "weight_kg,altitude_ft,altitude_m,time_min\n1,2,3,4")
    with raises(path, "columns 'altitude_ft' and 'altitude_m' both give altitude; keep one"):
        read_table(path, "climb")


def test_repeated_column(tmp_path):
    path = write_csv(tmp_path, "climb.csv", "weight_kg,altitude_ft,Altitude_ft,time_min\n1,2,3,4")
    with raises(path, "column 'Altitude_ft' appears more than once"):
        read_table(path, "climb")


def test_climb_time_must_increase_with_altitude_within_a_weight(tmp_path):
    path = write_csv(
        tmp_path,
        "climb.csv",
        """
weight_kg,altitude_ft,time_min
60000,1500,0
60000,10000,4
70000,1500,0
70000,10000,5
70000,20000,5
""",
    )
    with raises(
        path,
        "column 'time_min', row 5: time_min 5 at altitude_ft 20000 is not greater than 5 "
        "at altitude_ft 10000 (row 4) at weight_kg 70000",
        "time to climb",
        "increase strictly with altitude",
    ):
        read_table(path, "climb")


def test_climb_time_may_differ_between_weights(tmp_path):
    # Times are compared along altitude within one weight, never across weights.
    path = write_csv(
        tmp_path, "climb.csv", "weight_kg,altitude_ft,time_min\n1,0,10\n1,1,11\n2,0,0\n2,1,1"
    )
    assert read_table(path, "climb")["time_min"].tolist() == [10, 11, 0, 1]


def test_descent_time_must_increase_with_altitude(tmp_path):
    path = write_csv(tmp_path, "descent.csv", "altitude_ft,time_min\n30000,15\n10000,5\n20000,3")
    with raises(
        path,
        "column 'time_min', row 3: time_min 3 at altitude_ft 20000 is not greater than 5 "
        "at altitude_ft 10000 (row 2)",
        "time to descend",
    ):
        read_table(path, "descent")


def test_parquet_nan_null_and_text(tmp_path):
    base = {"weight_kg": [1.0, 1.0], "altitude_ft": [0.0, 1.0], "time_min": [0.0, 1.0]}

    def write(name, **changed):
        path = tmp_path / name
        pq.write_table(pa.table({**base, **changed}), path)
        return path

    path = write("nan.parquet", time_min=[0.0, float("nan")])
    with raises(path, "column 'time_min', row 2: value nan is not finite"):
        read_table(path, "climb")
    path = write("null.parquet", time_min=pa.array([None, 1.0], pa.float64()))
    with raises(path, "column 'time_min', row 1: missing value"):
        read_table(path, "climb")
    path = write("text.parquet", altitude_ft=["0", "high"])
    with raises(path, "column 'altitude_ft', row 2: non-numeric value 'high'"):
        read_table(path, "climb")
    path = write("bool.parquet", weight_kg=[True, True])
    with raises(path, "column 'weight_kg', row 1: non-numeric column of type bool"):
        read_table(path, "climb")


# --------------------------------------------------------------------------
# Hashes and provenance
# --------------------------------------------------------------------------


def test_sha256_file(tmp_path):
    path = tmp_path / "abc.txt"
    path.write_bytes(b"abc")
    assert sha256_file(path) == ("ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad")
    with raises(tmp_path / "gone.txt", "not found"):
        sha256_file(tmp_path / "gone.txt")


@pytest.mark.parametrize("clock", [time.perf_counter, time.time])
def test_provenance(tmp_path, clock):
    config = tmp_path / "case.yaml"
    config.write_text("aircraft: {}\n")
    started = clock()
    record = provenance(
        config, [DATA / "climb_ok.csv", DATA / "thrust_ok.csv"], started, {"stage": "fit-thrust"}
    )
    assert list(record)[:5] == ["apm_version", "created_utc", "wall_time_s", "config", "inputs"]
    assert record["apm_version"] == __version__
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", record["created_utc"])
    assert 0 <= record["wall_time_s"] < 5
    assert record["config"] == {"path": str(config), "sha256": sha256_file(config)}
    assert record["inputs"][1] == {
        "path": str(DATA / "thrust_ok.csv"),
        "sha256": hashlib.sha256((DATA / "thrust_ok.csv").read_bytes()).hexdigest(),
    }
    assert record["python"] == ".".join(map(str, sys.version_info[:3]))
    assert record["numpy"] == np.__version__
    assert record["stage"] == "fit-thrust"
    write_json(tmp_path / "p.json", record)  # serialisable as it is


def test_provenance_extra_must_not_clash(tmp_path):
    with pytest.raises(ValueError, match="'numpy' clashes"):
        provenance(None, [], time.perf_counter(), {"numpy": "1.0"})


# --------------------------------------------------------------------------
# Artefacts: JSON and Parquet, atomic
# --------------------------------------------------------------------------


def test_json_round_trip_with_numpy_values(tmp_path):
    obj = {
        "model": "thrust",
        "coefficients": np.array([0.5, -1.25, 3.0]),
        "matrix": np.arange(4, dtype=np.int32).reshape(2, 2),
        "n": np.int64(12),
        "rmse": np.float32(0.25),
        "mse": np.float64(1e-300),
        "converged": np.bool_(True),
        "bounds": [(-1, 1), (np.float64(-2.0), 2.0)],
        "source": DATA / "thrust_ok.csv",
        "none": None,
        "zeta_first": 1,
    }
    path = write_json(tmp_path / "out" / "thrust.json", obj)
    assert path == tmp_path / "out" / "thrust.json"
    back = read_json(path)
    assert back == {
        "model": "thrust",
        "coefficients": [0.5, -1.25, 3.0],
        "matrix": [[0, 1], [2, 3]],
        "n": 12,
        "rmse": 0.25,
        "mse": 1e-300,
        "converged": True,
        "bounds": [[-1, 1], [-2.0, 2.0]],
        "source": str(DATA / "thrust_ok.csv"),
        "none": None,
        "zeta_first": 1,
    }
    assert list(back) == list(obj)  # key order kept, not sorted
    text = path.read_text()
    assert text.startswith('{\n  "model": "thrust",\n') and text.endswith("}\n")


def test_json_floats_round_trip_exactly(tmp_path):
    values = np.random.default_rng(1).standard_normal(50) * 10.0 ** np.arange(-25, 25)
    back = read_json(write_json(tmp_path / "x.json", {"v": values}))
    np.testing.assert_array_equal(np.array(back["v"]), values)


def _only(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize(
    ("bad", "error", "match"),
    [
        ({"fit": {"rmse": float("nan")}}, ValueError, r"\$\.fit\.rmse: nan cannot be written"),
        ({"c": np.array([1.0, np.inf])}, ValueError, r"\$\.c\[1\]: inf cannot be written"),
        ({"c": object()}, TypeError, r"\$\.c: object cannot be written as JSON"),
        ({"c": {1: 2}}, TypeError, r"\$\.c: key 1 is int, not str"),
    ],
)
def test_failed_json_write_leaves_earlier_artefact(tmp_path, bad, error, match):
    path = write_json(tmp_path / "thrust.json", {"good": 1})
    before = path.read_bytes()
    with pytest.raises(error, match=match):
        write_json(path, bad)
    assert path.read_bytes() == before
    assert _only(tmp_path) == ["thrust.json"]


def test_failed_rename_leaves_earlier_artefact_and_no_temp_file(tmp_path, monkeypatch):
    path = write_json(tmp_path / "thrust.json", {"good": 1})
    table = write_parquet(tmp_path / "res.parquet", {"r": np.ones(3)}, {"good": 1})
    before, table_before = path.read_bytes(), table.read_bytes()

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(ApmError, match=r"cannot write .*thrust\.json: .*No space left"):
        write_json(path, {"new": 2})
    with pytest.raises(ApmError, match=r"cannot write .*res\.parquet"):
        write_parquet(table, {"r": np.zeros(5)})
    assert path.read_bytes() == before
    assert table.read_bytes() == table_before
    assert _only(tmp_path) == ["res.parquet", "thrust.json"]


def test_failure_midway_through_parquet_write(tmp_path, monkeypatch):
    path = write_parquet(tmp_path / "res.parquet", {"r": np.ones(3)})
    before = path.read_bytes()

    def half_written(table, where, **kwargs):
        where.write(b"PAR1 partial")
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(artefacts.pq, "write_table", half_written)
    with pytest.raises(ApmError, match="Input/output error"):
        write_parquet(path, {"r": np.zeros(3)})
    assert path.read_bytes() == before
    assert _only(tmp_path) == ["res.parquet"]


def test_parquet_with_bad_metadata_is_not_written(tmp_path):
    path = write_parquet(tmp_path / "res.parquet", {"r": np.ones(3)})
    before = path.read_bytes()
    with pytest.raises(ValueError, match=r"metadata\.rmse: nan"):
        write_parquet(path, {"r": np.zeros(3)}, {"rmse": np.float64("nan")})
    with pytest.raises(ValueError, match="1-D of equal length"):
        write_parquet(path, {"a": np.zeros(3), "b": np.zeros(2)})
    assert path.read_bytes() == before
    assert _only(tmp_path) == ["res.parquet"]


def test_parquet_round_trip_with_metadata(tmp_path):
    columns = {
        "h_m": np.linspace(0.0, 11000.0, 7),
        "n": np.arange(7, dtype=np.int64),
        "phase": np.array(["climb"] * 4 + ["descent"] * 3),
    }
    metadata = {"provenance": {"seed": np.int64(3)}, "units": {"h_m": "m"}}
    path = write_parquet(tmp_path / "new" / "drag_points.parquet", columns, metadata)
    back, meta = read_parquet(path)
    assert list(back) == list(columns)
    np.testing.assert_array_equal(back["h_m"], columns["h_m"])
    assert back["n"].dtype == np.int64
    np.testing.assert_array_equal(back["n"], columns["n"])
    assert back["phase"].tolist() == columns["phase"].tolist()
    assert meta == {"provenance": {"seed": 3}, "units": {"h_m": "m"}}
    assert json.loads(pq.read_schema(path).metadata[b"apm"]) == meta
    back["h_m"][0] = 1.0  # writable


def test_parquet_without_apm_metadata(tmp_path):
    path = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"x": [1.0]}), path)
    columns, meta = read_parquet(path)
    assert meta == {}
    assert columns["x"].tolist() == [1.0]


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 40).flatmap(
        lambda n: st.dictionaries(
            st.text(min_size=1, max_size=8),
            hnp.arrays(np.float64, n, elements=st.floats(allow_nan=True, allow_infinity=True)),
            max_size=4,
        )
    )
)
def test_parquet_round_trips_float64_columns_exactly(columns):
    with tempfile.TemporaryDirectory() as folder:
        back, meta = read_parquet(write_parquet(Path(folder) / "x.parquet", columns, {"k": 1}))
    assert meta == {"k": 1}
    assert list(back) == list(columns)
    for name, values in columns.items():
        got = back[name]
        assert got.dtype == np.float64 and got.shape == values.shape
        nan = np.isnan(values)
        np.testing.assert_array_equal(np.isnan(got), nan)
        # Bit for bit, so -0.0 stays -0.0 and no value is rounded.
        np.testing.assert_array_equal(got[~nan].view(np.uint64), values[~nan].view(np.uint64))


def test_read_json_missing_names_the_stage(tmp_path):
    path = tmp_path / "build" / "x" / "thrust.json"
    with pytest.raises(InputError) as info:
        read_json(path, produced_by="fit-thrust")
    assert str(info.value) == f"{path} not found: run `apm fit-thrust` first"
    with pytest.raises(InputError, match=re.escape(f"{path} not found")):
        read_json(path)


def test_read_json_damaged(tmp_path):
    path = tmp_path / "thrust.json"
    path.write_text('{"a": 1')
    with raises(path, "not valid JSON", "rerun `apm fit-thrust`"):
        read_json(path, produced_by="fit-thrust")
    path.write_text('{"a": NaN}')
    with raises(path, "not valid JSON", "non-finite number NaN"):
        read_json(path)
    path.write_text("[1, 2]")
    with raises(path, "expected a JSON object, found list"):
        read_json(path)


def test_read_parquet_missing_or_damaged(tmp_path):
    path = tmp_path / "drag_points.parquet"
    with pytest.raises(InputError) as info:
        read_parquet(path, produced_by="derive-drag")
    assert str(info.value) == f"{path} not found: run `apm derive-drag` first"
    path.write_text("not parquet")
    with raises(path, "not a readable Parquet file", "rerun `apm derive-drag`"):
        read_parquet(path, produced_by="derive-drag")


def test_library_does_not_import_the_cli_stack():
    code = "import sys, apm_cli.artefacts; print(sorted({'typer', 'rich'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
