"""``apm export``: the fitted APM as files other tools fly (BADA 3 for pyBADA and BlueSky,
OpenAP through apm_cli/adapters/openap.py), with the projection error in export.json.

The folder is written whole or not at all: into a hidden sibling, then renamed over an
earlier export (a folder with an export.json); any other non-empty folder is refused."""

from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from .. import artefacts as art
from .. import atmosphere as isa
from ..errors import InputError
from ..units import m_s_to_kt
from . import bada3, envelope

FORMATS = ("bada3", "openap")
# Maximum lift coefficients behind the stall speeds BADA needs and a manual's tables do
# not give (placeholders; typical of a transport's clean wing and flap settings).
CL_MAX = {"CR": 1.4, "IC": 1.7, "TO": 2.0, "AP": 2.2, "LD": 2.6}


def default_code(case) -> str:
    """The first four letters and digits of the case's name, upper case (b737-400: B737)."""
    return "".join(ch for ch in case.case.upper() if ch.isalnum())[:4] or "APM"


def _check(fmt: str, to: Path, code: str | None):
    if fmt not in FORMATS:
        raise InputError(f"--format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if code is not None and not bada3.CODE_RULE.match(code):
        raise InputError(f"--code: 1 to 4 capital letters or digits (SYNONYM.NEW's aircraft "
                         f"code, e.g. B734), got {code!r}")
    if to.exists() and (not to.is_dir() or (any(to.iterdir())
                                            and not (to / "export.json").exists())):
        raise InputError(f"--to {to}: exists and is not an apm export folder (no export.json);"
                         " give a new or empty folder")


def _date(out: Path) -> str:
    """The build's date (identification.json's), so that a re-export writes the same bytes."""
    return time.strftime("%b %d %Y", time.gmtime((out / "identification.json").stat().st_mtime))


def _sources(out: Path) -> dict:
    return {n: art.sha256_file(out / n) for n in
            ("thrust.json", "identification.json", "drag.json", "fuel.json")}


def _bada3_fields(case, env) -> tuple[dict, dict, dict, list[str]]:
    """The fields a BADA 3 file needs besides the projected coefficients: (OPF fields,
    APF schedule, {field: source}, notes)."""
    a, e, cl, ds = case.aircraft, case.engines, case.climb_schedule, case.descent_schedule
    masses = np.concatenate([env["climb"]["mass_kg"], env["descent"]["mass_kg"]])
    weights = np.unique(env["climb"]["weight_kg"])
    m_ref = float(np.mean([weights.min(), weights.max()]))
    m_min = float(masses.min())
    vstall = {k: m_s_to_kt(math.sqrt(2 * m_ref * isa.G0 / (isa.RHO0 * a.wing_area_m2 * v)))
              for k, v in CL_MAX.items()}
    h_top = float(max(env["climb"]["altitude_ft"].max(), env["descent"]["altitude_ft"].max()))
    p = {"name": a.name, "engines": e.name, "engine_count": e.count,
         "wtc": "L" if a.mtow_kg <= 7000 else "M" if a.mtow_kg < 136000 else "H",
         "m_ref_t": m_ref / 1000, "m_min_t": m_min / 1000, "m_max_t": a.mtow_kg / 1000,
         "m_pyld_t": max((a.mzfw_kg or m_min) - m_min, 0.0) / 1000,
         "vmo_kt": float(math.ceil(max(cl.cas_kt, cl.low_cas_kt, ds.cas_kt, ds.low_cas_kt))),
         "mmo": max(cl.mach, ds.mach), "hmo_ft": h_top, "wing_area_m2": a.wing_area_m2,
         "vstall_kt": vstall, "vdes_ref_kt": ds.cas_kt, "mdes_ref": ds.mach}
    sched = {"cl1": cl.low_cas_kt, "cl2": cl.cas_kt, "mcl": 100 * cl.mach, "cr1": cl.cas_kt,
             "cr2": cl.cas_kt, "mcr": 100 * cl.mach, "mdes": 100 * ds.mach,
             "des2": ds.cas_kt, "des1": ds.low_cas_kt}
    notes = [f"APF {k}: {v:g} written as {round(v)} (BADA 3 holds integers)"
             for k, v in sched.items() if abs(v - round(v)) > 1e-9]
    notes += [f"{ph} schedule: transition at {s.transition_altitude_ft:g} ft; BADA 3's is "
              "10,000 ft" for ph, s in (("climb", cl), ("descent", ds))
              if s.transition_altitude_ft != 10000]
    sched = {k: int(round(v)) for k, v in sched.items()}
    sources = {
        "case": {"wing_area_m2": "aircraft.wing_area_m2", "MTOW": "aircraft.mtow_kg",
                 "engine_count": "engines.count", "engine_name": "engines.name",
                 "WTC": "from aircraft.mtow_kg (ICAO: L <= 7 t < M < 136 t <= H)",
                 "Ctc4": "engines.temperature.corner_k", "Ctc5": "engines.temperature.lapse_per_k",
                 "climb_schedule (APF)": "schedules.climb", "descent_schedule (APF)":
                 "schedules.descent", "Vdes_ref, Mdes_ref": "schedules.descent"},
        "projected": {"Ctc1, Ctc2, Ctc3": "maximum climb thrust (thrust.json, identification)",
                      "CD0, CD2 (CR, IC, TO)": "the identified polar (drag.json)",
                      "Ctdes_low, Ctdes_high, Hp_des": "the identified idle (identification.json)",
                      "Cf1, Cf2": "the climb fuel flow (fuel.json)",
                      "Cf3, Cf4": "the idle descent fuel flow (fuel.json)"},
        "placeholder": {
            "m_ref": f"{m_ref:.0f} kg, the middle of the climb table's weights",
            "m_min (OEW)": f"{m_min:.0f} kg, the lightest mass of the envelope",
            "max payload": "MZFW - m_min (0 without aircraft.mzfw_kg)",
            "mass_grad, temp_grad": "0 (the ceiling does not move with mass or temperature)",
            "VMO, MMO": "the fastest CAS and Mach of the case's schedules",
            "Max.Alt, Hmax": f"{h_top:.0f} ft, the highest level of the tables",
            "Clbo, k, CM16": "0 (BADA's low-speed buffet limit off)",
            "Vstall": "from C_Lmax " + ", ".join(f"{k} {v}" for k, v in CL_MAX.items())
                      + " at m_ref, sea level",
            "CD0, CD2 (AP, LD), gear": "0: BADA flies the clean polar in every configuration",
            "Ctdes_app, Ctdes_ld": "Ctdes_low", "Cf_cruise": "1",
            "cruise speeds (APF)": "the climb's CAS and Mach",
            "TOL, LDL, span, length": "0", "BADA.GPF": "BADA 3's global parameters",
        },
    }
    return p, sched, sources, notes


def _stage(to: Path) -> Path:
    to.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{to.name}.", dir=to.parent))


def _commit(staging: Path, to: Path) -> None:
    old = None
    if to.exists():
        old = to.with_name(f".{to.name}.old-{staging.name[-8:]}")
        to.rename(old)
    staging.rename(to)
    if old is not None:
        shutil.rmtree(old)


def export(case, out: Path, fmt: str, to: Path, code: str | None = None) -> dict:
    """Write the export folder ``to``; returns export.json's content."""
    out, to = Path(out), Path(to)
    _check(fmt, to, code)
    env = envelope.load(case, out)
    staging = _stage(to)
    try:
        if fmt == "bada3":
            rec = _bada3(case, out, env, staging, code or default_code(case))
        else:
            from . import openap
            rec = openap.write(case, out, env, staging)
        rec = {"format": fmt, "case": str(case.path), "build": str(out), "artefacts":
               _sources(out), **rec,
               "envelope": {ph: {"rows": int(r["altitude_ft"].size),
                                 "altitude_ft": [float(r["altitude_ft"].min()),
                                                 float(r["altitude_ft"].max())],
                                 "mass_kg": [float(r["mass_kg"].min()),
                                             float(r["mass_kg"].max())]}
                            for ph, r in env.items() if ph in ("climb", "descent")}}
        art.write_json(staging / "export.json", rec)
        _commit(staging, to)
    finally:
        if staging.exists():
            shutil.rmtree(staging)
    return rec


def summary(rec: dict, to: Path) -> list[str]:
    """The terminal's lines: the folder, then each part's projection error."""
    lines = [f"apm export --format {rec['format']}: wrote {to}",
             f"  {'part':<16}{'RMS %':>9}{'max %':>9}{'rows':>6}"]
    return lines + [f"  {p:<16}{e['rms_pct']:9.3f}{e['max_pct']:9.3f}{e['n']:6d}"
                    for p, e in rec["projection_error"].items()]


def _bada3(case, out, env, folder: Path, code: str) -> dict:
    c, errors = bada3.project(env, case.aircraft.wing_area_m2)
    bad = [k for k, v in c.items() if not math.isfinite(v)]
    if bad:
        raise InputError(f"{out}: BADA 3's forms do not fit this APM's envelope ({', '.join(bad)}"
                         " not finite: e.g. a thrust that does not fall with altitude)")
    c.update(Ctc4=bada3.written(case.engines.temperature_corner_k),
             Ctc5=bada3.written(case.engines.temperature_lapse_per_k))
    p, sched, sources, notes = _bada3_fields(case, env)
    date = _date(out)
    s = bada3.stem(code)
    files = {f"{s}.OPF": bada3.opf(code, c, p, date), f"{s}.APF": bada3.apf(code, sched, date),
             "BADA.GPF": bada3.gpf(date), "SYNONYM.NEW": bada3.synonym(code, case.aircraft.name,
                                                                       date)}
    files["ReleaseSummary"] = bada3.release_summary(sorted(files), date)
    for name, text in files.items():
        (folder / name).write_text(text, encoding="latin-1")
    return {"code": code, "files": sorted(files), "coefficients": c,
            "projection_error": errors, "fields": sources, "notes": notes,
            "forms": {"thrust": "Ctc1 (1 - Hp/Ctc2 + Ctc3 Hp^2) [N, Hp in ft]",
                      "cd": "CD0 + CD2 C_L^2, C_L = 2 m g / (rho V^2 S)",
                      "idle_thrust": "Ctdes_low (Hp <= Hp_des) or Ctdes_high x max climb thrust",
                      "fuel_flow": "Cf1 (1 + V_kt/Cf2) T/1000 [kg/min]",
                      "idle_fuel_flow": "Cf3 (1 - Hp/Cf4) [kg/min]"},
            "weights": {"cd": "the rate of climb one newton makes at the row, V / (m g X) "
                        "(the identification's rate residual)",
                        "thrust, idle_thrust": "none: fitted to BADA's relative time to every "
                        "level of the climbs and from every level of the descent (climb_time, "
                        "descent_time)",
                        "fuel_flow, idle_fuel_flow": "the time the row stands for, 1/|dh/dt|"}}
