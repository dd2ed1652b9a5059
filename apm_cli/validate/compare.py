"""Recorded against predicted: the phases of a flight flown by the APM of a build.

Each climb and descent of the flight (:mod:`.flight`) is predicted from its start
state (the recorded time, altitude and mass at its first whole 1,000 ft level)
along the flight's own speed profile (the recorded Mach at every level,
linear in altitude between them: a piecewise-constant dM/dh, so the kinetic
energy gained between two levels is the recording's), at the phase's mean ISA
deviation when the file gives a temperature (ISA otherwise, said). The mass
along the path is the engine's (the fuel model's burn from the start mass
with ``improved.fuel_model``, else the start mass). Outputs, in
``<out>/validate/<flight stem>/``: ``<phase>.parquet`` (recorded against
predicted at each level) and ``validate.json`` (errors at every level, their
statistics over the predicted levels only, the top of climb, and openap's
fuel flow along the recorded path where the ``[peers]`` extra is installed).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .. import artefacts as art
from .. import atmosphere as isa
from .. import bands, limits, predict, scenarios
from .. import isa_deviation as dev
from ..errors import InputError
from ..units import ft_to_m, m_s_to_kt
from . import flight as fl
from .peers import openap_fuel

FOLDER = "validate"
BAND_COLUMNS = ("time_pred_p05_min", "time_pred_p95_min", "fuel_pred_p05_kg",
                "fuel_pred_p95_kg")


class RecordedProfile(predict.SampledSpeed):
    """The recorded Mach against pressure altitude (the engine's :class:`SampledSpeed`,
    linear between the levels), as a scenario's schedule: the crossover and transition
    sit on the first level, so the schedule adds no break inside the range."""

    @property
    def crossover_altitude_m(self) -> float:
        return float(ft_to_m(self.altitude_ft[0]))

    @property
    def transition_altitude_ft(self) -> float:
        return float(self.altitude_ft[0])


def predict_along(models, kind: str, levels_ft, mach, start_mass_kg: float,
                  isa_deviation_k: float, band_record: dict | None = None) -> dict:
    """THE call into the trajectory engine (one phase; levels in flight order, the
    recorded Mach there): columns in flight order, stops, extrapolations; with the
    build's ensemble (``bands.json``), the 90 % band columns as a scenario has them."""
    order = np.argsort(levels_ft)
    profile = RecordedProfile(altitude_ft=tuple(np.asarray(levels_ft, float)[order]),
                              mach=tuple(np.asarray(mach, float)[order]))
    sc = scenarios.Scenario(kind, kind, profile, float(isa_deviation_k),
                            tuple(map(float, levels_ft)), (float(start_mass_kg),), None, Path())
    res = scenarios.predict_scenario(models, sc)
    if band_record is not None:
        bands.scenario_bands(models, sc, res, band_record)
    cols, n = res["columns"], len(levels_ft)
    pad = {k: np.concatenate([v, np.full(n - v.size, np.nan)]) for k, v in cols.items()}
    return {"columns": pad, "stops": res["stops"], "extrapolations": res["extrapolations"]}


def _pct(pred, ref):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(ref > 0, 100.0 * (pred - ref) / ref, np.nan)


def _stats(pct) -> dict | None:
    """Over the predicted levels: the start level (the initial condition) is NaN here."""
    e = pct[np.isfinite(pct)]
    if not e.size:
        return None
    return {"n": int(e.size), "mape_pct": float(np.mean(np.abs(e))),
            "mean_pct": float(e.mean()), "min_pct": float(e.min()), "max_pct": float(e.max())}


def _fitted_ranges(case) -> dict:
    out = {}
    for kind, path in (("climb", case.data.climb), ("descent", case.data.descent)):
        h = art.read_table(path, kind)["altitude_ft"]
        out[kind] = (float(h.min()), float(h.max()))
    return out


def _phase(flight: fl.Flight, ph: fl.Phase, models, start_mass_kg,
           band_record: dict | None = None) -> tuple[dict, dict]:
    """One phase: recorded and predicted columns at its levels, and its summary entry."""
    t_s = fl.crossing_times_s(flight, ph)
    up = ph.kind == "climb"
    sel = slice(ph.start, ph.end + 1)
    mach_rec = fl.smoothed_at(flight, flight.mach(), t_s)
    mass = flight.mass_kg(start_mass_kg)
    m0 = float(fl.at_times(flight, mass, t_s[:1])[0])
    in_levels = (flight.t >= t_s[0]) & (flight.t <= t_s[-1])
    dT = float(np.mean(flight.isa_deviation_k()[in_levels])) if flight.atmosphere != fl.ISA else 0.0
    if abs(dT) > dev.MAX_DEVIATION_K:
        raise InputError(f"{flight.path}: {ph.name}: mean ISA deviation {dT:+.1f} K from "
                         f"{flight.atmosphere}; beyond +-{dev.MAX_DEVIATION_K:g} K: a wrong unit?")
    pred = predict_along(models, ph.kind, ph.levels_ft, mach_rec, m0, dT, band_record)
    p = pred["columns"]
    rate = (1.0 if up else -1.0) * fl.at_times(flight, flight.rate_ft_min(), t_s)
    rname = "roc" if up else "rod"
    first = np.arange(t_s.size) == 0
    cols = {"altitude_ft": ph.levels_ft, "time_s": t_s, "time_min": (t_s - t_s[0]) / 60.0,
            "time_pred_min": p["time_pred_min"]}
    cols["time_error_pct"] = np.where(first, np.nan, _pct(cols["time_pred_min"], cols["time_min"]))
    burnt = flight.fuel_burnt_kg()
    if burnt is not None:
        b = fl.at_times(flight, burnt, t_s)
        cols["fuel_kg"] = b - b[0]
    if "mass_kg" in flight.columns:
        mm = fl.at_times(flight, flight.columns["mass_kg"], t_s)
        cols["fuel_from_mass_kg"] = mm[0] - mm
    if "fuel_pred_kg" in p:
        cols["fuel_pred_kg"] = p["fuel_pred_kg"]
        if "fuel_kg" in cols:
            cols["fuel_error_pct"] = np.where(first, np.nan, _pct(p["fuel_pred_kg"],
                                                                    cols["fuel_kg"]))
    cols[f"{rname}_ft_min"] = rate
    cols[f"{rname}_pred_ft_min"] = p[f"{rname}_pred_ft_min"]
    cols["mass_kg"] = fl.at_times(flight, mass, t_s)
    cols["mass_pred_kg"] = p["mass_kg"]
    cols["mach"] = mach_rec
    cols["cas_kt"] = m_s_to_kt(isa.mach_to_cas(mach_rec, ft_to_m(ph.levels_ft)))
    cols["tas_pred_kt"] = p["tas_kt"]
    for name in BAND_COLUMNS:  # the prediction band, where the build has one
        if name in p:
            cols[name] = p[name]
    cols["initial_condition"] = first.astype(float)
    peer = openap_fuel(flight, sel, t_s, mass, dT)
    if isinstance(peer, np.ndarray):
        cols["fuel_openap_kg"] = peer
        if "fuel_kg" in cols:
            cols["fuel_openap_error_pct"] = np.where(first, np.nan, _pct(peer, cols["fuel_kg"]))
    entry = {
        "phase": ph.name, "kind": ph.kind, "file": f"{ph.name}.parquet",
        "samples": [int(ph.start), int(ph.end)],
        "levels_ft": [float(ph.levels_ft[0]), float(ph.levels_ft[-1])],
        "n_levels": int(ph.levels_ft.size),
        "start": {"time_s": float(t_s[0]), "altitude_ft": float(ph.levels_ft[0]),
                  "mass_kg": m0},
        "isa_deviation_k": dT,
        "mass_along_path": ("start mass less the fuel model's burn"
                            if models.fuel is not None and models.fuel_mass else
                            "constant (the start mass)"),
        "time": _stats(cols["time_error_pct"]),
        "fuel": _stats(cols["fuel_error_pct"]) if "fuel_error_pct" in cols else None,
        "levels": [{"altitude_ft": float(h), "time_min": float(cols["time_min"][i]),
                    "time_pred_min": _num(cols["time_pred_min"][i]),
                    "time_error_pct": _num(cols["time_error_pct"][i]),
                    "fuel_kg": _num(cols.get("fuel_kg", [np.nan] * t_s.size)[i]),
                    "fuel_pred_kg": _num(cols.get("fuel_pred_kg", [np.nan] * t_s.size)[i]),
                    "fuel_error_pct": _num(cols.get("fuel_error_pct", [np.nan] * t_s.size)[i]),
                    "fuel_openap_error_pct": _num(cols.get("fuel_openap_error_pct",
                                                           [np.nan] * t_s.size)[i])}
                   for i, h in enumerate(ph.levels_ft)],
        "stops": pred["stops"], "extrapolations": pred["extrapolations"],
        "openap": ({"fuel": _stats(cols["fuel_openap_error_pct"])}
                   if "fuel_openap_error_pct" in cols else {"skipped": peer}),
    }
    last = -1
    if up:
        entry["top_of_climb"] = {
            "altitude_ft": float(ph.levels_ft[last]),
            "time_min": float(cols["time_min"][last]),
            "time_pred_min": _num(cols["time_pred_min"][last]),
            "time_error_pct": _num(cols["time_error_pct"][last]),
            "fuel_kg": _num(cols.get("fuel_kg", [np.nan])[last]),
            "fuel_pred_kg": _num(cols.get("fuel_pred_kg", [np.nan])[last]),
            "fuel_error_pct": _num(cols.get("fuel_error_pct", [np.nan])[last]),
            "fuel_from_mass_kg": _num(cols.get("fuel_from_mass_kg", [np.nan])[last]),
        }
        if "fuel_openap_kg" in cols:
            entry["top_of_climb"]["fuel_openap_kg"] = float(cols["fuel_openap_kg"][last])
            entry["top_of_climb"]["fuel_openap_error_pct"] = _num(
                cols["fuel_openap_error_pct"][last])
    return cols, entry


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None


def run(case, out: Path, flight_path: Path, start_mass_kg: float | None = None,
        write: bool = True) -> dict:
    """Validate the build in ``out`` against one flight; write ``out/validate/<stem>/``."""
    started = time.time()
    out = Path(out)
    if start_mass_kg is not None and not (0 < start_mass_kg < 1e6):
        raise InputError(f"--start-mass-kg: must be a mass in kg, got {start_mass_kg:g}")
    flight = fl.read_flight(flight_path, start_mass_kg)
    found = fl.phases(flight, _fitted_ranges(case))
    models = {}
    results, skipped = [], []
    for ph in found:
        if ph.note:
            skipped.append(f"{ph.name}: {ph.note}")
            continue
        if ph.kind not in models:
            if ph.kind == "descent" and not (out / "descent_errors.json").is_file():
                skipped.append(f"{ph.name}: no descent APM in {out} (run apm predict-descent)")
                continue
            models[ph.kind] = scenarios.ApmModels.from_build(case, out, ph.kind)
        band = bands.load(out) if bands.applies(case, models[ph.kind]) else None
        results.append(_phase(flight, ph, models[ph.kind], start_mass_kg, band))
    climbs = [e for _, e in results if e["kind"] == "climb"]
    if not climbs:
        raise InputError(f"{flight.path}: no climb inside the APM's fitted altitude range "
                         f"({'; '.join(skipped)})")
    summary = {
        "stage": "validate", "method": case.method, "flight": str(flight.path),
        "speed_profile": f"recorded {flight.speed} against altitude (Mach linear between "
                         "the levels)",
        "atmosphere": flight.atmosphere,
        "fuel_reference": ("fuel_flow_kg_h integrated over time" if "fuel_flow_kg_h"
                           in flight.columns else "mass_kg decrease" if "mass_kg"
                           in flight.columns else None),
        "statistics": "over the predicted levels; the start level of each phase is the "
                      "initial condition and not counted",
        "top_of_climb": {k: climbs[0]["top_of_climb"][k]
                         for k in ("altitude_ft", "time_error_pct", "fuel_error_pct")},
        "phases": [e for _, e in results], "skipped": skipped,
        "warnings": [f"{e['phase']}: outside the fitted range: {limits.describe(x)}"
                     for e in (e for _, e in results) for x in e["extrapolations"]],
        "folder": str(out / FOLDER / flight.path.stem),
    }
    if write:
        folder = out / FOLDER / flight.path.stem
        prov = art.provenance(case.path, [flight.path, out / "drag.json", out / "thrust.json"],
                              started)
        for cols, entry in results:
            art.write_parquet(folder / entry["file"], cols, {"phase": entry["phase"],
                                                            "provenance": prov})
        art.write_json(folder / "validate.json", {**summary, "provenance": prov})
    return summary

