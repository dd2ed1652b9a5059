"""The case file: one YAML per aircraft, validated into frozen dataclasses.

Every problem is reported, one message each, naming the file and the key
path (``configs/x.yaml: aircraft.wing_area_m2: must be > 0, got -3``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, InputError
from .isa_deviation import MAX_DEVIATION_K
from .models.thrust_temperature import DEFAULT_CORNER_K, DEFAULT_LAPSE_PER_K
from .schedule import SpeedSchedule
from .yamlfile import load_yaml  # noqa: F401 - also read from here by scenarios, report

METHODS = ("paper", "improved")
SCALINGS = ("takeoff", "max_climb", "reference_point", "interpolated")
DRAG_MODELS = ("ccdrdp", "scdp", "ccdp")  # fit-drag's forms of the paper (Eqs. 13, 5, 8)
POLAR_CHOICES = (*DRAG_MODELS, "physical")  # drag.model: also the identification's polar
THROTTLES = ("fitted", "fixed")
TABLE2_ROWS = ("T", "C_D", "h_climb", "V_climb", "h_descent", "V_descent", "time_to_climb",
               "time_to_descent", "dhdt_climb", "dhdt_descent")
MODEL_NAMES = (
    "thrust",
    "altitude_climb",
    "altitude_descent",
    "velocity_climb",
    "velocity_descent",
    "drag",
    "throttle",
    "fuel",
)


@dataclass(frozen=True)
class Aircraft:
    """Airframe data (Table 1). Units in the names. The sweep and the thickness-to-chord
    ratio are optional for ``method: paper`` (improved's identified polar has a
    wave-drag term); no stage uses the MZFW except the plausibility check."""

    name: str
    wing_area_m2: float
    mtow_kg: float
    sweep_deg: float | None = None
    thickness_to_chord: float | None = None
    mzfw_kg: float | None = None
    # Keys left out and given WAVE_DEFAULTS (said in derive-drag's warnings).
    assumed: tuple[str, ...] = ()


# A typical transport wing (the bundled B737-400 and A320: 25 deg, t/c 0.129 and ~0.11):
# they place the wave drag's onset M_crit(C_L) only; its size, c_wave, is fitted.
WAVE_DEFAULTS = {"sweep_deg": 25.0, "thickness_to_chord": 0.11}


@dataclass(frozen=True)
class Engines:
    """The case's engines and how the reference-engine model scales to them.

    ``scaling`` combines (a) the sea-level ratio and (b) the ratio at the reference
    point: ``takeoff`` uses (a) of the take-off thrusts everywhere, ``max_climb`` (a) of
    the sea-level maximum climb thrusts (an engine with no take-off rating, BADA-type),
    ``reference_point`` uses (b) everywhere, ``interpolated`` goes linearly in altitude
    from (a) at sea level to (b) at the reference altitude, and stays at (b) above it.
    """

    name: str
    count: int
    takeoff_thrust_lbf: float | None
    reference_point_thrust_lbf: float
    reference_mach: float
    reference_altitude_ft: float
    scaling: str
    reference_name: str
    reference_takeoff_thrust_lbf: float
    rating_breaks_ft: tuple[float, ...] = ()
    # Climb rating at an ISA deviation (models/thrust_temperature.py, BADA 3's C_Tc4/C_Tc5).
    temperature_corner_k: float = DEFAULT_CORNER_K
    temperature_lapse_per_k: float = DEFAULT_LAPSE_PER_K
    # Sea-level maximum climb thrust per engine, compared with the reference engine's at
    # the climb schedule's sea-level Mach (``max_climb_mach``, from schedules.climb).
    max_climb_thrust_lbf: float | None = None
    max_climb_mach: float = 0.0

    @property
    def rated_thrust_lbf(self) -> float:
        """The engine's rated thrust per engine (the fuel model's normaliser): take-off,
        else sea-level maximum climb, else the reference point's."""
        return (self.takeoff_thrust_lbf or self.max_climb_thrust_lbf
                or self.reference_point_thrust_lbf)


PHASES = ("climb", "descent")


@dataclass(frozen=True)
class TrainingTable:
    """One extra table of ``data.training`` (used only by improved's joint identification):
    a climb or descent table in the format of ``data.climb`` / ``data.descent``, flown on
    ``schedule`` (the case's schedule of its phase unless the entry gives one)."""

    phase: str
    table: Path
    schedule: SpeedSchedule
    key: str  # "data.training[i]", for the messages
    isa_deviation_k: float = 0.0  # the day it was flown at (apm_cli/isa_deviation.py)


@dataclass(frozen=True)
class DataPaths:
    thrust: Path
    climb: Path
    descent: Path
    truth: Path | None
    training: tuple[TrainingTable, ...] = ()


@dataclass(frozen=True)
class ModelSpec:
    """Per-model overrides: coefficient bounds in normalised units.

    A coefficient that ends on a bound is always a warning recorded in the
    artefact, never a failure; ``on_bound`` is kept for old case files and
    accepts only ``warn``.
    """

    bounds: tuple[float, float] = (-1.0, 1.0)
    coefficient_bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    on_bound: str = "warn"
    degrees: tuple[int, int] | None = None  # thrust only: (Mach, altitude) polynomial degrees
    source: str = ""  # "<case file>: models.<name>", for the messages

    def bounds_for(self, names: list[str]) -> tuple[list[float], list[float]]:
        lo = [self.coefficient_bounds.get(n, self.bounds)[0] for n in names]
        hi = [self.coefficient_bounds.get(n, self.bounds)[1] for n in names]
        return lo, hi


@dataclass(frozen=True)
class Improvements:
    """What ``method: improved`` changes besides its joint identification (always on);
    each can be switched off to measure it (bench/ablation.py). What each does: the
    table of docs/method.md, "What `method: improved` changes, and why"."""

    exact_schedule: bool = True
    fuel_burn: bool = True
    thrust_rating_breaks: bool = True
    wide_bounds: bool = True
    fuel_model: bool = True


# Flags of ``improved:`` that the joint identification made inert, removed in issue 22
# (docs/method.md, "Removed flags"): an old case file that sets one loads with a warning.
REMOVED_FLAGS = ("crossover_altitude", "table_rates", "polar_altitude_degree",
                 "rate_weighted_polar", "derived_throttle", "throttle_hinge",
                 "joint_identification")
# What improved always does now; ``Case.uses`` answers True for them (method improved).
ALWAYS_ON = ("joint_identification",)


@dataclass(frozen=True)
class GAChoice:
    profile: Path
    seed: int | None


@dataclass(frozen=True)
class Case:
    """One validated case file."""

    path: Path
    case: str
    method: str
    aircraft: Aircraft
    engines: Engines
    data: DataPaths
    climb_schedule: SpeedSchedule
    descent_schedule: SpeedSchedule
    ga: GAChoice
    drag_model: str
    improvements: Improvements
    throttle: str
    throttle_fixed: float
    descent_weight_kg: float | None
    step_ft: float
    models: dict[str, ModelSpec]
    table2_factors: dict[str, float]
    sha256: str
    # ``identification:`` (identify.settings_for) and ``report.truth_limits``, validated.
    identification: dict = field(default_factory=dict)
    truth_limits: dict = field(default_factory=dict)
    notes: tuple[str, ...] = ()  # warnings of the loading (a removed flag), shown by the CLI

    def uses(self, improvement: str) -> bool:
        """Whether an improvement of the ``improved`` method is on for this case (the
        joint identification, ``ALWAYS_ON``, is whenever the method is improved)."""
        if improvement in ALWAYS_ON:
            return self.method == "improved"
        return self.method == "improved" and bool(getattr(self.improvements, improvement))

    def uses_table_rates(self, table, column: str = "roc_ft_min") -> bool:
        """Whether the rates come from the table's ``column`` (``roc_ft_min`` of a
        climb table, ``rod_ft_min`` of a descent table), not the altitude model."""
        return self.method == "improved" and column in table

    def model(self, name: str) -> ModelSpec:
        """The model's spec. The ``paper`` method (and ``improved`` without
        ``wide_bounds``) bounds every coefficient to [-1, 1], as the paper did: its
        published coefficients sit on +-1 (f9 = -1, b11 = c11 = +1)."""
        spec = self.models.get(name, ModelSpec())
        if self.uses("wide_bounds"):
            return spec
        return ModelSpec(degrees=spec.degrees)

    def ga_settings(self, profile=None, **overrides):
        """The GA profile (the case's, or ``profile``) with the case's seed and any
        overrides that are not None applied."""
        from .ga import load_profile

        settings = load_profile(self.ga.profile if profile is None else profile)
        if self.ga.seed is not None:
            settings = settings.replace(seed=self.ga.seed)
        changes = {k: v for k, v in overrides.items() if v is not None}
        return settings.replace(**changes) if changes else settings


_ABSENT = object()

# The coefficient names each model can have, over every form and method (the forms'
# `names` in apm_cli/models/*: Eq. 4 and its generalisation t<i><j>; Eqs. 14/17 and
# the crossover-aware c<i><j>/d<k><j>; Eqs. 16/19; Eqs. 13, 8, 5; the paper's
# throttle p0, p1). A bound on any other name would be silently ignored.
COEFFICIENT_NAMES = {
    "thrust": r"[ab][123]|t\d\d",
    "altitude_climb": r"[a-g]9|c\d\d|d\d\d",
    "altitude_descent": r"[a-d]11|c\d\d|d\d\d",
    "velocity_climb": r"[ab]10",
    "velocity_descent": r"[ab]12",
    "drag": r"[abc][4-8]|[abc]_(cd0|k1|k2|cdmin|k|clmin)",
    "throttle": r"p[01]",
}
CASE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


class _Reader:
    """Collects every problem of one file instead of stopping at the first."""

    def __init__(self, source: str):
        self.source = source
        self.problems: list[str] = []

    def problem(self, key: str, text: str) -> None:
        self.problems.append(f"{self.source}: {key}: {text}")

    def section(self, data: Any, key: str, allowed: set[str], required: set[str]) -> dict:
        if data is _ABSENT:  # a missing required section is reported once, by its parent
            return {}
        if data is None:
            data = {}
        if not isinstance(data, dict):
            self.problem(key or "(top level)", f"must be a mapping, got {type(data).__name__}")
            return {}
        prefix = f"{key}." if key else ""
        for k in data:
            if k not in allowed:
                self.problem(
                    f"{prefix}{k}", f"unknown key; allowed here: {', '.join(sorted(allowed))}"
                )
        for k in sorted(required - set(data)):
            self.problem(f"{prefix}{k}", "missing required key")
        return data

    def value(
        self,
        data: dict,
        key: str,
        path: str,
        kind: type | tuple,
        default: Any = None,
        check: Callable[[Any], str | None] | None = None,
    ) -> Any:
        if key not in data:
            return default
        v = raw = data[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        names = " or ".join(k.__name__ for k in kinds)
        if v is None:  # `~` or nothing after the colon: a template value left unfilled
            self.problem(path, f"must be {names}; it is empty (~): fill it in")
            return default
        if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
            self.problem(path, f"must be {names}, got {v!r} ({type(v).__name__})")
            return default
        if check is not None:
            msg = check(v)
            if msg:
                self.problem(path, f"{msg}, got {raw!r}")
                return default
        return v

    def getter(self, data: dict, section: str) -> Callable[..., Any]:
        """``value`` for the keys of ``section``: ``get(key, kind, default, check)``."""
        return lambda key, *args: self.value(data, key, f"{section}.{key}", *args)


def _positive(v):
    if isinstance(v, float) and not math.isfinite(v):
        return "must be a finite number"
    return None if v > 0 else "must be > 0"


def _non_negative(v):
    return None if v >= 0 else "must be >= 0"


def _between(lo, hi):
    return lambda v: None if lo <= v <= hi else f"must be between {lo} and {hi}"


def _one_of(options):
    return lambda v: None if v in options else f"must be one of {', '.join(options)}"


def _bounds_pair(r: _Reader, v: Any, path: str) -> tuple[float, float] | None:
    ok = (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    )
    if not ok:
        r.problem(path, f"must be a list [low, high] of two numbers, got {v!r}")
        return None
    if not v[0] < v[1]:
        r.problem(path, f"low must be < high, got {v!r}")
        return None
    return (float(v[0]), float(v[1]))


_SCHEDULE_RANGES = {"low_cas_kt": (80, 450), "transition_altitude_ft": (0, 20000),
                    "cas_kt": (80, 450), "mach": (0.1, 0.95)}


def _schedule(r: _Reader, data: Any, key: str) -> SpeedSchedule | None:
    d = r.section(data, key, set(_SCHEDULE_RANGES), set(_SCHEDULE_RANGES))
    vals = {k: r.value(d, k, f"{key}.{k}", float, None, _between(lo, hi))
            for k, (lo, hi) in _SCHEDULE_RANGES.items()}
    if any(v is None for v in vals.values()):
        return None
    return SpeedSchedule(**vals)


def _path(r: _Reader, d: dict, key: str, path: str, base: Path, required: bool) -> Path | None:
    v = r.value(d, key, path, str)
    if v is None:
        return None
    p = (base / v).resolve() if not Path(v).is_absolute() else Path(v)
    if path == "data.thrust" and not p.exists():  # a bundled reference engine, by name
        from .resources import bundled_table, table_names

        p = bundled_table(v) or p
        if not p.exists():
            r.problem(path, f"file not found: {p}; or name a bundled reference-engine "
                            f"table: {', '.join(table_names())}")
            return p
    if required and not p.exists():
        r.problem(path, f"file not found: {p}")
    return p


def _training(r: _Reader, entries: Any, base: Path, data: dict,
              schedules: dict) -> tuple[TrainingTable, ...]:
    """``data.training``: a list of ``{phase, table, schedule?, isa_deviation_k?}``, each
    table relative to
    the case file like the other data paths; every table at most once (a table listed
    twice would count twice in the fit)."""
    if entries is None:
        return ()
    if not isinstance(entries, list):
        r.problem("data.training", f"must be a list of {{phase, table, schedule}} entries, got "
                                   f"{type(entries).__name__}")
        return ()
    seen = {p: k for k, p in (("data.climb", data["climb"]), ("data.descent", data["descent"]))
            if p is not None}
    out = []
    for i, entry in enumerate(entries):
        key = f"data.training[{i}]"
        e = r.section(entry, key, {"phase", "table", "schedule", "isa_deviation_k"},
                      {"phase", "table"})
        dt = r.value(e, "isa_deviation_k", f"{key}.isa_deviation_k", float, 0.0,
                     _between(-MAX_DEVIATION_K, MAX_DEVIATION_K))
        phase = r.value(e, "phase", f"{key}.phase", str, None, _one_of(PHASES))
        path = _path(r, e, "table", f"{key}.table", base, True)
        if path is not None and path in seen:
            r.problem(f"{key}.table", f"{path} is already {seen[path]}; list each table once")
            path = None
        elif path is not None:
            seen[path] = key
        if "schedule" in e:
            schedule = _schedule(r, e["schedule"], f"{key}.schedule")
        else:
            schedule = schedules.get(phase)
        if phase is not None and path is not None and schedule is not None and dt is not None:
            out.append(TrainingTable(phase, path, schedule, key, dt))
    return tuple(out)


def _profile(r: _Reader, g: dict, base: Path) -> Path:
    """ga.profile: a file relative to the case, or a bundled profile by name."""
    from .resources import bundled_profile, profile_names, resolve_profile

    v = r.value(g, "profile", "ga.profile", str)
    if v is None:
        return bundled_profile("fast")
    p = resolve_profile(v, base)
    if not p.is_file():
        r.problem("ga.profile", f"file not found: {p}; or name a bundled profile: "
                  f"{', '.join(profile_names())}")
    return p


def load_case(path: str | Path) -> Case:
    """Load and validate a case file; raise :class:`ConfigError` listing every problem."""
    from .artefacts import sha256_file

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: not a regular file (a device or a pipe); give the path "
                         "of a case YAML file" if path.exists() and not path.is_dir() else
                         f"{path}: config file not found")
    raw = load_yaml(path, "config file")
    r = _Reader(str(path))
    base = path.resolve().parent
    top = r.section(
        raw,
        "",
        {"case", "method", "aircraft", "engines", "data", "schedules", "ga", "drag",
         "descent", "predict", "models", "report", "improved", "identification"},
        {"case", "aircraft", "engines", "data", "schedules"},
    )

    case_name = r.value(top, "case", "case", str, None,
                        lambda v: None if CASE_NAME.fullmatch(v) else
                        ("must be at most 64 characters: it names the build folder build/<case>/"
                         if len(v) > 64 and CASE_NAME.fullmatch(v[:64]) else
                         "must be a plain name (letters, digits, '.', '_', '-', starting with a "
                        "letter or digit): it names the build folder build/<case>/"))
    method = r.value(top, "method", "method", str, "improved", _one_of(METHODS))

    a = r.section(top.get("aircraft", _ABSENT), "aircraft",
                  {"name", "wing_area_m2", "sweep_deg", "thickness_to_chord", "mtow_kg",
                   "mzfw_kg"},
                  {"name", "wing_area_m2", "mtow_kg"})  # the others: see Aircraft
    get = r.getter(a, "aircraft")
    aircraft = dict(
        name=get("name", str),
        wing_area_m2=get("wing_area_m2", float, None, _positive),
        sweep_deg=get("sweep_deg", float, None, _between(0, 60)),
        thickness_to_chord=get("thickness_to_chord", float, None, _between(0.01, 0.3)),
        mtow_kg=get("mtow_kg", float, None, _positive),
        mzfw_kg=get("mzfw_kg", float, None, _positive),
    )

    e = r.section(top.get("engines", _ABSENT), "engines",
                  {"name", "count", "takeoff_thrust_lbf", "reference_point_thrust_lbf",
                   "reference_point", "scaling", "reference_engine", "rating_breaks_ft",
                   "temperature", "max_climb_thrust_lbf"},
                  {"name", "count", "reference_engine"})
    rp = r.section(e.get("reference_point"), "engines.reference_point",
                   {"mach", "altitude_ft"}, set())
    re_ = r.section(e.get("reference_engine", _ABSENT), "engines.reference_engine",
                    {"name", "takeoff_thrust_lbf"}, {"name", "takeoff_thrust_lbf"})
    get = r.getter(e, "engines")
    scaling = get("scaling", str, "takeoff", _one_of(SCALINGS))
    ref_thrust = get("reference_point_thrust_lbf", float, None, _positive)
    if scaling in ("reference_point", "interpolated") and ref_thrust is None \
            and "reference_point_thrust_lbf" not in e:
        r.problem("engines.reference_point_thrust_lbf",
                  f"required when engines.scaling is {scaling!r}")
    sea_level = {"takeoff": ("takeoff_thrust_lbf",), "max_climb": ("max_climb_thrust_lbf",),
                 "interpolated": ("takeoff_thrust_lbf", "max_climb_thrust_lbf")}.get(scaling, ())
    if sea_level and isinstance(top.get("engines"), dict) and not any(k in e for k in sea_level):
        r.problem(f"engines.{sea_level[0]}",
                  f"required when engines.scaling is {scaling!r}"
                  + ("; an engine with no take-off rating (BADA-type): give "
                     "max_climb_thrust_lbf and scaling: max_climb" if scaling == "takeoff"
                     else ""))
    breaks = e.get("rating_breaks_ft", [])
    if not (isinstance(breaks, list) and all(isinstance(b, int | float)
                                             and not isinstance(b, bool) and 0 < b < 60000
                                             for b in breaks) and breaks == sorted(breaks)):
        r.problem("engines.rating_breaks_ft",
                  f"must be an ascending list of altitudes in ft (0..60000), got {breaks!r}")
        breaks = []
    te = r.section(e.get("temperature"), "engines.temperature", {"corner_k", "lapse_per_k"},
                   set())
    get_t = r.getter(te, "engines.temperature")
    get_rp = r.getter(rp, "engines.reference_point")
    get_re = r.getter(re_, "engines.reference_engine")
    engines = dict(
        temperature_corner_k=get_t("corner_k", float, DEFAULT_CORNER_K, _between(-40.0, 60.0)),
        temperature_lapse_per_k=get_t("lapse_per_k", float, DEFAULT_LAPSE_PER_K,
                                      _between(0.0, 0.05)),
        rating_breaks_ft=tuple(float(b) for b in breaks),
        name=get("name", str),
        count=get("count", int, None, _between(1, 8)),
        takeoff_thrust_lbf=get("takeoff_thrust_lbf", float, None, _positive),
        max_climb_thrust_lbf=get("max_climb_thrust_lbf", float, None, _positive),
        reference_point_thrust_lbf=ref_thrust,
        reference_mach=get_rp("mach", float, 0.8, _between(0.0, 0.95)),
        reference_altitude_ft=get_rp("altitude_ft", float, 35000.0, _between(1000, 60000)),
        scaling=scaling,
        reference_name=get_re("name", str),
        reference_takeoff_thrust_lbf=get_re("takeoff_thrust_lbf", float, None, _positive),
    )

    d = r.section(top.get("data", _ABSENT), "data",
                  {"thrust", "climb", "descent", "truth", "training"},
                  {"thrust", "climb", "descent"})
    data = dict(
        thrust=_path(r, d, "thrust", "data.thrust", base, True),
        climb=_path(r, d, "climb", "data.climb", base, True),
        descent=_path(r, d, "descent", "data.descent", base, True),
        truth=_path(r, d, "truth", "data.truth", base, True),
    )

    s = r.section(top.get("schedules", _ABSENT), "schedules", {"climb", "descent"},
                  {"climb", "descent"})
    climb_schedule = _schedule(r, s.get("climb"), "schedules.climb") if "climb" in s else None
    descent_schedule = (
        _schedule(r, s.get("descent"), "schedules.descent") if "descent" in s else None
    )
    if climb_schedule is not None:  # where the sea-level climb thrusts are compared
        engines["max_climb_mach"] = float(climb_schedule.mach_number(0.0))
    data["training"] = _training(r, d.get("training"), base, data,
                                 {"climb": climb_schedule, "descent": descent_schedule})

    g = r.section(top.get("ga"), "ga", {"profile", "seed"}, set())
    profile = _profile(r, g, base)
    seed = r.value(g, "seed", "ga.seed", int, None, _non_negative)

    dr = r.section(top.get("drag"), "drag", {"model"}, set())
    drag_model = r.value(dr, "model", "drag.model", str, None, _one_of(POLAR_CHOICES))

    flags = {f: getattr(Improvements, f) for f in Improvements.__dataclass_fields__}
    im = r.section(top.get("improved"), "improved", set(flags) | set(REMOVED_FLAGS), set())
    improvements = {f: r.value(im, f, f"improved.{f}", bool, d) for f, d in flags.items()}
    notes = tuple(f"{path}: improved.{f}: removed, " + (
        "improved always runs it (method: paper is the method without it)"
        if f == "joint_identification" else "inert since improved always runs the joint "
        "identification") + "; this value is ignored, delete the line (docs/method.md, "
        "\"Removed flags\")" for f in REMOVED_FLAGS if f in im)
    if method == "improved":
        for key, value in WAVE_DEFAULTS.items():  # the physical polar's wave term, M_crit
            if isinstance(top.get("aircraft"), dict) and key not in a:
                aircraft[key] = value
                aircraft["assumed"] = (*aircraft.get("assumed", ()), key)

    if drag_model is None:  # the polar the identification makes, else Eq. 13
        drag_model = "physical" if method == "improved" else "ccdrdp"
    de = r.section(top.get("descent"), "descent", {"throttle", "throttle_fixed", "weight_kg"},
                   set())
    get = r.getter(de, "descent")
    descent_weight_kg = get("weight_kg", float, None, _positive)
    throttle = get("throttle", str, "fitted", _one_of(THROTTLES))
    throttle_fixed = get("throttle_fixed", float, 0.1, _between(0.0, 1.0))

    pr = r.section(top.get("predict"), "predict", {"step_ft"}, set())
    step_ft = r.value(pr, "step_ft", "predict.step_ft", float, 50.0, _between(1.0, 1000.0))

    rp_ = r.section(top.get("report"), "report", {"table2_factors", "truth_limits"}, set())
    truth_limits = _truth_limits(r, rp_.get("truth_limits"))
    identification = _identification(r, top.get("identification"))
    table2_factors = {}
    tf = r.section(rp_.get("table2_factors"), "report.table2_factors",
                   set(TABLE2_ROWS), set())
    for row in tf:
        if row in TABLE2_ROWS:
            val = r.value(tf, row, f"report.table2_factors.{row}", float, None, _positive)
            if val is not None:
                table2_factors[row] = val

    models: dict[str, ModelSpec] = {}
    m = r.section(top.get("models"), "models", set(MODEL_NAMES), set())
    for name, spec in m.items():
        if name not in MODEL_NAMES:
            continue
        allowed = {"bounds", "coefficient_bounds", "on_bound"} | (
            {"degrees"} if name == "thrust" else set())
        ms = r.section(spec, f"models.{name}", allowed, set())
        degrees = None
        if "degrees" in ms:
            dg = ms["degrees"]
            if (isinstance(dg, list) and len(dg) == 2
                    and all(isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 6
                            for x in dg)):
                degrees = (dg[0], dg[1])
            else:
                r.problem(f"models.{name}.degrees",
                          f"must be [mach_degree, altitude_degree], integers 1..6, got {dg!r}")
        on_bound = r.value(ms, "on_bound", f"models.{name}.on_bound", str, "warn",
                           lambda v: None if v == "warn" else
                           "must be warn (a coefficient on its bound is a warning, never "
                           "a failure)")
        bounds = (-1.0, 1.0)
        if "bounds" in ms:
            bounds = _bounds_pair(r, ms["bounds"], f"models.{name}.bounds") or bounds
        coef_bounds = {}
        cb = r.section(ms.get("coefficient_bounds"), f"models.{name}.coefficient_bounds",
                       set(cbr) if isinstance(cbr := ms.get("coefficient_bounds"), dict)
                       else set(), set())
        for coef, pair in cb.items():
            if not re.fullmatch(COEFFICIENT_NAMES[name], str(coef)):
                r.problem(f"models.{name}.coefficient_bounds.{coef}",
                          f"not a coefficient of any form of the {name} model (names matching "
                          f"{COEFFICIENT_NAMES[name]})")
                continue
            pb = _bounds_pair(r, pair, f"models.{name}.coefficient_bounds.{coef}")
            if pb:
                coef_bounds[str(coef)] = pb
        models[name] = ModelSpec(bounds=bounds, coefficient_bounds=coef_bounds,
                                 on_bound=on_bound, degrees=degrees,
                                 source=f"{path}: models.{name}")

    if aircraft["mtow_kg"] and aircraft["mzfw_kg"] and aircraft["mzfw_kg"] >= aircraft["mtow_kg"]:
        r.problem("aircraft.mzfw_kg",
                  f"must be < aircraft.mtow_kg ({aircraft['mtow_kg']:g}), "
                  f"got {aircraft['mzfw_kg']:g}")

    if r.problems:
        raise ConfigError(r.problems)
    return Case(
        path=path,
        case=case_name,
        method=method,
        aircraft=Aircraft(**aircraft),
        engines=Engines(**engines),
        data=DataPaths(**data),
        climb_schedule=climb_schedule,
        descent_schedule=descent_schedule,
        ga=GAChoice(profile=profile, seed=seed),
        drag_model=drag_model,
        improvements=Improvements(**improvements),
        throttle=throttle,
        throttle_fixed=throttle_fixed,
        descent_weight_kg=descent_weight_kg,
        step_ft=step_ft,
        models=models,
        table2_factors=table2_factors,
        sha256=sha256_file(path),
        identification=identification,
        truth_limits=truth_limits,
        notes=notes,
    )


TRUTH_QUANTITIES = ("cd_climb", "cd_descent", "thrust_climb", "thrust_descent", "idle_fraction")


def _truth_limits(r: _Reader, data: Any) -> dict:
    """``report.truth_limits``: ``{quantity: {rms_pct, max_pct}}`` for --check-truth."""
    out = {}
    tl = r.section(data, "report.truth_limits", set(TRUTH_QUANTITIES), set())
    for q, lim in tl.items():
        if q not in TRUTH_QUANTITIES:
            continue
        sec = r.section(lim, f"report.truth_limits.{q}", {"rms_pct", "max_pct"}, set())
        vals = {k: r.value(sec, k, f"report.truth_limits.{q}.{k}", float, None, _positive)
                for k in ("rms_pct", "max_pct") if k in sec}
        out[q] = {k: v for k, v in vals.items() if v is not None}
    return out


def _identification(r: _Reader, data: Any) -> dict:
    """``identification:``: the form, bounds and idle prior of the joint identification."""
    key = "identification"
    d = r.section(data, key, {"n_knots", "knots_ft", "mach_term", "correction_bounds",
                              "idle_max", "idle_fixed", "idle_prior", "technology_factor",
                              "polar_mach_degree", "relative_rate",
                              "idle_altitude_term", "correction_at_rating_breaks"}, set())
    out: dict[str, Any] = {}
    for name, kind, check in (("n_knots", int, _between(2, 12)),
                              ("mach_term", bool, None),
                              ("relative_rate", bool, None),
                              ("idle_altitude_term", bool, None),
                              ("correction_at_rating_breaks", bool, None),
                              ("idle_max", float, _between(0.0, 1.0)),
                              ("idle_fixed", float, _between(0.0, 1.0)),
                              ("technology_factor", float, _between(0.5, 1.2)),
                              ("polar_mach_degree", int, _between(0, 1))):
        v = r.value(d, name, f"{key}.{name}", kind, None, check)
        if v is not None:
            out[name] = v
    if "knots_ft" in d:
        k = d["knots_ft"]
        if (isinstance(k, list) and len(k) >= 2 and all(
                isinstance(x, int | float) and not isinstance(x, bool) for x in k)
                and k == sorted(k) and len(set(k)) == len(k)):
            out["knots_ft"] = tuple(float(x) for x in k)
        else:
            r.problem(f"{key}.knots_ft", f"must be an ascending list of at least two distinct "
                                         f"altitudes in ft, got {k!r}")
    if "correction_bounds" in d:
        pb = _bounds_pair(r, d["correction_bounds"], f"{key}.correction_bounds")
        if pb:
            out["correction_bounds"] = pb
    if "idle_prior" in d:
        pr = r.section(d["idle_prior"], f"{key}.idle_prior",
                       {"fraction", "sigma", "rate_sigma_ft_min", "source"},
                       {"fraction", "sigma", "source"})
        get = r.getter(pr, f"{key}.idle_prior")
        vals = {
            "fraction": get("fraction", float, None, _between(0.0, 1.0)),
            "sigma": get("sigma", float, None, _positive),
            "rate_sigma_ft_min": get("rate_sigma_ft_min", float, None, _positive),
            "source": get("source", str, ""),
        }
        if vals["fraction"] is not None and vals["sigma"] is not None:
            out["idle_prior"] = vals
    return out
