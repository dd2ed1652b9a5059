"""Altitude models of the climb and descent tables and their rates.

``paper``: Eq. (14) h(W, t) and Eq. (17) h(t), smooth in t, with their time
derivatives Eqs. (15) and (18). With the paper's normalisations (h ft 1e-5,
W kg 1e-5, t min 1e-2) a normalised rate converts to ft/min by 1e-2 / 1e-5 =
1000 (ERRATA).

``improved``: the inverse form t(h, W), in two pieces split at the schedule's
crossover altitude and continuous there, because the rate of climb jumps at
the crossover (the energy-share factor changes from constant CAS to constant
Mach) and a function smooth across it cannot follow. Chebyshev polynomials on
the data's ranges keep the coefficients O(1) and the fit well conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev as cheb

from ..errors import RangeError
from . import fitting

H_SCALE = 1e-5  # ft -> normalised
W_SCALE = 1e-5  # kg -> normalised
T_SCALE = 1e-2  # min -> normalised
RATE_FT_MIN = T_SCALE / H_SCALE  # 1000: normalised dh/dt -> ft/min (ERRATA, Eq. 15)

CLIMB_NAMES = ["a9", "b9", "c9", "d9", "e9", "f9", "g9"]
DESCENT_NAMES = ["a11", "b11", "c11", "d11"]


def _check(name, x, lo, hi, allow, unit):
    x = np.asarray(x, dtype=float)
    if allow:
        return x
    span = hi - lo
    tol = 1e-9 * max(abs(span), 1.0)
    if np.any(x < lo - tol) or np.any(x > hi + tol):
        bad = x[(x < lo - tol) | (x > hi + tol)].ravel()[0]
        raise RangeError(
            f"{name} {bad:g} {unit} is outside the fitted range {lo:g}..{hi:g} {unit}; "
            "refit with data that cover it, or allow extrapolation explicitly"
        )
    return x


# --- Eq. (14)/(15): climb, h(W, t) -----------------------------------------------------


def climb_altitude_design(weight_n, time_n) -> np.ndarray:
    """Columns of Eq. (14): [1, W, t, W t, t^2, W t^2, ln t] (normalised W, t)."""
    w = np.asarray(weight_n, dtype=float)
    t = np.asarray(time_n, dtype=float)
    return np.stack([np.ones_like(t), w, t, w * t, t**2, w * t**2, np.log(t)], axis=-1)


def climb_altitude_eq14(coef, weight_n, time_n):
    """Eq. (14): h = a9 + b9 W + c9 t + d9 W t + e9 t^2 + f9 W t^2 + g9 ln t (normalised)."""
    return climb_altitude_design(weight_n, time_n) @ np.asarray(coef, dtype=float)


def climb_rate_eq15(coef, weight_n, time_n):
    """Eq. (15): dh/dt = c9 + d9 W + 2 e9 t + 2 f9 W t + g9 / t (normalised units)."""
    _, _, c, d, e, f, g = np.asarray(coef, dtype=float)
    w = np.asarray(weight_n, dtype=float)
    t = np.asarray(time_n, dtype=float)
    return c + d * w + 2 * e * t + 2 * f * w * t + g / t


# --- Eq. (17)/(18): descent, h(t) --------------------------------------------------------


def descent_altitude_design(time_n) -> np.ndarray:
    """Columns of Eq. (17): [1, t, t^2, ln t] (normalised t)."""
    t = np.asarray(time_n, dtype=float)
    return np.stack([np.ones_like(t), t, t**2, np.log(t)], axis=-1)


def descent_altitude_eq17(coef, time_n):
    """Eq. (17): h = a11 + b11 t + c11 t^2 + d11 ln t (normalised)."""
    return descent_altitude_design(time_n) @ np.asarray(coef, dtype=float)


def descent_rate_eq18(coef, time_n):
    """Eq. (18): dh/dt = b11 + 2 c11 t + d11 / t (normalised; t is time to go)."""
    _, b, c, d = np.asarray(coef, dtype=float)
    t = np.asarray(time_n, dtype=float)
    return b + 2 * c * t + d / t


@dataclass
class PaperClimbAltitude:
    """Eq. (14) fitted to a climb table; rates by Eq. (15)."""

    coef: np.ndarray
    weight_range_kg: tuple[float, float]
    time_range_min: tuple[float, float]
    altitude_range_ft: tuple[float, float]
    kind = "paper"

    @classmethod
    def fit(cls, table, spec, settings, progress=None):
        w, t, h = table["weight_kg"], table["time_min"], table["altitude_ft"]
        X = climb_altitude_design(w * W_SCALE, t * T_SCALE)
        fit = fitting.fit_linear(X, h * H_SCALE, CLIMB_NAMES, spec, settings, progress,
                                 "altitude_climb")
        model = cls(fit.coef, _range(w), _range(t), _range(h))
        return model, fit

    def altitude_ft(self, time_min, weight_kg, allow_extrapolation=False):
        t = _check("time", time_min, *self.time_range_min, allow_extrapolation, "min")
        w = _check("weight", weight_kg, *self.weight_range_kg, allow_extrapolation, "kg")
        return climb_altitude_eq14(self.coef, w * W_SCALE, t * T_SCALE) / H_SCALE

    def roc_at(self, weight_kg, altitude_ft, time_min, allow_extrapolation=False):
        """Rate of climb [ft/min] at a table point: Eq. (15) at its tabulated time."""
        t = _check("time", time_min, *self.time_range_min, allow_extrapolation, "min")
        w = _check("weight", weight_kg, *self.weight_range_kg, allow_extrapolation, "kg")
        return climb_rate_eq15(self.coef, w * W_SCALE, t * T_SCALE) * RATE_FT_MIN

    def record(self) -> dict:
        return {"form": "paper", "equation": "14 (rate: 15)",
                "expression": "h = a9 + b9 W + c9 t + d9 W t + e9 t^2 + f9 W t^2 + g9 ln(t)",
                "normalisation": {"altitude_ft": H_SCALE, "weight_kg": W_SCALE,
                                  "time_min": T_SCALE},
                "coefficients": _coefficients(CLIMB_NAMES, self.coef), "valid": _valid(self)}


@dataclass
class PaperDescentAltitude:
    """Eq. (17) fitted to a descent table; rates by Eq. (18)."""

    coef: np.ndarray
    time_range_min: tuple[float, float]
    altitude_range_ft: tuple[float, float]
    kind = "paper"

    @classmethod
    def fit(cls, table, spec, settings, progress=None):
        t, h = table["time_min"], table["altitude_ft"]
        X = descent_altitude_design(t * T_SCALE)
        fit = fitting.fit_linear(X, h * H_SCALE, DESCENT_NAMES, spec, settings, progress,
                                 "altitude_descent")
        return cls(fit.coef, _range(t), _range(h)), fit

    def altitude_ft(self, time_min, weight_kg=None, allow_extrapolation=False):
        t = _check("time", time_min, *self.time_range_min, allow_extrapolation, "min")
        return descent_altitude_eq17(self.coef, t * T_SCALE) / H_SCALE

    def roc_at(self, weight_kg, altitude_ft, time_min, allow_extrapolation=False):
        """Rate of descent [ft/min, positive down]: Eq. (18) at the tabulated time to go."""
        t = _check("time", time_min, *self.time_range_min, allow_extrapolation, "min")
        return descent_rate_eq18(self.coef, t * T_SCALE) * RATE_FT_MIN

    def record(self) -> dict:
        return {"form": "paper", "equation": "17 (rate: 18)",
                "expression": "h = a11 + b11 t + c11 t^2 + d11 ln(t)",
                "normalisation": {"altitude_ft": H_SCALE, "time_min": T_SCALE},
                "coefficients": _coefficients(DESCENT_NAMES, self.coef), "valid": _valid(self)}


# --- improved: t(h, W) in two pieces, continuous at the crossover ------------------------


@dataclass
class PiecewiseTime:
    """Time [min] as a function of altitude (and weight), split at the crossover.

    Below the crossover ``h_x``: ``t = sum c_ij T_i(u) T_j(v)`` with ``u`` the
    altitude and ``v`` the weight mapped onto [-1, 1]. Above it:
    ``t = t_below(h_x, W) + sum d_kj s^k T_j(v)``, ``s = (h - h_x) / (h_hi - h_x)``,
    so t is continuous at h_x while dt/dh may jump. Descent tables (one weight)
    use ``weight_degree = 0``.
    """

    coef: np.ndarray
    crossover_ft: float
    altitude_range_ft: tuple[float, float]
    weight_range_kg: tuple[float, float]
    time_range_min: tuple[float, float]
    low_degree: int
    high_degree: int
    weight_degree: int
    sign: float = 1.0  # +1 climb (time grows with h); also +1 for time-to-descend
    kind = "improved"

    @property
    def names(self) -> list[str]:
        return _piecewise_names(self.low_degree, self.high_degree, self.weight_degree)

    def _uv(self, h_ft, w_kg):
        lo, hi = self.altitude_range_ft
        hx = min(max(self.crossover_ft, lo), hi)
        u = 2.0 * (np.minimum(h_ft, hx) - lo) / (hx - lo) - 1.0
        wl, wh = self.weight_range_kg
        v = np.zeros_like(h_ft) if wh <= wl else 2.0 * (w_kg - wl) / (wh - wl) - 1.0
        s = np.maximum(h_ft - hx, 0.0) / max(hi - hx, 1.0)
        return u, v, s, hx

    def design(self, h_ft, w_kg, derivative=False) -> np.ndarray:
        """Design matrix of t (or of dt/dh [normalised t per ft] with ``derivative``)."""
        h = np.asarray(h_ft, dtype=float)
        w = np.broadcast_to(np.asarray(w_kg, dtype=float), h.shape)
        u, v, s, hx = self._uv(h, w)
        lo, hi = self.altitude_range_ft
        tv = cheb.chebvander(v, self.weight_degree)  # (n, J+1)
        below = h < hx
        if derivative:
            tu = _chebvander_derivative(u, self.low_degree) * (2.0 / (hx - lo))
            tu = np.where(below[:, None], tu, 0.0)
            sk = _columns([k * s ** (k - 1) for k in range(1, self.high_degree + 1)], h.size)
            sk = np.where(below[:, None], 0.0, sk / max(hi - hx, 1.0))
        else:
            tu = cheb.chebvander(u, self.low_degree)
            sk = _columns([s**k for k in range(1, self.high_degree + 1)], h.size)
        low = (tu[:, :, None] * tv[:, None, :]).reshape(h.size, -1)
        high = (sk[:, :, None] * tv[:, None, :]).reshape(h.size, -1)
        return np.concatenate([low, high], axis=1)

    def time_min(self, altitude_ft, weight_kg=None, allow_extrapolation=False):
        h, w = self._inputs(altitude_ft, weight_kg, allow_extrapolation)
        return (self.design(h.ravel(), w.ravel()) @ self.coef).reshape(h.shape) / T_SCALE

    def dt_dh_min_ft(self, altitude_ft, weight_kg=None, allow_extrapolation=False):
        """dt/dh [min/ft]: one side of the crossover each (the upper at h_x itself)."""
        h, w = self._inputs(altitude_ft, weight_kg, allow_extrapolation)
        d = self.design(h.ravel(), w.ravel(), derivative=True) @ self.coef
        return d.reshape(h.shape) / T_SCALE

    def roc_at(self, weight_kg, altitude_ft, time_min=None, allow_extrapolation=False):
        """Rate of climb (or of descent, positive down) [ft/min] at (W, h)."""
        return 1.0 / self.dt_dh_min_ft(altitude_ft, weight_kg, allow_extrapolation)

    def altitude_ft(self, time_min, weight_kg=None, allow_extrapolation=False):
        """Inverse of :meth:`time_min` by bisection (t is monotone in h)."""
        t = np.asarray(time_min, dtype=float)
        w = self._weight(weight_kg, t.shape)
        lo = np.full(t.shape, self.altitude_range_ft[0])
        hi = np.full(t.shape, self.altitude_range_ft[1])
        if allow_extrapolation:
            span = hi - lo
            lo, hi = lo - 0.5 * span, hi + 0.5 * span
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self.time_min(mid, w, True) < t
            lo = np.where(below, mid, lo)
            hi = np.where(below, hi, mid)
        return 0.5 * (lo + hi)

    def _weight(self, weight_kg, shape):
        if weight_kg is None:
            return np.full(shape, self.weight_range_kg[0])
        return np.broadcast_to(np.asarray(weight_kg, dtype=float), shape)

    def _inputs(self, altitude_ft, weight_kg, allow):
        h = _check("altitude", altitude_ft, *self.altitude_range_ft, allow, "ft")
        w = self._weight(weight_kg, h.shape)
        if self.weight_degree > 0:
            _check("weight", w, *self.weight_range_kg, allow, "kg")
        return h, np.asarray(w, dtype=float)

    @classmethod
    def fit(cls, table, crossover_ft, spec, settings, progress=None, model="altitude_climb",
            low_degree=4, high_degree=2, use_weight=True):
        h, t = table["altitude_ft"], table["time_min"]
        w = table.get("weight_kg")
        if not use_weight or w is None or np.ptp(w) == 0:
            # A descent table is one trajectory: its weight column (if any) is not a
            # second variable of the model, as in the paper's Eq. (17).
            w = np.zeros_like(h)
            weight_degree = 0
        else:
            weight_degree = 2
        hx_in_range = h.min() < crossover_ft < h.max()
        n_above = int(np.count_nonzero(np.unique(h) > crossover_ft))
        high_degree = min(high_degree, n_above) if hx_in_range else 0
        if not hx_in_range:
            crossover_ft = float(h.max())
        proto = cls(np.zeros(0), float(crossover_ft), _range(h), _range(w), _range(t),
                    low_degree, high_degree, weight_degree)
        X = proto.design(h, w)
        fit = fitting.fit_linear(X, t * T_SCALE, proto.names, spec, settings, progress, model)
        proto.coef = fit.coef
        return proto, fit

    def record(self) -> dict:
        return {
            "form": "improved",
            "equation": "t(h, W): Chebyshev below the crossover, power series above, "
            "continuous at the crossover",
            "normalisation": {"time_min": T_SCALE},
            "coefficients": _coefficients(self.names, self.coef),
            "crossover_ft": self.crossover_ft,
            "degrees": {"low": self.low_degree, "high": self.high_degree,
                        "weight": self.weight_degree},
            "valid": _valid(self),
        }


def _columns(cols, n) -> np.ndarray:
    """Stack 1-D columns into (n, k); (n, 0) for none (no points above the crossover)."""
    return np.stack(cols, -1) if cols else np.zeros((n, 0))


def _piecewise_names(low, high, wdeg):
    names = [f"c{i}{j}" for i in range(low + 1) for j in range(wdeg + 1)]
    return names + [f"d{k}{j}" for k in range(1, high + 1) for j in range(wdeg + 1)]


def _chebvander_derivative(u, degree):
    cols = []
    for i in range(degree + 1):
        e = np.zeros(degree + 1)
        e[i] = 1.0
        cols.append(cheb.chebval(u, cheb.chebder(e)) if i > 0 else np.zeros_like(u))
    return np.stack(cols, axis=-1)


def _range(x) -> tuple[float, float]:
    x = np.asarray(x, dtype=float)
    return (float(x.min()), float(x.max()))


def _coefficients(names, coef) -> dict[str, float]:
    return dict(zip(names, map(float, coef), strict=True))


def _valid(model) -> dict[str, list[float]]:
    """A record's fitted ranges: those of weight, time and altitude that ``model`` has."""
    return {key: list(getattr(model, attr)) for key, attr in (
        ("weight_kg", "weight_range_kg"), ("time_min", "time_range_min"),
        ("altitude_ft", "altitude_range_ft")) if hasattr(model, attr)}


def from_record(record: dict):
    """Rebuild a fitted altitude model from its JSON record."""
    v = record["valid"]
    names = list(record["coefficients"])
    coef = np.array([record["coefficients"][n] for n in names])
    if record["form"] == "improved":
        d = record["degrees"]
        return PiecewiseTime(coef, record["crossover_ft"], tuple(v["altitude_ft"]),
                             tuple(v["weight_kg"]), tuple(v["time_min"]), d["low"], d["high"],
                             d["weight"])
    if names == CLIMB_NAMES:
        return PaperClimbAltitude(coef, tuple(v["weight_kg"]), tuple(v["time_min"]),
                                  tuple(v["altitude_ft"]))
    return PaperDescentAltitude(coef, tuple(v["time_min"]), tuple(v["altitude_ft"]))
