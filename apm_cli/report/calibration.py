"""The report's "Calibration" section: are the 90 % bands (apm_cli/bands.py) honest?

Per held-out scenario with a reference (``<out>/scenarios/``, improved only): the
fraction of its points (the start level excluded) whose reference time lies inside the
band, the median half-width [% of the predicted time] and the scenario's MAPE; over all
of them the coverage, and the table re-predictions' median half-width. Targets
(issue 26): coverage >= 85 %, table half-width <= 0.3 %, each scenario's half-width
<= 3 x its MAPE + 0.2 %. ``report/calibration.json`` holds
``{"coverage", "points", "per_scenario": [{"scenario", "coverage",
"median_half_width_pct", "mape_pct"}], "tables", "targets"}``.
"""

from __future__ import annotations

from html import escape
from pathlib import Path

import numpy as np

from .. import artefacts as art

COVERAGE_TARGET, TABLE_WIDTH_PCT, MAPE_FACTOR, MAPE_OFFSET_PCT = 0.85, 0.3, 3.0, 0.2


def scenario_rows(out: Path, summary: dict) -> tuple[list[dict], int, int]:
    rows, inside, points = [], 0, 0
    for e in summary.get("scenarios", []):
        path = out / "scenarios" / e["file"]
        if not e.get("stats") or not path.is_file():
            continue
        c, _ = art.read_parquet(path, "predict-" + e["phase"])
        if "time_pred_p05_min" not in c or "time_min" not in c:
            continue
        ok = np.isfinite(c["time_pred_min"]) & (c["time_min"] > 0)
        r, lo, hi = c["time_min"][ok], c["time_pred_p05_min"][ok], c["time_pred_p95_min"][ok]
        fin = np.isfinite(lo) & np.isfinite(hi)
        hit = fin & (lo <= r) & (r <= hi)
        hw = 50.0 * (hi - lo)[fin] / c["time_pred_min"][ok][fin]
        mape = float(e["stats"]["mape_pct"])
        width = float(np.median(hw)) if hw.size else float("nan")
        rows.append({"scenario": e["scenario"], "phase": e["phase"],
                     "coverage": float(hit.mean()) if r.size else 0.0, "points": int(r.size),
                     "median_half_width_pct": width, "mape_pct": mape,
                     "sharp": bool(width <= MAPE_FACTOR * mape + MAPE_OFFSET_PCT)})
        inside += int(hit.sum())
        points += int(r.size)
    return rows, inside, points


def record(out: Path, summary: dict | None, tables: dict) -> dict | None:
    """calibration.json's content, or None without bands in the scenario results."""
    rows, inside, points = scenario_rows(out, summary or {})
    if not rows:
        return None
    return {"coverage": inside / points if points else 0.0, "points": points,
            "per_scenario": rows, "tables": tables,
            "targets": {"coverage": COVERAGE_TARGET, "table_half_width_pct": TABLE_WIDTH_PCT,
                        "scenario_half_width_pct": f"{MAPE_FACTOR:g} x MAPE + "
                                                   f"{MAPE_OFFSET_PCT:g}"}}


def build(improved, found, report_dir: Path) -> tuple[str, str]:
    """The section (markdown, html) and calibration.json, when the improved run's
    scenarios carry bands; ("", "") otherwise."""
    summary = next((s for run, s in found if run.out == improved.out), None)
    tables = {}
    for phase in ("climb", "descent"):
        b = improved.json(f"{phase}_errors.json").get("bands", {}).get("time")
        if b:
            tables[phase] = {"median_half_width_pct": b["median_half_width_pct"],
                             "max_half_width_pct": b["max_half_width_pct"],
                             "driven_by": b.get("driven_by")}
    rec = record(improved.out, summary, tables)
    if rec is None:
        return "", ""
    art.write_json(report_dir / "calibration.json", rec)
    head = ["scenario", "coverage", "median half-width %", "MAPE %", "within 3 MAPE + 0.2"]
    cells = [[r["scenario"], f"{100 * r['coverage']:.0f} % of {r['points']}",
              f"{r['median_half_width_pct']:.3f}", f"{r['mape_pct']:.3f}",
              "yes" if r["sharp"] else "no"] for r in rec["per_scenario"]]
    tab = "; ".join(f"{ph} {t['median_half_width_pct']:.3f} % (widest {t['max_half_width_pct']:.3f}"
                    f" %, driven by {t['driven_by']})" for ph, t in tables.items())
    text = (f"90 % bands from the identification's ensemble (bands.json: parameter covariance "
            f"and structural alternatives, docs/identification.md). Held-out points inside "
            f"their band: {100 * rec['coverage']:.1f} % of {rec['points']} (target "
            f"{100 * COVERAGE_TARGET:.0f} %). Table re-prediction median half-width: {tab} "
            f"(target {TABLE_WIDTH_PCT} %).")
    md = ["", "## Calibration", "", text, "", "| " + " | ".join(head) + " |",
          "|" + "---|" * len(head)] + ["| " + " | ".join(c) + " |" for c in cells]
    from .html import _table

    return "\n".join(md) + "\n", (f"<h2>Calibration</h2><p>{escape(text)}</p>"
                                  + _table(head, cells))
