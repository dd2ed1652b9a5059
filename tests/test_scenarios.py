"""Scenarios (issue 12): training conditions reproduce the table re-prediction, a synthetic
APM against an independent integration, bad scenario files, recorded extrapolations."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import absolute_data
from scipy.integrate import solve_ivp
from test_pipeline import CONFIG, build
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli import atmosphere as isa
from apm_cli import isa_deviation as dev
from apm_cli import scenarios as sc
from apm_cli.cli import app
from apm_cli.errors import InputError
from apm_cli.models.drag import DragPolar
from apm_cli.models.thrust import DEFAULT_SCALES, ThrustModel
from apm_cli.models.thrust_temperature import thrust_temperature_factor
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import m_s_to_kt

ROOT = Path(__file__).resolve().parents[1]
CLIMB = ROOT / "datasets" / "b737-400" / "climb.parquet"
DESCENT = ROOT / "datasets" / "b737-400" / "descent.parquet"
TRAIN_CLIMB = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280, "mach": 0.74}
TRAIN_DESCENT = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 250,
                 "mach": 0.74}


def write_scenarios(path: Path, items: list[dict]) -> Path:
    path.write_text(yaml.safe_dump({"scenarios": items}, sort_keys=False))
    return path


# --- training conditions ------------------------------------------------------------------


def test_training_conditions_reproduce_the_table_reprediction(tmp_path_factory, tmp_path):
    """The table's own schedule, weights and levels as a scenario: the same bits as
    predict-climb/predict-descent (one engine), measured from the start level."""
    b = build("improved", tmp_path_factory)
    f = write_scenarios(tmp_path / "train.yaml", [
        {"name": "train-climb", "phase": "climb", "schedule": TRAIN_CLIMB,
         "levels_ft": {"from": 10000, "to": 36000, "step": 1000}, "reference": str(CLIMB)},
        {"name": "train-descent", "phase": "descent", "schedule": TRAIN_DESCENT,
         "levels_ft": {"from": 37000, "to": 10000, "step": 1000}, "reference": str(DESCENT)},
    ])
    out = tmp_path / "out"
    for name in ("thrust.json", "drag.json", "altitude_climb.json", "descent_errors.json",
                 "fuel.json", "identification.json", "bands.json"):
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes((b.out / name).read_bytes())
    shutil.copytree(b.out / ".apm", out / ".apm")  # the stages' manifests (lineage)
    s_climb = sc.run(b.case, out, f, "climb")
    s_desc = sc.run(b.case, out, f, "descent")
    climb, _ = art.read_parquet(out / "scenarios" / "train-climb.parquet")
    table, _ = art.read_parquet(b.out / "climb_prediction.parquet")
    assert climb["time_pred_min"].size == table["time_pred_min"].size == 297
    top, first = (table["mass_kg"][table["altitude_ft"] == h] for h in (36000, 10000))
    assert np.all(first - top > 100.0)  # the fuel model's masses: the mass loop is compared

    def start(col):  # the table's value at each weight's start level, per row
        return np.repeat(table[col][table["altitude_ft"] == 10000], 27)

    eq = np.testing.assert_array_equal
    eq(start("time_min") + climb["time_pred_min"], table["time_pred_min"])
    # The same band (issue 26), to 1e-6 of the time: the members fly the point's masses,
    # the scenario's interpolated from its nodes to the levels (1e-7 measured).
    for col in ("time_pred_p05_min", "time_pred_p95_min"):
        np.testing.assert_allclose(start("time_min") + climb[col], table[col], rtol=1e-6)
    eq(start("fuel_kg") + climb["fuel_pred_kg"], table["fuel_pred_kg"])
    eq(start("distance_nm") + climb["distance_pred_nm"], table["distance_pred_nm"])
    eq(climb["weight_kg"], start("mass_kg"))
    for col in ("mass_kg", "roc_pred_ft_min", "cl", "cd", "thrust_n", "mach", "climb_factor"):
        eq(climb[col], table[col], err_msg=col)
    eq(climb["tas_kt"], m_s_to_kt(table["tas_m_s"]))

    descent, _ = art.read_parquet(out / "scenarios" / "train-descent.parquet")
    dtab, _ = art.read_parquet(b.out / "descent_prediction.parquet")
    for col in ("fuel_pred_kg", "distance_pred_nm", "rod_pred_ft_min", "cl", "cd", "thrust_n",
                "throttle"):
        eq(descent[col], dtab[col][::-1], err_msg=col)  # the table by altitude ascending
    eq(descent["mass_kg"], dtab["weight_kg"][::-1])
    t = dtab["time_pred_min"][::-1]  # time to 1,500 ft: from the top, the same to 1e-12
    np.testing.assert_allclose(descent["time_pred_min"], t[0] - t, rtol=0, atol=1e-12)

    summary = json.loads((out / "scenarios" / "summary.json").read_text())
    by = {e["scenario"]: e for e in summary["scenarios"]}
    assert set(by) == {"train-climb", "train-descent"}
    # Statistics exclude the start level: 11 weights x 26 levels, 27 descent levels.
    assert by["train-climb"]["stats"]["n"] == 11 * 26
    assert by["train-descent"]["stats"]["n"] == 27
    assert s_climb["scenarios"][0]["stats"] == by["train-climb"]["stats"]
    assert s_desc["scenarios"][0]["mass_along_path"].startswith("start mass less")


# --- synthetic APM against an independent integration ------------------------------------


def synthetic_models(dt_k: float):
    # Eq. (4) per engine: T [lbf] = (0.16 - 0.2 h_n - 0.03 M) / 1e-5, h_n = h_ft * 1e-5.
    coef = np.array([0.16, -0.2, -0.03, 0.0, 0.0, 0.0])
    thrust = ThrustModel(coef, dict(DEFAULT_SCALES), (0.0, 0.9), (0.0, 45000.0), "takeoff",
                         1.0, 1.0, 35000.0, 2)
    pc = np.zeros(15)
    pc[0], pc[2], pc[6] = 0.021, 0.012, 0.046  # a4 (C_D0), c4 (M^2), a6 (C_L^2)
    polar = DragPolar("ccdrdp", pc, (0.0, 2.0), (0.0, 1.0))
    return sc.ApmModels(thrust, polar, 91.04, 50.0, False, (30000.0, 70000.0), None, None,
                        None, 10.0, 0.006)


def independent_climb(schedule, dt_k, mass_kg, levels_ft):
    """Time and still-air distance to each level by solve_ivp over time (rtol 1e-11),
    with dV/dHp by central differences: shares nothing with the quadrature but the ISA."""
    g, s = isa.G0, 91.04

    def tas(hp_m):
        t = isa.temperature_k(hp_m) + dt_k
        return schedule.mach_number(hp_m) * np.sqrt(isa.GAMMA * isa.R_AIR * t)

    def rhs(_t, y):
        hp = y[0]
        m = float(schedule.mach_number(hp))
        v = float(tas(hp))
        # forward difference: the start level is the transition altitude (CAS steps there)
        dv = (-3 * float(tas(hp)) + 4 * float(tas(hp + 0.01)) - float(tas(hp + 0.02))) / 0.02
        h_ft = hp / 0.3048
        thrust = 2 * (0.16 - 0.2 * h_ft * 1e-5 - 0.03 * m) / 1e-5 * 4.4482216152605
        thrust *= 1.0 - min(max(0.006 * (dt_k - 10.0), 0.0), 0.4)
        q = 0.7 * float(isa.pressure_pa(hp)) * m * m
        ratio = float(isa.temperature_k(hp)) / (float(isa.temperature_k(hp)) + dt_k)
        gamma = 0.0
        for _ in range(30):
            cl = mass_kg * g * np.cos(gamma) / (q * s)
            drag = (0.021 + 0.012 * m * m + 0.046 * cl * cl) * q * s
            # (T - D) V / (m g) = dh/dt + (V/g) dV/dHp dHp/dt, dHp/dt = dh/dt * ratio
            dhdt = (thrust - drag) * v / (mass_kg * g) / (1.0 + v / g * dv * ratio)
            gamma = np.arcsin(dhdt / v)
        return [dhdt * ratio, v * np.cos(gamma)]

    h_m = np.asarray(levels_ft) * 0.3048
    events = []
    for level in h_m[1:]:
        ev = (lambda lv: (lambda t, y: y[0] - lv))(level)
        ev.terminal = False
        events.append(ev)
    sol = solve_ivp(rhs, (0.0, 4000.0), [h_m[0], 0.0], method="DOP853", rtol=1e-11,
                    atol=1e-9, events=events, max_step=5.0)
    t = [0.0] + [float(e[0]) / 60.0 for e in sol.t_events]
    x = [0.0] + [float(y[0][1]) / 1852.0 for y in sol.y_events]
    return np.array(t), np.array(x)


@pytest.mark.parametrize("dt_k", [0.0, 15.0])
def test_synthetic_apm_matches_independent_integration(dt_k):
    """An off-table scenario (300 KCAS / M0.78 through the crossover and the tropopause,
    ISA and ISA+15) with a known polar and thrust: times within 1e-6 min and distances
    within 1e-5 NM of an independent ODE integration over time."""
    schedule = SpeedSchedule(250.0, 10000.0, 300.0, 0.78)
    levels = [float(h) for h in range(10000, 38001, 2000)]
    s = sc.Scenario("synthetic", "climb", schedule, dt_k, tuple(levels), (52000.0,), None,
                    Path("synthetic.yaml"))
    res = sc.predict_scenario(synthetic_models(dt_k), s)
    t_ref, x_ref = independent_climb(schedule, dt_k, 52000.0, levels)
    assert res["stops"] == []
    assert t_ref[-1] > 10.0  # a real climb, not a trivial one
    np.testing.assert_allclose(res["columns"]["time_pred_min"], t_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(res["columns"]["distance_pred_nm"], x_ref, rtol=0, atol=1e-5)


def test_isa_deviation_conventions():
    """Pressure unchanged, T = T_ISA + dT, CAS <-> Mach and the crossover unchanged, TAS
    from the real temperature (250 KCAS at 10,000 ft, ISA+15: 296.7 kt, not openap's
    286.9), and the hot day's thrust flat-rated to the corner then lapsing."""
    s = SpeedSchedule(250.0, 10000.0, 250.0, 0.74)
    h = 10000 * 0.3048
    assert float(dev.schedule_tas_m_s(s, h, 15.0)) / (1852 / 3600) == pytest.approx(296.66,
                                                                                    abs=0.01)
    assert float(dev.schedule_mach(s, h)) == pytest.approx(float(s.mach_number(h)))
    assert float(dev.density_kg_m3(h, 15.0)) < float(isa.density_kg_m3(h))
    assert float(dev.temperature_ratio(h, 15.0)) == pytest.approx(
        float(isa.temperature_k(h)) / (float(isa.temperature_k(h)) + 15.0))
    assert float(thrust_temperature_factor(-15.0)) == 1.0
    assert float(thrust_temperature_factor(10.0)) == 1.0
    assert float(thrust_temperature_factor(20.0)) == pytest.approx(1 - 0.006 * 10)
    assert float(thrust_temperature_factor(200.0)) == pytest.approx(0.6)


def test_heavy_weight_stops_with_a_message_keeping_its_rows():
    schedule = SpeedSchedule(250.0, 10000.0, 300.0, 0.78)
    levels = tuple(float(h) for h in range(10000, 45001, 1000))
    s = sc.Scenario("heavy", "climb", schedule, 0.0, levels, (52000.0, 90000.0), None,
                    Path("x.yaml"))
    res = sc.predict_scenario(synthetic_models(0.0), s)
    assert len(res["stops"]) >= 1 and "90,000 kg: cannot climb past" in res["stops"][-1]
    heavy = res["columns"]["weight_kg"] == 90000.0
    assert 1 <= heavy.sum() < len(levels)
    assert np.all(np.isfinite(res["columns"]["time_pred_min"][heavy]))


# --- extrapolation recorded -------------------------------------------------------------


def test_offtable_scenario_records_its_extrapolations(tmp_path_factory, tmp_path):
    b = build("improved", tmp_path_factory)
    f = write_scenarios(tmp_path / "s.yaml", [
        {"name": "hot-heavy", "phase": "climb", "isa_deviation_k": 15,
         "schedule": {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 300,
                      "mach": 0.80},
         "start": {"weights_kg": [64000]}, "levels_ft": [10000, 20000, 30000, 36000]}])
    s = sc.run(b.case, b.out, f, "climb", write=False)
    got = {(x["model"], x["quantity"]): x for x in s["scenarios"][0]["extrapolations"]}
    # the start mass, and below it the fuel model's burn to 36,000 ft (improved.fuel_model;
    # 1,740 kg on the bundled build at the temperature law its warm table fitted; at
    # 66,000 kg, or M0.81, it stops below 36,000 ft)
    lo, hi = got[("climb table", "mass")]["used"]
    assert hi == 64000.0 and 64000.0 - 2200.0 < lo < 64000.0 - 1300.0
    # faster than every training table (the case's climbs reach M0.79: issue 25)
    assert got[("polar", "Mach")]["used"][1] == pytest.approx(0.80)
    assert got[("polar", "Mach")]["fitted"][1] == pytest.approx(0.79)
    assert got[("thrust", "ISA deviation")]["used"] == [15.0, 15.0]
    assert len(s["warnings"]) == len(got)
    with pytest.raises(InputError, match="--strict: .*extrapolation"):
        sc.run(b.case, b.out, f, "climb", strict=True, write=False)


def test_table_repredictions_record_extrapolation(paper_method):
    """The descent at 250 KCAS flies below the Mach range of the polar fitted to the climb's
    drag points (the paper's; improved's identified polar is fitted on the descents too;
    issue 15.4): recorded with the fitted range and the range used."""
    b = paper_method
    rec = art.read_json(b.out / "descent_errors.json")["extrapolations"]
    mach = next(x for x in rec if (x["model"], x["quantity"]) == ("polar", "Mach"))
    assert mach["used"][0] < mach["fitted"][0] - 0.02
    assert "extrapolations" in art.read_json(b.out / "climb_errors.json")


# --- bad scenario input -------------------------------------------------------------------

GOOD = {"name": "s1", "phase": "climb", "schedule": dict(TRAIN_CLIMB),
        "start": {"altitude_ft": 10000, "weights_kg": [50000]},
        "levels_ft": {"from": 10000, "to": 30000, "step": 1000}}


def _bad(**change):
    item = json.loads(json.dumps(GOOD))
    for k, v in change.items():
        if "." in k:
            a, b = k.split(".")
            item[a][b] = v
        else:
            item[k] = v
    return item


@pytest.mark.parametrize("item, key, words", [
    (_bad(colour="red"), "colour", "unknown key"),
    (_bad(**{"schedule.mach": 0.40}), "schedule.mach", "below the Mach of 280 KCAS"),
    (_bad(**{"start.weights_kg": [50000, -3]}), "start.weights_kg", "> 0"),
    (_bad(levels_ft=[10000, 12000, 11000]), "levels_ft", "monotone"),
    (_bad(reference="nowhere/climb.parquet"), "reference", "file not found"),
])
def test_bad_scenario_exits_2_with_one_line(tmp_path, item, key, words):
    f = write_scenarios(tmp_path / "bad.yaml", [item])
    result = CliRunner().invoke(app, ["predict-climb", "--config", str(CONFIG), "--out",
                                      str(tmp_path / "out"), "--scenario", str(f)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"{f}: scenario s1: {key}: "), lines[0]
    assert words in lines[0]
    assert "Traceback" not in result.output


def test_cli_scenario_warns_in_yellow_and_strict_exits_2(tmp_path_factory, tmp_path):
    b = build("improved", tmp_path_factory)
    f = write_scenarios(tmp_path / "s.yaml", [dict(GOOD, start={"weights_kg": [66000]})])
    args = ["predict-climb", "--config", str(CONFIG), "--out", str(b.out), "--scenario",
            str(f)]
    ok = CliRunner().invoke(app, args + ["--json"])
    assert ok.exit_code == 0, ok.output
    assert "s1: outside the fitted range: climb table mass: fitted" in ok.stderr
    assert json.loads(ok.stdout)["scenarios"][0]["scenario"] == "s1"
    assert (b.out / "scenarios" / "s1.parquet").is_file()
    strict = CliRunner().invoke(app, args + ["--strict"])
    assert strict.exit_code == 2
    assert strict.stderr.strip().splitlines()[-1].startswith("--strict: 1 extrapolation(s)")


def test_case_thrust_temperature_parameters_are_validated(tmp_path):
    from apm_cli.config import load_case
    from apm_cli.errors import ConfigError

    raw = yaml.safe_load(CONFIG.read_text())
    raw["engines"]["temperature"] = {"corner_k": 12, "lapse_per_k": -1}
    absolute_data(raw["data"], CONFIG.parent)
    raw["ga"]["profile"] = str((CONFIG.parent / raw["ga"]["profile"]).resolve())
    p = tmp_path / "case.yaml"
    p.write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="engines.temperature.lapse_per_k: must be between"):
        load_case(p)
    raw["engines"]["temperature"] = {"corner_k": 12, "lapse_per_k": 0.01}
    p.write_text(yaml.safe_dump(raw))
    e = load_case(p).engines
    assert (e.temperature_corner_k, e.temperature_lapse_per_k) == (12.0, 0.01)


def test_a_sampled_speed_profile_flies_like_its_schedule():
    """The engine's recorded-profile input (predict.SampledSpeed, for apm validate): the
    training schedule sampled every 500 ft as CAS and Mach flies the schedule's climb
    (times within 1e-3 min over 10,000..36,000 ft, measured 1.2e-4: the Mach is linear
    between the samples of a constant CAS; its Mach exactly above the crossover)."""
    from apm_cli import predict

    schedule = SpeedSchedule(250.0, 10000.0, 280.0, 0.74)
    h = np.arange(10000.0, 36001.0, 500.0)
    h_m = h * 0.3048
    cas = np.where(schedule.on_mach(h_m), 400.0, 280.0)  # CAS where the Mach does not bind
    speed = predict.SampledSpeed(tuple(h), cas_kt=tuple(cas),
                                 mach=tuple(np.where(schedule.on_mach(h_m), 0.74, 0.95)))
    above = h_m > schedule.crossover_altitude_m + 200.0
    np.testing.assert_allclose(speed.mach_number(h_m[above]), 0.74, rtol=0, atol=1e-15)
    models = synthetic_models(0.0)
    levels = np.arange(10000.0, 36001.0, 2000.0)
    crossover = float(schedule.crossover_altitude_m / 0.3048)
    times = []
    for sp, breaks in ((schedule, (crossover,)), (speed, speed.breaks_ft)):
        leg = predict.Leg(sp, levels, breaks_ft=(*breaks, 36089.24), step_ft=50.0,
                          extrapolate=True)
        t, fuel, dist = predict.integrals(predict.fly(models, leg, np.array([52000.0])))
        assert fuel is None and np.all(np.diff(dist[0]) > 0)
        times.append(t[0])
    assert times[0][-1] > 8.0  # a real climb
    np.testing.assert_allclose(times[1], times[0], rtol=0, atol=1e-3)
    with pytest.raises(InputError, match="ascending"):
        predict.SampledSpeed((1000.0, 1000.0), mach=(0.5, 0.5))
