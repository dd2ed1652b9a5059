"""Issue 25, item 5: the identification checked on an aircraft that is not bundled.

For each aircraft of ``AIRCRAFT`` (openap 2.6.2 types that no bundled case uses), this
generates into a work folder, with ``datasets/generate.py``'s own functions, the same
kinds of tables as a bundled case: the primary climb and descent tables, the idle
descents at another mass and another speed, the manual-like training climbs (another
schedule at two weights, ISA+20 on the case's schedule at three weights, the generator's
stated temperature convention) and the held-out tables (another schedule inside and one
outside the trained ones, lighter and heavier climbs, ISA+15 and ISA-15, descents at
other masses and another speed) with their ``offtable/scenarios.yaml``. It writes a case
YAML like the bundled ones (every aircraft number from openap's published data, every
setting the bundled cases'), runs ``apm run`` (improved and paper) and
``apm predict-climb/descent --scenario`` on it, and does the same for the case without
the extra training climbs. It tabulates every held-out scenario's errors against issue
25's targets, the in-table errors and the parts against the truth, and says for each
scenario whether it lies inside the training envelope (Mach at each level, temperature,
weight). Needs the ``[datasets]`` extra (openap==2.6.2). Writes
``bench/independent_results.md`` (and, with ``--json``, the metrics).

    python bench/independent_check.py [--aircraft b738] [--work DIR] [--methods improved]
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from _machine import cpu_model
from identification import target_misses
from offtable_diagnosis import variants as truth_variants

from apm_cli import truth as tr
from apm_cli.config import load_case
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m

ROOT = Path(__file__).resolve().parents[1]
APM = Path(sys.executable).with_name("apm")
LBF_N = 4.4482216152605


def load_generator():
    """datasets/generate.py as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("datasets_generate",
                                                  ROOT / "datasets" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    return gen


def _levels(lo, hi):
    return np.arange(lo, hi + 1.0, 1000.0)


# Aircraft that no bundled case uses, with their own engines (openap's default for the
# type). Schedules, weights and masses chosen as a manual of the type would give them;
# the extra and held-out tables are the bundled cases' kinds: another climb schedule at
# two weights (the held-out schedules: one between the two, one outside), ISA+20 at three
# weights, held-out weights about 10 % of the weight span outside the table.
AIRCRAFT = {
    "b738": {
        "spec": dict(
            folder="b738", name="Boeing 737-800 (OpenAP B738)", ac="B738", engine="CFM56-7B26",
            climb_start_ft=1500.0, climb_cas_low_kt=250.0, climb_cas_kt=290.0,
            climb_mach=0.77, accel_alt_ft=10000.0, climb_levels_ft=_levels(10000.0, 36000.0),
            climb_weights_kg=np.arange(50000.0, 75000.0 + 1.0, 2500.0),  # 11 weights
            descent_top_ft=37000.0, descent_end_ft=1500.0, descent_mach=0.78,
            descent_cas_kt=280.0, descent_low_cas_kt=250.0, decel_alt_ft=10000.0,
            descent_mass_kg=62000.0, descent_levels_ft=_levels(10000.0, 37000.0),
            t_top_heaviest_min=(15.0, 60.0),
            extra_descents=((56000.0, 0.78, 280.0, 250.0), (62000.0, 0.74, 260.0, 250.0),
                            (56000.0, 0.74, 260.0, 250.0)),
            training_climbs=(("310kcas_m080", 250.0, 310.0, 0.80, 0.0, (55000.0, 70000.0)),
                             ("isa_plus20", 250.0, 290.0, 0.77, 20.0,
                              (52500.0, 62500.0, 72500.0))),
            offtable_isa_weights_kg=(52500.0, 62500.0, 72500.0)),
        "offtable": dict(climb_schedules=((250.0, 300.0, 0.78), (250.0, 270.0, 0.74)),
                         climb_schedule_weights_kg=(52500.0, 62500.0, 72500.0),
                         climb_weights_kg=(47500.0, 77500.0),
                         descent_weights_kg=(52000.0, 68000.0),
                         descent_schedule=(0.80, 300.0, 250.0)),
    },
    "a321": {
        "spec": dict(
            folder="a321", name="Airbus A321 (OpenAP A321)", ac="A321", engine="CFM56-5B1",
            climb_start_ft=1500.0, climb_cas_low_kt=250.0, climb_cas_kt=300.0,
            climb_mach=0.76, accel_alt_ft=10000.0, climb_levels_ft=_levels(10000.0, 35000.0),
            climb_weights_kg=np.arange(62500.0, 87500.0 + 1.0, 2500.0),  # 11 weights
            descent_top_ft=37000.0, descent_end_ft=1500.0, descent_mach=0.76,
            descent_cas_kt=290.0, descent_low_cas_kt=250.0, decel_alt_ft=10000.0,
            descent_mass_kg=72000.0, descent_levels_ft=_levels(10000.0, 37000.0),
            t_top_heaviest_min=(15.0, 60.0),
            extra_descents=((66000.0, 0.76, 290.0, 250.0), (72000.0, 0.79, 310.0, 250.0),
                            (66000.0, 0.79, 310.0, 250.0)),
            training_climbs=(("280kcas_m072", 250.0, 280.0, 0.72, 0.0, (67500.0, 82500.0)),
                             ("isa_plus20", 250.0, 300.0, 0.76, 20.0,
                              (65000.0, 75000.0, 85000.0))),
            offtable_isa_weights_kg=(65000.0, 75000.0, 85000.0)),
        "offtable": dict(climb_schedules=((250.0, 290.0, 0.74), (250.0, 320.0, 0.79)),
                         climb_schedule_weights_kg=(65000.0, 75000.0, 85000.0),
                         climb_weights_kg=(60000.0, 90000.0),
                         descent_weights_kg=(62000.0, 80000.0),
                         descent_schedule=(0.72, 270.0, 250.0)),
    },
}


def spec_for(gen, key: str):
    a = AIRCRAFT[key]
    return gen.Spec(**a["spec"], offtable_set=gen.OffTable(**a["offtable"]))


def generate(gen, sp, data: Path) -> float:
    """Every table of the aircraft under ``data/<folder>/``; the wall time [s]."""
    say = lambda *a, **k: None  # noqa: E731
    t0 = time.perf_counter()
    gen.generate_case(sp, data, say)
    gen.generate_training_climbs(sp, data, say)
    gen.generate_offtable(sp, data, say)
    gen.generate_offtable_isa(sp, data, say)
    return time.perf_counter() - t0


def write_case(gen, sp, folder: Path, path: Path, training_climbs: bool = True) -> Path:
    """The case YAML: the aircraft and engine numbers openap publishes for the type (a
    manual's), every other setting as configs/b737-400.yaml and configs/a320.yaml have it."""
    truth = yaml.safe_load((folder / "truth" / "aircraft.yaml").read_text())
    _schedule = gen._schedule_entry
    training = []
    for mass, mach, cas, low in sp.extra_descents:
        tag = f"descent-{gen.descent_tag(sp, mass, mach, cas, low)}.parquet"
        entry = {"phase": "descent", "table": str(folder / tag)}
        if (mach, cas, low) != (sp.descent_mach, sp.descent_cas_kt, sp.descent_low_cas_kt):
            entry["schedule"] = _schedule(low, cas, mach, sp.decel_alt_ft)
        training.append(entry)
    if training_climbs:
        for tag, low, cas, mach, dt, _ in sp.training_climbs:
            entry = {"phase": "climb", "table": str(folder / f"climb-{tag}.parquet")}
            if (low, cas, mach) != (sp.climb_cas_low_kt, sp.climb_cas_kt, sp.climb_mach):
                entry["schedule"] = _schedule(low, cas, mach, sp.accel_alt_ft)
            if dt:
                entry["isa_deviation_k"] = dt
            training.append(entry)
    doc = {
        "case": path.stem, "method": "improved",
        "aircraft": {"name": sp.name, "wing_area_m2": truth["wing_area_m2"],
                     "sweep_deg": truth["sweep_deg"],
                     "thickness_to_chord": truth["thickness_to_chord"],
                     "mtow_kg": truth["mass_limits_kg"]["MTOW"]},
        "engines": {
            "name": sp.engine, "count": truth["n_engines"],
            "takeoff_thrust_lbf": round(truth["engine_max_thrust_n"] / LBF_N),
            "scaling": "takeoff",
            # openap's climb rating changes segment above 30,000 ft for every engine
            "rating_breaks_ft": [30000],
            "reference_engine": {"name": "JT9D-7A", "takeoff_thrust_lbf": 46150}},
        "data": {"thrust": str(ROOT / "datasets" / "jt9d-7a" / "thrust.parquet"),
                 "climb": str(folder / "climb.parquet"),
                 "descent": str(folder / "descent.parquet"),
                 "truth": str(folder / "truth"), "training": training},
        "schedules": {
            "climb": _schedule(sp.climb_cas_low_kt, sp.climb_cas_kt, sp.climb_mach,
                               sp.accel_alt_ft),
            "descent": _schedule(sp.descent_low_cas_kt, sp.descent_cas_kt, sp.descent_mach,
                                 sp.decel_alt_ft)},
        "ga": {"profile": str(ROOT / "configs" / "ga" / "fast.yaml"), "seed": 2026},
        "drag": {"model": "physical"},
        "descent": {"throttle": "fitted", "throttle_fixed": 0.1},
        "predict": {"step_ft": 50.0},
        "models": {"thrust": {"coefficient_bounds": {"b2": [-2, 2]}},  # the JT9D table's
                   "fuel": {"bounds": [-10, 10]}},
        "report": {"truth_limits": {"cd_climb": {"rms_pct": 3.0, "max_pct": 5.0},
                                    "cd_descent": {"rms_pct": 3.0, "max_pct": 5.0},
                                    "thrust_climb": {"rms_pct": 5.0},
                                    "idle_fraction": {"max_pct": 2.0}}},
        "identification": {"polar_mach_degree": 0, "idle_altitude_term": True,
                           "idle_prior": {"fraction": 0.07, "sigma": 0.01,
                                          "source": "ICAO Annex 16 LTO idle, 7 % (as the "
                                                    "bundled cases)"}},
    }
    path.write_text("# Written by bench/independent_check.py (not a bundled case).\n"
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


def apm(*args) -> float:
    """Run the apm CLI; its wall time [s]. Fails loudly with its stderr."""
    t0 = time.perf_counter()
    r = subprocess.run([str(APM), *map(str, args)], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"apm {' '.join(map(str, args))} exited {r.returncode}:\n"
                           f"{r.stderr[-4000:]}")
    return time.perf_counter() - t0


def build(case_path: Path, out: Path, scenarios: Path, methods: tuple[str, ...]) -> dict:
    """``apm run`` of the methods, then the held-out scenarios of each; wall times [s]."""
    times = {"apm run": apm("run", "--config", case_path, "--out", out, "-q", "--method",
                            "both" if len(methods) == 2 else methods[0])}
    for m in methods:
        mout = out if m == "improved" else out / "paper"
        times[f"scenarios {m}"] = sum(
            apm(f"predict-{ph}", "--config", case_path, "--method", m, "--out", mout,
                "--scenario", scenarios) for ph in ("climb", "descent"))
    return times


def collect(case_path: Path, out: Path, method: str) -> dict:
    """In-table errors, parts against the truth, held-out scenarios, temperature law."""
    from apm_cli import artefacts as art
    from apm_cli.summary import prediction_failures, recorded_failure

    case = load_case(case_path)
    mout = out if method == "improved" else out / "paper"
    # why the paper build cannot be reported (the report's reason), or None
    why = method == "paper" and (recorded_failure(mout)
                                 or "; ".join(prediction_failures(mout)))
    if why:
        return {"failed": why, "in_table": {"climb": {}, "descent": {}}, "truth": {},
                "scenarios": []}
    res = {"in_table": {}, "truth": {}, "scenarios": []}
    for ph in ("climb", "descent"):
        err = art.read_json(mout / f"{ph}_errors.json")["errors"]
        res["in_table"][ph] = {q: {k: err[q]["all"][k] for k in ("mape_pct", "min_pct",
                                                                 "max_pct")}
                               for q in ("time", "distance", "fuel")
                               if q in err and err[q].get("all")}
    for r in tr.build_rows(case, mout, method):
        res["truth"][r["quantity"]] = {"rms_pct": r["rms_pct"], "max_pct": r["max_pct"]}
    for e in art.read_json(mout / "scenarios" / "summary.json")["scenarios"]:
        if e["stats"] is None:
            continue
        res["scenarios"].append({
            "scenario": e["scenario"], "phase": e["phase"], "stops": e["stops"],
            "isa_deviation_k": e["isa_deviation_k"], "schedule": e["schedule"],
            "weights_kg": e["weights_kg"],
            "extrapolated": sorted({x["quantity"] for x in e["extrapolations"]}),
            **e["stats"]})
    ident = mout / "identification.json"
    if ident.is_file():
        rec = art.read_json(ident)
        law = rec.get("temperature_law") or {}
        res["temperature_law"] = {
            "parameters": {p["name"]: {"value": p["value"], "se": p["se"],
                                       "determined_by": p["determined_by"]}
                           for p in law.get("parameters", [])},
            "thrust_ratio": law.get("thrust_ratio", [])}
    return res


def diagnosis(case_path: Path, out: Path) -> dict:
    """Each held-out scenario's time MAPE [%] from the improved build with its thrust or its
    polar swapped for the truth's (bench/offtable_diagnosis.py): which part limits it."""
    from apm_cli import scenarios as sc
    from apm_cli import store

    case = load_case(case_path)
    truth = store.load_truth(case)
    sfile = Path(case.data.climb).parent / "offtable" / "scenarios.yaml"
    res = {}
    for phase in ("climb", "descent"):
        models = truth_variants(case, sc.ApmModels.from_build(case, out, phase), truth, phase)
        for s in sc.load_scenarios(sfile):
            if s.phase == phase and s.reference is not None:
                start = sc._reference(s, np.sort(np.asarray(s.levels_ft, dtype=float)))
                res[s.name] = {k: sc.time_stats(sc.predict_scenario(m, s, start)["columns"])
                               ["mape_pct"] for k, m in models.items() if k != "APM"}
    return res


def envelope(sp, scen: dict, case_path: Path) -> str:
    """Where a held-out scenario lies against the training tables: Mach at each level
    (against the lowest and highest trained Mach there), temperature, start weight."""
    case = load_case(case_path)
    phase = scen["phase"]
    trained = [t for t in case.data.training if t.phase == phase]
    primary = case.climb_schedule if phase == "climb" else case.descent_schedule
    scheds = [primary] + [t.schedule for t in trained]
    levels = (sp.climb_levels_ft if phase == "climb" else sp.descent_levels_ft)
    h = ft_to_m(np.asarray(levels, dtype=float))
    lo = np.min([s.mach_number(h) for s in scheds], axis=0)
    hi = np.max([s.mach_number(h) for s in scheds], axis=0)
    m = SpeedSchedule(**scen["schedule"]).mach_number(h)
    notes = []
    out_by = float(np.max(np.maximum(lo - m, m - hi)))
    if out_by > 1e-9:
        notes.append(f"Mach outside by up to {out_by:.3f}")
    dts = [0.0] + [t.isa_deviation_k for t in trained]
    if not min(dts) <= scen["isa_deviation_k"] <= max(dts):
        notes.append(f"dT {scen['isa_deviation_k']:+g} K outside {min(dts):+g}..{max(dts):+g}")
    if phase == "climb":
        w_lo, w_hi = float(sp.climb_weights_kg[0]), float(sp.climb_weights_kg[-1])
    else:
        masses = [sp.descent_mass_kg] + [d[0] for d in sp.extra_descents]
        w_lo, w_hi = min(masses), max(masses)
    ws = scen["weights_kg"]
    if min(ws) < w_lo or max(ws) > w_hi:
        notes.append(f"weight outside {w_lo / 1000:g}..{w_hi / 1000:g} t")
    return "inside" if not notes else "outside: " + "; ".join(notes)


def check_aircraft(gen, key: str, work: Path, methods: tuple[str, ...], variant: bool
                   ) -> dict:
    sp = spec_for(gen, key)
    data = work / "data"
    folder = data / sp.folder
    timing = {"generate tables": generate(gen, sp, data)}
    scen_file = folder / "offtable" / "scenarios.yaml"
    cases = {"with": write_case(gen, sp, folder, work / f"{key}.yaml"),
             "without": write_case(gen, sp, folder, work / f"{key}-no-training-climbs.yaml",
                                   training_climbs=False)}
    runs = {}
    for name, m in (("with", methods), ("without", ("improved",))):
        if name == "without" and not variant:
            continue
        out = work / "build" / cases[name].stem
        t = build(cases[name], out, scen_file, m)
        timing.update({f"{k} ({name} training climbs)": v for k, v in t.items()})
        for method in m:
            runs[f"{method}" if name == "with" else "improved, no training climbs"] = collect(
                cases[name], out, method)
    env = {s["scenario"]: envelope(sp, s, cases["with"])
           for s in runs["improved"]["scenarios"]}
    t0 = time.perf_counter()
    diag = diagnosis(cases["with"], work / "build" / cases["with"].stem)
    timing["diagnosis"] = time.perf_counter() - t0
    return {"aircraft": key, "name": sp.name, "engine": sp.engine,
            "case": str(cases["with"]), "timing_s": timing, "runs": runs, "envelope": env,
            "diagnosis": diag,
            "training_climbs": [list(t[:5]) + [list(t[5])] for t in sp.training_climbs]}


def _cell(row: dict) -> str:
    d = row.get("distance_max_pct")
    worst = max(-row["min_pct"], row["max_pct"])
    return (f"{row['mape_pct']:.3f} / {worst:.3f}"
            + ("" if d is None or row["phase"] != "climb" else f" / {d:.3f}"))


def markdown(results: list[dict], argv: list[str], wall: float) -> str:
    lines = [
        "# Issue 25 item 5: an independent aircraft (not bundled)", "",
        f"`python bench/independent_check.py{''.join(' ' + a for a in argv)}`, "
        f"{datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC, {cpu_model()}, "
        f"{os.cpu_count()} cores (shared with other jobs), Python {platform.python_version()}, "
        f"numpy {np.__version__}, openap 2.6.2. Tables generated into a temp folder by "
        "`datasets/generate.py`'s functions (`generate_case`, `generate_training_climbs`, "
        "`generate_offtable`, `generate_offtable_isa`) with this script's `Spec`s; the case "
        "YAML takes every aircraft number from openap's data for the type and every other "
        "setting from the bundled cases; fast GA profile, seed 2026. Reference thrust table: "
        "the bundled JT9D-7A-like table (`datasets/jt9d-7a/thrust.parquet`), as a user's "
        "case gets it.", "",
        "Targets (issue 25): climb MAPE <= 0.5 %, every point within 1.5 %, distance within "
        "1.5 %; descent MAPE <= 1 %, every point within 3 %. Cells: time MAPE / max |error| "
        "(/ distance max |error| for climbs), %, from the start level (start excluded), as "
        "the report's offtable.json. Envelope: against the training tables (primary and "
        "`data.training`): Mach at each table level between the lowest and highest trained "
        "Mach there, dT between the trained ones, start weight inside the table's. `apm` "
        "flags: the quantities apm_cli.limits says a scenario extrapolates. Last column: "
        "the improved build's prediction with its thrust (in descent: idle thrust, throttle "
        "1), its polar or both replaced by the truth's (bench/offtable_diagnosis.py's "
        "variants; at an ISA deviation the truth's ISA thrust times the APM's temperature "
        "law), time MAPE %: "
        "the part whose swap removes the error is the one that limits it (when the fitted "
        "thrust and polar make up for each other, swapping one alone makes it worse).", ""]
    for res in results:
        runs = res["runs"]
        labels = list(runs)
        lines += [f"## {res['name']}, {res['engine']}", "",
                  "Training climbs (`data.training`, besides the descents): "
                  + "; ".join(f"{t[0]} ({t[1]:g}/{t[2]:g}/M{t[3]:g}, dT {t[4]:+g} K, "
                              f"{', '.join(f'{w / 1000:g}' for w in t[5])} t)"
                              for t in res["training_climbs"]) + ".", "",
                  "### Held-out scenarios", "",
                  "| scenario | envelope | apm flags | " + " | ".join(labels)
                  + " | improved MAPE with the truth's thrust / polar / both |",
                  "|---|---|---|" + "---|" * (len(labels) + 1)]
        met = {lab: 0 for lab in labels}
        names = [s["scenario"] for s in runs["improved"]["scenarios"]]
        for name in names:
            cells = []
            flags = ""
            for lab in labels:
                row = next((s for s in runs[lab]["scenarios"] if s["scenario"] == name), None)
                if row is None:
                    cells.append(f"failed: {runs[lab].get('failed', 'no result')}")
                    continue
                miss = target_misses(row)
                met[lab] += not miss
                cells.append(_cell(row) + (" met" if not miss else
                                           " **missed**: " + ", ".join(miss)))
                if lab == "improved":
                    flags = ", ".join(row["extrapolated"]) or "-"
            d = res["diagnosis"].get(name, {})
            lines.append(f"| {name} | {res['envelope'][name]} | {flags} | "
                         + " | ".join(cells) + " | " + " / ".join(
                             f"{d.get(k, float('nan')):.3f}"
                             for k in ("truth thrust", "truth polar", "both truth")) + " |")
        lines += ["", "Scenarios meeting every target: "
                  + "; ".join(f"{lab} {k}/{len(names)}" for lab, k in met.items()) + ".", "",
                  "### In the tables and against the truth", "",
                  "| quantity | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
        for ph in ("climb", "descent"):
            for q in ("time", "distance", "fuel"):
                vals = [runs[lab]["in_table"][ph].get(q) for lab in labels]
                if all(v is None for v in vals):
                    continue
                lines.append(f"| in-table {ph} {q} MAPE / max % | " + " | ".join(
                    "-" if v is None else
                    f"{v['mape_pct']:.3f} / {max(-v['min_pct'], v['max_pct']):.3f}"
                    for v in vals) + " |")
        for q in ("cd_climb", "cd_descent", "thrust_climb", "idle_fraction"):
            vals = [runs[lab]["truth"].get(q) for lab in labels]
            lines.append(f"| truth {q} RMS / max {'points' if q == 'idle_fraction' else '%'} | "
                         + " | ".join("-" if v is None else
                                      f"{v['rms_pct']:.2f} / {v['max_pct']:.2f}"
                                      for v in vals) + " |")
        law = runs["improved"].get("temperature_law") or {}
        if law.get("parameters"):
            p = law["parameters"]
            lines += ["", "Temperature law identified by improved (truth: corner 7 K, lapse "
                      "0.0075 /K, the generator's TRUTH_TEMPERATURE; prior: the case's "
                      "engines.temperature default): " + ", ".join(
                          f"{n} {v['value']:.4g} (se {v['se']:.2g}, {v['determined_by']})"
                          if v["se"] is not None else f"{n} {v['value']:.4g} (prior)"
                          for n, v in p.items()) + "; thrust ratio " + ", ".join(
                          f"at dT {r['isa_deviation_k']:+g} K {r['value']:.4f} (truth "
                          f"{_truth_factor(r['isa_deviation_k']):.4f})"
                          for r in law.get("thrust_ratio", [])) + "."]
        lines += ["", "Wall time: " + ", ".join(f"{k} {v:.0f} s"
                                                for k, v in res["timing_s"].items()) + ".", ""]
    lines += [f"Total wall time {wall:.0f} s.", ""]
    return "\n".join(lines)


def _truth_factor(dt: float) -> float:
    return float(load_generator().truth_temperature_factor(dt))


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", action="append", choices=list(AIRCRAFT),
                    help="repeatable; default: every one")
    ap.add_argument("--work", type=Path, default=None,
                    help="keep the tables, cases and builds here (default: a temp folder)")
    ap.add_argument("--methods", choices=("both", "improved"), default="both")
    ap.add_argument("--no-variant", action="store_true",
                    help="skip the case without the extra training climbs")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "independent_results.md")
    ap.add_argument("--json", type=Path, default=None, help="also write the metrics here")
    args = ap.parse_args(argv)
    if importlib.util.find_spec("openap") is None:
        raise SystemExit("needs openap==2.6.2: pip install -e '.[datasets]'")
    gen = load_generator()
    methods = ("improved", "paper") if args.methods == "both" else ("improved",)
    started = time.perf_counter()
    results = []
    shown = sys.argv[1:] if argv is None else argv
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        base = args.work if args.work is not None else Path(tmp)
        for key in args.aircraft or list(AIRCRAFT):
            r = check_aircraft(gen, key, base / key, methods, not args.no_variant)
            results.append(r)
            print(json.dumps({k: r[k] for k in ("aircraft", "timing_s")}), flush=True)
            # written after each aircraft, so that a later one's failure keeps the others
            text = markdown(results, shown, time.perf_counter() - started)
            args.out.write_text(text)
            if args.json is not None:
                args.json.write_text(json.dumps(results, indent=1, default=float))
    print(text)
    return results


if __name__ == "__main__":
    main()
