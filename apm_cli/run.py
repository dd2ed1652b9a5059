"""``apm run``: every stage of a case and the report, skipping what is up to date.

Up to date means what every stage's refusal of a stale input means: the stage's
lineage manifest (``<out>/.apm/<stage>.json``, :func:`apm_cli.lineage.stale`)
lists files that are still there unchanged, records the case sections and tables
the stage depends on as they are now, the artefacts it read as they are in the
folder, and the same GA settings, apm version and sources (``stages.runs_with``).
A rerun stage writes new artefacts (new bytes: the provenance carries the time),
so every stage downstream of it sees a changed input and reruns too; nothing is
decided by file times.

The improved method is built into ``out`` and the paper method into
``out/paper`` (the layout ``make all`` writes and the report reads). The
report keeps its own content-keyed caches, so it always runs.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import lineage, plausibility, summary
from .artefacts import method_out
from .config import Case
from .errors import ApmError

RUN_METHODS = ("improved", "paper")


@dataclass(frozen=True)
class StageSpec:
    """One pipeline stage: its name, the library function, and whether it runs the GA."""

    name: str
    function: str
    uses_ga: bool


STAGES = (
    StageSpec("fit-thrust", "fit_thrust", True),
    StageSpec("fit-altitude", "fit_altitude", True),
    StageSpec("fit-velocity", "fit_velocity", True),
    StageSpec("derive-drag", "derive_drag", False),
    StageSpec("fit-drag", "fit_drag", True),
    StageSpec("fit-fuel", "fit_fuel_where_available", True),
    StageSpec("predict-climb", "predict_climb", False),
    StageSpec("predict-descent", "predict_descent", True),
)


def run_stage(spec: StageSpec, case: Case, out: Path, settings, progress: Callable | None = None,
              allow_dropped: bool = False) -> dict:
    """Run one stage through the library (``stages.<function>``); its summary."""
    from . import stages

    fn = getattr(stages, spec.function)
    if spec.uses_ga:
        return fn(case, out, settings, progress=progress)
    if spec.name == "derive-drag":
        return fn(case, out, allow_dropped=allow_dropped)
    return fn(case, out)


def run_stages(case: Case, out: Path, settings=None, until: str | None = None,
               allow_dropped: bool = False) -> dict[str, dict]:
    """Every stage of ``case.method`` (up to and including ``until``) into ``out``, with no
    up-to-date check: ``{stage: summary}``. For tests and benchmarks; `apm run` is
    :func:`run_method`."""
    if until is not None and until not in {spec.name for spec in STAGES}:
        raise ValueError(f"until: not a stage: {until!r}")
    settings = case.ga_settings() if settings is None else settings
    out.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for spec in STAGES:
        summaries[spec.name] = run_stage(spec, case, out, settings, allow_dropped=allow_dropped)
        if spec.name == until:
            break
    return summaries


def run_method(case: Case, out: Path, settings, force: bool = False,
               on_stage: Callable[[dict], None] | None = None,
               progress: Callable | None = None, warned: set[str] | None = None,
               allow_dropped: bool = False) -> list[dict]:
    """Every stage of ``case.method`` into ``out``; returns one row per stage, each
    with the warnings its stage gave that no earlier stage of the run gave
    (``warned`` collects them)."""
    from . import stages

    warned = set() if warned is None else warned
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for spec in STAGES:
        expected = stages.runs_with(settings if spec.uses_ga else None)
        reason = "--force" if force else lineage.stale(case, out, spec.name, expected)
        row = {"stage": spec.name, "method": case.method, "out": str(out)}
        if reason is None:
            row.update(status="skipped", reason="inputs unchanged", wall_time_s=0.0,
                       warnings=[])
        else:
            started = time.perf_counter()
            done = run_stage(spec, case, out, settings, progress, allow_dropped)
            row["warnings"] = [w for w in done.get("warnings", []) if w not in warned]
            warned.update(row["warnings"])
            row.update(status="ran", reason=reason,
                       wall_time_s=round(time.perf_counter() - started, 3))
        rows.append(row)
        if on_stage is not None:
            on_stage(row)
    return rows


def run_case(case: Case, out: Path, settings, methods: tuple[str, ...] = RUN_METHODS,
             force: bool = False, on_stage: Callable[[dict], None] | None = None,
             progress: Callable | None = None, table2_path: Path | None = None,
             allow_dropped: bool = False, strict: bool = False) -> dict:
    """Every stage of each method, then the report when the improved build exists.

    Returns ``{"stages": [row, ...], "report": {...} | None, "failures": {method: why}}``:
    a paper method that fails is a failure, not an error, unless ``strict``.
    """
    from . import report

    rows: list[dict] = []  # every stage's row as it is reported (a failed method's too)
    warned: set[str] = set()
    failures: dict[str, str] = {}

    def seen(row):
        rows.append(row)
        if on_stage is not None:
            on_stage(row)

    for method in methods:  # every input table checked before the first stage spends time
        plausibility.check_tables(dataclasses.replace(case, method=method),
                                  ("thrust", "climb", "descent", "training"))
    for method in methods:
        m_case = dataclasses.replace(case, method=method)
        m_out = method_out(out, method)
        try:
            run_method(m_case, m_out, settings, force, seen, progress, warned, allow_dropped)
        except ApmError as exc:  # the baseline may not fit a new aircraft: say why, go on
            if method != "paper" or strict:
                raise
            failures[method] = summary.paper_failed(m_out, rows, exc, seen,
                                                   tuple(s.name for s in STAGES))
            continue
        failures.update(summary.after_method(method, m_out, strict))
    result: dict = {"stages": rows, "report": None, "failures": failures}
    if "improved" in methods or (out / "climb_errors.json").is_file():
        started = time.perf_counter()
        built = report.build(case, out, table2_path)
        result["report"] = {"table2": built["table2"], "html": str(built["html"]),
                            "truth": built["truth"],
                            "wall_time_s": round(time.perf_counter() - started, 3)}
    return result
