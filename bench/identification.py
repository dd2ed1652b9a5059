"""Identifiability study and the joint identification measured against the truth.

For each case: the joint fit's singular values, condition number and weakest
direction (idle fraction free and fixed), the effect of each extra training table
of the case's ``data.training`` (primary tables only, each extra table added alone,
all), what 0.01 of idle-fraction error
costs, what a wrong idle prior costs, model-form variants against the truth
(C_D along climb and descent, climb thrust, idle fraction), and, with
``--pipeline``, the whole pipeline (fast GA profile) for paper, improved and
improved (its joint identification; improved without it, removed in issue 22, is
in bench/identification.md's earlier runs and docs/method.md): truth rows, time errors in-table, and
the held-out off-table scenarios of ``datasets/<case>/offtable/scenarios.yaml``
(the statistics of the report's offtable.json, against issue 12's targets); with
openap installed (the ``[datasets]`` extra) also with a second climb schedule in
``data.training`` (datasets/generate.py ``SECOND_CLIMB``, generated into a temp folder).
Prints Markdown and writes ``bench/identification.md``.

    python bench/identification.py [--config configs/b737-400.yaml ...] [--pipeline]
    python bench/identification.py --forms   # the knots' Mach forms only (issue 25)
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

from _machine import cpu_model

from apm_cli import identify as idf
from apm_cli import scenarios as sc
from apm_cli import store
from apm_cli import truth as tr
from apm_cli.config import load_case
from apm_cli.run import run_stages

ROOT = Path(__file__).resolve().parents[1]
# Issue 12's off-table targets: MAPE and every point's time error [%]; distance [%].
TARGETS = {"climb": {"mape_pct": 0.5, "point_pct": 1.5, "distance_pct": 1.5},
           "descent": {"mape_pct": 1.0, "point_pct": 3.0, "distance_pct": None}}


def fit_truth(case, truth, reference, settings, extra=None):
    # with what the other climb tables determine (Mach shape, temperature law: issue 25)
    fit = idf.fit_case(case, reference, settings, idf.case_tables(case, extra=extra))
    p = fit.problem
    rows = tr.truth_rows(case, truth, "joint", p.thrust(fit.theta, reference),
                         p.polar(fit.theta), p.idle_schedule(fit.theta))
    return fit, {r["quantity"]: r for r in rows}


def fmt_truth(rows) -> str:
    return " | ".join(f"{rows[q]['rms_pct']:.2f} / {rows[q]['max_pct']:.2f}"
                      for q in ("cd_climb", "cd_descent", "thrust_climb", "idle_fraction"))


TRUTH_HEADER = ("C_D climb RMS / max % | C_D descent RMS / max % | thrust climb RMS / max % "
                "| idle fraction RMS / max (x100)")


def study(case, lines: list[str]) -> None:
    truth = store.load_truth(case)
    reference = idf.reference_thrust_model(case)
    base = idf.settings_for(case)
    fit, rows = fit_truth(case, truth, reference, base)
    p = fit.problem
    f_truth = rows["idle_fraction"]["truth_mean"]
    lines += [f"## {case.case}", "",
              "Rows: " + ", ".join(f"{r.size} {r.phase} ({r.key})" for r in p.rows)
              + f". Fit: {fit.status}. "
              f"Rate misfit RMS: " + ", ".join(f"{k} {v:.2f} ft/min" for k, v in
                                               idf.record(fit, False)["rms_ft_min"].items())
              + f". Idle fraction fitted {fit.idle_fraction:.4f}; truth along the descent "
              f"{rows['idle_fraction']['truth_range'][0]:.4f}..."
              f"{rows['idle_fraction']['truth_range'][1]:.4f} (mean {f_truth:.4f}).", "",
              "| parameter | value |", "|---|---|"]
    lines += [f"| {k} | {v:.6g} |" for k, v in fit.coefficients().items()]
    for label, fix in (("idle fraction free", False), ("idle fraction fixed at the fit", True)):
        st = idf.identifiability(fit, fix_idle=fix)
        w = st["weakest_direction"]
        top = sorted(w.items(), key=lambda kv: -abs(kv[1]))[:4]
        worth = st["per_ft_min_rms_along_weakest"]
        lines += ["", f"### Identifiability, {label}", "",
                  "Singular values (ft/min of RMS rate per 100 % change of each parameter): "
                  + ", ".join(f"{x:.4g}" for x in st["singular_values_ft_min"]) + ".", "",
                  f"Condition number **{st['condition_number']:.0f}**. Weakest direction: "
                  + ", ".join(f"{k} {v:+.3f}" for k, v in top)
                  + f". 1 ft/min of RMS misfit along it is worth "
                  f"{worth.get('climb_thrust_rms_pct', float('nan')):.2f} % of climb thrust and "
                  f"{worth['cd_rms_pct']:.2f} % of C_D (RMS)."
                  + (f" At a bound (left out): {', '.join(st['at_bound'])}."
                     if st["at_bound"] else "")]
    table_effects(case, truth, reference, base, lines)
    sens = idf.idle_sensitivity(p, fit.idle_values, 0.01)
    lines += ["", "Idle fraction 0.01 too high (every idle value fixed at the fit's + 0.01): "
              f"C_D moves {sens['cd_rms_pct']:.2f} % RMS, climb "
              f"thrust {sens['climb_thrust_rms_pct']:.2f} % RMS; rate misfit "
              f"{sens['rms_ft_min'][0]:.2f} -> {sens['rms_ft_min'][1]:.2f} ft/min.", "",
              "### Against the truth: model forms, idle fixed, idle priors", "",
              f"| variant | {TRUTH_HEADER} | idle fitted | rate RMS ft/min |",
              "|---|---|---|---|---|---|---|"]
    variants = [
        ("case settings (below: changes to them)", base),
        ("no prior", dataclasses.replace(base, idle_prior=None)),
        ("s(h, M) with a Mach slope", dataclasses.replace(base, mach_term=True)),
        ("3 thrust knots", dataclasses.replace(base, n_knots=3, knots_ft=())),
        ("6 thrust knots", dataclasses.replace(base, n_knots=6, knots_ft=())),
        ("relative rate residual", dataclasses.replace(base, relative_rate=True)),
        ("idle fraction constant in altitude",
         dataclasses.replace(base, idle_altitude_term=False)),
        ("C_D0, k linear in Mach", dataclasses.replace(base, polar_mach_degree=1)),
        ("C_D0, k linear in Mach, idle constant, no prior (data only)",
         dataclasses.replace(base, idle_altitude_term=False, polar_mach_degree=1,
                             idle_prior=None)),
        (f"idle fixed at the truth's mean {f_truth:.4f}",
         dataclasses.replace(base, idle_fixed=f_truth, idle_prior=None)),
    ]
    for f0 in (0.05, 0.07, 0.09):
        variants.append((f"idle fixed at {f0:.2f} (constant)",
                         dataclasses.replace(base, idle_fixed=f0, idle_prior=None,
                                             idle_altitude_term=False)))
    for f0, sig in ((0.04, 0.01), (0.10, 0.01), (0.13, 0.01), (0.07, 0.02), (0.07, 0.005)):
        variants.append((f"idle prior {f0:.2f} +- {sig:.3f} (a wrong or looser prior)",
                         dataclasses.replace(base, idle_fixed=None, idle_prior=(f0, sig),
                                             prior_rate_sigma_ft_min=None)))
    for label, s in variants:
        f_, rows_ = fit_truth(case, truth, reference, s)
        idle = " .. ".join(f"{v:.4f}" for v in f_.idle_values)
        lines.append(f"| {label} | {fmt_truth(rows_)} | {idle} | "
                     f"{f_.problem.data_rms_ft_min(f_.theta):.2f} |")
    lines.append("")


def table_effects(case, truth, reference, base, lines: list[str]) -> None:
    """The fit on the primary tables only, with each extra table of ``data.training``
    added alone, and with all of them: identifiability and, where there is truth, the
    parts against it; with the case's settings and without the idle prior (data only)."""
    lines += ["", "### Effect of each extra training table (`data.training`)", ""]
    if not case.data.training:
        lines += [f"{case.path} lists no extra training tables (`data.training`): the primary "
                  "climb and descent tables only, as above.", ""]
        return
    for label, settings in (("With the case settings", base),
                            ("Without the idle prior (data only)",
                             dataclasses.replace(base, idle_prior=None))):
        lines += [f"{label}. Condition numbers with the idle values free and "
                  "fixed; the weakest direction's largest components and what 1 ft/min of "
                  "RMS rate misfit along it is worth (idle free); what every idle value "
                  "0.01 too high costs in C_D (RMS) and how much it changes the rate misfit "
                  "(how firmly the tables hold the idle level); truth rows RMS / max %.", "",
                  "| tables | rows | cond. idle free | cond. idle fixed | weakest direction "
                  "| thrust % per ft/min | C_D % per ft/min | idle +0.01: C_D %, rate misfit "
                  f"ft/min | idle fitted | rate RMS ft/min | {TRUTH_HEADER} |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, fit in idf.table_subset_fits(case, reference, settings):
            e = idf.subset_effect(name, fit)
            worth = e["per_ft_min_rms_along_weakest"]
            idle = " .. ".join(f"{v:.4f}" for v in e["idle_values"])
            lo, hi = e["idle_plus_0_01"]["rms_ft_min"]
            truth_cells = "| | | |"
            if truth is not None:
                p = fit.problem
                rows = {r["quantity"]: r for r in tr.truth_rows(
                    case, truth, "joint", p.thrust(fit.theta, reference), p.polar(fit.theta),
                    p.idle_schedule(fit.theta))}
                truth_cells = fmt_truth(rows)
            lines.append(
                f"| {name} | {e['rows']} | {e['condition_idle_free']:.0f} | "
                f"{e['condition_idle_fixed']:.0f} | "
                + ", ".join(f"{k} {v:+.2f}" for k, v in e["weakest_direction"].items())
                + f" | {worth.get('climb_thrust_rms_pct', float('nan')):.2f} | "
                f"{worth['cd_rms_pct']:.2f} | {e['idle_plus_0_01']['cd_rms_pct']:.2f}, "
                f"{lo:.2f} -> {hi:.2f} | {idle} | {e['rms_ft_min']:.2f} | {truth_cells} |")
        lines.append("")


def second_climb(case, tmp: Path):
    """A second climb schedule for ``data.training`` (datasets/generate.py SECOND_CLIMB),
    generated into ``tmp`` with openap (the ``[datasets]`` extra); None without openap or
    for a case without one."""
    import importlib.util

    from apm_cli.config import TrainingTable
    from apm_cli.schedule import SpeedSchedule

    if importlib.util.find_spec("openap") is None:
        print("openap not installed (pip install -e '.[datasets]'): no second-climb variants")
        return None
    spec = importlib.util.spec_from_file_location("datasets_generate",
                                                  ROOT / "datasets" / "generate.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    if case.case not in gen.SECOND_CLIMB:
        return None
    path, sched = gen.second_climb(case.case, tmp / f"{case.case}-second-climb")
    return TrainingTable("climb", path, SpeedSchedule(**sched),
                         f"data.training[{len(case.data.training)}]")


def run_pipeline(case, out: Path) -> dict:
    summary = run_stages(case, out)  # every stage, fit-fuel included (as `apm run`)
    climb = summary["predict-climb"]["errors"]["time"]["all"]
    descent = summary["predict-descent"]["errors"]["time"]["all"]
    rows = {r["quantity"]: r for r in tr.build_rows(case, out, case.method)}
    return {"climb": climb, "descent": descent, "truth": rows, "offtable": offtable(case, out)}


def offtable(case, out: Path) -> list[dict]:
    """The held-out scenarios with a reference, predicted from the build ``out`` (the
    models of its case flags, as ``apm predict-climb --scenario`` does)."""
    sfile = ROOT / "datasets" / case.case / "offtable" / "scenarios.yaml"
    if not sfile.exists():
        return []
    rows = []
    for phase in ("climb", "descent"):
        summary = sc.run(case, out, sfile, phase, write=False)
        rows += [{"scenario": e["scenario"], "phase": phase, "stops": e["stops"],
                  "extrapolated": sorted({x["quantity"] for x in e["extrapolations"]}),
                  **e["stats"]} for e in summary["scenarios"] if e["stats"] is not None]
    return rows


def target_misses(row: dict) -> list[str]:
    """Which of issue 12's targets an off-table row misses (empty: all met)."""
    t = TARGETS[row["phase"]]
    miss = []
    if row["mape_pct"] > t["mape_pct"]:
        miss.append(f"MAPE > {t['mape_pct']:g}")
    if max(-row["min_pct"], row["max_pct"]) > t["point_pct"]:
        miss.append(f"point > {t['point_pct']:g}")
    d = row.get("distance_max_pct")
    if t["distance_pct"] is not None and d is not None and d > t["distance_pct"]:
        miss.append(f"distance > {t['distance_pct']:g}")
    return miss + [f"stopped: {s}" for s in row["stops"]]


def offtable_lines(case, results: list[tuple[str, dict]]) -> list[str]:
    lines = [f"### {case.case}: off-table scenarios (same builds)", "",
             f"Held-out tables of `datasets/{case.case}/offtable/` (never fitted); time from the "
             "start "
             "level, start level excluded (the report's offtable.json statistics). Targets "
             "(issue 12): climb MAPE <= 0.5 %, every point within +-1.5 %, distance within "
             "+-1.5 %; descent MAPE <= 1 %, every point within +-3 %.", "",
             "| scenario | method | n | MAPE % | min % | max % | distance max % | targets |",
             "|---|---|---|---|---|---|---|---|"]
    scen = [r["scenario"] for r in results[0][1]["offtable"]] if results else []
    for name in scen:
        for label, r in results:
            row = next(x for x in r["offtable"] if x["scenario"] == name)
            d = row.get("distance_max_pct")
            miss = target_misses(row)
            lines.append(f"| {name} | {label} | {row['n']} | {row['mape_pct']:.3f} | "
                         f"{row['min_pct']:+.3f} | {row['max_pct']:+.3f} | "
                         f"{'-' if d is None else f'{d:.3f}'} | "
                         f"{'met' if not miss else 'missed: ' + ', '.join(miss)} |")
    lines.append("")
    met = [(label, sum(not target_misses(x) for x in r["offtable"]), len(r["offtable"]))
           for label, r in results]
    lines += ["Scenarios meeting every target: " + "; ".join(
        f"{label} {k}/{n}" for label, k, n in met) + ".", ""]
    return lines


def pipelines(case, lines: list[str], tmp: Path) -> None:
    def joint(**form):  # improved (its joint identification) with another form
        ident = dict(case.identification, **form)
        if form.get("idle_prior", True) is None:
            ident.pop("idle_prior")
        return dataclasses.replace(case, method="improved", identification=ident)

    variants = [("paper", dataclasses.replace(case, method="paper")),
                ("improved (joint identification, the case's settings)", joint()),
                ("improved, s(h, M) with a Mach slope", joint(mach_term=True)),
                ("improved, no idle prior", joint(idle_prior=None))]
    second = second_climb(case, tmp)
    if second is not None:  # what a second climb schedule in data.training would add
        for label, c in (("improved + a second climb schedule", joint()),
                         ("improved + a second climb schedule, Mach slope",
                          joint(mach_term=True))):
            data = dataclasses.replace(c.data, training=(*c.data.training, second))
            variants.append((label, dataclasses.replace(c, data=data)))
    lines += [f"### {case.case}: whole pipeline (fast GA profile)", "",
              f"| method | {TRUTH_HEADER} | climb MAPE % (min..max) | descent MAPE % (min..max) |",
              "|---|---|---|---|---|---|---|"]
    results = []
    for i, (label, c) in enumerate(variants):
        r = run_pipeline(c, tmp / f"{case.case}-{i}")
        results.append((label, r))
        cl, de = r["climb"], r["descent"]
        lines.append(f"| {label} | {fmt_truth(r['truth'])} | {cl['mape_pct']:.3f} "
                     f"({cl['min_pct']:+.3f}..{cl['max_pct']:+.3f}) | {de['mape_pct']:.3f} "
                     f"({de['min_pct']:+.3f}..{de['max_pct']:+.3f}) |")
        print(lines[-1], flush=True)
    lines.append("")
    if any(r["offtable"] for _, r in results):  # a case without held-out tables has none
        lines += offtable_lines(case, results)
        print("\n".join(offtable_lines(case, results)), flush=True)


def forms(case, lines: list[str]) -> None:
    """The Mach forms of the knots' Mach terms (issue 25): each form fitted alone (its
    lambda by the cross-validation), its cross-validated rate RMS, and the parts against
    the truth; ``cv`` (the default) flies the form of the least cross-validated error."""
    truth = store.load_truth(case)
    reference = idf.reference_thrust_model(case)
    base = idf.settings_for(case)
    lines += [f"### {case.case}: the knots' Mach form", "",
              f"| mach_form | lambda | CV rate RMS ft/min | {TRUTH_HEADER} | rate RMS ft/min |",
              "|---|---|---|---|---|---|---|---|"]
    for form in (*idf.MACH_FORMS, "cv"):
        fit, rows = fit_truth(case, truth, reference, dataclasses.replace(base, mach_form=form))
        sm = fit.study.get("mach_smoothing")
        if sm is None:
            lines.append(f"| {form} | - | - (one climb schedule: no Mach terms) | "
                         f"{fmt_truth(rows)} | {fit.problem.data_rms_ft_min(fit.theta):.2f} |")
            break
        cv = min(c["cv_rms_ft_min"] for c in sm["cross_validation"])
        lines.append(f"| {form}{' -> ' + sm['mach_form'] if form == 'cv' else ''} | "
                     f"{sm['lambda']:g} | {cv:.2f} | {fmt_truth(rows)} | "
                     f"{fit.problem.data_rms_ft_min(fit.theta):.2f} |")
        print(lines[-1], flush=True)
    lines.append("")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", action="append")
    ap.add_argument("--pipeline", action="store_true", help="also run the whole pipeline")
    ap.add_argument("--forms", action="store_true",
                    help="only the Mach forms of the knots' Mach terms (issue 25), into "
                         "bench/identification-forms.md")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    args.out = args.out or ("bench/identification-forms.md" if args.forms
                            else "bench/identification.md")
    configs = args.config or ["configs/b737-400.yaml", "configs/a320.yaml",
                              "configs/b737-alt-thrust.yaml"]
    started = time.perf_counter()
    lines = ["# Identifiability and joint identification", "",
             f"`python bench/identification.py{' --pipeline' if args.pipeline else ''}"
             f"{' --forms' if args.forms else ''}`, "
             f"{datetime.date.today().isoformat()}, {cpu_model()}, {os.cpu_count()} cores, "
             f"Python {platform.python_version()}. Each case's tables (`data.climb`, "
             "`data.descent` and the extra `data.training` tables); truth from "
             "`datasets/<case>/truth/`. Idle fraction rows: "
             "the model's descent thrust over the truth's maximum climb thrust at the same "
             "(M, h), minus the truth's, x 100.", ""]
    for path in configs:
        if args.forms:
            forms(load_case(path), lines)
            continue
        study(load_case(path), lines)
        print("\n".join(lines), flush=True) if path == configs[-1] else None
    if args.pipeline and not args.forms:
        with tempfile.TemporaryDirectory() as tmp:
            for path in configs:
                pipelines(load_case(path), lines, Path(tmp))
    lines += [f"Wall time {time.perf_counter() - started:.0f} s."]
    Path(args.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
