"""What ``apm run`` says when it ends: the baseline's failure, implausible identification
results, and the accuracy of each method (in-table, against the truth, scenarios).

The paper method is the baseline: when it cannot be built for a case (a stage stops,
or a trajectory cannot be completed) ``apm run`` records why in ``<out>/paper/failed.json``,
says so in one yellow line and goes on; the report shows the column as failed with
that reason. Plain functions over the artefacts; the CLI prints the lines.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from . import artefacts as art
from .artefacts import method_out
from .errors import InputError

FAILED = "failed.json"


def record_failure(out: Path, stage: str, reason: str) -> None:
    """``<out>/failed.json``: the stage of this method's pipeline that stopped, and why."""
    art.write_json(Path(out) / FAILED, {"stage": stage, "reason": reason})


def clear_failure(out: Path) -> None:
    (Path(out) / FAILED).unlink(missing_ok=True)


def _read(path: Path) -> dict:
    """The JSON artefact at ``path``; {} when it is missing or damaged."""
    try:
        return art.read_json(path)
    except (InputError, ValueError):
        return {}


def recorded_failure(out: Path) -> str | None:
    """The reason ``apm run`` recorded for this folder, or None."""
    rec = _read(Path(out) / FAILED)
    return f"{rec['stage']}: {rec['reason']}" if "stage" in rec and "reason" in rec else None


def prediction_failures(out: Path) -> list[str]:
    """The trajectories a method's predict stages could not complete (their ``failures``)."""
    return [f"predict-{phase}: {f}" for phase in ("climb", "descent")
            for f in _read(Path(out) / f"{phase}_errors.json").get("failures", [])]


def paper_failed(out: Path, rows: list[dict], exc: Exception, on_stage=None,
                 stages: tuple[str, ...] = ()) -> str:
    """A paper-method stage stopped: record why (the report's column), report its row
    through ``on_stage``; ``rows`` are the rows reported so far, ``stages`` the stage
    names in order (the first not done is the one that stopped)."""
    done = {r["stage"] for r in rows if r.get("method") == "paper"}
    stage = next((s for s in stages if s not in done), stages[-1] if stages else "?")
    reason = " ".join(str(exc).split())
    record_failure(out, stage, reason)
    row = {"stage": stage, "method": "paper", "out": str(out), "status": "failed",
           "reason": "stopped (below)", "wall_time_s": 0.0, "warnings": []}
    if on_stage is not None:
        on_stage(row)
    return f"{stage}: {reason}"


def after_method(method: str, out: Path, strict: bool) -> dict[str, str]:
    """After a method's stages ran: ``{method: why}`` when the baseline's trajectories
    could not all be completed (an error with ``strict``)."""
    from .predict import PredictionError

    clear_failure(out)
    failed = prediction_failures(out) if method == "paper" else []
    if failed and strict:
        raise PredictionError(f"--strict: the paper method (the baseline) failed: "
                              f"{'; '.join(failed)}")
    return {method: "; ".join(failed)} if failed else {}


def failure_line(method: str, why: str) -> str:
    return (f"the {method} method (the baseline) failed: {why}; the report shows its column "
            "as failed (apm run --strict makes this an error)")


# Identification results that are numbers but not physics: a part pinned at its bound.
def identification_warnings(out: Path) -> list[str]:
    """A thrust-correction knot or an idle value of ``identification.json`` at its bound."""
    ident = _read(Path(out) / "identification.json")
    warnings = []
    idle = ident.get("idle") or {}
    lo, hi = idle.get("bounds") or (0.0, 1.0)
    values = ident.get("idle_values") or []
    if idle.get("fixed") is None and values:
        pinned = [v for v in values if v <= lo + 1e-4 or v >= hi - 1e-4]
        if pinned:
            zero = " (no thrust at all in the descents)" if min(pinned) <= lo + 1e-4 else ""
            warnings.append(
                f"identification: idle fraction {pinned[0]:.4f} is at its bound "
                f"[{lo:g}, {hi:g}]{zero}: implausible; the scaled reference thrust or the "
                "descent tables are the likely cause (engines.scaling, docs/data.md), or set "
                "identification.idle_prior (docs/identification.md)")
    corr = ident.get("thrust_correction") or {}
    clo, chi = corr.get("bounds") or (0.0, 1e9)
    knots = [(h, v) for h, v in zip(corr.get("knots_ft", []), corr.get("values", []),
                                    strict=False) if v <= clo * 1.001 or v >= chi * 0.999]
    if knots:
        h, v = knots[0]
        warnings.append(
            f"identification: thrust correction {v:.3f} at {h:,.0f} ft is at its bound "
            f"[{clo:g}, {chi:g}]: the scaled reference-engine thrust is far from these "
            "engines'; check engines.takeoff_thrust_lbf / max_climb_thrust_lbf and "
            "engines.scaling (docs/data.md)")
    return warnings


def _pct(stats: dict | None) -> str:
    if not stats or stats.get("mape_pct") is None:
        return "-"
    worst = max(abs(stats.get("min_pct") or 0.0), abs(stats.get("max_pct") or 0.0))
    return f"{stats['mape_pct']:.3g} % (max {worst:.3g} %)"


def _method_lines(label: str, out: Path, failure: str | None) -> list[str]:
    if failure is not None:
        return [f"  {label:10s}failed: {failure}"]
    parts = []
    for phase in ("climb", "descent"):
        try:
            errors = art.read_json(out / f"{phase}_errors.json")["errors"]
        except (InputError, KeyError, ValueError):
            return [f"  {label:10s}not built"]
        parts.append(f"{phase} {_pct(errors['time'].get('all'))}")
        fuel = (errors.get("fuel") or {}).get("all")
        if fuel and fuel.get("mape_pct") is not None:
            parts[-1] += f", fuel {fuel['mape_pct']:.3g} %"
    return [f"  {label:10s}" + "; ".join(parts)]


def _scenario_lines(label: str, out: Path) -> list[str]:
    lines = []
    for e in _read(out / "scenarios" / "summary.json").get("scenarios", []):
        stats = e.get("stats") or {}
        what = (f"time MAPE {_pct(stats)}" if stats.get("mape_pct") is not None
                else "no reference table")
        lines.append(f"  {label:10s}{e.get('phase', '')} {e.get('scenario', '?')}: {what}")
    return lines


def band_lines(out: Path) -> list[str]:
    """The widest 90 % time band of the predictions (apm_cli/bands.py) and what drives it."""
    found = []
    for phase in ("climb", "descent"):
        b = (_read(out / f"{phase}_errors.json").get("bands") or {}).get("time")
        if b:
            found.append((b["max_half_width_pct"], f"{phase} table", b))
    for e in _read(out / "scenarios" / "summary.json").get("scenarios", []):
        b = (e.get("bands") or {}).get("time")
        if b:
            found.append((b["max_half_width_pct"], f"scenario {e.get('scenario')}", b))
    if not found:
        return []
    w, where, b = max(found, key=lambda x: x[0])
    at = b.get("widest_at", {})
    return [f"widest 90 % band: {where}, +-{w:.2g} % of the time at "
            f"{at.get('altitude_ft', 0):,.0f} ft, {at.get('weight_kg', 0):,.0f} kg; driven by "
            f"the {b.get('driven_by', '?')} (bands.json)"]


def accuracy_lines(out: Path, methods: tuple[str, ...], truth_rows: list[dict] | None = None,
                   failures: dict[str, str] | None = None) -> list[str]:
    """The closing summary of ``apm run``: time errors against the tables per method,
    the parts against the truth where the case has one, the scenarios."""
    failures = failures or {}
    lines = ["accuracy, time against the tables (MAPE, max |error|):"]
    for m in methods:
        lines += _method_lines(m, method_out(out, m), failures.get(m))
    if truth_rows:
        lines.append("against the truth (RMS / max % error; idle fraction in points):")
        for m in methods:
            rows = [r for r in truth_rows if r.get("method") == m]
            if rows:
                lines.append(f"  {m:10s}" + "; ".join(
                    f"{r['quantity']} {r['rms_pct']:.2f}/{r['max_pct']:.2f}" for r in rows))
    scen = [line for m in methods if m not in failures
            for line in _scenario_lines(m, method_out(out, m))]
    if scen:
        lines += ["scenarios (time against their reference tables):", *scen]
    lines += [line for m in methods if m not in failures
              for line in band_lines(method_out(out, m))]
    # 80 columns: a long line goes on under its method's column
    return [w for line in lines
            for w in textwrap.wrap(line, 79, subsequent_indent=" " * 12) or [""]]
