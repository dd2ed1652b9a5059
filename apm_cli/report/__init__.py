"""The ``report`` stage: Table 2, section 6's error analysis, figures, report.html.

``build`` reads the artefacts of the improved pipeline (``OUT``) and, if they
exist, of the paper-method pipeline (``OUT/paper``, the case's GA profile) and of
the paper method fitted by the paper's GA (``OUT/paper-ga``, ``make paper-ga``),
and writes ``OUT/report/``:

- ``table2.json`` / ``table2.md``: every row of the paper's Table 2, computed as
  section 6 defines it, with the paper's MSE and the ratio ours/paper; where
  the truth behind the tables is known, the same outputs against the truth;
- ``errors.md``: min/max percent error, MAPE, mean error and MSE of the times
  to climb and to descend (all, below and above the crossover) for both
  methods and the baseline polars, with the paper's published figures;
- ``figures/*.png`` and ``report.html`` (self-contained: inline CSS, images
  as data URIs), with the joint identification's tables, singular values and
  weakest direction (report/identification.py).

Two caches live next to them, each keyed by a sha256 of everything it depends
on (artefacts, tables, case, GA settings, package sources): ``baselines.json``
(the baseline polars' predictions: each refits the descent throttle, the
slow part) and ``figures/.manifest.json`` (figures reused when nothing they
draw has changed). Everything is written atomically. Nothing here imports
typer; rich only inside ``print_table2``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from .. import artefacts as art
from .. import summary
from .. import truth as truthm
from ..errors import InputError
from . import analysis, calibration, columns, figures, html, offtable, validation
from . import fuel as fuel_report
from . import identification as ident_report
from . import table2 as t2
from ._io import Run, remove_stale, write_text
from .table2 import ROW_NAMES, check_table2, default_table2_path, load_paper_table

__all__ = ["build", "check_table2", "print_table2", "ROW_NAMES", "default_table2_path"]


PAPER_GA_DIR = "paper-ga"  # the paper method fitted by the paper's GA (`make paper-ga`)


def _runs(case, out: Path) -> tuple[Run, Run | None, Run | None]:
    improved = Run(out, "improved", f"--config {case.path} --out {out}",
                   case=dataclasses.replace(case, method="improved"))
    paper_dir = out / "paper"
    paper = (Run(paper_dir, "paper", f"--config {case.path} --method paper --out {paper_dir}",
                 case=dataclasses.replace(case, method="paper"))
             if paper_dir.is_dir() else None)
    ga_dir = out / PAPER_GA_DIR
    paper_ga = (Run(ga_dir, "paper", f"--config {case.path} --method paper "
                    f"--profile configs/ga/paper.yaml --out {ga_dir}", label="paper-ga",
                    case=dataclasses.replace(case, method="paper"))
                if (ga_dir / "descent_errors.json").is_file() else None)
    return improved, paper, paper_ga


def _usable(run: Run | None, paper: dict, case, failed: dict) -> Run | None:
    """``run`` when its Table 2 rows can be computed and every trajectory was completed;
    else None, with the reason in ``failed[run.label]`` (what ``apm run`` recorded, the
    failed trajectories, or the missing or stale artefact)."""
    if run is None:
        return None
    why = "; ".join(summary.prediction_failures(run.out)) or None
    try:
        t2.model_rows(run, paper)
        t2.truth_rows(run, paper, case.engines.count)
    except InputError as exc:
        why = summary.recorded_failure(run.out) or why or " ".join(str(exc).split())
    if why is None:
        return run
    failed[run.label] = why
    return None


def build(case, out: Path, table2_path: Path | None = None) -> dict:
    """Write ``out/report/`` from the artefacts in ``out`` (the improved pipeline; the
    case's method is ignored) and ``out/paper``; ``table2_path``: the paper's Table 2
    YAML [default: the bundled one]. Returns ``{"table2", "html", "figures", "errors_md",
    "truth"}``; a missing or damaged artefact (naming the stage to run) or Table 2 file
    is an InputError."""
    out = Path(out)
    paper = load_paper_table(table2_path or default_table2_path())
    improved, paper_run, paper_ga = _runs(case, out)
    failed: dict[str, str] = {}  # a baseline that failed or is stale: shown, never blocking
    paper_run, paper_ga = (_usable(r, paper, case, failed) for r in (paper_run, paper_ga))
    runs = [r for r in (improved, paper_run, paper_ga) if r is not None]
    report_dir = out / "report"
    fig_dir = report_dir / "figures"

    # Table 2 first: it reads every artefact, so a missing one fails before any write.
    table2 = {
        "case": case.case,
        "out": str(out),
        "paper_out": str(paper_run.out) if paper_run else None,
        "paper_table": str(paper["path"]),
        "factors": dict(case.table2_factors),
        "same_aircraft": t2.same_aircraft(case, table2_path),
        "failed": failed,
        "rows": t2.model_rows(improved, paper),
        "truth_rows": t2.truth_rows(improved, paper, case.engines.count),
    }
    if paper_run is not None:
        table2["paper_method_rows"] = t2.model_rows(paper_run, paper)
        table2["paper_method_truth_rows"] = t2.truth_rows(paper_run, paper, case.engines.count)
    # Fuel and distance: not in the paper, so kept apart from the checked rows.
    table2["extra_rows"] = fuel_report.table2_rows(improved)
    if paper_run is not None:
        table2["paper_method_extra_rows"] = fuel_report.table2_rows(paper_run)
    if paper_ga is not None:
        table2["paper_ga_out"] = str(paper_ga.out)
        table2["paper_ga_rows"] = t2.model_rows(paper_ga, paper)
    table2["columns"] = [columns.describe(r) for r in runs]
    crossover = {
        "climb": improved.json("climb_errors.json")["errors"]["time"]["crossover_ft"],
        "descent": improved.json("descent_errors.json")["errors"]["time"]["crossover_ft"],
    }

    base = analysis.baselines(case, runs, report_dir)
    time_rows = analysis.error_table(runs, base, paper)
    rate_rows = analysis.rate_table(runs, paper)

    rendered = figures.render_all(improved, paper_run, fig_dir)
    remove_stale(fig_dir, {spec.name for spec, _ in rendered})

    truth_rows = [{**row, "method": run.label} for run in runs
                  for row in truthm.build_rows(case, run.out, run.method)]
    identified = ident_report.build(improved)  # tables, singular values, weakest direction

    art.write_json(report_dir / "table2.json", table2)
    extra_md = fuel_report.table2_markdown(
        [("Improved method, fuel and distance", table2["extra_rows"]),
         ("Paper method, fuel and distance", table2.get("paper_method_extra_rows", []))])
    write_text(report_dir / "table2.md", t2.markdown(table2) + extra_md)
    extra = offtable.build(runs, report_dir)  # Off-table and Extrapolation sections
    vmd, vhtml = validation.build(out, report_dir)  # recorded flights (apm validate)
    extra.markdown, extra.html = extra.markdown + vmd, extra.html + vhtml
    cmd, chtml = calibration.build(improved, offtable.summaries(runs)[0], report_dir)  # bands
    extra.markdown, extra.html = extra.markdown + cmd, extra.html + chtml
    errors_text = (analysis.markdown(case, time_rows, rate_rows, crossover, table2["columns"])
                   + fuel_report.markdown(fuel_report.error_rows(runs)))
    if truth_rows:
        art.write_json(report_dir / "truth.json", {"case": case.case, "rows": truth_rows})
        errors_text += "\n" + truthm.markdown(truth_rows)
    if identified.markdown:
        errors_text += "\n" + identified.markdown
    errors_md = write_text(report_dir / "errors.md", errors_text + extra.markdown)
    page = html.page(case, table2, time_rows, rate_rows, rendered, crossover, truth_rows)
    if identified.html:  # after the truth rows, before the figures
        page = page.replace("<h2>Figures</h2>", identified.html + "\n<h2>Figures</h2>", 1)
    page = page.replace("</body></html>", extra.html + "\n</body></html>")
    html_path = write_text(report_dir / "report.html", page)
    return {"table2": table2, "html": html_path, "errors_md": errors_md, "truth": truth_rows,
            "figures": [fig_dir / spec.name for spec, _ in rendered]}


def print_table2(console, table2: dict, method: str | None = None,
                 factor: float = 1.0) -> None:
    """Table 2 as compact rich tables on ``console``: every row set, or only those of
    ``method``; ``Allowed`` shows the case's per-row factor, else ``factor``.

    The intervals are left to table2.md and report.html so that a row fits on
    an 80-column terminal.
    """
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    keep = ("Row", "MSE (ours)", "Unit", "N", "MSE (paper)", "Ratio ours/paper", "Allowed",
            "Within")
    short = {"MSE (ours)": "MSE", "MSE (paper)": "paper", "Ratio ours/paper": "ratio",
             "Allowed": "allowed", "Within": "ok"}
    index = [t2.COLUMNS.index(c) for c in keep]
    factors = table2.get("factors", {})
    compare = table2.get("same_aircraft", True)
    for line in t2.failed_lines(table2):
        console.print(f"[yellow]{escape(line)}[/yellow]", highlight=False, soft_wrap=True)
    for key, title in t2.SETS:
        rows = table2.get(key)
        if not rows or (method is not None and key not in t2.METHOD_SETS[method]):
            continue
        t = Table(title=title, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True,
                  padding=(0, 1, 0, 0))
        for c in keep:
            t.add_column(short.get(c, c), justify="left" if c in ("Row", "Unit") else "right",
                         no_wrap=True)
        for cells in t2.table_cells(rows, factors, factor, compare):
            style = "red" if cells[-1] == "NO" else None
            t.add_row(*(cells[i] for i in index), style=style)
        console.print(t)
    if not compare:
        console.print(t2.OTHER_AIRCRAFT_NOTE, highlight=False)
