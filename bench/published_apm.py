"""The published APM chained as we read the paper: does it reach section 6's accuracy?

    python bench/published_apm.py [--config configs/b737-400.yaml] [--out bench/published_apm.md]

Only the paper's own numbers (apm_cli/data/paper/coefficients.yaml): its Eq. (4) for
the JT9D-7A scaled to the case's engines by the take-off-thrust ratio, its polar
Eq. (13) and its TAS lines Eqs. (16)/(19), at the paper's grid (11 weights 37,500 ..
62,500 kg, 10,000 .. 36,000 ft; the descent 10,000 .. 37,000 ft), constant mass. Its
rates of climb from the energy equation (1) are compared with the rates of its own
altitude model, Eq. (15) at Eq. (14)'s time of each level; its times to climb (the
rates integrated from Eq. (14)'s time at 10,000 ft) with Eq. (14)'s times; and the
throttle setting beta_t that makes Eq. (1) give Eq. (18)'s rate of descent, at
45,000 .. 65,000 kg (the paper does not give its descent mass). No table is read.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import os
import platform
from pathlib import Path

import numpy as np
from _machine import cpu_model
from scipy.optimize import brentq

from apm_cli import physics, predict
from apm_cli.config import load_case
from apm_cli.paper import load_published
from apm_cli.units import ft_min_to_m_s, m_to_ft

WEIGHTS_KG = np.arange(37500.0, 62501.0, 2500.0)
CLIMB_FT = np.arange(10000.0, 36001.0, 1000.0)
DESCENT_FT = np.arange(10000.0, 37001.0, 1000.0)
DESCENT_MASSES_KG = np.arange(45000.0, 65001.0, 5000.0)


def _invert(f, level, lo, hi):
    """The time in [lo, hi] min where the altitude model f(t) reaches ``level``."""
    return brentq(lambda t: f(t) - level, lo, hi, xtol=1e-10)


def climb(apm, thrust, wing_area_m2, step_ft: float = 50.0) -> dict:
    alt = apm.altitude_climb
    rate_pct, time_pct = [], []
    for w in WEIGHTS_KG:
        t = np.array([_invert(lambda x, w=w: alt.altitude_ft(x, w, True), h, 0.5, 60.0)
                      for h in CLIMB_FT])
        eq15 = alt.roc_at(w, CLIMB_FT, t, allow_extrapolation=True)
        state = predict.flight_state(apm.velocity_climb, thrust, CLIMB_FT, w)
        roc, *_ = predict.rates(state, 1.0, apm.polar, wing_area_m2)
        rate_pct.append(100 * (roc / ft_min_to_m_s(eq15) - 1))
        nodes, weights, segs = predict.quadrature_nodes(
            CLIMB_FT, [float(m_to_ft(apm.velocity_climb.crossover_m))], step_ft)
        node_state = predict.flight_state(apm.velocity_climb, thrust, nodes, w)
        node_roc, *_ = predict.rates(node_state, 1.0, apm.polar, wing_area_m2)
        times = predict.integrate(node_roc, weights, segs, CLIMB_FT.size, t[0])
        time_pct.append(100 * (times[1:] / t[1:] - 1))  # the start level is the condition
    r, e = np.concatenate(rate_pct), np.concatenate(time_pct)
    return {"rate_min_pct": float(r.min()), "rate_max_pct": float(r.max()),
            "time_mape_pct": float(np.mean(np.abs(e))), "time_min_pct": float(e.min()),
            "time_max_pct": float(e.max()), "n": int(e.size)}


def descent(apm, thrust, wing_area_m2) -> list[dict]:
    alt = apm.altitude_descent
    t = np.array([_invert(lambda x: alt.altitude_ft(x, None, True), h, 1.0, 60.0)
                  for h in DESCENT_FT])
    rod = ft_min_to_m_s(np.abs(alt.roc_at(None, DESCENT_FT, t, allow_extrapolation=True)))
    rows = []
    for m in DESCENT_MASSES_KG:
        s = predict.flight_state(apm.velocity_descent, thrust, DESCENT_FT, m)
        gamma = physics.flight_path_angle_rad(rod, s.tas_m_s)
        cl = physics.lift_coefficient(s.mass_kg, gamma, s.q_pa, wing_area_m2)
        drag = apm.polar.cd(cl, s.mach, allow_extrapolation=True) * s.q_pa * wing_area_m2
        beta = (drag - s.mass_kg * physics.G0 * s.factor * rod / s.tas_m_s) / s.thrust_full_n
        negative = DESCENT_FT[beta < 0]
        rows.append({"mass_kg": float(m), "beta_min": float(beta.min()),
                     "beta_max": float(beta.max()),
                     "negative_below_ft": float(negative.max()) if negative.size else None})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/b737-400.yaml")
    ap.add_argument("--out", default="bench/published_apm.md")
    args = ap.parse_args()
    case = load_case(args.config)
    apm = load_published()
    s = case.aircraft.wing_area_m2
    lines = [
        "# The published APM, chained as we read the paper",
        "",
        f"`python bench/published_apm.py --config {args.config}`, "
        f"{datetime.date.today().isoformat()}, {cpu_model()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}. The paper's coefficients only (no table): "
        "Eq. (4) scaled to the case's engines (the paper's take-off-thrust ratio, and the "
        "other two `engines.scaling` choices), Eq. (13), Eqs. (16)/(19), constant mass, at "
        "the paper's 11 weights x 27 levels. The paper's section 6: time to climb MAPE "
        "0.41 % (-0.995 .. +0.975 %); its Table 2: dh/dt (climb) MSE 87.9 (ft/min)^2.",
        "",
        "| thrust scaling | rate of climb, Eq. (1) vs its own Eq. (15) "
        "| time to climb vs its own Eq. (14): MAPE | min .. max | N |",
        "|---|---|---|---|---|",
    ]
    descents = {}
    takeoff = apm.thrust.for_engines(dataclasses.replace(case.engines, scaling="takeoff"))
    variants = [(sc, apm.thrust.for_engines(dataclasses.replace(case.engines, scaling=sc)))
                for sc in ("takeoff", "reference_point", "interpolated")]
    # How far from the take-off ratio the thrust would have to be for the chain to close:
    # another rating of either engine (e.g. the CFM56-3B-1's 20,000 lbf is x 0.91).
    variants += [(f"takeoff, thrust x {k:.2f}", takeoff.with_scaling(
        ratio_takeoff=takeoff.ratio_takeoff * k)) for k in (0.95, 0.90)]
    for scaling, thrust in variants:
        c = climb(apm, thrust, s)
        descents[scaling] = descent(apm, thrust, s)
        lines.append(f"| {scaling} | {c['rate_min_pct']:+.1f} .. {c['rate_max_pct']:+.1f} % "
                     f"| {c['time_mape_pct']:.2f} % | {c['time_min_pct']:+.2f} .. "
                     f"{c['time_max_pct']:+.2f} % | {c['n']} |")
    lines += ["", "Throttle setting beta_t (fraction of the scaled climb rating, take-off "
              "scaling) that gives Eq. (18)'s rate of descent at each level, 10,000 .. "
              "37,000 ft:", "", "| mass kg | beta_t min .. max | negative at and below |",
              "|---|---|---|"]
    for r in descents["takeoff"]:
        below = "-" if r["negative_below_ft"] is None else f"{r['negative_below_ft']:,.0f} ft"
        lines.append(f"| {r['mass_kg']:,.0f} | {r['beta_min']:+.3f} .. {r['beta_max']:+.3f} "
                     f"| {below} |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
