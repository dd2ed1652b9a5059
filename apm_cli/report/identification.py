"""The report's "Joint identification" section (``improved.joint_identification``).

From the build's ``identification.json``: every table the identification fitted
(primary and ``data.training``; phase, schedule, rows, masses, RMS rate misfit on
its rows), the singular values and condition number of the rate residual's
Jacobian with the idle values free and fixed, the weakest parameter direction and
what 1 ft/min of RMS rate misfit along it is worth in climb thrust and C_D, and
what each extra table adds (``table_effects``; docs/identification.md explains how
to read them).
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape
from pathlib import Path

from ._io import Run

NOTE = ("Singular values of the Jacobian of the rate residual at the fit, each parameter "
        "scaled to its own size (a unit change = a 100 % change), divided by sqrt(N): ft/min "
        "of RMS rate per 100 % change of a parameter combination. The weakest direction is "
        "the combination the tables determine least; parameters held by a bound are left "
        "out. See docs/identification.md.")
TABLE_HEADER = ("Table", "Source", "Phase", "Schedule", "Rows", "Mass kg", "RMS rate misfit "
                "ft/min")
STUDY_HEADER = ("Idle values", "Condition number", "Singular values ft/min",
                "Weakest direction", "Thrust % per ft/min", "C_D % per ft/min", "At a bound")
STUDIES = (("identifiability", "free"), ("identifiability_idle_fixed", "fixed"))
EFFECT_HEADER = ("Tables", "Rows", "Condition number, idle free", "idle fixed",
                 "Weakest direction", "Thrust % per ft/min", "C_D % per ft/min",
                 "Idle +0.01: C_D %", "Idle +0.01: RMS misfit ft/min", "RMS misfit ft/min")
EFFECT_NOTE = ("The fit on the primary tables only, with each extra table added alone, and "
               "with all of them (the case's settings). The idle +0.01 columns: every idle "
               "value fixed 0.01 above the fit's, what that moves C_D by, and how much it "
               "raises the rate misfit, i.e. how firmly the tables hold the idle level.")
TOP = 4  # components of the weakest direction shown


@dataclass
class Section:
    markdown: str
    html: str


def table_cells(ident: dict) -> list[list[str]]:
    """One row per table the identification fitted (file names only: the report is read
    elsewhere)."""
    out = []
    for t in ident.get("tables", []):
        s = t.get("schedule") or {}
        sched = (f"{s['low_cas_kt']:g} / {s['cas_kt']:g} kt / M{s['mach']:g}" if s else "")
        if t.get("isa_deviation_k"):
            sched += f", ISA{t['isa_deviation_k']:+g} K"
        lo, hi = t["mass_kg"]
        out.append([t.get("key", ""), Path(t["path"]).name, t["phase"], sched, str(t["rows"]),
                    f"{lo:,.0f} .. {hi:,.0f}", f"{t['rms_ft_min']:.2f}"])
    return out


def study_cells(ident: dict) -> list[list[str]]:
    out = []
    for key, label in STUDIES:
        st = ident.get(key)
        if not st:
            continue
        w = sorted(st["weakest_direction"].items(), key=lambda kv: -abs(kv[1]))[:TOP]
        worth = st["per_ft_min_rms_along_weakest"]
        thrust = worth.get("climb_thrust_rms_pct")
        out.append([label, f"{st['condition_number']:,.0f}",
                    ", ".join(f"{x:.4g}" for x in st["singular_values_ft_min"]),
                    ", ".join(f"{k} {v:+.3f}" for k, v in w),
                    "" if thrust is None else f"{thrust:.2f}", f"{worth['cd_rms_pct']:.2f}",
                    ", ".join(st.get("at_bound", [])) or "none"])
    return out


def effect_cells(ident: dict) -> list[list[str]]:
    out = []
    for e in ident.get("table_effects", []):
        worth = e["per_ft_min_rms_along_weakest"]
        thrust = worth.get("climb_thrust_rms_pct")
        lo, hi = e["idle_plus_0_01"]["rms_ft_min"]
        out.append([e["tables"], str(e["rows"]), f"{e['condition_idle_free']:,.0f}",
                    f"{e['condition_idle_fixed']:,.0f}",
                    ", ".join(f"{k} {v:+.2f}" for k, v in e["weakest_direction"].items()),
                    "" if thrust is None else f"{thrust:.2f}", f"{worth['cd_rms_pct']:.2f}",
                    f"{e['idle_plus_0_01']['cd_rms_pct']:.2f}", f"{lo:.2f} -> {hi:.2f}",
                    f"{e['rms_ft_min']:.2f}"])
    return out


PARAM_HEADER = ("Parameter", "Value", "Standard error", "Determined by", "Tables' share")
PARAM_NOTE = ("Every fitted parameter with its standard error (Gauss-Newton, the RMS rate "
              "misfit as the noise) and what determined it: the tables' share of its "
              "precision, 1 - (se / prior sigma)^2, from 0.75 the tables, under 0.25 the "
              "prior (the idle prior; the Mach slopes' shrinkage; the temperature law's "
              "prior, the case's engines.temperature).")


def param_cells(ident: dict) -> list[list[str]]:
    law = ident.get("temperature_law") or {}
    out = []
    for p in [*ident.get("parameters", []), *law.get("parameters", [])]:
        se, share = p.get("se"), p.get("tables_share")
        out.append([p["name"], f"{p['value']:.6g}", "-" if se is None else f"{se:.3g}",
                    p["determined_by"], "-" if share is None else f"{share:.2f}"])
    for r in law.get("thrust_ratio", []):
        out.append([f"T(ISA{r['isa_deviation_k']:+g} K) / T(ISA)", f"{r['value']:.5f}",
                    f"{r['se']:.3g}", "tables", "-"])
    return out


def summary_line(ident: dict) -> str:
    idle = " .. ".join(f"{v:.4f}" for v in ident.get("idle_values", []))
    rms = ", ".join(f"{k} {v:.2f} ft/min" for k, v in ident.get("rms_ft_min", {}).items())
    prior = (ident.get("idle") or {}).get("prior")
    text = (f"Idle fraction fitted {idle} (between {ident['idle_altitude_ft'][0]:,.0f} and "
            f"{ident['idle_altitude_ft'][-1]:,.0f} ft); RMS rate misfit {rms}.")
    if prior:
        text += (f" Idle prior {prior['fraction']:g} +- {prior['sigma']:g} "
                 f"(rate sigma {prior['rate_sigma_ft_min']:.2f} ft/min).")
    sm = ident.get("mach_smoothing")
    if sm:
        cv = min(c["cv_rms_ft_min"] for c in sm["cross_validation"])
        text += (f" Two climb schedules: a Mach slope per thrust knot, shrunk to the reference "
                 f"engine's Mach shape with lambda {sm['lambda']:g}, chosen by "
                 f"leave-one-table-out cross-validation ({sm['folds']} folds, "
                 f"{cv:.2f} ft/min RMS on the left-out rows).")
    return text


def markdown(ident: dict) -> str:
    from .table2 import markdown_table

    lines = ["## Joint identification", "", summary_line(ident), ""]
    if ident.get("tables"):
        lines += ["Tables fitted:", "", markdown_table(list(TABLE_HEADER), table_cells(ident)),
                  ""]
    cells = study_cells(ident)
    if cells:
        lines += ["Identifiability:", "", NOTE, "", markdown_table(list(STUDY_HEADER), cells),
                  ""]
    effects = effect_cells(ident)
    if effects:
        lines += ["Effect of each extra table:", "", EFFECT_NOTE, "",
                  markdown_table(list(EFFECT_HEADER), effects), ""]
    if param_cells(ident):
        lines += ["Parameters:", "", PARAM_NOTE, "",
                  markdown_table(list(PARAM_HEADER), param_cells(ident)), ""]
    return "\n".join(lines)


def html(ident: dict) -> str:
    from .html import _table, _text

    parts = ["<h2>Joint identification</h2>", f"<p>{escape(summary_line(ident))}</p>"]
    if ident.get("tables"):
        parts += ["<h3>Tables fitted</h3>", _table(list(TABLE_HEADER), table_cells(ident))]
    cells = study_cells(ident)
    if cells:
        parts += ["<h3>Identifiability</h3>", f"<p>{_text(NOTE)}</p>",
                  _table(list(STUDY_HEADER), cells)]
    effects = effect_cells(ident)
    if effects:
        parts += ["<h3>Effect of each extra table</h3>", f"<p>{_text(EFFECT_NOTE)}</p>",
                  _table(list(EFFECT_HEADER), effects)]
    if param_cells(ident):
        parts += ["<h3>Parameters</h3>", f"<p>{_text(PARAM_NOTE)}</p>",
                  _table(list(PARAM_HEADER), param_cells(ident))]
    return "\n".join(parts)


def build(run: Run) -> Section:
    """The section for the improved build ``run``; empty when it has no identification
    (the flag off: no identification.json of this case to read)."""
    if run.case is None or not run.case.uses("joint_identification"):
        return Section("", "")
    ident = run.json("identification.json")
    return Section(markdown(ident), html(ident))
