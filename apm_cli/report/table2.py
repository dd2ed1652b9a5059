"""Table 2 of the paper: the MSE of every model and output, ours next to the paper's.

Section 6 defines each row: the propulsive (T), aerodynamic (C_D), altitude (h)
and velocity (V) models against the data they were fitted to, and the outputs
(time to climb/descend, dh/dt) against the table and the rates the APM was
derived from. Where the truth behind the bundled tables is known, a second set
of rows measures the APM against the truth instead (``truth_rows``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..config import load_yaml
from ..errors import InputError
from ..models import fitting
from ..units import n_to_lbf
from ._io import Run

ROW_NAMES = ("T", "C_D", "h_climb", "V_climb", "h_descent", "V_descent",
             "time_to_climb", "time_to_descent", "dhdt_climb", "dhdt_descent")

LABELS = {
    "T": "T", "C_D": "C_D", "h_climb": "h (climb)", "V_climb": "V (climb)",
    "h_descent": "h (descent)", "V_descent": "V (descent)",
    "time_to_climb": "Time-to-climb", "time_to_descent": "Time-to-descent",
    "dhdt_climb": "dh/dt (climb)", "dhdt_descent": "dh/dt (descent)",
}

INTERVAL_UNITS = {
    "T": "lbf", "C_D": "1", "h_climb": "ft", "V_climb": "m/s", "h_descent": "ft",
    "V_descent": "m/s", "time_to_climb": "min", "time_to_descent": "min",
    "dhdt_climb": "ft/min", "dhdt_descent": "ft/min",
}


def default_table2_path() -> Path:
    from ..resources import paper_file

    return paper_file("table2.yaml")


def _number(x, where: str, path: Path, positive: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        raise InputError(f"{path}: {where} must be a finite number, got {x!r}")
    if positive and not x > 0:
        raise InputError(f"{path}: {where} must be positive, got {x!r}")
    return float(x)


def load_paper_table(path: Path) -> dict:
    """The paper's Table 2 (and section 6's error figures) from ``table2.yaml``:
    ``{"rows": {name: row}, "errors": {...}, "path": Path}``. An InputError naming the
    file if it is missing, not YAML, or a row is missing, unknown, duplicated or has a
    non-positive MSE."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: paper Table 2 file not found")
    doc = load_yaml(path, "paper Table 2 file")
    if not isinstance(doc, dict) or not isinstance(doc.get("rows"), list):
        raise InputError(f"{path}: expected a mapping with a 'rows' list "
                         "([{name, mse, unit, n, interval, interval_unit}, ...])")
    rows: dict[str, dict] = {}
    for i, r in enumerate(doc["rows"]):
        where = f"rows[{i}]"
        if not isinstance(r, dict) or "name" not in r or "mse" not in r:
            raise InputError(f"{path}: {where} needs at least 'name' and 'mse'")
        name = r["name"]
        if name not in ROW_NAMES:
            raise InputError(f"{path}: {where}.name {name!r} is not a Table 2 row; "
                             f"expected one of {', '.join(ROW_NAMES)}")
        if name in rows:
            raise InputError(f"{path}: {where}: row {name!r} appears twice")
        row = {"name": name, "mse": _number(r["mse"], f"{where}.mse", path, positive=True),
               "unit": str(r.get("unit", "")), "n": r.get("n"),
               "interval_unit": str(r.get("interval_unit", ""))}
        iv = r.get("interval")
        if iv is not None:
            if not isinstance(iv, list) or len(iv) != 2:
                raise InputError(f"{path}: {where}.interval must be [low, high]")
            row["interval"] = [_number(v, f"{where}.interval", path) for v in iv]
        rows[name] = row
    missing = [n for n in ROW_NAMES if n not in rows]
    if missing:
        raise InputError(f"{path}: Table 2 rows missing: {', '.join(missing)}")
    errors = doc.get("errors") or {}
    if not isinstance(errors, dict):
        raise InputError(f"{path}: 'errors' must be a mapping")
    return {"rows": rows, "errors": errors, "path": path}


def _row(name: str, metrics: dict | None, unit: str, paper: dict, compared: str,
         where: str) -> dict:
    if not metrics or metrics.get("mse") is None:
        raise InputError(f"{where}: no MSE for Table 2 row {name}; rerun that stage")
    mse = float(metrics["mse"])
    paper_mse = paper["rows"][name]["mse"]
    iv = metrics.get("interval")
    return {
        "name": name,
        "mse": mse,
        "unit": unit,
        "n": int(metrics["n"]),
        "interval": [float(iv[0]), float(iv[1])] if iv else None,
        "interval_unit": INTERVAL_UNITS[name],
        "paper_mse": paper_mse,
        "paper_n": paper["rows"][name].get("n"),
        "ratio": mse / paper_mse,
        "compared": compared,
    }


def model_rows(run: Run, paper: dict) -> list[dict]:
    """Table 2 as section 6 defines it, for one pipeline."""
    thrust = run.json("thrust.json")["metrics"]
    drag = run.json("drag.json")
    sel = drag["selected"]
    climb = run.json("climb_errors.json")["errors"]
    descent = run.json("descent_errors.json")["errors"]
    out = run.out
    return [
        _row("T", thrust, thrust.get("unit", "lbf^2"), paper,
             "Eq. (4) vs the reference engine's thrust table (one engine)",
             str(out / "thrust.json")),
        _row("C_D", drag["polars"][sel]["metrics"], "1", paper,
             f"{sel.upper()} polar vs the C_D derived from the climb data",
             str(out / "drag.json")),
        _row("h_climb", run.json("altitude_climb.json")["metrics"], "ft^2", paper,
             "climb altitude model vs the climb table", str(out / "altitude_climb.json")),
        _row("V_climb", run.json("velocity_climb.json")["metrics"], "(m/s)^2", paper,
             "climb TAS model vs the climb table's TAS", str(out / "velocity_climb.json")),
        _row("h_descent", run.json("altitude_descent.json")["metrics"], "ft^2", paper,
             "descent altitude model vs the descent table",
             str(out / "altitude_descent.json")),
        _row("V_descent", run.json("velocity_descent.json")["metrics"], "(m/s)^2", paper,
             "descent TAS model vs the descent table's TAS",
             str(out / "velocity_descent.json")),
        _row("time_to_climb", climb["time"]["all"], "min^2", paper,
             "predicted vs tabulated time to climb", str(out / "climb_errors.json")),
        _row("time_to_descent", descent["time"]["all"], "min^2", paper,
             "predicted vs tabulated time to descend", str(out / "descent_errors.json")),
        _row("dhdt_climb", climb["rate_vs_derivation"]["all"], "(ft/min)^2", paper,
             "APM rate of climb vs the rates the APM was derived from",
             str(out / "climb_errors.json")),
        _row("dhdt_descent", descent["rate_vs_derivation"]["all"], "(ft/min)^2", paper,
             "APM rate of descent vs the reference rates of its method",
             str(out / "descent_errors.json")),
    ]


def _metrics(pred, ref) -> dict | None:
    """fitting.metrics over the points where both are known (the truth may be NaN)."""
    pred, ref = np.asarray(pred, dtype=float), np.asarray(ref, dtype=float)
    ok = np.isfinite(pred) & np.isfinite(ref)
    return fitting.metrics(pred[ok] - ref[ok], ref[ok]) if ok.any() else None


def truth_rows(run: Run, paper: dict, engine_count: int) -> list[dict]:
    """The APM against the truth that generated the bundled tables.

    T is per engine in lbf^2 (the model's scaled Eq. 4 against the real
    engines' thrust at each climb point); C_D is the fitted polar against the
    truth polar at the derived (C_L, M) points; dh/dt and times are against
    the table (which the truth generated).
    """
    pts = run.parquet("drag_points.parquet")
    fit = run.parquet("drag_fit.parquet")
    if "thrust_truth_n" not in pts or "cd_truth" not in fit:
        return []
    sel = run.selected_polar
    climb = run.json("climb_errors.json")["errors"]
    descent = run.json("descent_errors.json")["errors"]
    where = str(run.out)
    rows = []
    t = _metrics(n_to_lbf(pts["thrust_n"]) / engine_count,
                 n_to_lbf(pts["thrust_truth_n"]) / engine_count)
    if t is not None:
        rows.append(_row("T", t, "lbf^2", paper,
                         "scaled thrust model vs the real engines along the climb, "
                         "per engine", where))
    cd = _metrics(fit[f"cd_{sel}"], fit["cd_truth"])
    if cd is not None:
        rows.append(_row("C_D", cd, "1", paper,
                         f"fitted {sel.upper()} polar vs the truth polar at the derived points",
                         where))
    rows += [
        _row("time_to_climb", climb["time"]["all"], "min^2", paper,
             "predicted vs tabulated (true) time to climb", where),
        _row("time_to_descent", descent["time"]["all"], "min^2", paper,
             "predicted vs tabulated (true) time to descend", where),
        _row("dhdt_climb", climb["rate_vs_reference"]["all"], "(ft/min)^2", paper,
             "APM rate of climb vs the table's (true) roc_ft_min", where),
        _row("dhdt_descent", descent["rate_vs_reference"]["all"], "(ft/min)^2", paper,
             "APM rate of descent vs the table's (true) rod_ft_min", where),
    ]
    return rows


def check_table2(rows: list[dict], factor: float,
                 per_row: dict[str, float] | None = None) -> list[dict]:
    """The rows (with ``name`` and ``ratio``, ours / paper) whose ratio exceeds the
    allowed one: ``per_row``'s for its name (``case.table2_factors``), else ``factor``.
    Each failing row gets an ``allowed`` key; a row without a finite ratio fails."""
    per_row = per_row or {}
    failing = []
    for row in rows:
        allowed = float(per_row.get(row["name"], factor))
        ratio = row.get("ratio")
        if ratio is None or not math.isfinite(ratio) or ratio > allowed:
            failing.append({**row, "allowed": allowed})
    return failing


# --- rendering -------------------------------------------------------------------------


def fmt(x, spec: str = ".4g") -> str:
    if x is None:
        return "-"
    return format(x, spec)


def fmt_interval(iv) -> str:
    return "-" if not iv else f"{fmt(iv[0], '.5g')} to {fmt(iv[1], '.5g')}"


COLUMNS = ("Row", "MSE (ours)", "Unit", "N", "Interval (ours)", "MSE (paper)", "N (paper)",
           "Ratio ours/paper", "Allowed", "Within")


def same_aircraft(case, table2_path: Path | None) -> bool:
    """Whether Table 2's numbers are this aircraft's: a table the user gave is taken to
    be; the bundled one is the paper's B737-400 (Table 1: wing area and MTOW within 5 %)."""
    from ..resources import paper_file

    bundled = paper_file("table2.yaml")
    if table2_path is not None and Path(table2_path).read_bytes() != bundled.read_bytes():
        return True  # (read already: load_paper_table checked the file)
    t1 = load_yaml(paper_file("table1.yaml"), "paper table")["aircraft"]
    a = case.aircraft
    return (abs(a.wing_area_m2 / t1["wing_area_m2"] - 1) < 0.05
            and abs(a.mtow_kg / t1["mtow_kg"] - 1) < 0.05)


OTHER_AIRCRAFT_NOTE = (
    "The paper's Table 2 is the Boeing 737-400's: for this aircraft the ratios are for "
    "orientation only, not a pass or fail ('-' under Within); `apm report --table2 FILE` "
    "compares with this aircraft's own numbers.")


def failed_lines(table2: dict) -> list[str]:
    """One line per column that could not be reported (a failed or stale baseline)."""
    return [f"{Run.TITLES.get(label, label)}: failed, not shown: {why}"
            for label, why in (table2.get("failed") or {}).items()]


def table_cells(rows: list[dict], factors: dict[str, float],
                factor: float = 1.0, compare: bool = True) -> list[list[str]]:
    """One list of display strings per row, in the order of ``COLUMNS``; ``Allowed``
    is the row's factor in ``factors``, else ``factor`` (what the check applies);
    ``compare`` off (another aircraft than the table's): ``-`` under Within."""
    cells = []
    for r in rows:
        allowed = float(factors.get(r["name"], factor))
        cells.append([
            LABELS[r["name"]], fmt(r["mse"]), r["unit"], str(r["n"]),
            (fmt_interval(r["interval"]) + ("" if r["interval_unit"] in ("1", "") else
                                             f" {r['interval_unit']}")), fmt(r["paper_mse"]),
            str(r.get("paper_n") or "-"), fmt(r["ratio"], ".3g"), fmt(allowed, "g"),
            "-" if not compare else "yes" if r["ratio"] <= allowed else "NO",
        ])
    return cells


def markdown_table(header, cells) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in cells]
    return "\n".join(lines)


# Which row sets belong to which method (the check applies to the first of each).
METHOD_SETS = {"improved": ("rows", "truth_rows"),
               "paper": ("paper_method_rows", "paper_method_truth_rows")}

SETS = (
    ("rows", "Improved method, as section 6 defines each row"),
    ("paper_method_rows", "Paper method (fitted by the case's GA profile), as section 6 "
                          "defines each row"),
    ("paper_ga_rows", "Paper method fitted by the paper's GA (`make paper-ga`), as section 6 "
                      "defines each row"),
    ("truth_rows", "Improved method against the truth behind the bundled tables"),
    ("paper_method_truth_rows", "Paper method against the truth behind the bundled tables"),
)

NOTES = (
    "MSE ratio = ours / paper's Table 2. `Allowed` is the case's "
    "`report.table2_factors` (1 unless set); `apm report --check-table2 --factor F` "
    "applies F to every row.",
    "T: thrust in lbf (the paper prints lb), one engine. In the section 6 rows it is "
    "Eq. (4) against the reference engine's table; in the truth rows it is the scaled model "
    "against the case's engines in the model that generated the tables, along the climb, "
    "per engine.",
    "dh/dt (section 6 rows): the APM's rate against the rates the APM was derived from "
    "(the table's rates for the improved method, the altitude model's Eq. 15/18 for the "
    "paper method). Truth rows: against the table's rates.",
    "The h and V rows are already against the tables, which the truth generated, so they "
    "have no separate truth row.",
    "Time rows: the copied start row of each climb and of the descent (the initial "
    "condition, zero error by construction) is left out; N counts the predicted rows.",
    "Which model forms and which solver made each set, and each fit's gap to the "
    "least-squares certificate: errors.md and report.html, 'How each column was made'.",
)


def markdown(table2: dict) -> str:
    factors = table2.get("factors", {})
    compare = table2.get("same_aircraft", True)
    parts = [f"# Table 2: {table2['case']}", "",
             f"Paper table: `{table2['paper_table']}`", ""]
    parts += [f"**{line}**\n" for line in failed_lines(table2)]
    for key, title in SETS:
        rows = table2.get(key)
        if not rows:
            continue
        parts += [f"## {title}", "",
                  markdown_table(COLUMNS, table_cells(rows, factors, compare=compare)), ""]
    notes = NOTES if compare else (OTHER_AIRCRAFT_NOTE, *NOTES)
    parts += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(parts)
