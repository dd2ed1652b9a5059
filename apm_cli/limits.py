"""What the APM was fitted on, and where a prediction leaves it.

Every model holds the ranges of the data it was fitted on: the polar its C_L
and Mach ranges (and, with altitude terms, the top of their altitude range),
the thrust model the reference table's Mach and altitude envelope (ISA only),
the altitude model the table's weights, the descent throttle the descent
table's altitudes. A prediction evaluates them at the states of its
quadrature nodes and output levels; :func:`extrapolations` lists every
quantity that leaves its fitted range with the range used, so that nothing is
extrapolated silently (issue 15.4). Each record is
``{model, quantity, unit, fitted: [lo, hi], used: [lo, hi]}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A value counts as inside its range within these absolute tolerances, or within
# SPAN_TOL of the range's width: the quadrature nodes between two table levels reach
# C_L or Mach a hair beyond those of the levels a model was fitted on, which is not
# an extrapolation anyone could see in a result.
_TOL = {"-": 1e-6, "ft": 1e-3, "kg": 1e-3, "K": 1e-9}
SPAN_TOL = 1e-4


@dataclass(frozen=True)
class FittedRange:
    """One quantity of one model and the range it was fitted on.

    ``check_low`` False: only values above ``hi`` leave the range (the polar's
    altitude terms are zero below the crossover by construction)."""

    model: str
    quantity: str
    unit: str
    lo: float
    hi: float
    key: str  # the column of the states that holds the quantity
    check_low: bool = True


def model_ranges(thrust, polar, weight_range_kg=None, weight_model="altitude model",
                 throttle_range_ft=None, weight_quantity="weight") -> list[FittedRange]:
    """The fitted ranges of the models a prediction uses."""
    out = [
        FittedRange("polar", "C_L", "-", *map(float, polar.cl_range), "cl"),
        FittedRange("polar", "Mach", "-", *map(float, polar.mach_range), "mach"),
        FittedRange("thrust", "Mach", "-", *map(float, thrust.mach_range), "mach"),
        FittedRange("thrust", "altitude", "ft", *map(float, thrust.altitude_range_ft),
                    "altitude_ft"),
    ]
    if polar.altitude_degree:
        out.append(FittedRange("polar", "altitude (altitude terms)", "ft",
                               *map(float, polar.altitude_range_ft), "altitude_ft",
                               check_low=False))
    if weight_range_kg is not None:
        out.append(FittedRange(weight_model, weight_quantity, "kg", *map(float, weight_range_kg),
                               "weight_kg"))
    if throttle_range_ft is not None:
        out.append(FittedRange("descent throttle", "altitude", "ft",
                               *map(float, throttle_range_ft), "altitude_ft"))
    return out


def extrapolations(ranges: list[FittedRange], used: dict, isa_deviation_k: float = 0.0
                   ) -> list[dict]:
    """Every fitted range that the states ``used`` (arrays by key) leave.

    A non-zero ISA deviation is recorded against the thrust model, which was
    fitted on an ISA table only (its temperature effect is a model, not a fit).
    """
    found = []
    for r in ranges:
        if r.key not in used:
            continue
        x = np.asarray(used[r.key], dtype=float)
        x = x[np.isfinite(x)]
        if not x.size:
            continue
        if not r.check_low:  # only the part above the range's low end counts
            x = x[x >= r.lo]
            if not x.size:
                continue
        lo, hi = float(x.min()), float(x.max())
        tol = max(_TOL[r.unit], SPAN_TOL * (r.hi - r.lo))
        if hi > r.hi + tol or (r.check_low and lo < r.lo - tol):
            found.append({"model": r.model, "quantity": r.quantity, "unit": r.unit,
                          "fitted": [r.lo, r.hi], "used": [lo, hi]})
    if isa_deviation_k:
        found.append({"model": "thrust", "quantity": "ISA deviation", "unit": "K",
                      "fitted": [0.0, 0.0], "used": [float(isa_deviation_k)] * 2})
    return found


def _num(x: float, unit: str) -> str:
    if unit in ("ft", "kg"):
        return f"{x:,.0f}"
    if unit == "K":
        return f"{x:+g}"
    return f"{x:.5f}"


def describe(record: dict) -> str:
    """One line: ``polar Mach: fitted 0.5010..0.7400, used 0.4450..0.7400``."""
    u = record["unit"]
    suffix = "" if u == "-" else f" {u}"
    lo, hi = record["fitted"]
    a, b = record["used"]
    return (f"{record['model']} {record['quantity']}: fitted {_num(lo, u)}..{_num(hi, u)}"
            f"{suffix}, used {_num(a, u)}..{_num(b, u)}{suffix}")


def merge(records: list[dict]) -> list[dict]:
    """One record per (model, quantity): the union of the ranges used."""
    out: dict[tuple, dict] = {}
    for r in records:
        k = (r["model"], r["quantity"])
        if k in out:
            u = out[k]["used"]
            out[k]["used"] = [min(u[0], r["used"][0]), max(u[1], r["used"][1])]
        else:
            out[k] = {**r, "used": list(r["used"])}
    return list(out.values())


def _velocity_range(velocity):
    """The altitude range [ft] of a fitted TAS model (None for the exact schedule)."""
    pieces = getattr(velocity, "pieces", None)
    if not pieces:
        return None
    from .units import m_to_ft

    return (float(m_to_ft(pieces[0]["h_range_m"][0])), float(m_to_ft(pieces[-1]["h_range_m"][1])))


def _with_velocity(ranges, velocity, phase):
    rng = _velocity_range(velocity)
    if rng is not None:
        ranges.append(FittedRange(f"velocity ({phase})", "altitude", "ft", *rng, "altitude_ft"))
    return ranges


def climb_table(model, used: dict) -> list[dict]:
    """Extrapolations of the table's climb re-prediction at the states it flew
    (``predict.used_states``: every weight, node and level)."""
    ranges = model_ranges(model.thrust, model.polar, model.altitude.weight_range_kg,
                          "altitude model")
    return extrapolations(_with_velocity(ranges, model.velocity, "climb"), used)


def descent_table(model, used: dict, throttle, table) -> list[dict]:
    """Extrapolations of the table's descent re-prediction (every node and level)."""
    rng = getattr(throttle, "altitude_range_ft", None) or (
        float(table["altitude_ft"].min()), float(table["altitude_ft"].max()))
    ranges = model_ranges(model.thrust, model.polar, throttle_range_ft=rng)
    used = {k: used[k] for k in ("mach", "cl", "altitude_ft")}
    return extrapolations(_with_velocity(ranges, model.velocity, "descent"), used)
