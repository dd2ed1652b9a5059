"""Which part of the APM limits the off-table predictions: thrust, polar or throttle.

    python bench/offtable_diagnosis.py [--config configs/b737-400.yaml] [--build DIR]
                                       [--out bench/offtable_diagnosis.md]

Every held-out scenario of ``datasets/<case>/offtable/scenarios.yaml`` that has a
reference is predicted four times from a build (``build/<case>``, the case's
method, or ``--build``): the APM as fitted; with the truth thrust in place of
the scaled reference-engine model (``truth/thrust.parquet``: OpenAP's climb
thrust at the fixed reference rate of climb, 2,000 ft/min, the thrust the tables were
flown with since issue 13; in descent the truth idle thrust replaces beta_t x the
climb model); with the
truth polar in place of the fitted one (``truth/drag_polar.parquet``, a quartic
in C_L least-squares fitted at each node's Mach over C_L 0.1..1.0); and with
both. A scenario whose error disappears with the truth thrust is limited by the
thrust model (or the throttle in descent), with the truth polar by the polar.
Diagnosis only: the truth never enters the APM. An improved build's models are its
joint identification's: corrected thrust, physical polar and identified idle.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import sys
from pathlib import Path

import numpy as np

from apm_cli import scenarios as sc
from apm_cli import store
from apm_cli.config import load_case
from apm_cli.units import m_to_ft

ROOT = Path(__file__).resolve().parents[1]
CL_FIT = np.linspace(0.1, 1.0, 46)


class TruthThrust:
    """Total thrust of the real engines from the truth grid (climb or idle column)."""

    def __init__(self, case, truth, column, breaks_ft):
        self.case, self.truth, self.column, self.breaks_ft = case, truth, column, breaks_ft
        self.mach_range, self.altitude_range_ft = (0.0, 0.9), (0.0, 45000.0)

    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        h_ft = m_to_ft(np.asarray(altitude_m, dtype=float))
        return np.asarray(throttle) * store.truth_thrust_n(self.case, self.truth, mach, h_ft,
                                                           self.column)


class TruthPolar:
    """The truth polar as a quartic in C_L at each Mach (least squares over CL_FIT)."""

    form, altitude_degree = "truth", 0
    cl_range, mach_range = (0.05, 1.0), (0.30, 0.85)

    def __init__(self, truth):
        self.truth = truth
        self.pinv = np.linalg.pinv(np.vander(CL_FIT, 5, increasing=True))  # (5, n)

    def cl_polynomial(self, mach, altitude_ft=None):
        m = np.asarray(mach, dtype=float)
        cd = store.truth_cd(self.truth, np.broadcast_to(CL_FIT, m.shape + CL_FIT.shape),
                            np.repeat(m[..., None], CL_FIT.size, axis=-1))
        return cd @ self.pinv.T


def variants(case, base: sc.ApmModels, truth, phase):
    breaks = tuple(getattr(base.thrust, "breaks_ft", ()))
    if phase == "climb":
        thrust = TruthThrust(case, truth, "thrust_climb_n", (30000.0,))
        t_models = dataclasses.replace(base, thrust=thrust)
    else:  # idle: the truth's idle thrust, throttle 1
        thrust = TruthThrust(case, truth, "thrust_idle_n", breaks)
        t_models = dataclasses.replace(base, thrust=thrust,
                                       throttle=lambda h: np.ones(np.shape(h)))
    polar = TruthPolar(truth)
    return {"APM": base, "truth thrust": t_models,
            "truth polar": dataclasses.replace(base, polar=polar),
            "both truth": dataclasses.replace(t_models, polar=polar)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", type=Path, default=ROOT / "configs" / "b737-400.yaml")
    p.add_argument("--build", type=Path, default=None)
    p.add_argument("--method", default=None)
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "offtable_diagnosis.md")
    args = p.parse_args(argv)
    case = load_case(args.config)
    if args.method:
        case = dataclasses.replace(case, method=args.method)
    folder = args.build or ROOT / "build" / case.case / ("paper" if case.method == "paper"
                                                          else "")
    truth = store.load_truth(case)
    sfile = ROOT / "datasets" / case.case / "offtable" / "scenarios.yaml"
    label = case.method
    lines = [f"## {case.case}, method {label}, {dt.date.today().isoformat()}", "",
             f"Build {folder}; scenarios {sfile.relative_to(ROOT)}. Time from the start level, "
             "start level excluded: MAPE % (min .. max %).", "",
             "| scenario | APM | truth thrust | truth polar | both truth |",
             "|---|---|---|---|---|"]
    for phase in ("climb", "descent"):
        base = sc.ApmModels.from_build(case, folder, phase)
        models = variants(case, base, truth, phase)
        for s in sc.load_scenarios(sfile):
            if s.phase != phase or s.reference is None:
                continue
            start = sc._reference(s, np.sort(np.asarray(s.levels_ft)))
            cells = []
            for m in models.values():
                st = sc.time_stats(sc.predict_scenario(m, s, start)["columns"])
                cells.append("-" if st is None else
                             f"{st['mape_pct']:.2f} ({st['min_pct']:+.2f} .. {st['max_pct']:+.2f})")
            lines.append(f"| {s.name} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n\n"
    print(text)
    header = "" if args.out.exists() else (
        "# Off-table diagnosis\n\n`bench/offtable_diagnosis.py`: each held-out scenario "
        "with the APM's thrust and polar swapped for the truth's (see its docstring).\n\n")
    with args.out.open("a") as f:
        f.write(header + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
