"""Prediction bands (issue 26): their cost beside the point prediction, and their
calibration on every bundled case's held-out scenarios (datasets/<case>/offtable/).

    .venv/bin/python bench/band_bench.py [--cases a320 b737-400] [--out /tmp/band_bench]

Per case it builds the improved method (``apm run``, into ``--out/<case>-<variant>``) with
the case's ``data.training`` as configured and with its descents only, then times the
table re-predictions and the scenarios with and without their bands (best of ``--repeat``)
and measures the calibration (apm_cli/report/calibration.py). Writes
bench/band_results.md.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from apm_cli import artefacts as art  # noqa: E402
from apm_cli import (  # noqa: E402
    bands,
    config,
    predict,
    scenarios,
    store,  # noqa: E402
)
from apm_cli.report import calibration  # noqa: E402


def best(fn, repeat):
    out, t = None, float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t = min(t, time.perf_counter() - t0)
    return out, t


def variant_case(case_file: Path, folder: Path, descents_only: bool) -> Path:
    raw = yaml.safe_load(case_file.read_text())
    base = case_file.parent
    data = raw["data"]
    for k in ("thrust", "climb", "descent", "truth"):
        if k in data:
            data[k] = str((base / data[k]).resolve())
    training = []
    for t in data.get("training", []) or []:
        if descents_only and t["phase"] != "descent":
            continue
        training.append({**t, "table": str((base / t["table"]).resolve())})
    data["training"] = training
    if not training:
        data.pop("training")
    ga = raw.get("ga", {})
    if isinstance(ga.get("profile"), str) and ga["profile"].endswith(".yaml"):
        ga["profile"] = str((base / ga["profile"]).resolve())
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / case_file.name
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


def timings(case, out: Path, scen: Path, repeat: int) -> dict:
    rec = bands.load(out)
    res = {}
    table = art.read_table(case.data.climb, "climb")
    model = predict.ClimbModel.from_stage(case, out)
    point, tp = best(lambda: predict.predict_climb(case, model, table), repeat)
    _, tb = best(lambda: bands.table_bands(case, model, table, rec, dict(point,
                 columns=dict(point["columns"]))), repeat)
    res["predict-climb (table)"] = (tp, tb)
    dtab = art.read_table(case.data.descent, "descent")
    dmodel = predict.DescentModel.from_stage(case, out, dtab)
    throttle, _ = store.load_idle_throttle(out)
    point, tp = best(lambda: predict.predict_descent(case, dmodel, dtab, throttle), repeat)
    _, tb = best(lambda: bands.table_bands(case, dmodel, dtab, rec, dict(
        point, columns=dict(point["columns"])), throttle), repeat)
    res["predict-descent (table)"] = (tp, tb)
    for phase in ("climb", "descent"):
        models = scenarios.ApmModels.from_build(case, out, phase)
        items = [(sc, scenarios._reference(sc, np.sort(np.asarray(sc.levels_ft, dtype=float)), {})
                  if sc.reference is not None else None)
                 for sc in scenarios.load_scenarios(scen) if sc.phase == phase]
        items = [(sc, st) for sc, st in items]
        results, tp = best(lambda m=models, i=items: scenarios.predict_scenarios(m, i), repeat)
        _, tb = best(lambda m=models, i=items, rs=results: [
            bands.scenario_bands(m, sc, dict(r, columns=dict(r["columns"])), rec)
            for (sc, _), r in zip(i, rs, strict=True)], repeat)
        res[f"{phase} scenarios ({len(items)})"] = (tp, tb)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=["a320", "b737-400"])
    ap.add_argument("--out", type=Path, default=Path("/tmp/band_bench"))
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    apm = str(Path(sys.executable).parent / "apm")
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip() or "?"
    lines = ["# Prediction bands: cost and calibration (issue 26)", "",
             f"`.venv/bin/python bench/band_bench.py --cases {' '.join(a.cases)}` (best of "
             f"{a.repeat}), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{platform.node()} ({os.cpu_count()} cores, shared with other jobs), commit "
             f"{commit}. Band = the ensemble of bands.json flown in one predict.fly call per "
             "leg (apm_cli/bands.py). \"descents only\": the case's `data.training` without "
             "its climbs (a temporary case file outside configs/).", ""]
    overview = ["| case | coverage | table half-width climb / descent % | scenarios sharp "
                "| band / point cost, worst |", "|---|---|---|---|---|"]
    cal_rows = []
    for name in a.cases:
        scen = ROOT / "datasets" / name / "offtable" / "scenarios.yaml"
        raw = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
        has_climbs = any(t["phase"] == "climb" for t in raw["data"].get("training") or [])
        for variant in (["configured", "descents only"] if has_climbs else ["configured"]):
            folder = a.out / f"{name}-{variant.replace(' ', '-')}"
            cfile = variant_case(ROOT / "configs" / f"{name}.yaml", folder,
                                 variant != "configured")
            out = folder / "build"
            subprocess.run([apm, "run", "--config", str(cfile), "--out", str(out),
                            "--method", "improved", "--quiet", "--workers", "1"], check=True,
                           stdout=subprocess.DEVNULL)
            for phase in ("climb", "descent"):
                subprocess.run([apm, f"predict-{phase}", "--config", str(cfile), "--out",
                                str(out), "--scenario", str(scen), "--quiet"], check=True,
                               stdout=subprocess.DEVNULL)
            case = config.load_case(cfile)
            label = f"{name} ({variant}" + ("" if has_climbs else
                                             ": its training tables are all descents") + ")"
            lines += [f"## {label}", "", "| prediction | point [s] | band [s] | band / point |",
                      "|---|---|---|---|"]
            cost = timings(case, out, scen, a.repeat)
            for k, (tp, tb) in cost.items():
                lines.append(f"| {k} | {tp:.3f} | {tb:.3f} | {tb / tp:.2f} |")
            tables = {}
            for phase in ("climb", "descent"):
                b = json.loads((out / f"{phase}_errors.json").read_text())["bands"]["time"]
                tables[phase] = b
            summ = scenarios.committed_summary(out)
            rec = calibration.record(out, summ, tables)
            cal_rows.append((label, rec))
            overview.append(
                f"| {label} | {100 * rec['coverage']:.1f} % of {rec['points']} | "
                f"{tables['climb']['median_half_width_pct']:.3f} / "
                f"{tables['descent']['median_half_width_pct']:.3f} | "
                f"{sum(r['sharp'] for r in rec['per_scenario'])} of {len(rec['per_scenario'])} "
                f"| {max(tb / tp for tp, tb in cost.values()):.2f} |")
            lines += ["", f"Coverage {100 * rec['coverage']:.1f} % of {rec['points']} "
                      "held-out points (start levels excluded); table re-prediction median "
                      "half-width: " + ", ".join(
                          f"{ph} {t['median_half_width_pct']:.3f} % (max "
                          f"{t['max_half_width_pct']:.3f} %, driven by {t['driven_by']})"
                          for ph, t in tables.items()), "",
                      "| scenario | coverage | points | median half-width % | MAPE % | "
                      "<= 3 MAPE + 0.2 |", "|---|---|---|---|---|---|"]
            for r in rec["per_scenario"]:
                lines.append(f"| {r['scenario']} | {100 * r['coverage']:.0f} % | {r['points']} "
                             f"| {r['median_half_width_pct']:.3f} | {r['mape_pct']:.3f} | "
                             f"{'yes' if r['sharp'] else 'no'} |")
            nr = [f"{e['scenario']} +-{e['bands']['time']['median_half_width_pct']:.2f} % "
                  f"(driven by the {e['bands']['time'].get('driven_by')})"
                  for e in summ["scenarios"] if not e.get("stats") and e.get("bands")]
            if nr:
                lines += ["", "Without a reference (not in the calibration), median "
                          "half-width: " + "; ".join(nr) + "."]
            lines.append("")
    lines[4:4] = ["Targets: coverage >= 85 %, table half-width <= 0.3 %, each scenario's "
                  "median half-width <= 3 x its MAPE + 0.2 %, band cost <= 3 x the point.",
                  "", *overview, ""]
    (ROOT / "bench" / "band_results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
