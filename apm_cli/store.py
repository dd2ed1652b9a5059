"""Artefact-to-model loading: the fitted models of a build folder, and the truth.

One layer below both :mod:`apm_cli.stages` (which writes the artefacts) and
:mod:`apm_cli.predict` (which integrates with the models), so that data flows one
way: artefacts -> store -> predict -> stages.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from . import artefacts as art
from . import identify, lineage
from .config import Case
from .errors import InputError
from .models import altitude as alt
from .models import drag as dragm
from .models import fuel as fuelm
from .models import physical as phys
from .models import thrust as thr
from .models import velocity as vel


def read_artefact(out: Path, name: str, produced_by: str, case: Case | None = None) -> dict:
    """A JSON artefact of ``out`` after its lineage check (:func:`apm_cli.lineage.check`),
    with every ``coefficients`` entry in it a finite number."""
    path = Path(out) / name
    lineage.check(case, path, produced_by)
    rec = art.read_json(path, produced_by)
    _check_coefficients(rec, path, produced_by, "")
    return rec


def read_table_artefact(out: Path, name: str, produced_by: str,
                        case: Case | None = None) -> tuple[dict, dict]:
    """A Parquet artefact of ``out`` (columns, metadata) after its lineage check."""
    path = Path(out) / name
    lineage.check(case, path, produced_by)
    return art.read_parquet(path, produced_by)


def _check_coefficients(obj, path: Path, produced_by: str, where: str) -> None:
    if isinstance(obj, dict):
        for key, value in obj.items():
            here = f"{where}.{key}" if where else str(key)
            if key == "coefficients" and isinstance(value, dict):
                for name, c in value.items():
                    if isinstance(c, bool) or not isinstance(c, int | float):
                        raise InputError(f"{path}: {here}.{name}: must be a finite number, got "
                                         f"{str(c)[:40]!r}; rerun `apm {produced_by}`")
            else:
                _check_coefficients(value, path, produced_by, here)
    elif isinstance(obj, list):
        for i, value in enumerate(obj):
            _check_coefficients(value, path, produced_by, f"{where}[{i}]")


@contextlib.contextmanager
def _model_from(path: Path, produced_by: str):
    """A record that does not hold the model its stage writes: name the file."""
    try:
        yield
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)[:120]
        raise InputError(f"{path}: not a {produced_by} artefact this version can read "
                         f"({what}); rerun `apm {produced_by}`") from None


def load_reference_thrust(case: Case, out: Path) -> thr.ThrustModel:
    """The scaled reference engine of fit-thrust (Eq. 4), without any correction."""
    rec = read_artefact(out, "thrust.json", "fit-thrust", case)
    with _model_from(out / "thrust.json", "fit-thrust"):
        return thr.ThrustModel.from_record(rec, case.engines)


def load_thrust(case: Case, out: Path, phase: str = "climb"):
    """The case's maximum climb thrust: the scaled reference engine, times the
    identified correction with ``improved.joint_identification``; for ``phase``
    "descent" the one the idle throttle multiplies (without the correction's per-knot
    Mach terms: physical.idle_thrust, as the identification fits the idle rows)."""
    base = load_reference_thrust(case, out)
    if not case.uses("joint_identification"):
        return base
    rec = load_identification(out)
    with _model_from(out / "identification.json", "derive-drag"):
        c = rec["thrust_correction"]
        thrust = phys.CorrectedThrust(base, tuple(c["knots_ft"]), tuple(c["values"]),
                                      float(c["mach_slope"]), float(c["mach_ref"]),
                                      tuple(map(float, c.get("mach_values", ()))),
                                      c.get("mach_form", "slope"))
    return phys.idle_thrust(thrust) if phase == "descent" else thrust


def load_identification(out: Path) -> dict:
    rec = read_artefact(out, "identification.json", "derive-drag")
    with _model_from(out / "identification.json", "derive-drag"):  # what the users index
        for key in ("idle_values", "idle_altitude_ft"):
            _numbers(rec[key], key)
        float(rec["idle_fraction"])
        if "thrust_correction" in rec:
            c = rec["thrust_correction"]
            _numbers(c["knots_ft"], "thrust_correction.knots_ft")
            _numbers(c["values"], "thrust_correction.values")
            float(c["mach_slope"]), float(c["mach_ref"])
    return rec


def _numbers(value, key: str) -> None:
    if not (isinstance(value, list) and value and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise ValueError(f"{key}: must be a list of numbers")


def load_temperature_law(case: Case, out: Path) -> tuple[float, float]:
    """(corner K, lapse 1/K) of the climb rating that predictions at an ISA deviation fly:
    the law the identification fitted (a warm training table) or its prior, else the
    case's ``engines.temperature``."""
    if case.uses("joint_identification"):
        rec = load_identification(out)
        if "temperature_law" in rec:
            with _model_from(out / "identification.json", "derive-drag"):
                return identify.temperature_law(rec)
    return case.engines.temperature_corner_k, case.engines.temperature_lapse_per_k


def load_idle_throttle(out: Path):
    """The identified idle fraction as the descent throttle (a fraction of the corrected
    maximum climb thrust, piecewise linear in altitude), with its record."""
    rec = load_identification(out)
    values = tuple(rec["idle_values"])
    with _model_from(out / "identification.json", "derive-drag"):
        sched = phys.IdleSchedule(tuple(rec["idle_altitude_ft"]), values)
    return sched, {
        "model": "identified idle", "beta_t": float(rec["idle_fraction"]),
        "values": list(values), "altitude_ft": list(sched.altitude_ft),
        "expression": "beta_t = idle fraction of the corrected maximum climb thrust, piecewise "
                      "linear on altitude_ft, stepping where a knot repeats (a rating break; "
                      "identification.json)"}


def load_altitude(out: Path, phase: str):
    path = out / f"altitude_{phase}.json"
    rec = read_artefact(out, path.name, "fit-altitude")
    # what from_record passes on unchecked and the model only uses later
    if rec.get("form") not in ("paper", "improved"):
        raise InputError(f"{path}: form: must be 'paper' or 'improved', got "
                         f"{str(rec.get('form'))[:40]!r}; rerun `apm fit-altitude`")
    x = rec.get("crossover_ft")
    if rec["form"] == "improved" and (isinstance(x, bool) or not isinstance(x, int | float)):
        raise InputError(f"{path}: crossover_ft: must be a number, got {str(x)[:40]!r}; "
                         "rerun `apm fit-altitude`")
    with _model_from(path, "fit-altitude"):
        return alt.from_record(rec)


def load_velocity(out: Path, phase: str):
    rec = read_artefact(out, f"velocity_{phase}.json", "fit-velocity")
    with _model_from(out / f"velocity_{phase}.json", "fit-velocity"):
        return vel.from_record(rec)


def load_drag_points(out: Path) -> tuple[dict, dict]:
    return read_table_artefact(out, "drag_points.parquet", "derive-drag")


def load_fuel(out: Path) -> fuelm.FuelModel | None:
    """The fuel model of a build folder, or None when fit-fuel has not run there."""
    path = Path(out) / "fuel.json"
    if not path.exists():
        return None
    rec = read_artefact(out, path.name, "fit-fuel")
    with _model_from(path, "fit-fuel"):
        return fuelm.FuelModel.from_record(rec)


# The columns of the truth tables that apm uses (datasets/README.md)
TRUTH_COLUMNS = {
    "drag_polar": ("mach", "cl", "cd"),
    "thrust": ("mach", "altitude_ft", "thrust_climb_n"),
    "climb_weight": ("weight_kg", "altitude_ft", "mass_kg", "cl", "cd", "thrust_n", "mach"),
    "descent_truth": ("altitude_ft", "mass_kg", "cl", "cd", "thrust_n", "mach"),
}


def load_truth(case: Case) -> dict | None:
    """The truth tables that generated the bundled data, when the case names them."""
    folder = case.data.truth
    if folder is not None and folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: data.truth in {case.path} is a file; give the folder "
                         "that holds drag_polar.parquet (or leave data.truth out)")
    if folder is None or not (folder / "drag_polar.parquet").exists():
        return None
    truth = {}
    for name, needed in TRUTH_COLUMNS.items():
        p = folder / f"{name}.parquet"
        if p.exists():
            cols = art.read_parquet(p)[0]
            missing = [c for c in needed if c not in cols]
            if missing:
                raise InputError(f"{p}: missing column(s) {', '.join(missing)} of a truth "
                                 f"{name} table; columns found: {', '.join(sorted(cols))[:200]}")
            for c in needed:
                v = cols[c]
                if v.dtype.kind not in "iuf" or not np.all(np.isfinite(v.astype(float))):
                    raise InputError(f"{p}: column {c!r}: every value must be a finite number")
            truth[name] = cols
    return truth


def _grid_interpolator(grid_table: dict, x: str, y: str, value: str):
    """Linear interpolator of ``value`` on the regular (x, y) grid of a truth table."""
    from scipy.interpolate import RegularGridInterpolator

    xs, ys = np.unique(grid_table[x]), np.unique(grid_table[y])
    order = np.lexsort((grid_table[y], grid_table[x]))
    grid = np.asarray(grid_table[value])[order].reshape(xs.size, ys.size)
    f = RegularGridInterpolator((xs, ys), grid, bounds_error=False, fill_value=None)
    return lambda a, b: f(np.stack([np.asarray(a, float), np.asarray(b, float)], axis=-1))


def truth_cd(truth: dict, cl, mach) -> np.ndarray:
    """C_D of the truth polar at (C_L, M), interpolated on its grid."""
    return _grid_interpolator(truth["drag_polar"], "mach", "cl", "cd")(mach, cl)


def truth_thrust_n(case: Case, truth: dict, mach, altitude_ft, column="thrust_climb_n"):
    """Total thrust of the real engines [N] at (M, h), from the truth grid."""
    per_engine = _grid_interpolator(truth["thrust"], "mach", "altitude_ft", column)
    return case.engines.count * per_engine(mach, altitude_ft)


def load_polar(case: Case, out: Path, form: str | None = None) -> dragm.DragPolar:
    rec = read_artefact(out, "drag.json", "fit-drag", case)
    form = form or rec.get("selected", case.drag_model)
    polars = rec.get("polars")
    if isinstance(polars, dict) and form not in polars:
        raise InputError(f"--polar {form}: not a polar of {out / 'drag.json'}; it has "
                         f"{', '.join(sorted(polars)) or 'none'}")
    with _model_from(out / "drag.json", "fit-drag"):
        return dragm.DragPolar.from_record(polars[form])
