"""Benchmark of scenario prediction: 100 climb scenarios x 11 weights (issue 12).

    python bench/scenario_bench.py [--build DIR] [--config configs/b737-400.yaml]
                                   [--repeat 3] [--out bench/scenario_results.md]

The models are loaded once from a build folder (``--build``, default
``build/<case>``; built into a temp folder first, through fit-fuel, when it lacks them:
~10-20 s).
The 100 scenarios span CAS 250..320 kt, Mach 0.70..0.80 and ISA -20..+20 K,
each with 11 start masses over the climb table's range and 27 levels
(10,000..36,000 ft). The timed part is the library's
``scenarios.predict_scenarios`` for all of them (the engine ``predict.fly``: integration
with the fuel model's mass loop, states at the levels, extrapolation records; no file
I/O). Best of ``--repeat``, wall clock and CPU time of this process; target 0.5 s
(issue 22). The integration error is stated by step halving: the same scenarios at
half the case's ``predict.step_ft``, the largest change of any time, fuel and distance.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import append_section, cpu_model, report_rows
from predict_bench import NEEDED

from apm_cli import artefacts as art
from apm_cli import predict
from apm_cli import scenarios as sc
from apm_cli.config import load_case
from apm_cli.run import run_stages
from apm_cli.schedule import SpeedSchedule

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 0.5
N_SCENARIOS = 100
N_WEIGHTS = 11


def make_scenarios(case) -> list[sc.Scenario]:
    table = art.read_table(case.data.climb, "climb")
    w_lo, w_hi = float(table["weight_kg"].min()), float(table["weight_kg"].max())
    weights = tuple(np.linspace(w_lo, w_hi, N_WEIGHTS))
    levels = tuple(float(h) for h in range(10000, 36001, 1000))
    out = []
    for i in range(N_SCENARIOS):
        cas = 250.0 + 70.0 * (i % 10) / 9
        mach = 0.70 + 0.10 * (i // 10) / 9
        dt_k = -20.0 + 40.0 * ((i * 7) % 11) / 10
        out.append(sc.Scenario(f"bench-{i:03d}", "climb",
                               SpeedSchedule(250.0, 10000.0, cas, mach), dt_k, levels, weights,
                               None, Path("bench")))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "b737-400.yaml")
    p.add_argument("--build", type=Path, default=None)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "scenario_results.md")
    args = p.parse_args(argv)
    return on_a_build(load_case(args.config), args.build, args)


def on_a_build(case, build: Path | None, args) -> int:
    """``run`` on ``build`` (default ``build/<case>``) if it holds the fitted models with
    the fuel model (the mass along the path is what the engine's mass loop solves), else
    on a temp build through fit-fuel."""
    folder = build or ROOT / "build" / case.case
    if all((folder / n).is_file() for n in (*NEEDED, "fuel.json")):
        return run(case, folder, str(folder), args)
    with tempfile.TemporaryDirectory(prefix="apm-bench-") as tmp:
        started = time.perf_counter()
        run_stages(case, Path(tmp), until="fit-fuel")
        note = f"a temp build ({time.perf_counter() - started:.1f} s to fit)"
        print(note, file=sys.stderr)
        return run(case, Path(tmp), note, args)


def run(case, folder: Path, source: str, args) -> int:
    models = sc.ApmModels.from_build(case, folder, "climb")
    items = [(s, None) for s in make_scenarios(case)]
    times, cpu = [], []
    for _ in range(args.repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        results = sc.predict_scenarios(models, items)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    half = sc.predict_scenarios(models, items, step_ft=models.step_ft / 2)
    halving = {k: max(float(np.nanmax(np.abs(a["columns"][k] - b["columns"][k]), initial=0.0))
                      for a, b in zip(results, half, strict=True))
               for k in ("time_pred_min", "fuel_pred_kg", "distance_pred_nm")
               if k in results[0]["columns"]}
    passes = np.concatenate([r["flight"].mass_passes for r in results])
    stops = sum(len(r["stops"]) for r in results)
    rows_out = sum(r["columns"]["time_pred_min"].size for r in results)
    best, median = min(times), float(np.median(times))
    machine = f"{os.cpu_count()} cores ({cpu_model()})"
    date = dt.date.today().isoformat()
    rows = [
        ("scenarios", f"{N_SCENARIOS} x {N_WEIGHTS} weights x 27 levels "
                      f"({rows_out} rows out; {stops} weights stopped below the top)"),
        ("step", f"{models.step_ft:g} ft, 3-point Gauss-Legendre"),
        ("integration error (step halving)",
         f"time {halving['time_pred_min']:.1e} min, fuel {halving.get('fuel_pred_kg', 0):.1e} "
         f"kg, distance {halving['distance_pred_nm']:.1e} NM (largest change at "
         f"{models.step_ft / 2:g} ft)"),
        ("mass passes per weight",
         f"{passes.mean():.2f} on average, at most {passes.max()} (one polar evaluation "
         f"each; residual < {predict.MASS_TOLERANCE_KG:g} kg, cos gamma change < "
         f"{predict.GAMMA_TOLERANCE:g})"),
        ("best of " + str(args.repeat), f"{best:.3f} s wall, {min(cpu):.3f} s CPU"),
        ("median", f"{median:.3f} s wall"),
        ("target", f"<= {TARGET_S} s: {'met' if best <= TARGET_S else 'NOT met'}"),
        ("load average (1 min) after", f"{os.getloadavg()[0]:.1f}"),
    ]
    text = report_rows(
        f"scenario prediction, method {case.method}, {machine}, {date}",
        f"## scenarios, {date}", case, source, machine, rows)
    append_section(args.out, text, "# Scenario benchmark\n\n`bench/scenario_bench.py`: time of "
                   "`apm_cli.scenarios.predict_scenarios` for 100 climb scenarios x 11 weights, "
                   "best of N.\n\n")
    return 0 if best <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
