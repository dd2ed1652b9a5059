"""An APM's parts against the truth behind the tables, where a case has one.

Times on the training table cannot tell a right APM from one whose thrust
error is absorbed into drag and throttle (Eq. 1 sees only T - D). Where the
truth is known (``datasets/<case>/truth/``) each part is compared along the
paths the tables fly, at the truth's own states:

- ``cd_climb`` / ``cd_descent``: the polar at the truth's (C_L, M, h) against
  the truth's C_D, relative error;
- ``thrust_climb``: the maximum climb thrust model at the truth's (M, h)
  against the generator's thrust along the climb, relative error;
- ``thrust_descent``: throttle x maximum climb thrust (the model a descent flies,
  physical.idle_thrust) against the truth's idle thrust, relative error;
- ``idle_fraction``: the model's descent thrust as a fraction of the truth's
  maximum climb thrust at the same (M, h), against the truth's idle fraction;
  in points of that fraction x 100 (so 2.0 = 0.02), not relative.

Rows: ``{quantity, method, rms_pct, max_pct}`` (+ ``n``, and for the idle
fraction the mean model and truth values).
"""

from __future__ import annotations

import numpy as np

from . import store
from .config import TRUTH_QUANTITIES
from .models import physical as phys
from .units import ft_to_m

QUANTITIES = TRUTH_QUANTITIES  # the rows, and report.truth_limits' keys


def _row(quantity, method, err_pct, **extra) -> dict:
    e = np.asarray(err_pct, dtype=float)
    return {"quantity": quantity, "method": method, "n": int(e.size),
            "rms_pct": float(np.sqrt(np.mean(e**2))), "max_pct": float(np.max(np.abs(e))),
            **extra}


def truth_rows(case, truth: dict, method: str, thrust, polar, throttle) -> list[dict]:
    """The rows above for one APM: ``thrust`` (max climb, all engines), ``polar``,
    ``throttle(altitude_ft)`` the descent setting."""
    cw, dt = truth["climb_weight"], truth["descent_truth"]
    rows = []
    for name, t in (("cd_climb", cw), ("cd_descent", dt)):
        cd = polar.cd(t["cl"], t["mach"], t["altitude_ft"], allow_extrapolation=True)
        rows.append(_row(name, method, 100 * (cd / t["cd"] - 1)))
    t_climb = thrust.thrust_n(cw["mach"], ft_to_m(cw["altitude_ft"]), 1.0,
                              allow_extrapolation=True)
    rows.append(_row("thrust_climb", method, 100 * (t_climb / cw["thrust_n"] - 1)))
    h = dt["altitude_ft"]
    full = phys.idle_thrust(thrust).thrust_n(dt["mach"], ft_to_m(h), 1.0,
                                             allow_extrapolation=True)
    t_idle = np.asarray(throttle(h), dtype=float) * full
    rows.append(_row("thrust_descent", method, 100 * (t_idle / dt["thrust_n"] - 1)))
    climb_truth = store.truth_thrust_n(case, truth, dt["mach"], h)
    f_model, f_truth = t_idle / climb_truth, dt["thrust_n"] / climb_truth
    rows.append(_row("idle_fraction", method, 100 * (f_model - f_truth),
                     model_mean=float(np.mean(f_model)), truth_mean=float(np.mean(f_truth)),
                     truth_range=[float(f_truth.min()), float(f_truth.max())]))
    return rows


def check(rows: list[dict], limits: dict, method: str) -> list[str]:
    """One message per row of ``method`` beyond its ``{quantity: {rms_pct, max_pct}}``
    limit (``report.truth_limits`` of the case)."""
    failing = []
    for r in rows:
        lim = limits.get(r["quantity"])
        if r["method"] != method or not lim:
            continue
        for key in ("rms_pct", "max_pct"):
            if key in lim and not r[key] <= lim[key]:
                failing.append(f"{r['quantity']} ({method}): {key} {r[key]:.3g} exceeds the "
                               f"limit {lim[key]:g}")
    return failing


NOTE = ("Where the truth behind the tables is known: each part of the APM along the truth's "
        "climb and descent states. C_D and thrust: relative error in %; idle fraction: the "
        "model's descent thrust over the truth's maximum climb thrust at the same (M, h), "
        "minus the truth's, in points x 100 (2.0 = 0.02). `apm report --check-truth` checks "
        "the case's method against `report.truth_limits`.")
HEADER = ("Quantity", "Method", "N", "RMS %", "Max %", "Note")


def cells(rows: list[dict]) -> list[list[str]]:
    out = []
    for r in rows:
        note = ""
        if r["quantity"] == "idle_fraction":
            lo, hi = r["truth_range"]
            note = f"model mean {r['model_mean']:.4f}, truth {lo:.4f}..{hi:.4f}"
        out.append([r["quantity"], r["method"], str(r["n"]), f"{r['rms_pct']:.2f}",
                    f"{r['max_pct']:.2f}", note])
    return out


def markdown(rows: list[dict]) -> str:
    from .report.table2 import markdown_table

    return "\n".join(["## The APM against the truth", "", NOTE, "",
                      markdown_table(list(HEADER), cells(rows)), ""])


def build_rows(case, out, method: str) -> list[dict]:
    """The rows of the pipeline of ``method`` built in ``out``: its thrust and polar
    through the store, its descent throttle as predict-descent applied it."""
    import dataclasses

    from . import artefacts as art

    truth = store.load_truth(case)
    if truth is None or "climb_weight" not in truth or "descent_truth" not in truth:
        return []
    case_m = dataclasses.replace(case, method=method)
    pred, _ = art.read_parquet(out / "descent_prediction.parquet", "predict-descent")

    def throttle(h):
        return np.interp(h, pred["altitude_ft"], pred["throttle"])

    return truth_rows(case_m, truth, method, store.load_thrust(case_m, out),
                      store.load_polar(case_m, out), throttle)
