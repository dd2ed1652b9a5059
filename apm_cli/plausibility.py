"""Checks of the input tables against the case: values that parse but cannot be right.

:func:`apm_cli.artefacts.read_table` checks a table on its own (columns, units,
numbers, order). This module checks it against the case file, before a stage
fits anything: enough rows for the models, weights an aircraft of this case can
have, altitudes in feet (the table's speeds and rates agree with the case's
schedule and with its own altitudes and times), thrust of the reference engine's
order. Each problem is one ``InputError`` naming the file, the column and the
row (by its key values: the table is sorted when read) and what would be right.
"""

from __future__ import annotations

import numpy as np

from . import artefacts as art
from .atmosphere import G0
from .config import Case
from .errors import InputError
from .isa_deviation import schedule_tas_m_s
from .units import FT_M, ft_to_m, m_s_to_kt
from .units import LB_KG as KG_PER_LB
from .units import LBF_N as N_PER_LBF

# No transport aircraft's operating empty mass is below half its zero-fuel mass
# (B737-400: 0.63, A320: 0.67); a lighter weight is a unit or typing error.
MIN_WEIGHT_FRACTION_OF_MZFW = 0.5
# Without an MZFW in the case: a floor well below any transport's empty weight (about
# half of MTOW), so only a wrong unit or a typo trips it.
MIN_WEIGHT_FRACTION_OF_MTOW = 0.35
# A thrust table of the reference engine stays below its take-off thrust (the
# bundled JT9D table: 0.97 of it); 1.5 x leaves room for other ratings.
MAX_THRUST_FRACTION_OF_TAKEOFF = 1.5
# Largest Mach number of a subsonic transport's engine table.
MAX_MACH = 1.2
# Median |TAS(table) / TAS(schedule at the table's altitude) - 1| (bundled tables:
# 0.000; altitudes in metres read as feet: 0.22 .. 0.31).
MAX_TAS_DEVIATION = 0.10
# Median of (dh/dt from the altitudes and times) / (the table's rate column)
# (bundled tables: 1.000; metres read as feet: 0.305).
RATE_RATIO_RANGE = (0.6, 1.6)
# Median TAS deviation above which a table is accepted with a warning (bundled tables:
# 0.000; a schedule 7 % off the table's: MAPE 0.27 % instead of 0.02 %).
WARN_TAS_DEVIATION = 0.02
MIN_ROWS_PER_WEIGHT = 5  # climb: altitudes per initial weight
MIN_WEIGHTS = 2  # climb: the models have weight terms
MIN_DESCENT_ROWS = 8
MIN_WEIGHT_STEP_KG = 1.0  # climb: two initial weights closer than this are one weight


# --- the case's own values --------------------------------------------------------------
# Each range holds every transport aircraft with a wide margin; a value outside is a
# wrong unit or a typo, and the message names the unit the value probably is in.
MTOW_KG = (5_000.0, 700_000.0)  # ATR 42: 18.6 t .. A380: 575 t
WING_LOADING_KG_M2 = (150.0, 1_000.0)  # MTOW / wing area; ATR 72: 377, A320: 629, A380: 680
THRUST_TO_WEIGHT = (0.12, 0.6)  # total take-off thrust / MTOW weight: refused outside
# Below this a transport's take-off rating is unusual (A340-300: 0.22, A320: 0.31): accepted
# with a warning (one engine too few, or a maximum-climb figure given as the take-off one).
WARN_THRUST_TO_WEIGHT = 0.18
ENGINE_THRUST_LBF = (2_000.0, 150_000.0)  # per engine, take-off; GE90-115B: 115,300
REFERENCE_POINT_FRACTION = (0.05, 1.0)  # reference-point thrust / take-off thrust
MAX_NORMALISED_BOUND = 1_000.0  # models.*.bounds are in normalised units ([-1, 1] the paper's)
SQFT_PER_M2 = 1 / FT_M**2
# A mass given in another unit, for the messages: (unit, to kg, "kg").
_KG_UNITS = [("lb", lambda v: v * KG_PER_LB, "kg"), ("t", lambda v: v * 1000, "kg")]


def _unit_hint(value: float, ok, candidates) -> str:
    """``" (in <unit>? that is <converted>)"`` for the first candidate unit that puts
    ``value`` in range (``ok``), else ""."""
    for unit, convert, shown in candidates:
        if ok(convert(value)):
            return f"; is it in {unit}? {value:.6g} {unit} = {convert(value):.6g} {shown}"
    return ""


def check_case(case: Case) -> list[str]:
    """Values of the case that pass its own checks ("> 0") but no transport aircraft has:
    each an ``InputError`` naming the key, the range and, when one fits, the unit the
    value is probably in. Returns the warnings (unusual, accepted)."""
    a, e, where = case.aircraft, case.engines, case.path

    def refuse(key, text, hint=""):
        raise InputError(f"{where}: {key}: {text}{hint}")

    lo, hi = MTOW_KG
    if not lo <= a.mtow_kg <= hi:
        refuse("aircraft.mtow_kg", f"{a.mtow_kg:.6g} kg is outside {lo:g} .. {hi:g} kg (a "
               "transport's maximum take-off mass)", _unit_hint(a.mtow_kg, lambda v: lo <= v <= hi,
                                                                _KG_UNITS))
    if a.mzfw_kg is not None and not 0.4 * a.mtow_kg <= a.mzfw_kg <= a.mtow_kg:
        refuse("aircraft.mzfw_kg", f"{a.mzfw_kg:.6g} kg is outside 0.4 .. 1 x aircraft.mtow_kg "
               f"({a.mtow_kg:.6g} kg)")
    lo, hi = WING_LOADING_KG_M2
    loading = a.mtow_kg / a.wing_area_m2
    if not lo <= loading <= hi:
        refuse("aircraft.wing_area_m2", f"{a.wing_area_m2:.6g} m^2 gives a wing loading "
               f"(aircraft.mtow_kg / wing area) of {loading:.3g} kg/m^2, outside a transport's "
               f"{lo:g} .. {hi:g}", _unit_hint(a.wing_area_m2,
                                              lambda v: lo <= a.mtow_kg / v <= hi,
                                              [("ft^2", lambda v: v / SQFT_PER_M2, "m^2")])
               or ("; or is aircraft.mtow_kg in lb?"
                   if lo <= a.mtow_kg * KG_PER_LB / a.wing_area_m2 <= hi else ""))
    lbf_units = [("kN", lambda v: v * 1000 / N_PER_LBF, "lbf"),
                 ("N", lambda v: v / N_PER_LBF, "lbf")]
    lo, hi = ENGINE_THRUST_LBF
    if not lo <= e.reference_takeoff_thrust_lbf <= hi:
        refuse("engines.reference_engine.takeoff_thrust_lbf",
               f"{e.reference_takeoff_thrust_lbf:.6g} lbf is outside {lo:g} .. {hi:g} lbf (one "
               "engine's take-off thrust)", _unit_hint(e.reference_takeoff_thrust_lbf,
                                                       lambda v: lo <= v <= hi, lbf_units))
    warnings: list[str] = []
    if e.takeoff_thrust_lbf is not None:
        warnings += _thrust_to_weight(e, a, refuse, lbf_units)
    if e.reference_point_thrust_lbf is not None and e.takeoff_thrust_lbf is not None:
        f = e.reference_point_thrust_lbf / e.takeoff_thrust_lbf
        lo, hi = REFERENCE_POINT_FRACTION
        if not lo <= f <= hi:
            refuse("engines.reference_point_thrust_lbf",
                   f"{e.reference_point_thrust_lbf:.6g} lbf is {f:.3g} x "
                   f"engines.takeoff_thrust_lbf, outside {lo:g} .. {hi:g} (thrust at altitude is "
                   "a fraction of the take-off thrust)")
    if case.descent_weight_kg is not None:
        lo, hi, floor, fraction = _weight_range(case)
        if not lo <= case.descent_weight_kg <= hi:
            refuse("descent.weight_kg", f"{case.descent_weight_kg:.6g} kg is outside what a "
                   f"{a.name} can weigh ({lo:.6g} kg = {fraction:g} x {floor} .. {hi:.6g} kg)",
                   _unit_hint(case.descent_weight_kg, lambda v: lo <= v <= hi, _KG_UNITS))
    breaks = e.rating_breaks_ft
    twice = next((b for i, b in enumerate(breaks) if b in breaks[:i]), None)
    if twice is not None:
        refuse("engines.rating_breaks_ft", f"{twice:g} ft is listed twice; list each rating "
               "break once")
    for name, spec in sorted(case.models.items()):
        pairs = [("bounds", spec.bounds)] + [(f"coefficient_bounds.{k}", v) for k, v in
                                             sorted(spec.coefficient_bounds.items())]
        for key, (low, high) in pairs:
            if max(abs(low), abs(high)) > MAX_NORMALISED_BOUND:
                refuse(f"models.{name}.{key}", f"[{low:.6g}, {high:.6g}] is beyond +-"
                       f"{MAX_NORMALISED_BOUND:g}; bounds are in normalised units ([-1, 1] is "
                       "the paper's, a few units is wide)")
    return warnings


def _thrust_to_weight(e, a, refuse, lbf_units) -> list[str]:
    """Take-off thrust against the weight at MTOW: refused outside ``THRUST_TO_WEIGHT``
    (a unit or the engine count), a warning below ``WARN_THRUST_TO_WEIGHT``."""
    lo, hi = THRUST_TO_WEIGHT

    def ratio(thrust_lbf, count=e.count):
        return count * thrust_lbf * N_PER_LBF / (a.mtow_kg * G0)

    r = ratio(e.takeoff_thrust_lbf)
    fits = [n for n in range(1, 9) if WARN_THRUST_TO_WEIGHT <= ratio(e.takeoff_thrust_lbf, n)
            <= hi]
    count_hint = f"; is engines.count right ({fits[0]} would fit)?" if fits else ""
    text = (f"{e.count} x {e.takeoff_thrust_lbf:.6g} lbf is {r:.3g} x the weight at "
            f"aircraft.mtow_kg")
    if not lo <= r <= hi:
        hint = _unit_hint(e.takeoff_thrust_lbf, lambda v: lo <= ratio(v) <= hi, lbf_units)
        refuse("engines.takeoff_thrust_lbf", f"{text}, outside a transport's take-off "
               f"thrust-to-weight {lo:g} .. {hi:g}", hint or count_hint)
    if r < WARN_THRUST_TO_WEIGHT:
        return [f"engines.takeoff_thrust_lbf: {text}, low for a take-off rating (transports: "
                f"{WARN_THRUST_TO_WEIGHT:g} .. {hi:g}){count_hint}; or is it a maximum climb "
                "figure? (then engines.scaling: max_climb with engines.max_climb_thrust_lbf)"]
    return []


def check_tables(case: Case, kinds) -> list[str]:
    """Read and check the case's tables of ``kinds`` ("thrust", "climb", "descent", and
    "training": the extra tables of ``data.training``, when the joint identification that
    uses them is on; each against its own schedule). Returns the warnings (accepted, but
    probably not what was meant)."""
    warnings: list[str] = []
    for kind in kinds:
        if kind == "training":
            if case.uses("joint_identification"):
                _distinct_tables(case)
                for t in case.data.training:
                    table = art.read_table(t.table, t.phase)
                    {"climb": _climb, "descent": _descent}[t.phase](
                        case, t.table, table, t.schedule, t.key, warnings, t.isa_deviation_k)
            continue
        path = getattr(case.data, kind)
        table = art.read_table(path, kind)
        if kind == "thrust":
            _thrust(case, path, table)
        else:
            {"climb": _climb, "descent": _descent}[kind](case, path, table, warnings=warnings)
    return warnings


def _distinct_tables(case: Case) -> None:
    """Each table of the identification once: not the same file by another path (a link,
    ``dir/../dir``) and not a byte-identical copy; a table listed twice counts twice."""
    seen: dict = {}
    for key, path in [("data.climb", case.data.climb), ("data.descent", case.data.descent),
                      *((f"{t.key}.table", t.table) for t in case.data.training)]:
        st = path.stat()
        for ident in ((st.st_dev, st.st_ino), art.input_sha256(path)):
            if ident in seen:
                how = "the same file as" if isinstance(ident, tuple) else "a byte-identical copy of"
                raise InputError(f"{case.path}: {key}: {path} is {how} {seen[ident]}; "
                                 "list each table once (a table listed twice counts twice in "
                                 "the fit)")
            seen[ident] = key


# Thrust tables: the largest value at least this fraction of the reference engine's
# take-off thrust (bundled: 0.97; kN read as lbf: 0.005).
MIN_THRUST_FRACTION_OF_TAKEOFF = 0.1
MIN_THRUST_MACHS = 3  # the thrust model is quadratic in Mach (Eq. 4)
# The atmosphere model's range (atmosphere.H_MIN .. H_MAX, -1 km .. 20 km) in ft
ALTITUDE_RANGE_FT = (-3280.0, 65616.0)


def _altitudes(path, h) -> None:
    lo, hi = ALTITUDE_RANGE_FT
    bad = np.flatnonzero((h < lo) | (h > hi))
    if bad.size:
        raise InputError(f"{path}: column 'altitude_ft': {h[bad[0]]:.6g} ft is outside the "
                         f"atmosphere model's {lo:g} .. {hi:g} ft (-1 .. 20 km); give pressure "
                         "altitudes in ft of the flight envelope")


def _thrust(case: Case, path, t) -> None:
    mach = t["mach"]
    _altitudes(path, t["altitude_ft"])
    machs = np.unique(mach)
    if machs.size < MIN_THRUST_MACHS:
        raise InputError(f"{path}: column 'mach': {machs.size} Mach number(s) "
                         f"({', '.join(f'{m:g}' for m in machs)}); the thrust model needs at "
                         f"least {MIN_THRUST_MACHS} (it is quadratic in Mach)")
    floor = MIN_THRUST_FRACTION_OF_TAKEOFF * case.engines.reference_takeoff_thrust_lbf
    if t["thrust_lbf"].max() < floor:
        raise InputError(
            f"{path}: column 'thrust_lbf': the largest thrust is {t['thrust_lbf'].max():.6g} lbf, "
            f"less than {MIN_THRUST_FRACTION_OF_TAKEOFF:g} x the reference engine's take-off "
            f"thrust ({case.engines.reference_takeoff_thrust_lbf:g} lbf, "
            f"engines.reference_engine.takeoff_thrust_lbf in {case.path}); give lbf per engine "
            "(or a column thrust_n)")
    if mach.max() > MAX_MACH:
        i = int(np.argmax(mach))
        raise InputError(f"{path}: column 'mach', at altitude {t['altitude_ft'][i]:g} ft: "
                         f"{mach[i]:g} is not a Mach number of a transport (at most {MAX_MACH}); "
                         "give Mach, not a speed in knots")
    limit = MAX_THRUST_FRACTION_OF_TAKEOFF * case.engines.reference_takeoff_thrust_lbf
    thrust = t["thrust_lbf"]
    if thrust.max() > limit:
        i = int(np.argmax(thrust))
        raise InputError(
            f"{path}: column 'thrust_lbf', at Mach {mach[i]:g}, {t['altitude_ft'][i]:g} ft: "
            f"{thrust[i]:.6g} lbf is more than {MAX_THRUST_FRACTION_OF_TAKEOFF:g} x the reference "
            f"engine's take-off thrust ({case.engines.reference_takeoff_thrust_lbf:g} lbf, "
            f"engines.reference_engine.takeoff_thrust_lbf in {case.path}); give lbf per engine")


def check_start_masses(case: Case, weights, where: str) -> None:
    """A scenario's start masses (None: from its reference table): each once, and one
    this aircraft can have (the range of the tables' weights, below)."""
    if weights is None:
        return
    w = np.asarray(weights, dtype=float)
    twice = next((x for i, x in enumerate(w) if x in w[:i]), None)
    if twice is not None:
        raise InputError(f"{where}: start.weights_kg: {twice:.6g} kg is listed twice; list "
                         "each start mass once")
    lo, hi, floor, fraction = _weight_range(case)
    bad = np.flatnonzero((w < lo) | (w > hi))
    if bad.size:
        raise InputError(f"{where}: start.weights_kg: {w[bad[0]]:.6g} kg is outside what a "
                         f"{case.aircraft.name} can weigh ({lo:.6g} kg = {fraction:g} x {floor} "
                         f".. {hi:.6g} kg = aircraft.mtow_kg in {case.path}); give kg")


def _weight_range(case: Case) -> tuple[float, float, str, float]:
    a = case.aircraft
    if a.mzfw_kg is not None:
        return (MIN_WEIGHT_FRACTION_OF_MZFW * a.mzfw_kg, a.mtow_kg, "aircraft.mzfw_kg",
                MIN_WEIGHT_FRACTION_OF_MZFW)
    return (MIN_WEIGHT_FRACTION_OF_MTOW * a.mtow_kg, a.mtow_kg, "aircraft.mtow_kg",
            MIN_WEIGHT_FRACTION_OF_MTOW)


def _weights(case: Case, path, w, phase: str) -> None:
    a = case.aircraft
    lo, hi, floor, fraction = _weight_range(case)
    bad = np.flatnonzero((w < lo) | (w > hi))
    if bad.size:
        v = w[bad[0]]

        def fits(scale):
            return bool(np.all((w * scale >= lo) & (w * scale <= hi)))
        # the column's numbers read in another unit (weight_lb converts to kg on reading)
        hint = next((h for scale, h in (
            (KG_PER_LB, "the numbers are lb: name the column weight_lb"),
            (1 / KG_PER_LB, "the numbers are kg: name the column weight_kg, not weight_lb"),
            (1000.0, "the numbers are tonnes: give kg")) if fits(scale)),
            "give kg (or a column weight_lb)")
        raise InputError(
            f"{path}: column 'weight_kg': {phase} weight {v:.6g} kg is outside what a "
            f"{a.name} can weigh ({lo:.6g} kg = {fraction:g} x {floor} .. {hi:.6g} kg = "
            f"aircraft.mtow_kg in {case.path}); {hint}")


# (dh/dt from the altitudes and times) / (the table's rate): what each typical mistake
# makes of it, for the message
_RATE_CAUSES = (
    (0.3048, "are the altitudes in metres? name the column altitude_m (or convert to ft)"),
    (1 / 60, "are the times in seconds? name the column time_s (or convert to minutes)"),
    (60.0, "are the times in hours? give minutes"),
    (1 / 0.3048, "is the rate column in m/min? give ft/min (or a column in m/s: _m_s)"),
)


def _rate_cause(ratio: float) -> str:
    cause = min(_RATE_CAUSES, key=lambda c: abs(np.log(ratio / c[0])))
    if abs(np.log(ratio / cause[0])) < np.log(1.3):
        return cause[1]
    return "check the units of the altitude, time and rate columns"


def _feet(case: Case, path, t, schedule, rate_column: str, phase: str, groups,
          key: str = "", warnings: list | None = None, dt: float = 0.0) -> None:
    """Altitudes in feet: the table's TAS and rates agree with its altitudes (and, for an
    extra table of ``data.training`` named by ``key``, with its entry's schedule)."""
    h = t["altitude_ft"]
    _altitudes(path, h)
    if case.method == "paper" and t["time_min"].min() <= 0:
        i = int(np.argmin(t["time_min"]))
        raise InputError(f"{path}: column 'time_min', at {h[i]:g} ft: time 0; the paper's "
                         f"altitude model (Eq. {14 if phase == 'climb' else 17}) has ln t, so "
                         "every time must be > 0 (start the table one level above the start, "
                         "or use method: improved)")
    ratio = None
    if rate_column in t:
        rates = t[rate_column]
        if np.median(rates) < 0:
            what = "climb" if phase == "climb" else "descent"
            raise InputError(
                f"{path}: column {rate_column!r}: negative rates (median {np.median(rates):.6g}); "
                f"give the rate of {what} as a positive number (the {what} table's sign "
                "convention)")
        same = groups[1:] == groups[:-1]
        rate = 0.5 * np.abs(rates[1:] + rates[:-1])
        ok = same & (rate > 0) & (np.diff(t["time_min"]) > 0)
        if ok.any():
            ratio = float(np.median(np.diff(h)[ok] / np.diff(t["time_min"])[ok] / rate[ok]))
            if not RATE_RATIO_RANGE[0] <= ratio <= RATE_RATIO_RANGE[1]:
                raise InputError(
                    f"{path}: column 'altitude_ft': the altitude change per minute is "
                    f"{ratio:.3g} x the table's {rate_column} (median; 1 expected); "
                    f"{_rate_cause(ratio)}")
    if "tas_kt" in t:
        expected = m_s_to_kt(schedule.tas_m_s(ft_to_m(h)) if not dt else  # its day's TAS
                             schedule_tas_m_s(schedule, ft_to_m(h), dt))
        deviation = np.abs(t["tas_kt"] / expected - 1.0)
        median = float(np.median(deviation))
        where = f"schedules.{phase}" if not key else f"{key}.schedule"
        schedule_hint = (f"is {where} in {case.path} the schedule the table was flown on"
                         + ("" if not key else f" (it defaults to schedules.{phase})") + "?")
        i = int(np.argmax(deviation))
        text = (f"the table's tas_kt differs from the {phase} schedule's TAS at its altitudes "
                f"by {100 * median:.1f} % (median; e.g. {t['tas_kt'][i]:.0f} kt at {h[i]:g} ft, "
                f"schedule {expected[i]:.0f} kt)")
        if median > MAX_TAS_DEVIATION:
            # rates that agree with the altitudes clear them: then the schedule is wrong
            hint = (schedule_hint if ratio is not None else
                    f"{schedule_hint} or are the altitudes in metres? name the column "
                    "altitude_m (or convert to ft)")
            raise InputError(f"{path}: column 'altitude_ft': {text}; {hint}")
        if median > WARN_TAS_DEVIATION and warnings is not None:
            warnings.append(f"{path}: {text}; {schedule_hint} (the fit assumes the schedule)")


def _climb(case: Case, path, t, schedule=None, key: str = "", warnings=None, dt=0.0) -> None:
    w = t["weight_kg"]
    weights, counts = np.unique(w, return_counts=True)
    if weights.size < MIN_WEIGHTS:
        raise InputError(f"{path}: {t['altitude_ft'].size} row(s) with {weights.size} initial "
                         f"weight(s); a climb table needs at least {MIN_WEIGHTS} weights of "
                         f"{MIN_ROWS_PER_WEIGHT}+ altitudes each")
    few = np.flatnonzero(counts < MIN_ROWS_PER_WEIGHT)
    if few.size:
        raise InputError(f"{path}: weight {weights[few[0]]:g} kg has {counts[few[0]]} row(s); "
                         f"a climb table needs at least {MIN_ROWS_PER_WEIGHT} altitudes per "
                         "weight")
    close = np.flatnonzero(np.diff(weights) < MIN_WEIGHT_STEP_KG)
    if close.size:
        a, b = weights[close[0]], weights[close[0] + 1]
        raise InputError(f"{path}: column 'weight_kg': initial weights {a:.10g} and {b:.10g} kg "
                         f"differ by less than {MIN_WEIGHT_STEP_KG:g} kg; give one climb the same "
                         "weight on every row")
    _weights(case, path, w, "initial")
    _feet(case, path, t, schedule or case.climb_schedule, "roc_ft_min", "climb", w, key,
          warnings, dt)


def _descent(case: Case, path, t, schedule=None, key: str = "", warnings=None, dt=0.0) -> None:
    labels = art.descent_labels(t)  # one descent, or several (by weight) under data.training
    tops = ([float(t["weight_kg"][labels == i].max()) for i in range(labels.max() + 1)]
            if "weight_kg" in t else [float("nan")])
    if len(tops) > 1 and not key:
        # predict-descent, the paper's throttle fit, fit-altitude and fit-fuel fly one
        # descent from one top-of-descent mass
        raise InputError(f"{path}: {len(tops)} descents in one table (top-of-descent weights "
                         f"{', '.join(f'{w:,.0f}' for w in tops)} kg; or a climb table?); "
                         "data.descent is one descent: split the file, keep one descent "
                         "under data.descent and list the others under data.training")
    for i, n in enumerate(np.bincount(labels)):
        if n < MIN_DESCENT_ROWS:
            which = f"the descent from {tops[i]:,.0f} kg has " if len(tops) > 1 else ""
            raise InputError(f"{path}: {which}{n} row(s); a descent table needs at least "
                             f"{MIN_DESCENT_ROWS} altitudes per descent")
    if "weight_kg" in t:
        _weights(case, path, t["weight_kg"], "descent")
    _feet(case, path, t, schedule or case.descent_schedule, "rod_ft_min", "descent",
          labels, key, warnings, dt)
