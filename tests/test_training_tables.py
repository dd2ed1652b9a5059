"""Several training tables per case (``data.training``) for the joint identification:
known parameters recovered from tables flown at other speeds and masses, the case
key validated, the tables through ``apm derive-drag`` and into identification.json,
and the lineage / ``apm run`` hashes that rerun the identification when one changes."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from conftest import case_dict, light_profile, write_case
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import atmosphere as isa
from apm_cli import identify as idf
from apm_cli import lineage, run, store
from apm_cli.cli import app
from apm_cli.config import load_case
from apm_cli.errors import ConfigError, InputError
from apm_cli.models import physical as phys
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m, m_s_to_ft_min, m_s_to_kt

ROOT = Path(__file__).resolve().parents[1]
runner = CliRunner()

# The known model: thrust correction at four knots, a constant parabolic polar with a
# wave term, idle fraction linear in altitude (the case's form, no prior).
KNOTS = (10000.0, 19000.0, 28000.0, 37000.0)
SETTINGS = idf.Settings(knots_ft=KNOTS, polar_mach_degree=0, idle_altitude_term=True)
S_TRUE = (0.93, 1.05, 0.96, 1.07)
CD0, K, C_WAVE = 0.0198, 0.0452, 24.0
IDLE = (0.092, 0.061)  # at 10,000 and 37,000 ft
THETA = np.array([*S_TRUE, CD0, K, C_WAVE, *IDLE])
FAST = SpeedSchedule(low_cas_kt=250.0, transition_altitude_ft=10000.0, cas_kt=280.0, mach=0.78)
FAST_YAML = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280, "mach": 0.78}
LEVELS_FT = np.arange(10000.0, 37001.0, 1000.0)


def model_rate_m_s(case, thrust_model, schedule, h_ft, mass_kg, throttle):
    """dh/dt [m/s] of the known model on ``schedule``, straight from Eqs. (1)-(3) (not
    through identify.Problem): C_L depends on the rate through gamma, so fixed point."""
    h_m = ft_to_m(h_ft)
    tas = schedule.tas_m_s(h_m)
    mach = tas / isa.speed_of_sound_m_s(h_m)
    q = isa.dynamic_pressure_pa(mach, h_m)
    x = isa.energy_share_factor(tas, schedule.dtas_dh(h_m))
    thrust = (throttle * phys.thrust_correction(h_ft, mach, S_TRUE, KNOTS)
              * thrust_model.thrust_n(mach, h_m, 1.0))
    return steady_rate_m_s(case, thrust, mass_kg, tas, mach, q, x), tas


def steady_rate_m_s(case, thrust_n, mass_kg, tas, mach, q, x):
    """The known model's steady rate [m/s]: the fixed point of the energy equation with
    the known polar (written out here, independent of apm_cli/physics.py)."""
    a = case.aircraft
    rate = np.zeros_like(tas)
    for _ in range(100):
        cl = mass_kg * isa.G0 * np.cos(np.arcsin(rate / tas)) / (q * a.wing_area_m2)
        cd = phys.parabolic_polar_cd(cl, mach, CD0, CD0, K, K, C_WAVE, (0.0, 1.0),
                                     np.radians(a.sweep_deg), a.thickness_to_chord)
        rate = (thrust_n - q * a.wing_area_m2 * cd) * tas / (mass_kg * isa.G0 * x)
    return rate


def synthetic_descent(case, thrust_model, schedule, top_mass_kg) -> dict:
    """An idle descent 37,000 .. 10,000 ft on ``schedule`` from ``top_mass_kg`` (6 g of
    fuel per ft), in descent.parquet's columns, its rates the known model's."""
    h = LEVELS_FT
    mass = top_mass_kg - 0.006 * (h.max() - h)
    rate, tas = model_rate_m_s(case, thrust_model, schedule, h, mass, np.interp(h, (10000.0,
                                                                                   37000.0),
                                                                               IDLE))
    rod = -m_s_to_ft_min(rate)
    # time to descend to the lowest level (+ 7 min from there to the end level)
    t = 7.0 + np.concatenate([[0.0], np.cumsum(np.diff(h) * 0.5 * (1 / rod[1:] + 1 / rod[:-1]))])
    return {"altitude_ft": h, "time_min": t, "weight_kg": mass, "tas_kt": m_s_to_kt(tas),
            "rod_ft_min": rod}


def synthetic_climb(case, thrust_model, schedule=None, weights_kg=None) -> dict:
    """The bundled climb table's states (weights, altitudes, fuel; only ``weights_kg``
    if given) with the known model's rates of climb at full throttle on ``schedule``."""
    schedule = schedule or case.climb_schedule
    climb = dict(art.read_table(case.data.climb, "climb"))
    if weights_kg is not None:
        keep = np.isin(climb["weight_kg"], weights_kg)
        climb = {k: v[keep] for k, v in climb.items()}
    rate, tas = model_rate_m_s(case, thrust_model, schedule, climb["altitude_ft"],
                               climb["weight_kg"] - climb["fuel_kg"], 1.0)
    climb["roc_ft_min"] = m_s_to_ft_min(rate)
    climb["tas_kt"] = m_s_to_kt(tas)
    return climb


def write_table(path: Path, columns: dict) -> Path:
    pq.write_table(pa.table({k: np.asarray(v, dtype=float) for k, v in columns.items()}), path)
    return path


# --- the identification on several tables ---------------------------------------------


def test_two_descents_at_other_speeds_and_masses_recover_the_known_model(case, reference):
    climb = synthetic_climb(case, reference)
    descent = synthetic_descent(case, reference, case.descent_schedule, 50000.0)
    fast = synthetic_descent(case, reference, FAST, 58000.0)
    extra = [idf.TableSource("descent", fast, FAST, "fast.parquet", "data.training[0]")]
    p = idf.case_problem(case, reference, SETTINGS, climb, descent, extra)
    assert [(r.phase, r.size) for r in p.rows] == [("climb", climb["altitude_ft"].size),
                                                   ("descent", 28), ("descent", 28)]
    assert p.data_rms_ft_min(THETA) < 1e-8  # the tables are the model's, exactly
    assert p.rows[2].mach.max() == pytest.approx(0.78)  # its own schedule, not the case's
    fit = idf.fit(p)
    np.testing.assert_allclose(fit.theta, THETA, rtol=1e-6)
    tables = idf.record(fit, with_study=False)["tables"]
    assert [t["key"] for t in tables] == ["data.climb", "data.descent", "data.training[0]"]
    assert [t["rows"] for t in tables] == [climb["altitude_ft"].size, 28, 28]
    assert tables[2]["schedule"] == FAST_YAML and tables[2]["path"] == "fast.parquet"
    assert tables[2]["mass_kg"] == pytest.approx([58000.0 - 0.006 * 27000, 58000.0])
    assert max(t["rms_ft_min"] for t in tables) < 1e-6


def test_an_extra_table_on_the_wrong_schedule_does_not_fit(case, reference):
    """The same table declared on the case's descent schedule: its rows' TAS, Mach and
    energy share are then wrong, and no parameter set reproduces it."""
    climb = synthetic_climb(case, reference)
    descent = synthetic_descent(case, reference, case.descent_schedule, 50000.0)
    fast = synthetic_descent(case, reference, FAST, 58000.0)
    wrong = [idf.TableSource("descent", fast, case.descent_schedule, "fast", "x")]
    fit = idf.fit(idf.case_problem(case, reference, SETTINGS, climb, descent, wrong))
    assert idf.table_records(fit)[2]["rms_ft_min"] > 10.0


def test_a_second_climb_schedule_and_descent_mass_recover_the_known_model(case, reference):
    """An extra climb at 300 kt / M0.78 (three weights) and an extra descent from another
    mass on the case's schedule, with the primary tables: the known model again."""
    fast_climb = SpeedSchedule(250.0, 10000.0, 300.0, 0.78)
    weights = np.unique(art.read_table(case.data.climb, "climb")["weight_kg"])[[1, -5, -2]]
    other = synthetic_climb(case, reference, fast_climb, weights)
    extra = [idf.TableSource("climb", other, fast_climb, "climb-fast", "data.training[0]"),
             idf.TableSource("descent", synthetic_descent(case, reference,
                                                          case.descent_schedule, 56000.0),
                             case.descent_schedule, "descent-heavy", "data.training[1]")]
    p = idf.case_problem(case, reference, SETTINGS, synthetic_climb(case, reference),
                         synthetic_descent(case, reference, case.descent_schedule, 50000.0),
                         extra)
    assert [(r.phase, r.size, r.idle) for r in p.rows[2:]] == [
        ("climb", other["altitude_ft"].size, False), ("descent", 28, True)]
    assert np.unique(other["weight_kg"]).size == 3
    # two climb schedules: a Mach slope per knot joins the thrust correction (issue 25);
    # the known model has the reference engine's Mach shape (every slope 0)
    assert p.mach_knots and p.names[4:8] == [f"m_{k:.0f}ft" for k in KNOTS]
    theta = np.r_[S_TRUE, np.zeros(4), THETA[4:]]
    assert p.data_rms_ft_min(theta) < 1e-8
    np.testing.assert_allclose(idf.fit(p).theta, theta, rtol=1e-6, atol=1e-7)


def test_the_case_key_feeds_the_problem(case, reference, tmp_path):
    """data.training entries (relative paths, the schedule given or defaulted) become
    rows of the problem in the order listed, after the primary tables."""
    fast = write_table(tmp_path / "fast.parquet",
                       synthetic_descent(case, reference, FAST, 58000.0))
    heavy = write_table(tmp_path / "heavy.parquet",
                        synthetic_descent(case, reference, case.descent_schedule, 56000.0))
    raw = case_dict()
    raw["data"]["training"] = [{"phase": "descent", "table": "heavy.parquet"},
                               {"phase": "descent", "table": "fast.parquet",
                                "schedule": FAST_YAML},
                               {"phase": "climb", "table": "climb-copy.parquet"}]
    shutil.copy(raw["data"]["climb"], tmp_path / "climb-copy.parquet")
    c = load_case(write_case(tmp_path, raw))
    assert [(t.phase, t.table, t.schedule, t.key) for t in c.data.training[:2]] == [
        ("descent", heavy, c.descent_schedule, "data.training[0]"),
        ("descent", fast, FAST, "data.training[1]")]
    assert c.data.training[2].schedule == c.climb_schedule
    # (the third entry checks the parsing only: a copy of the primary climb is not data)
    c = dataclasses.replace(c, data=dataclasses.replace(c.data,
                                                        training=c.data.training[:2]))
    p = idf.case_problem(c, reference, SETTINGS)
    assert [r.key for r in p.rows] == ["data.climb", "data.descent", "data.training[0]",
                                       "data.training[1]"]
    assert [r.source for r in p.rows[2:]] == [str(heavy), str(fast)]
    np.testing.assert_allclose(p.rows[2].mass_kg, synthetic_descent(
        case, reference, case.descent_schedule, 56000.0)["weight_kg"])


def test_only_the_identification_depends_on_the_extra_tables(case, tmp_path, reference):
    """The paper method and every GA stage see the same case with or without
    data.training: only derive-drag's table.training hash moves, and only with the flag."""
    from apm_cli.config import TrainingTable

    heavy = write_table(tmp_path / "heavy.parquet",
                        synthetic_descent(case, reference, case.descent_schedule, 56000.0))
    extra = TrainingTable("descent", heavy, case.descent_schedule, "data.training[0]")
    with_extra = dataclasses.replace(case, data=dataclasses.replace(case.data,
                                                                    training=(extra,)))
    without = dataclasses.replace(case, data=dataclasses.replace(case.data, training=()))
    for method, differs in (("paper", set()), ("improved", {"table.training"})):
        def variant(c, method=method):
            return dataclasses.replace(c, method=method)
        a, b = lineage.fingerprint(variant(with_extra)), lineage.fingerprint(variant(without))
        assert {k for k in a if a[k] != b[k]} == differs, method
    assert "table.training" in lineage.STAGE_DEPENDS["derive-drag"]
    assert not any("table.training" in deps for stage, deps in lineage.STAGE_DEPENDS.items()
                   if stage != "derive-drag")


# --- the case key: every problem one line, exit 2 -------------------------------------


@pytest.fixture(scope="module")
def extra_tables(tmp_path_factory):
    """Extra descent tables in a folder: good ones and broken copies."""
    folder = tmp_path_factory.mktemp("training")
    c = load_case(ROOT / "configs" / "b737-400.yaml")
    ref = idf.reference_thrust_model(c)
    fast = synthetic_descent(c, ref, FAST, 58000.0)
    heavy = synthetic_descent(c, ref, c.descent_schedule, 56000.0)
    write_table(folder / "fast.parquet", fast)
    write_table(folder / "heavy.parquet", heavy)
    write_table(folder / "no-rod.parquet", {k: v for k, v in fast.items() if k != "rod_ft_min"})
    write_table(folder / "no-weight.parquet",
                {k: v for k, v in fast.items() if k != "weight_kg"})
    write_table(folder / "no-time.parquet", {k: v for k, v in fast.items() if k != "time_min"})
    write_table(folder / "metres.parquet", {**fast, "altitude_ft": fast["altitude_ft"] * 0.3048})
    write_table(folder / "few-rows.parquet", {k: v[:4] for k, v in fast.items()})
    return folder


def entry(table: str, **more) -> dict:
    return {"phase": "descent", "table": table, **more}


BAD = [
    ("not-a-list", "fast.parquet", ["data.training: must be a list"]),
    ("entry-not-a-mapping", ["fast.parquet"],
     ["data.training[0]: must be a mapping, got str"]),
    ("unknown-phase", [entry("fast.parquet", phase="cruise")],
     ["data.training[0].phase: must be one of climb, descent, got 'cruise'"]),
    ("missing-phase", [{"table": "fast.parquet"}],
     ["data.training[0].phase: missing required key"]),
    ("missing-table-key", [{"phase": "descent"}],
     ["data.training[0].table: missing required key"]),
    ("unknown-key", [entry("heavy.parquet", weight_kg=56000)],
     ["data.training[0].weight_kg: unknown key; allowed here: isa_deviation_k, phase, "
      "schedule, table"]),
    ("isa-deviation-out-of-range", [entry("heavy.parquet", isa_deviation_k=80)],
     ["data.training[0].isa_deviation_k: must be between -40.0 and 40.0, got 80"]),
    ("isa-deviation-not-a-number", [entry("heavy.parquet", isa_deviation_k="warm")],
     ["data.training[0].isa_deviation_k: must be float, got 'warm'"]),
    ("file-not-found", [entry("heavy.parquet"), entry("nope.parquet")],
     ["data.training[1].table: file not found", "nope.parquet"]),
    ("schedule-bad-mach", [entry("fast.parquet", schedule={**FAST_YAML, "mach": 2.0})],
     ["data.training[0].schedule.mach: must be between 0.1 and 0.95, got 2.0"]),
    ("schedule-missing-key", [entry("fast.parquet", schedule={
        k: v for k, v in FAST_YAML.items() if k != "cas_kt"})],
     ["data.training[0].schedule.cas_kt: missing required key"]),
    ("schedule-not-a-mapping", [entry("fast.parquet", schedule="fast")],
     ["data.training[0].schedule: must be a mapping, got str"]),
    ("listed-twice", [entry("heavy.parquet"), entry("heavy.parquet")],
     ["data.training[1].table", "heavy.parquet is already data.training[0]; list each table "
      "once"]),
    ("the-primary-table", [entry("{descent}")],
     ["data.training[0].table", "descent.parquet is already data.descent"]),
    # the tables themselves, checked when derive-drag runs the identification
    ("no-rate-column", [entry("no-rod.parquet", schedule=FAST_YAML)],
     ["no-rod.parquet (data.training[0] of", "fits the table's rates: add a rod_ft_min column"]),
    ("descent-without-weight", [entry("no-weight.parquet", schedule=FAST_YAML)],
     ["no-weight.parquet (data.training[0] of", "no weight_kg column", "in weight_kg"]),
    ("no-time-column", [entry("no-time.parquet", schedule=FAST_YAML)],
     ["no-time.parquet", "missing required column 'time_min'"]),
    ("too-few-rows", [entry("few-rows.parquet", schedule=FAST_YAML)],
     ["few-rows.parquet: 4 row(s); a descent table needs at least 8 altitudes"]),
    ("altitudes-in-metres", [entry("metres.parquet", schedule=FAST_YAML)],
     ["metres.parquet: column 'altitude_ft'", "altitudes in metres"]),
    ("flown-on-another-schedule", [entry("fast.parquet")],
     ["fast.parquet: column 'altitude_ft': the table's tas_kt differs from the descent "
      "schedule's TAS", "is data.training[0].schedule in", "defaults to schedules.descent"]),
    ("a-descent-table-as-climb", [{"phase": "climb", "table": "heavy.parquet"}],
     ["heavy.parquet: weight", "a climb table needs at least 5 altitudes per weight"]),
]


def joint_case(folder: Path, training, name="case.yaml", flag=True) -> Path:
    raw = case_dict()
    raw["method"] = "improved" if flag else "paper"  # paper reads no extra table
    if isinstance(training, list):
        training = [{**e, "table": e["table"].format(descent=raw["data"]["descent"])}
                    if isinstance(e, dict) and "table" in e else e for e in training]
    raw["data"]["training"] = training
    return write_case(folder, raw, name)


@pytest.fixture(scope="module")
def build_copy(improved, tmp_path_factory):
    out = tmp_path_factory.mktemp("training-build") / "out"
    shutil.copytree(improved.out, out)
    return out


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(("kind", "training", "words"), BAD, ids=[b[0] for b in BAD])
def test_bad_training_entry_exits_2_with_one_line(kind, training, words, extra_tables,
                                                  build_copy):
    path = joint_case(extra_tables, training, f"{kind}.yaml")
    before = snapshot(build_copy)
    result = runner.invoke(app, ["derive-drag", "--config", str(path), "--out",
                                 str(build_copy), "-q"])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output
    message = " ".join(lines[0].split())
    for word in words:
        assert word in message, (word, message)
    assert snapshot(build_copy) == before


def test_the_tables_are_checked_only_when_the_identification_uses_them(extra_tables):
    """Without the flag a broken extra table is never read (the entry is still parsed)."""
    path = joint_case(extra_tables, [entry("no-rod.parquet")], "off.yaml", flag=False)
    c = load_case(path)
    from apm_cli import plausibility

    plausibility.check_tables(c, ["training"])  # nothing to check
    on = dataclasses.replace(c, method="improved")
    with pytest.raises(InputError, match="schedules.descent"):
        plausibility.check_tables(on, ["training"])
    with pytest.raises(ConfigError):
        load_case(joint_case(extra_tables, [entry("no-such.parquet")], "off2.yaml", flag=False))


# --- through the CLI, identification.json, lineage and apm run --------------------------


def test_derive_drag_fits_every_table_and_records_each(extra_tables, improved, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(improved.out, out)
    path = joint_case(extra_tables, [entry("heavy.parquet"),
                                     entry("fast.parquet", schedule=FAST_YAML)], "good.yaml")
    result = runner.invoke(app, ["derive-drag", "--config", str(path), "--out", str(out),
                                 "-q"])
    assert result.exit_code == 0, result.output
    rec = art.read_json(out / "identification.json")
    t = rec["tables"]
    c = load_case(path)
    n_climb = art.read_table(c.data.climb, "climb")["altitude_ft"].size
    n_descent = art.read_table(c.data.descent, "descent")["altitude_ft"].size
    assert [(x["key"], x["phase"], x["rows"]) for x in t] == [
        ("data.climb", "climb", n_climb), ("data.descent", "descent", n_descent),
        ("data.training[0]", "descent", 28), ("data.training[1]", "descent", 28)]
    assert [Path(x["path"]) for x in t[2:]] == [extra_tables / "heavy.parquet",
                                                extra_tables / "fast.parquet"]
    assert t[3]["schedule"] == FAST_YAML and t[2]["schedule"]["cas_kt"] == 250
    assert rec["rows"] == {"climb": n_climb, "descent": n_descent + 56}
    assert all(np.isfinite(x["rms_ft_min"]) and x["rms_ft_min"] > 0 for x in t)
    inputs = {Path(i["path"]) for i in rec["provenance"]["inputs"]}
    assert {extra_tables / "heavy.parquet", extra_tables / "fast.parquet"} <= inputs
    _, meta = art.read_parquet(out / "drag_points.parquet")
    assert {extra_tables / "heavy.parquet", extra_tables / "fast.parquet"} <= {
        Path(i["path"]) for i in meta["provenance"]["inputs"]}
    # what each extra table adds: the primary tables, each extra one alone, all of them
    eff = rec["table_effects"]
    assert [e["tables"].split(" ")[:2] for e in eff] == [
        ["primary", "tables"], ["+", "data.training[0]"], ["+", "data.training[1]"],
        ["all", "tables"]]
    assert [e["rows"] for e in eff] == [n_climb + n_descent, n_climb + n_descent + 28,
                                        n_climb + n_descent + 28, n_climb + n_descent + 56]
    assert eff[-1]["condition_idle_free"] == pytest.approx(
        rec["identifiability"]["condition_number"], rel=1e-9)  # "all" is the fit itself
    primary = idf.fit(idf.case_problem(c, store.load_reference_thrust(c, out),
                                       idf.settings_for(c), extra=[]))
    assert eff[0]["condition_idle_free"] == pytest.approx(
        idf.identifiability(primary)["condition_number"], rel=1e-9)
    for e in eff:
        assert e["condition_idle_fixed"] <= e["condition_idle_free"] * (1 + 1e-9)
        assert e["idle_plus_0_01"]["rms_ft_min"][1] > e["idle_plus_0_01"]["rms_ft_min"][0]


def test_apm_run_reruns_the_identification_when_an_extra_table_changes(tmp_path, case,
                                                                       reference):
    folder = tmp_path / "case"
    folder.mkdir()
    heavy = write_table(folder / "heavy.parquet",
                        synthetic_descent(case, reference, case.descent_schedule, 56000.0))
    raw = case_dict()
    raw["ga"]["profile"] = str(light_profile(folder))
    raw["data"]["training"] = [entry("heavy.parquet")]
    c = load_case(write_case(folder, raw))
    out = tmp_path / "out"

    def statuses():
        return {r["stage"]: r["status"] for r in run.run_method(c, out, c.ga_settings())}

    assert set(statuses().values()) == {"ran"}
    assert set(statuses().values()) == {"skipped"}
    first = art.read_json(out / "identification.json")

    # Another mass in the extra table: the identification and everything after it rerun.
    write_table(heavy, synthetic_descent(case, reference, case.descent_schedule, 57000.0))
    with pytest.raises(InputError, match="the data.training tables"):
        store.read_artefact(out, "identification.json", "derive-drag", c)  # as fit-drag
    s = statuses()
    assert [n for n, v in s.items() if v == "skipped"] == ["fit-thrust", "fit-altitude",
                                                           "fit-velocity"], s
    again = art.read_json(out / "identification.json")
    assert again["tables"][2]["mass_kg"][1] == 57000.0 != first["tables"][2]["mass_kg"][1]
    assert set(statuses().values()) == {"skipped"}


# --- the report section ------------------------------------------------------------------


def test_report_section_shows_each_table_and_the_weakest_direction(case, reference):
    from apm_cli.report import identification as section

    climb = synthetic_climb(case, reference)
    descent = synthetic_descent(case, reference, case.descent_schedule, 50000.0)
    fast = synthetic_descent(case, reference, FAST, 58000.0)
    extra = [idf.TableSource("descent", fast, FAST, "/somewhere/fast.parquet",
                             "data.training[0]")]
    rec = idf.record(idf.fit(idf.case_problem(case, reference, SETTINGS, climb, descent,
                                              extra)))
    md, page = section.markdown(rec), section.html(rec)
    rows = section.table_cells(rec)
    assert [r[:3] for r in rows] == [["data.climb", "climb.parquet", "climb"],
                                     ["data.descent", "descent.parquet", "descent"],
                                     ["data.training[0]", "fast.parquet", "descent"]]
    assert rows[2][3] == "250 / 280 kt / M0.78" and rows[2][4] == "28"
    assert "/somewhere" not in md + page  # file names only
    study = rec["identifiability"]
    for text in (md, page):
        assert f"{study['condition_number']:,.0f}" in text
        assert ", ".join(f"{x:.4g}" for x in study["singular_values_ft_min"]) in text
        weakest = max(study["weakest_direction"].items(), key=lambda kv: abs(kv[1]))
        assert f"{weakest[0]} {weakest[1]:+.3f}" in text
        assert f"{rec['identifiability_idle_fixed']['condition_number']:,.0f}" in text


@pytest.mark.slow
def test_report_of_a_build_with_extra_tables(extra_tables, improved, tmp_path):
    """The whole report on a build whose identification fitted an extra table: errors.md
    and report.html carry its section."""
    from apm_cli import report, stages

    out = tmp_path / "out"
    shutil.copytree(improved.out, out)
    c = load_case(joint_case(extra_tables, [entry("fast.parquet", schedule=FAST_YAML)],
                             "report.yaml"))
    settings = c.ga_settings()
    stages.derive_drag(c, out)
    stages.fit_drag(c, out, settings)
    stages.fit_fuel(c, out, settings)
    stages.predict_climb(c, out)
    stages.predict_descent(c, out, settings)
    report.build(c, out)
    md = (out / "report" / "errors.md").read_text()
    page = (out / "report" / "report.html").read_text()
    assert "## Joint identification" in md and "<h2>Joint identification</h2>" in page
    for text in (md, page):
        assert "data.training[0]" in text and "fast.parquet" in text
    assert page.index("<h2>Joint identification</h2>") < page.index("<h2>Figures</h2>")
