"""Lineage: which case content, tables and method a build folder's artefacts came from.

Every stage runs inside :func:`stage` (a decorator of the functions of
:mod:`apm_cli.stages`): its outputs are written all-or-nothing
(:func:`apm_cli.artefacts.stage_outputs`) with a manifest that records the
fingerprint of the case (one short hash per config section and per input
table, the method and the case name) and the sha256 of every artefact the
stage read. Before an artefact is used, :func:`check` compares it with its
manifest and the manifest with the current case: only the sections and tables
the producing stage depends on count (editing ``aircraft.wing_area_m2`` makes
``drag.json`` stale, not ``thrust.json``). A mismatch is an ``InputError`` that
names the artefact and what changed; under :func:`forcing` it is recorded in
the manifest of the stage that used it (``forced``) instead.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import hashlib
import json
from collections.abc import Iterator
from pathlib import Path

from . import artefacts as art
from . import plausibility
from .config import MODEL_NAMES, Case
from .errors import InputError

# The sections of the case (and input tables) each stage's results depend on; the
# method and the case name always count. ``improved`` (all flags) and
# ``improved.<flag>`` count only for that method.
STAGE_DEPENDS: dict[str, tuple[str, ...]] = {
    "fit-thrust": ("engines", "models.thrust", "improved.thrust_rating_breaks",
                   "table.thrust"),
    "fit-altitude": ("schedules", "models.altitude_climb", "models.altitude_descent",
                     "improved.crossover_altitude", "table.climb", "table.descent"),
    "fit-velocity": ("schedules", "models.velocity_climb", "models.velocity_descent",
                     "improved.exact_schedule", "table.climb", "table.descent"),
    "derive-drag": ("aircraft", "engines", "schedules", "improved", "identification",
                    "table.climb", "table.descent", "table.training"),
    "fit-drag": ("aircraft", "schedules", "models.drag", "improved"),
    "fit-fuel": ("aircraft", "engines", "schedules", "models.fuel", "improved", "table.climb",
                 "table.descent"),
    "predict-climb": ("aircraft", "engines", "schedules", "predict", "drag", "improved",
                      "table.climb"),
    "predict-descent": ("aircraft", "engines", "schedules", "descent", "predict", "drag",
                        "models.throttle", "improved", "table.descent"),
}
ALWAYS = ("method", "case")

_FORCE: contextvars.ContextVar[bool] = contextvars.ContextVar("apm_force", default=False)
_CASE: contextvars.ContextVar[Case | None] = contextvars.ContextVar("apm_case", default=None)
_forced_log: list[str] = []  # what was used despite a mismatch, for the CLI to show


def _digest(obj) -> str:
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def fingerprint(case: Case) -> dict[str, str]:
    """One short hash per section of ``case`` (parsed values, so comments and
    formatting do not count) and per input table (its bytes)."""
    d = dataclasses.asdict
    parts = {
        "method": case.method,
        "case": case.case,
        "aircraft": d(case.aircraft),
        "engines": d(case.engines),
        "schedules": [d(case.climb_schedule), d(case.descent_schedule)],
        "drag": case.drag_model,
        "improved": d(case.improvements) if case.method == "improved" else None,
        "descent": [case.throttle, case.throttle_fixed, case.descent_weight_kg],
        "predict": case.step_ft,
        "identification": case.identification if case.uses("joint_identification") else None,
    }
    for name in MODEL_NAMES:
        spec = d(case.model(name))
        spec.pop("source", None)
        parts[f"models.{name}"] = spec
    if case.method == "improved":  # the first stages depend on one flag each
        for flag, value in d(case.improvements).items():
            parts[f"improved.{flag}"] = value
    fp = {k: (v if k in ALWAYS else _digest(v)) for k, v in parts.items()}
    for kind in ("thrust", "climb", "descent"):
        fp[f"table.{kind}"] = art.input_sha256(getattr(case.data, kind))[:16]
    # The extra tables (phase, schedule, bytes): only the joint identification reads them.
    fp["table.training"] = _digest(
        [[t.phase, d(t.schedule), art.input_sha256(t.table)] for t in case.data.training]
        if case.uses("joint_identification") else None)
    return fp


def _what_changed(recorded: dict, current: dict, stage: str) -> list[str]:
    changed = []
    for key in (*ALWAYS, *STAGE_DEPENDS.get(stage, tuple(current))):
        if recorded.get(key) == current.get(key):
            continue
        if key in ALWAYS:
            changed.append(f"{key} {recorded.get(key)!r} (now {current.get(key)!r})")
        elif key == "table.training":
            changed.append("the data.training tables (a table, its schedule or the list)")
        elif key.startswith("table."):
            changed.append(f"the data.{key[6:]} table")
        else:
            changed.append(f"config section {key}")
    return changed


@contextlib.contextmanager
def forcing(force: bool = True) -> Iterator[None]:
    """Use mismatching artefacts anyway (``--force``); each use is recorded."""
    token = _FORCE.set(force)
    try:
        yield
    finally:
        _FORCE.reset(token)


def forced_uses() -> list[str]:
    """The mismatches accepted under :func:`forcing` since the last call (then cleared)."""
    out = list(_forced_log)
    _forced_log.clear()
    return out


def _mismatch(path: Path, text: str, produced_by: str | None) -> None:
    message = f"{path}: {text}"
    if not _FORCE.get():
        rerun = f"rerun `apm {produced_by}`" if produced_by else "rerun the stage that makes it"
        raise InputError(f"{message}; {rerun} (or pass --force to use it anyway)")
    _forced_log.append(message)
    for tx in art.open_stage_outputs():
        tx.record.setdefault("forced", []).append(message)


def check(case: Case | None, path: Path, produced_by: str | None = None) -> None:
    """Refuse an artefact that is not the one its stage last wrote for this case.

    Checks, in order: ``path`` is listed in a stage manifest of its folder with
    the same sha256 (not edited, not copied from elsewhere, not part of a mixed
    set); the manifest's method, case name and the sections and tables that stage
    depends on equal the current case's (``case``, or the case of the stage being
    run; without either this part is skipped); the artefacts that stage read are
    still the ones in the folder. Reads are recorded in the open stage's manifest.
    """
    case = case if case is not None else _CASE.get()
    path = Path(path)
    if art.staged_copy(path) is not None:
        return  # written by the running stage itself
    out, name = path.parent, path.name
    art.recover(out)
    if not path.exists():
        return  # the reader reports the missing file with its remedy
    if not path.is_file():
        raise InputError(f"{path}: is not a file (a folder?); remove it and rerun "
                         f"`apm {produced_by or 'the stage that makes it'}`")
    sha = art.sha256_file(path)
    for tx in art.open_stage_outputs():
        tx.record.setdefault("read", {})[name] = sha
    owner = next(((stage, m) for stage, m in art.manifests(out).items()
                  if name in m.get("files", {})), None)
    if owner is None:
        _mismatch(path, f"not listed in any stage manifest of {out / art.MANIFEST_DIR} "
                  "(written by hand, by an older apm, or copied in)", produced_by)
        return
    stage, manifest = owner
    if manifest["files"][name] != sha:
        _mismatch(path, f"differs from the file `apm {stage}` last wrote there (edited, or "
                  "copied from another build)", produced_by)
        return
    changed = ([] if case is None else
               _what_changed(manifest.get("lineage", {}), fingerprint(case), stage))
    if changed:
        _mismatch(path, f"made from other case content than {case.path}: "
                  f"{', '.join(changed)} changed since `apm {stage}` wrote it", produced_by)
        return
    stale = [n for n, s in manifest.get("read", {}).items()
             if (out / n).is_file() and art.sha256_file(out / n) != s]
    if stale:
        _mismatch(path, f"made from an earlier {', '.join(sorted(stale))} than the one in "
                  f"{out}", stage)


def stage(name: str):
    """Decorate a stage function ``f(case, out, ...)``: the input tables it depends
    on checked against the case (:mod:`apm_cli.plausibility`), then all-or-nothing
    outputs with a manifest recording the case's fingerprint, method and what was
    read."""

    def wrap(fn):
        @functools.wraps(fn)
        def run(case: Case, out, *args, **kwargs):
            tables = [k[6:] for k in STAGE_DEPENDS.get(name, ()) if k.startswith("table.")]
            # every input file read once: the tables fitted are the ones hashed
            with art.input_snapshot({case.path: case.sha256} if case.sha256 else None):
                # before any work and staging; what is accepted with a warning is in
                # the manifest and the summary
                warnings = [*plausibility.check_case(case),
                            *plausibility.check_tables(case, tables)]
                record = {"lineage": fingerprint(case),
                          **({"warnings": warnings} if warnings else {})}
                token = _CASE.set(case)
                try:
                    with art.stage_outputs(Path(out), name, record):
                        result = fn(case, out, *args, **kwargs)
                finally:
                    _CASE.reset(token)
            if warnings and isinstance(result, dict):
                result["warnings"] = [*warnings, *result.get("warnings", [])]
            return result
        return run

    return wrap


def note(**fields) -> None:
    """Record ``fields`` in the manifest of the stage being run (what else its results
    depend on, e.g. the GA settings: :func:`apm_cli.stages.runs_with`)."""
    for tx in art.open_stage_outputs()[-1:]:
        tx.record.update(fields)


def stale(case: Case, out: Path, stage: str, runs_with: dict) -> str | None:
    """Why ``stage``'s outputs in ``out`` are not up to date for ``case``, or None: what
    ``apm run`` skips by. The record the stages' refusals read (:func:`check`): the
    stage's manifest, its files' sha256, the case sections and tables it depends on, the
    artefacts it read; and ``runs_with``, which the stage recorded (:func:`note`)."""
    out = Path(out)
    art.recover(out)
    manifest = art.read_manifest(out, stage)
    if manifest is None:
        return "not run yet in this folder"
    if manifest.get("runs_with") != runs_with:
        return "method, GA settings or apm changed"
    for what, entries in (("", manifest.get("files", {})), ("input ", manifest.get("read", {}))):
        for name, sha in entries.items():
            if not (out / name).is_file() or art.sha256_file(out / name) != sha:
                return f"{what}{name} changed or missing"
    changed = _what_changed(manifest.get("lineage", {}), fingerprint(case), stage)
    if changed:
        return f"{', '.join(changed)} changed"
    if manifest.get("forced"):
        return "it used mismatching inputs under --force"
    return None
