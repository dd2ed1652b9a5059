"""The report's "Recorded flights" section: ``apm validate``'s results, if any.

Per flight of ``<out>/validate/*/validate.json``: a table of every phase (time
and fuel errors over the predicted levels, the start level excluded) and one
figure, a row per phase: altitude against time, fuel burnt against altitude
and rate against altitude, recorded and predicted (and openap's fuel where it
ran). The engine has no prediction band; none is drawn.
"""

from __future__ import annotations

import base64
from html import escape
from pathlib import Path

from .. import artefacts as art
from ..errors import ApmError

HEADER = ["Flight", "Phase", "Levels ft", "N", "time MAPE %", "time min %", "time max %",
          "fuel MAPE %", "end time %", "end fuel %", "openap end fuel %"]


def _summaries(out: Path) -> list[tuple[Path, dict]]:
    found = []
    for path in sorted((Path(out) / "validate").glob("*/validate.json")):
        try:
            found.append((path.parent, art.read_json(path)))
        except ApmError:
            continue
    return found


def _f(x, spec="+.2f"):
    return "-" if x is None else format(x, spec)


def _cells(name: str, s: dict) -> list[list[str]]:
    rows = []
    for e in s["phases"]:
        tm, fu, last = e["time"] or {}, e["fuel"] or {}, e["levels"][-1]
        oa = last.get("fuel_openap_error_pct")
        rows.append([name, e["phase"], f"{e['levels_ft'][0]:,.0f}-{e['levels_ft'][1]:,.0f}",
                     str(tm.get("n", 0)), _f(tm.get("mape_pct"), ".2f"), _f(tm.get("min_pct")),
                     _f(tm.get("max_pct")), _f(fu.get("mape_pct"), ".2f"),
                     _f(last["time_error_pct"]), _f(last["fuel_error_pct"]), _f(oa)])
    return rows


def figure(folder: Path, s: dict) -> bytes | None:
    from .figures import _fig, png_bytes

    phases = []
    for e in s["phases"]:
        try:
            phases.append((e, art.read_parquet(folder / e["file"])[0]))
        except ApmError:
            continue
    if not phases:
        return None
    fig, _ = _fig((10.5, 3.0 * len(phases)))
    fig.clear()
    axes = fig.subplots(len(phases), 3, squeeze=False)
    for row, (e, c) in zip(axes, phases, strict=True):
        h = c["altitude_ft"] / 1000
        rate = "roc" if e["kind"] == "climb" else "rod"
        a, b, r = row
        a.plot(c["time_min"], h, "k-", lw=2.5, alpha=0.35, label="recorded")
        a.plot(c["time_pred_min"], h, "-", color="tab:blue", label="predicted")
        if "time_pred_p05_min" in c:  # the 90 % band of the prediction
            a.fill_betweenx(h, c["time_pred_p05_min"], c["time_pred_p95_min"],
                            color="tab:blue", alpha=0.2, lw=0, label="90 % band")
        a.set(xlabel=f"time from {e['levels_ft'][0]:,.0f} ft [min]", ylabel="altitude [1000 ft]",
              title=f"{e['phase']}: altitude")
        if "fuel_kg" in c:
            b.plot(h, c["fuel_kg"], "k-", lw=2.5, alpha=0.35, label="recorded (fuel flow)")
        if "fuel_from_mass_kg" in c:
            b.plot(h, c["fuel_from_mass_kg"], "k:", label="recorded (mass)")
        if "fuel_pred_kg" in c:
            b.plot(h, c["fuel_pred_kg"], "-", color="tab:blue", label="predicted")
            if "fuel_pred_p05_kg" in c:
                b.fill_between(h, c["fuel_pred_p05_kg"], c["fuel_pred_p95_kg"],
                               color="tab:blue", alpha=0.2, lw=0, label="90 % band")
        if "fuel_openap_kg" in c:
            b.plot(h, c["fuel_openap_kg"], "--", color="tab:green", label="openap")
        b.set(xlabel="altitude [1000 ft]", ylabel="fuel burnt [kg]", title="fuel")
        r.plot(h, c[f"{rate}_ft_min"], "k-", lw=2.5, alpha=0.35, label="recorded (60 s)")
        r.plot(h, c[f"{rate}_pred_ft_min"], "-", color="tab:blue", label="predicted")
        r.set(xlabel="altitude [1000 ft]", ylabel=f"rate of {e['kind']} [ft/min]", title="rate")
        for ax in row:
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
            ax.tick_params(labelsize=8)
    return png_bytes(fig)


def build(out: Path, report_dir: Path) -> tuple[str, str]:
    """Markdown and HTML of the section ('' and '' without a validate run); the
    figures as ``figures/validate_<flight>.png``."""
    found = _summaries(out)
    if not found:
        return "", ""
    from .html import _table

    cells, figs = [], []
    for folder, s in found:
        cells += _cells(folder.name, s)
        png = figure(folder, s)
        if png is not None:
            name = f"validate_{folder.name}.png"
            art.write_bytes(report_dir / "figures" / name, png)
            figs.append((name, folder.name, s, png))
    intro = ("Recorded flights flown by the APM (`apm validate`): every climb and descent "
             "from its recorded start state (time, altitude, mass at its first whole "
             "1,000 ft level) along the flight's own speed profile; errors = (predicted - "
             "recorded) / recorded, over the predicted levels (the start level is the initial "
             "condition). The bundled cases' tables come from a model (OpenAP), not a flight "
             "manual: against them this compares the modelled aircraft with a real one "
             "(docs/validate.md).")
    md = ["", "## Recorded flights", "", intro, "",
          "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    md += ["| " + " | ".join(c) + " |" for c in cells]
    notes = [f"{folder.name}: {s['atmosphere']}; fuel recorded: {s['fuel_reference']}"
             for folder, s in found]
    md += [""] + [f"- {n}" for n in notes]
    md += [f"- Figure: `figures/{n}`" for n, *_ in figs]
    page = ["<h2>Recorded flights</h2>", f"<p>{escape(intro)}</p>", _table(HEADER, cells),
            '<ul class="notes">' + "".join(f"<li>{escape(n)}</li>" for n in notes) + "</ul>"]
    for name, flight, _, png in figs:
        data = base64.b64encode(png).decode("ascii")
        page.append(f'<figure id="{name}"><img alt="Recorded flight {escape(flight)}" '
                    f'data-file="figures/{name}" src="data:image/png;base64,{data}">'
                    f"<figcaption><b>{escape(flight)}.</b> Recorded (thick grey) against "
                    "predicted: altitude against time, fuel burnt and rate against altitude, "
                    f"per phase (<code>figures/{name}</code>)</figcaption></figure>")
    return "\n".join(md) + "\n", "\n".join(page)

