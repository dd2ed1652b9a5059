"""What produced each column of the report: model forms, solver, bounds, gaps, warnings.

One description per pipeline (improved, paper, and the paper method fitted by
the paper's own GA when ``OUT/paper-ga`` exists), read from its artefacts
only, so that a column says how it was made rather than what it was meant to be.
"""

from __future__ import annotations

from ._io import Run

INITIAL_CONDITION = (
    "Initial condition: each predicted climb starts at its weight's first table level "
    "with the table's time there, and the descent at the table's first level with its "
    "time; those rows ({n_climb} climb, {n_descent} descent) have zero time error by "
    "construction and are left out of every time statistic (MSE, mean error, MAPE, "
    "min/max, Table 2's time rows). N counts the predicted rows only. The rates at those "
    "rows are predicted, so the rate statistics keep them."
)


def _gap(solver: dict | None):
    return None if not solver else solver.get("gap")


def _profile(settings: dict) -> str:
    return (f"GA {settings.get('variant')} variant, population {settings.get('population'):,}"
            f" x {settings.get('generations'):,} generations x best of {settings.get('runs')}"
            f" runs")


def describe(run: Run) -> dict:
    """Model forms, solver, bounds, gap to the certificate per fit, throttle, warnings."""
    thrust = run.json("thrust.json")
    alt_c, alt_d = run.json("altitude_climb.json"), run.json("altitude_descent.json")
    vel_c, vel_d = run.json("velocity_climb.json"), run.json("velocity_descent.json")
    drag = run.json("drag.json")
    polar = drag["polars"][drag["selected"]]
    throttle = run.json("descent_errors.json")["throttle"]

    gaps: dict[str, float | None] = {}
    if thrust.get("bands"):
        for band in thrust["bands"]:
            lo, hi = band["altitude_ft"]
            gaps[f"thrust {lo:g}..{hi:g} ft"] = _gap(band["solver"])
    else:
        gaps["thrust"] = _gap(thrust["solver"])
    for name, rec in (("altitude climb", alt_c), ("altitude descent", alt_d)):
        gaps[name] = _gap(rec.get("solver"))
    for name, rec in (("velocity climb", vel_c), ("velocity descent", vel_d)):
        for i, f in enumerate(rec.get("fits") or []):
            gaps[f"{name} {i + 1}"] = _gap(f["solver"])
    gaps[f"polar {drag['selected']}"] = _gap(polar.get("solver"))
    gaps["descent throttle"] = _gap(throttle.get("solver"))
    linear = [g for g in gaps.values() if g is not None]

    solvers = []
    for rec in (thrust, alt_c, polar, throttle):
        s = (rec.get("solver") or {}).get("settings")
        if s and _profile(s) not in solvers:
            solvers.append(_profile(s))
    bounds = sorted({tuple(b) for rec in (thrust, alt_c, alt_d, polar)
                     for b in (rec.get("bounds") or {}).values()})
    breaks = thrust.get("breaks_ft") or []
    warnings = []
    for rec in (thrust, alt_c, alt_d, vel_c, vel_d, throttle, *drag["polars"].values()):
        warnings += [w for w in rec.get("bound_warnings") or [] if w not in warnings]
    return {
        "label": run.label,
        "title": run.title,
        # The folder's own name only: the report names no absolute path (it is read
        # elsewhere); paper/ and paper-ga/ sit inside the improved build folder.
        "folder": f"{run.out.name}/",
        "forms": {
            "thrust": f"Eq. ({thrust['equation']}) {thrust['expression']}"
                      + (f", one per rating band (breaks {', '.join(f'{b:g}' for b in breaks)}"
                         " ft)" if breaks else ""),
            "altitude": f"climb {alt_c['equation']}; descent {alt_d['equation']}",
            "velocity": f"climb {vel_c['equation']}; descent {vel_d['equation']}",
            "polar": f"{drag['selected'].upper()} "
                     + (f"Eq. ({polar['equation']})" if polar.get("equation") else
                        f"({(polar.get('solver') or {}).get('solver', 'identified')})")
                     + f", objective: {drag['objective']}",
            "throttle": throttle.get("expression") or f"fixed beta_t = {throttle.get('beta_t')}",
        },
        "solver": "; ".join(solvers) + " (least-squares certificate for every linear fit)",
        "bounds": ", ".join(f"[{lo:g}, {hi:g}]" for lo, hi in bounds),
        "gaps": gaps,
        "max_gap": max(linear) if linear else None,
        "throttle": {k: throttle.get(k) for k in ("model", "direction_rule", "direction",
                                                  "clipping", "fitted_to", "coefficients")},
        "warnings": warnings,
    }


def _throttle_line(t: dict) -> str:
    parts = [f"model {t['model']}"]
    parts += [f"{label} {t[k]}" for k, label in (("fitted_to", "fitted to"),
              ("direction_rule", "rule:"), ("direction", "result: beta_t")) if t.get(k)]
    c = t.get("clipping")
    if c:
        lo, hi = c["unclipped_range"]
        parts.append(f"beta_t {lo:.4g} .. {hi:.4g} before clipping; "
                     + (f"clipped to [0, 1] at {c['n_outside_0_1']} of {c['n']} levels"
                        if c["n_outside_0_1"] and c.get("clipped") else
                        f"outside [0, 1] at {c['n_outside_0_1']} of {c['n']} levels (not clipped)"
                        if c["n_outside_0_1"] else "inside [0, 1]: no clipping"))
    return "; ".join(parts)


THROTTLE_NOTE = (
    "A throttle schedule fitted to the descent table's times (method paper) makes the "
    "time-to-descend row an in-sample fit, not a prediction. The idle thrust of improved's "
    "joint identification is fitted to the descent tables' rates, so time to descend is "
    "in-sample with respect to those rates, not the times."
)


def markdown(descriptions: list[dict]) -> list[str]:
    """The 'how each column was made' sections of errors.md."""
    lines = ["## How each column was made", ""]
    for d in descriptions:
        gap = "-" if d["max_gap"] is None else f"{d['max_gap']:.3g}"
        lines += [f"### {d['title']} (`{d['folder']}`)", "",
                  f"- thrust: {d['forms']['thrust']}",
                  f"- altitude: {d['forms']['altitude']}",
                  f"- velocity: {d['forms']['velocity']}",
                  f"- drag polar: {d['forms']['polar']}",
                  f"- descent throttle: {d['forms']['throttle']}",
                  f"- solver: {d['solver']}",
                  f"- coefficient bounds (normalised): {d['bounds']}",
                  f"- largest gap to the certificate over the linear fits: {gap} ("
                  + ", ".join(f"{k} {'-' if v is None else format(v, '.3g')}"
                              for k, v in d["gaps"].items()) + ")",
                  f"- throttle: {_throttle_line(d['throttle'])}", ""]
        if d["warnings"]:
            lines += [f"Warnings ({len(d['warnings'])}):", ""]
            lines += [f"- {w}" for w in d["warnings"]] + [""]
    lines += [THROTTLE_NOTE, ""]
    return lines
