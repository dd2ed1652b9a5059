"""Fuel-flow model: climb fuel flow from the APM's thrust, descent (idle) fuel flow.

Climb, per engine, Senzig, Fleming and Iovinelli's (2009) corrected-parameter form
(AEDT's departure fuel flow) with one rate term, ``h`` in 10 km, ``dh/dt`` in 10 m/s:

    ff / (delta sqrt(theta)) = Fc (k1 + k2 M + k3 h + k4 Fc) + k5 (dh/dt)
    Fc = T / (n delta F_to)

Descent, per engine, BADA 3's idle fuel flow with a quadratic term:

    ff_idle = d0 + d1 h + d2 h^2

Both are fitted to the tables' interval-mean fuel flow against the time-weighted
mean of the design over each interval, so the model integrates back to the table's
fuel increments. Why this form, and what each term is worth: docs/fuel.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import atmosphere as isa
from ..errors import InputError

CLIMB_NAMES = ["k1", "k2", "k3", "k4", "k5"]
DESCENT_NAMES = ["d0", "d1", "d2"]
CLIMB_FORM = ("ff / (n delta sqrt(theta)) = Fc (k1 + k2 M + k3 h + k4 Fc) + k5 roc, "
              "Fc = T / (n delta F_to); ff kg/s, h in 10 km, roc in 10 m/s")
DESCENT_FORM = "ff / n = d0 + d1 h + d2 h^2; ff kg/s, h in 10 km"
CLIMB_SOURCE = ("Senzig, Fleming & Iovinelli (2009), J. Aircraft 46(4), corrected-parameter "
                "departure fuel flow, with a rate-of-climb term")
DESCENT_SOURCE = "BADA 3 idle descent fuel flow Cf3 (1 - h/Cf4), with a quadratic term"
NORMALISATION = {"altitude_m": 1e-4, "roc_m_s": 0.1}
DEFAULT_BOUNDS = (-10.0, 10.0)  # kg/s per engine; the case's models.fuel.bounds override


def climb_fuel_design(thrust_n, mach, altitude_m, roc_m_s, engine_count, takeoff_thrust_n):
    """Design of the climb form, per engine [kg/s per unit coefficient], (..., 5)."""
    return ClimbTerms(thrust_n, mach, altitude_m, engine_count, takeoff_thrust_n).design(roc_m_s)


class ClimbTerms:
    """The climb design's thrust columns and delta sqrt(theta) at fixed thrust, Mach
    and altitude, which do not depend on the rate of climb: a prediction's mass
    passes compute them once and :meth:`design` fills in the rate column."""

    def __init__(self, thrust_n, mach, altitude_m, engine_count, takeoff_thrust_n):
        h = np.asarray(altitude_m, dtype=float)
        delta = isa.pressure_pa(h) / isa.P0
        root_theta = np.sqrt(isa.temperature_k(h) / isa.T0)
        fc = np.asarray(thrust_n, dtype=float) / (engine_count * delta * takeoff_thrust_n)
        m = np.asarray(mach, dtype=float)
        hn = h * NORMALISATION["altitude_m"]
        self.k = delta * root_theta
        self.columns = (self.k * fc, self.k * fc * m, self.k * fc * hn, self.k * fc**2)
        self._x = np.empty(0)

    def design(self, roc_m_s) -> np.ndarray:
        """The design (..., 5) at these rates; a buffer reused by the next call."""
        rate = self.k * (np.asarray(roc_m_s, dtype=float) * NORMALISATION["roc_m_s"])
        shape = np.broadcast_shapes(rate.shape, *(c.shape for c in self.columns)) + (5,)
        if self._x.shape != shape:
            self._x = np.empty(shape)
            for j, column in enumerate(self.columns):
                self._x[..., j] = column
        self._x[..., 4] = rate
        return self._x


def descent_fuel_design(altitude_m):
    """Design of the idle descent form, per engine, (..., 3)."""
    hn = np.asarray(altitude_m, dtype=float) * NORMALISATION["altitude_m"]
    return np.stack([np.ones_like(hn), hn, hn**2], axis=-1)


def interval_means(design, dt_s, segs, n_out):
    """Time-weighted mean of each design column over each output interval.

    ``design`` (K, p) at the quadrature nodes, ``dt_s`` (K,) the time each node
    stands for, ``segs`` (K,) its output interval: (n_out - 1, p).
    """
    dt = np.asarray(dt_s, dtype=float)
    total = np.bincount(segs, dt, minlength=n_out - 1)
    cols = [np.bincount(segs, design[:, j] * dt, minlength=n_out - 1)
            for j in range(design.shape[1])]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.stack(cols, axis=-1) / total[:, None]


@dataclass(frozen=True)
class FuelModel:
    """Fitted fuel flow of all the case's engines [kg/s], climb and idle descent."""

    climb_coef: np.ndarray
    descent_coef: np.ndarray | None
    engine_count: int
    takeoff_thrust_n: float

    def climb_kg_s(self, thrust_n, mach, altitude_m, roc_m_s, terms=None):
        """Fuel flow [kg/s] in climb at the APM's thrust and rate of climb; ``terms``:
        :meth:`climb_terms` at the same thrust, Mach and altitude if already known."""
        if terms is None:
            terms = self.climb_terms(thrust_n, mach, altitude_m)
        return self.engine_count * (terms.design(roc_m_s)
                                    @ np.asarray(self.climb_coef, dtype=float))

    def climb_terms(self, thrust_n, mach, altitude_m) -> ClimbTerms:
        return ClimbTerms(thrust_n, mach, altitude_m, self.engine_count,
                          self.takeoff_thrust_n)

    def descent_kg_s(self, altitude_m):
        """Idle fuel flow [kg/s] in descent; InputError if the model has none."""
        if self.descent_coef is None:
            raise InputError("fuel.json has no descent fuel model (the descent table had no "
                             "fuel information when fit-fuel ran)")
        X = descent_fuel_design(altitude_m)
        return self.engine_count * (X @ np.asarray(self.descent_coef, dtype=float))

    @property
    def has_descent(self) -> bool:
        return self.descent_coef is not None

    @classmethod
    def from_record(cls, record: dict) -> FuelModel:
        climb = np.array([record["climb"]["coefficients"][n] for n in CLIMB_NAMES])
        d = record.get("descent")
        descent = (np.array([d["coefficients"][n] for n in DESCENT_NAMES]) if d else None)
        return cls(climb, descent, int(record["engine_count"]),
                   float(record["takeoff_thrust_n"]))


__all__ = ["FuelModel", "ClimbTerms", "climb_fuel_design", "descent_fuel_design",
           "interval_means", "CLIMB_NAMES", "DESCENT_NAMES"]
