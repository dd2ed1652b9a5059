"""A new aircraft from `apm init` to its report, as a pip user (issue 23): a non-editable
install in a fresh venv, a folder outside the repository, CSV tables of an aircraft unlike
the bundled ones (an Embraer 190 with a BADA-type engine: only a maximum climb rating, no
sweep or t/c given; climb and idle descents at two speeds and two masses), generated
here with the open model behind the bundled tables (the [datasets] extra).

Slow (about 2 minutes on 2 cores): the openap generation, a pip install and five
`apm run`s.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import ROOT

pytestmark = pytest.mark.slow

SCHEDULES = {"climb": {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 290,
                       "mach": 0.76},
             "descent": {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 280,
                         "mach": 0.76}}
SLOW_DESCENT = {"low_cas_kt": 250, "transition_altitude_ft": 10000, "cas_kt": 260, "mach": 0.72}


def _generate(out: Path) -> Path:
    """The E190's tables (OpenAP type E190, its BADA-form altitude-only thrust law)."""
    pytest.importorskip("openap", reason="needs the [datasets] extra (openap) to make the "
                                         "tables of an aircraft unlike the bundled ones")
    spec = importlib.util.spec_from_file_location("generate", ROOT / "datasets" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    e190 = gen.Spec(
        folder="e190", name="Embraer 190 (OpenAP E190)", ac="E190", engine="CF34-10E5",
        climb_start_ft=1500.0, climb_cas_low_kt=250.0, climb_cas_kt=290.0, climb_mach=0.76,
        accel_alt_ft=10000.0, climb_levels_ft=np.arange(10000.0, 35000.0 + 1.0, 1000.0),
        climb_weights_kg=np.arange(36000.0, 50000.0 + 1.0, 2000.0),
        descent_top_ft=35000.0, descent_end_ft=1500.0, descent_mach=0.76, descent_cas_kt=280.0,
        descent_low_cas_kt=250.0, decel_alt_ft=10000.0, descent_mass_kg=42000.0,
        descent_levels_ft=np.arange(10000.0, 35000.0 + 1.0, 1000.0),
        t_top_heaviest_min=(10.0, 60.0),
        extra_descents=((38000.0, 0.76, 280.0, 250.0), (42000.0, 0.72, 260.0, 250.0)),
        thrust_law="altitude_only", offtable=False)
    gen.generate_case(e190, out, lambda *a, **k: None)
    return out / "e190"


def _csv(src: Path, dst: Path, columns: tuple[str, ...]) -> None:
    t = pq.read_table(src)
    np.savetxt(dst, np.column_stack([t.column(c).to_numpy() for c in columns]), delimiter=",",
               header=",".join(columns), comments="", fmt="%.10g")


def _fill(case: Path, data: Path, engines: dict) -> None:
    """The template filled as its comments say: the manual's numbers, the tables as CSV
    next to it, the two other descents under data.training; sweep and t/c left out."""
    doc = yaml.safe_load(case.read_text())
    doc["aircraft"].update(name="Embraer 190", wing_area_m2=92.5, mtow_kg=50300)
    doc["engines"].update(name="CF34-10E5", count=2, **engines)
    doc["engines"] = {k: v for k, v in doc["engines"].items() if v is not None}  # the other ~
    doc["schedules"] = SCHEDULES
    doc["data"]["training"] = [{"phase": "descent", "table": "descent-38000kg.csv"},
                               {"phase": "descent", "table": "descent-260kcas_m072.csv",
                                "schedule": SLOW_DESCENT}]
    case.write_text(yaml.safe_dump(doc, sort_keys=False))
    folder = case.parent
    _csv(data / "climb.parquet", folder / "climb.csv",
         ("weight_kg", "altitude_ft", "time_min", "tas_kt", "roc_ft_min", "fuel_kg"))
    for name in ("descent", "descent-38000kg", "descent-260kcas_m072"):
        _csv(data / f"{name}.parquet", folder / f"{name}.csv",
             ("altitude_ft", "time_min", "weight_kg", "tas_kt", "rod_ft_min"))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """``apm`` pip-installed (not editable) from the worktree into a fresh venv."""
    tmp = tmp_path_factory.mktemp("new-aircraft")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", str(ROOT)],
                   check=True, cwd=tmp)
    return tmp, str(venv / "bin" / "apm")


def _apm(installed, *args):
    tmp, apm = installed
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([apm, *map(str, args)], capture_output=True, text=True, cwd=tmp,
                          env=env)


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_a_bada_type_aircraft_from_init_to_report(installed):
    tmp, _ = installed
    data = _generate(tmp / "data")
    # BADA's maximum climb thrust at sea level, per engine (C_Tc1 / engines): no take-off
    # rating is given, as the manual has none.
    truth = yaml.safe_load((data / "truth" / "aircraft.yaml").read_text())
    mcl_lbf = truth["climb_thrust"]["c1_n"] / 2 / 4.4482216152605

    outside = _apm(installed, "run")  # no case given, outside the repository
    assert outside.returncode == 2 and "give --config CASE.yaml" in outside.stderr
    assert "Traceback" not in outside.stderr

    init = _apm(installed, "init", "e190")
    assert init.returncode == 0, init.stderr
    assert not (tmp / "e190" / "thrust.csv").exists()  # the bundled JT9D-7A, by name
    case = tmp / "e190" / "e190.yaml"
    raw = yaml.safe_load(case.read_text())
    assert raw["data"]["thrust"] == "jt9d-7a" and raw["method"] == "improved"
    # An unfilled template: every empty key named, nothing run.
    empty = _apm(installed, "run", "--config", case)
    assert empty.returncode == 2 and "it is empty (~): fill it in" in empty.stderr

    _fill(case, data, {"max_climb_thrust_lbf": round(mcl_lbf), "scaling": "max_climb"})

    run = _apm(installed, "run", "--config", case, "-q")
    assert run.returncode == 0, run.stderr[-3000:]
    err = _flat(run.stderr)
    assert "aircraft.sweep_deg not given" in err and "uses 25" in err
    assert "failed" not in err  # the scaled JT9D is close enough for the paper method too
    report = tmp / "build" / "e190" / "report" / "report.html"
    assert f"report: {report.relative_to(tmp)}" in run.stdout and report.is_file()
    lines = run.stdout.splitlines()
    assert lines[0].startswith("accuracy, time against the tables")
    assert all(len(line) <= 80 for line in lines[:-1]), lines
    improved = re.search(r"improved\s+climb ([\d.]+) %", run.stdout)
    # measured 0.075 % (climb) on this stack; 0.5 % would be a real loss
    assert improved and float(improved.group(1)) < 0.5, run.stdout
    assert "paper     climb" in run.stdout
    html = report.read_text()
    assert "for this aircraft the ratios are for orientation only" in html
    assert "CF34-10E5" in html and ">NO<" not in html  # no red rows against the B737's


def test_a_failing_baseline_is_a_yellow_line_and_a_failed_column(installed):
    """The issue's setup: the maximum climb thrust given as a take-off thrust. The paper
    method cannot complete the descent; the improved method (its identification corrects
    the thrust) is built and reported all the same."""
    tmp, _ = installed
    data = tmp / "data" / "e190"
    if not data.is_dir():
        data = _generate(tmp / "data")
    init = _apm(installed, "init", "j2m", "--dir", tmp / "j2m")
    assert init.returncode == 0, init.stderr
    case = tmp / "j2m" / "j2m.yaml"
    truth = yaml.safe_load((data / "truth" / "aircraft.yaml").read_text())
    mcl_lbf = round(truth["climb_thrust"]["c1_n"] / 2 / 4.4482216152605)
    _fill(case, data, {"takeoff_thrust_lbf": mcl_lbf, "scaling": "takeoff"})

    run = _apm(installed, "run", "--config", case, "-q")
    assert run.returncode == 0, run.stderr[-3000:]
    err = _flat(run.stderr)
    assert "the paper method (the baseline) failed: predict-descent:" in err, err[-2000:]
    assert "the report shows its column as failed" in err
    assert "derive-drag:" in err and "the likely cause is the thrust scaling" in err
    assert "paper     failed: predict-descent" in run.stdout
    html = (tmp / "build" / "j2m" / "report" / "report.html").read_text()
    assert "paper method (case&#x27;s GA profile): failed, not shown: predict-descent" in html

    # The failed paper folder never blocks the improved method.
    improved = _apm(installed, "run", "--config", case, "--method", "improved", "-q")
    assert improved.returncode == 0, improved.stderr[-2000:]
    report = _apm(installed, "report", "--config", case, "--method", "improved")
    assert report.returncode == 0, report.stderr[-2000:]
    strict = _apm(installed, "run", "--config", case, "--strict", "-q")
    assert strict.returncode == 1 and "--strict: the paper method (the baseline) failed" in \
        _flat(strict.stderr)
