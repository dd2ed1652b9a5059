"""One library function per pipeline stage: read inputs, fit or predict, write artefacts.

Each stage returns a small summary dict (what the CLI prints) and writes its
artefacts into the case's build folder all-or-nothing, with a manifest of their
lineage (:func:`apm_cli.lineage.stage`); it reads earlier stages' artefacts through
:mod:`apm_cli.store`, which checks that lineage. Nothing here imports typer or rich.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import time
from pathlib import Path

import numpy as np

from . import __version__, bands, ga, identify, limits, lineage, physics, predict, store
from . import artefacts as art
from . import atmosphere as isa
from .columns import missing_column_warnings
from .config import Case
from .errors import InputError
from .identify import mass_along_climb
from .models import altitude as alt
from .models import drag as dragm
from .models import fitting
from .models import fuel as fuelm
from .models import throttle as throttlem
from .models import thrust as thr
from .models import velocity as vel
from .units import ft_min_to_m_s, ft_to_m, kt_to_m_s, lbf_to_n, m_s_to_kt, m_to_ft


def _ga_summary(fit: fitting.LinearFit | None, result: ga.GAResult | None = None) -> dict:
    r = result if result is not None else fit.result
    return {"solver": r.solver, "gap": r.gap, "certificate_mse": r.certificate_mse,
            "ga_mse": r.mse, "runs": len(r.run_mse), "wall_time_s": r.wall_time_s}


def bound_warnings(*records: dict) -> list[str]:
    """Every bound warning of a stage's fits (each record's ``bound_warnings``), in order:
    shown by the CLI and the report, recorded in the artefacts, never a failure."""
    out: list[str] = []
    for rec in records:
        out += [w for w in rec.get("bound_warnings") or [] if w not in out]
    return out


def _write_history(out: Path, name: str, results: dict[str, ga.GAResult]) -> None:
    """Best MSE per generation of each fit, for the report's convergence plot."""
    cols: dict[str, np.ndarray] = {}
    for key, r in results.items():
        h = np.asarray(r.history, dtype=float)
        if h.size == 0:
            continue
        cols[f"{key}_mse"] = h
        if r.certificate_mse:
            cols[f"{key}_gap"] = (h - r.certificate_mse) / r.certificate_mse
    if not cols:
        return
    n = max(v.size for v in cols.values())
    padded = {k: np.pad(v, (0, n - v.size), constant_values=np.nan) for k, v in cols.items()}
    padded = {"generation": np.arange(1, n + 1, dtype=float), **padded}
    art.write_parquet(out / f"{name}_history.parquet", padded)


@functools.cache
def source_digest() -> str:
    """sha256 over the package's Python sources: a code change reruns every stage."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def runs_with(settings=None) -> dict:
    """What a stage's results depend on besides the case and the files it read: the GA
    settings (GA stages), the apm version and its sources. Each stage records it in its
    manifest; ``apm run`` skips a stage whose record equals its own (lineage.stale)."""
    return {"ga": None if settings is None else settings.to_dict(),
            "apm_version": __version__, "sources_sha256": source_digest()}


def _stage(name: str, uses_ga: bool = False):
    """:func:`lineage.stage`, recording :func:`runs_with` in the manifest (the GA
    settings are a GA stage's third argument)."""
    def wrap(fn):
        @functools.wraps(fn)
        def recorded(case, out, *args, **kwargs):
            settings = (args[0] if args else kwargs["settings"]) if uses_ga else None
            lineage.note(runs_with=runs_with(settings))
            return fn(case, out, *args, **kwargs)
        return lineage.stage(name)(recorded)
    return wrap


# --- fit-thrust ----------------------------------------------------------------------


@_stage("fit-thrust", uses_ga=True)
def fit_thrust(case: Case, out: Path, settings, progress=None) -> dict:
    """Eq. (4) fitted to the reference engine's table, and its scaling to the case."""
    started = time.time()
    table = art.read_table(case.data.thrust, "thrust")
    m, h, t = table["mach"], table["altitude_ft"], table["thrust_lbf"]
    sc = thr.DEFAULT_SCALES
    degrees = case.model("thrust").degrees or thr.EQ4_DEGREES
    names = thr.thrust_names(degrees)
    breaks = tuple(case.engines.rating_breaks_ft) if case.uses("thrust_rating_breaks") else ()
    edges = [-np.inf, *breaks, np.inf]
    fits, bands, counts = [], [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (h > lo) & (h <= hi)
        counts.append(float(sel.sum()))
        if sel.sum() < 2 * len(names):
            raise InputError(f"{case.data.thrust}: only {int(sel.sum())} rows between the rating "
                             f"breaks {lo:g} and {hi:g} ft; need at least {2 * len(names)}")
        X = thr.thrust_design(m[sel], h[sel] * sc["altitude_ft"], degrees)
        f = fitting.fit_linear(X, t[sel] * sc["thrust_lbf"], names, case.model("thrust"),
                               settings, progress, "thrust")
        if breaks:  # say which rating band a warning is about
            label = f"thrust, {h[sel].min():g}..{h[sel].max():g} ft:"
            f.bound_warnings = [w.replace("thrust:", label, 1) for w in f.bound_warnings]
        fits.append(f)
        bands.append({"altitude_ft": [float(h[sel].min()), float(h[sel].max())], **f.record()})
    fit = fits[0]
    base = thr.ThrustModel(np.array([f.coef for f in fits]) if breaks else fit.coef, sc,
                           (float(m.min()), float(m.max())), (float(h.min()), float(h.max())),
                           "takeoff", 1.0, 1.0, 35000.0, 1, degrees, breaks)
    model = base.for_engines(case.engines)
    pred = base.reference_thrust_lbf(m, h)
    met = fitting.metrics(pred - t, t)
    record = {
        "stage": "fit-thrust",
        "model": "thrust",
        "equation": "4" if degrees == (2, 1) else "4 (generalised)",
        "expression": thr.thrust_form(degrees),
        "degrees": list(degrees),
        "normalisation": sc,
        **fit.record(),
        "breaks_ft": list(breaks),
        "bands": bands if breaks else None,
        "valid": {"mach": list(base.mach_range), "altitude_ft": list(base.altitude_range_ft)},
        "metrics": {**met, "unit": "lbf^2"},
        "reference_engine": case.engines.reference_name,
        "engines": case.engines.name,
        "scaling": model.scaling_record(),
        "sea_level_static_lbf": float(base.reference_thrust_lbf(0.0, 0.0)),
        "bound_warnings": [w for f in fits for w in f.bound_warnings],
        "provenance": art.provenance(case.path, [case.data.thrust], started),
    }
    art.write_json(out / "thrust.json", record)
    art.write_parquet(out / "thrust_residuals.parquet",
                      {"mach": m, "altitude_ft": h, "thrust_lbf": t, "thrust_model_lbf": pred,
                       "residual_lbf": pred - t})
    _write_history(out, "thrust", {f"thrust_{i}" if i else "thrust": f.result
                                   for i, f in enumerate(fits)})
    ga_sum = _ga_summary(fit)
    if len(fits) > 1:  # one fit per rating band: the whole table's MSEs are row-weighted
        cert = float(np.dot(counts, [f.result.certificate_mse for f in fits]) / sum(counts))
        ga_mse = float(np.dot(counts, [f.result.mse for f in fits]) / sum(counts))
        ga_sum.update(certificate_mse=cert, ga_mse=ga_mse, gap=(ga_mse - cert) / cert,
                      wall_time_s=sum(f.result.wall_time_s for f in fits))
    return {"stage": "fit-thrust", "method": case.method,
            "fits": {"thrust": {**met, "unit": "lbf^2", **ga_sum}},
            "warnings": bound_warnings(record)}


# --- fit-altitude ----------------------------------------------------------------------


@_stage("fit-altitude", uses_ga=True)
def fit_altitude(case: Case, out: Path, settings, progress=None) -> dict:
    """Climb and descent altitude models: Eqs. 14/17 (paper), or t(h, W) in two pieces
    that meet at the crossover (improved; its rates where a table has none)."""
    started = time.time()
    climb = art.read_table(case.data.climb, "climb")
    descent = art.read_table(case.data.descent, "descent")
    summary: dict = {"stage": "fit-altitude", "method": case.method, "fits": {}, "warnings": []}
    histories = {}
    for phase, table, schedule in (("climb", climb, case.climb_schedule),
                                   ("descent", descent, case.descent_schedule)):
        name = f"altitude_{phase}"
        spec = case.model(name)
        if case.method == "paper":
            cls = alt.PaperClimbAltitude if phase == "climb" else alt.PaperDescentAltitude
            model, fit = cls.fit(table, spec, settings, progress)
        else:
            model, fit = alt.PiecewiseTime.fit(
                table, m_to_ft(schedule.crossover_altitude_m), spec, settings, progress, name,
                use_weight=phase == "climb")
        w = table["weight_kg"] if phase == "climb" else np.zeros_like(table["altitude_ft"])
        h_model = model.altitude_ft(table["time_min"], w, allow_extrapolation=True)
        met_h = fitting.metrics(h_model - table["altitude_ft"], table["altitude_ft"])
        roc = model.roc_at(w, table["altitude_ft"], table["time_min"])
        rate_col = "roc_ft_min" if phase == "climb" else "rod_ft_min"
        record = {
            "stage": "fit-altitude",
            "model": name,
            "method": case.method,
            **model.record(),
            **fit.record(),
            "metrics": {**met_h, "unit": "ft^2"},
            "bound_warnings": fit.bound_warnings,
            "provenance": art.provenance(case.path, [case.data.climb, case.data.descent],
                                         started),
        }
        cols = {"weight_kg": w, "altitude_ft": table["altitude_ft"],
                "time_min": table["time_min"], "altitude_model_ft": h_model,
                "residual_ft": h_model - table["altitude_ft"], "rate_model_ft_min": roc}
        if isinstance(model, alt.PiecewiseTime):
            t_model = model.time_min(table["altitude_ft"], w)
            cols["time_model_min"] = t_model
            record["metrics_time"] = {**fitting.metrics(t_model - table["time_min"],
                                                        table["time_min"]), "unit": "min^2"}
        if rate_col in table:
            cols[rate_col] = table[rate_col]
            record["metrics_rate_vs_table"] = {
                **fitting.metrics(roc - table[rate_col], table[rate_col]), "unit": "(ft/min)^2"}
        art.write_json(out / f"{name}.json", record)
        art.write_parquet(out / f"{name}_residuals.parquet", cols)
        summary["fits"][name] = {**met_h, "unit": "ft^2", **_ga_summary(fit)}
        summary["warnings"] += bound_warnings(record)
        histories[name] = fit.result
    _write_history(out, "altitude", histories)
    return summary


# --- fit-velocity ------------------------------------------------------------------------


def _table_tas_kt(table, schedule) -> np.ndarray:
    if "tas_kt" in table:
        return table["tas_kt"]
    return m_s_to_kt(schedule.tas_m_s(ft_to_m(table["altitude_ft"])))


@_stage("fit-velocity", uses_ga=True)
def fit_velocity(case: Case, out: Path, settings, progress=None) -> dict:
    """TAS models: Eq. (16)/(19) for ``paper``, the exact schedule for ``improved``."""
    started = time.time()
    summary: dict = {"stage": "fit-velocity", "method": case.method, "fits": {}, "warnings": []}
    histories = {}
    for phase, path, kind, schedule, names in (
        ("climb", case.data.climb, "climb", case.climb_schedule, ("a10", "b10")),
        ("descent", case.data.descent, "descent", case.descent_schedule, ("a12", "b12")),
    ):
        name = f"velocity_{phase}"
        table = art.read_table(path, kind)
        h_ft, idx = np.unique(table["altitude_ft"], return_index=True)
        v_ref = kt_to_m_s(_table_tas_kt(table, schedule)[idx])
        record = {"stage": "fit-velocity", "model": name, "method": case.method,
                  "tas_source": "table tas_kt" if "tas_kt" in table else "schedule"}
        if not case.uses("exact_schedule"):
            model, fits, _ = vel.LinearVelocity.fit(h_ft, m_s_to_kt(v_ref), schedule,
                                                    case.model(name), settings, progress, name,
                                                    names)
            record["fits"] = [f.record() for f in fits]
            record["bound_warnings"] = [w for f in fits for w in f.bound_warnings]
            ga_sum = _ga_summary(fits[0])
            ga_sum["gap"] = max(f.result.gap or 0.0 for f in fits)
            for i, f in enumerate(fits):
                histories[f"{name}_{i}"] = f.result
        else:
            model = vel.ScheduleVelocity(schedule)
            ga_sum = {"solver": "exact schedule", "gap": None}
        v_model = model.tas_m_s(ft_to_m(h_ft))
        met = fitting.metrics(v_model - v_ref, v_ref)
        record.update(model.record())
        record["metrics"] = {**met, "unit": "(m/s)^2"}
        record["provenance"] = art.provenance(case.path, [path], started)
        art.write_json(out / f"{name}.json", record)
        art.write_parquet(out / f"{name}_residuals.parquet",
                          {"altitude_ft": h_ft, "tas_m_s": v_ref, "tas_model_m_s": v_model,
                           "residual_m_s": v_model - v_ref})
        summary["fits"][name] = {**met, "unit": "(m/s)^2", **ga_sum}
        summary["warnings"] += bound_warnings(record)
    _write_history(out, "velocity", histories)
    return summary


# --- derive-drag -------------------------------------------------------------------------


MAX_DROPPED_FRACTION = 0.25  # more dropped points than this: the models do not fit the table
ALTITUDE_GAP_HINT = 1.0  # the altitude GA's MSE at twice the optimum's or more: say so


def altitude_fit_hint(case: Case, out: Path, table) -> str | None:
    """Why climb points may drop: the rates come from the altitude model's derivative
    and fit-altitude's GA stopped far above the least-squares optimum (a light GA
    profile; the bounds are not the cause when no coefficient sits on one)."""
    if case.uses_table_rates(table):
        return None
    solver = art.read_json(out / "altitude_climb.json", "fit-altitude").get("solver", {})
    gap = solver.get("gap")
    if not isinstance(gap, int | float) or gap < ALTITUDE_GAP_HINT:
        return None
    ga_set = solver.get("settings", {})
    return (f"fit-altitude's GA (population {ga_set.get('population', '?')}, "
            f"{ga_set.get('generations', '?')} generations) stopped at {gap + 1:,.0f} times "
            f"the least-squares optimum's MSE (altitude_climb.json solver.gap {gap:,.3g}), so "
            "the rates of climb from its derivative are off: use a stronger GA profile "
            f"(ga.profile: fast reaches the optimum; this case has {case.ga.profile.name}) "
            "or give the climb table a roc_ft_min column (method improved uses it)")


@_stage("derive-drag")
def derive_drag(case: Case, out: Path, allow_dropped: bool = False) -> dict:
    """C_L and C_D at every climb point from the energy and lift equations.

    Points with a non-positive rate of climb or non-physical coefficients are
    dropped and listed; more than ``MAX_DROPPED_FRACTION`` of the table dropped
    is an :class:`InputError` (nothing written) unless ``allow_dropped``.
    """
    started = time.time()
    table = art.read_table(case.data.climb, "climb")
    inputs = [case.data.climb, out / "thrust.json", out / "altitude_climb.json",
              out / "velocity_climb.json"]
    if case.method == "improved":  # the identification's tables are inputs too
        inputs = [*inputs, case.data.descent, *(t.table for t in case.data.training)]
        identification(case, out, started, inputs)
    thrust = store.load_thrust(case, out)
    altitude = store.load_altitude(out, "climb")
    velocity = store.load_velocity(out, "climb")
    points = derive_points(case, table, thrust, altitude, velocity)
    truth = store.load_truth(case)
    if truth is not None:
        points.update(truth_columns(case, points, truth))
    keep = points.pop("keep")
    reasons = points.pop("reason")
    dropped = [
        {"weight_kg": float(points["weight_kg"][i]), "altitude_ft": float(points["altitude_ft"][i]),
         "reason": reasons[i]}
        for i in np.flatnonzero(~keep)
    ]
    n_total = int(keep.size)
    hint = (altitude_fit_hint(case, out, table)
            or thr.scaling_hint(case.engines, thrust, dropped, n_total)) if dropped else None
    if len(dropped) > MAX_DROPPED_FRACTION * n_total and not allow_dropped:
        first = dropped[0]
        raise InputError(
            f"{case.data.climb}: derive-drag would drop {len(dropped)} of {n_total} points "
            f"({100 * len(dropped) / n_total:.0f}%, more than "
            f"{100 * MAX_DROPPED_FRACTION:.0f}%; first: {first['weight_kg']:.0f} kg, "
            f"{first['altitude_ft']:.0f} ft: {first['reason']}); the fitted models do not "
            f"follow this table: {hint or 'check it and the fits'}, or pass --allow-dropped")
    kept = {k: np.asarray(v)[keep] for k, v in points.items()}
    if not keep.any():  # never replace a good set with an empty one
        first = dropped[0]
        raise InputError(f"derive-drag: every climb point of {case.data.climb} was dropped "
                         f"(first: {first['weight_kg']:.0f} kg, {first['altitude_ft']:.0f} ft: "
                         f"{first['reason'][:160]}); check the fitted models and the table")
    warnings = missing_column_warnings(case, "climb", table, case.data.climb)
    warnings += [f"aircraft.{k} not given: the identified polar's wave term uses "
                 f"{getattr(case.aircraft, k):g} (a typical transport wing, docs/data.md)"
                 for k in case.aircraft.assumed if case.uses("joint_identification")]
    if hint:
        warnings.append(f"derive-drag: {len(dropped)} of {n_total} points dropped: {hint}")
    meta = {"stage": "derive-drag", "method": case.method, "dropped": dropped,
            "warnings": warnings, "points_total": n_total,
            "provenance": art.provenance(case.path, inputs, started)}
    art.write_parquet(out / "drag_points.parquet", kept, meta)
    summary = {"stage": "derive-drag", "method": case.method, "points": int(keep.sum()),
               "points_total": n_total, "dropped": dropped, "cl_range": _rng(kept["cl"]),
               "cd_range": _rng(kept["cd"]), "mach_range": _rng(kept["mach"]),
               "warnings": warnings}
    if "cd_truth" in kept:
        d = kept["cd"] - kept["cd_truth"]
        summary["truth"] = {
            "cd_rms_error": float(np.sqrt(np.mean(d**2))),
            "cd_mean_error": float(np.mean(d)),
            "thrust_error_rms_pct": float(np.sqrt(np.mean(kept["thrust_error_pct"] ** 2))),
            "cd_from_thrust_error_rms": float(np.sqrt(np.mean(kept["cd_thrust_error"] ** 2))),
        }
    return summary


def identification(case: Case, out: Path, started: float, inputs: list) -> dict:
    """improved's joint identification: the thrust correction, the physical polar and
    the idle fraction fitted together to the rates of the climb and descent tables and
    the extra tables of ``data.training`` (apm_cli/identify.py); writes
    ``identification.json``. ``inputs``: every file it read, for the provenance."""
    reference = store.load_reference_thrust(case, out)
    settings = identify.settings_for(case)
    sources = identify.case_tables(case)  # read once, for the fit and the table study
    fit = identify.fit_case(case, reference, settings, sources)  # + Mach shape, temperature
    fitted = fit.problem.settings  # the law and smoothing fitted, for the table study
    settings = dataclasses.replace(settings, temperature=fitted.temperature,
                                   mach_smoothing=fitted.mach_smoothing,
                                   mach_form=fitted.mach_form)
    record = {"stage": "derive-drag", "model": "joint identification", "method": case.method,
              **identify.record(fit),
              # what each extra table adds (a few fits of ~20 ms; docs/identification.md)
              "table_effects": identify.table_effects(case, reference, settings, sources, fit),
              "provenance": art.provenance(case.path, inputs, started)}
    art.write_json(out / "identification.json", record)
    # the prediction bands' ensemble (apm_cli/bands.py)
    art.write_json(out / "bands.json", {**bands.build(case, fit.problem, fit),
                                        "provenance": record["provenance"]})
    return record


def _rng(x) -> list[float]:
    return [float(np.min(x)), float(np.max(x))] if np.size(x) else [float("nan")] * 2


def derive_points(case: Case, table, thrust, altitude, velocity) -> dict:
    """Solve Eqs. (1)-(3) at each climb point; flag the points that cannot be used."""
    n = table["altitude_ft"].size
    h_ft, w, t = table["altitude_ft"], table["weight_kg"], table["time_min"]
    h_m = ft_to_m(h_ft)
    reason = [""] * n
    keep = np.ones(n, dtype=bool)
    # Points outside a model's fitted range are reported and dropped, never used.
    roc = np.full(n, np.nan)
    tas = np.full(n, np.nan)
    dvdh = np.full(n, np.nan)
    table_rates = case.uses_table_rates(table)
    for i in range(n):
        try:
            roc[i] = (table["roc_ft_min"][i] if table_rates else
                      altitude.roc_at(w[i:i + 1], h_ft[i:i + 1], t[i:i + 1])[0])
            tas[i] = velocity.tas_m_s(h_m[i:i + 1])[0]
            dvdh[i] = velocity.dtas_dh(h_m[i:i + 1])[0]
        except InputError as exc:
            keep[i] = False
            reason[i] = f"outside a model's range: {exc}"
    ok = keep.copy()  # usable inputs; `keep` also loses the non-physical points below
    mass = mass_along_climb(case, table)
    a = isa.speed_of_sound_m_s(h_m)
    mach = np.where(ok, tas / a, np.nan)
    factor = isa.energy_share_factor(np.where(ok, tas, 1.0), np.where(ok, dvdh, 0.0))
    thrust_n = np.full(n, np.nan)
    try:
        thrust_n[ok] = thrust.thrust_n(mach[ok], h_m[ok], 1.0)
    except InputError as exc:
        raise InputError(f"derive-drag: {exc}") from None
    roc_m_s = ft_min_to_m_s(roc)
    q = isa.dynamic_pressure_pa(np.where(ok, mach, 0.0), h_m)
    s = case.aircraft.wing_area_m2
    safe_tas = np.where(ok, tas, 1.0)
    gamma = physics.flight_path_angle_rad(np.where(ok, roc_m_s, 0.0), safe_tas)
    drag_n = physics.drag_from_climb_n(thrust_n, mass, safe_tas, roc_m_s, factor)
    cl = physics.lift_coefficient(mass, gamma, np.where(ok, q, 1.0), s)
    cd = drag_n / (np.where(ok, q, 1.0) * s)
    for i in np.flatnonzero(ok):
        if not roc[i] > 0:
            keep[i] = False
            source = "the table" if table_rates else "the altitude model"
            reason[i] = (f"rate of climb {roc[i]:.0f} ft/min from {source} is not positive: "
                         "thrust below drag in climb")
        elif not (cd[i] > 0 and cl[i] > 0):
            keep[i] = False
            reason[i] = f"non-physical coefficients C_L={cl[i]:.4f}, C_D={cd[i]:.4f}"
    return {
        "weight_kg": w, "mass_kg": mass, "altitude_ft": h_ft, "time_min": t, "mach": mach,
        "tas_m_s": tas, "roc_ft_min": roc, "climb_factor": factor, "thrust_n": thrust_n,
        "drag_n": drag_n, "cl": cl, "cd": cd, "dynamic_pressure_pa": q, "keep": keep,
        "reason": reason, "rate_from_table": np.full(n, float(table_rates)),
    }


def truth_columns(case: Case, points: dict, truth: dict) -> dict:
    """Where the truth is known: its C_D at the derived (C_L, M), and the thrust error
    that the derived polar absorbs."""
    cl, mach, h = points["cl"], points["mach"], points["altitude_ft"]
    ok = points["keep"]
    cd_t = np.full(cl.shape, np.nan)
    cd_t[ok] = store.truth_cd(truth, cl[ok], mach[ok])
    # The real engines' thrust at each table row: the generator's own value along the
    # climb (its climb rating depends on the rate of climb), else the truth grid.
    t_true = np.full(cl.shape, np.nan)
    m_true = np.full(cl.shape, np.nan)
    cw = truth.get("climb_weight")
    if cw is not None:
        key = {(float(a), float(b)): i for i, (a, b) in
               enumerate(zip(cw["weight_kg"], cw["altitude_ft"], strict=True))}
        idx = np.array([key.get((float(a), float(b)), -1)
                        for a, b in zip(points["weight_kg"], h, strict=True)])
        has = idx >= 0
        t_true[has] = np.asarray(cw["thrust_n"])[idx[has]]
        m_true[has] = np.asarray(cw["mass_kg"])[idx[has]]
    else:
        t_true[ok] = store.truth_thrust_n(case, truth, mach[ok], h[ok])
    q_s = points["dynamic_pressure_pa"] * case.aircraft.wing_area_m2
    return {"cd_truth": cd_t, "thrust_truth_n": t_true, "mass_truth_kg": m_true,
            "thrust_error_pct": 100 * (points["thrust_n"] - t_true) / t_true,
            "cd_thrust_error": (points["thrust_n"] - t_true) / q_s}


# --- fit-drag ----------------------------------------------------------------------------


@_stage("fit-drag", uses_ga=True)
def fit_drag(case: Case, out: Path, settings, progress=None) -> dict:
    """CCDRDP, Eq. (13), and the baselines SCDP, Eq. (5), and CCDP, Eq. (8); with
    ``improved``, the joint identification's physical polar, selected (the GA's three
    are then the report's baselines: their bounds hit are recorded, not warned about)."""
    started = time.time()
    cols, _ = store.load_drag_points(out)
    cl, mach, cd = cols["cl"], cols["mach"], cols["cd"]
    if cl.size < 15:
        raise InputError(f"fit-drag: only {cl.size} usable drag points; need at least 15")
    cl_range, m_range = (float(cl.min()), float(cl.max())), (float(mach.min()), float(mach.max()))
    polars, summary_fits, results = {}, {}, {}
    for form in ("ccdrdp", "ccdp"):
        proto = dragm.DragPolar(form, np.zeros(0), cl_range, m_range)
        design = dragm.ccdrdp_design(cl, mach) if form == "ccdrdp" else dragm.ccdp_design(cl, mach)
        fit = fitting.fit_linear(design, cd, proto.names, case.model("drag"), settings,
                                 progress, "drag")
        polar = dragm.DragPolar(form, fit.coef, cl_range, m_range)
        met = fitting.metrics(polar.cd(cl, mach) - cd, cd)
        polars[form] = {**polar.record(), **fit.record(), "metrics": met,
                        "bound_warnings": fit.bound_warnings}
        summary_fits[form] = {**met, "unit": "-", **_ga_summary(fit)}
        results[form] = fit.result
    lo, hi = case.model("drag").bounds_for(dragm.SCDP_NAMES)
    res = ga.minimize(dragm.ScdpObjective(cl, mach, cd), np.array(lo), np.array(hi),
                      settings, progress)
    polar = dragm.DragPolar("scdp", np.asarray(res.coef), cl_range, m_range)
    met = fitting.metrics(polar.cd(cl, mach) - cd, cd)
    polars["scdp"] = {**polar.record(), "solver": res.to_dict(dragm.SCDP_NAMES), "metrics": met,
                      "bound_warnings": fitting.pinned_warnings(dragm.SCDP_NAMES, res, "drag")}
    summary_fits["scdp"] = {**met, "unit": "-", **_ga_summary(None, res)}
    results["scdp"] = res
    # drag.model physical is the identification's (method improved); the paper method
    # has only Eq. 13's forms, and flies ccdrdp for it
    selected = "ccdrdp" if case.drag_model == "physical" else case.drag_model
    replaced = []  # never silently: a drag.model the predictions will not use is said
    if case.method == "improved":  # the identified polar flies; the GA's are baselines
        if case.drag_model != "physical":
            replaced = [f"drag.model {case.drag_model}: method improved flies the joint "
                        "identification's polar (drag.model: physical); Eq. 13's forms fly "
                        "in method: paper"]
        for rec in polars.values():
            rec["baseline_bounds_hit"] = rec.pop("bound_warnings")
            rec["bound_warnings"] = []
        ident = store.load_identification(out)
        polar = dragm.DragPolar.from_record(ident["polar"])
        polars["physical"] = {**ident["polar"], "solver": {"solver": ident["method"]},
                              "metrics": fitting.metrics(polar.cd(cl, mach) - cd, cd),
                              "bound_warnings": []}
        summary_fits["physical"] = {**polars["physical"]["metrics"], "unit": "-",
                                    "solver": ident["method"]}
        selected = "physical"
    record = {"stage": "fit-drag", "method": case.method, "selected": selected,
              "objective": "MSE of C_D", "polars": polars,
              "provenance": art.provenance(case.path, [out / "drag_points.parquet"], started)}
    fig = {"mach": mach, "cl": cl, "altitude_ft": cols["altitude_ft"], "cd_derived": cd}
    for form, rec in polars.items():
        fig[f"cd_{form}"] = dragm.DragPolar.from_record(rec).cd(cl, mach)
    if "cd_truth" in cols:
        fig["cd_truth"] = cols["cd_truth"]
        for form in polars:
            d = fig[f"cd_{form}"] - cols["cd_truth"]
            polars[form]["truth_rms_error"] = float(np.sqrt(np.mean(d**2)))
    art.write_json(out / "drag.json", record)
    art.write_parquet(out / "drag_fit.parquet", fig)
    _write_history(out, "drag", results)
    return {"stage": "fit-drag", "method": case.method, "selected": selected,
            "fits": summary_fits, "warnings": replaced + bound_warnings(*polars.values())}


# --- fit-fuel ----------------------------------------------------------------------------


def fuel_climb_intervals(case: Case, model: predict.ClimbModel, table,
                         design_fn=fuelm.climb_fuel_design) -> dict:
    """Interval-mean fuel flow of the climb table and the climb form's design there.

    Per weight, between consecutive levels: the quadrature nodes of the
    prediction, the APM's states at the table's mass (``mass_along_climb``
    interpolated) and its rates there, each node's time ``dh / (dh/dt)`` scaled
    so that the interval lasts as long as the table says. Intervals where the
    APM cannot climb are left out (listed in ``dropped``). ``design_fn`` has the
    signature of :func:`fuelm.climb_fuel_design` (other forms: bench/fuel_forms.py).
    """
    n_eng, f_to = case.engines.count, float(lbf_to_n(case.engines.rated_thrust_lbf))
    X, y, dt_all, meta, dropped = [], [], [], {"weight_kg": [], "altitude_ft": []}, []
    mass_all = mass_along_climb(case, table)
    for w in np.unique(table["weight_kg"]):
        sel = table["weight_kg"] == w
        h, t_min, fuel = table["altitude_ft"][sel], table["time_min"][sel], table["fuel_kg"][sel]
        nodes, wts, segs = predict.quadrature_nodes(h, predict.breaks_ft(model), model.step_ft)
        state = predict.flight_state(model.velocity, model.thrust, nodes,
                                     np.interp(nodes, h, mass_all[sel]))
        rate, _, _, thrust = predict.rates(state, 1.0, model.polar, model.wing_area_m2)
        dt_table = np.diff(t_min) * 60.0
        ok = np.bincount(segs, ~(rate > 0), minlength=h.size - 1) == 0
        safe = np.where(rate > 0, rate, np.nan)
        dt = ft_to_m(wts) / safe
        dt = dt * (dt_table / np.bincount(segs, dt, minlength=h.size - 1))[segs]
        design = design_fn(thrust, state.mach, ft_to_m(nodes), safe, n_eng, f_to)
        X.append(fuelm.interval_means(design, dt, segs, h.size)[ok])
        y.append((np.diff(fuel) / dt_table / n_eng)[ok])
        dt_all.append(dt_table[ok])
        meta["weight_kg"].append(np.full(int(ok.sum()), w))
        meta["altitude_ft"].append(0.5 * (h[:-1] + h[1:])[ok])
        dropped += [{"weight_kg": float(w), "altitude_ft": [float(h[i]), float(h[i + 1])],
                     "reason": "the APM cannot climb there (rate not positive)"}
                    for i in np.flatnonzero(~ok)]
    cat = np.concatenate
    return {"X": np.vstack(X), "y": cat(y), "dt_s": cat(dt_all),
            "weight_kg": cat(meta["weight_kg"]), "altitude_mid_ft": cat(meta["altitude_ft"]),
            "dropped": dropped}


def training_climb_fuel(case: Case, model: predict.ClimbModel) -> tuple[list[dict], list]:
    """The interval data of :func:`fuel_climb_intervals` for each ISA climb of
    ``data.training`` with fuel (``improved``: its extra tables), each on its own schedule,
    and the tables used. Climbs at an ISA deviation are left out: the fuel form has no
    temperature term, and a warm day's fuel flow at the same thrust differs."""
    if not case.uses("joint_identification"):
        return [], []
    parts, used = [], []
    for t in case.data.training:
        if t.phase != "climb" or t.isa_deviation_k:
            continue
        table = art.read_table(t.table, "climb")
        if "fuel_kg" not in table:
            continue
        on = dataclasses.replace(model, velocity=t.schedule, crossover_ft=float(
            m_to_ft(t.schedule.crossover_altitude_m)))
        parts.append(fuel_climb_intervals(case, on, table))
        used.append(t)
    return parts, used


def _merge_intervals(parts: list[dict]) -> dict:
    return {k: ([x for p in parts for x in p[k]] if k == "dropped" else
                np.vstack([p[k] for p in parts]) if k == "X" else
                np.concatenate([p[k] for p in parts])) for k in parts[0]}


def fuel_descent_intervals(case: Case, table) -> dict | None:
    """Interval-mean idle fuel flow of the descent table from its weights, or None
    when the table has no ``weight_kg`` or its weights do not change."""
    if "weight_kg" not in table or not np.ptp(table["weight_kg"]) > 0:
        return None
    h, t_min, w = table["altitude_ft"], table["time_min"], table["weight_kg"]
    crossover = float(m_to_ft(case.descent_schedule.crossover_altitude_m))
    nodes, wts, segs = predict.quadrature_nodes(h, [crossover, float(m_to_ft(isa.H_TROP))],
                                                case.step_ft)
    # Time weights within an interval from the table's rates (1/rod linear in h),
    # scaled to the interval's duration.
    inv = np.interp(nodes, h, 1.0 / table["rod_ft_min"]) if "rod_ft_min" in table else 1.0
    dt = wts * inv
    dt_table = np.diff(t_min) * 60.0
    dt = dt * (dt_table / np.bincount(segs, dt, minlength=h.size - 1))[segs]
    X = fuelm.interval_means(fuelm.descent_fuel_design(ft_to_m(nodes)), dt, segs, h.size)
    return {"X": X, "y": np.diff(w) / dt_table / case.engines.count, "dt_s": dt_table,
            "altitude_mid_ft": 0.5 * (h[:-1] + h[1:])}


def _fuel_part(fit: fitting.LinearFit, data: dict, n_eng: int, form: str, source: str,
               valid: dict) -> dict:
    ff_model = n_eng * (data["X"] @ fit.coef)
    ff_table = n_eng * data["y"]
    return {"form": form, "source": source, **fit.record(),
            "metrics": {**fitting.metrics(ff_model - ff_table, ff_table), "unit": "(kg/s)^2",
                        "of": "interval-mean fuel flow of all engines"},
            "valid": valid, "bound_warnings": fit.bound_warnings}


def fit_fuel_where_available(case: Case, out: Path, settings, progress=None) -> dict:
    """fit-fuel where the climb table has fuel; a case without is predicted without
    (what ``apm run`` and the fleet do, where ``apm fit-fuel`` itself exits 2)."""
    if "fuel_kg" not in art.read_table(case.data.climb, "climb"):
        # A fuel model fitted to an earlier table would be stale: the predictions
        # must not pick it up.
        for name in ("fuel.json", "fuel_residuals.parquet", "fuel_history.parquet"):
            (out / name).unlink(missing_ok=True)
        return {"stage": "fit-fuel", "method": case.method,
                "skipped": f"{case.data.climb}: no fuel_kg column",
                "warnings": [f"{case.data.climb}: no fuel_kg column: no fuel model; "
                             "predictions run without fuel"]}
    return fit_fuel(case, out, settings, progress)


@_stage("fit-fuel", uses_ga=True)
def fit_fuel(case: Case, out: Path, settings, progress=None) -> dict:
    """Fuel-flow model fitted to the climb table's fuel and the descent table's weights."""
    started = time.time()
    climb = art.read_table(case.data.climb, "climb")
    if "fuel_kg" not in climb:
        raise InputError(f"{case.data.climb}: no fuel_kg column; fit-fuel needs the fuel burnt "
                         "since the start of the climb at every row (fuel_kg or fuel_lb)")
    descent = art.read_table(case.data.descent, "descent")
    model = predict.ClimbModel.from_stage(case, out, with_fuel=False)
    n_eng = case.engines.count
    spec = case.model("fuel")
    data = fuel_climb_intervals(case, model, climb)
    extra, extra_tables = training_climb_fuel(case, model)  # the manual's other ISA climbs
    if extra:
        data = _merge_intervals([data, *extra])
    fit = fitting.fit_linear(data["X"], data["y"], fuelm.CLIMB_NAMES, spec, settings, progress,
                             "fuel", default_bounds=fuelm.DEFAULT_BOUNDS)
    h_m = ft_to_m(climb["altitude_ft"])
    record = {
        "stage": "fit-fuel", "model": "fuel", "method": case.method,
        "engine_count": n_eng,
        "takeoff_thrust_n": float(lbf_to_n(case.engines.rated_thrust_lbf)),
        "normalisation": fuelm.NORMALISATION,
        "fitted_to": "interval-mean fuel flow (fuel_{i+1} - fuel_i) / (t_{i+1} - t_i) of every "
                     "climb weight, against the time-weighted mean of the design along the "
                     "APM's path at the table's masses",
        "climb": _fuel_part(fit, data, n_eng, fuelm.CLIMB_FORM, fuelm.CLIMB_SOURCE,
                            {"altitude_ft": _rng(climb["altitude_ft"]),
                             "mach": _rng(model.velocity.tas_m_s(h_m, allow_extrapolation=True)
                                          / isa.speed_of_sound_m_s(h_m)),
                             "weight_kg": _rng(climb["weight_kg"])}),
        "descent": None, "dropped": data["dropped"],
    }
    if extra_tables:
        record["climb_tables"] = [str(case.data.climb)] + [str(t.table) for t in extra_tables]
    fits = {"fuel_climb": fit}
    dd = fuel_descent_intervals(case, descent)
    if dd is not None:
        dfit = fitting.fit_linear(dd["X"], dd["y"], fuelm.DESCENT_NAMES, spec, settings,
                                  progress, "fuel", default_bounds=fuelm.DEFAULT_BOUNDS)
        record["descent"] = _fuel_part(dfit, dd, n_eng, fuelm.DESCENT_FORM,
                                       fuelm.DESCENT_SOURCE,
                                       {"altitude_ft": _rng(descent["altitude_ft"])})
        fits["fuel_descent"] = dfit
    record["bound_warnings"] = [w for f in fits.values() for w in f.bound_warnings]
    record["provenance"] = art.provenance(
        case.path, [case.data.climb, case.data.descent, *(t.table for t in extra_tables),
                    out / "thrust.json", out / "drag.json", out / "velocity_climb.json"],
        started)
    art.write_json(out / "fuel.json", record)
    res = {"phase": np.zeros(data["y"].size), "weight_kg": data["weight_kg"],
           "altitude_mid_ft": data["altitude_mid_ft"], "fuel_flow_kg_s": n_eng * data["y"],
           "fuel_flow_model_kg_s": n_eng * (data["X"] @ fit.coef)}
    if dd is not None:
        k = dd["y"].size
        res = {"phase": np.concatenate([res["phase"], np.ones(k)]),
               "weight_kg": np.concatenate([res["weight_kg"], np.full(k, np.nan)]),
               "altitude_mid_ft": np.concatenate([res["altitude_mid_ft"], dd["altitude_mid_ft"]]),
               "fuel_flow_kg_s": np.concatenate([res["fuel_flow_kg_s"], n_eng * dd["y"]]),
               "fuel_flow_model_kg_s": np.concatenate([res["fuel_flow_model_kg_s"],
                                                       n_eng * (dd["X"] @ dfit.coef)])}
    art.write_parquet(out / "fuel_residuals.parquet", res,
                      {"phase": "0 climb, 1 descent", "stage": "fit-fuel"})
    _write_history(out, "fuel", {k: f.result for k, f in fits.items()})
    # bound warnings shown like every other fit stage's (the CLI and apm run collect them)
    summary = {"stage": "fit-fuel", "method": case.method, "fits": {},
               "warnings": bound_warnings(record)}
    for key, part in (("fuel_climb", record["climb"]), ("fuel_descent", record["descent"])):
        if part is not None:
            summary["fits"][key] = {**part["metrics"], **_ga_summary(fits[key])}
    if dd is None:
        summary["notes"] = [f"{case.data.descent}: no changing weight_kg, so no descent fuel "
                            "model; descent predictions will carry no fuel"]
    return summary


# --- predict-climb / predict-descent -----------------------------------------------------


@_stage("predict-climb")
def predict_climb(case: Case, out: Path, strict: bool = False, form: str | None = None,
                  write: bool = True) -> dict:
    """Time to climb for every initial weight of the climb table."""
    started = time.time()
    table = art.read_table(case.data.climb, "climb")
    model = predict.ClimbModel.from_stage(case, out, form)
    result = predict.predict_climb(case, model, table)
    record = bands.load(out) if bands.applies(case, model) else None
    band = None if record is None else bands.table_bands(case, model, table, record, result)
    if strict and result["failures"]:
        raise predict.PredictionError("; ".join(result["failures"]))
    summary = {"stage": "predict-climb", "method": case.method, "polar": model.polar.form,
               "errors": result["errors"], "failures": result["failures"],
               "convergence": result["convergence"], "mass_source": result["mass_source"],
               "notes": result["notes"],
               "extrapolations": limits.climb_table(model, result["used"]),
               "warnings": missing_column_warnings(case, "climb", table, case.data.climb)}
    if band is not None:
        summary["bands"] = band
    if write:
        inputs = [case.data.climb, out / "drag.json", out / "thrust.json",
                  *([out / "bands.json"] if band is not None else [])]
        if model.fuel is not None:
            inputs.append(out / "fuel.json")
        meta = {**summary, "provenance": art.provenance(case.path, inputs, started)}
        art.write_parquet(out / "climb_prediction.parquet", result["columns"], meta)
        art.write_json(out / "climb_errors.json", meta)
    return summary


@_stage("predict-descent", uses_ga=True)
def predict_descent(case: Case, out: Path, settings, strict: bool = False, progress=None,
                    form: str | None = None, write: bool = True) -> dict:
    """Time to descend, with a throttle schedule beta_t(h) fitted by the GA or fixed."""
    started = time.time()
    table = art.read_table(case.data.descent, "descent")
    model = predict.DescentModel.from_stage(case, out, table, form)
    if case.method == "improved":  # the joint identification's idle
        throttle, thr_record = store.load_idle_throttle(out)
        res = None
    else:
        throttle, thr_record, res = throttlem.fit_or_fix(case, model, table, settings, progress)
    result = predict.predict_descent(case, model, table, throttle)
    record = bands.load(out) if bands.applies(case, model) else None
    band = (None if record is None else
            bands.table_bands(case, model, table, record, result, throttle))
    if strict and result["failures"]:
        raise predict.PredictionError("; ".join(result["failures"]))
    summary = {"stage": "predict-descent", "method": case.method, "polar": model.polar.form,
               "throttle": thr_record, "errors": result["errors"],
               "failures": result["failures"], "convergence": result["convergence"],
               "mass_source": result["mass_source"], "notes": result["notes"],
               "extrapolations": limits.descent_table(model, result["used"], throttle, table),
               "warnings": bound_warnings(thr_record) + missing_column_warnings(
                   case, "descent", table, case.data.descent)}
    if band is not None:
        summary["bands"] = band
    if write:
        inputs = [case.data.descent, out / "drag.json", out / "thrust.json",
                  *([out / "bands.json"] if band is not None else [])]
        if model.fuel is not None:
            inputs.append(out / "fuel.json")
        meta = {**summary, "weight_kg": model.weight_kg,
                "provenance": art.provenance(case.path, inputs, started)}
        art.write_parquet(out / "descent_prediction.parquet", result["columns"], meta)
        art.write_json(out / "descent_errors.json", meta)
        if res is not None:
            _write_history(out, "throttle", {"throttle": res})
    return summary


__all__ = ["fit_thrust", "fit_altitude", "fit_velocity", "derive_drag", "fit_drag", "fit_fuel",
           "predict_climb", "predict_descent"]
