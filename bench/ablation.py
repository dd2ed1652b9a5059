"""Each improvement of the `improved` method measured against `paper` on the same data.

Runs the whole pipeline (fast GA profile) for: the paper method, the improved
method (its joint identification), and the improved method with one improvement
switched off at a time (``improved.<flag>`` in the case). The flags the joint
identification made inert were removed in issue 22; their last measured effect
is in docs/method.md, "Removed flags". Prints a table and writes
``bench/ablation.md`` with the machine and the date.

    python bench/ablation.py [--config configs/b737-400.yaml]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import cpu_model

from apm_cli import artefacts as art
from apm_cli.config import load_case
from apm_cli.run import run_stages


def run(case, out: Path) -> dict:
    summary = run_stages(case, out, allow_dropped=True)  # dropped points: counted in the table
    drag, fitted = summary["derive-drag"], summary["fit-drag"]
    fits, selected = fitted["fits"], fitted["selected"]
    climb_errors = summary["predict-climb"]["errors"]
    climb = climb_errors["time"]["all"]
    descent = summary["predict-descent"]["errors"]["time"]["all"]
    row = {"cd_mse": fits[selected]["mse"], "climb": climb, "descent": descent,
           "fuel": climb_errors["fuel"]["all"], "distance": climb_errors["distance"]["all"],
           "dropped": len(drag["dropped"])}
    cols, _ = art.read_parquet(out / "drag_fit.parquet")
    if "cd_truth" in cols:
        d = cols[f"cd_{selected}"] - cols["cd_truth"]
        row["polar_truth_rms"] = float(np.sqrt(np.mean(d**2)))
        row["derived_truth_rms"] = drag["truth"]["cd_rms_error"]
    return row


def variants(case):
    yield "paper", dataclasses.replace(case, method="paper")
    improved = dataclasses.replace(case, method="improved")
    yield "improved (all)", improved
    flags = dataclasses.asdict(case.improvements)
    for f, on in flags.items():  # each improvement switched (off if on, on if off)
        imp = dataclasses.replace(case.improvements, **{f: not on})
        yield f"improved with {f}={not on}", dataclasses.replace(improved, improvements=imp)


def fmt(row) -> str:
    c, d = row["climb"], row["descent"]
    truth = f"{row['polar_truth_rms']:.2e}" if "polar_truth_rms" in row else "-"
    return (f"| {c['mape_pct']:.3f} | {c['min_pct']:+.3f} .. {c['max_pct']:+.3f} "
            f"| {d['mape_pct']:.3f} | {d['min_pct']:+.3f} .. {d['max_pct']:+.3f} "
            f"| {c['n']} / {d['n']} | {row['dropped']} | {row['cd_mse']:.3e} | {truth} "
            f"| {row['fuel']['mape_pct']:.3f} | {row['fuel']['min_pct']:+.3f} .. "
            f"{row['fuel']['max_pct']:+.3f} | {row['distance']['mape_pct']:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/b737-400.yaml")
    ap.add_argument("--out", default="bench/ablation.md")
    args = ap.parse_args()
    case = load_case(args.config)
    lines = [
        f"# Ablation of the improved method: {case.case}",
        "",
        f"`python bench/ablation.py --config {args.config}` (fast GA profile), "
        f"{datetime.date.today().isoformat()}, {cpu_model()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}.",
        "",
        "Time to climb / to descend errors against the table, over the predicted rows only "
        "(N: the copied start row of each climb and of the descent, the initial condition, "
        "is left out); points derive-drag dropped; C_D MSE of the selected polar "
        "against the derived points; RMS of the fitted polar against the truth polar at the "
        "same (C_L, M). `paper` is bounded to [-1, 1]; `wide_bounds=False` puts the improved "
        "method on the same bounds. Fuel and distance to climb (issue 14) leave out each "
        "weight's start level too; `fuel_model=False` takes the mass along the path from the "
        "table's fuel_kg (with `fuel_burn`) instead of the predicted burn. The flags that "
        "the joint identification made inert were removed in issue 22; their last measured "
        "effect is in docs/method.md, \"Removed flags\".",
        "",
        "| variant | climb MAPE % | climb min..max % | descent MAPE % | descent min..max % "
        "| N climb / descent | dropped | C_D MSE | polar vs truth RMS | fuel MAPE % "
        "| fuel min..max % | distance MAPE % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for i, (name, variant) in enumerate(variants(case)):
            row = run(variant, Path(tmp) / str(i))
            lines.append(f"| {name} " + fmt(row))
            print(lines[-1], flush=True)
    lines += ["", f"Wall time {time.perf_counter() - started:.0f} s."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
