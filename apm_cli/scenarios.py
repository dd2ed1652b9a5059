"""Scenarios: climbs and descents at weights, schedules and temperatures the table lacks.

A scenario file (YAML) lists scenarios; each is predicted from the fitted APM
alone (thrust, polar, descent throttle) along its own speed schedule at its
own ISA deviation, from its start level, and compared with a reference table
(held-out truth) when it names one::

    scenarios:
      - name: climb-300-78
        phase: climb                  # climb | descent
        schedule: {low_cas_kt: 250, transition_altitude_ft: 10000, cas_kt: 300, mach: 0.78}
        isa_deviation_k: 0            # optional, default 0
        start: {altitude_ft: 10000, weights_kg: [40000, 45000]}   # mass at the start level
        levels_ft: {from: 10000, to: 35000, step: 1000}           # or a list
        reference: path/to/table.parquet   # optional, climb/descent table format

Paths are relative to the scenario file. Without ``start.weights_kg`` the
start masses come from the reference's start level (its weight less the fuel
burnt to that level where it has ``fuel_kg``; a descent table's ``weight_kg``
at its top level). A descent starts at its top level and runs down; a descent
reference of several weights (artefacts.descents) compares each start mass with its
own descent, and a start mass none of them has is an error. A climb
reference may be ragged (a heavy weight's rows stop lower): each weight is
predicted and compared up to its own top.

Both methods fly the scenario's schedule exactly (the paper's TAS model,
Eq. 16/19, is a fit of the table's one schedule and says nothing about
another). The mass along the path: with the fuel model (``improved``) the start
mass less its burn; with ``fuel_burn`` and a reference that tabulates it, the
reference's masses otherwise (as the table re-prediction uses the table's); else
the start mass. The integration is the table re-prediction's engine,
:func:`apm_cli.predict.fly` (a scenario that restates a table condition gives the
table's bits): time as a Gauss-Legendre quadrature over pressure altitude, cut at
every level, the crossover, the transition altitude, the tropopause and the thrust
rating breaks; at ISA + dT (:mod:`apm_cli.isa_deviation`) the pressure-altitude rate
is dh/dt T_ISA/T. Distance: still air, dx = V cos(gamma) dt. Outputs: one
committed set under ``<out>/scenarios/`` (:func:`run`).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import artefacts as art
from . import atmosphere as isa
from . import bands, limits, lineage, plausibility, predict, store
from . import isa_deviation as dev
from .config import load_yaml
from .errors import ConfigError, InputError
from .models import physical as phys
from .models import throttle as throttlem
from .models.thrust_temperature import thrust_temperature_factor
from .schedule import SpeedSchedule
from .units import ft_to_m, kt_to_m_s, m_s_to_ft_min, m_s_to_kt, m_to_ft

PHASES = ("climb", "descent")
SCENARIO_KEYS = {"name", "phase", "schedule", "isa_deviation_k", "start", "levels_ft",
                 "reference"}
SCHEDULE_KEYS = ("low_cas_kt", "transition_altitude_ft", "cas_kt", "mach")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
NAME_MAX = 64  # characters: <name>.parquet stays far below every file system's limit
LEVEL_MATCH_FT = 0.5  # a scenario level matches a reference level within this


@dataclass(frozen=True)
class Scenario:
    """One validated scenario. ``levels_ft`` in flight order (descent: top first)."""

    name: str
    phase: str
    schedule: SpeedSchedule
    isa_deviation_k: float
    levels_ft: tuple[float, ...]
    weights_kg: tuple[float, ...] | None
    reference: Path | None
    source: Path


class _Problems:
    """Every problem of a scenario file, each naming the file, the scenario and the key."""

    def __init__(self, path: Path):
        self.path = path
        self.lines: list[str] = []

    def add(self, scenario: str, key: str, text: str) -> None:
        where = f"scenario {scenario}: " if scenario else ""
        self.lines.append(f"{self.path}: {where}{key}: {text}")


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _levels(p: _Problems, who: str, raw, phase: str) -> list[float] | None:
    if isinstance(raw, dict):
        extra = set(raw) - {"from", "to", "step"}
        if extra:
            p.add(who, f"levels_ft.{sorted(extra)[0]}", "unknown key; allowed here: from, step, to")
            return None
        if not all(k in raw and _number(raw[k]) for k in ("from", "to", "step")):
            p.add(who, "levels_ft", f"needs numbers from, to and step, got {raw!r}")
            return None
        a, b, s = float(raw["from"]), float(raw["to"]), float(raw["step"])
        if s <= 0:
            p.add(who, "levels_ft.step", f"must be > 0, got {raw['step']!r}")
            return None
        n = int(math.floor(abs(b - a) / s + 1e-9))
        sign = 1.0 if b >= a else -1.0
        levels = [a + sign * s * i for i in range(n + 1)]
        if levels[-1] != b:
            levels.append(b)
    elif isinstance(raw, list) and all(_number(x) for x in raw):
        levels = [float(x) for x in raw]
    else:
        p.add(who, "levels_ft", f"must be {{from, to, step}} or a list of altitudes, got {raw!r}")
        return None
    if len(levels) < 2:
        p.add(who, "levels_ft", f"needs at least two levels, got {levels}")
        return None
    d = np.diff(levels)
    if not (np.all(d > 0) or np.all(d < 0)):
        p.add(who, "levels_ft", "must be strictly monotone (climb ascending, descent from the "
                                f"top down), got {levels}")
        return None
    want_up = phase == "climb"
    if phase in PHASES and bool(d[0] > 0) != want_up:
        p.add(who, "levels_ft", f"a {phase} runs {'up' if want_up else 'down'}: list the levels "
                                f"from the {'lowest' if want_up else 'top'}, got {levels}")
        return None
    lo, hi = min(levels), max(levels)
    if lo < 0 or hi > 45000:
        p.add(who, "levels_ft", f"must lie within 0..45,000 ft, got {lo:g}..{hi:g}")
        return None
    return levels


def _schedule(p: _Problems, who: str, raw) -> SpeedSchedule | None:
    if not isinstance(raw, dict):
        p.add(who, "schedule", f"must be a mapping {{{', '.join(SCHEDULE_KEYS)}}}, got {raw!r}")
        return None
    bad = False
    for k in raw:
        if k not in SCHEDULE_KEYS:
            p.add(who, f"schedule.{k}", f"unknown key; allowed here: {', '.join(SCHEDULE_KEYS)}")
            bad = True
    limits_ = {"low_cas_kt": (80, 450), "transition_altitude_ft": (0, 20000),
               "cas_kt": (80, 450), "mach": (0.1, 0.95)}
    for k, (lo, hi) in limits_.items():
        if k not in raw:
            p.add(who, f"schedule.{k}", "missing required key")
            bad = True
        elif not (_number(raw[k]) and lo <= raw[k] <= hi):
            p.add(who, f"schedule.{k}", f"must be a number between {lo} and {hi}, got {raw[k]!r}")
            bad = True
    if bad:
        return None
    s = SpeedSchedule(**{k: float(raw[k]) for k in SCHEDULE_KEYS})
    if s.low_cas_kt > s.cas_kt:
        p.add(who, "schedule.low_cas_kt", f"must be <= cas_kt ({s.cas_kt:g} kt), got "
                                          f"{s.low_cas_kt:g}")
        return None
    h_tr = ft_to_m(s.transition_altitude_ft)
    m_tr = float(isa.cas_to_mach(kt_to_m_s(s.cas_kt), h_tr))
    if s.mach <= m_tr:
        p.add(who, "schedule.mach",
              f"M{s.mach:g} is below the Mach of {s.cas_kt:g} KCAS at the transition altitude "
              f"{s.transition_altitude_ft:,.0f} ft (M{m_tr:.3f}), so the crossover would lie "
              f"below the transition; use a Mach above {m_tr:.3f} or a lower cas_kt")
        return None
    return s


def _one(p: _Problems, base: Path, i: int, raw, names: set) -> Scenario | None:
    if not isinstance(raw, dict):
        p.add(f"#{i + 1}", "(scenario)", f"must be a mapping, got {raw!r}")
        return None
    name = raw.get("name")
    who = name if isinstance(name, str) and _NAME.fullmatch(name) else f"#{i + 1}"
    n0 = len(p.lines)
    for k in raw:
        if k not in SCENARIO_KEYS:
            p.add(who, str(k), f"unknown key; allowed here: {', '.join(sorted(SCENARIO_KEYS))}")
    for k in ("name", "phase", "schedule", "levels_ft"):
        if k not in raw:
            p.add(who, k, "missing required key")
    if "name" in raw and not (isinstance(name, str) and _NAME.fullmatch(name)):
        p.add(who if isinstance(name, str) and _NAME.fullmatch(who) else f"#{i + 1}", "name",
              f"must be a file-name-safe word (letters, digits, . _ -), got {name!r}")
    elif len(name) > NAME_MAX:
        p.add(f"#{i + 1}", "name", f"must be a file-name-safe word of at most {NAME_MAX} "
                                   f"characters (a file name), got "
                                   f"{len(name)}: {name[:40]}...")
    elif name in names:
        p.add(who, "name", "used by an earlier scenario; names must be unique")
    phase = raw.get("phase")
    if "phase" in raw and phase not in PHASES:
        p.add(who, "phase", f"must be one of {', '.join(PHASES)}, got {phase!r}")
    schedule = _schedule(p, who, raw["schedule"]) if "schedule" in raw else None
    levels = _levels(p, who, raw["levels_ft"], phase) if "levels_ft" in raw else None
    dt = raw.get("isa_deviation_k", 0.0)
    if not (_number(dt) and abs(dt) <= dev.MAX_DEVIATION_K):
        p.add(who, "isa_deviation_k", f"must be a number within +-{dev.MAX_DEVIATION_K:g} K, "
                                      f"got {dt!r}")
    start = raw.get("start", {})
    weights = None
    if not isinstance(start, dict):
        p.add(who, "start", f"must be a mapping {{altitude_ft, weights_kg}}, got {start!r}")
        start = {}
    for k in start:
        if k not in ("altitude_ft", "weights_kg"):
            p.add(who, f"start.{k}", "unknown key; allowed here: altitude_ft, weights_kg")
    if "weights_kg" in start:
        w = start["weights_kg"]
        if not (isinstance(w, list) and w and all(_number(x) for x in w)):
            p.add(who, "start.weights_kg", f"must be a non-empty list of masses in kg, got {w!r}")
        elif any(x <= 0 for x in w):
            p.add(who, "start.weights_kg", f"every mass must be > 0 kg, got {w!r}")
        else:
            weights = tuple(float(x) for x in w)
    if "altitude_ft" in start:
        a = start["altitude_ft"]
        if not _number(a):
            p.add(who, "start.altitude_ft", f"must be a number, got {a!r}")
        elif levels is not None and abs(a - levels[0]) > LEVEL_MATCH_FT:
            p.add(who, "start.altitude_ft", f"must be the first level of levels_ft "
                                            f"({levels[0]:,.0f} ft), got {a!r}")
    ref = None
    if "reference" in raw:
        r = raw["reference"]
        if not isinstance(r, str) or not r:
            p.add(who, "reference", f"must be a path to a table, got {r!r}")
        else:
            ref = (base / r).resolve() if not Path(r).is_absolute() else Path(r)
            if not ref.is_file():
                p.add(who, "reference", f"file not found: {ref}")
                ref = None
    if weights is None and "reference" not in raw and "weights_kg" not in start:
        p.add(who, "start.weights_kg", "required when the scenario has no reference")
    if len(p.lines) > n0:
        return None
    names.add(name)
    return Scenario(name, phase, schedule, float(dt), tuple(levels), weights, ref, p.path)


def load_scenarios(path: str | Path) -> list[Scenario]:
    """Read and validate a scenario file; ConfigError lists every problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: scenario file not found")
    raw = load_yaml(path, "scenario file")  # size-capped, UTF-8, no aliases or duplicate keys
    p = _Problems(path)
    if not isinstance(raw, dict) or "scenarios" not in raw:
        raise InputError(f"{path}: scenarios: missing; the file must be a mapping with a list "
                         "under 'scenarios'")
    for k in raw:
        if k != "scenarios":
            p.add("", str(k), "unknown key; allowed here: scenarios")
    items = raw["scenarios"]
    if not isinstance(items, list) or not items:
        p.add("", "scenarios", f"must be a non-empty list of scenarios, got {items!r}")
        items = []
    names: set = set()
    out = [s for i, item in enumerate(items) if (s := _one(p, path.resolve().parent, i, item,
                                                         names))]
    if p.lines:
        raise ConfigError(p.lines)
    return out


# --- the reference table --------------------------------------------------------------


@dataclass
class Start:
    """Start masses and, per weight, the reference at the levels (or None)."""

    weights_kg: np.ndarray  # (W,) mass at the start level
    fuel_since_start_kg: np.ndarray | None  # (W, L) at the levels, flight order
    time_ref_min: np.ndarray | None  # (W, L) from the start level, flight order
    distance_ref_nm: np.ndarray | None  # (W, L)
    mass_levels_kg: np.ndarray | None = None  # (W, L) ascending: the reference's mass there
    reach: np.ndarray | None = None  # (W,) levels each weight's reference has (a ragged
    # climb table: a heavy weight's rows stop lower; it is predicted to its own top)


def _reference(sc: Scenario, h_asc: np.ndarray, tables: dict | None = None) -> Start:
    """Start masses and reference times/distances at the scenario's levels; ``tables``
    keeps each reference read once per scenario file."""
    def bad(key, text):
        raise InputError(f"{sc.source}: scenario {sc.name}: {key}: {text}")

    tables = {} if tables is None else tables
    key = (sc.reference, sc.phase)
    try:
        if key not in tables:
            tables[key] = art.read_table(sc.reference, sc.phase)
    except InputError as exc:
        bad("reference", str(exc))
    table = tables[key]
    if sc.phase == "climb":
        groups = [(float(w), table["weight_kg"] == w) for w in np.unique(table["weight_kg"])]
    else:  # one descent, or several told apart by weight (artefacts.descents)
        labels = art.descent_labels(table)
        groups = [(None, labels == i) for i in range(labels.max() + 1)]
    starts, fuel, times, dist, mass, reach = [], [], [], [], [], []
    for w, sel in groups:
        h = table["altitude_ft"][sel]
        idx = np.searchsorted(h, h_asc)
        idx = np.clip(idx, 0, h.size - 1)
        above = (h_asc > h.max() + LEVEL_MATCH_FT) if sc.phase == "climb" else h_asc < -1
        miss = (np.abs(h[idx] - h_asc) > LEVEL_MATCH_FT) & ~above
        reach.append(int((~above).sum()))
        if miss.any() or reach[-1] < 2:
            bad("levels_ft", f"{h_asc[miss][0]:,.0f} ft is not a level of the reference "
                             f"{sc.reference.name} ({h.min():,.0f}..{h.max():,.0f} ft)")
        rows = {k: np.where(above, np.nan, v[sel][idx]) for k, v in table.items()}
        if sc.phase == "climb":
            f = rows.get("fuel_kg")
            starts.append(w - (f[0] if f is not None else 0.0))
            fuel.append(None if f is None else f - f[0])
            mass.append(None if f is None else np.where(above, (w - f)[reach[-1] - 1], w - f))
            times.append(rows["time_min"] - rows["time_min"][0])
            d = rows.get("distance_nm")
            dist.append(None if d is None else d - d[0])
        else:
            m = rows.get("weight_kg")
            if m is None and sc.weights_kg is None:
                bad("start.weights_kg", "required: the descent reference has no weight_kg")
            starts.append(m[-1] if m is not None else np.nan)
            # Flight order (from the top): fuel burnt since the top, time from the top.
            fuel.append(None if m is None else (m[-1] - m)[::-1])
            mass.append(m)
            times.append((rows["time_min"][-1] - rows["time_min"])[::-1])
            dist.append(None)
    starts = np.array(starts)
    if sc.weights_kg is not None:
        keep = []
        for w in sc.weights_kg:
            # a reference of one descent serves every start mass; of several, its own
            k = (np.flatnonzero(np.abs(starts - w) <= 0.5)
                 if sc.phase == "climb" or len(groups) > 1 else [0])
            if not len(k):
                at = h_asc[0] if sc.phase == "climb" else h_asc[-1]
                bad("start.weights_kg", f"{w:,.1f} kg is not a start mass of the reference "
                                        f"{sc.reference.name} (its masses at {at:,.0f} ft: "
                                        f"{', '.join(f'{s:,.1f}' for s in starts)})")
            keep.append(int(k[0]))
        given = np.array(sc.weights_kg)
        fuel, times, dist, reach = ([x[k] for k in keep] for x in (fuel, times, dist, reach))
        # A start mass of the reference's (exactly): its masses; else the reference's burn.
        mass = [mass[k] if mass[k] is not None and starts[k] == g else
                None if fuel[i] is None else
                g - (fuel[i] if sc.phase == "climb" else fuel[i][::-1])
                for i, (k, g) in enumerate(zip(keep, given, strict=True))]
        starts = given
    def stack(xs):
        return None if any(x is None for x in xs) else np.array(xs)

    return Start(starts, stack(fuel), stack(times), stack(dist), stack(mass), np.array(reach))


# --- the models -----------------------------------------------------------------------


def throttle_from_record(record: dict):
    """The descent throttle schedule beta_t(h) of descent_errors.json."""
    kind = record["model"]
    if kind == "identified idle":  # improved.joint_identification (store.load_idle_throttle)
        return phys.IdleSchedule(tuple(map(float, record["altitude_ft"])),
                                 tuple(map(float, record["values"])))
    if kind == "fixed":
        return throttlem.ThrottleSchedule((float(record["beta_t"]), 0.0), 0.0)
    coef = record["coefficients"]
    if kind == "derived":
        names = list(coef)
        return throttlem.DerivedThrottle(
            tuple(float(coef[n]) for n in names), tuple(record["altitude_range_ft"]),
            float(record["crossover_ft"]), degree=sum(n.startswith("b") for n in names) - 1,
            hinge_degree=sum(n.startswith("c") for n in names),
            steps_ft=tuple(record.get("steps_ft", ())))
    return throttlem.ThrottleSchedule(tuple(float(coef[n]) for n in coef),
                                      float(record["crossover_ft"]))


@dataclass
class ApmModels:
    """The fitted parts of one build that a scenario uses."""

    thrust: object
    polar: object
    wing_area_m2: float
    step_ft: float
    uses_fuel_burn: bool
    climb_weights_kg: tuple[float, float]  # the masses the climb table flies at
    descent_weights_kg: tuple[float, float] | None  # the descent table's
    descent_altitudes_ft: tuple[float, float] | None
    throttle: object | None
    corner_k: float
    lapse_per_k: float
    fuel: object | None = None  # fuel.json's model (fuel burnt as an output)
    fuel_mass: bool = False  # and the mass along the path from it (improved.fuel_model)

    @classmethod
    def from_build(cls, case, out: Path, phase: str, form: str | None = None) -> ApmModels:
        throttle = desc_w = desc_h = None
        if phase == "descent":
            rec = store.read_artefact(out, "descent_errors.json", "predict-descent")
            throttle = throttle_from_record(rec["throttle"])
            dtab = art.read_table(case.data.descent, "descent")
            desc_h = (float(dtab["altitude_ft"].min()), float(dtab["altitude_ft"].max()))
            if "weight_kg" in dtab:
                desc_w = (float(dtab["weight_kg"].min()), float(dtab["weight_kg"].max()))
        ctab = art.read_table(case.data.climb, "climb")
        mass = ctab["weight_kg"] - (ctab["fuel_kg"] if case.uses("fuel_burn")
                                    and "fuel_kg" in ctab else 0.0)
        corner_k, lapse_per_k = store.load_temperature_law(case, out)
        return cls(
            thrust=store.load_thrust(case, out, phase), polar=store.load_polar(case, out, form),
            wing_area_m2=case.aircraft.wing_area_m2, step_ft=case.step_ft,
            uses_fuel_burn=case.uses("fuel_burn"),
            climb_weights_kg=(float(mass.min()), float(mass.max())), descent_weights_kg=desc_w,
            descent_altitudes_ft=desc_h, throttle=throttle,
            corner_k=corner_k, lapse_per_k=lapse_per_k,
            fuel=_fuel_for(store.load_fuel(out), phase),
            fuel_mass=predict.fuel_mass_from_model(case))


def _fuel_for(fuel, phase: str):
    """The fuel model if it covers the phase (a descent needs its idle part)."""
    if fuel is None or (phase == "descent" and not fuel.has_descent):
        return None
    return fuel


def leg(models: ApmModels, sc: Scenario, step_ft: float | None = None) -> predict.Leg:
    """The scenario as the engine's leg: its schedule at its ISA deviation, ascending."""
    return predict.Leg(
        sc.schedule, np.sort(np.asarray(sc.levels_ft, dtype=float)), tuple(breaks_ft(models, sc)),
        models.step_ft if step_ft is None else step_ft, sc.phase == "climb", models.throttle,
        sc.isa_deviation_k,
        thrust_temperature_factor(sc.isa_deviation_k, models.corner_k, models.lapse_per_k),
        extrapolate=True)


def breaks_ft(models: ApmModels, sc: Scenario) -> list[float]:
    """Where the rate may jump or kink: the scenario's crossover and transition altitude,
    the tropopause, the thrust rating breaks, and the fitted models' own kinks (the polar's
    altitude terms start at the *training* crossover; the descent throttle's hinge and
    steps), so that no quadrature interval straddles one."""
    cuts = {float(m_to_ft(sc.schedule.crossover_altitude_m)),
            float(sc.schedule.transition_altitude_ft), float(m_to_ft(isa.H_TROP)),
            *map(float, getattr(models.thrust, "breaks_ft", ()))}
    if getattr(models.polar, "altitude_degree", 0):
        cuts.add(float(models.polar.altitude_range_ft[0]))
    if sc.phase == "descent" and models.throttle is not None:
        cuts.add(float(getattr(models.throttle, "crossover_ft", 0.0)))
        cuts.update(map(float, getattr(models.throttle, "steps_ft", ())))
    return sorted(cuts)


def predict_scenario(models: ApmModels, sc: Scenario, start: Start | None = None,
                     step_ft: float | None = None) -> dict:
    """Columns (one row per weight and level, flight order), stops and extrapolations."""
    return predict_scenarios(models, [(sc, start)], step_ft)[0]


def predict_scenarios(models: ApmModels, items: list, step_ft: float | None = None
                      ) -> list[dict]:
    """:func:`predict_scenario` of (scenario, start) pairs of one phase."""
    legs, masses, starts = [], [], []
    for sc, start in items:
        if start is None:
            start = Start(np.asarray(sc.weights_kg, dtype=float), None, None, None)
        m_lv = start.weights_kg
        if models.uses_fuel_burn and start.mass_levels_kg is not None:
            m_lv = start.mass_levels_kg  # the reference's fuel burnt, as the table's
        legs.append(leg(models, sc, step_ft))
        masses.append(m_lv)
        starts.append(start)
    # One leg at a time: each is vectorised over its weights; stacking the legs into one
    # (rows, nodes) problem measured slower (bench/scenario_results.md: the arrays leave
    # the cache).
    flights = [predict.fly(models, lg, m, models.fuel, models.fuel_mass)
               for lg, m in zip(legs, masses, strict=True)]
    return [_scenario_columns(models, sc, start, lg, m_lv, fl) for (sc, _), start, lg, m_lv, fl
            in zip(items, starts, legs, masses, flights, strict=True)]


def _scenario_columns(models, sc, start, lg, m_lv, fl) -> dict:
    up = sc.phase == "climb"
    h_asc = lg.levels_ft
    t_asc, f_asc, d_asc = predict.integrals(fl)

    def flight_order(x):  # ascending (W, L) -> from the start level
        return x if up else x[:, ::-1]

    t_fl = t_asc if up else (t_asc[:, -1:] - t_asc)[:, ::-1]
    d_fl, f_fl = flight_order(d_asc), None if f_asc is None else flight_order(f_asc)
    # Stops: the first node (in flight order) where the rate is not positive.
    stops, keep = [], np.ones(t_fl.shape, dtype=bool)
    h_fl = np.asarray(sc.levels_ft, dtype=float)
    reach = np.full(t_fl.shape[0], h_fl.size) if start.reach is None else start.reach
    for i, w in enumerate(fl.start_kg):
        keep[i, reach[i]:] = False  # a ragged reference: each weight to its own top
        bad = np.flatnonzero(~(fl.pressure_rate_m_s[i] > 0))
        if not bad.size:
            continue
        k = bad[0] if up else bad[-1]
        seg = int(fl.segs[k])
        last = seg if up else h_asc.size - 1 - (seg + 1)  # last reachable level, flight order
        if last + 1 >= reach[i]:
            continue  # past its own top
        keep[i, last + 1:] = False
        what = ("cannot climb past" if up else "no descent at")
        stops.append(f"scenario {sc.name}, {w:,.0f} kg: {what} {fl.nodes[k]:,.0f} ft "
                     f"({'thrust below drag' if up else 'thrust at or above drag'}); "
                     f"stopped after {h_fl[last]:,.0f} ft")
    t_fl = np.where(keep, t_fl, np.nan)
    d_fl = np.where(keep, d_fl, np.nan)
    # States at the levels (ascending, then flight order).
    m_asc = np.broadcast_to(np.asarray(m_lv, dtype=float).reshape(len(fl.start_kg), -1),
                            t_asc.shape)
    if f_asc is not None and models.fuel_mass:
        m_asc = np.where(flight_order(keep), fl.start_kg[:, None] - f_asc, m_asc)
    st, rate_lv, cl, cd, thrust, beta = predict.at_levels(models, lg, m_asc)
    rate_g = rate_lv
    rate_lv = rate_lv * predict.dev.temperature_ratio(predict.ft_to_m(h_asc), sc.isa_deviation_k)
    W, L = t_fl.shape
    full = lambda x: flight_order(np.broadcast_to(np.asarray(x, dtype=float), (W, L)))  # noqa: E731
    rate_name = "roc" if up else "rod"
    cols = {
        "weight_kg": np.broadcast_to(fl.start_kg[:, None], (W, L)), "altitude_ft": full(h_asc),
        "time_pred_min": t_fl, "distance_pred_nm": d_fl,
        "tas_kt": full(m_s_to_kt(st.tas_m_s)),
        "cas_kt": full(m_s_to_kt(isa.mach_to_cas(st.mach, ft_to_m(h_asc)))),
        "mach": full(st.mach), f"{rate_name}_pred_ft_min": full(m_s_to_ft_min(rate_lv)),
        f"{rate_name}_geometric_ft_min": full(m_s_to_ft_min(rate_g)), "thrust_n": full(thrust),
        "drag_n": full(cd * st.q_pa * models.wing_area_m2), "cl": full(cl), "cd": full(cd),
        f"{sc.phase}_factor": full(st.factor), "mass_kg": full(m_asc), "throttle": full(beta),
    }
    if f_fl is not None:
        cols["fuel_pred_kg"] = np.where(keep, f_fl, np.nan)
        if start.fuel_since_start_kg is not None:
            fref = start.fuel_since_start_kg
            cols["fuel_kg"] = fref
            with np.errstate(divide="ignore", invalid="ignore"):
                cols["fuel_error_pct"] = np.where(fref > 0, 100.0 * (f_fl - fref) / fref,
                                                  np.nan)
    if start.time_ref_min is not None:
        ref = start.time_ref_min
        cols["time_min"] = ref
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["error_pct"] = np.where(ref > 0, 100.0 * (t_fl - ref) / ref, np.nan)
        if start.distance_ref_nm is not None:
            cols["distance_nm"] = start.distance_ref_nm
            with np.errstate(divide="ignore", invalid="ignore"):
                cols["distance_error_pct"] = np.where(
                    start.distance_ref_nm > 0,
                    100.0 * (d_fl - start.distance_ref_nm) / start.distance_ref_nm, np.nan)
    keep_flat = keep.ravel()
    columns = {k: np.asarray(v, dtype=float).ravel()[keep_flat] for k, v in cols.items()}
    used = predict.used_states(fl, [(st, np.where(flight_order(keep), cl, np.nan))])
    used["weight_kg"] = full(m_asc)[keep]
    return {"columns": columns, "stops": stops, "flight": fl, "keep": keep,
            "extrapolations": limits.extrapolations(_ranges(models, sc), used,
                                                    sc.isa_deviation_k)}


def _ranges(models: ApmModels, sc: Scenario):
    if sc.phase == "climb":
        return limits.model_ranges(models.thrust, models.polar, models.climb_weights_kg,
                                   "climb table", weight_quantity="mass")
    return limits.model_ranges(models.thrust, models.polar, models.descent_weights_kg,
                               "descent table", throttle_range_ft=models.descent_altitudes_ft,
                               weight_quantity="mass")


def time_stats(columns: dict) -> dict | None:
    """Time and distance errors over the predicted levels (the start level excluded:
    its time is zero by definition)."""
    if "error_pct" not in columns:
        return None
    e = columns["error_pct"]
    ok = np.isfinite(e) & (columns["time_min"] > 0)
    if not ok.any():
        return None
    out = {"n": int(ok.sum()), "mape_pct": float(np.mean(np.abs(e[ok]))),
           "min_pct": float(e[ok].min()), "max_pct": float(e[ok].max()),
           "distance_max_pct": None, "distance_mape_pct": None}
    if "distance_error_pct" in columns:
        de = columns["distance_error_pct"][ok]
        de = de[np.isfinite(de)]
        if de.size:
            out["distance_max_pct"] = float(np.max(np.abs(de)))
            out["distance_mape_pct"] = float(np.mean(np.abs(de)))
            out["distance_min_pct"] = float(de.min())
            out["distance_max_signed_pct"] = float(de.max())
    return out


# The build artefacts a scenario run flies: recorded in its manifest, so that the report
# shows only scenario outputs made from the build they sit in.
BUILD_INPUTS = {"climb": ("thrust.json", "drag.json", "fuel.json", "identification.json",
                          "bands.json"),
                "descent": ("thrust.json", "drag.json", "fuel.json", "identification.json",
                            "bands.json", "descent_errors.json")}
STAGE = "scenarios"


def run(case, out: Path, scenario_file: Path, phase: str, strict: bool = False,
        form: str | None = None, write: bool = True) -> dict:
    """Predict every scenario of ``phase`` in the file; write <out>/scenarios/.

    The phase's Parquet files and summary.json (both phases' entries) are committed
    together or not at all, with a manifest (``scenarios/.apm/scenarios.json``) that
    records the sha256 of the build artefacts flown (:func:`build_hashes`)."""
    started = time.time()
    scenarios = [s for s in load_scenarios(scenario_file) if s.phase == phase]
    if not scenarios:
        raise InputError(f"{scenario_file}: no {phase} scenarios (phase: {phase}); nothing "
                         f"to predict with apm predict-{phase}")
    for sc in scenarios:  # start masses this aircraft can have
        plausibility.check_start_masses(case, sc.weights_kg, f"{sc.source}: scenario {sc.name}")
    models = ApmModels.from_build(case, out, phase, form)
    results, warnings = [], []
    folder = Path(out) / "scenarios"
    tables: dict = {}
    items = [(sc, _reference(sc, np.sort(np.asarray(sc.levels_ft, dtype=float)), tables)
              if sc.reference is not None else None) for sc in scenarios]
    band_record = bands.load(out) if bands.applies(case, models) else None
    for (sc, start), res in zip(items, predict_scenarios(models, items), strict=True):
        band = (None if band_record is None else
                bands.scenario_bands(models, sc, res, band_record))
        for x in res["extrapolations"]:
            warnings.append(f"scenario {sc.name}: outside the fitted range: {limits.describe(x)}")
        entry = {"scenario": sc.name, "phase": sc.phase, "method": case.method,
                 "polar": models.polar.form, "isa_deviation_k": sc.isa_deviation_k,
                 "schedule": {k: getattr(sc.schedule, k) for k in SCHEDULE_KEYS},
                 "levels_ft": [sc.levels_ft[0], sc.levels_ft[-1]], "n_levels": len(sc.levels_ft),
                 "weights_kg": [float(w) for w in np.unique(res["columns"]["weight_kg"])],
                 "reference": str(sc.reference) if sc.reference else None,
                 "mass_along_path": ("start mass less the fuel model's burn"
                                     if models.fuel is not None and models.fuel_mass else
                                     "start mass less the reference's fuel burnt"
                                     if models.uses_fuel_burn and start is not None
                                     and start.fuel_since_start_kg is not None
                                     else "constant (the start mass)"),
                 "stats": time_stats(res["columns"]), "stops": res["stops"],
                 "extrapolations": res["extrapolations"], "file": f"{sc.name}.parquet",
                 "csv": f"{sc.name}.csv", "last_level": last_level(res["columns"])}
        if band is not None:
            entry["bands"] = band
        results.append((entry, res["columns"]))
    if strict and warnings:
        raise InputError(f"--strict: {len(warnings)} extrapolation(s); first: {warnings[0]}")
    summary = {"stage": f"predict-{phase}", "mode": "scenarios", "method": case.method,
               "scenario_file": str(scenario_file), "scenarios": [e for e, _ in results],
               "warnings": warnings, "failures": [s for e, _ in results for s in e["stops"]]}
    if strict and summary["failures"]:
        raise predict.PredictionError("; ".join(summary["failures"]))
    if write:
        prov = art.provenance(case.path, [scenario_file, Path(out) / "drag.json",
                                          Path(out) / "thrust.json"], started)
        old, build = _other_phase(folder, phase)
        build[phase] = build_hashes(out, phase)
        record = {"lineage": lineage.fingerprint(case), "build": build}
        with art.stage_outputs(folder, STAGE, record):
            for entry, cols in results:
                art.write_parquet(folder / entry["file"], cols, {**entry, "provenance": prov})
                art.write_bytes(folder / entry["csv"], csv_text(cols))
            for e in old:  # the other phase's files, unchanged, in the same set
                for name in (e["file"], e.get("csv")):
                    if name and (folder / name).is_file():
                        art.write_bytes(folder / name, (folder / name).read_bytes())
            art.write_json(folder / "summary.json",
                           {"method": summary["method"],
                            "scenario_file": summary["scenario_file"],
                            "scenarios": old + summary["scenarios"], "provenance": prov})
    return summary


def last_level(columns: dict) -> list[dict]:
    """Per weight, the last level reached: time [min], fuel [kg] (with a fuel model)
    and still-air distance [NM] from the start level."""
    out = []
    for w in np.unique(columns["weight_kg"]):
        sel = np.flatnonzero(columns["weight_kg"] == w)
        i = sel[-1]  # rows in flight order: the last one reached
        row = {"weight_kg": float(w), "altitude_ft": float(columns["altitude_ft"][i]),
               "time_pred_min": float(columns["time_pred_min"][i]),
               "distance_pred_nm": float(columns["distance_pred_nm"][i])}
        if "fuel_pred_kg" in columns:
            row["fuel_pred_kg"] = float(columns["fuel_pred_kg"][i])
        out.append(row)
    return out


def csv_text(columns: dict) -> bytes:
    """The scenario's columns as CSV (the Parquet file's columns, full precision)."""
    names = list(columns)
    lines = [",".join(names)]
    for row in zip(*(columns[n] for n in names), strict=True):
        lines.append(",".join("" if not np.isfinite(v) else repr(float(v)) for v in row))
    return ("\n".join(lines) + "\n").encode("ascii")


def build_hashes(out: Path, phase: str) -> dict:
    """sha256 of the build artefacts a scenario run of ``phase`` flies (those that exist)."""
    return {n: art.sha256_file(Path(out) / n) for n in BUILD_INPUTS[phase]
            if (Path(out) / n).is_file()}


def _other_phase(folder: Path, phase: str) -> tuple[list[dict], dict]:
    """The other phase's entries of the committed summary, if it and its files are intact
    and from this build, and the build hashes recorded for them."""
    try:
        saved, build = committed_summary(folder.parent, with_build=True)
    except (InputError, OSError):
        return [], {}
    other = [e for e in saved["scenarios"] if e.get("phase") != phase]
    return other, {k: v for k, v in build.items() if k != phase and other}


def committed_summary(out: Path, with_build: bool = False):
    """``<out>/scenarios/summary.json`` after checking that it, and each scenario file it
    lists, is the set the last scenario run committed (its manifest's sha256) from the
    build artefacts now in ``out``; InputError saying what does not match."""
    folder = Path(out) / "scenarios"
    art.recover(folder)
    path = folder / "summary.json"
    if not path.is_file():
        raise InputError(f"{path}: no scenario results")
    manifest = art.read_manifest(folder, STAGE)
    if manifest is None:
        raise InputError(f"{path}: not listed in a scenario manifest ({folder / art.MANIFEST_DIR}"
                         f"/{STAGE}.json): written by hand, by an older apm, or copied in")
    files = manifest.get("files")
    summary = art.read_json(path)
    names = ["summary.json"] + [e.get("file") for e in summary.get("scenarios", [])
                                if isinstance(e, dict)]
    for name in names:
        if not isinstance(files, dict) or not isinstance(name, str) or name not in files:
            raise InputError(f"{folder}: {name} is not in the scenario manifest")
        if art.sha256_file(folder / name) != files[name]:
            raise InputError(f"{folder / name}: differs from the file the scenario run wrote "
                             "(edited, or copied from another build)")
    build = manifest.get("build") if isinstance(manifest.get("build"), dict) else {}
    for phase in sorted({e.get("phase") for e in summary.get("scenarios", [])}):
        now, then = build_hashes(out, phase), build.get(phase)
        stale = (sorted(n for n in set(now) | set(then) if now.get(n) != then.get(n))
                 if isinstance(then, dict) else ["none recorded"])
        if stale:
            raise InputError(f"{folder}: {phase} scenarios made from other build artefacts than "
                             f"those in {out} ({', '.join(stale)}); rerun apm predict-{phase} "
                             "--scenario")
    return (summary, build) if with_build else summary
