"""90 % prediction bands from the joint identification (issue 26; docs/identification.md).

The band says what the training tables do not determine; it is built from the
identification alone, never from the errors against a table or a held-out scenario:

- *structural* members: the identification refitted with alternative forms that fit the
  training tables about as well (:func:`structures`: the idle prior's centre moved by
  -/+ its sigma; the thrust correction with / without its Mach slope; C_D0 and k
  constant <-> linear in Mach; one thrust knot more);
- *parameter* uncertainty of each member: the linearised covariance of its weighted
  least squares, ``s^2 (J'J)^-1`` over the free parameters (those not held by a bound),
  J the identification's own Jacobian (its weighting and prior row), ``s^2`` the data
  residual variance ``RSS / (n - p)``, times ``(1 + rho) / (1 - rho)``, rho the lag-1
  correlation of the residual along each table (a smooth model error is not n
  independent errors: n / that factor is the effective number of rows); ``DRAWS``
  Gaussian draws per member (fixed seed), clipped to the identification's bounds;
- the reference engine's Mach shape where the training tables do not see it: a thrust
  factor ``1 + a(h) prod_i (M - M_i(h))`` over the training climbs' distinct speed
  schedules ``M_i(h)`` (in a descent, idle = f x this thrust: the training descents'),
  zero on each of them, so it fits them exactly for any ``a``. One climb schedule: the
  slope; two (the per-knot Mach slopes fit the slope): the curvature. ``a(h)`` is drawn
  in the range of that quantity of Bartel & Young's maximum-climb-thrust model over
  stated engine parameters, relative to the case's own reference engine
  (:func:`mach_shape_range`; less the member's fitted slope for a slope);
- the temperature law (BADA 3's corner and lapse, models/thrust_temperature.py): without
  a training table off ISA drawn uniformly over its prior range; with one, drawn from
  the fitted law's posterior (identify._temperature_fit: its prior and the tables'
  precision, the latter scaled like the member's covariance), linearised in (corner,
  thrust ratio at the warmest training day): one warm day fixes that ratio and leaves
  the corner to the prior, a curved ridge in (corner, lapse).

``bands.json`` (written by derive-drag next to identification.json) holds every member's
models; :func:`ensemble` stacks them so that :func:`apm_cli.predict.fly` flies the whole
ensemble in one call (rows = members x weights), along the point prediction's masses at
a coarse step (:func:`spread`). The band is the point prediction plus the 5th and 95th
percentiles of the members' differences from the identified member, per output level.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, replace

import numpy as np

from . import identify, predict
from .models import physical as phys

DRAWS = 12          # covariance draws per structural member
SEED = 2026
RHO_MAX = 0.95
EQUAL_FIT = 1.25  # a form alternative's RMS rate misfit / the identified one, at most
# The Mach shape's range: what Bartel & Young's maximum-climb-thrust model (J. Aircraft
# 45(4), 2008, Eqs. 15-19; :func:`bartel_young_climb_ratio`) gives over these stated ranges,
# relative to the case's own reference engine (:func:`mach_shape_range`). The bypass ratio
# does not enter that model's Mach dependence (only its level, through the cruise thrust).
CLIMB_MODEL_RANGES = {"cruise_mach": (0.72, 0.85),          # transport turbofans' cruise
                      "cruise_altitude_ft": (30000.0, 41000.0),  # their cruise levels
                      "roc_ft_min": (1000.0, 4000.0)}       # their Table 3: slow..fast climb
MACH_MARGIN = 0.10   # the shape's range taken over the schedules' Mach at h +- this
SHAPE_KNOTS_FT = tuple(float(x) for x in range(0, 42001, 2000))
LAPSE_RANGE = (0.5, 1.5)   # x the case's lapse per K: BADA 3 jets span about this
CORNER_RANGE_K = 5.0       # +- K about the case's corner
LAPSE_MAX = 0.05           # identify._temperature_fit's bound on the lapse [1/K]
QUANTITIES = (("time", "time_pred_min", "min"), ("fuel", "fuel_pred_kg", "kg"),
              ("distance", "distance_pred_nm", "nm"))


def bartel_young_climb_ratio(mach, h_m, cruise_mach, cruise_altitude_m, roc_ft_min):
    """F / F_cr, maximum climb thrust over the top-of-climb thrust, of Bartel & Young's
    climb model ("Simplified thrust and fuel consumption models for modern two-shaft
    turbofan engines", J. Aircraft 45(4), 2008, Eqs. 15-19, their Tables 2-4 as linear
    fits, as openap's Thrust.climb): above 30,000 ft d ln(p / p_cr) + (M / M_cr)^-0.11,
    10,000-30,000 ft (V / V_ref)^-0.1 (p / p_cr)^(n - 0.355 V / V_ref), below a line in p
    through the 10,000 ft value; V CAS, V_ref the CAS at (M_cr, h_cr)."""
    from . import atmosphere as isa

    m = np.asarray(mach, dtype=float)
    h = np.asarray(h_m, dtype=float)
    p, p_cr, p10 = isa.pressure_pa(h), isa.pressure_pa(cruise_altitude_m), isa.pressure_pa(
        3048.0)
    v = isa.mach_to_cas(m, h) / isa.mach_to_cas(cruise_mach, cruise_altitude_m)
    d = -0.4204 * m / cruise_mach + 1.0824                                  # Table 2
    seg3 = d * np.log(p / p_cr) + (m / cruise_mach) ** -0.11                # Eqs. 15-16
    n = 2.667e-05 * roc_ft_min + 0.8633                                     # Table 3
    a = v ** -0.1                                                           # Eq. 18
    seg2 = a * (p / p_cr) ** (-0.355 * v + n)                               # Eq. 17
    mm = -1.2043e-1 * v - 8.8889e-9 * roc_ft_min ** 2 + 2.4444e-5 * roc_ft_min + 4.7379e-1
    seg1 = mm * (p / p_cr) + (a * (p10 / p_cr) ** (-0.355 * v + n) - mm * p10 / p_cr)  # Eq. 19
    h_ft = h / 0.3048
    return np.where(h_ft > 30000.0, seg3, np.where(h_ft > 10000.0, seg2, seg1))


def mach_shape_quantity(ratio, mach, order: int, e: float = 1e-3):
    """What the band's Mach factor draws, of a thrust ratio ``ratio(M)`` (to the member's
    engine): order 1 the slope d ln R / dM, order 2 the curvature R'' / (2 R) (what a
    factor 1 + c (M - M1)(M - M2) leaves when the slope is fitted)."""
    r0, rp, rm = ratio(mach), ratio(mach + e), ratio(mach - e)
    if order == 1:
        return (np.log(rp) - np.log(rm)) / (2 * e)
    return (rp - 2 * r0 + rm) / (2 * e ** 2 * r0)


def mach_shape_range(reference_thrust_n, zeros, order: int, knots_ft=SHAPE_KNOTS_FT,
                     ranges=None, points: int = 5, mach_limits=(0.0, np.inf)):
    """(lo, hi) at ``knots_ft`` of :func:`mach_shape_quantity` of R = T_BY / T_ref over
    Bartel-Young climb engines (``ranges``: CLIMB_MODEL_RANGES, ``points`` values each,
    every combination) and over Mach within MACH_MARGIN of the schedules ``zeros`` at
    that altitude, inside ``mach_limits`` (the reference engine's table: its shape is not
    known beyond); T_ref = ``reference_thrust_n(mach, h_m)``, the case's reference engine."""
    r = ranges or CLIMB_MODEL_RANGES
    g = np.stack(np.meshgrid(*(np.linspace(*r[k], points) for k in (
        "cruise_mach", "cruise_altitude_ft", "roc_ft_min")), indexing="ij"), -1).reshape(-1, 3)
    lo, hi = [], []
    for h_ft in knots_ft:
        h = h_ft * 0.3048
        mz = [float(z.mach_number(np.array(h))) for z in zeros]
        e = 2e-3  # mach_shape_quantity's difference step stays inside the limits
        machs = np.linspace(max(min(mz) - MACH_MARGIN, mach_limits[0] + e),
                            min(max(mz) + MACH_MARGIN, mach_limits[1] - e), 9)
        hh = np.full(machs.shape, h)

        def ratio(m, h=h, hh=hh):
            return bartel_young_climb_ratio(m[None], h, g[:, :1], g[:, 1:2] * 0.3048,
                                            g[:, 2:]) / reference_thrust_n(m, hh)[None]

        q = mach_shape_quantity(ratio, machs, order)
        lo.append(float(q.min()))
        hi.append(float(q.max()))
    return np.array(lo), np.array(hi)


def training_schedules(case, phase: str) -> list:
    """The distinct speed schedules of the case's ``phase`` tables, primary and
    ``data.training`` (the case's own first)."""
    own = case.climb_schedule if phase == "climb" else case.descent_schedule
    out = [own]
    for t in case.data.training:
        s = t.schedule if t.schedule is not None else own
        if t.phase == phase and s not in out:
            out.append(s)
    return out


def shape_zeros(schedules: list, order: int) -> list:
    """The Mach factor's zeros: the schedules, the last repeated up to ``order`` (one
    descent schedule under a curvature: a double zero, the slope being the climbs')."""
    return list(schedules) + [schedules[-1]] * max(order - len(schedules), 0)


def member_slope(member: dict, knots_ft) -> np.ndarray:
    """d ln(correction) / dM of a member at ``knots_ft``: its fitted Mach slope."""
    c = member["thrust_correction"]
    h = np.asarray(knots_ft, dtype=float)
    v = _knot_values(h, [c["knots_ft"]], [c["values"]])[0]
    s = c["mach_slope"] + (_knot_values(h, [c["knots_ft"]], [c["mach_values"]])[0]
                           if c.get("mach_values") else 0.0)
    return s / v


def shape_draw(member: dict, x: float, ranges: dict, orders: dict) -> dict:
    """A member's Mach factor coefficient a(h) per phase at the range's knots, for the
    draw ``x`` in [-1, 1]: lo + (x + 1) / 2 (hi - lo), the same engine in climb and
    descent; a slope (that phase's order 1) less the member's own fitted slope."""
    k = ranges["altitude_ft"]
    out = {"draw": x, "altitude_ft": k}
    for ph in ("climb", "descent"):
        lo, hi = (np.asarray(v) for v in ranges[ph])
        own = member_slope(member, k) if orders[ph] == 1 else 0.0
        out[ph] = [float(v) for v in lo + (x + 1) / 2 * (hi - lo) - own]
    return out


def structures(settings: identify.Settings) -> list[tuple[str, identify.Settings]]:
    """The identification's form and its alternatives: the idle prior's centre at -/+ its
    sigma, the correction's Mach slope toggled, C_D0 and k constant <-> linear in Mach,
    one thrust knot more. :func:`build` keeps a form alternative only if it fits the
    tables about as well (RMS within EQUAL_FIT of the identified)."""
    out = [("identified", settings)]
    if settings.idle_prior is not None and settings.idle_fixed is None:
        f0, sig = settings.idle_prior
        out += [(f"idle prior {f0 + d * sig:.3f}", replace(settings, idle_prior=(f0 + d * sig,
                                                                                sig)))
                for d in (-1.0, 1.0)]
    out += [("Mach slope " + ("off" if settings.mach_term else "on"),
             replace(settings, mach_term=not settings.mach_term)),
            ("C_D0, k " + ("linear" if settings.polar_mach_degree == 0 else "constant")
             + " in Mach", replace(settings, polar_mach_degree=1 - settings.polar_mach_degree)),
            (f"{settings.n_knots + 1} thrust knots",
             replace(settings, n_knots=settings.n_knots + 1, knots_ft=()))]
    return out


def covariance(fit_: identify.Fit) -> tuple[np.ndarray, np.ndarray, dict]:
    """(free mask, covariance of the free parameters, its record) of a fit (module docs)."""
    p, theta = fit_.problem, fit_.theta
    lo, hi = p.bounds()
    tol = 1e-9 * np.maximum(1.0, np.abs(lo)), 1e-9 * np.maximum(1.0, np.abs(hi))
    free = fit_.free & ~((theta <= lo + tol[0]) | (theta >= hi - tol[1]))
    n, k = p.n_data(), int(free.sum())
    r = p.residual(theta)[:n]
    ends = np.cumsum([x.size for x in p.rows])
    nxt = np.ones(n - 1, dtype=bool)
    nxt[ends[:-1] - 1] = False  # no pair across two tables
    rho = float(np.clip(np.sum(r[:-1][nxt] * r[1:][nxt]) / np.sum(r ** 2), 0.0, RHO_MAX))
    inflation = (1 + rho) / (1 - rho)
    s2 = float(np.sum(r ** 2) / max(n - k, 1)) * inflation
    scale = p.typical(theta)[free]
    J = p.jacobian(theta)[:, free] * scale  # scaled: C_D0 and c_wave differ by 1e4
    # the climbs' and the descents' misfit each its own variance (rho and RSS per phase,
    # the degrees of freedom shared by rows): a form error of one phase (another thrust
    # family's climbs) says nothing about the precision of the other's (the idle's) rows
    phase = np.concatenate([[x.phase] * x.size for x in p.rows])
    w = np.empty(n)
    by_phase = {}
    for ph in dict.fromkeys(phase):
        sel = phase == ph
        rs, nx = r[sel], nxt & sel[:-1] & sel[1:]
        rh = float(np.clip(np.sum(r[:-1][nx] * r[1:][nx]) / np.sum(rs ** 2), 0.0, RHO_MAX))
        v = float(np.sum(rs ** 2) / max(sel.sum() * (1 - k / n), 1)) * (1 + rh) / (1 - rh)
        w[sel] = 1.0 / v
        by_phase[str(ph)] = {"residual_lag1_correlation": rh,
                             "residual_sigma_ft_min": float(np.sqrt(v))}
    precision = (J[:n] * w[:, None]).T @ J[:n]
    s = p.settings
    if s.idle_prior is not None and s.prior_rate_sigma_ft_min:
        # the idle prior at its own weight: its precision is 1 / sigma_f^2, as stated. The
        # Mach slopes' ridge rows (after it) are left out: a regulariser whose strength
        # cross-validation chose for the point fit, not information about the slopes.
        jp = J[n:n + p.n_idle]
        precision += jp.T @ jp / s.prior_rate_sigma_ft_min ** 2
    cov = np.linalg.pinv(precision) * np.outer(scale, scale)
    names = [nm for nm, f in zip(p.names, free, strict=True) if f]
    return free, cov, {"n": n, "free": names, "residual_lag1_correlation": rho,
                       "variance_inflation": inflation, "residual_sigma_ft_min": float(np.sqrt(s2)),
                       "by_phase": by_phase,
                       "mach_ridge_rows": "left out" if p._shrink else "none",
                       "sigma": dict(zip(names, map(float, np.sqrt(np.diag(cov))),
                                         strict=True))}


def member_record(p: identify.Problem, theta, label: str, temp,
                  mach_shape: dict | float = 0.0) -> dict:
    """One member: its models, its temperature law and its Mach shape's coefficient."""
    nk = len(p.knots_ft)
    pol = p.polar(theta)
    return {"label": label,
            "thrust_correction": {"knots_ft": list(p.knots_ft),
                                  "values": [float(x) for x in theta[:nk]],
                                  "mach_slope": p.mach_slope(theta),
                                  "mach_values": list(p.mach_values(theta)),
                                  "mach_ref": p.mach_ref, "mach_form": p.mach_variable},
            "polar": {"cd0": list(pol.cd0), "k": list(pol.k), "c_wave": pol.c_wave},
            "idle_altitude_ft": list(p.idle_knots_ft or p.idle_range_ft),
            "idle_values": [float(x) for x in theta[-p.n_idle:]],
            "temperature": {"corner_k": temp[0], "lapse_per_k": temp[1]},
            "mach_shape": mach_shape}


def temperature_draws(law: dict | None, warm_k: float, s2_ft_min2: float, z: np.ndarray):
    """(corner K, lapse 1/K) per row of the standard normals ``z`` (D, 2): the fitted
    law's posterior, the tables' precision scaled to the member's residual variance
    ``s2`` (correlation-inflated, as its covariance) and the prior's as stated,
    linearised in (corner, thrust ratio at ``warm_k``): along the ridge one warm day
    leaves, the ratio held within its error and the corner moved."""
    v = {q["name"]: float(q["value"]) for q in law["parameters"]}
    c0, l0 = v["corner_k"], v["lapse_per_k"]
    prior = np.diag(1.0 / np.asarray(law["prior"]["sigma"], dtype=float) ** 2)
    data = np.asarray(law["data_precision"]) * law["rate_sigma_ft_min"] ** 2 / s2_ft_min2
    cov = np.linalg.pinv(data + prior)
    # (corner, lapse) -> (corner, g), g = 1 - lapse (warm_k - corner) (unclipped)
    a = np.array([[1.0, 0.0], [l0, -(warm_k - c0)]])
    cg = a @ cov @ a.T
    d = z @ np.linalg.cholesky(cg + 1e-30 * np.eye(2)).T
    g = 1.0 - l0 * (warm_k - c0) + d[:, 1]
    # the corner below the warm day by at least what the lapse bound (identify's) allows
    corner = np.minimum(c0 + d[:, 0], warm_k - np.maximum(1.0 - g, 0.0) / LAPSE_MAX)
    lapse = np.clip((1.0 - g) / np.maximum(warm_k - corner, 1e-9), 0.0, LAPSE_MAX)
    return np.column_stack([corner, lapse])


def build(case, problem: identify.Problem, point: identify.Fit) -> dict:
    """bands.json's content: the ensemble's members (the identified fit first)."""
    rng = np.random.default_rng(SEED)
    # the law the identification flew: fitted when a table lies above ISA, else the case's
    corner, lapse = problem.settings.temperature
    warm_k = max([t.isa_deviation_k or 0.0 for t in case.data.training] or [0.0])
    law = (point.study or {}).get("temperature")
    if warm_k > 0 and not (law and "data_precision" in law):
        law = None  # a fit without fit_case's law study: the law held at its value
    schedules, dsched = training_schedules(case, "climb"), training_schedules(case, "descent")
    order = min(len(schedules), 2)  # one schedule: the slope; two or more: the curvature
    # a descent: its own schedules' count, at least the climbs' order (their slope known)
    orders = {"climb": order, "descent": min(max(order, len(dsched)), 2)}
    ref = identify.reference_thrust_model(case)
    ranges = {"altitude_ft": list(SHAPE_KNOTS_FT)}
    for ph, zs in (("climb", schedules), ("descent", dsched)):
        ranges[ph] = [list(map(float, x)) for x in mach_shape_range(
            ref.thrust_n, zs, orders[ph], mach_limits=ref.mach_range)]
    rms0 = point.problem.data_rms_ft_min(point.theta)
    members, records, left_out = [], [], []
    for label, s in structures(problem.settings):
        f = point if label == "identified" else identify.fit(replace(problem, settings=s))
        rms = f.problem.data_rms_ft_min(f.theta)
        if not label.startswith(("identified", "idle prior")) and rms > EQUAL_FIT * rms0:
            left_out.append({"label": label, "rms_ft_min": rms})
            continue
        free, cov, rec = covariance(f)
        lo, hi = f.problem.bounds()
        rec.update(label=label, rms_ft_min=rms)
        records.append(rec)
        draws = rng.multivariate_normal(np.zeros(int(free.sum())), cov, DRAWS,
                                        method="eigh")
        if warm_k <= 0:
            temps = np.column_stack([corner + CORNER_RANGE_K * rng.uniform(-1, 1, DRAWS),
                                     lapse * rng.uniform(*LAPSE_RANGE, DRAWS)])
        elif law is None:
            temps = np.tile([corner, lapse], (DRAWS, 1))
        else:
            temps = temperature_draws(law, warm_k, rec["residual_sigma_ft_min"] ** 2,
                                      rng.standard_normal((DRAWS, 2)))
        shapes = rng.uniform(-1, 1, DRAWS)
        first = member_record(f.problem, f.theta, label, (corner, lapse))
        members.append({**first, "mach_shape": shape_draw(first, 0.0, {
            **ranges, "climb": [[0.0] * len(SHAPE_KNOTS_FT)] * 2,
            "descent": [[0.0] * len(SHAPE_KNOTS_FT)] * 2}, {"climb": 2, "descent": 2})})
        for d, t, x in zip(draws, temps, shapes, strict=True):
            th = f.theta.copy()
            th[free] += d
            m = member_record(f.problem, np.clip(th, lo, hi), label,
                              (float(t[0]), float(t[1])))
            members.append({**m, "mach_shape": shape_draw(m, float(x), ranges, orders)})
    return {"stage": "derive-drag", "construction": __doc__.split("\n\n")[1],
            "percentiles": [5, 95], "draws_per_structure": DRAWS, "seed": SEED,
            "temperature_law": (
                {"corner_k": [corner - CORNER_RANGE_K, corner + CORNER_RANGE_K],
                 "lapse_per_k": [lapse * LAPSE_RANGE[0], lapse * LAPSE_RANGE[1]]}
                if warm_k <= 0 else "held at the fitted law" if law is None else
                f"the fitted law's posterior, along the ridge of ISA+{warm_k:g}"),
            "mach_shape": {"schedules": [dataclasses.asdict(x) for x in schedules],
                           "descent_schedules": [dataclasses.asdict(x) for x in
                                                 shape_zeros(dsched, orders["descent"])],
                           "order": order, "descent_order": orders["descent"], **ranges,
                           "unit": {ph: "per Mach" if o == 1 else "per Mach^2"
                                    for ph, o in orders.items()},
                           "model": {"Bartel-Young climb (Eqs. 15-19)": CLIMB_MODEL_RANGES,
                                     "mach_margin": MACH_MARGIN}},
            "structures": records, "left_out": left_out, "members": members}


# --- the ensemble as models predict.fly takes -----------------------------------------------


@dataclass(frozen=True)
class EnsembleThrust:
    """The reference engine x each member's correction: thrust (R, K), rows = members x
    ``repeat`` (the weights)."""

    base: object
    members: tuple
    repeat: int = 1
    schedules: tuple = ()  # the training climbs' SpeedSchedules (the Mach shape's zeros)
    descent_schedules: tuple = ()  # the training descents' (in a descent: the zeros)
    descent: bool = False  # the leg: idle thrust = f x this, its zeros the descents'

    @property
    def breaks_ft(self):
        return self.base.breaks_ft

    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        t = self.base.thrust_n(mach, altitude_m, throttle, allow_extrapolation)
        h_ft = predict.m_to_ft(np.asarray(altitude_m, dtype=float))
        mach = np.asarray(mach, dtype=float)
        zeros = self.descent_schedules if self.descent and self.descent_schedules else \
            self.schedules
        dm = np.prod([mach - x.mach_number(altitude_m) for x in zeros], axis=0)
        c = [m["thrust_correction"] for m in self.members]
        corr = _knot_values(h_ft, [x["knots_ft"] for x in c], [x["values"] for x in c])
        dm_ref = mach - np.array([x["mach_ref"] for x in c])[:, None]
        corr += np.array([x["mach_slope"] for x in c])[:, None] * dm_ref
        # a Mach term per knot (two schedules): the climb rating's; a descent's idle thrust
        # flies without it, as the identification fits it (physical.CorrectedThrust.for_idle)
        if not self.descent and any(x.get("mach_values") for x in c):
            # what m_j multiplies (physical.thrust_correction): M - M_ref, or the reference
            # engine's own log Mach lapse (mach_form lapse)
            lapse = {r: phys.lapse_log(self.base, mach, h_ft, r) for r in
                     {x["mach_ref"] for x in c if x.get("mach_form") == "lapse"}}
            x_m = np.array([lapse[x["mach_ref"]] if x.get("mach_form") == "lapse" else dm
                            for x, dm in zip(c, np.broadcast_to(dm_ref, (len(c), np.size(h_ft))),
                                             strict=True)])
            corr += _knot_values(h_ft, [x["knots_ft"] for x in c],
                                 [x.get("mach_values") or [0.0] * len(x["values"])
                                  for x in c]) * x_m
        ph = "descent" if self.descent and self.descent_schedules else "climb"
        sh = [m.get("mach_shape", 0.0) for m in self.members]
        a = _knot_values(h_ft, [x["altitude_ft"] if isinstance(x, dict) else [0.0] for x in sh],
                         [x[ph] if isinstance(x, dict) else [_shape(m)]
                          for x, m in zip(sh, self.members, strict=True)])
        corr *= 1.0 + a * dm
        return t * np.repeat(corr, self.repeat, axis=0)

    def __getattr__(self, name):
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)


@dataclass(frozen=True)
class EnsemblePolar:
    """Each member's parabolic polar + Korn/Lock wave term, per row (R, 1) coefficients."""

    point: phys.PhysicalPolar  # the identified polar: Mach range and wing geometry
    coef: np.ndarray           # (R, 5): cd0_lo, cd0_hi, k_lo, k_hi, c_wave
    form: str = "physical"

    def cd(self, cl, mach, altitude_ft=None, allow_extrapolation=False):
        p = self.point
        u = phys.mach_fraction(mach, p.mach_range)
        c = [self.coef[:, i:i + 1] for i in range(5)]
        wave = phys.wave_drag_coefficient(mach, cl, 1.0, p.sweep_rad, p.thickness_to_chord,
                                          p.technology_factor)
        return (c[0] + (c[1] - c[0]) * u + (c[2] + (c[3] - c[2]) * u) * cl ** 2
                + c[4] * wave)

    def cl_polynomial(self, mach, altitude_ft=None):
        m = np.asarray(mach, dtype=float)
        return lambda cl: self.cd(cl, m)

    def rows(self, idx) -> EnsemblePolar:
        return replace(self, coef=self.coef[idx])


@dataclass(frozen=True)
class EnsembleIdle:
    """Each member's idle fraction of the maximum climb thrust, (R, K)."""

    members: tuple
    repeat: int = 1

    def __call__(self, altitude_ft):
        h = np.asarray(altitude_ft, dtype=float)
        return np.repeat(_knot_values(h, [m["idle_altitude_ft"] for m in self.members],
                                      [m["idle_values"] for m in self.members]),
                         self.repeat, axis=0)


def _shape(member: dict) -> float:
    """The member's Mach-shape draw in [-1, 1] (older builds: the coefficient itself)."""
    x = member.get("mach_shape", member.get("mach_shape_per_mach", 0.0))
    return x["draw"] if isinstance(x, dict) else x


def _knot_values(h_ft, knots, values) -> np.ndarray:
    """(M, K): each member's piecewise-linear function (physical.hat_basis; one value:
    constant) at ``h_ft``, the basis computed once per distinct knot set."""
    out = np.empty((len(knots), np.size(h_ft)))
    groups: dict = {}
    for i, (k, v) in enumerate(zip(knots, values, strict=True)):
        groups.setdefault((tuple(k), len(v)), []).append(i)
    for (k, n), idx in groups.items():
        v = np.array([values[i] for i in idx])
        basis = (np.ones((np.size(h_ft), 1)) if n == 1
                 else phys.hat_basis(np.ravel(h_ft), k))
        out[idx] = v @ basis.T
    return out


@dataclass(frozen=True)
class Ensemble:
    thrust: EnsembleThrust
    polar: EnsemblePolar
    wing_area_m2: float
    throttle: EnsembleIdle
    temperature: np.ndarray  # (R, 2): corner_k, lapse_per_k
    features: np.ndarray     # (M, F): what each member varies (:func:`driver`)
    feature_names: tuple
    size: int                # members


def ensemble(record: dict, base_thrust, point_polar, wing_area_m2: float,
             repeat: int = 1) -> Ensemble:
    """The members of bands.json as one set of models, each member ``repeat`` times
    (rows member-major: row = member * repeat + weight)."""
    ms = tuple(record["members"])
    coef = np.array([[*m["polar"]["cd0"], *m["polar"]["k"], m["polar"]["c_wave"]]
                     for m in ms])
    temp = np.array([[m["temperature"]["corner_k"], m["temperature"]["lapse_per_k"]]
                     for m in ms])
    base = getattr(base_thrust, "base", base_thrust)
    labels = list(dict.fromkeys(m["label"] for m in ms))[1:]  # the identified form first
    feats = np.column_stack([[m["label"] == lab for m in ms] for lab in labels]
                            + [[_shape(m) for m in ms], temp[:, 1], temp[:, 0]])
    names = (*labels, "reference-engine Mach shape", "temperature lapse", "temperature corner")
    from .schedule import SpeedSchedule

    sched = tuple(SpeedSchedule(**x) for x in (record["mach_shape"]["schedules"]
                                               if "mach_shape" in record
                                               else [record["climb_schedule"]]))
    dsched = tuple(SpeedSchedule(**x) for x in record.get("mach_shape", {}).get(
        "descent_schedules", []))
    return Ensemble(EnsembleThrust(base, ms, repeat, sched, dsched),
                    EnsemblePolar(point_polar,
                                                                   np.repeat(coef, repeat, 0)),
                    wing_area_m2, EnsembleIdle(ms, repeat), np.repeat(temp, repeat, 0),
                    feats.astype(float), names, len(ms))


def fly(ens: Ensemble, leg: predict.Leg, mass_levels_kg, fuel=None, fuel_mass=False,
        isa_deviation_k: float | None = None):
    """Every member at every weight in one :func:`predict.fly` call: integrals (M, W, L)
    (time [min] from the lowest level, fuel [kg], distance [NM]) in ascending levels."""
    from .models.thrust_temperature import thrust_temperature_factor

    m_lv = np.asarray(mass_levels_kg, dtype=float)
    W = m_lv.shape[0]
    leg = replace(leg, throttle=None if leg.climb else ens.throttle)
    ens = replace(ens, thrust=replace(ens.thrust, descent=not leg.climb))
    if isa_deviation_k:  # each member's temperature law
        leg = replace(leg, thrust_factor=thrust_temperature_factor(
            isa_deviation_k, ens.temperature[:, :1], ens.temperature[:, 1:]))
    fl = predict.fly(ens, leg, np.tile(m_lv, (ens.size,) + (1,) * (m_lv.ndim - 1)), fuel,
                     fuel_mass)
    t, f, d = integrals(fl)
    shape = (ens.size, W, -1)
    return t.reshape(shape), None if f is None else f.reshape(shape), d.reshape(shape)


def integrals(fl: predict.Flight):
    """predict.integrals for all rows at once (its per-row loop is the ensemble's cost):
    time [min], fuel [kg] and still-air distance [NM] at the levels, NaN past a stop."""
    n = np.size(fl.leg.levels_ft)
    starts = np.searchsorted(fl.segs, np.arange(n - 1))  # nodes ascending, by segment
    dt = predict._node_dt_s(fl.weights, fl.pressure_rate_m_s)
    sin_g = np.clip(fl.rate_m_s / fl.state.tas_m_s, -1.0, 1.0)
    ground = fl.state.tas_m_s * np.sqrt(1.0 - sin_g ** 2) * dt / predict.NM_M

    def levels(per_node, from_top):
        seg = np.add.reduceat(per_node, starts, axis=-1)
        zero = np.zeros(seg.shape[:-1] + (1,))
        if from_top:
            return np.concatenate([np.cumsum(seg[..., ::-1], axis=-1)[..., ::-1], zero], -1)
        return np.concatenate([zero, np.cumsum(seg, axis=-1)], axis=-1)

    down = not fl.leg.climb
    fuel = None if fl.fuel_flow_kg_s is None else levels(fl.fuel_flow_kg_s * dt, down)
    return levels(dt / 60.0, False), fuel, levels(ground, down)


def percentiles(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p05, p95) over the members (axis 0); NaN where most members stop."""
    if np.isfinite(values).all():  # the usual case: nanpercentile is 10 x slower
        lo, hi = np.percentile(values, [5, 95], axis=0)
    else:
        with warnings.catch_warnings():  # all-NaN levels (past every member's stop)
            warnings.simplefilter("ignore", RuntimeWarning)
            lo, hi = np.nanpercentile(values, [5, 95], axis=0)
    bad = np.mean(np.isnan(values), axis=0) > 0.5
    return np.where(bad, np.nan, lo), np.where(bad, np.nan, hi)


def driver(ens: Ensemble, values: np.ndarray, idx) -> str:
    """The part that drives the band at column ``idx``: the members' spread there
    regressed on what each member varies (its structure, Mach shape, temperature law);
    the largest share of the variance, the rest being the parameter covariance's."""
    v = values[:, idx]
    ok = np.isfinite(v)
    if ok.sum() < 3:
        return "none"
    X = ens.features[ok]
    X = X - X.mean(axis=0)
    y = v[ok] - v[ok].mean()
    b = np.linalg.lstsq(X, y, rcond=None)[0]
    share = [float(np.var(X[:, j] * b[j])) for j in range(X.shape[1])]
    share.append(float(np.var(y - X @ b)))
    return (*ens.feature_names, "parameter covariance")[int(np.argmax(share))]


def half_width_pct(cols: dict, q: str = "time", col: str = "time_pred_min",
                   unit: str = "min") -> np.ndarray:
    """Half the band's width [% of the point prediction]; NaN where that is zero."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 50.0 * (cols[f"{q}_pred_p95_{unit}"] - cols[f"{q}_pred_p05_{unit}"]) / np.abs(
            cols[col])


def stats(columns: dict) -> dict:
    """Band statistics of prediction columns: median and max half-width [% of the
    predicted value] per quantity, where the widest time band is, and the fraction of
    the reference (``time_min``) inside the band (start levels excluded)."""
    out = {}
    for q, col, unit in QUANTITIES:
        lo, hi = columns.get(f"{q}_pred_p05_{unit}"), columns.get(f"{q}_pred_p95_{unit}")
        if lo is None or col not in columns:
            continue
        hw = half_width_pct(columns, q, col, unit)
        ok = np.isfinite(hw)
        if not ok.any():
            continue
        i = int(np.flatnonzero(ok)[np.argmax(hw[ok])])
        out[q] = {"median_half_width_pct": float(np.median(hw[ok])),
                  "max_half_width_pct": float(hw[i]),
                  "widest_at": {"altitude_ft": float(columns["altitude_ft"][i]),
                                "weight_kg": float(columns["weight_kg"][i])}}
        ref = {"time": "time_min", "fuel": "fuel_kg", "distance": "distance_nm"}[q]
        if ref in columns:
            r = columns[ref]
            m = ok & np.isfinite(r) & (r > 0) & ~columns.get("initial_condition",
                                                             np.zeros(r.shape, bool))
            if m.any():
                out[q]["reference_inside"] = float(np.mean((lo[m] <= r[m]) & (r[m] <= hi[m])))
    return out


# The ensemble flies at this step (or the point's, if coarser): its spread about member 0
# (the identified fit, at the same step) is added to the point prediction. The spread
# changes by < 1e-5 of the time from a 300 ft to a 1000 ft step (a320 scenarios).
BAND_STEP_FT = 1000.0


def spread(ens: Ensemble, leg: predict.Leg, mass_levels_kg, fuel=None,
           isa_deviation_k: float | None = None):
    """(time, fuel, distance) of every member minus the identified one (M, W, L),
    ascending levels, flown at BAND_STEP_FT (the discretisation cancels) along the point
    prediction's masses ``mass_levels_kg`` (W, L): a member's own fuel burn changes its
    mass by a fraction of the band, and the fixed-point mass passes would cost 5 x."""
    leg = replace(leg, step_ft=max(leg.step_ft, BAND_STEP_FT))
    return tuple(None if x is None else x - x[:1] for x in
                 fly(ens, leg, mass_levels_kg, fuel, False, isa_deviation_k))


def add_band(columns: dict, point: dict, deltas: dict) -> None:
    """The band columns: the point value plus the p05 / p95 of the members' spread."""
    for q, _, unit in QUANTITIES:
        if deltas.get(q) is None or point.get(q) is None:
            continue
        lo, hi = percentiles(deltas[q])
        columns[f"{q}_pred_p05_{unit}"] = point[q] + np.minimum(lo, 0.0)
        columns[f"{q}_pred_p95_{unit}"] = point[q] + np.maximum(hi, 0.0)


def applies(case, model) -> bool:
    """Bands fly the identification's models: improved with its own (physical) polar."""
    return case.uses("joint_identification") and model.polar.form == "physical"


def load(out):
    """bands.json, or None in a build made before it existed (no bands, no failure)."""
    from . import store

    if not (out / "bands.json").is_file():
        return None
    return store.read_artefact(out, "bands.json", "derive-drag")


def finish(cols: dict, deltas: dict, ens: Ensemble) -> dict:
    """Add the band columns to ``cols`` (the members' spread ``deltas`` (M, rows) per
    quantity); their statistics, with what drives the widest time band."""
    add_band(cols, {q: cols.get(c) for q, c, _ in QUANTITIES}, deltas)
    st = stats(cols)
    if "time" in st:
        hw = half_width_pct(cols)
        ok = np.isfinite(hw)
        st["time"]["driven_by"] = driver(ens, deltas["time"],
                                         int(np.flatnonzero(ok)[np.argmax(hw[ok])]))
    return {**st, "members": ens.size}


def table_bands(case, model, table, record: dict, result: dict, throttle=None) -> dict:
    """Band columns of a table re-prediction (predict.predict_climb / predict_descent's
    result, changed in place) and their statistics."""
    cols = result["columns"]
    climb = throttle is None
    if climb:
        weights = predict._weights(table)
        groups = predict._by_levels(weights)
    else:
        weights, groups = [table], [[0]]
    per_w: dict = {}
    for group in groups:
        rows_list = [weights[i] for i in group]
        ens = ensemble(record, model.thrust, model.polar, model.wing_area_m2, len(group))
        h = rows_list[0]["altitude_ft"]
        if climb:  # the point's masses at the levels (past a stop: its last)
            leg = predict.table_leg(model, h, model.step_ft)
            m = np.stack([np.resize(cols["mass_kg"][cols["weight_kg"] == r["weight_kg"][0]],
                                    h.size) for r in rows_list])
            for j, r in enumerate(rows_list):
                n = int(np.sum(cols["weight_kg"] == r["weight_kg"][0]))
                m[j, n:] = m[j, n - 1]
        else:
            leg = predict.table_leg(model, h, model.step_ft, climb=False, throttle=throttle)
            m = np.asarray(cols["weight_kg"], dtype=float)[None]
        t, f, d = spread(ens, leg, m, model.fuel)
        for j, i in enumerate(group):
            per_w[i] = {"time": t[:, j], "fuel": None if f is None else f[:, j],
                        "distance": d[:, j]}
    # the columns: the weights in table order, each to where its point prediction stops
    deltas = {q: [] for q, _, _ in QUANTITIES}
    for i, rows in enumerate(weights):
        n = int(np.sum(cols["weight_kg"] == rows["weight_kg"][0])) if climb else h.size
        for q in deltas:
            x = per_w[i][q]
            deltas[q].append(None if x is None else x[:, :n])
    dq = {q: (None if any(x is None for x in v) else np.concatenate(v, axis=1))
          for q, v in deltas.items()}
    return finish(cols, dq, ens)


def scenario_bands(models, sc, res: dict, record: dict) -> dict:
    """Band columns of one scenario's prediction (scenarios._scenario_columns' result,
    changed in place) and their statistics (the reference inside: start level excluded),
    along the leg the point prediction flew."""
    fl = res["flight"]  # the point prediction's leg, and its masses at the levels
    lg = fl.leg
    m_lv = np.stack([np.interp(lg.levels_ft, fl.nodes, m) for m in fl.state.mass_kg])
    ens = ensemble(record, models.thrust, models.polar, models.wing_area_m2, m_lv.shape[0])
    t, f, d = spread(ens, lg, m_lv, models.fuel, sc.isa_deviation_k)
    up = sc.phase == "climb"
    keep = res["keep"].ravel()

    def flat(x, time=False):
        if x is None:
            return None
        if not up:
            x = (x[..., -1:] - x)[..., ::-1] if time else x[..., ::-1]
        return x.reshape(x.shape[0], -1)[:, keep]

    return finish(res["columns"], {"time": flat(t, True), "fuel": flat(f),
                                   "distance": flat(d)}, ens)
