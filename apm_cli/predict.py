"""The trajectory engine: climbs and descents from the APM, time as an integral over altitude.

Along a speed profile the rate of climb is a function of altitude alone (with the
mass known at each altitude), so ``t(h) = t(h0) + int_{h0}^{h} dh / (dh/dt)``
is a quadrature. The altitude range is cut at every output level and at every
break of the leg (crossover, tropopause, rating breaks: where dh/dt jumps), each
piece into sub-intervals of at most ``step_ft`` with 3-point Gauss-Legendre nodes,
so no node sits on a jump. Everything that flies a trajectory goes through
:func:`fly` (one quadrature, one schedule kinematics, one fixed-point mass loop,
vectorised over the weights): the table re-predictions here, the scenarios
(:mod:`apm_cli.scenarios`) and their extrapolation records (:mod:`apm_cli.limits`).

Entry point for a recorded flight (``apm validate``): a speed profile, a leg, the engine::

    speed = predict.SampledSpeed(altitude_ft, cas_kt=cas, mach=mach)  # or tas_kt=, with dT
    leg = predict.Leg(speed, levels_ft, breaks_ft=speed.breaks_ft, step_ft=case.step_ft,
                      climb=True, isa_deviation_k=dT, extrapolate=True,
                      thrust_factor=thrust_temperature_factor(dT, corner_k, lapse_per_k))
    flight = predict.fly(models, leg, start_kg, fuel_model, fuel_mass=True)  # (W,) masses
    t_min, fuel_kg, dist_nm = predict.integrals(flight)  # (W, L) at levels_ft (ascending)
    state, rate_m_s, cl, cd, thrust_n, beta = predict.at_levels(models, leg, mass_kg)

A descent: ``climb=False, throttle=beta_t`` (a callable of altitude [ft]), its start the
top level. ``speed`` may also be a ``SpeedSchedule`` (CAS/Mach) or a fitted TAS model.
``models`` is anything with ``thrust``, ``polar`` and ``wing_area_m2``
(:class:`ClimbModel`, ``scenarios.ApmModels``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import atmosphere as isa
from . import isa_deviation as dev
from . import physics, store
from .errors import ApmError, InputError
from .units import NM_M, ft_min_to_m_s, ft_to_m, kt_to_m_s, m_s_to_ft_min, m_to_ft  # noqa: F401

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(3)
MASS_TOLERANCE_KG = 1e-6


class PredictionError(ApmError):
    """A predicted trajectory that cannot be completed (with ``--strict``)."""

    exit_code = 1


def quadrature_nodes(h_out_ft, breaks_ft, step_ft):
    """Nodes [ft], weights [ft] and the output interval of each node.

    ``h_out_ft`` sorted ascending; node ``k`` contributes ``weight[k] * f(node[k])``
    to the interval ``(h_out[seg[k]], h_out[seg[k] + 1])``. Each piece between two
    cuts is split into equal sub-intervals as ``np.linspace`` does (``lo + k * step``,
    the last edge ``hi``), vectorised over the pieces.
    """
    h_out = np.asarray(h_out_ft, dtype=float)
    if h_out.size < 2:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
    inner = [b for b in breaks_ft if h_out[0] < b < h_out[-1] and not np.any(h_out == b)]
    cuts = np.union1d(h_out, inner)
    lo, hi = cuts[:-1], cuts[1:]
    n = np.maximum(1, np.ceil((hi - lo) / step_ft - 1e-9)).astype(int)
    piece = np.repeat(np.arange(lo.size), n)
    k = np.arange(piece.size) - np.repeat(np.cumsum(n) - n, n)  # sub-interval in its piece
    step = ((hi - lo) / n)[piece]
    left = k * step + lo[piece]
    right = np.where(k + 1 == n[piece], hi[piece], (k + 1) * step + lo[piece])
    mid, half = 0.5 * (left + right), 0.5 * (right - left)
    nodes = (mid[:, None] + half[:, None] * _GAUSS_X).ravel()
    weights = (half[:, None] * _GAUSS_W).ravel()
    seg = np.searchsorted(h_out, lo, side="right")[piece] - 1
    return nodes, weights, np.repeat(seg, _GAUSS_X.size)


@dataclass
class FlightState:
    """Everything along the path that does not depend on the thrust setting."""

    altitude_ft: np.ndarray
    mass_kg: np.ndarray
    tas_m_s: np.ndarray
    mach: np.ndarray
    factor: np.ndarray
    q_pa: np.ndarray
    thrust_full_n: np.ndarray


def kinematics(speed, h_m, isa_deviation_k=0.0):
    """TAS [m/s], Mach and the energy-share factor X along a speed profile at ISA + dT.

    The one schedule kinematics. ``speed`` gives either the Mach number (a CAS/Mach
    schedule, :class:`SampledSpeed`: ``mach_number(h_m)`` and the ISA ``dtas_dh(h_m)``;
    CAS <-> Mach depends on the pressure alone, the TAS on the temperature) or the TAS
    itself (a fitted TAS model: ``tas_m_s(h_m, allow_extrapolation)`` and
    ``dtas_dh``, per metre of pressure altitude). A ``ScheduleVelocity`` flies its
    schedule. At dT the pressure-altitude rate is dh/dt T_ISA / T (:mod:`isa_deviation`).
    """
    speed = getattr(speed, "schedule", speed)
    if hasattr(speed, "mach_number"):
        mach = speed.mach_number(h_m)
        tas = mach * dev.speed_of_sound_m_s(h_m, isa_deviation_k)
        dvdh = dev.schedule_dtas_dhp(speed, h_m, isa_deviation_k, mach)
    else:
        tas = speed.tas_m_s(h_m, allow_extrapolation=True)
        mach = tas / dev.speed_of_sound_m_s(h_m, isa_deviation_k)
        dvdh = speed.dtas_dh(h_m, allow_extrapolation=True)
    return tas, mach, dev.energy_share_factor(tas, dvdh, h_m, isa_deviation_k)


def flight_state(velocity, thrust, altitude_ft, mass_kg, isa_deviation_k=0.0,
                 thrust_factor=1.0, extrapolate=False) -> FlightState:
    """The state at pressure altitudes [ft] along a speed profile (:func:`kinematics`);
    ``thrust_factor`` scales the full thrust (the thrust model's temperature effect)."""
    h_ft = np.asarray(altitude_ft, dtype=float)
    h_m = ft_to_m(h_ft)
    tas, mach, factor = kinematics(velocity, h_m, isa_deviation_k)
    full = thrust.thrust_n(mach, h_m, 1.0, allow_extrapolation=extrapolate)
    return FlightState(
        altitude_ft=h_ft, mass_kg=np.broadcast_to(np.asarray(mass_kg, dtype=float),
                                                  np.broadcast_shapes(np.shape(mass_kg),
                                                                      h_m.shape)).copy(),
        tas_m_s=tas, mach=mach, factor=factor, q_pa=isa.dynamic_pressure_pa(mach, h_m),
        thrust_full_n=full * thrust_factor if np.any(thrust_factor != 1.0) else full,
    )


def rates(state: FlightState, throttle, polar, wing_area_m2, sign=1.0, poly=None,
          iterations=4):
    """Rate of climb (sign +1) or of descent (sign -1) [m/s], C_L, C_D, thrust [N].

    ``throttle`` broadcasts against the state: a scalar, (K,) or (P, K). ``poly``
    is the polar as quartics in C_L at the state's points (computed if None).
    """
    if poly is None:
        poly = polar.cl_polynomial(state.mach, state.altitude_ft)
    thrust = np.asarray(throttle, dtype=float) * state.thrust_full_n
    roc, cl, cd = physics.steady_rate_m_s(
        thrust, state.mass_kg, state.tas_m_s, state.factor, state.q_pa, wing_area_m2,
        lambda c: _horner(poly, c), iterations,
    )
    return sign * roc, cl, cd, thrust


def _horner(poly, cl):
    """sum_i poly[..., i] cl^i, broadcasting poly (K, 5) against cl (..., K).

    A polar that is not a polynomial in C_L (the identified physical polar) gives
    a callable instead of coefficients.
    """
    if callable(poly):
        return poly(cl)
    out = poly[..., 4] * cl  # in place from here: the same operations, no temporaries
    out += poly[..., 3]
    for i in (2, 1, 0):
        out *= cl
        out += poly[..., i]
    return out


def integrate(rate_m_s, weights_ft, segs, n_out, t0_min, one_hot=None):
    """Times [min] at the output levels from the node rates (..., K)."""
    dt_min = weights_ft / m_s_to_ft_min(rate_m_s)  # ft / (ft/min)
    if one_hot is None:
        one_hot = segs[:, None] == np.arange(n_out - 1)[None, :]  # (K, n_out - 1)
    per_seg = dt_min @ one_hot
    zero = np.zeros(per_seg.shape[:-1] + (1,))
    return t0_min + np.concatenate([zero, np.cumsum(per_seg, axis=-1)], axis=-1)


def _node_dt_s(weights_ft, rate_m_s):
    """Time [s] each quadrature node stands for; NaN where the rate is not positive."""
    rate = np.asarray(rate_m_s, dtype=float)
    return ft_to_m(np.asarray(weights_ft, dtype=float)) / np.where(rate > 0, rate, np.nan)


def fuel_and_distance(state: FlightState, rate_m_s, weights_ft, segs, n_out,
                      fuel_flow_kg_s=None, fuel0_kg=0.0, distance0_nm=0.0,
                      from_top=False, pressure_rate_m_s=None) -> dict:
    """Fuel burnt [kg] and still-air distance [NM] at the output levels.

    Integrated with the time over altitude at the quadrature nodes of
    :func:`quadrature_nodes`: ``dt = dHp / |dHp/dt|``, ``fuel = int ff dt`` and
    ``distance = int V cos(gamma) dt`` with ``sin(gamma) = (dh/dt) / V``
    (still air: the tables' ``distance_nm`` is the same integral). ``rate_m_s``
    is the rate of climb, or of descent, positive; ``pressure_rate_m_s`` the
    pressure-altitude rate if not the same (ISA + dT); ``fuel_flow_kg_s`` None gives
    no fuel. Accumulated from the first output level (``fuel0_kg``,
    ``distance0_nm`` there), or with ``from_top`` from the last one downwards
    (a descent, measured from its top). Levels past a non-positive rate are NaN.
    """
    dt = _node_dt_s(weights_ft, rate_m_s if pressure_rate_m_s is None else pressure_rate_m_s)
    sin_g = np.clip(np.asarray(rate_m_s, dtype=float) / state.tas_m_s, -1.0, 1.0)
    ground = state.tas_m_s * np.sqrt(1.0 - sin_g**2) * dt / NM_M

    def levels(per_node, start):
        per_seg = np.bincount(segs, per_node, minlength=n_out - 1)
        if from_top:
            return start + np.concatenate([np.cumsum(per_seg[::-1])[::-1], [0.0]])
        return start + np.concatenate([[0.0], np.cumsum(per_seg)])

    fuel = None
    if fuel_flow_kg_s is not None:
        fuel = levels(np.asarray(fuel_flow_kg_s, dtype=float) * dt, fuel0_kg)
    return {"fuel_kg": fuel, "distance_nm": levels(ground, distance0_nm)}


def fuel_at_nodes(weights_ft, rate_m_s, fuel_flow_kg_s, fuel0_kg=0.0, from_top=False):
    """Fuel burnt [kg] up to each quadrature node (the node's own share counted
    half), for the mass along the path: ``m = m0 - fuel``. Nodes are in
    ascending altitude; ``from_top`` accumulates from the highest."""
    burn = np.asarray(fuel_flow_kg_s, dtype=float) * _node_dt_s(weights_ft, rate_m_s)
    if from_top:  # nodes on the last axis: (..., K)
        return fuel0_kg + np.cumsum(burn[..., ::-1], axis=-1)[..., ::-1] - 0.5 * burn
    return fuel0_kg + np.cumsum(burn, axis=-1) - 0.5 * burn


# --- the engine ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SampledSpeed:
    """A recorded speed profile: CAS and/or Mach [or TAS at ``isa_deviation_k``] at
    pressure altitudes, flown as a Mach number linear in altitude between the samples
    (CAS and TAS converted to Mach at each sample; with both CAS and Mach the lower
    TAS, as a CAS/Mach schedule flies). Give its ``breaks_ft`` to the :class:`Leg`:
    dV/dh jumps at every sample."""

    altitude_ft: tuple
    cas_kt: tuple | None = None
    mach: tuple | None = None
    tas_kt: tuple | None = None
    isa_deviation_k: float = 0.0

    def __post_init__(self):
        h = np.asarray(self.altitude_ft, dtype=float)
        if h.size < 2 or np.any(np.diff(h) <= 0):
            raise InputError("a speed profile needs two or more strictly ascending altitudes")
        h_m, ms = ft_to_m(h), []
        if self.cas_kt is not None:
            ms.append(isa.cas_to_mach(kt_to_m_s(np.asarray(self.cas_kt, dtype=float)), h_m))
        if self.mach is not None:
            ms.append(np.asarray(self.mach, dtype=float))
        if self.tas_kt is not None:
            ms.append(kt_to_m_s(np.asarray(self.tas_kt, dtype=float))
                      / dev.speed_of_sound_m_s(h_m, self.isa_deviation_k))
        if not ms or any(m.shape != h.shape for m in ms):
            raise InputError("a speed profile needs cas_kt, mach or tas_kt, one per altitude")
        object.__setattr__(self, "_h_m", h_m)
        object.__setattr__(self, "_mach", np.min(ms, axis=0))

    @property
    def breaks_ft(self) -> tuple:
        return tuple(float(x) for x in self.altitude_ft)

    def mach_number(self, h_m):
        return np.interp(h_m, self._h_m, self._mach)

    def dtas_dh(self, h_m):
        """dV/dh [1/s] at ISA of V = M a: a dM/dh + M da/dh (dM/dh of the piece)."""
        h = np.asarray(h_m, dtype=float)
        i = np.clip(np.searchsorted(self._h_m, h, side="right") - 1, 0, self._h_m.size - 2)
        dm = np.diff(self._mach)[i] / np.diff(self._h_m)[i]
        a = isa.speed_of_sound_m_s(h)
        grad = isa.temperature_gradient_k_m(h)
        return a * dm + self.mach_number(h) * isa.GAMMA * isa.R_AIR * grad / (2.0 * a)


@dataclass(frozen=True)
class Leg:
    """What the engine flies: a speed profile (:func:`kinematics`) at ISA + dT between
    output levels ``levels_ft`` (ascending), cut at ``breaks_ft``; a climb at full
    thrust, or a descent at the throttle ``beta_t(h_ft)``."""

    speed: object
    levels_ft: np.ndarray
    breaks_ft: tuple = ()
    step_ft: float = 50.0
    climb: bool = True
    throttle: object = None
    isa_deviation_k: float = 0.0
    thrust_factor: float = 1.0
    extrapolate: bool = False  # thrust model outside its table: allowed (and recorded)

    def state(self, models, altitude_ft, mass_kg) -> FlightState:
        return flight_state(self.speed, models.thrust, altitude_ft, mass_kg,
                            self.isa_deviation_k, self.thrust_factor, self.extrapolate)

    def beta(self, altitude_ft):
        return 1.0 if self.climb else self.throttle(altitude_ft)


@dataclass
class Flight:
    """The engine's result: nodes (K,) and, per weight, the states and rates (W, K) at
    the converged masses. ``rate_m_s`` is geometric, ``pressure_rate_m_s`` dHp/dt, both
    positive in the direction of flight; ``mass_passes`` and ``mass_change_kg`` per
    weight (0 and 0.0 without the fuel model's mass)."""

    leg: Leg
    nodes: np.ndarray
    weights: np.ndarray
    segs: np.ndarray
    state: FlightState
    rate_m_s: np.ndarray
    pressure_rate_m_s: np.ndarray
    cl: np.ndarray
    thrust_n: np.ndarray
    fuel_flow_kg_s: np.ndarray | None
    start_kg: np.ndarray
    mass_passes: np.ndarray = field(default=None)
    mass_change_kg: np.ndarray = field(default=None)


def fly(models, leg: Leg, mass_levels_kg, fuel=None, fuel_mass: bool = False) -> Flight:
    """Fly ``leg`` for every weight at once.

    ``mass_levels_kg`` (W, L) (or (W,): constant) is the mass at the levels that the
    path starts from (interpolated at the nodes): a table's weight less its fuel burnt,
    or the start mass. The start is the lowest level of a climb, the top of a descent.
    With ``fuel`` (a FuelModel) the fuel flow is evaluated, and with ``fuel_mass`` the
    mass along the path is the start mass less the fuel burnt up to each node, by passes
    per weight (:func:`_mass_loop`: rates at the masses, the fuel to each node, new
    masses) until the masses change by less than MASS_TOLERANCE_KG. Without it the rates
    are physics.steady_rate_m_s's from level flight (the paper method's path).
    """
    h_lv = np.asarray(leg.levels_ft, dtype=float)
    nodes, wts, segs = quadrature_nodes(h_lv, leg.breaks_ft, leg.step_ft)
    m_lv = np.asarray(mass_levels_kg, dtype=float)
    m_lv = np.broadcast_to(m_lv[:, None] if m_lv.ndim == 1 else m_lv, (m_lv.shape[0], h_lv.size))
    mass = np.stack([np.interp(nodes, h_lv, m) for m in m_lv])
    const = leg.state(models, nodes, np.nan)
    poly = models.polar.cl_polynomial(const.mach, const.altitude_ft)
    if not callable(poly):  # each power's coefficients contiguous, for _horner
        poly = np.moveaxis(np.ascontiguousarray(np.moveaxis(poly, -1, 0)), 0, -1)
    beta = leg.beta(nodes)
    h_m = ft_to_m(nodes)
    ratio = dev.temperature_ratio(h_m, leg.isa_deviation_k)
    terms = None
    if fuel is not None:
        terms = (fuel.climb_terms(beta * const.thrust_full_n, const.mach, h_m) if leg.climb
                 else fuel.descent_kg_s(h_m))
    sign = 1.0 if leg.climb else -1.0

    def models_of(rows):
        """The state, throttle, polar and fuel terms of these rows (per-row models: bands)."""
        if rows is None or np.ndim(const.thrust_full_n) != 2:
            return const, beta, poly, terms
        st = replace(const, thrust_full_n=const.thrust_full_n[rows])
        b = beta[rows] if np.ndim(beta) == 2 else beta
        pl = models.polar.rows(rows).cl_polynomial(const.mach, const.altitude_ft)
        tm = (fuel.climb_terms(b * st.thrust_full_n, const.mach, h_m)
              if fuel is not None and leg.climb else terms)
        return st, b, pl, tm

    def fuel_flow(thrust, rate, tm):
        if fuel is None:
            return None
        return (fuel.climb_kg_s(thrust, const.mach, h_m, rate, tm) if leg.climb
                else np.broadcast_to(tm, rate.shape))

    def evaluate(m):
        """Rates from level flight (physics.steady_rate_m_s): the one-pass path."""
        rate, cl, _, thrust = rates(replace(const, mass_kg=m), beta, models.polar,
                                    models.wing_area_m2, sign, poly)
        return [rate, rate * ratio, cl, np.broadcast_to(thrust, rate.shape),
                fuel_flow(thrust, rate, terms)]

    qs = const.q_pa * models.wing_area_m2  # per node: what the mass loop's step reuses
    v_x, inv_tas = const.tas_m_s / const.factor, 1.0 / const.tas_m_s

    def step(m, cos_gamma, rows=None):
        """One iteration of the rate's gamma fixed point (steady_rate_m_s's) from the
        previous mass pass's cos(gamma), and the next one (as sqrt(1 - sin^2 gamma))."""
        st, b, pl, tm = models_of(rows)
        thrust = b * st.thrust_full_n
        mg = m * isa.G0
        cl = mg * cos_gamma / qs
        roc = (thrust - _horner(pl, cl) * qs) * v_x / mg
        sin_g = roc * inv_tas
        rate = roc if leg.climb else -roc
        return ([rate, rate * ratio, cl, np.broadcast_to(thrust, rate.shape),
                 fuel_flow(thrust, rate, tm)], np.sqrt(np.maximum(1.0 - sin_g * sin_g, 0.0)))

    start = m_lv[:, 0] if leg.climb else m_lv[:, -1]
    W = mass.shape[0]
    passes, change = np.zeros(W, dtype=int), np.zeros(W)
    if fuel is not None and fuel_mass:
        out = _mass_loop(step, start, wts, mass, not leg.climb, passes, change)
    else:
        out = evaluate(mass)
    rate, rate_p, cl, thrust, ff = out
    return Flight(leg, nodes, wts, segs, replace(const, mass_kg=mass), rate, rate_p, cl, thrust,
                  ff, start, passes, change)


MASS_PASSES = 16  # the mass loop's passes at most (5.0 on average, at most 7 measured)
GAMMA_TOLERANCE = 1e-12  # cos(gamma) change over a converged pass: rates to ~1e-12
SLOPE_PASSES = (2, 3)  # the passes whose change from the one before gives the slopes


def _mass_loop(step, start, wts, mass, from_top, passes, change):
    """The fuel model's mass along the path, per weight (row): ``m = m0 - fuel burnt up to
    each node`` (the node's own burn counted half) to within MASS_TOLERANCE_KG, solved
    together with the rate's gamma fixed point (physics.steady_rate_m_s's).

    Each pass evaluates the rates and fuel flows at the masses (``step``: one gamma
    iteration from the previous pass's gamma) and takes the residual of the mass
    equation; a weight whose residual is below the tolerance and whose cos(gamma) changed
    by less than GAMMA_TOLERANCE in the pass keeps the state it was evaluated at. The
    next masses: the residual added (a fixed-point pass) on the first pass, then a Newton
    step of the equation, which is lower triangular in the nodes, with each node's
    d(burn)/d(mass) from two passes (secant, SLOPE_PASSES); the next gamma moves with the
    mass by the same passes' d(cos gamma)/d(mass), so that the burn the slopes predict is
    the one the next pass evaluates (a lagging gamma would cost a pass).
    ``mass`` (W, K), ``passes`` and ``change`` (W,) are updated in place.
    """
    order = (lambda x: x[..., ::-1]) if from_top else (lambda x: x)
    dt_m = ft_to_m(np.asarray(wts, dtype=float))
    W = mass.shape[0]
    rows = np.arange(W)  # the weights still iterating
    m, cos_in = mass.copy(), np.ones(mass.shape)
    out, prev, slope, sigma = None, None, None, None
    for k in range(1, MASS_PASSES + 1):
        x, c_new = step(m, cos_in, None if rows.size == W else rows)
        if out is None:
            out = [None if v is None else np.empty(mass.shape) for v in x]
        rate_p = x[1]
        with np.errstate(invalid="ignore", divide="ignore"):
            burn = x[4] * dt_m / rate_p
        stop = ~(rate_p > 0)  # no time (NaN), as _node_dt_s
        if stop.any():
            burn[stop] = np.nan
        ob = order(burn)
        r = order(start[rows, None] - (np.cumsum(ob, axis=-1) - 0.5 * ob)) - m
        res = np.max(np.abs(r), axis=-1, initial=0.0)  # NaN in a row: NaN
        # Past a stall (no time, so no fuel) the masses stay as they were: those levels
        # are not predicted, and NaN rates would spread through integrate().
        stalled = None
        if np.isnan(res).any():
            stalled = np.isnan(r)
            r[stalled] = 0.0
            res = np.max(np.abs(r), axis=-1, initial=0.0)
        change[rows] = res
        passes[rows] += 1
        done = res < MASS_TOLERANCE_KG
        if done.any():  # and gamma converged
            dg = np.abs(c_new[done] - cos_in[done])
            gam = np.max(np.where(np.isnan(dg), 0.0, dg), axis=-1, initial=0.0)
            done[done] = gam < GAMMA_TOLERANCE
        last = k == MASS_PASSES or done.all()
        finished = np.ones(rows.size, dtype=bool) if last else done
        if finished.any():
            for j, v in enumerate(x):
                if v is not None:
                    out[j][rows[finished]] = v[finished]
            mass[rows[finished]] = m[finished]
        if last:
            break
        if k in SLOPE_PASSES:
            dm_prev = m - prev[0]
            ok = np.abs(dm_prev) > 1e-6
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = np.where(ok, (burn - prev[1]) / dm_prev, 0.0)
                sigma = np.where(ok, (c_new - prev[2]) / dm_prev, 0.0)
            # A node's burn cannot grow by 1 kg per kg of mass: such a secant is rounding
            # noise over a tiny mass change, and 1 - q <= 0 would wreck the Newton step.
            wild = ~np.isfinite(slope) | (np.abs(slope) >= 1.0)
            slope[wild] = 0.0
            sigma[~np.isfinite(sigma) | wild] = 0.0
            newton = _NewtonStep(order(slope))
        dm = r
        if slope is not None:
            dm = order(newton(order(r)))
            if not np.isfinite(np.sum(dm)) or stalled is not None:
                bad = ~np.isfinite(dm) if stalled is None else ~np.isfinite(dm) | stalled
                dm[bad] = r[bad]
        keep = ~done
        if not keep.all():
            rows, m, dm, burn, c_new = rows[keep], m[keep], dm[keep], burn[keep], c_new[keep]
            if slope is not None:
                slope, sigma, newton = slope[keep], sigma[keep], newton.rows(keep)
        prev = (m, burn, c_new)
        m = m + dm
        cos_in = c_new if sigma is None else c_new + sigma * dm
    return out


class _NewtonStep:
    """e solving e_i = r_i - sum_{j<i} s_j e_j - s_i e_i / 2 along the last axis for the
    slopes s: the linearised mass equation, as a linear recurrence in its running sum
    (S_{i+1} = (1 - q_i) S_i + q_i r_i, q = s / (1 + s/2)) solved by products and sums;
    what depends on s alone is formed once per set of slopes."""

    def __init__(self, s, parts=None):
        if parts is None:
            d = 1.0 + 0.5 * s
            q = s / d
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                p = np.cumprod(1.0 - q, axis=-1)  # prod_{j<=i}
                parts = (p, q / p, 1.0 / d)
        self.p, self.qp, self.inv_d = parts

    def rows(self, keep) -> _NewtonStep:
        return _NewtonStep(None, tuple(x[keep] for x in (self.p, self.qp, self.inv_d)))

    def __call__(self, r):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            run = self.p * np.cumsum(self.qp * r, axis=-1)  # S_{i+1}
            e = r.copy()
            e[..., 1:] -= run[..., :-1]
            e *= self.inv_d
        return e


def integrals(flight: Flight, t0_min=0.0, fuel0_kg=0.0, distance0_nm=0.0):
    """Times [min], fuel burnt [kg] (None without a fuel model) and still-air distance
    [NM] at the levels (W, L), ascending; a climb's from its first level, a descent's
    time from its lowest level and its fuel and distance from its top. The sums of
    :func:`integrate` and :func:`fuel_and_distance` per weight, bit for bit, for all
    weights at once (the time's product per row: a matrix product may sum otherwise)."""
    n = np.size(flight.leg.levels_ft)
    W = flight.rate_m_s.shape[0]
    one_hot = (flight.segs[:, None] == np.arange(n - 1)[None, :]).astype(float)
    dt_min = flight.weights / m_s_to_ft_min(flight.pressure_rate_m_s)
    per_seg = np.stack([row @ one_hot for row in dt_min]) if W else np.zeros((0, n - 1))
    zero = np.zeros((W, 1))
    t = t0_min + np.concatenate([zero, np.cumsum(per_seg, axis=-1)], axis=-1)
    dt = _node_dt_s(flight.weights, flight.pressure_rate_m_s)
    sin_g = np.clip(flight.rate_m_s / flight.state.tas_m_s, -1.0, 1.0)
    ground = flight.state.tas_m_s * np.sqrt(1.0 - sin_g**2) * dt / NM_M
    bins = (np.arange(W)[:, None] * (n - 1) + flight.segs).ravel()

    def levels(per_node, start):  # bincount sums each bin in node order, as per weight
        seg = np.bincount(bins, per_node.ravel(), minlength=W * (n - 1)).reshape(W, n - 1)
        if not flight.leg.climb:
            return start + np.concatenate([np.cumsum(seg[:, ::-1], axis=-1)[:, ::-1], zero], -1)
        return start + np.concatenate([zero, np.cumsum(seg, axis=-1)], axis=-1)

    fuel = (None if flight.fuel_flow_kg_s is None else
            levels(np.asarray(flight.fuel_flow_kg_s, dtype=float) * dt, fuel0_kg))
    return t, fuel, levels(ground, distance0_nm)


def at_levels(models, leg: Leg, mass_kg):
    """State, rate (positive in the direction of flight) [m/s], C_L, C_D, thrust [N] and
    throttle at the leg's levels for masses (..., L)."""
    h = np.asarray(leg.levels_ft, dtype=float)
    state = leg.state(models, h, mass_kg)
    beta = leg.beta(h)
    rate, cl, cd, thrust = rates(state, beta, models.polar, models.wing_area_m2,
                                 1.0 if leg.climb else -1.0)
    return state, rate, cl, cd, thrust, beta


def first_stop(flight: Flight) -> list:
    """Per weight, the index of the first node (in ascending altitude) where the rate is
    not positive, or None."""
    bad = ~(flight.pressure_rate_m_s > 0)
    return [int(np.flatnonzero(b)[0]) if b.any() else None for b in bad]


def error_stats(pred, ref, altitude_ft, crossover_ft, initial_condition=None) -> dict:
    """Section 6's analysis: MSE, mean error, MAPE, min/max percent error, by band.

    ``initial_condition`` marks the rows whose prediction is the table's value
    copied as the start of the integration (zero error by construction): they
    are left out of every statistic and counted in ``excluded_initial_condition``.
    """
    pred, ref, h = (np.asarray(x, dtype=float) for x in (pred, ref, altitude_ft))
    copied = (np.zeros(pred.shape, dtype=bool) if initial_condition is None
              else np.asarray(initial_condition, dtype=bool))

    def block(mask):
        if not mask.any():
            return None
        e = pred[mask] - ref[mask]
        pct = 100.0 * e / ref[mask]
        return {"n": int(mask.sum()), "mse": float(np.mean(e**2)), "mean_error": float(e.mean()),
                "mape_pct": float(np.mean(np.abs(pct))), "min_pct": float(pct.min()),
                "max_pct": float(pct.max()), "interval": [float(ref[mask].min()),
                                                          float(ref[mask].max())]}

    ok = np.isfinite(pred) & ~copied
    return {"all": block(ok), "below_crossover": block(ok & (h < crossover_ft)),
            "above_crossover": block(ok & (h >= crossover_ft)), "crossover_ft": crossover_ft,
            "excluded_initial_condition": int(copied.sum())}


def prediction_errors(time_pred, time_ref, rate_pred, rate_table, rate_model, altitude_ft,
                      crossover_ft, derived_from_table: bool, rate_column: str | None,
                      initial_condition=None) -> dict:
    """Section 6's analysis of the times and of the rates against the table's rates
    (``rate_vs_reference``) and the altitude model's (``rate_vs_altitude_model``);
    ``rate_vs_derivation`` is the one the APM was derived from (Table 2's dh/dt row).

    The times at the ``initial_condition`` rows are the table's, copied: they are
    excluded from the time statistics. The rates there are predicted, so kept.
    """
    errors = {
        "time": error_stats(time_pred, time_ref, altitude_ft, crossover_ft, initial_condition),
        "rate_vs_reference": error_stats(rate_pred, rate_table, altitude_ft, crossover_ft),
        "rate_vs_altitude_model": error_stats(rate_pred, rate_model, altitude_ft, crossover_ft),
        "rate_reference": f"table {rate_column}" if rate_column else "altitude model",
    }
    errors["rate_vs_derivation"] = errors[
        "rate_vs_reference" if derived_from_table else "rate_vs_altitude_model"]
    return errors


def _load_models(case, out, phase: str, schedule, form) -> dict:
    """Thrust, polar, velocity and altitude models of one phase, from the build folder."""
    velocity = store.load_velocity(out, phase)
    return {
        "thrust": store.load_thrust(case, out, phase),  # a descent's: what its idle multiplies
        "polar": store.load_polar(case, out, form),
        "velocity": velocity,
        "altitude": store.load_altitude(out, phase),
        "crossover_ft": float(m_to_ft(velocity_crossover_m(velocity, schedule))),
        "wing_area_m2": case.aircraft.wing_area_m2,
        "step_ft": case.step_ft,
    }


def fuel_mass_from_model(case) -> bool:
    """Whether the predictions take the mass along the path from the fuel model.

    ``improved.fuel_model`` with ``improved.fuel_burn``: the polar and the descent
    throttle are derived at the tables' masses (``fuel_burn``), so the prediction
    may fly the masses its own fuel burn gives. Without ``fuel_burn`` they are
    derived at the initial weight, and flying lighter than that would mix two
    mass models (measured: climb MAPE 1.43 %, -6.0 .. 0 %); the prediction then
    keeps the initial weight and has fuel as an output only.
    """
    return case.uses("fuel_model") and case.uses("fuel_burn")


@dataclass
class PhaseModel:
    """The fitted models one phase's table re-prediction flies."""

    thrust: object
    polar: object
    velocity: object
    altitude: object
    crossover_ft: float
    wing_area_m2: float


@dataclass
class ClimbModel(PhaseModel):
    fuel_burn: bool
    step_ft: float
    fuel: object | None = None  # a FuelModel: fuel burnt as an output
    fuel_mass: bool = False  # and the mass along the path from it (improved.fuel_model)

    @classmethod
    def from_stage(cls, case, out, form=None, with_fuel: bool = True):
        """The climb APM of a build folder; ``with_fuel=False`` leaves out its fuel
        model (fit-fuel itself, which replaces it)."""
        return cls(**_load_models(case, out, "climb", case.climb_schedule, form),
                   fuel_burn=case.uses("fuel_burn"),
                   fuel=store.load_fuel(out) if with_fuel else None,
                   fuel_mass=fuel_mass_from_model(case))


def breaks_ft(model) -> list[float]:
    """Where dh/dt may jump: the crossover (the energy-share factor), the
    tropopause (dV/dh at constant Mach drops to zero there) and the thrust
    model's rating breaks."""
    return [model.crossover_ft, float(m_to_ft(isa.H_TROP)), *getattr(model.thrust, "breaks_ft", ())]


def velocity_crossover_m(velocity, schedule) -> float:
    return float(getattr(velocity, "crossover_m", schedule.crossover_altitude_m))


def _mass_levels(model, rows):
    """The mass at the rows' levels a climb starts from: the table's weight less its
    fuel burnt (``fuel_burn`` with ``fuel_kg``) or the initial weight."""
    w = rows["weight_kg"]
    if model.fuel_burn and "fuel_kg" in rows:
        return w - rows["fuel_kg"]
    return np.full(w.shape, w[0])


def table_leg(model, h_ft, step_ft, climb=True, throttle=None) -> Leg:
    """A table's leg: its velocity model between its levels, at ISA."""
    return Leg(model.velocity, np.asarray(h_ft, dtype=float), tuple(breaks_ft(model)), step_ft,
               climb, throttle)


def climb_fuel_flow_kg_s(fuel, state: FlightState, rate_m_s, thrust_n):
    """The fuel model's climb fuel flow [kg/s] at the states, or None."""
    if fuel is None:
        return None
    return fuel.climb_kg_s(thrust_n, state.mach, ft_to_m(state.altitude_ft), rate_m_s)


def climb_paths(model: ClimbModel, rows_list, step_ft) -> list[dict]:
    """Climbs of weights that share their levels: times, fuel and distance at the rows'
    altitudes, where each stopped, and the engine's Flight (:func:`fly`).

    With a fuel model and ``fuel_mass`` the mass along the path is the start level's
    (the table's weight less its ``fuel_kg`` there, if any) less the predicted fuel
    burn; otherwise the table's or the initial weight (:func:`_mass_levels`).
    """
    leg = table_leg(model, rows_list[0]["altitude_ft"], step_ft)
    fl = fly(model, leg, np.stack([_mass_levels(model, r) for r in rows_list]), model.fuel,
             model.fuel is not None and model.fuel_mass)
    t, fuel, dist = integrals(fl)
    out = []
    for i, (rows, k) in enumerate(zip(rows_list, first_stop(fl), strict=True)):
        fuel0 = float(rows["fuel_kg"][0]) if "fuel_kg" in rows else 0.0
        p = {"time_min": rows["time_min"][0] + t[i], "stop": None,
             "fuel_kg": None if fuel is None else fuel0 + fuel[i],
             "fuel_since_start_kg": None if fuel is None else fuel[i],
             "distance_nm": (float(rows["distance_nm"][0]) if "distance_nm" in rows else 0.0)
             + dist[i], "mass_passes": int(fl.mass_passes[i]),
             "mass_change_kg": float(fl.mass_change_kg[i]), "flight": fl, "row": i}
        if k is not None:
            p["stop"] = (int(fl.segs[k]), float(fl.nodes[k]))
            for v in ("time_min", "fuel_kg", "fuel_since_start_kg", "distance_nm"):
                if p[v] is not None:
                    p[v][fl.segs[k] + 1:] = np.nan
        out.append(p)
    return out


def climb_path(model: ClimbModel, rows, step_ft) -> dict:
    """One weight's climb (:func:`climb_paths`)."""
    return climb_paths(model, [rows], step_ft)[0]


def used_states(flight: Flight, level_states) -> dict:
    """The states a prediction evaluated its models at (nodes where it flies, and its
    levels), for :func:`apm_cli.limits.extrapolations`."""
    ok = flight.pressure_rate_m_s > 0
    mach = [np.broadcast_to(flight.state.mach, ok.shape)[ok]]
    cl = [flight.cl[ok]]
    h = [np.broadcast_to(flight.nodes, ok.shape)[ok]]
    for st, c in level_states:
        mach.append(np.ravel(st.mach))
        cl.append(np.ravel(c))
        h.append(np.ravel(st.altitude_ft))
    return {"mach": np.concatenate(mach), "cl": np.concatenate(cl),
            "altitude_ft": np.concatenate(h), "weight_kg": np.ravel(flight.start_kg)}


def fuel_notes(has_model: bool, has_reference: bool, phase: str, reference: str) -> list[str]:
    """Why a prediction has no fuel columns: said once, in the stage summary."""
    if not has_model and not has_reference:
        return [f"the {phase} table has no {reference} and there is no fuel model: "
                "predictions without fuel columns"]
    if not has_model:
        return [f"no {phase} fuel model (fuel.json in the output folder): predictions without "
                "fuel_pred_kg; run apm fit-fuel"]
    if not has_reference:
        return [f"the {phase} table has no {reference}: fuel_pred_kg is not compared"]
    return []


def _weights(table) -> list[dict]:
    """The table's rows of each weight, by weight."""
    return [{k: v[table["weight_kg"] == w] for k, v in table.items()}
            for w in np.unique(table["weight_kg"])]


def _by_levels(rows_list) -> list[list[int]]:
    """Indices of the weights that share their levels (one engine call each)."""
    groups: dict = {}
    for i, rows in enumerate(rows_list):
        groups.setdefault(rows["altitude_ft"].tobytes(), []).append(i)
    return list(groups.values())


def predict_climb(case, model: ClimbModel, table) -> dict:
    """Every weight of the table from its first level to its last (section 5.1)."""
    names = ["weight_kg", "altitude_ft", "time_min", "time_pred_min", "error_min", "error_pct",
             "roc_ft_min", "roc_pred_ft_min", "roc_model_ft_min", "tas_m_s", "mach", "cl", "cd",
             "thrust_n", "climb_factor", "mass_kg", "distance_pred_nm"]
    names += [c for c in ("fuel_kg", "distance_nm") if c in table]
    if model.fuel is not None:
        names += ["fuel_pred_kg", "fuel_flow_pred_kg_s"]
    cols = {k: [] for k in names + ["initial_condition"]}
    failures, conv, used = [], 0.0, []
    w_lo, w_hi = model.altitude.weight_range_kg
    weights = _weights(table)
    for rows in weights:
        w = rows["weight_kg"][0]
        if not (w_lo - 1e-6 <= w <= w_hi + 1e-6):
            raise InputError(f"weight {w:g} kg is outside the fitted range {w_lo:g}..{w_hi:g} kg")
    paths = [None] * len(weights)
    for group in _by_levels(weights):
        rows_list = [weights[i] for i in group]
        for i, p in zip(group, climb_paths(model, rows_list, model.step_ft), strict=True):
            paths[i] = p
        for i, p in zip(group, climb_paths(model, rows_list, model.step_ft / 2), strict=True):
            conv = max(conv, float(np.nanmax(np.abs(paths[i]["time_min"] - p["time_min"]),
                                             initial=0.0)))
    passes = max(p["mass_passes"] for p in paths)
    mass_change = max(p["mass_change_kg"] for p in paths)
    for rows, path in zip(weights, paths, strict=True):
        t, stop, w = path["time_min"], path["stop"], rows["weight_kg"][0]
        h = rows["altitude_ft"]
        keep = np.ones(h.size, dtype=bool)
        if stop is not None:
            failures.append(
                f"weight {w:,.0f} kg: cannot climb past {stop[1]:,.0f} ft (thrust below drag); "
                f"stopped after {h[stop[0]]:,.0f} ft"
            )
            keep = np.arange(h.size) <= stop[0]
        fl = path["flight"]
        if model.fuel is not None and model.fuel_mass:
            mass = fl.start_kg[path["row"]] - path["fuel_since_start_kg"]
        else:
            mass = _mass_levels(model, rows)
        state, rate, cl, cd, thrust, _ = at_levels(model, fl.leg, mass)
        used.append(used_states(replace(fl, start_kg=np.unique(table["weight_kg"])),
                                [(state, cl)]))
        ref_model = model.altitude.roc_at(rows["weight_kg"], h, rows["time_min"],
                                          allow_extrapolation=True)
        ref = rows.get("roc_ft_min", ref_model)
        err = t - rows["time_min"]
        values = {"weight_kg": rows["weight_kg"], "altitude_ft": h,
                  "time_min": rows["time_min"], "time_pred_min": t, "error_min": err,
                  "error_pct": 100 * err / rows["time_min"], "roc_ft_min": ref,
                  "roc_pred_ft_min": m_s_to_ft_min(rate), "roc_model_ft_min": ref_model,
                  "tas_m_s": state.tas_m_s, "mach": state.mach, "cl": cl, "cd": cd,
                  "thrust_n": thrust, "climb_factor": state.factor, "mass_kg": mass,
                  "distance_pred_nm": path["distance_nm"], "fuel_pred_kg": path["fuel_kg"],
                  "fuel_kg": rows.get("fuel_kg"), "distance_nm": rows.get("distance_nm")}
        if model.fuel is not None:
            values["fuel_flow_pred_kg_s"] = climb_fuel_flow_kg_s(model.fuel, state, rate, thrust)
        for name in names:
            cols[name].append(np.asarray(values[name], dtype=float)[keep])
        # Each climb starts at its first level with the table's time there.
        cols["initial_condition"].append((np.arange(h.size) == 0)[keep])
    columns = {k: np.concatenate(v) for k, v in cols.items()}
    errors = prediction_errors(columns["time_pred_min"], columns["time_min"],
                               columns["roc_pred_ft_min"], columns["roc_ft_min"],
                               columns["roc_model_ft_min"], columns["altitude_ft"],
                               model.crossover_ft, case.uses_table_rates(table, "roc_ft_min"),
                               "roc_ft_min" if "roc_ft_min" in table else None,
                               columns["initial_condition"])
    first = columns["initial_condition"]
    for q, pred, ref in (("fuel", "fuel_pred_kg", "fuel_kg"),
                         ("distance", "distance_pred_nm", "distance_nm")):
        if pred in columns and ref in columns:
            errors[q] = error_stats(columns[pred], columns[ref], columns["altitude_ft"],
                                    model.crossover_ft, first)
            errors[q]["excludes"] = "the start level of each weight (copied from the table)"
    convergence = {"step_ft": model.step_ft, "max_change_halving_min": conv}
    if model.fuel is not None and model.fuel_mass:
        convergence.update(mass_passes=passes, mass_last_change_kg=mass_change)
    notes = fuel_notes(model.fuel is not None, "fuel_kg" in table, "climb", "fuel_kg")
    return {"columns": columns, "errors": errors, "failures": failures,
            "convergence": convergence, "notes": notes,
            "used": {k: np.concatenate([u[k] for u in used]) for k in used[0]},
            "mass_source": ("fuel model" if model.fuel is not None and model.fuel_mass else
                            "table fuel_kg" if model.fuel_burn and "fuel_kg" in table else
                            "initial weight")}


@dataclass
class DescentModel(PhaseModel):
    weight_kg: float
    step_ft: float
    mass_profile: tuple | None = None
    fuel: object | None = None  # a FuelModel with a descent part: fuel burnt as an output
    fuel_mass: bool = False  # and the mass along the path from it (improved.fuel_model)

    @classmethod
    def from_stage(cls, case, out, table, form=None):
        if "weight_kg" in table:
            # Top-of-descent weight (the table is sorted by altitude).
            weight = float(table["weight_kg"][-1])
        elif case.descent_weight_kg is not None:
            weight = case.descent_weight_kg
        else:
            raise InputError(f"{case.data.descent}: no weight_kg column; set descent.weight_kg "
                             f"in {case.path}")
        fuel = store.load_fuel(out)
        return cls(
            **_load_models(case, out, "descent", case.descent_schedule, form),
            weight_kg=weight,
            mass_profile=((table["altitude_ft"], table["weight_kg"])
                          if case.uses("fuel_burn") and "weight_kg" in table else None),
            fuel=fuel if fuel is not None and fuel.has_descent else None,
            fuel_mass=fuel_mass_from_model(case),
        )

    def mass_kg(self, altitude_ft):
        """Mass along the descent: the table's weights (fuel burn) or the top weight."""
        if self.mass_profile is None:
            return np.full(np.shape(altitude_ft), self.weight_kg)
        return np.interp(altitude_ft, *self.mass_profile)


@dataclass
class DescentPath:
    """Quadrature nodes of one descent table and the states there."""

    h_out: np.ndarray
    t0: float
    nodes: np.ndarray
    weights: np.ndarray
    segs: np.ndarray
    state: FlightState
    poly: np.ndarray  # the polar as quartics in C_L at the nodes


def descent_path(model: DescentModel, table, step_ft) -> DescentPath:
    h_out = table["altitude_ft"]
    nodes, wts, segs = quadrature_nodes(h_out, breaks_ft(model), step_ft)
    state = flight_state(model.velocity, model.thrust, nodes, model.mass_kg(nodes))
    poly = model.polar.cl_polynomial(state.mach, state.altitude_ft)
    return DescentPath(h_out, float(table["time_min"][0]), nodes, wts, segs, state, poly)


def descent_times(model: DescentModel, path: DescentPath, throttle_nodes):
    """Times to descend at the output levels for throttle settings at the nodes."""
    rate, *_ = rates(path.state, throttle_nodes, model.polar, model.wing_area_m2, sign=-1.0,
                     poly=path.poly)
    return integrate(rate, path.weights, path.segs, path.h_out.size, path.t0), rate


def predict_descent(case, model: DescentModel, table, throttle) -> dict:
    """The descent table's levels from its lowest up to its highest (section 5.2).

    Fuel (with a fuel model) and still-air distance are measured from the top of
    descent, the table's highest level, where the descent starts at ``weight_kg``;
    with the fuel model's mass (``fuel_mass``) the mass along the path is that less
    the idle burn from the top (:func:`fly`).
    """
    h = table["altitude_ft"]
    fuel_mass = model.fuel is not None and model.fuel_mass

    def flight(step_ft):
        leg = table_leg(model, h, step_ft, climb=False, throttle=throttle)
        return fly(model, leg, model.mass_kg(h)[None], model.fuel, fuel_mass)

    fl = flight(model.step_ft)
    t0 = float(table["time_min"][0])
    (t,), fuel, (dist,) = integrals(fl, t0)
    fd = {"fuel_kg": None if fuel is None else fuel[0], "distance_nm": dist}
    (t_half,), _, _ = integrals(flight(model.step_ft / 2), t0)
    failures = []
    k = first_stop(fl)[0]
    if k is not None:
        failures.append(f"weight {model.weight_kg:,.0f} kg: no descent at {fl.nodes[k]:,.0f} ft "
                        "(thrust at or above drag)")
        t[fl.segs[k] + 1:] = np.nan
        for v in fd.values():
            if v is not None:
                v[:fl.segs[k] + 1] = np.nan
    mass = model.weight_kg - fd["fuel_kg"] if fuel_mass else model.mass_kg(h)
    state, rate_out, cl, cd, thrust, beta = at_levels(model, fl.leg, mass)
    ref_model = model.altitude.roc_at(None, h, table["time_min"], allow_extrapolation=True)
    ref = table.get("rod_ft_min", ref_model)
    err = t - table["time_min"]
    columns = {"altitude_ft": h, "weight_kg": mass,
               "time_min": table["time_min"], "time_pred_min": t, "error_min": err,
               "error_pct": 100 * err / table["time_min"], "rod_ft_min": ref,
               "rod_pred_ft_min": m_s_to_ft_min(rate_out), "rod_model_ft_min": ref_model,
               "throttle": beta, "tas_m_s": state.tas_m_s, "mach": state.mach,
               "cl": cl, "cd": cd, "thrust_n": thrust, "descent_factor": state.factor,
               "distance_pred_nm": fd["distance_nm"],
               # The descent is integrated from the table's first level and time.
               "initial_condition": np.arange(h.size) == 0}
    errors = prediction_errors(t, table["time_min"], columns["rod_pred_ft_min"], ref, ref_model,
                               h, model.crossover_ft, case.uses_table_rates(table, "rod_ft_min"),
                               "rod_ft_min" if "rod_ft_min" in table else None,
                               columns["initial_condition"])
    has_weights = "weight_kg" in table and np.ptp(table["weight_kg"]) > 0
    if fd["fuel_kg"] is not None:
        columns["fuel_pred_kg"] = fd["fuel_kg"]
        if has_weights:
            columns["fuel_kg"] = table["weight_kg"][-1] - table["weight_kg"]
            top = np.arange(h.size) == h.size - 1
            errors["fuel"] = error_stats(fd["fuel_kg"], columns["fuel_kg"], h,
                                         model.crossover_ft, top)
            errors["fuel"]["excludes"] = "the top of descent (the start, fuel 0)"
    conv = float(np.nanmax(np.abs(t - t_half), initial=0.0))
    mass_conv = ({"mass_passes": int(fl.mass_passes[0]),
                  "mass_last_change_kg": float(fl.mass_change_kg[0])} if fuel_mass else {})
    notes = fuel_notes(model.fuel is not None, has_weights, "descent", "changing weight_kg")
    return {"columns": columns, "errors": errors, "failures": failures, "notes": notes,
            "convergence": {"step_ft": model.step_ft, "max_change_halving_min": conv,
                            **mass_conv},
            "used": used_states(fl, [(state, cl)]),
            "mass_source": ("fuel model" if mass_conv else "table weight_kg"
                            if model.mass_profile is not None else "top-of-descent weight")}
