"""``apm run``: every stage of a case and the report, skipping what is up to date.

A stage is skipped when the artefacts it wrote record (in their ``provenance``)
the sha256 of the case file and of every input it read, and all of them still
match, and the run ledger ``<out>/run.json`` records the same fingerprint for it:
the method, the effective GA settings, the apm version and a digest of the
package sources. Anything else reruns the stage. A rerun stage writes new
artefacts (new bytes: the provenance carries the time), so every stage
downstream of it sees a changed input and reruns too; nothing is decided by
file times.

The improved method is built into ``out`` and the paper method into
``out/paper`` (the layout ``make all`` writes and the report reads). The
report keeps its own content-keyed caches, so it always runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import __version__, summary
from . import artefacts as art
from .config import Case
from .errors import ApmError, InputError

LEDGER = "run.json"
RUN_METHODS = ("improved", "paper")


@dataclass(frozen=True)
class StageSpec:
    """One pipeline stage: its name, the library function, the artefacts whose
    provenance decides whether it is up to date, and whether it runs the GA."""

    name: str
    function: str
    records: tuple[str, ...]
    uses_ga: bool


STAGES = (
    StageSpec("fit-thrust", "fit_thrust", ("thrust.json",), True),
    StageSpec("fit-altitude", "fit_altitude", ("altitude_climb.json", "altitude_descent.json"),
              True),
    StageSpec("fit-velocity", "fit_velocity", ("velocity_climb.json", "velocity_descent.json"),
              True),
    StageSpec("derive-drag", "derive_drag", ("drag_points.parquet",), False),
    StageSpec("fit-drag", "fit_drag", ("drag.json",), True),
    StageSpec("fit-fuel", "fit_fuel_where_available", ("fuel.json",), True),
    StageSpec("predict-climb", "predict_climb", ("climb_errors.json",), False),
    StageSpec("predict-descent", "predict_descent", ("descent_errors.json",), True),
)


def method_out(out: Path, method: str) -> Path:
    """Where a method's artefacts go: improved in ``out``, paper in ``out/paper``."""
    return Path(out) if method == "improved" else Path(out) / "paper"


def source_digest() -> str:
    """sha256 over the package's Python sources: a code change reruns every stage."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def fingerprint(case: Case, settings, spec: StageSpec, sources: str) -> dict:
    """What a stage's result depends on besides its input files and the case file."""
    return {"method": case.method, "ga": settings.to_dict() if spec.uses_ga else None,
            "apm_version": __version__, "sources_sha256": sources}


def _provenance(path: Path) -> dict | None:
    try:
        if path.suffix == ".json":
            return art.read_json(path).get("provenance")
        return art.read_parquet(path)[1].get("provenance")
    except (InputError, OSError, ValueError):
        return None


def stale_reason(case: Case, out: Path, spec: StageSpec, expected: dict,
                 ledger: dict) -> str | None:
    """Why ``spec`` must run, or None when every recorded hash still matches."""
    if ledger.get(spec.name) != expected:
        return "first run in this folder" if spec.name not in ledger \
            else "method, GA settings or apm changed"
    for name in spec.records:
        prov = _provenance(out / name)
        if prov is None:
            return f"{name} missing or without provenance"
        if (prov.get("config") or {}).get("sha256") != case.sha256:
            return f"{case.path} changed"
        for item in prov.get("inputs", []):
            path = Path(item["path"])
            if not path.is_file() or art.sha256_file(path) != item["sha256"]:
                return f"input {path.name} changed"
    return None


def _read_ledger(out: Path) -> dict:
    path = out / LEDGER
    if not path.is_file():
        return {}
    try:
        return art.read_json(path).get("stages", {})
    except (InputError, ValueError):
        return {}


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
    warned = set() if warned is None else warned
    out.mkdir(parents=True, exist_ok=True)
    ledger = _read_ledger(out)
    sources = source_digest()
    rows = []
    for spec in STAGES:
        expected = fingerprint(case, settings, spec, sources)
        reason = "--force" if force else stale_reason(case, out, spec, expected, ledger)
        row = {"stage": spec.name, "method": case.method, "out": str(out)}
        if reason is None:
            row.update(status="skipped", reason="inputs unchanged", wall_time_s=0.0,
                       warnings=[])
        else:
            started = time.perf_counter()
            summary = run_stage(spec, case, out, settings, progress, allow_dropped)
            row["warnings"] = [w for w in summary.get("warnings", []) if w not in warned]
            warned.update(row["warnings"])
            ledger[spec.name] = expected
            art.write_json(out / LEDGER, {"stages": ledger})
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

    summary.check_inputs(case, methods)  # every table, before the first stage runs
    for method in methods:
        m_case = dataclasses.replace(case, method=method)
        m_out = method_out(out, method)
        try:
            run_method(m_case, m_out, settings, force, seen, progress, warned, allow_dropped)
        except ApmError as exc:  # the baseline may not fit a new aircraft: say why, go on
            if method != "paper" or strict:
                raise
            failures[method] = summary.paper_failed(m_out, rows, exc, seen)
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
