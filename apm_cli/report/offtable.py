"""The report's "Off-table" and "Extrapolation" sections.

Off-table: per scenario of ``<out>/scenarios/summary.json`` (and
``<out>/paper/scenarios/``) and method, the time error from the start level
(MAPE, min, max; the start level excluded: its time is zero by definition)
and the largest distance error, against the held-out reference; also
``report/offtable.json`` (a list of ``{scenario, phase, method, n, mape_pct,
min_pct, max_pct, distance_max_pct}``) and a figure of predicted vs truth
time profiles. Extrapolation: every model evaluated outside its fitted range,
in the table re-predictions and in the scenarios (apm_cli.limits).
"""

from __future__ import annotations

from dataclasses import dataclass
from html import escape
from pathlib import Path

import numpy as np

from .. import artefacts as art
from ..errors import ApmError
from ..limits import describe, merge
from ._io import Run

FIGURE = "offtable_profiles.png"


@dataclass
class Section:
    markdown: str
    html: str
    rows: list[dict]
    figure: bytes | None


def summaries(runs: list[Run]) -> tuple[list[tuple[Run, dict]], list[str]]:
    """Each run's committed scenario summary (read once, checked against its manifest and
    the build it sits in: scenarios.committed_summary), and why any was left out."""
    from ..scenarios import committed_summary

    found, notes = [], []
    for run in runs:
        if not (run.out / "scenarios" / "summary.json").is_file():
            continue
        try:
            found.append((run, committed_summary(run.out)))
        except ApmError as exc:
            notes.append(f"{run.label}: scenario results left out: {exc}")
    return found, notes


def offtable_rows(found: list[tuple[Run, dict]]) -> list[dict]:
    rows = []
    for run, s in found:
        for e in s.get("scenarios", []):
            st = e.get("stats")
            if not st:
                continue
            rows.append({"scenario": e["scenario"], "phase": e["phase"], "method": run.label,
                         "n": st["n"], "mape_pct": st["mape_pct"], "min_pct": st["min_pct"],
                         "max_pct": st["max_pct"], "distance_max_pct": st["distance_max_pct"]})
    return rows


def _f(x, spec):
    return "-" if x is None else format(x, spec)


HEADER = ["Scenario", "Phase", "Method", "N", "MAPE %", "min %", "max %", "distance max abs %"]


def _cells(rows):
    return [[r["scenario"], r["phase"], r["method"], str(r["n"]), _f(r["mape_pct"], ".3f"),
             _f(r["min_pct"], "+.3f"), _f(r["max_pct"], "+.3f"),
             _f(r["distance_max_pct"], ".3f")] for r in rows]


def _extrapolations(runs: list[Run], found) -> list[tuple[str, str, list[dict]]]:
    """(method, where, records) for the table re-predictions and each scenario."""
    out = []
    for run in runs:
        for name, where in (("climb_errors.json", "table climb"),
                            ("descent_errors.json", "table descent")):
            p = run.out / name
            if p.is_file():
                try:
                    recs = art.read_json(p).get("extrapolations", [])
                except ApmError:
                    recs = []
                out.append((run.label, where, recs))
    for run, s in found:
        for e in s.get("scenarios", []):
            out.append((run.label, f"scenario {e['scenario']}", e.get("extrapolations", [])))
    return out


def _no_reference(found):
    names = []
    for run, s in found:
        for e in s.get("scenarios", []):
            if not e.get("stats"):
                names.append(f"{e['scenario']} ({run.label}, ISA{e['isa_deviation_k']:+g} K)")
    return names


def _figure(found) -> bytes | None:
    from .figures import STYLE, _fig, png_bytes

    by_name: dict[str, dict] = {}
    for run, s in found:
        for e in s.get("scenarios", []):
            if e.get("stats"):
                by_name.setdefault(e["scenario"], {})[run.label] = (run, e)
    if not by_name:
        return None
    names = sorted(by_name)
    ncol = min(4, len(names))
    nrow = -(-len(names) // ncol)
    fig, _ = _fig((3.2 * ncol, 2.8 * nrow))
    fig.clear()
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax, name in zip(axes, names, strict=False):
        first = True
        for method, (run, e) in sorted(by_name[name].items()):
            try:
                cols, _ = art.read_parquet(run.out / "scenarios" / e["file"])
            except ApmError:
                continue
            for w in np.unique(cols["weight_kg"]):
                sel = cols["weight_kg"] == w
                if first:
                    ax.plot(cols["time_min"][sel], cols["altitude_ft"][sel] / 1000, color="k",
                            lw=2.5, alpha=0.35, label="truth" if w == cols["weight_kg"][0]
                            else None)
                st = STYLE.get(method, {})
                ax.plot(cols["time_pred_min"][sel], cols["altitude_ft"][sel] / 1000,
                        color=st.get("color"), ls=st.get("ls", "-"), lw=1,
                        label=method if w == cols["weight_kg"][0] else None)
            first = False
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("time from start level [min]", fontsize=7)
        ax.set_ylabel("altitude [1000 ft]", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    return png_bytes(fig)


def build(runs: list[Run], report_dir: Path) -> Section:
    """The two sections; offtable.json and the figure when a scenario run exists."""
    found, left_out = summaries(runs)
    rows = offtable_rows(found)
    extra = _extrapolations(runs, found)
    if not found:  # no scenario run: the extrapolations only
        md, page = _extrapolation_text(extra)
        return Section("".join(f"\n{n}\n" for n in left_out) + md, page, [], None)
    art.write_json(report_dir / "offtable.json", rows)  # a list of rows (issue 12)
    png = _figure(found)
    if png is not None:
        art.write_bytes(report_dir / "figures" / FIGURE, png)
    md = ["", "## Off-table", "",
          "Scenarios at conditions the training tables do not hold, predicted from the fitted "
          "APM alone and compared with held-out tables that no fit reads "
          "(`apm predict-climb/predict-descent --scenario`). Time from the start level; the "
          "start level itself is excluded (its time is zero by definition); percent error = "
          "(predicted - truth) / truth; distance in still air.", ""]
    md += ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    md += ["| " + " | ".join(c) + " |" for c in _cells(rows)]
    nr = _no_reference(found)
    if nr:
        md += ["", "Without a reference (predictions only): " + ", ".join(nr) + "."]
    md += ["", *left_out] if left_out else []
    if png is not None:
        md += ["", f"Figure: `figures/{FIGURE}` (predicted vs truth time profiles)."]
    emd, ehtml = _extrapolation_text(extra)
    from .html import _table

    page = ["<h2>Off-table</h2>",
            "<p>Scenarios predicted from the fitted APM alone against held-out tables that no "
            "fit reads. Time from the start level, the start level excluded; distance in "
            "still air.</p>", _table(HEADER, _cells(rows))]
    if nr:
        page.append(f"<p>Without a reference (predictions only): {escape(', '.join(nr))}.</p>")
    page += [f"<p>{escape(n)}</p>" for n in left_out]
    if png is not None:
        import base64

        data = base64.b64encode(png).decode("ascii")
        page.append(f'<figure id="{FIGURE}"><img alt="Off-table profiles" '
                    f'data-file="figures/{FIGURE}" src="data:image/png;base64,{data}">'
                    "<figcaption><b>Off-table scenarios.</b> Predicted (lines per method) vs "
                    "held-out truth (thick grey) time from the start level, every weight "
                    f"(<code>figures/{FIGURE}</code>)</figcaption></figure>")
    return Section("\n".join(md) + "\n" + emd, "\n".join(page) + ehtml, rows, png)


def _extrapolation_text(extra) -> tuple[str, str]:
    md = ["", "## Extrapolation", "",
          "Every model evaluated outside the range it was fitted on, at the quadrature nodes "
          "and output levels of each prediction (recorded in its artefact: "
          "`extrapolations`).", ""]
    items = []
    for method, where, recs in extra:
        for r in merge(recs):
            items.append(f"{method}, {where}: {describe(r)}")
    md += [f"- {i}" for i in items] or ["- none"]
    page = ("<h2>Extrapolation</h2><p>Every model evaluated outside its fitted range "
            "(recorded in each prediction artefact).</p><ul class=\"notes\">"
            + "".join(f"<li>{escape(i)}</li>" for i in items or ["none"]) + "</ul>")
    return "\n".join(md) + "\n", page
