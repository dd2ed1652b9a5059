"""report.html: one self-contained page (inline CSS, PNGs as data URIs, no URL)."""

from __future__ import annotations

import base64
import re
from html import escape
from itertools import groupby
from pathlib import Path

from . import analysis
from . import table2 as t2

CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.1em; margin-top: 1.5em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1em 0; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; }
th { background: #f0f0f0; } td.l, th.l { text-align: left; }
tr.fail td { background: #fde2e2; } tr.ref td { color: #555; font-style: italic; }
p.failed { background: #fff3cd; padding: 4px; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
ul.notes { font-size: 0.9em; color: #444; }
"""

_LEFT = {"Row", "Unit", "Interval (ours)", "Phase", "Source", "Polar", "Band", "Note"}


def _text(s: str) -> str:
    """Escaped text with the notes' `code` spans as <code> (no literal backticks)."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", escape(s))


def _table(header, cells, row_classes=None) -> str:
    head = "".join(f'<th class="{"l" if h in _LEFT else ""}">{escape(h)}</th>' for h in header)
    body = []
    for i, row in enumerate(cells):
        cls = (row_classes or [""] * len(cells))[i]
        tds = "".join(f'<td class="{"l" if h in _LEFT else ""}">{_text(c)}</td>'
                      for h, c in zip(header, row, strict=True))
        body.append(f'<tr class="{cls}">{tds}</tr>')
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _paper_table_name(path: str) -> str:
    """The bundled table by its package name; another file by its name only (the
    report names no absolute path: it is read elsewhere)."""
    from ..resources import paper_file

    if Path(path).resolve() == paper_file("table2.yaml").resolve():
        return "apm_cli/data/paper/table2.yaml (bundled)"
    return Path(path).name


def _columns_html(descriptions: list[dict]) -> list[str]:
    """'How each column was made': the markdown section's lines as HTML."""
    from . import columns

    out = []
    for is_item, group in groupby(columns.markdown(descriptions), lambda s: s.startswith("- ")):
        if is_item:
            out += ['<ul class="notes">', *(f"<li>{escape(s[2:])}</li>" for s in group), "</ul>"]
            continue
        for line in filter(None, group):
            tag, text = (("h2", line[3:]) if line.startswith("## ") else
                         ("h3", line[4:].replace("`", "")) if line.startswith("### ") else
                         ("p", line))
            out.append(f"<{tag}>{escape(text)}</{tag}>")
    return out


def page(case, table2: dict, time_rows, rate_rows, figures, crossover, truth_rows=()) -> str:
    """The HTML text. ``figures`` is a list of (FigureSpec, png bytes)."""
    factors = table2.get("factors", {})
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>apm report: {escape(case.case)}</title>", f"<style>{CSS}</style></head><body>",
        f"<h1>Aero-propulsive model report: {escape(case.case)}</h1>",
        f"<p>Aircraft {escape(case.aircraft.name)}; engines {case.engines.count} x "
        f"{escape(case.engines.name)}. Improved method in the build folder "
        f"<code>{escape(Path(table2['out']).name)}/</code> (this report's parent)"
        + (", paper method in its <code>paper/</code> subfolder"
           if table2.get("paper_out") else "")
        + f". Paper table: <code>{escape(_paper_table_name(table2['paper_table']))}</code>.</p>",
        "<h2>Table 2: errors of the models and outputs</h2>",
    ]
    parts += [f'<p class="failed">{_text(line)}</p>' for line in t2.failed_lines(table2)]
    compare = table2.get("same_aircraft", True)
    for key, title in t2.SETS:
        rows = table2.get(key)
        if not rows:
            continue
        cells = t2.table_cells(rows, factors, compare=compare)
        classes = ["fail" if c[-1] == "NO" else "" for c in cells]
        parts += [f"<h3>{escape(title)}</h3>", _table(t2.COLUMNS, cells, classes)]
    notes = t2.NOTES if compare else (t2.OTHER_AIRCRAFT_NOTE, *t2.NOTES)
    parts.append('<ul class="notes">' + "".join(f"<li>{_text(n)}</li>" for n in notes)
                 + "</ul>")
    header = [h for _, h, _ in analysis.ERROR_COLUMNS]
    xs = ", ".join(f"{k} {v:,.0f} ft" for k, v in crossover.items())
    parts += [
        "<h2>Error analysis (section 6)</h2>",
        "<p>Percent error = (predicted - actual) / actual. MSE in min<sup>2</sup>, mean error "
        f"in min. Crossover altitudes: {escape(xs)}. Baselines: the other polars of the same "
        "pipeline, each with its own fitted descent throttle. Italic rows: published "
        "figures.</p>",
        "<h3>Time to climb and to descend</h3>",
        _table(header, analysis.cells(time_rows),
               ["ref" if r.get("note", "").startswith("reference") else "" for r in time_rows]),
        "<h3>Rates of climb and descent (selected polar)</h3>",
        _table(header, analysis.cells(rate_rows),
               ["ref" if r.get("note", "").startswith("reference") else "" for r in rate_rows]),
        f"<p>{escape(analysis.initial_condition_note(time_rows))}</p>",
    ]
    parts += _columns_html(table2.get("columns") or [])
    parts += ["<h2>Figures</h2>"]
    if truth_rows:  # before the figures: the parts of the APM against the truth
        from .. import truth

        at = parts.index("<h2>Figures</h2>")
        cells = truth.cells(truth_rows)
        parts[at:at] = ["<h2>The APM against the truth</h2>", f"<p>{_text(truth.NOTE)}</p>",
                        _table(list(truth.HEADER), cells, [""] * len(cells))]
    for spec, png in figures:
        data = base64.b64encode(png).decode("ascii")
        parts.append(
            f'<figure id="{escape(spec.name)}"><img alt="{escape(spec.title)}" '
            f'data-file="figures/{escape(spec.name)}" src="data:image/png;base64,{data}">'
            f"<figcaption><b>{_text(spec.title)}.</b> {_text(spec.caption)} "
            f"(<code>figures/{escape(spec.name)}</code>)</figcaption></figure>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
