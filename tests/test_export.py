"""apm export: BADA 3 files (pyBADA, BlueSky) and OpenAP model files from the session build.

Fast tier: the writer's fixed-width format, the projection and export.json, bad input.
Slow tier (pybada, openap, bluesky from the [export] extra; skipped with the reason when
absent): pyBADA and BlueSky read back what apm wrote, pyBADA flies the case's climb and
descent schedules against apm's predictions, the OpenAP adapter's drag is apm's."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from conftest import CONFIG
from typer.testing import CliRunner

from apm_cli import artefacts as art
from apm_cli.cli import app
from apm_cli.export import bada3

runner = CliRunner()


@pytest.fixture(scope="module")
def exported(improved, tmp_path_factory):
    """The session build exported as BADA 3 files (through the CLI) and for OpenAP."""
    root = tmp_path_factory.mktemp("export")
    for fmt in ("bada3", "openap"):
        result = runner.invoke(app, ["export", "--config", str(CONFIG), "--out",
                                     str(improved.out), "--format", fmt, "--to",
                                     str(root / fmt)])
        assert result.exit_code == 0, result.output
    return root, improved


def cd_lines(path):
    return [ln for ln in path.read_text(encoding="latin-1").splitlines()
            if ln.startswith("CD")]


def columns(line: str, fmt: str) -> list[str]:
    """The fields of a fixed-width line by a BlueSky-style format ('CD, 2X, 3X, 10F, ...'):
    nX skips n characters, nF/nI/nS reads n."""
    pos, out = 2, []
    for tok in fmt.replace(",", " ").split()[1:]:
        n, kind = int(tok[:-1]), tok[-1].upper()
        if kind != "X":
            out.append(line[pos:pos + n])
        pos += n
    return out


# --- the writer ---------------------------------------------------------------------------


@pytest.mark.parametrize("x", [58.0, 0.0, -38.85, 1.409e-10, -1.409e-10, 90848.6096, 0.0198126,
                               50045.2311, -2.5e-12, 123456789.0, 0.74])
def test_field_is_ten_characters_and_keeps_five_figures(x):
    s = bada3.field(x)
    assert len(s) == 10 and s.strip() == s.lstrip()
    assert float(s) == pytest.approx(x, rel=5e-5, abs=0.0)


def test_field_writes_bada_notation_where_it_is_exact():
    assert bada3.field(58.0) == ".58000E+02"
    assert bada3.field(0.0) == ".00000E+00"


def test_every_data_line_ends_with_space_slash(exported):
    root, _ = exported
    for name in ("B737__.OPF", "B737__.APF", "BADA.GPF", "SYNONYM.NEW"):
        lines = cd_lines(root / "bada3" / name)
        assert lines, name
        bad = [ln for ln in lines if not ln.endswith(" /")]
        assert bad == [], name
        widths = {len(ln) for ln in (root / "bada3" / name).read_text().splitlines()
                  if ln.startswith(("CD", "CC ", "FI"))}
        assert len(widths) == 1, (name, widths)  # one fixed width per file


def test_opf_fields_sit_in_bada_columns(exported):
    root, _ = exported
    rec = json.loads((root / "bada3" / "export.json").read_text())
    c = rec["coefficients"]
    lines = cd_lines(root / "bada3" / "B737__.OPF")
    actype = columns(lines[0], "CD, 3X, 6S, 9X, 1I, 12X, 9S, 17X, 1S")
    assert [x.strip() for x in actype] == ["B737__", "2", "Jet", "M"]
    five = "CD, 2X, 3X, 10F, 3X, 10F, 3X, 10F, 3X, 10F, 3X, 10F"
    assert [float(x) for x in columns(lines[1], five)][2] == pytest.approx(68.038)
    cr = [float(x) for x in columns(lines[4], "CD, 15X, 3X, 10F, 3X, 10F, 3X, 10F")]
    assert cr[1:] == [c["CD0"], c["CD2"]]
    # the data lines in BADA's order: actype, mass, envelope, aero (1 + 5 configurations +
    # spoiler, gear, brakes: 6 lines), thrust (3), fuel (3), ground
    thrust = [float(x) for x in columns(lines[15], five)]
    assert thrust == [c[k] for k in ("Ctc1", "Ctc2", "Ctc3", "Ctc4", "Ctc5")]
    des = [float(x) for x in columns(lines[16], five)]
    assert des[:3] == [c["Ctdes_low"], c["Ctdes_high"], c["Hp_des"]]
    two = "CD, 2X, 3X, 10F, 3X, 10F"
    assert [float(x) for x in columns(lines[18], two)] == [c["Cf1"], c["Cf2"]]
    assert [float(x) for x in columns(lines[19], two)] == [c["Cf3"], c["Cf4"]]
    assert len(lines) == 22


def test_apf_and_synonym_carry_the_case_schedule_and_code(exported):
    root, _ = exported
    lines = cd_lines(root / "bada3" / "B737__.APF")
    fmt = "CD, 25X, 3I, 1X, 3I, 1X, 2I, 10X, 3I, 1X, 3I, 1X, 2I, 2X, 2I, 1X, 3I, 1X, 3I"
    for ln in lines[1:]:
        assert [int(x) for x in columns(ln, fmt)] == [250, 280, 74, 280, 280, 74, 74, 250, 250]
    syn = columns(cd_lines(root / "bada3" / "SYNONYM.NEW")[0],
                  "CD, 1X, 1S, 1X, 4S, 3X, 18S, 1X, 25S, 1X, 6S, 2X, 1S")
    assert [syn[1], syn[4]] == ["B737", "B737__"]
    assert "BADA Release:" in (root / "bada3" / "ReleaseSummary").read_text()


# --- projection and export.json -------------------------------------------------------------


def test_export_json_reports_each_part(exported):
    root, build = exported
    rec = json.loads((root / "bada3" / "export.json").read_text())
    assert rec["format"] == "bada3" and rec["code"] == "B737"
    assert set(rec["files"]) | {"export.json"} == {p.name for p in (root / "bada3").iterdir()}
    for name, sha in rec["artefacts"].items():
        assert sha == art.sha256_file(build.out / name)
    parts = rec["projection_error"]
    assert {"thrust", "cd", "idle_thrust", "fuel_flow", "idle_fuel_flow"} <= set(parts)
    for e in parts.values():
        assert 0 <= e["rms_pct"] <= e["max_pct"] and e["n"] > 0
    # measured on the bundled B737-400 (docs/export.md): thrust 0.81 % RMS, C_D 0.07 %;
    # BADA's times on apm's states (what pyBADA's round trip meets, below): 0.81 % / 0.77 %
    assert parts["thrust"]["rms_pct"] < 1.5 and parts["cd"]["rms_pct"] < 0.5
    assert parts["fuel_flow"]["rms_pct"] < 1.5
    assert parts["climb_time"]["max_pct"] <= 1.0 and parts["descent_time"]["max_pct"] <= 1.5
    assert {"case", "projected", "placeholder"} == set(rec["fields"])
    assert rec["envelope"]["climb"]["rows"] == 297


def test_projection_minimises_the_time_errors(exported):
    """Moving Ctc1, Ctc3 or an idle fraction either way from the projection raises the sum of
    squared relative time errors it minimises (the climbs' for the thrust, the descent's for
    the idle), and those errors are what export.json reports."""
    from apm_cli.export import envelope
    root, build = exported
    env = envelope.load(build.case, build.out)
    s = build.case.aircraft.wing_area_m2
    c, errors = bada3.project(env, s)

    def cost(key, k):
        cc = {**c, key: c[key] * k}
        if key.startswith("Ctdes"):
            return np.sum(bada3.time_error_pct(cc, env["paths"]["descent"], s, descent=True)**2)
        return sum(np.sum(bada3.time_error_pct(cc, p, s)**2) for p in env["paths"]["climb"])

    for key in ("Ctc1", "Ctc3", "Ctdes_low", "Ctdes_high"):
        assert cost(key, 1.0) < cost(key, 1.002) and cost(key, 1.0) < cost(key, 0.998), key
    rec = json.loads((root / "bada3" / "export.json").read_text())
    assert rec["projection_error"]["climb_time"] == pytest.approx(errors["climb_time"])
    assert errors["climb_time"]["n"] == 297 - 11 and errors["climb_time"]["unreached"] == 0


def test_export_is_deterministic(exported, tmp_path):
    root, build = exported
    result = runner.invoke(app, ["export", "--config", str(CONFIG), "--out", str(build.out),
                                 "--to", str(tmp_path / "again")])
    assert result.exit_code == 0, result.output
    rec = json.loads((root / "bada3" / "export.json").read_text())
    for part, e in rec["projection_error"].items():  # the terminal shows every part
        assert f"{part:<16}{e['rms_pct']:9.3f}{e['max_pct']:9.3f}" in result.output
    for p in (root / "bada3").iterdir():
        assert (tmp_path / "again" / p.name).read_bytes() == p.read_bytes(), p.name


def test_openap_export_holds_apm_models(exported):
    from apm_cli.adapters import openap as adapter
    root, build = exported
    m = adapter.load(root / "openap")
    rec = json.loads((root / "openap" / "export.json").read_text())
    assert rec["projection_error"]["openap_form_cd"]["max_pct"] > 0  # its wave term differs
    assert m["wing_area_m2"] == build.case.aircraft.wing_area_m2
    # the climb thrust with the identification's Mach terms, the idle's without (predict's)
    from apm_cli import store
    climb = store.load_thrust(build.case, build.out)
    assert (m["thrust"].mach_values, m["thrust"].mach_form) == (climb.mach_values,
                                                                 climb.mach_form)
    from apm_cli.models import physical as phys
    assert phys.idle_thrust(m["thrust"]).mach_values == store.load_thrust(
        build.case, build.out, "descent").mach_values == ()


# --- bad input ---------------------------------------------------------------------------


@pytest.mark.parametrize("args, says", [
    (["--format", "bada4"], "--format: must be one of bada3, openap"),
    (["--code", "b737-400"], "--code: 1 to 4 capital letters"),
])
def test_bad_option_exits_2_with_one_line(exported, tmp_path, args, says):
    _, build = exported
    result = runner.invoke(app, ["export", "--config", str(CONFIG), "--out", str(build.out),
                                 "--to", str(tmp_path / "x"), *args])
    assert result.exit_code == 2
    assert says in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists() and list(tmp_path.iterdir()) == []


def test_no_build_exits_2_and_writes_nothing(tmp_path):
    result = runner.invoke(app, ["export", "--config", str(CONFIG), "--out",
                                 str(tmp_path / "empty"), "--to", str(tmp_path / "x")])
    assert result.exit_code == 2
    assert "identification.json: missing; run `apm derive-drag" in result.output
    assert not (tmp_path / "x").exists()


def test_occupied_folder_is_refused(exported, tmp_path):
    _, build = exported
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "mine.txt").write_text("keep")
    result = runner.invoke(app, ["export", "--config", str(CONFIG), "--out", str(build.out),
                                 "--to", str(tmp_path / "x")])
    assert result.exit_code == 2 and "is not an apm export folder" in result.output
    assert [p.name for p in (tmp_path / "x").iterdir()] == ["mine.txt"]


# --- slow: the tools read and fly what apm wrote ---------------------------------------------


def _sig5(a: float, b: float) -> bool:
    return a == b or (b != 0 and abs(a / b - 1) <= 5e-5)


@pytest.fixture(scope="module")
def bada_aircraft(exported):
    pytest.importorskip("pyBADA", reason="pybada (the [export] extra) is not installed")
    from pyBADA.badaAircraft import BadaAircraft

    root, _ = exported
    return BadaAircraft(badaFamily="BADA3", badaVersion="apm", acName="B737",
                        filePath=str(root / "bada3"))


@pytest.mark.slow
def test_pybada_reads_what_apm_wrote(exported, bada_aircraft):
    root, _ = exported
    c = json.loads((root / "bada3" / "export.json").read_text())["coefficients"]
    ac = bada_aircraft
    parsed = {"Ctc1": ac.Ct[0], "Ctc2": ac.Ct[1], "Ctc3": ac.Ct[2], "Ctc4": ac.Ct[3],
              "Ctc5": ac.Ct[4], "CD0": ac.CD0["CR"], "CD2": ac.CD2["CR"],
              "Ctdes_low": ac.CTdeslow, "Ctdes_high": ac.CTdeshigh, "Hp_des": ac.HpDes,
              "Cf1": ac.Cf[0], "Cf2": ac.Cf[1], "Cf3": ac.CfDes[0], "Cf4": ac.CfDes[1]}
    assert all(_sig5(parsed[k], c[k]) for k in parsed), {k: (parsed[k], c[k]) for k in parsed}
    assert ac.engineType == "JET" and ac.numberOfEngines == 2 and ac.S == 91.04
    assert (ac.V2["cl"], ac.M["cl"]) == (pytest.approx(280 * 1852 / 3600), 0.74)


@pytest.mark.slow
def test_bluesky_parser_reads_what_apm_wrote(exported):
    bs = pytest.importorskip("bluesky", reason="bluesky-simulator (the [export] extra) is not "
                             "installed")
    root, _ = exported
    bs.settings.set_variable_defaults(perf_path_bada=str(root / "bada3"))
    from bluesky.traffic.performance.bada import coeff_bada
    from bluesky.traffic.performance.bada.fwparser import FixedWidthParser

    c = json.loads((root / "bada3" / "export.json").read_text())["coefficients"]
    ac = type("AC", (coeff_bada.ACData,), {})()
    ac.setOPFData(FixedWidthParser(coeff_bada.opf_format).parse(root / "bada3" / "B737__.OPF"))
    ac.setAPFData(FixedWidthParser(coeff_bada.apt_format).parse(root / "bada3" / "B737__.APF"))
    syn = FixedWidthParser(coeff_bada.syn_format).parse(root / "bada3" / "SYNONYM.NEW")
    assert [s.strip() if isinstance(s, str) else s for s in syn[0]][1:5:3] == ["B737", "B737__"]
    assert list(ac.CTC) == [c[k] for k in ("Ctc1", "Ctc2", "Ctc3", "Ctc4", "Ctc5")]
    assert (ac.CD0_cr, ac.CD2_cr, ac.Cf1, ac.Cf2, ac.Cf3, ac.Cf4) == tuple(
        c[k] for k in ("CD0", "CD2", "Cf1", "Cf2", "Cf3", "Cf4"))
    assert (ac.CTdes_low, ac.CTdes_high, ac.Hp_des) == (c["Ctdes_low"], c["Ctdes_high"],
                                                       c["Hp_des"])
    assert (ac.CAScl2, ac.Mcl) == ((280, 280, 280), [0.74] * 3)


STEP_FT = 100.0  # pyBADA's altitude step (its trapezoid in the rate; 1000 ft by default)


def _fly(ac, phase: str, h0: float, h1: float, mass: float, schedule):
    """pyBADA's CAS/Mach climb or descent from h0 to h1 [ft] on ``schedule``: its FT table."""
    from pyBADA import TCL
    from pyBADA import myTypes as T

    sched = T.CASMACHSpeedSchedule(schedule.low_cas_kt, schedule.cas_kt, schedule.mach)
    common = {"AC": ac, "pressureAltitude": T.PressureAltitude(h0, h1, STEP_FT),
              "speed": T.Speed(accelerationLevelKind=T.AccelerationLevelKind.AFTER, stepSpeed=5),
              "mass": float(mass), "meteo": T.Meteo()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if phase == "climb":
            ft = TCL.apcClimbCalculation(
                climbType=T.ClimbType.CASMACH, **common,
                CASMACHProfileConfiguration=T.ClimbCASMACHProfileConfiguration(
                    casMachSpeedSchedule=sched))
        else:
            ft = TCL.apcDescentCalculation(
                descentType=T.DescentType.CASMACH, **common,
                CASMACHProfileConfiguration=T.DescentCASMACHProfileConfiguration(
                    casMachSpeedSchedule=sched))
    return ft.getFT(ac)


def _pybada_climbs(ac, build):
    """Time [%] and fuel [%] errors of pyBADA's climb from each weight's first level, at
    apm's mass there, to every level >= 5,000 ft higher, against apm predict-climb."""
    c, _ = art.read_parquet(build.out / "climb_prediction.parquet")
    et, ef = [], []
    for w in np.unique(c["weight_kg"]):
        r = {k: v[c["weight_kg"] == w] for k, v in c.items()}
        h = r["altitude_ft"]
        df = _fly(ac, "climb", h[0], h[-1], r["mass_kg"][0], build.case.climb_schedule)
        assert df["Hp"].max() >= h[-1] - 1e-6, f"{w:g} kg: pyBADA stopped at {df['Hp'].max()}"
        sel = h >= h[0] + 5000
        t = np.interp(h[sel], df["Hp"], df["time"]) / 60
        f = np.interp(h[sel], df["Hp"], df["FUELCONSUMED"])
        et.append(100 * (t / (r["time_pred_min"][sel] - r["time_pred_min"][0]) - 1))
        ef.append(100 * (f / (r["fuel_pred_kg"][sel] - r["fuel_pred_kg"][0]) - 1))
    return np.concatenate(et), np.concatenate(ef)


@pytest.fixture(scope="module")
def climbs(bada_aircraft, exported):
    return _pybada_climbs(bada_aircraft, exported[1])


@pytest.mark.slow
def test_pybada_climb_times_within_1_pct(climbs):
    et, _ = climbs
    assert np.max(np.abs(et)) <= 1.0, f"largest time error {np.max(np.abs(et)):.3f} %"


@pytest.mark.slow
def test_pybada_climb_fuel_within_1_5_pct(climbs):
    _, ef = climbs
    assert np.max(np.abs(ef)) <= 1.5, f"largest fuel error {np.max(np.abs(ef)):.3f} %"


@pytest.mark.slow
def test_pybada_idle_descent_times_within_1_5_pct(bada_aircraft, exported):
    build = exported[1]
    d, _ = art.read_parquet(build.out / "descent_prediction.parquet")
    h, t, m = d["altitude_ft"], d["time_pred_min"], d["weight_kg"]
    errors = []
    for i in np.flatnonzero(h >= 15000):
        df = _fly(bada_aircraft, "descent", h[i], 10000.0, m[i], build.case.descent_schedule)
        assert df["Hp"].iloc[-1] == pytest.approx(10000.0)
        errors.append(100 * (df["time"].iloc[-1] / 60 / (t[i] - t[h == 10000][0]) - 1))
    assert np.max(np.abs(errors)) <= 1.5, f"largest time error {np.max(np.abs(errors)):.3f} %"


@pytest.mark.slow
def test_openap_adapter_drag_is_apm_below_m_crit(exported):
    pytest.importorskip("openap", reason="openap (the [export] extra) is not installed")
    from apm_cli import atmosphere as isa
    from apm_cli import physics, store
    from apm_cli.adapters import openap as adapter
    from apm_cli.models import physical as phys
    from apm_cli.units import ft_min_to_m_s, ft_to_m, kt_to_m_s

    root, build = exported
    Drag, _, FuelFlow = adapter.classes(root / "openap", "b734")
    polar = store.load_polar(build.case, build.out)  # the build's, not the export's copy
    s = build.case.aircraft.wing_area_m2
    rng = np.random.default_rng(0)
    tas, alt = rng.uniform(230, 300, 200), rng.uniform(10000, 30000, 200)
    vs, mass = rng.uniform(-2500, 3500, 200), rng.uniform(38000, 62000, 200)
    v, h = kt_to_m_s(tas), ft_to_m(alt)
    mach = v / isa.speed_of_sound_m_s(h)
    q = isa.dynamic_pressure_pa(mach, h)
    cl = physics.lift_coefficient(mass, physics.flight_path_angle_rad(ft_min_to_m_s(vs), v), q, s)
    below = mach < phys.korn_drag_divergence_mach(cl, polar.sweep_rad, polar.thickness_to_chord,
                                                  polar.technology_factor) - phys.LOCK_OFFSET
    assert below.sum() > 100
    apm = polar.cd(cl, mach) * q * s
    got = Drag("b734").clean(mass=mass, tas=tas, alt=alt, vs=vs)
    assert np.max(np.abs(got[below] / apm[below] - 1)) <= 1e-9
    assert np.all(np.isfinite(FuelFlow("b734").enroute(mass, tas, alt, vs)))
