"""True-airspeed models of the climb and descent schedules.

``paper``: Eqs. (16)/(19), ``V = a + b h`` on two altitude ranges split at
the schedule's crossover altitude (from the ISA, not hard-coded), with h in m
normalised by 1e-4 and V in m/s by 1e-3 (ERRATA: printed 1e-5). dV/dh is the
slope of the piece. ``improved``: TAS and dV/dh straight from the speed
schedule through the ISA (exact for a flight manual flown on that schedule).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, RangeError
from ..schedule import SpeedSchedule
from ..units import ft_to_m, kt_to_m_s, m_to_ft
from . import fitting

H_SCALE = 1e-4  # m -> normalised (ERRATA)
V_SCALE = 1e-3  # m/s -> normalised


def velocity_design(altitude_n) -> np.ndarray:
    """Columns of Eq. (16)/(19): [1, h]."""
    h = np.asarray(altitude_n, dtype=float)
    return np.stack([np.ones_like(h), h], axis=-1)


def velocity_eq16(coef, altitude_n):
    """Eq. (16)/(19): normalised TAS ``V = a + b h`` on one altitude range."""
    a, b = coef
    return a + b * np.asarray(altitude_n, dtype=float)


@dataclass
class LinearVelocity:
    """Eq. (16)/(19): two linear pieces of TAS in altitude, split at the crossover."""

    pieces: list[dict]  # each {"h_range_m": [lo, hi], "coef": [a, b]}
    crossover_m: float
    names: tuple[str, str] = ("a10", "b10")
    kind = "paper"

    def _piece(self, h_m, allow):
        h = np.asarray(h_m, dtype=float)
        lo = self.pieces[0]["h_range_m"][0]
        hi = self.pieces[-1]["h_range_m"][1]
        if not allow and (np.any(h < lo - 1e-6) or np.any(h > hi + 1e-6)):
            bad = h[(h < lo - 1e-6) | (h > hi + 1e-6)].ravel()[0]
            raise RangeError(
                f"velocity model asked for {m_to_ft(bad):.0f} ft, outside its fitted range "
                f"{m_to_ft(lo):.0f}..{m_to_ft(hi):.0f} ft"
            )
        return h, h >= self.crossover_m

    def tas_m_s(self, h_m, allow_extrapolation=False):
        h, upper = self._piece(h_m, allow_extrapolation)
        lo_c, hi_c = self.pieces[0]["coef"], self.pieces[-1]["coef"]
        v = np.where(upper, velocity_eq16(hi_c, h * H_SCALE), velocity_eq16(lo_c, h * H_SCALE))
        return v / V_SCALE

    def dtas_dh(self, h_m, allow_extrapolation=False):
        """dV/dh [1/s]: the slope of the piece, b * 1e-3 / 1e-4."""
        h, upper = self._piece(h_m, allow_extrapolation)
        b_lo, b_hi = self.pieces[0]["coef"][1], self.pieces[-1]["coef"][1]
        return np.where(upper, b_hi, b_lo) * H_SCALE / V_SCALE

    @classmethod
    def fit(cls, altitude_ft, tas_kt, schedule: SpeedSchedule, spec, settings, progress=None,
            model="velocity_climb", names=("a10", "b10")):
        h_ft, idx = np.unique(np.asarray(altitude_ft, dtype=float), return_index=True)
        v = kt_to_m_s(np.asarray(tas_kt, dtype=float)[idx])
        h_m = ft_to_m(h_ft)
        hx = schedule.crossover_altitude_m
        pieces, fits = [], []
        for mask in (h_m < hx, h_m >= hx):
            if not mask.any():
                continue
            if mask.sum() < 2:
                raise InputError(
                    f"{model}: only {int(mask.sum())} altitude of the table lies "
                    f"{'above' if h_m[mask][0] >= hx else 'below'} the crossover "
                    f"({m_to_ft(hx):.0f} ft); a linear piece needs two"
                )
            X = velocity_design(h_m[mask] * H_SCALE)
            f = fitting.fit_linear(X, v[mask] * V_SCALE, list(names), spec, settings, progress,
                                   model)
            pieces.append({"h_range_m": [float(h_m[mask].min()), float(h_m[mask].max())],
                           "coef": [float(c) for c in f.coef]})
            fits.append(f)
        return cls(pieces, float(hx), tuple(names)), fits, (h_ft, v)

    def record(self) -> dict:
        return {
            "form": "paper",
            "equation": "16/19",
            "expression": "V = a + b h on each altitude range",
            "normalisation": {"altitude_m": H_SCALE, "tas_m_s": V_SCALE},
            "crossover_m": self.crossover_m,
            "pieces": [
                {"h_range": [p["h_range_m"][0] * H_SCALE, p["h_range_m"][1] * H_SCALE],
                 "h_range_m": p["h_range_m"],
                 "coefficients": dict(zip(self.names, p["coef"], strict=True))}
                for p in self.pieces
            ],
        }


@dataclass
class ScheduleVelocity:
    """TAS and dV/dh exactly from the speed schedule through the ISA."""

    schedule: SpeedSchedule
    kind = "improved"

    def tas_m_s(self, h_m, allow_extrapolation=False):
        return self.schedule.tas_m_s(h_m)

    def dtas_dh(self, h_m, allow_extrapolation=False):
        return self.schedule.dtas_dh(h_m)

    def record(self) -> dict:
        s = self.schedule
        return {
            "form": "improved",
            "equation": "exact schedule kinematics (ISA)",
            "schedule": {"low_cas_kt": s.low_cas_kt,
                         "transition_altitude_ft": s.transition_altitude_ft,
                         "cas_kt": s.cas_kt, "mach": s.mach},
            "crossover_m": s.crossover_altitude_m,
        }


def from_record(record: dict):
    """Rebuild a velocity model from velocity_*.json."""
    if record["form"] == "improved":
        return ScheduleVelocity(SpeedSchedule(**record["schedule"]))
    pieces = []
    names = tuple(record["pieces"][0]["coefficients"])
    for p in record["pieces"]:
        if "h_range_m" in p:
            rng = p["h_range_m"]
        else:  # published form: normalised ranges
            rng = [p["h_range"][0] / H_SCALE, p["h_range"][1] / H_SCALE]
        pieces.append({"h_range_m": list(rng), "coef": [p["coefficients"][n] for n in names]})
    return LinearVelocity(pieces, record["crossover_m"], names)
