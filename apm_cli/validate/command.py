"""The ``apm validate`` command, registered on apm_cli.cli's app when cli imports this."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from ..cli import (
    DEFAULT_CONFIG,
    ConfigOpt,
    DebugOpt,
    JsonOpt,
    MethodOpt,
    OutOpt,
    _Run,
    app,
    err_console,
    out_console,
)


def _f(x, spec="+.2f"):
    return "-" if x is None else format(x, spec)


@app.command("validate")
def validate_cmd(
    flight: Annotated[Path, typer.Option("--flight", dir_okay=False,
                                         help="Recorded flight (CSV or Parquet, "
                                         "docs/validate.md).")],
    config: ConfigOpt = DEFAULT_CONFIG,
    out: OutOpt = None,
    method: MethodOpt = None,
    start_mass_kg: Annotated[
        float | None,
        typer.Option("--start-mass-kg", help="Mass at the first sample, for a file without "
                     "mass_kg (the fuel flow, if any, gives the mass along it)."),
    ] = None,
    json_: JsonOpt = False,
    debug: DebugOpt = False,
):
    """Predict the recorded flight's climbs and descents with the build's APM along the
    flight's own speed profile; write <out>/validate/<flight stem>/."""
    from .compare import run

    with _Run(config, out, json_, True, debug, method) as r:
        summary = run(r.case, r.out, flight, start_mass_kg)
        if json_:
            typer.echo(json.dumps(summary, indent=2))
        else:
            t = Table(title=f"apm validate ({summary['method']}): {flight.name}, "
                      f"{summary['atmosphere']}")
            for col in ("phase", "levels ft", "N", "time MAPE %", "time min..max %",
                        "fuel MAPE %", "end time %", "end fuel %"):
                t.add_column(col, justify="left" if col == "phase" else "right", no_wrap=True)
            for e in summary["phases"]:
                tm, fu, last = e["time"] or {}, e["fuel"] or {}, e["levels"][-1]
                t.add_row(e["phase"], f"{e['levels_ft'][0]:,.0f}-{e['levels_ft'][1]:,.0f}",
                          str(tm.get("n", 0)), _f(tm.get("mape_pct"), ".2f"),
                          f"{_f(tm.get('min_pct'))}..{_f(tm.get('max_pct'))}",
                          _f(fu.get("mape_pct"), ".2f"), _f(last["time_error_pct"]),
                          _f(last["fuel_error_pct"]))
            out_console.print(t)
            toc = summary["top_of_climb"]
            out_console.print(f"top of climb ({toc['altitude_ft']:,.0f} ft): time "
                              f"{_f(toc['time_error_pct'])} %, fuel {_f(toc['fuel_error_pct'])} %"
                              f" (fuel: {summary['fuel_reference']})", highlight=False)
            for s in summary["skipped"]:
                out_console.print(f"skipped {s}", highlight=False)
            out_console.print(f"wrote {summary['folder']}/", highlight=False)
        for w in summary["warnings"]:
            err_console.print(f"[yellow]warning: {escape(w)}[/yellow]", highlight=False,
                              soft_wrap=True)
