"""Propulsive model, Eq. (4), and its scaling to the case's engines.

Eq. (4) is quadratic in Mach with coefficients linear in altitude. The case
may ask for the same family with other degrees (``models.thrust.degrees:
[mach, altitude]``); e.g. [4, 2] fits the bundled JT9D-like table 5.6x better
but moves the thrust along the climb *farther* from the real engine's (the
reference engine's lapse is not the target's), so both methods default to
Eq. (4) (docs/method.md, "Eq. (4)").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import Engines
from ..errors import RangeError
from ..units import lbf_to_n, m_to_ft

NAMES = ["a1", "b1", "a2", "b2", "a3", "b3"]
FORM = "T = f1 + f2 M + f3 M^2, f_i = a_i + b_i h"
DEFAULT_SCALES = {"thrust_lbf": 1e-5, "altitude_ft": 1e-5}
EQ4_DEGREES = (2, 1)  # (Mach, altitude)


def thrust_design(mach, altitude_n, degrees=(2, 1)) -> np.ndarray:
    """Columns M^i h^j, i over Mach powers, j over altitude powers (inner).

    With the paper's degrees (2, 1): [1, h, M, M h, M^2, M^2 h], Eq. (4).
    """
    m = np.asarray(mach, dtype=float)
    h = np.asarray(altitude_n, dtype=float)
    dm, dh = degrees
    return np.stack([m**i * h**j for i in range(dm + 1) for j in range(dh + 1)], axis=-1)


def thrust_names(degrees) -> list[str]:
    if tuple(degrees) == (2, 1):
        return list(NAMES)
    return [f"t{i}{j}" for i in range(degrees[0] + 1) for j in range(degrees[1] + 1)]


def thrust_form(degrees) -> str:
    if tuple(degrees) == (2, 1):
        return FORM
    return (f"T = sum_(i=0..{degrees[0]}) f_i M^i, f_i = sum_(j=0..{degrees[1]}) t_ij h^j "
            "(Eq. 4 generalised)")


def thrust_eq4(coef, mach, altitude_n, degrees=(2, 1)):
    """Eq. (4): normalised thrust ``T = f1 + f2 M + f3 M^2``, ``f_i = a_i + b_i h``.

    ``coef`` is (a1, b1, a2, b2, a3, b3); ``altitude_n`` the normalised altitude.
    Other ``degrees`` evaluate the generalised form of the ``improved`` method.
    """
    return thrust_design(mach, altitude_n, degrees) @ np.asarray(coef, dtype=float)


@dataclass(frozen=True)
class ThrustModel:
    """Eq. (4) with its normalisation, fitted range and engine scaling.

    ``thrust_n`` gives the thrust of all the case's engines [N].
    """

    coef: np.ndarray
    scales: dict
    mach_range: tuple[float, float]
    altitude_range_ft: tuple[float, float]
    scaling: str
    ratio_takeoff: float
    ratio_reference: float
    reference_altitude_ft: float
    engine_count: int
    degrees: tuple[int, int] = (2, 1)
    # Climb-rating breaks [ft]: one coefficient set per band, ``coef`` (bands, n);
    # a point at a break belongs to the band below it.
    breaks_ft: tuple[float, ...] = ()

    def reference_thrust_lbf(self, mach, altitude_ft, allow_extrapolation=False):
        """Thrust of ONE reference engine [lbf] from Eq. (4)."""
        m = np.asarray(mach, dtype=float)
        h = np.asarray(altitude_ft, dtype=float)
        if not allow_extrapolation:
            tol = 1e-9
            if np.any(m < self.mach_range[0] - tol) or np.any(m > self.mach_range[1] + tol):
                raise RangeError(
                    f"thrust model asked for Mach {float(m.min()):.3f}..{float(m.max()):.3f}, "
                    f"outside its fitted range {self.mach_range[0]:g}..{self.mach_range[1]:g}"
                )
            lo, hi = self.altitude_range_ft
            if np.any(h < lo - 1e-6) or np.any(h > hi + 1e-6):
                raise RangeError(
                    f"thrust model asked for {float(h.min()):.0f}..{float(h.max()):.0f} ft, "
                    f"outside its fitted range {lo:.0f}..{hi:.0f} ft"
                )
        X = thrust_design(m, h * self.scales["altitude_ft"], self.degrees)
        coefs = np.atleast_2d(np.asarray(self.coef, dtype=float))
        band = np.searchsorted(np.asarray(self.breaks_ft, dtype=float), h, side="left")
        t_n = np.einsum("...p,...p->...", X, coefs[band])
        return t_n / self.scales["thrust_lbf"]

    def ratio(self, altitude_ft):
        """Engine scaling ratio (case engine / reference engine) at an altitude [ft]."""
        h = np.asarray(altitude_ft, dtype=float)
        if self.scaling in ("takeoff", "max_climb"):
            return np.full_like(h, self.ratio_takeoff)
        if self.scaling == "reference_point":
            return np.full_like(h, self.ratio_reference)
        frac = np.clip(h / self.reference_altitude_ft, 0.0, 1.0)
        return self.ratio_takeoff + (self.ratio_reference - self.ratio_takeoff) * frac

    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        """Thrust of all the case's engines [N] at (Mach, altitude [m], throttle beta_t)."""
        h_ft = m_to_ft(np.asarray(altitude_m, dtype=float))
        one = self.reference_thrust_lbf(mach, h_ft, allow_extrapolation) * self.ratio(h_ft)
        return self.engine_count * np.asarray(throttle, dtype=float) * lbf_to_n(one)

    @classmethod
    def from_record(cls, record: dict, engines: Engines | None = None) -> ThrustModel:
        """Rebuild from thrust.json (or the published coefficients) for ``engines``."""
        degrees = tuple(record.get("degrees", (2, 1)))
        names = thrust_names(degrees)
        bands = record.get("bands")
        if bands:
            coef = np.array([[b["coefficients"][n] for n in names] for b in bands])
        else:
            coef = np.array([record["coefficients"][n] for n in names])
        scales = record.get("normalisation", DEFAULT_SCALES)
        valid = record.get("valid", {})
        model = cls(
            coef=coef,
            scales=scales,
            mach_range=tuple(valid.get("mach", (0.0, 0.9))),
            altitude_range_ft=tuple(valid.get("altitude_ft", (0.0, 45000.0))),
            scaling="takeoff",
            ratio_takeoff=1.0,
            ratio_reference=1.0,
            reference_altitude_ft=35000.0,
            engine_count=1,
            degrees=degrees,
            breaks_ft=tuple(record.get("breaks_ft", ())),
        )
        if engines is None:
            sc = record.get("scaling")
            if sc is None:
                return model
            return model.with_scaling(**{k: v for k, v in sc.items() if k != "how"})
        return model.for_engines(engines)

    def with_scaling(self, **kw) -> ThrustModel:
        fields = {**self.__dict__, **kw}
        return ThrustModel(**fields)

    def for_engines(self, engines: Engines) -> ThrustModel:
        """Scale this reference-engine model to the case's engines (paper section 5). The
        sea-level ratio is of the take-off thrusts, or (``max_climb``, or no take-off
        thrust given) of the maximum climb thrusts at the climb's sea-level Mach."""
        if engines.scaling == "max_climb" or engines.takeoff_thrust_lbf is None:
            ratio_takeoff = (engines.max_climb_thrust_lbf or engines.rated_thrust_lbf) / float(
                self.reference_thrust_lbf(engines.max_climb_mach, 0.0, True))
        else:
            ratio_takeoff = engines.takeoff_thrust_lbf / engines.reference_takeoff_thrust_lbf
        ref = float(
            self.reference_thrust_lbf(engines.reference_mach, engines.reference_altitude_ft, True)
        )
        target = engines.reference_point_thrust_lbf
        ratio_reference = target / ref if target is not None else ratio_takeoff
        return self.with_scaling(
            scaling=engines.scaling,
            ratio_takeoff=float(ratio_takeoff),
            ratio_reference=float(ratio_reference),
            reference_altitude_ft=float(engines.reference_altitude_ft),
            engine_count=int(engines.count),
        )

    def scaling_record(self) -> dict:
        return {
            "scaling": self.scaling,
            "ratio_takeoff": self.ratio_takeoff,
            "ratio_reference": self.ratio_reference,
            "reference_altitude_ft": self.reference_altitude_ft,
            "engine_count": self.engine_count,
            "how": {
                "takeoff": "ratio of sea-level static take-off thrusts, at every altitude",
                "max_climb": "ratio of sea-level maximum climb thrusts (the reference "
                "engine's Eq. (4) at the climb schedule's sea-level Mach), at every altitude",
                "reference_point": "ratio of thrusts at the reference point, at every altitude",
                "interpolated": "linear in altitude from the take-off ratio at sea level to the "
                "reference-point ratio at the reference altitude, constant above",
            }[self.scaling],
        }


SCALING_HINT_FRACTION = 0.1  # more dropped climb points than this: point at the thrust


def scaling_hint(engines: Engines, model: ThrustModel, dropped: list[dict],
                 n_total: int) -> str | None:
    """Why many climb points drop when the altitude fit is not the cause: Eq. (1) sees
    only T - D, so a scaled reference thrust far from these engines' gives C_D < 0 (too
    much thrust) or no climb (too little). None below ``SCALING_HINT_FRACTION``."""
    if len(dropped) <= SCALING_HINT_FRACTION * n_total:
        return None
    negative = sum("C_D=-" in d["reason"] for d in dropped)
    how = ("too much thrust (C_D < 0 at "
           f"{negative} of them)" if negative >= len(dropped) / 2 else "too little thrust")
    given = (f"takeoff_thrust_lbf {engines.takeoff_thrust_lbf:g}"
             if engines.scaling in ("takeoff", "interpolated") and engines.takeoff_thrust_lbf
             else f"max_climb_thrust_lbf {engines.max_climb_thrust_lbf:g}"
             if engines.max_climb_thrust_lbf else
             f"reference_point_thrust_lbf {engines.reference_point_thrust_lbf:g}")
    return (f"the likely cause is the thrust scaling: {how} for these engines from the "
            f"reference engine scaled by {float(model.ratio(0.0)):.3g} at sea level "
            f"(engines.scaling {engines.scaling}, {given}); an engine with only a maximum "
            "climb rating (BADA-type) needs scaling: max_climb with max_climb_thrust_lbf, or "
            "a reference point (docs/data.md)")
