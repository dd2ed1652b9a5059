"""``apm validate``: a recorded flight against the APM (apm_cli/validate/, docs/validate.md).

Fast tier: a synthetic 1 Hz flight that the session's improved B737-400 APM itself
flew (climb, cruise, descent; the scenario engine on a constant-CAS/Mach schedule),
so validating it must give errors near zero, and must not without its ISA
deviation; the four kinds of bad flight file; the report section. Slow: the
bundled A320 flight against an A320 build, and openap's fuel flow beside it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import build
from typer.testing import CliRunner

from apm_cli import atmosphere as isa
from apm_cli import scenarios
from apm_cli.cli import app
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m, m_s_to_kt
from apm_cli.validate import compare, flight

ROOT = Path(__file__).resolve().parents[1]
A320_FLIGHT = ROOT / "datasets" / "a320" / "flights" / "fuelflow_a320.parquet"
CLIMB = SpeedSchedule(280.0, 10000.0, 280.0, 0.74)  # no CAS step: a profile is continuous
DESCENT = SpeedSchedule(250.0, 10000.0, 250.0, 0.74)
TOP_FT, START_KG = 33000.0, 52000.0


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    """A copy of the session's improved build (validate writes into it)."""
    b = build("improved", tmp_path_factory)
    dst = tmp_path_factory.mktemp("validate") / "out"
    shutil.copytree(b.out, dst, ignore=shutil.ignore_patterns("paper", "validate", "report"))
    return dst


def _case():
    from conftest import case_for

    return case_for("improved")


def _fly(models, phase, schedule, levels, mass, dT):
    sc = scenarios.Scenario("s", phase, schedule, dT, tuple(levels), (mass,), None, Path())
    c = scenarios.predict_scenario(models, sc)["columns"]
    return c["time_pred_min"] * 60.0, c["fuel_pred_kg"]


def synthetic(case, out: Path, dT: float = 0.0) -> dict[str, np.ndarray]:
    """1 Hz: climb 10,000 -> 33,000 ft, 10 min cruise, descent to 10,000 ft, 2 min level."""
    up = np.arange(10000.0, TOP_FT + 1, 100.0)
    tc, fc = _fly(scenarios.ApmModels.from_build(case, out, "climb"), "climb", CLIMB, up,
                  START_KG, dT)
    ts = np.arange(0.0, np.floor(tc[-1]))
    h, f = np.interp(ts, tc, up), np.interp(ts, tc, fc)
    cruise_kg_s = 2400.0 / 3600.0
    t1 = np.arange(ts[-1] + 1, ts[-1] + 601)
    f1 = f[-1] + cruise_kg_s * (t1 - ts[-1])
    down = up[::-1]
    td, fd = _fly(scenarios.ApmModels.from_build(case, out, "descent"), "descent", DESCENT,
                  down, START_KG - f1[-1], dT)
    t2 = t1[-1] + 1 + np.arange(0.0, np.floor(td[-1]))
    h2, f2 = np.interp(t2 - t2[0], td, down), f1[-1] + np.interp(t2 - t2[0], td, fd)
    t3 = np.arange(t2[-1] + 1, t2[-1] + 121)
    t = np.concatenate([ts, t1, t2, t3])
    alt = np.concatenate([h, np.full(t1.size, TOP_FT), h2, np.full(t3.size, h2[-1])])
    fuel = np.concatenate([f, f1, f2, f2[-1] + 0.2 * (t3 - t2[-1])])
    sched = np.where(np.arange(t.size) < ts.size + t1.size, 0, 1)
    h_m = ft_to_m(alt)
    mach = np.where(sched == 0, CLIMB.mach_number(h_m), DESCENT.mach_number(h_m))
    cols = {"time_s": t, "altitude_ft": alt, "cas_kt": m_s_to_kt(isa.mach_to_cas(mach, h_m)),
            "mass_kg": START_KG - fuel, "fuel_flow_kg_h": np.gradient(fuel, t) * 3600.0}
    if dT:
        cols["isa_deviation_k"] = np.full(t.size, dT)
    return cols


def write(path: Path, cols: dict) -> Path:
    pq.write_table(pa.table({k: np.asarray(v, float) for k, v in cols.items()}), path)
    return path


def _max_abs(entry, key):
    return max(abs(lv[key]) for lv in entry["levels"] if lv[key] is not None)


def test_the_apms_own_flight_validates_to_near_zero(out, tmp_path):
    """The APM's own trajectory, sampled at 1 Hz: recovered within 0.1 % (time) and 0.2 %
    (fuel) at every level; the start levels are not counted."""
    case = _case()
    path = write(tmp_path / "own.parquet", synthetic(case, out))
    s = compare.run(case, out, path)
    kinds = [e["phase"] for e in s["phases"]]
    assert kinds == ["climb1", "descent1"]
    climb, descent = s["phases"]
    assert climb["levels_ft"] == [10000.0, 32000.0] and descent["levels_ft"] == [32000.0, 11000.0]
    assert climb["start"]["mass_kg"] == pytest.approx(START_KG, abs=0.01)
    assert s["atmosphere"] == flight.ISA
    for e in (climb, descent):
        assert e["time"]["n"] == e["n_levels"] - 1  # the start level is the initial condition
        assert e["levels"][0]["time_error_pct"] is None
        assert _max_abs(e, "time_error_pct") < 0.1, e["time"]
        assert _max_abs(e, "fuel_error_pct") < 0.2, e["fuel"]
    assert abs(s["top_of_climb"]["time_error_pct"]) < 0.1
    folder = out / "validate" / "own"
    saved = json.loads((folder / "validate.json").read_text())
    assert saved["top_of_climb"] == s["top_of_climb"]
    table = pq.read_table(folder / "climb1.parquet").to_pydict()
    assert {"time_min", "time_pred_min", "fuel_kg", "fuel_pred_kg", "roc_ft_min",
            "roc_pred_ft_min"} <= set(table)
    # the build's prediction band (bands.json) beside the prediction, around it
    lo, mid, hi = (np.array(table[f"time_pred{k}_min"]) for k in ("_p05", "", "_p95"))
    assert np.all(lo <= mid) and np.all(mid <= hi) and np.any(hi > lo)
    lo, hi = np.array(table["fuel_pred_p05_kg"]), np.array(table["fuel_pred_p95_kg"])
    assert np.all(lo <= np.array(table["fuel_pred_kg"]) + 1e-9) and np.any(hi > lo)


def test_the_isa_deviation_of_the_file_is_flown(out, tmp_path):
    """Flown at ISA+15: validated within 0.1 % with its isa_deviation_k column, and off by
    more than 1 % at the top of climb when the column is dropped (then ISA, said)."""
    case = _case()
    cols = synthetic(case, out, dT=15.0)
    s = compare.run(case, out, write(tmp_path / "warm.parquet", cols), write=False)
    assert s["atmosphere"] == "isa_deviation_k"
    assert s["phases"][0]["isa_deviation_k"] == pytest.approx(15.0)
    assert _max_abs(s["phases"][0], "time_error_pct") < 0.1
    cols.pop("isa_deviation_k")
    s = compare.run(case, out, write(tmp_path / "warm_isa.parquet", cols), write=False)
    assert s["atmosphere"] == flight.ISA
    assert abs(s["top_of_climb"]["time_error_pct"]) > 1.0


def test_the_recorded_profile_is_the_schedule_at_its_levels(out):
    """predict_along on a schedule's own Mach at 1,000 ft levels flies that schedule: within
    0.01 % of the scenario engine on the exact schedule (the crossover is the only kink)."""
    case = _case()
    models = scenarios.ApmModels.from_build(case, out, "climb")
    levels = np.arange(10000.0, 36001.0, 1000.0)
    exact, _ = _fly(models, "climb", CLIMB, levels, 55000.0, 0.0)
    got = compare.predict_along(models, "climb", levels, CLIMB.mach_number(ft_to_m(levels)),
                                55000.0, 0.0)["columns"]["time_pred_min"] * 60.0
    assert np.max(np.abs(got[1:] / exact[1:] - 1.0)) < 1e-4


def test_csv_reads_as_parquet(out, tmp_path):
    case = _case()
    cols = synthetic(case, out)
    names = list(cols)
    rows = [",".join(names)] + [",".join(repr(float(cols[k][i])) for k in names)
                                for i in range(cols["time_s"].size)]
    (tmp_path / "f.csv").write_text("\n".join(rows) + "\n")
    a = compare.run(case, out, tmp_path / "f.csv", write=False)
    b = compare.run(case, out, write(tmp_path / "f.parquet", cols), write=False)
    assert a["top_of_climb"] == b["top_of_climb"]


def test_a_start_mass_instead_of_a_mass_column(out, tmp_path):
    """Without mass_kg, --start-mass-kg and the fuel flow give the mass along the flight:
    the same start masses as with the column (the synthetic flight's mass is exactly that)."""
    case = _case()
    cols = synthetic(case, out)
    with_mass = compare.run(case, out, write(tmp_path / "m.parquet", cols), write=False)
    cols.pop("mass_kg")
    path = write(tmp_path / "no_mass.parquet", cols)
    result = CliRunner().invoke(app, ["validate", "--config", str(case.path), "--out", str(out),
                                      "--flight", str(path)])
    assert result.exit_code == 2 and "--start-mass-kg" in result.stderr
    s = compare.run(case, out, path, START_KG, write=False)
    for a, b in zip(s["phases"], with_mass["phases"], strict=True):
        assert a["start"]["mass_kg"] == pytest.approx(b["start"]["mass_kg"], abs=0.5)
        assert a["top_of_climb" if a["kind"] == "climb" else "time"] is not None


def test_openap_absent_is_said(out, tmp_path, monkeypatch):
    import importlib.metadata as md

    def missing(name):
        raise md.PackageNotFoundError(name)

    monkeypatch.setattr(md, "version", missing)
    case = _case()
    s = compare.run(case, out, write(tmp_path / "f.parquet", synthetic(case, out)), write=False)
    assert s["phases"][0]["openap"] == {"skipped": "openap not installed (pip install "
                                                   "'.[peers]')"}


def _bad(kind, cols):
    if kind == "gap":
        keep = np.ones(cols["time_s"].size, bool)
        keep[500:530] = False
        return {k: v[keep] for k, v in cols.items()}, ["gap of 31 s", "rows 500-501", "20 s"]
    if kind == "backwards":
        t = cols["time_s"].copy()
        t[700], t[701] = t[701], t[700]
        return {**cols, "time_s": t}, ["row 702", "time order"]
    if kind == "unit-column":
        c = dict(cols)
        c["altitude_m"] = c.pop("altitude_ft") * 0.3048
        return c, ["'altitude_m'", "altitude_ft"]
    if kind == "unit-value":
        return {**cols, "oat_k": np.full(cols["time_s"].size, -30.0)}, [
            "'oat_k', row 1", "kelvin", "wrong unit"]
    if kind == "no-climb":
        top = int(np.argmax(cols["altitude_ft"]))
        return {k: v[top:] for k, v in cols.items()}, ["no climb"]
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["gap", "backwards", "unit-column", "unit-value", "no-climb"])
def test_bad_flight_files_exit_2_with_one_line(out, tmp_path, kind):
    case = _case()
    cols, words = _bad(kind, synthetic(case, out))
    path = write(tmp_path / f"{kind}.parquet", cols)
    result = CliRunner().invoke(app, ["validate", "--config", str(case.path), "--out", str(out),
                                      "--flight", str(path)])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not (out / "validate" / kind).exists()  # nothing written


def test_cli_and_report_section(out, tmp_path):
    case = _case()
    path = write(tmp_path / "cli_flight.parquet", synthetic(case, out))
    result = CliRunner().invoke(app, ["validate", "--config", str(case.path), "--out", str(out),
                                      "--flight", str(path), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["phases"][0]["phase"] == "climb1"
    from apm_cli.report import validation

    md, page = validation.build(out, tmp_path / "report")
    assert "## Recorded flights" in md and "cli_flight | climb1 | 10,000-32,000 | 22" in md
    assert "data:image/png;base64" in page
    assert (tmp_path / "report" / "figures" / "validate_cli_flight.png").stat().st_size > 10000


def test_the_bundled_flight_reads_and_has_one_climb_and_one_descent():
    """The committed A320 recording (no build needed): 1 Hz, 232 -> 36,052 ft, and the
    phases the A320 APM's fitted ranges allow (10,000 .. 35,000 ft: capture excluded)."""
    f = flight.read_flight(A320_FLIGHT)
    assert f.speed == "cas_kt" and f.atmosphere == flight.ISA
    assert np.all(np.diff(f.t) == 1.0) and f.h.max() == 36052.0
    found = flight.phases(f, {"climb": (10000.0, 36000.0), "descent": (10000.0, 37000.0)})
    assert [(p.name, p.levels_ft[0], p.levels_ft[-1]) for p in found] == [
        ("climb1", 10000.0, 35000.0), ("descent1", 35000.0, 10000.0)]
    t = flight.crossing_times_s(f, found[0])
    assert (t[-1] - t[0]) / 60 == pytest.approx(23.11, abs=0.01)  # the 23.10 min


@pytest.mark.slow
def test_a320_apm_against_the_recorded_a320(tmp_path):
    """The bundled A320 APM (built here) against the recorded A320: written, with every
    level predicted; measured numbers in docs/validate.md."""
    from apm_cli import run
    from apm_cli.config import load_case

    case = load_case(ROOT / "configs" / "a320.yaml")
    run.run_stages(case, tmp_path)
    s = compare.run(case, tmp_path, A320_FLIGHT)
    climb = s["phases"][0]
    assert climb["time"]["n"] == 25 and climb["start"]["mass_kg"] == pytest.approx(69026, abs=1)
    toc = s["top_of_climb"]
    # A modelled A320 against a real one: docs/validate.md states these bands.
    assert abs(toc["time_error_pct"]) < 10 and abs(toc["fuel_error_pct"]) < 15
    assert (tmp_path / "validate" / "fuelflow_a320" / "descent1.parquet").is_file()


@pytest.mark.slow
def test_openap_beside_it(out, tmp_path):
    pytest.importorskip("openap")
    case = _case()
    s = compare.run(case, out, write(tmp_path / "peer.parquet", synthetic(case, out)),
                    write=False)
    assert s["phases"][0]["openap"]["fuel"]["n"] == s["phases"][0]["n_levels"] - 1
