"""A recorded flight: reading and checking the file, its phases, the recorded levels.

The format (docs/validate.md): CSV or Parquet, one row per sample in time order,
``time_s``, ``altitude_ft`` (pressure altitude), one of ``cas_kt``, ``tas_kt``,
``mach``; ``mass_kg`` along the flight (or a start mass given to the command);
optional ``fuel_flow_kg_h`` (all engines), ``isa_deviation_k`` or ``oat_k``,
``groundspeed_kt``. Every problem is one InputError line naming the file, the
column and the row.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import artefacts as art
from .. import atmosphere as isa
from .. import isa_deviation as dev
from ..errors import InputError
from ..units import ft_to_m, kt_to_m_s

# column -> (plausible range, what it is): a value outside is a wrong unit.
COLUMNS = {
    "time_s": ((0.0, 1e7), "time in seconds"),
    "altitude_ft": ((-2000.0, 60000.0), "pressure altitude in feet"),
    "cas_kt": ((0.0, 500.0), "calibrated airspeed in knots"),
    "tas_kt": ((0.0, 700.0), "true airspeed in knots"),
    "mach": ((0.0, 1.2), "Mach number"),
    "mass_kg": ((5000.0, 700000.0), "aircraft mass in kg"),
    "fuel_flow_kg_h": ((0.0, 60000.0), "total fuel flow in kg/h"),
    "isa_deviation_k": ((-dev.MAX_DEVIATION_K, dev.MAX_DEVIATION_K), "ISA deviation in K"),
    "oat_k": ((150.0, 350.0), "static air temperature in kelvin"),
    "groundspeed_kt": ((0.0, 800.0), "ground speed in knots"),
}
STEMS = {"time": "time_s", "altitude": "altitude_ft", "cas": "cas_kt", "tas": "tas_kt",
         "mass": "mass_kg", "weight": "mass_kg", "fuel_flow": "fuel_flow_kg_h",
         "isa_deviation": "isa_deviation_k", "oat": "oat_k", "groundspeed": "groundspeed_kt"}
SPEEDS = ("cas_kt", "mach", "tas_kt")  # the first one present is the profile's
MAX_GAP_S = 20.0  # larger steps between samples: a gap (the path between is unknown)
RATE_WINDOW_S = 60.0  # the recorded rate: altitude change over this centred window
PHASE_RATE_FT_MIN = 250.0  # climbing / descending beyond this rate
MERGE_S = 120.0  # a shorter pause inside a climb (or descent) does not split it
MIN_PHASE_FT = 3000.0  # phases that gain (lose) less are not phases
CAPTURE_FT = 500.0  # the last feet before a level-off are flown in altitude capture
LEVEL_STEP_FT = 1000.0
ISA = "ISA (the file gives no temperature)"
SPEED_WINDOW_S = 10.0  # the speed at a level: a line fitted over +-this around the crossing


@dataclass
class Flight:
    path: Path
    columns: dict[str, np.ndarray]
    speed: str  # which speed column the profile comes from
    atmosphere: str  # how the temperature is known

    @property
    def t(self):
        return self.columns["time_s"]

    @property
    def h(self):
        return self.columns["altitude_ft"]

    def isa_deviation_k(self) -> np.ndarray:
        c = self.columns
        if "isa_deviation_k" in c:
            return c["isa_deviation_k"]
        if "oat_k" in c:
            return c["oat_k"] - isa.temperature_k(ft_to_m(self.h))
        return np.zeros_like(self.h)

    def mach(self) -> np.ndarray:
        c, h_m = self.columns, ft_to_m(self.h)
        if self.speed == "mach":
            return c["mach"]
        if self.speed == "cas_kt":  # CAS <-> Mach: pressure only
            return isa.cas_to_mach(kt_to_m_s(c["cas_kt"]), h_m)
        return kt_to_m_s(c["tas_kt"]) / dev.speed_of_sound_m_s(h_m, self.isa_deviation_k())

    def fuel_burnt_kg(self) -> np.ndarray | None:
        """Fuel burnt since the first sample: the fuel-flow integral (trapezoids), else
        the mass decrease, else None."""
        c = self.columns
        if "fuel_flow_kg_h" in c:
            ff = c["fuel_flow_kg_h"] / 3600.0
            return np.concatenate([[0.0], np.cumsum(0.5 * (ff[1:] + ff[:-1]) * np.diff(self.t))])
        if "mass_kg" in c:
            return c["mass_kg"][0] - c["mass_kg"]
        return None

    def mass_kg(self, start_mass_kg: float | None) -> np.ndarray:
        if "mass_kg" in self.columns:
            return self.columns["mass_kg"]
        burnt = self.fuel_burnt_kg()
        return start_mass_kg - (0.0 if burnt is None else burnt)

    def rate_ft_min(self) -> np.ndarray:
        """Altitude change over a centred window, per minute (the window shrinks at the ends)."""
        t, h, w = self.t, self.h, RATE_WINDOW_S / 2
        lo, hi = np.maximum(t - w, t[0]), np.minimum(t + w, t[-1])
        span = np.where(hi > lo, hi - lo, np.nan)
        return 60.0 * (np.interp(hi, t, h) - np.interp(lo, t, h)) / span


def read_flight(path, start_mass_kg: float | None = None) -> Flight:
    """Read and check a flight file; InputError (one line) on the first problem."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"--flight {path}: no such file; give a recorded flight (.csv or "
                         ".parquet, docs/validate.md)")
    table = art._read_arrow_table(path)  # suffix, readable
    names = {c.strip().lower(): c for c in table.column_names}
    for key, col in names.items():
        stem = next((s for s in STEMS if key.startswith(s + "_")), None)
        if key not in COLUMNS and stem is not None:
            want = STEMS[stem]
            raise InputError(f"{path}: column {col!r}: unit {key[len(stem) + 1:]!r} not "
                             f"accepted; give {want} ({COLUMNS[want][1]})")
    for need in ("time_s", "altitude_ft"):
        if need not in names:
            raise InputError(f"{path}: missing column {need!r} ({COLUMNS[need][1]}); columns "
                             f"found: {art._columns_found(table.column_names)}")
    speed = next((s for s in SPEEDS if s in names), None)
    if speed is None:
        raise InputError(f"{path}: no speed column; give one of {', '.join(SPEEDS)}")
    if "mass_kg" not in names and start_mass_kg is None:
        raise InputError(f"{path}: no mass_kg column; give the mass along the flight or a "
                         "start mass (--start-mass-kg)")
    if table.num_rows < 3:
        raise InputError(f"{path}: {table.num_rows} data rows; a flight needs samples along it")
    cols = {}
    for key in COLUMNS:
        if key in names:
            v = art._to_float64(str(path), names[key], table.column(names[key]))
            (lo, hi), what = COLUMNS[key]
            bad = np.flatnonzero((v < lo) | (v > hi))
            if bad.size:
                i = int(bad[0])
                raise InputError(f"{path}: column {names[key]!r}, row {i + 1}: {v[i]:.6g} is not "
                                 f"{what} (expected {lo:g}..{hi:g}); a wrong unit?")
            cols[key] = v
    t = cols["time_s"]
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        i = int(back[0])
        raise InputError(f"{path}: column {names['time_s']!r}, row {i + 2}: time {t[i + 1]:g} s "
                         f"does not follow {t[i]:g} s (row {i + 1}); rows must be in time "
                         "order, one per instant")
    gap = np.flatnonzero(dt > MAX_GAP_S)
    if gap.size:
        i = int(gap[0])
        raise InputError(f"{path}: column {names['time_s']!r}, rows {i + 1}-{i + 2}: a gap of "
                         f"{dt[i]:g} s ({t[i]:g} to {t[i + 1]:g} s); samples must be at most "
                         f"{MAX_GAP_S:g} s apart")
    atmosphere = ("isa_deviation_k" if "isa_deviation_k" in cols else "oat_k" if "oat_k" in cols
                  else ISA)
    return Flight(path, cols, speed, atmosphere)


@dataclass
class Phase:
    kind: str  # climb | descent
    index: int  # 1-based among the phases of its kind
    start: int  # sample indices, inclusive
    end: int
    levels_ft: np.ndarray  # flight order; the first is the start level
    note: str = ""

    @property
    def name(self) -> str:
        return f"{self.kind}{self.index}"


def phases(flight: Flight, altitude_range_ft: dict[str, tuple[float, float]]) -> list[Phase]:
    """The climbs and descents: runs of |rate| > PHASE_RATE_FT_MIN (pauses shorter than
    MERGE_S bridged) that gain or lose at least MIN_PHASE_FT; each with its whole
    LEVEL_STEP_FT levels inside the APM's fitted altitude range of that phase, the
    last CAPTURE_FT before the level-off left out."""
    t, h = flight.t, flight.h
    rate = flight.rate_ft_min()
    out, counts = [], {"climb": 0, "descent": 0}
    for kind, sign in (("climb", 1.0), ("descent", -1.0)):
        moving = sign * rate > PHASE_RATE_FT_MIN
        runs = _runs(moving, t)
        for a, b in runs:
            lo_h, hi_h = (h[a], h[a:b + 1].max()) if sign > 0 else (h[b], h[a:b + 1].max())
            if hi_h - lo_h < MIN_PHASE_FT:
                continue
            fit_lo, fit_hi = altitude_range_ft[kind]
            if sign > 0:
                first = max(np.ceil(h[a:b + 1].min() / LEVEL_STEP_FT) * LEVEL_STEP_FT, fit_lo)
                last = min(np.floor((hi_h - CAPTURE_FT) / LEVEL_STEP_FT) * LEVEL_STEP_FT, fit_hi)
                levels = np.arange(first, last + 1.0, LEVEL_STEP_FT)
            else:
                first = min(np.floor((hi_h - CAPTURE_FT) / LEVEL_STEP_FT) * LEVEL_STEP_FT, fit_hi)
                last = max(np.ceil((h[a:b + 1].min() + CAPTURE_FT) / LEVEL_STEP_FT)
                           * LEVEL_STEP_FT, fit_lo)
                levels = np.arange(first, last - 1.0, -LEVEL_STEP_FT)
            counts[kind] += 1
            note = "" if levels.size >= 2 else (
                f"fewer than two levels inside the APM's fitted {kind} range "
                f"{fit_lo:,.0f}..{fit_hi:,.0f} ft: not predicted")
            out.append(Phase(kind, counts[kind], int(a), int(b), levels, note))
    if not any(p.kind == "climb" for p in out):
        raise InputError(f"{flight.path}: no climb in the flight: the altitude never rises by "
                         f"{MIN_PHASE_FT:,.0f} ft at more than {PHASE_RATE_FT_MIN:g} ft/min")
    return sorted(out, key=lambda p: p.start)


def _runs(mask: np.ndarray, t: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample of each run of True, runs closer than MERGE_S joined."""
    idx = np.flatnonzero(mask)
    if not idx.size:
        return []
    cut = np.flatnonzero((np.diff(idx) > 1) & (np.diff(t[idx]) > MERGE_S))
    starts = np.concatenate([[idx[0]], idx[cut + 1]])
    ends = np.concatenate([idx[cut], [idx[-1]]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def crossing_times_s(flight: Flight, phase: Phase) -> np.ndarray:
    """When the phase first reaches each level (linear between samples)."""
    t, h = flight.t[phase.start:phase.end + 1], flight.h[phase.start:phase.end + 1]
    up = phase.kind == "climb"
    out = []
    for level in phase.levels_ft:
        reached = (h >= level) if up else (h <= level)
        i = int(np.argmax(reached))
        if not reached[i]:
            out.append(np.nan)
        elif i == 0:
            out.append(t[0])
        else:
            f = (level - h[i - 1]) / (h[i] - h[i - 1])
            out.append(t[i - 1] + f * (t[i] - t[i - 1]))
    return np.asarray(out)


def at_times(flight: Flight, values: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    return np.interp(times_s, flight.t, values)


def smoothed_at(flight: Flight, values: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """``values`` at each time from a straight line fitted over +-SPEED_WINDOW_S (the noise
    of 1 Hz data averaged out, and no bias where the window is cut by the file's ends)."""
    t = flight.t
    out = []
    for c in times_s:
        sel = np.abs(t - c) <= SPEED_WINDOW_S
        if sel.sum() < 3:
            out.append(np.interp(c, t, values))
            continue
        slope, icept = np.polyfit(t[sel] - c, values[sel], 1)
        out.append(icept)
    return np.asarray(out)
