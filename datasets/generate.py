"""Generate the reference "flight-manual" tables and their truth from openap 2.6.2.

Run as ``python datasets/generate.py [--out DIR] [--case NAME ...]`` (``make datasets``;
every case by default: B737-400, A320 and the altitude-only-thrust B737); needs the
``datasets`` extra (``pip install .[datasets]``, which pins ``openap==2.6.2``).
Deterministic: the same openap/numpy give bit-identical Parquet files. Every
choice made here is documented in ``datasets/README.md``.

Units: SI inside (m, s, kg, N, m/s); openap's own arguments are kt, ft, ft/min
and kg, converted with openap's constants (``openap.aero.kts``, ``.ft``,
``.fpm``) so that openap receives back exactly the SI value computed here.
Table columns are converted with the exact international factors.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from importlib.metadata import version
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

OPENAP_VERSION = "2.6.2"

# Exact unit factors for the table columns.
FT_M = 0.3048
KT_M_S = 1852.0 / 3600.0
LBF_N = 4.4482216152605
NM_M = 1852.0
G0 = 9.80665  # openap's g0, used by its lift equation too

# B737-400 case (OpenAP type B734). The module-level names are that case's values;
# every case, this one included, is a ``Spec`` in ``CASES`` below.
AC = "B734"
ENGINE = "CFM56-3B-2"
CLIMB_START_FT = 1500.0
CLIMB_CAS_LOW_KT = 250.0
CLIMB_CAS_KT = 280.0
CLIMB_MACH = 0.74
ACCEL_ALT_FT = 10000.0
CLIMB_LEVELS_FT = np.arange(10000.0, 36000.0 + 1.0, 1000.0)  # 27 levels
CLIMB_WEIGHTS_KG = np.arange(37500.0, 62500.0 + 1.0, 2500.0)  # 11 weights
DESCENT_TOP_FT = 37000.0
DESCENT_END_FT = 1500.0
DESCENT_MACH = 0.74
DESCENT_CAS_KT = 250.0
DESCENT_MASS_KG = 50000.0  # at top of descent; idle fuel burn included
DESCENT_LEVELS_FT = np.arange(10000.0, 37000.0 + 1.0, 1000.0)  # 28 levels
H_TROP_M = 11000.0

# Integration: fixed-step classical RK4, altitude as the independent variable
# (so that every table level and the crossover are hit exactly), velocity as the
# independent variable of the level acceleration.
STEP_FT = 100.0  # largest altitude step (each interval is split evenly)
STEP_ACCEL_M_S = 0.5  # largest TAS step of the level acceleration
EDGE_M = 1e-7  # stage altitudes are kept this far inside each interval

# OpenAP's climb thrust depends on the rate of climb. A maximum-climb rating does not
# (it is a function of Mach, altitude and temperature), and no manual's tables show such
# a dependence, so every generated climb (trajectories, level accelerations and the truth
# grid) uses OpenAP's climb thrust at one fixed reference rate of climb: thrust truth is a
# function of the state. The JT9D-7A reference-engine grid keeps OpenAP's level-flight rate.
JT9D_GRID_ROC_FT_MIN = 0.0
CLIMB_THRUST_REF_ROC_FT_MIN = 2000.0
TRUTH_GRID_ROC_FT_MIN = CLIMB_THRUST_REF_ROC_FT_MIN
# The altitude-only thrust law (a case's ``thrust_law: "altitude_only"``): BADA 3's jet
# maximum-climb form T = C1 (1 - h/C2 + C3 h^2), h in ft, least-squares fitted to the
# state law along the case's climb schedule every ALT_LAW_STEP_FT; idle a fixed fraction
# of it (the mean of OpenAP's idle / climb ratio along the descent schedule).
ALT_LAW_STEP_FT = 500.0

# JT9D-7A figures (FAA TCDS E20EA; Svoboda's turbofan database) fed into
# OpenAP's turbofan thrust model in place of an engine-table row.
JT9D7A = {
    "max_thrust_lbf": 46150.0,
    "bpr": 5.1,
    "cruise_thrust_lbf": 10830.0,
    "cruise_mach": 0.85,
    "cruise_alt_ft": 35000.0,
}
JT9D_HOST = ("B744", "JT9D-7F")  # openap Thrust object whose figures are replaced
JT9D_MAX_CAS_KT = 500.0  # faster grid points are dropped (far beyond the 747's VMO)



class Spec(NamedTuple):
    """One generated aircraft case: everything aircraft-specific in this script.

    (A NamedTuple, not a dataclass: tests load this file with importlib without
    registering it in sys.modules, which dataclasses need.)"""

    folder: str  # output folder under datasets/
    name: str  # for aircraft.yaml
    ac: str  # openap typecode
    engine: str  # openap engine name
    climb_start_ft: float
    climb_cas_low_kt: float
    climb_cas_kt: float
    climb_mach: float
    accel_alt_ft: float  # level acceleration low_cas -> cas here
    climb_levels_ft: np.ndarray
    climb_weights_kg: np.ndarray
    descent_top_ft: float
    descent_end_ft: float
    descent_mach: float
    descent_cas_kt: float
    descent_low_cas_kt: float  # below decel_alt_ft; a level idle deceleration if != cas
    decel_alt_ft: float
    descent_mass_kg: float
    descent_levels_ft: np.ndarray
    t_top_heaviest_min: tuple[float, float]  # sanity range: heaviest weight, top level
    # More idle descents for training, as a manual gives them: ((mass at top of descent
    # [kg], mach, cas_kt, low_cas_kt), ...), each written as descent-<tag>.parquet.
    extra_descents: tuple = ()
    thrust_law: str = "openap"  # "openap" (at the reference rate) | "altitude_only"
    offtable: bool = True  # held-out tables (OFFTABLE) for this case
    # Issue 25's extra training climbs and held-out set of an aircraft outside the module's
    # tables (bench/independent_check.py); None: TRAINING_CLIMBS / OFFTABLE / OFFTABLE_ISA
    # of the folder, as for every bundled case.
    training_climbs: tuple | None = None  # TRAINING_CLIMBS' entry form
    offtable_set: tuple | None = None  # an OffTable
    offtable_isa_weights_kg: tuple | None = None


B737 = Spec(
    folder="b737-400", name="Boeing 737-400 (OpenAP B734)", ac=AC, engine=ENGINE,
    climb_start_ft=CLIMB_START_FT, climb_cas_low_kt=CLIMB_CAS_LOW_KT,
    climb_cas_kt=CLIMB_CAS_KT, climb_mach=CLIMB_MACH, accel_alt_ft=ACCEL_ALT_FT,
    climb_levels_ft=CLIMB_LEVELS_FT, climb_weights_kg=CLIMB_WEIGHTS_KG,
    descent_top_ft=DESCENT_TOP_FT, descent_end_ft=DESCENT_END_FT, descent_mach=DESCENT_MACH,
    descent_cas_kt=DESCENT_CAS_KT, descent_low_cas_kt=DESCENT_CAS_KT, decel_alt_ft=10000.0,
    descent_mass_kg=DESCENT_MASS_KG, descent_levels_ft=DESCENT_LEVELS_FT,
    t_top_heaviest_min=(25.0, 45.0),
    extra_descents=((45000.0, 0.74, 250.0, 250.0), (50000.0, 0.70, 290.0, 250.0),
                    (45000.0, 0.70, 290.0, 250.0)),
)

# Airbus A320-214 (OpenAP type A320, its default engine CFM56-5B4).
A320 = Spec(
    folder="a320", name="Airbus A320 (OpenAP A320)", ac="A320", engine="CFM56-5B4",
    climb_start_ft=1500.0, climb_cas_low_kt=250.0, climb_cas_kt=300.0, climb_mach=0.78,
    accel_alt_ft=10000.0,
    climb_levels_ft=np.arange(10000.0, 36000.0 + 1.0, 1000.0),  # 27 levels
    climb_weights_kg=np.arange(50000.0, 72500.0 + 1.0, 2500.0),  # 10 weights
    descent_top_ft=37000.0, descent_end_ft=1500.0, descent_mach=0.78, descent_cas_kt=280.0,
    descent_low_cas_kt=250.0, decel_alt_ft=10000.0, descent_mass_kg=60000.0,
    descent_levels_ft=np.arange(10000.0, 37000.0 + 1.0, 1000.0),  # 28 levels
    t_top_heaviest_min=(20.0, 45.0),
    extra_descents=((56000.0, 0.78, 280.0, 250.0), (60000.0, 0.74, 260.0, 250.0),
                    (56000.0, 0.74, 260.0, 250.0)),
)

# The B737-400 airframe with an engine whose thrust has no Mach dependence at all (BADA 3's
# altitude-only jet law), one climb and one descent table: a case from another
# performance-model family, to check that the identification does not need the reference
# engine's Mach dependence to be right.
B737_ALT = B737._replace(folder="b737-alt-thrust",
                         name="Boeing 737-400 airframe, altitude-only thrust law (BADA 3 form)",
                         extra_descents=(), thrust_law="altitude_only")

CASES = {c.folder: c for c in (B737, A320, B737_ALT)}

GRID_MACH = np.round(np.arange(19) * 0.05, 10)  # 0..0.9
GRID_ALT_FT = np.arange(46) * 1000.0  # 0..45,000 ft
POLAR_MACH = np.round(np.arange(0.30, 0.85 + 1e-9, 0.01), 10)
POLAR_CL = np.round(np.arange(0.05, 1.0 + 1e-9, 0.01), 10)
POLAR_ALT_FT = 30000.0


# --------------------------------------------------------------------------- openap
class StateThrust:
    """OpenAP's climb thrust at the fixed reference rate of climb, so that it is a
    function of the state (TAS, altitude) only; its idle thrust unchanged. Everything else
    is the wrapped ``openap.Thrust``'s."""

    def __init__(self, thrust) -> None:
        self._thrust = thrust

    def __getattr__(self, name):
        return getattr(self._thrust, name)

    def climb(self, tas_kt, alt_ft, roc_ft_min=None):
        """Total maximum climb thrust [N]; ``roc_ft_min`` is ignored (see above)."""
        return self._thrust.climb(tas_kt, alt_ft, CLIMB_THRUST_REF_ROC_FT_MIN)

    def descent_idle(self, tas_kt, alt_ft):
        return self._thrust.descent_idle(tas_kt, alt_ft)


class AltitudeOnlyThrust(StateThrust):
    """BADA 3's jet maximum climb thrust, ``C1 (1 - h/C2 + C3 h^2)`` (h in ft), and idle
    a fixed fraction of it: no Mach (or speed) dependence at all. The coefficients are a
    least-squares fit of the state law along the case's climb schedule (ALT_LAW_STEP_FT)."""

    def __init__(self, thrust, spec: Spec) -> None:
        super().__init__(thrust)
        state = StateThrust(thrust)
        h = np.arange(spec.climb_start_ft, spec.climb_levels_ft[-1] + 1.0, ALT_LAW_STEP_FT)
        v = along_schedule_tas(h, spec.climb_cas_low_kt, spec.climb_cas_kt, spec.climb_mach,
                               spec.accel_alt_ft, low_at_transition=True)
        t = np.asarray(state.climb(_kt(v), h), dtype=float)
        # T = C1 - (C1/C2) h + C1 C3 h^2 is a quadratic a + b h + c h^2 in h.
        c, b, a = np.polyfit(h, t, 2)
        self.law = {"c1_n": float(a), "c2_ft": float(-a / b), "c3_per_ft2": float(c / a)}
        hd = np.arange(spec.descent_end_ft, spec.descent_top_ft + 1.0, ALT_LAW_STEP_FT)
        v = _kt(along_schedule_tas(hd, spec.descent_low_cas_kt, spec.descent_cas_kt,
                                   spec.descent_mach, spec.decel_alt_ft,
                                   low_at_transition=False))
        ratio = (np.asarray(state.descent_idle(v, hd), dtype=float)
                 / np.asarray(state.climb(v, hd), dtype=float))
        self.idle_fraction = float(np.mean(ratio))

    def _law(self, alt_ft):
        k = self.law
        h = np.asarray(alt_ft, dtype=float)
        return k["c1_n"] * (1.0 - h / k["c2_ft"] + k["c3_per_ft2"] * h * h)

    def climb(self, tas_kt, alt_ft, roc_ft_min=None):
        return self._law(alt_ft) * np.ones_like(np.asarray(tas_kt, dtype=float))

    def descent_idle(self, tas_kt, alt_ft):
        return self.idle_fraction * self.climb(tas_kt, alt_ft)


def along_schedule_tas(alt_ft, low_cas_kt, cas_kt, mach, transition_ft,
                       low_at_transition: bool) -> np.ndarray:
    """TAS [m/s] along a low CAS / CAS / Mach schedule. ``low_at_transition``: the
    transition level itself flies the low CAS (a climb, before its level acceleration)
    or the upper one (a descent, before its level deceleration)."""
    h = np.asarray(alt_ft, dtype=float)
    hx = crossover_ft(None, cas_kt, mach)
    low = schedule_tas(("cas", low_cas_kt * KT_M_S), h * FT_M)[0]
    upper = schedule_tas(("cas", cas_kt * KT_M_S), h * FT_M)[0]
    above = schedule_tas(("mach", mach), h * FT_M)[0]
    below = h <= transition_ft if low_at_transition else h < transition_ft
    return np.where(below, low, np.where(h <= hx, upper, above))


class OpenAP:
    """The openap objects used, created once."""

    def __init__(self, spec: Spec = B737) -> None:
        import warnings

        import openap
        from openap import aero

        got = version("openap")
        if got != OPENAP_VERSION:
            raise SystemExit(f"openap=={OPENAP_VERSION} is required, found {got}")
        self.aero = aero
        ac, eng = spec.ac, spec.engine
        self.prop = openap.prop.aircraft(ac)
        raw = openap.Thrust(ac=ac, eng=eng)
        self.thrust = (AltitudeOnlyThrust(raw, spec) if spec.thrust_law == "altitude_only"
                       else StateThrust(raw))
        with warnings.catch_warnings():
            # openap warns that its wave-drag term is "experimental"; it is used on purpose.
            warnings.filterwarnings("ignore", message=".*[Ww]ave drag is experimental")
            self.drag = openap.Drag(ac=ac, wave_drag=True)
        self.fuel = openap.FuelFlow(ac=ac, eng=eng)
        self.n_eng = int(self.thrust.eng_number)
        self.wing_area = float(self.prop["wing"]["area"])
        # openap's Drag.clean uses t/c = 0.12 (Obert 2009) where its aircraft data has none.
        tc = self.prop["wing"]["t/c"]
        self.tc_default = tc is None
        self.tc = 0.12 if tc is None else tc


def _kt(v_m_s):
    """m/s -> kt with openap's factor, for openap's arguments."""
    from openap import aero

    return v_m_s / aero.kts


def _fpm(v_m_s):
    from openap import aero

    return v_m_s / aero.fpm


# ------------------------------------------------------------------ ISA schedule
# openap's ISA: T = T0 + beta h, rho = rho0 (T/T0)^N in the troposphere, so
# p = rho R T is proportional to T^(N+1); rho and p decay with scale height HS above.
_N_OPENAP = 4.256848030018761
_HS_OPENAP = 6341.552161


def _dlnp_dh(h_m):
    from openap import aero

    T = aero.temperature(h_m)
    return np.where(h_m < H_TROP_M, (_N_OPENAP + 1.0) * aero.beta / T, -1.0 / _HS_OPENAP)


def schedule_tas(branch, h_m):
    """TAS [m/s] and dV/dh [1/s] along a constant-CAS or constant-Mach branch."""
    from openap import aero

    kind, value = branch
    h_m = np.asarray(h_m, dtype=float)
    if kind == "mach":
        a = aero.vsound(h_m)
        dT = np.where(h_m < H_TROP_M, aero.beta, 0.0)
        return value * a, value * aero.gamma * aero.R * dT / (2.0 * a)
    cas = value
    v = aero.cas2tas(cas, h_m)
    p, _, T = aero.atmos(h_m)
    qc = aero.p0 * ((1.0 + aero.rho0 * cas * cas / (7.0 * aero.p0)) ** 3.5 - 1.0)
    r = qc / p
    u = (1.0 + r) ** (2.0 / 7.0)
    dT = np.where(h_m < H_TROP_M, aero.beta, 0.0)
    # V^2 = 7 R T (u - 1) with qc fixed: differentiate T and u = (1 + qc/p)^(2/7).
    du_dh = -(2.0 / 7.0) * (1.0 + r) ** (-5.0 / 7.0) * r * _dlnp_dh(h_m)
    dv2 = 7.0 * aero.R * (dT * (u - 1.0) + T * du_dh)
    return v, dv2 / (2.0 * v)


def check_schedule_derivative(spec: Spec = B737) -> float:
    """Largest relative difference of the analytic dV/dh and a central difference."""
    worst = 0.0
    branches = [("cas", spec.climb_cas_low_kt * KT_M_S), ("cas", spec.climb_cas_kt * KT_M_S),
                ("mach", spec.climb_mach), ("mach", spec.descent_mach),
                ("cas", spec.descent_cas_kt * KT_M_S), ("cas", spec.descent_low_cas_kt * KT_M_S)]
    for branch in dict.fromkeys(branches):
        h = np.linspace(500.0, 10900.0, 40)
        _, d = schedule_tas(branch, h)
        num = (schedule_tas(branch, h + 0.5)[0] - schedule_tas(branch, h - 0.5)[0]) / 1.0
        worst = max(worst, float(np.max(np.abs(num / d - 1.0))))
    if worst > 1e-6:
        raise RuntimeError(f"dV/dh check failed: {worst:.2e}")
    return worst


# --------------------------------------------------------------------- point model
def point(oa: OpenAP, h_m, branch, mass, mode, roc0=None):
    """Steady-schedule state at altitude ``h_m`` for masses ``mass`` [kg].

    Solves roc = (T(roc) - D(gamma)) V / (m g X) by fixed-point iteration: openap's
    climb thrust depends on the rate of climb and its drag on the path angle,
    sin(gamma) = roc / V. ``mode`` is "climb" (max climb thrust) or "idle".
    """
    mass = np.asarray(mass, dtype=float)
    h = np.full_like(mass, float(h_m))
    ha = h
    v, dvdh = schedule_tas(branch, ha)
    x = 1.0 + v / G0 * dvdh
    tas_kt = _kt(v)
    alt_ft = ha / FT_M
    roc = np.full_like(mass, 10.0 if mode == "climb" else -10.0) if roc0 is None else roc0
    if mode == "idle":
        thrust = oa.thrust.descent_idle(tas_kt, alt_ft)
    for _ in range(200):
        sin_g = roc / v
        # openap converts vs to the path angle with arctan2(vs, V): pass V tan(gamma).
        vs_fpm = _fpm(v * sin_g / np.sqrt(1.0 - sin_g**2))
        if mode == "climb":
            thrust = oa.thrust.climb(tas_kt, alt_ft, _fpm(roc))
        drag = oa.drag.clean(mass, tas_kt, alt_ft, vs=vs_fpm)
        new = (thrust - drag) * v / (mass * G0 * x)
        done = np.max(np.abs(new - roc)) < 1e-11
        roc = new
        if done:
            break
    else:
        raise RuntimeError("rate-of-climb iteration did not converge")
    sin_g = roc / v
    cos_g = np.sqrt(1.0 - sin_g**2)
    if mode == "climb":
        thrust = oa.thrust.climb(tas_kt, alt_ft, _fpm(roc))
    vs_fpm = _fpm(v * sin_g / cos_g)
    drag = oa.drag.clean(mass, tas_kt, alt_ft, vs=vs_fpm)
    rho = oa.aero.density(ha)
    qs = 0.5 * rho * v**2 * oa.wing_area
    cl = mass * G0 * cos_g / qs
    cl_openap, _ = oa.drag._cl(mass, tas_kt, alt_ft, vs_fpm)
    if np.max(np.abs(np.asarray(cl_openap) / cl - 1.0)) > 1e-12:
        raise RuntimeError("lift coefficient differs from openap's")
    return {
        "tas": v,
        "roc": roc,
        "x": x,
        "cos_g": cos_g,
        # openap returns a scalar for one-element input: broadcast back.
        "thrust": np.asarray(thrust, dtype=float) * np.ones_like(mass),
        "drag": np.asarray(drag, dtype=float) * np.ones_like(mass),
        "ff": np.asarray(oa.fuel.at_thrust(thrust), dtype=float) * np.ones_like(mass),
        "cl": cl,
        "cd": np.asarray(drag, dtype=float) / qs,
        "mach": v / oa.aero.vsound(ha),
    }


def rk4(f, s0, s1, y, n):
    """Classical RK4 from s0 to s1 in n equal steps; f(s, y) -> dy/ds."""
    ds = (s1 - s0) / n
    for i in range(n):
        s = s0 + i * ds
        k1 = f(s, y)
        k2 = f(s + ds / 2, y + ds / 2 * k1)
        k3 = f(s + ds / 2, y + ds / 2 * k2)
        k4 = f(s + ds, y + ds * k3)
        y = y + ds / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def climb_rhs(oa, branch, mode, lo_m, hi_m):
    """d(t, m, x)/dh along a schedule branch; stages kept inside [lo, hi]."""

    last = {}  # warm start of the rate-of-climb iteration (converged to 1e-11 m/s anyway)

    def f(h, y):
        hq = min(max(h, lo_m + EDGE_M), hi_m - EDGE_M)
        s = point(oa, hq, branch, y[1], mode, last.get("roc"))
        last["roc"] = s["roc"]
        inv = 1.0 / s["roc"]
        return np.stack([inv, -s["ff"] * inv, s["tas"] * s["cos_g"] * inv])

    return f


def integrate_levels(oa, y, pieces, mode, step_ft):
    """Integrate over altitude; ``pieces`` = [(branch, [h0, h1, ...] in ft)].

    Returns {altitude_ft: state} at every breakpoint (state after the piece that
    ends there is overwritten by the next piece's start, which is the same state).
    """
    out = {}
    for branch, levels in pieces:
        out[levels[0]] = y
        for a, b in zip(levels[:-1], levels[1:], strict=True):
            n = max(1, math.ceil(abs(b - a) / step_ft - 1e-9))
            lo, hi = sorted((a * FT_M, b * FT_M))
            y = rk4(climb_rhs(oa, branch, mode, lo, hi), a * FT_M, b * FT_M, y, n)
            out[b] = y
    return out, y


def level_acceleration(oa, y, alt_ft, v0, v1, step, mode="climb"):
    """Level acceleration at max climb thrust (or deceleration at idle, ``mode="idle"``):
    dV/dt = (T - D)/m, TAS as variable."""
    def f(v, y):
        m = y[1]
        tas_kt = _kt(np.full_like(m, v))
        if mode == "idle":
            thrust = np.asarray(oa.thrust.descent_idle(tas_kt, alt_ft), dtype=float)
        else:
            thrust = np.asarray(oa.thrust.climb(tas_kt, alt_ft, 0.0), dtype=float)
        drag = np.asarray(oa.drag.clean(m, tas_kt, alt_ft, vs=0.0), dtype=float)
        dtdv = m / (thrust - drag)
        ff = np.asarray(oa.fuel.at_thrust(thrust), dtype=float)
        return np.stack([dtdv, -ff * dtdv, v * dtdv])

    n = max(1, math.ceil(abs(v1 - v0) / step - 1e-9))
    return rk4(f, v0, v1, y, n)


# --------------------------------------------------------------------- trajectories
def crossover_ft(oa, cas_kt, mach):
    from openap import aero

    return float(aero.crossover_alt(cas_kt * KT_M_S, mach)) / FT_M


def _grid(a, b, extra=()):
    """Breakpoints from a to b (ft): the 1,000 ft levels in between plus extras."""
    lo, hi = sorted((a, b))
    pts = {a, b, *[x for x in extra if lo < x < hi]}
    pts |= {float(x) for x in np.arange(math.floor(lo / 1000) * 1000, hi, 1000.0) if lo < x < hi}
    return sorted(pts, reverse=bool(a > b))


def climb(oa, sp, step_ft, step_accel):
    """The climb table for all weights at once (vectorised over weights)."""
    hx = crossover_ft(oa, sp.climb_cas_kt, sp.climb_mach)
    nw = len(sp.climb_weights_kg)
    y = np.stack([np.zeros(nw), sp.climb_weights_kg.copy(), np.zeros(nw)])
    low = ("cas", sp.climb_cas_low_kt * KT_M_S)
    cas = ("cas", sp.climb_cas_kt * KT_M_S)
    mach = ("mach", sp.climb_mach)
    _, y = integrate_levels(oa, y, [(low, _grid(sp.climb_start_ft, sp.accel_alt_ft))], "climb",
                            step_ft)
    v0 = float(schedule_tas(low, sp.accel_alt_ft * FT_M)[0])
    v1 = float(schedule_tas(cas, sp.accel_alt_ft * FT_M)[0])
    y_before = y
    y = level_acceleration(oa, y, sp.accel_alt_ft, v0, v1, step_accel)
    accel = {"time_s": y[0] - y_before[0], "fuel_kg": y_before[1] - y[1],
             "distance_m": y[2] - y_before[2]}
    states, _ = integrate_levels(
        oa, y,
        [(cas, _grid(sp.accel_alt_ft, hx)), (mach, _grid(hx, float(sp.climb_levels_ft[-1])))],
        "climb", step_ft,
    )
    rows = []
    for h in sp.climb_levels_ft:
        branch = mach if h > hx else cas
        s = point(oa, h * FT_M, branch, states[h][1], "climb")
        rows.append((h, states[h], s))
    return rows, hx, accel


def descent(oa, sp, step_ft, step_accel=STEP_ACCEL_M_S):
    """The descent table (one mass at top of descent), integrated downwards.

    If the case's CAS above ``decel_alt_ft`` differs from the one below it, the aircraft
    decelerates level at idle at ``decel_alt_ft``; that level's row is taken at the start
    of the deceleration (on the upper CAS), so every row lies on the Mach / CAS part.
    Returns (rows, crossover_ft, deceleration summary or None)."""
    hx = crossover_ft(oa, sp.descent_cas_kt, sp.descent_mach)
    y = np.array([[0.0], [sp.descent_mass_kg], [0.0]])
    mach = ("mach", sp.descent_mach)
    cas = ("cas", sp.descent_cas_kt * KT_M_S)
    decel = None
    if sp.descent_low_cas_kt == sp.descent_cas_kt:
        states, y_end = integrate_levels(
            oa, y,
            [(mach, _grid(sp.descent_top_ft, hx, extra=(H_TROP_M / FT_M,))),
             (cas, _grid(hx, sp.descent_end_ft))],
            "idle", step_ft,
        )
    else:
        low = ("cas", sp.descent_low_cas_kt * KT_M_S)
        states, y = integrate_levels(
            oa, y,
            [(mach, _grid(sp.descent_top_ft, hx, extra=(H_TROP_M / FT_M,))),
             (cas, _grid(hx, sp.decel_alt_ft))],
            "idle", step_ft,
        )
        v0 = float(schedule_tas(cas, sp.decel_alt_ft * FT_M)[0])
        v1 = float(schedule_tas(low, sp.decel_alt_ft * FT_M)[0])
        y_before = y
        y = level_acceleration(oa, y, sp.decel_alt_ft, v0, v1, step_accel, mode="idle")
        decel = {"time_s": y[0] - y_before[0], "fuel_kg": y_before[1] - y[1],
                 "distance_m": y[2] - y_before[2]}
        low_states, y_end = integrate_levels(
            oa, y, [(low, _grid(sp.decel_alt_ft, sp.descent_end_ft))], "idle", step_ft)
        states.update({h: v for h, v in low_states.items() if h < sp.decel_alt_ft})
    rows = []
    for h in sp.descent_levels_ft:
        branch = mach if h > hx else cas
        s = point(oa, h * FT_M, branch, states[h][1], "idle")
        rows.append((h, states[h], y_end, s))
    return rows, hx, decel


# --------------------------------------------------------------------------- tables
def climb_tables(rows, weights):
    cols = {k: [] for k in ("weight_kg", "altitude_ft", "time_min", "tas_kt", "roc_ft_min",
                            "fuel_kg", "distance_nm")}
    truth = {k: [] for k in ("weight_kg", "altitude_ft", "mass_kg", "cl", "cd", "thrust_n",
                             "drag_n", "mach")}
    for iw, w in enumerate(weights):
        for h, y, s in rows:
            cols["weight_kg"].append(w)
            cols["altitude_ft"].append(h)
            cols["time_min"].append(y[0][iw] / 60.0)
            cols["tas_kt"].append(s["tas"][iw] / KT_M_S)
            cols["roc_ft_min"].append(s["roc"][iw] / FT_M * 60.0)
            cols["fuel_kg"].append(w - y[1][iw])
            cols["distance_nm"].append(y[2][iw] / NM_M)
            truth["weight_kg"].append(w)
            truth["altitude_ft"].append(h)
            truth["mass_kg"].append(y[1][iw])
            for k, src in (("cl", "cl"), ("cd", "cd"), ("thrust_n", "thrust"),
                           ("drag_n", "drag"), ("mach", "mach")):
                truth[k].append(s[src][iw])
    return cols, truth


def descent_tables(rows):
    cols = {k: [] for k in ("altitude_ft", "time_min", "weight_kg", "tas_kt", "rod_ft_min")}
    truth = {k: [] for k in ("altitude_ft", "mass_kg", "cl", "cd", "thrust_n", "drag_n",
                             "mach")}
    for h, y, y_end, s in rows:
        cols["altitude_ft"].append(h)
        cols["time_min"].append((y_end[0][0] - y[0][0]) / 60.0)
        cols["weight_kg"].append(y[1][0])
        cols["tas_kt"].append(s["tas"][0] / KT_M_S)
        cols["rod_ft_min"].append(-s["roc"][0] / FT_M * 60.0)
        truth["altitude_ft"].append(h)
        truth["mass_kg"].append(y[1][0])
        for k, src in (("cl", "cl"), ("cd", "cd"), ("thrust_n", "thrust"), ("drag_n", "drag"),
                       ("mach", "mach")):
            truth[k].append(s[src][0])
    return cols, truth


def jt9d_table(oa):
    import openap

    t = openap.Thrust(ac=JT9D_HOST[0], eng=JT9D_HOST[1], force_engine=True)
    t.eng_max_thrust = JT9D7A["max_thrust_lbf"] * LBF_N
    t.eng_bpr = JT9D7A["bpr"]
    t.eng_cruise_thrust = JT9D7A["cruise_thrust_lbf"] * LBF_N
    t.cruise_mach = JT9D7A["cruise_mach"]
    t.cruise_alt = JT9D7A["cruise_alt_ft"]
    m, h = (a.ravel() for a in np.meshgrid(GRID_MACH, GRID_ALT_FT, indexing="ij"))
    v = m * oa.aero.vsound(h * FT_M)
    cas_kt = oa.aero.tas2cas(v, h * FT_M) / KT_M_S
    keep = cas_kt <= JT9D_MAX_CAS_KT
    m, h, v = m[keep], h[keep], v[keep]
    f = np.asarray(t.climb(_kt(v), h, JT9D_GRID_ROC_FT_MIN), dtype=float) / t.eng_number
    return {"mach": m, "altitude_ft": h, "thrust_lbf": f / LBF_N}, t


def thrust_truth(oa):
    m, h = (a.ravel() for a in np.meshgrid(GRID_MACH, GRID_ALT_FT, indexing="ij"))
    tas_kt = _kt(m * oa.aero.vsound(h * FT_M))
    climb_n = np.asarray(oa.thrust.climb(tas_kt, h, TRUTH_GRID_ROC_FT_MIN), dtype=float)
    idle_n = np.asarray(oa.thrust.descent_idle(tas_kt, h), dtype=float)
    return {"mach": m, "altitude_ft": h, "thrust_climb_n": climb_n / oa.n_eng,
            "thrust_idle_n": idle_n / oa.n_eng}


def polar_truth(oa):
    """C_D(M, C_L) from openap's Drag.clean at level flight, checked against its polar."""
    m, cl = (a.ravel() for a in np.meshgrid(POLAR_MACH, POLAR_CL, indexing="ij"))
    res = []
    for alt_ft in (POLAR_ALT_FT, 20000.0):
        h = alt_ft * FT_M
        v = m * oa.aero.vsound(h)
        qs = 0.5 * oa.aero.density(h) * v**2 * oa.wing_area
        mass = cl * qs / G0
        d = np.asarray(oa.drag.clean(mass, _kt(v), alt_ft, vs=0.0), dtype=float)
        res.append(d / qs)
    cd = res[0]
    # openap's clean polar written out (Drag.clean with wave_drag=True, 2.6.2).
    pol = oa.drag.polar["clean"]
    sweep = math.radians(oa.prop["wing"]["sweep"])
    tc = oa.tc
    c = math.cos(sweep)
    mcrit = 0.95 / c - tc / c**2 - 0.1 * cl / c**3 - 0.108
    direct = pol["cd0"] + 20.0 * np.maximum(m - mcrit, 0.0) ** 4 + pol["k"] * cl**2
    diff = max(float(np.max(np.abs(cd - direct))), float(np.max(np.abs(cd - res[1]))))
    if diff > 1e-12:
        raise RuntimeError(f"drag polar check failed: {diff:.2e}")
    return {"mach": m, "cl": cl, "cd": cd}, diff


# ---------------------------------------------------------------------------- output
def write_parquet(path: Path, cols: dict) -> None:
    arrays = [pa.array(np.asarray(v, dtype=np.float64)) for v in cols.values()]
    table = pa.Table.from_arrays(arrays, names=list(cols))
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp, compression="snappy")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def write_yaml(path: Path, data: dict, header: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(header)
        yaml.safe_dump(data, fh, sort_keys=False, default_flow_style=None)
    os.replace(tmp, path)


def _f(x, nd=6):
    return float(round(float(x), nd))


def _kcas_mach_key(cas_kt, mach):
    return f"{cas_kt:g}kcas_m{round(mach * 100):03d}"


def _thrust_record(oa) -> dict:
    """aircraft.yaml's account of the thrust law the tables were flown with."""
    if isinstance(oa.thrust, AltitudeOnlyThrust):
        return {"law": "altitude_only",
                "form": "BADA 3 jet max climb: C1 (1 - h/C2 + C3 h^2), h in ft, total N",
                **{k: float(f"{v:.10g}") for k, v in oa.thrust.law.items()},
                "idle_fraction": _f(oa.thrust.idle_fraction, 8),
                "fitted_to": f"openap Thrust.climb at {CLIMB_THRUST_REF_ROC_FT_MIN:g} ft/min "
                             f"along the climb schedule every {ALT_LAW_STEP_FT:g} ft"}
    return {"law": "openap",
            "form": f"openap Thrust.climb at a fixed reference rate of climb of "
                    f"{CLIMB_THRUST_REF_ROC_FT_MIN:g} ft/min (independent of the actual rate)",
            "reference_roc_ft_min": CLIMB_THRUST_REF_ROC_FT_MIN}


def descent_tag(sp: Spec, mass, mach, cas_kt, low_cas_kt) -> str:
    """File tag of an extra descent: its schedule if not the case's, its mass if not."""
    parts = []
    if (mach, cas_kt, low_cas_kt) != (sp.descent_mach, sp.descent_cas_kt,
                                      sp.descent_low_cas_kt):
        parts.append(_kcas_mach_key(cas_kt, mach))
    if mass != sp.descent_mass_kg:
        parts.append(f"{mass:.0f}kg")
    if not parts:
        raise ValueError(f"{sp.folder}: an extra descent repeats the case's descent")
    return "-".join(parts)


def generate_case(sp: Spec, out: Path, say) -> dict:
    """Write one case's tables and truth under ``out / sp.folder``; return its checks."""
    oa = OpenAP(sp)
    dvdh_err = check_schedule_derivative(sp)
    base = out / sp.folder

    rows, hx_c, accel = climb(oa, sp, STEP_FT, STEP_ACCEL_M_S)
    rows2, _, _ = climb(oa, sp, STEP_FT / 2, STEP_ACCEL_M_S / 2)
    cl_tab, cl_truth = climb_tables(rows, sp.climb_weights_kg)
    cl_tab2, _ = climb_tables(rows2, sp.climb_weights_kg)
    d_climb = {k: float(np.max(np.abs(np.subtract(cl_tab[k], cl_tab2[k]))))
               for k in ("time_min", "roc_ft_min", "fuel_kg", "distance_nm")}
    if d_climb["time_min"] > 0.01:
        raise RuntimeError(f"{sp.folder}: climb not converged: {d_climb}")
    write_parquet(base / "climb.parquet", cl_tab)
    write_parquet(base / "truth" / "climb_weight.parquet", cl_truth)

    drows, hx_d, decel = descent(oa, sp, STEP_FT)
    drows2, _, _ = descent(oa, sp, STEP_FT / 2, STEP_ACCEL_M_S / 2)
    de_tab, de_truth = descent_tables(drows)
    de_tab2, _ = descent_tables(drows2)
    d_desc = {k: float(np.max(np.abs(np.subtract(de_tab[k], de_tab2[k]))))
              for k in ("time_min", "rod_ft_min", "weight_kg")}
    if d_desc["time_min"] > 0.01:
        raise RuntimeError(f"{sp.folder}: descent not converged: {d_desc}")
    write_parquet(base / "descent.parquet", de_tab)
    write_parquet(base / "truth" / "descent_truth.parquet", de_truth)
    extra = {}
    for mass, mach_, cas_, low_ in sp.extra_descents:
        tag = descent_tag(sp, mass, mach_, cas_, low_)
        es = sp._replace(descent_mass_kg=mass, descent_mach=mach_, descent_cas_kt=cas_,
                         descent_low_cas_kt=low_)
        tab, tru = descent_tables(descent(oa, es, STEP_FT)[0])
        tab2, _ = descent_tables(descent(oa, es, STEP_FT / 2, STEP_ACCEL_M_S / 2)[0])
        change = float(np.max(np.abs(np.subtract(tab["time_min"], tab2["time_min"]))))
        if change > 0.01:
            raise RuntimeError(f"{sp.folder} descent-{tag}: not converged ({change:.2e} min)")
        write_parquet(base / f"descent-{tag}.parquet", tab)
        write_parquet(base / "truth" / f"descent_truth-{tag}.parquet", tru)
        extra[tag] = {"file": f"descent-{tag}.parquet", "mass_at_top_kg": mass, "mach": mach_,
                      "cas_kt": cas_, "low_cas_kt": low_,
                      "crossover_ft": _f(crossover_ft(oa, cas_, mach_), 2),
                      "max_time_change_halving_min": float(f"{change:.3g}")}
        say(f"{sp.folder}/descent-{tag}.parquet: {len(tab['time_min'])} rows; "
            f"t({sp.descent_top_ft:,.0f} ft) = {max(tab['time_min']):.3f} min")

    write_parquet(base / "truth" / "thrust.parquet", thrust_truth(oa))
    polar, polar_diff = polar_truth(oa)
    write_parquet(base / "truth" / "drag_polar.parquet", polar)

    # Steps of the rate of climb: at the crossover (CAS -> Mach branch, same
    # thrust segment) and at 30,000 ft (openap's climb-thrust segment 2 -> 3).
    cas = ("cas", sp.climb_cas_kt * KT_M_S)
    mach = ("mach", sp.climb_mach)
    hx_m = hx_c * FT_M
    y30 = next(y for h, y, _ in rows if h == 30000.0)
    m30 = y30[1]
    b30 = mach if 30000.0 > hx_c else cas
    s_seg2 = point(oa, 30000 * FT_M, b30, m30, "climb")
    s_seg3 = point(oa, 30000 * FT_M + 1e-4, b30, m30, "climb")
    # mass at the crossover: re-integrate from the level below it to the crossover
    h_below = math.floor(hx_c / 1000.0) * 1000.0
    y_below = next(y for h, y, _ in rows if h == h_below)
    yx = rk4(climb_rhs(oa, cas, "climb", h_below * FT_M, hx_m), h_below * FT_M, hx_m, y_below,
             math.ceil((hx_c - h_below) / STEP_FT))
    s_cas = point(oa, hx_m, cas, yx[1], "climb")
    s_mach = point(oa, hx_m, mach, yx[1], "climb")

    def pct(a, b):
        r = 100.0 * (np.asarray(a) / np.asarray(b) - 1.0)
        return [_f(r.min(), 3), _f(r.max(), 3)]

    def dfpm(a, b):
        r = (np.asarray(a) - np.asarray(b)) / FT_M * 60.0
        return [_f(r.min(), 1), _f(r.max(), 1)]

    def spans(d):
        return {
            "time_min": [_f(d["time_s"].min() / 60, 4), _f(d["time_s"].max() / 60, 4)],
            "fuel_kg": [_f(d["fuel_kg"].min(), 2), _f(d["fuel_kg"].max(), 2)],
            "distance_nm": [_f(d["distance_m"].min() / NM_M, 3),
                            _f(d["distance_m"].max() / NM_M, 3)],
        }

    checks = {
        "convergence": {
            "climb_step_ft": [STEP_FT, STEP_FT / 2],
            "accel_step_tas_m_s": [STEP_ACCEL_M_S, STEP_ACCEL_M_S / 2],
            "climb_max_abs_diff": {k: float(f"{v:.3g}") for k, v in d_climb.items()},
            "descent_max_abs_diff": {k: float(f"{v:.3g}") for k, v in d_desc.items()},
            "dvdh_analytic_vs_central_difference_max_rel": float(f"{dvdh_err:.3g}"),
            "drag_polar_direct_vs_openap_max_abs": float(f"{polar_diff:.3g}"),
        },
        "crossover_ft": {
            f"climb_{_kcas_mach_key(sp.climb_cas_kt, sp.climb_mach)}": _f(hx_c, 2),
            f"descent_m{round(sp.descent_mach * 100):03d}_{sp.descent_cas_kt:g}kcas":
                _f(hx_d, 2),
        },
        "roc_step_at_crossover": {
            "roc_cas_branch_ft_min": [_f(s_cas["roc"].min() / FT_M * 60, 1),
                                      _f(s_cas["roc"].max() / FT_M * 60, 1)],
            "roc_mach_minus_cas_ft_min": dfpm(s_mach["roc"], s_cas["roc"]),
            "roc_mach_over_cas_percent": pct(s_mach["roc"], s_cas["roc"]),
            "climb_factor_cas": _f(s_cas["x"][0], 5),
            "climb_factor_mach": _f(s_mach["x"][0], 5),
        },
        "thrust_step_at_30000ft": {
            "thrust_seg3_over_seg2_percent": pct(s_seg3["thrust"], s_seg2["thrust"]),
            "roc_seg3_minus_seg2_ft_min": dfpm(s_seg3["roc"], s_seg2["roc"]),
            "roc_seg3_over_seg2_percent": pct(s_seg3["roc"], s_seg2["roc"]),
        },
        f"level_acceleration_{sp.accel_alt_ft:.0f}ft": spans(accel),
    }
    if decel is not None:
        checks[f"descent_level_deceleration_{sp.decel_alt_ft:.0f}ft"] = spans(decel)
    write_yaml(base / "truth" / "checks.yaml", checks,
               "# Written by datasets/generate.py: convergence and model-step measurements.\n")

    eng = oa.prop["engine"]
    descent_schedule = {"top_ft": sp.descent_top_ft, "end_ft": sp.descent_end_ft,
                        "mach": sp.descent_mach, "cas_kt": sp.descent_cas_kt}
    if decel is not None:
        descent_schedule.update({"level_deceleration_ft": sp.decel_alt_ft,
                                 "cas_low_kt": sp.descent_low_cas_kt})
    descent_schedule.update({"crossover_ft": _f(hx_d, 2), "mass_at_top_kg": sp.descent_mass_kg,
                             "thrust": ("idle_fraction x the altitude-only law"
                                        if sp.thrust_law == "altitude_only"
                                        else "openap Thrust.descent_idle"),
                             "fuel_burn": True})
    if extra:
        descent_schedule["training_descents"] = extra
    aircraft = {
        "name": sp.name,
        "openap_version": OPENAP_VERSION,
        "openap_typecode": sp.ac,
        "wing_area_m2": oa.wing_area,
        "wing_span_m": float(oa.prop["wing"]["span"]),
        "sweep_deg": float(oa.prop["wing"]["sweep"]),
        "thickness_to_chord": float(oa.tc),
        "engine": sp.engine,
        "n_engines": oa.n_eng,
        "engine_mount": eng["mount"],
        "engine_max_thrust_n": float(oa.thrust.eng_max_thrust),
        "engine_bpr": float(oa.thrust.eng_bpr),
        "thrust_model_cruise": {"thrust_per_engine_n": float(oa.thrust.eng_cruise_thrust),
                                "mach": float(oa.thrust.cruise_mach),
                                "altitude_ft": float(oa.thrust.cruise_alt)},
        "mass_limits_kg": {k: float(v) for k, v in oa.prop["limits"].items()
                           if k in ("MTOW", "MLW", "OEW", "MFC") and v is not None},
        "drag_polar_clean": {"cd0": float(oa.drag.polar["clean"]["cd0"]),
                             "k": float(oa.drag.polar["clean"]["k"]),
                             "wave_drag": True, "kappa": 0.95},
        "thrust_grid_roc_ft_min": TRUTH_GRID_ROC_FT_MIN,
        "climb_thrust": _thrust_record(oa),
        "climb_schedule": {"start_ft": sp.climb_start_ft, "cas_low_kt": sp.climb_cas_low_kt,
                           "level_acceleration_ft": sp.accel_alt_ft, "cas_kt": sp.climb_cas_kt,
                           "mach": sp.climb_mach, "crossover_ft": _f(hx_c, 2)},
        "descent_schedule": descent_schedule,
        "atmosphere": "ISA (openap.aero), no wind",
    }
    header = f"# Written by datasets/generate.py from openap's {sp.ac} data (see README.md).\n"
    if oa.tc_default:
        header += ("# openap has no t/c for this type: thickness_to_chord is the 0.12 that its\n"
                   "# Drag.clean assumes then (Obert 2009).\n")
    write_yaml(base / "truth" / "aircraft.yaml", aircraft, header)

    top = float(sp.climb_levels_ft[-1])
    w_lo, w_hi = float(sp.climb_weights_kg[0]), float(sp.climb_weights_kg[-1])
    t_top = {w: cl_tab["time_min"][i] for i, w in enumerate(cl_tab["weight_kg"])
             if cl_tab["altitude_ft"][i] == top}
    say(f"{sp.folder} climb: {len(cl_tab['time_min'])} rows; t({top:,.0f} ft) = "
        f"{t_top[w_lo]:.3f} min at {w_lo:,.0f} kg, {t_top[w_hi]:.3f} min at {w_hi:,.0f} kg; roc "
        f"{min(cl_tab['roc_ft_min']):.1f}..{max(cl_tab['roc_ft_min']):.1f} ft/min")
    say(f"{sp.folder} descent: {len(de_tab['time_min'])} rows; t({sp.descent_top_ft:,.0f} ft) = "
        f"{max(de_tab['time_min']):.3f} min, t(10,000 ft) = {min(de_tab['time_min']):.3f} min; "
        f"rod {min(de_tab['rod_ft_min']):.1f}..{max(de_tab['rod_ft_min']):.1f} ft/min")
    say("convergence (step vs step/2): climb", d_climb, "descent", d_desc)
    say(yaml.safe_dump(checks, sort_keys=False))
    lo, hi = sp.t_top_heaviest_min
    if not lo <= t_top[w_hi] <= hi:
        raise RuntimeError(f"{sp.folder}: time to {top:,.0f} ft at {w_hi:,.0f} kg is "
                           f"{t_top[w_hi]:.2f} min")
    return checks



# ------------------------------------------------------------------ off-table (held out)
# Conditions the training tables do not hold, for `apm predict-climb/descent --scenario`:
# never read by any fit. Per case: climb schedules, weights ~10 % of the table's weight
# span below and above it, descent weights and one other descent schedule. All ISA:
# openap 2.6.2's temperature deviation keeps sea-level density fixed instead of the
# pressure at a pressure altitude (its ISA+15 flies 250 KCAS at 10,000 ft at 286.9 kt
# TAS instead of 296.7), so no ISA-deviation table is generated (datasets/README.md).
class OffTable(NamedTuple):
    climb_schedules: tuple  # ((low_cas_kt, cas_kt, mach), ...) at climb_schedule_weights_kg
    climb_schedule_weights_kg: tuple
    climb_weights_kg: tuple  # at the training schedule
    descent_weights_kg: tuple  # top-of-descent masses, training schedule
    descent_schedule: tuple  # (mach, cas_kt, low_cas_kt) at the training descent mass


OFFTABLE = {
    "b737-400": OffTable(
        climb_schedules=((250.0, 300.0, 0.78), (250.0, 260.0, 0.70)),
        climb_schedule_weights_kg=(40000.0, 50000.0, 60000.0),
        climb_weights_kg=(35000.0, 65000.0),
        descent_weights_kg=(42000.0, 58000.0),
        descent_schedule=(0.78, 280.0, 250.0),
    ),
    "a320": OffTable(
        climb_schedules=((250.0, 280.0, 0.74), (250.0, 260.0, 0.70)),
        climb_schedule_weights_kg=(52500.0, 60000.0, 70000.0),
        climb_weights_kg=(47500.0, 75000.0),
        descent_weights_kg=(52000.0, 66000.0),
        descent_schedule=(0.76, 300.0, 250.0),
    ),
}

OFFTABLE["b737-alt-thrust"] = OFFTABLE["b737-400"]  # the same held-out set

# A second climb schedule a manual might also give (not bundled: the bundled manuals have one
# climb schedule). bench/identification.py generates it into a temp folder to measure what it
# adds to the joint identification. Neither schedule nor weights are a held-out condition.
SECOND_CLIMB = {  # (low_cas_kt, cas_kt, mach, weights_kg)
    "b737-400": (250.0, 290.0, 0.76, (42500.0, 52500.0, 62500.0)),
    "a320": (250.0, 290.0, 0.76, (55000.0, 65000.0)),
}


def second_climb(case: str, out: Path) -> tuple[Path, dict]:
    """Write ``out/climb-<schedule>.parquet`` (SECOND_CLIMB's schedule and weights of
    ``case``, flown like climb.parquet); return its path and its schedule (case YAML keys)."""
    low, cas, mach, weights = SECOND_CLIMB[case]
    sp = CASES[case]._replace(climb_cas_low_kt=low, climb_cas_kt=cas, climb_mach=mach,
                              climb_weights_kg=np.array(weights))
    name = f"climb-{_kcas_mach_key(cas, mach)}"
    _offtable(OpenAP(sp), sp, out, name, lambda *a, **k: None)
    return out / f"{name}.parquet", _schedule_entry(low, cas, mach, sp.accel_alt_ft)


def _offtable(oa, sp: Spec, base: Path, name: str, say, phase: str = "climb"
              ) -> tuple[dict, float]:
    """One held-out table, integrated at the generator's steps and at half of them (the
    largest time change is its convergence)."""
    tabs = []
    for k in (1, 2):  # descent's default accel step is the same STEP_ACCEL_M_S
        if phase == "climb":
            rows, _, _ = climb(oa, sp, STEP_FT / k, STEP_ACCEL_M_S / k)
            tabs.append(climb_tables(rows, sp.climb_weights_kg)[0])
        else:
            rows, _, _ = descent(oa, sp, STEP_FT / k, STEP_ACCEL_M_S / k)
            tabs.append(descent_tables(rows)[0])
    tab = tabs[0]
    change = float(np.max(np.abs(np.subtract(tab["time_min"], tabs[1]["time_min"]))))
    if change > 0.01:
        raise RuntimeError(f"{sp.folder} {name}: {phase} not converged ({change:.2e} min)")
    write_parquet(base / f"{name}.parquet", tab)
    say(f"{sp.folder}/offtable/{name}.parquet: {len(tab['time_min'])} rows")
    return tab, change


def _schedule_entry(low, cas, mach, transition_ft):
    return {"low_cas_kt": low, "transition_altitude_ft": transition_ft, "cas_kt": cas,
            "mach": mach}


def _offtable_jobs(sp: Spec) -> list[tuple[str, str, Spec]]:
    """(phase, name, spec) of every held-out table of a case."""
    off = OFFTABLE[sp.folder] if sp.offtable_set is None else sp.offtable_set
    jobs = []
    for low, cas, mach in off.climb_schedules:
        jobs.append(("climb", f"climb-{_kcas_mach_key(cas, mach)}",
                     sp._replace(climb_cas_low_kt=low, climb_cas_kt=cas, climb_mach=mach,
                                 climb_weights_kg=np.array(off.climb_schedule_weights_kg))))
    for w in off.climb_weights_kg:
        jobs.append(("climb", f"climb-{w:.0f}kg", sp._replace(climb_weights_kg=np.array([w]))))
    for w in off.descent_weights_kg:
        jobs.append(("descent", f"descent-{w:.0f}kg", sp._replace(descent_mass_kg=w)))
    mach, cas, low = off.descent_schedule
    jobs.append(("descent", f"descent-{_kcas_mach_key(cas, mach)}",
                 sp._replace(descent_mach=mach, descent_cas_kt=cas, descent_low_cas_kt=low)))
    return jobs


def write_offtable_scenarios(sp: Spec, out: Path) -> Path:
    """``out/<case>/offtable/scenarios.yaml``: one scenario per held-out table, plus
    ISA +-15 K climbs with theirs (generate_offtable_isa)."""
    base = out / sp.folder / "offtable"
    levels_c = {"from": float(sp.climb_levels_ft[0]), "to": float(sp.climb_levels_ft[-1]),
                "step": 1000.0}
    levels_d = {"from": float(sp.descent_levels_ft[-1]), "to": float(sp.descent_levels_ft[0]),
                "step": 1000.0}
    scenarios = []
    for phase, name, s in _offtable_jobs(sp):
        if phase == "climb":
            sched = _schedule_entry(s.climb_cas_low_kt, s.climb_cas_kt, s.climb_mach,
                                    s.accel_alt_ft)
        else:
            sched = _schedule_entry(s.descent_low_cas_kt, s.descent_cas_kt, s.descent_mach,
                                    s.decel_alt_ft)
        scenarios.append({"name": name, "phase": phase, "schedule": sched,
                          "levels_ft": dict(levels_c if phase == "climb" else levels_d),
                          "reference": f"{name}.parquet"})
    # ISA deviations: held-out climbs flown with the stated temperature convention
    # (TRUTH_TEMPERATURE, generate_offtable_isa).
    for dt, word in ((15.0, "plus15"), (-15.0, "minus15")):
        scenarios.append({
            "name": f"climb-isa-{word}", "phase": "climb",
            "schedule": _schedule_entry(sp.climb_cas_low_kt, sp.climb_cas_kt, sp.climb_mach,
                                        sp.accel_alt_ft),
            "isa_deviation_k": dt,
            "levels_ft": dict(levels_c), "reference": f"climb-{_isa_word(dt)}.parquet"})
    path = base / "scenarios.yaml"
    write_yaml(path, {"scenarios": scenarios},
               f"# Held-out scenarios of {sp.folder}, written by datasets/generate.py: each\n"
               "# reference is an off-table table (never used in a fit); the ISA-deviation\n"
               "# climbs follow the generator's stated convention (openap 2.6.2 has no\n"
               "# standard ISA deviation; checks-isa.yaml).\n")
    return path


def generate_offtable(sp: Spec, out: Path, say) -> dict:
    """Held-out tables of one case under ``out/<case>/offtable/`` and scenarios.yaml."""
    oa = OpenAP(sp)
    base = out / sp.folder / "offtable"
    changes = {}
    for phase, name, s in _offtable_jobs(sp):
        _, changes[name] = _offtable(oa, s, base, name, say, phase)
    write_offtable_scenarios(sp, out)
    write_yaml(base / "checks.yaml",
               {"max_time_change_halving_min": {k: _f(v, 12) for k, v in changes.items()}},
               f"# Convergence of the off-table integrations of {sp.folder} (step/2).\n")
    return changes


# ------------------------------------------------------------ ISA deviation (training, held out)
# openap 2.6.2 has no standard ISA deviation (see OFFTABLE's comment), so the tables at ISA + dT
# are flown here with the convention of docs and apm_cli/isa_deviation.py: at pressure altitude
# Hp the pressure is the ISA's and T = T_ISA(Hp) + dT; CAS <-> Mach is unchanged, TAS = M a(T);
# the tables give the pressure-altitude rate dHp/dt = dh/dt T_ISA / T. At the same Mach and Hp
# the dynamic pressure (gamma/2 p M^2), C_L and so openap's drag are the ISA's: openap is asked
# at the ISA TAS of that Mach. The truth's maximum climb thrust at dT is openap's at that
# (M, Hp) times a flat rating stated here (BADA 3's form, section 3.7.1, with these stated
# coefficients, deliberately not the cases' prior engines.temperature of 10 K / 0.006 per K):
TRUTH_TEMPERATURE = {"corner_k": 7.0, "lapse_per_k": 0.0075, "max_reduction": 0.4,
                     "form": "T_max(dT) = T_max,ISA(M, Hp) (1 - clip(lapse (dT - corner), 0, "
                             "0.4)); idle (descent) thrust unchanged; fuel flow openap's "
                             "FuelFlow.at_thrust of that thrust"}


def truth_temperature_factor(dt):
    r = TRUTH_TEMPERATURE["lapse_per_k"] * (dt - TRUTH_TEMPERATURE["corner_k"])
    return 1.0 - min(max(r, 0.0), TRUTH_TEMPERATURE["max_reduction"])


def dev_state(h_m, branch, dt):
    """Along a schedule branch at ISA + dT: Mach, the ISA TAS of that Mach (openap's
    argument), the real TAS, dV/dHp and T_ISA / T."""
    from openap import aero

    h_m = np.asarray(h_m, dtype=float)
    v_isa, dv_isa = schedule_tas(branch, h_m)
    a_isa = aero.vsound(h_m)
    t_isa = aero.temperature(h_m)
    mach = v_isa / a_isa
    a = np.sqrt(aero.gamma * aero.R * (t_isa + dt))
    grad = np.where(h_m < H_TROP_M, aero.beta, 0.0)
    dm = (dv_isa - mach * aero.gamma * aero.R * grad / (2.0 * a_isa)) / a_isa
    return mach, v_isa, mach * a, a * dm + mach * aero.gamma * aero.R * grad / (2.0 * a), \
        t_isa / (t_isa + dt)


def point_dev(oa, h_m, branch, mass, dt, roc0=None):
    """:func:`point` (max climb thrust) at ISA + dT; ``roc`` is the pressure-altitude rate."""
    mass = np.asarray(mass, dtype=float)
    mach, v_isa, v, dvdhp, ratio = dev_state(np.full_like(mass, float(h_m)), branch, dt)
    x = 1.0 + v / G0 * dvdhp * ratio
    tas_kt, alt_ft = _kt(v_isa), np.full_like(mass, float(h_m)) / FT_M
    thrust = (np.asarray(oa.thrust.climb(tas_kt, alt_ft, 0.0), dtype=float)
              * truth_temperature_factor(dt) * np.ones_like(mass))
    dhdt = np.full_like(mass, 10.0) if roc0 is None else roc0 / ratio
    for _ in range(200):
        sin_g = dhdt / v
        drag = np.asarray(oa.drag.clean(mass, tas_kt, alt_ft,
                                        vs=_fpm(v_isa * sin_g / np.sqrt(1.0 - sin_g**2))),
                          dtype=float)
        new = (thrust - drag) * v / (mass * G0 * x)
        done = np.max(np.abs(new - dhdt)) < 1e-11
        dhdt = new
        if done:
            break
    else:
        raise RuntimeError("rate-of-climb iteration did not converge")
    sin_g = dhdt / v
    cos_g = np.sqrt(1.0 - sin_g**2)
    drag = np.asarray(oa.drag.clean(mass, tas_kt, alt_ft, vs=_fpm(v_isa * sin_g / cos_g)),
                      dtype=float) * np.ones_like(mass)
    qs = 0.5 * oa.aero.density(h_m) * v_isa**2 * oa.wing_area  # = gamma/2 p M^2 S
    return {"tas": v, "roc": dhdt * ratio, "x": x, "cos_g": cos_g, "thrust": thrust,
            "drag": drag, "ff": np.asarray(oa.fuel.at_thrust(thrust), dtype=float)
            * np.ones_like(mass), "cl": mass * G0 * cos_g / qs, "cd": drag / qs, "mach": mach}


def climb_dev(oa, sp, dt, step_ft, step_accel):
    """:func:`climb` at ISA + dT: (t, m, x) integrated over pressure altitude."""
    hx = crossover_ft(oa, sp.climb_cas_kt, sp.climb_mach)
    nw = len(sp.climb_weights_kg)
    y = np.stack([np.zeros(nw), sp.climb_weights_kg.copy(), np.zeros(nw)])
    low = ("cas", sp.climb_cas_low_kt * KT_M_S)
    cas = ("cas", sp.climb_cas_kt * KT_M_S)
    mach = ("mach", sp.climb_mach)

    def rhs(branch, lo_m, hi_m):
        last = {}

        def f(h, y):
            s = point_dev(oa, min(max(h, lo_m + EDGE_M), hi_m - EDGE_M), branch, y[1], dt,
                          last.get("roc"))
            last["roc"] = s["roc"]
            inv = 1.0 / s["roc"]
            return np.stack([inv, -s["ff"] * inv, s["tas"] * s["cos_g"] * inv])
        return f

    def levels(y, pieces):
        out = {}
        for branch, lv in pieces:
            out[lv[0]] = y
            for a, b in zip(lv[:-1], lv[1:], strict=True):
                n = max(1, math.ceil(abs(b - a) / step_ft - 1e-9))
                y = rk4(rhs(branch, a * FT_M, b * FT_M), a * FT_M, b * FT_M, y, n)
                out[b] = y
        return out, y

    _, y = levels(y, [(low, _grid(sp.climb_start_ft, sp.accel_alt_ft))])
    h_acc = sp.accel_alt_ft * FT_M
    v0, v1 = float(dev_state(h_acc, low, dt)[2]), float(dev_state(h_acc, cas, dt)[2])
    scale = float(oa.aero.vsound(h_acc)) / float(np.sqrt(oa.aero.gamma * oa.aero.R * (
        oa.aero.temperature(h_acc) + dt)))  # real TAS -> the ISA TAS of the same Mach

    def accel(v, y):
        m = y[1]
        tas_kt = _kt(np.full_like(m, v * scale))
        thrust = (np.asarray(oa.thrust.climb(tas_kt, sp.accel_alt_ft, 0.0), dtype=float)
                  * truth_temperature_factor(dt))
        drag = np.asarray(oa.drag.clean(m, tas_kt, sp.accel_alt_ft, vs=0.0), dtype=float)
        dtdv = m / (thrust - drag)
        return np.stack([dtdv, -np.asarray(oa.fuel.at_thrust(thrust), dtype=float) * dtdv,
                         v * dtdv])

    y = rk4(accel, v0, v1, y, max(1, math.ceil(abs(v1 - v0) / step_accel - 1e-9)))
    states, _ = levels(y, [(cas, _grid(sp.accel_alt_ft, hx)),
                           (mach, _grid(hx, float(sp.climb_levels_ft[-1])))])
    return [(h, states[h], point_dev(oa, h * FT_M, mach if h > hx else cas, states[h][1], dt))
            for h in sp.climb_levels_ft]


def converged_climb(oa, sp, dt, label):
    """The climb table and its truth at ISA + dT (dT = 0: :func:`climb`'s), checked
    against half the steps."""
    if dt == 0.0:
        tab, tru = climb_tables(climb(oa, sp, STEP_FT, STEP_ACCEL_M_S)[0], sp.climb_weights_kg)
        tab2, _ = climb_tables(climb(oa, sp, STEP_FT / 2, STEP_ACCEL_M_S / 2)[0],
                               sp.climb_weights_kg)
    else:
        tab, tru = climb_tables(climb_dev(oa, sp, dt, STEP_FT, STEP_ACCEL_M_S),
                                sp.climb_weights_kg)
        tab2, _ = climb_tables(climb_dev(oa, sp, dt, STEP_FT / 2, STEP_ACCEL_M_S / 2),
                               sp.climb_weights_kg)
    change = float(np.max(np.abs(np.subtract(tab["time_min"], tab2["time_min"]))))
    if change > 0.01:
        raise RuntimeError(f"{sp.folder} {label}: climb not converged ({change:.2e} min)")
    return tab, tru, change


# Manual-like extra climb tables for training (data.training): (tag, low_cas_kt, cas_kt, mach,
# dT [K], weights [kg]). Another schedule at two weights (each case has one held-out schedule
# between its two and one outside), and a warm day on the case's schedule at three weights.
TRAINING_CLIMBS = {
    "b737-400": (("310kcas_m079", 250.0, 310.0, 0.79, 0.0, (42500.0, 57500.0)),
                 ("isa_plus20", 250.0, 280.0, 0.74, 20.0, (40000.0, 50000.0, 60000.0))),
    "a320": (("270kcas_m072", 250.0, 270.0, 0.72, 0.0, (55000.0, 67500.0)),
             ("isa_plus20", 250.0, 300.0, 0.78, 20.0, (52500.0, 60000.0, 70000.0))),
}
TRAINING_CLIMBS["b737-alt-thrust"] = TRAINING_CLIMBS["b737-400"]
# Held-out climbs at ISA +-15 K on the case's schedule, with reference tables.
OFFTABLE_ISA = {"b737-400": (40000.0, 50000.0, 60000.0), "a320": (52500.0, 60000.0, 70000.0)}
OFFTABLE_ISA["b737-alt-thrust"] = OFFTABLE_ISA["b737-400"]


def _isa_word(dt):
    return f"isa_{'plus' if dt > 0 else 'minus'}{abs(dt):g}"


def generate_training_climbs(sp: Spec, out: Path, say) -> dict:
    """``climb-<tag>.parquet`` (and its truth) of every TRAINING_CLIMBS entry of the case,
    and ``truth/training_climbs.yaml`` with their schedules and the temperature convention."""
    base = out / sp.folder
    rec = {}
    oa = OpenAP(sp)  # the case's engine (an altitude-only law is fitted on its own schedule)
    climbs = TRAINING_CLIMBS[sp.folder] if sp.training_climbs is None else sp.training_climbs
    for tag, low, cas, mach, dt, weights in climbs:
        s = sp._replace(climb_cas_low_kt=low, climb_cas_kt=cas, climb_mach=mach,
                        climb_weights_kg=np.array(weights))
        tab, tru, change = converged_climb(oa, s, dt, tag)
        write_parquet(base / f"climb-{tag}.parquet", tab)
        write_parquet(base / "truth" / f"climb_weight-{tag}.parquet", tru)
        rec[tag] = {"file": f"climb-{tag}.parquet",
                    "schedule": _schedule_entry(low, cas, mach, sp.accel_alt_ft),
                    "isa_deviation_k": dt, "weights_kg": list(weights),
                    "max_time_change_halving_min": float(f"{change:.3g}")}
        say(f"{sp.folder}/climb-{tag}.parquet: {len(tab['time_min'])} rows")
    write_yaml(base / "truth" / "training_climbs.yaml",
               {"training_climbs": rec, "temperature_truth": TRUTH_TEMPERATURE},
               "# Written by datasets/generate.py: the extra training climbs and the truth's\n"
               "# convention at an ISA deviation (openap has none).\n")
    return rec


def generate_offtable_isa(sp: Spec, out: Path, say) -> dict:
    """Held-out ``offtable/climb-isa_plus15.parquet`` and ``climb-isa_minus15.parquet``."""
    changes = {}
    weights = (OFFTABLE_ISA[sp.folder] if sp.offtable_isa_weights_kg is None
               else sp.offtable_isa_weights_kg)
    s = sp._replace(climb_weights_kg=np.array(weights))
    oa = OpenAP(sp)
    for dt in (15.0, -15.0):
        name = f"climb-{_isa_word(dt)}"
        tab, _, changes[name] = converged_climb(oa, s, dt, name)
        write_parquet(out / sp.folder / "offtable" / f"{name}.parquet", tab)
        say(f"{sp.folder}/offtable/{name}.parquet: {len(tab['time_min'])} rows")
    write_yaml(out / sp.folder / "offtable" / "checks-isa.yaml",
               {"max_time_change_halving_min": {k: _f(v, 12) for k, v in changes.items()},
                "temperature_truth": TRUTH_TEMPERATURE},
               f"# Convergence of the ISA-deviation held-out climbs of {sp.folder} (step/2).\n")
    return changes


def main(out_dir: Path | str | None = None, verbose: bool = True,
         cases: list[str] | tuple[str, ...] | None = None, offtable: bool = True,
         training: bool = True) -> dict:
    """Write every generated file under ``out_dir`` (default: this folder).

    ``cases``: the case folders to generate (default: all of ``CASES``). The shared
    JT9D-7A reference-engine table is always written. Returns {case: checks}."""
    out = Path(out_dir) if out_dir is not None else Path(__file__).resolve().parent
    say = print if verbose else (lambda *a, **k: None)
    names = list(CASES) if cases is None else list(cases)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise SystemExit(f"unknown case(s) {unknown}; known: {', '.join(CASES)}")

    oa = OpenAP()
    jt9d, _ = jt9d_table(oa)
    write_parquet(out / "jt9d-7a" / "thrust.parquet", jt9d)
    say(f"jt9d-7a/thrust.parquet: {len(jt9d['mach'])} rows, "
        f"{min(jt9d['thrust_lbf']):.0f}..{max(jt9d['thrust_lbf']):.0f} lbf")

    checks = {n: generate_case(CASES[n], out, say) for n in names}
    if training:
        for n in names:
            generate_training_climbs(CASES[n], out, say)
    if offtable:
        for n in names:
            if CASES[n].offtable:
                generate_offtable(CASES[n], out, say)
                generate_offtable_isa(CASES[n], out, say)
    return checks


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: datasets/)")
    ap.add_argument("--case", action="append", choices=list(CASES), default=None,
                    help="generate only this case (repeatable; default: every case)")
    ap.add_argument("--no-offtable", action="store_true",
                    help="skip the held-out off-table tables (datasets/<case>/offtable/)")
    args = ap.parse_args()
    main(args.out, cases=args.case, offtable=not args.no_offtable)
