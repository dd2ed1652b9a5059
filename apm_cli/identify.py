"""Joint identification of thrust correction, drag polar and idle thrust, and how well
the climb and descent tables determine them (identifiability).

The residual is the rate of climb (descent) of every table row, predicted by the
energy equation, Eq. (1), ``dh/dt = (T - D) V / (m g X)``, minus the table's. C_L
comes from the table's own rate (``sin gamma = dh/dt / V``, Eq. 3), so the
residual is bilinear in the parameters (models/physical.py): linear in the
thrust correction and the polar once the idle fraction ``f`` is fixed, and
linear in ``f`` once the correction is. The fit therefore

1. profiles ``f``: for each ``f`` on a grid the rest is a bounded *linear*
   least-squares problem (scipy ``lsq_linear``), solved to its global optimum;
2. refines all parameters together from the best grid point with scipy
   ``least_squares`` (trust-region reflective, the analytic Jacobian, box bounds).

Every constraint is a box: ``C_D0 >= 0`` and ``k >= 0`` at both Mach ends (so
C_D > 0 and C_D increasing in C_L^2 at fixed Mach), ``c_wave >= 0``, the
thrust correction within ``correction_bounds``, ``0 <= f <= f_max`` (so
0 <= throttle <= 1). An optional Gaussian prior on ``f`` enters as one more
residual, ``rate_sigma (f - f0) / sigma_f`` in ft/min.

The idle fraction is one value, or (``idle_altitude_term``) two, linear in
altitude between the idle rows' ends. A :class:`Problem` takes any number of
climb and descent tables (one :class:`Rows` each, each on its own schedule);
:func:`case_problem` builds the case's climb and descent tables and the extra ones
of ``data.training``.

The singular values of the Jacobian at the optimum, with each parameter scaled
to its typical size, say which combinations the data determine: see
:func:`identifiability` and docs/identification.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from . import atmosphere as isa
from . import isa_deviation as dev
from . import physics
from .errors import InputError
from .models import physical as phys
from .models import thrust_temperature as tt
from .units import ft_min_to_m_s, ft_to_m, m_s_to_ft_min


@dataclass(frozen=True)
class Rows:
    """One table's points in SI: the state, the scaled reference engine's maximum
    climb thrust there, and the table's rate (dh/dt, negative in descent)."""

    phase: str
    altitude_ft: np.ndarray
    mass_kg: np.ndarray
    tas_m_s: np.ndarray
    mach: np.ndarray
    factor: np.ndarray
    q_pa: np.ndarray
    thrust_ref_n: np.ndarray
    rate_m_s: np.ndarray
    cl: np.ndarray
    idle: bool
    source: str = ""  # the table's path (identification.json's per-table record)
    schedule: dict | None = None  # the speed schedule its rows fly, for the record
    key: str = ""  # the case key that names the table: data.climb, data.training[0], ...
    isa_deviation_k: float = 0.0  # the day the table was flown at
    profile: np.ndarray | None = None  # a climb's initial weight per row (one profile each)
    reference: object = None  # the scaled reference engine (its Mach lapse: mach_form lapse)

    @property
    def size(self) -> int:
        return int(self.altitude_ft.size)


def table_rows(phase: str, table: dict, schedule, thrust_model, wing_area_m2: float,
               mass_kg, source: str = "", key: str = "", isa_deviation_k: float = 0.0) -> Rows:
    """The climb (``roc_ft_min``) or descent (``rod_ft_min``) table's rows at the masses
    ``mass_kg``, on its speed schedule; C_L from the table's own rate (Eq. 3). At an ISA
    deviation (apm_cli/isa_deviation.py) the table's pressure-altitude rate becomes the
    geometric one of Eq. (1), and TAS and X are the warm (cold) day's; ``thrust_ref_n`` stays
    the ISA rating (the temperature law multiplies it in the Problem)."""
    h_ft = np.asarray(table["altitude_ft"], dtype=float)
    h_m = ft_to_m(h_ft)
    if phase == "climb":
        rate = ft_min_to_m_s(table["roc_ft_min"])
    else:
        rate = -ft_min_to_m_s(table["rod_ft_min"])
    mass = np.asarray(mass_kg, dtype=float)
    if isa_deviation_k:
        dt = float(isa_deviation_k)
        mach = dev.schedule_mach(schedule, h_m)
        tas = mach * dev.speed_of_sound_m_s(h_m, dt)
        factor = dev.energy_share_factor(tas, dev.schedule_dtas_dhp(schedule, h_m, dt, mach),
                                         h_m, dt)
        rate = rate / dev.temperature_ratio(h_m, dt)
    else:  # the ISA expressions, bit for bit as before
        tas = schedule.tas_m_s(h_m)
        mach = tas / isa.speed_of_sound_m_s(h_m)
        factor = isa.energy_share_factor(tas, schedule.dtas_dh(h_m))
    q = isa.dynamic_pressure_pa(mach, h_m)
    gamma = physics.flight_path_angle_rad(rate, tas)
    return Rows(phase, h_ft, mass, tas, mach, factor, q,
                thrust_model.thrust_n(mach, h_m, 1.0), rate,
                physics.lift_coefficient(mass, gamma, q, wing_area_m2), phase != "climb",
                source, dataclasses.asdict(schedule), key, float(isa_deviation_k),
                np.asarray(table["weight_kg"], dtype=float) if phase == "climb" else None,
                thrust_model)


@dataclass(frozen=True)
class Settings:
    """Model form, bounds and prior of the identification (case YAML ``identification:``)."""

    knots_ft: tuple[float, ...] = ()        # () : ``n_knots`` evenly over the rows' altitudes
    n_knots: int = 4
    # Where the thrust rating's segments change (the case's engines.rating_breaks_ft): the
    # correction may step there (physical.band_knots); () : continuous.
    breaks_ft: tuple[float, ...] = ()
    mach_term: bool = False                 # s(h, M) gets a slope in Mach
    correction_bounds: tuple[float, float] = (0.5, 2.0)
    idle_max: float = 0.15
    idle_fixed: float | tuple[float, ...] | None = None   # one value, or one per idle value
    idle_prior: tuple[float, float] | None = None   # (f0, sigma_f)
    # The rate misfit per row [ft/min] the prior is weighed against; None: the RMS misfit
    # of the fit with f fixed at f0 (the model error level, estimated from the data).
    prior_rate_sigma_ft_min: float | None = None
    technology_factor: float = 0.95
    polar_mach_degree: int = 1              # C_D0 and k: constant (0) or linear (1) in Mach
    relative_rate: bool = False             # residual / table rate (what a time error sees)
    idle_altitude_term: bool = False        # f linear in altitude (2 values; 2 more per break)
    idle_grid: int = 31
    prior_source: str = ""
    # The climb rating's temperature law (corner K, lapse 1/K; models/thrust_temperature.py):
    # the case's engines.temperature; fitted around it when a table lies above the corner.
    temperature: tuple[float, float] = (tt.DEFAULT_CORNER_K, tt.DEFAULT_LAPSE_PER_K)
    temperature_sigma: tuple[float, float] = tt.PRIOR_SIGMA  # the law's prior spread
    # A Mach slope per knot ("auto": when the climbs fly two speed schedules, which tie
    # Mach to altitude differently; "off"), shrunk towards the reference engine's Mach
    # shape by ``mach_smoothing`` (None: chosen by leave-one-table-out cross-validation).
    mach_shape: str = "auto"
    mach_smoothing: float | None = None
    # What each knot's Mach term m_j multiplies: "slope", M - M_ref; "lapse", the reference
    # engine's log Mach lapse ln(T_ref(M, h) / T_ref(M_ref, h)) (the engine's lapse a power
    # of the reference's); "cv": the one of the least cross-validated error, chosen by
    # fit_case (a Problem built with "cv" itself uses "slope").
    mach_form: str = "cv"


@dataclass
class Problem:
    """The rows, the parameter layout and the residual with its Jacobian."""

    rows: list[Rows]
    settings: Settings
    wing_area_m2: float
    sweep_rad: float
    thickness_to_chord: float
    knots_ft: tuple[float, ...] = ()
    mach_range: tuple[float, float] = (0.0, 1.0)
    mach_ref: float = 0.0
    idle_range_ft: tuple[float, float] = (0.0, 1.0)
    idle_knots_ft: tuple[float, ...] = ()
    names: list[str] = field(default_factory=list)
    mach_knots: bool = False  # a Mach slope per knot (Settings.mach_shape)

    def __post_init__(self):
        h = np.concatenate([r.altitude_ft for r in self.rows])
        m = np.concatenate([r.mach for r in self.rows])
        s = self.settings
        self.knots_ft = tuple(s.knots_ft) or phys.band_knots(float(h.min()), float(h.max()),
                                                             s.n_knots, s.breaks_ft)
        self.mach_range = (float(m.min()), float(m.max()))
        self.mach_ref = float(np.mean(self.mach_range))
        h_idle = np.concatenate([r.altitude_ft for r in self.rows if r.idle] or [h])
        self.idle_range_ft = (float(h_idle.min()), float(h_idle.max()))
        # With the altitude term the idle fraction is linear in altitude within each rating
        # band: it is a fraction of the maximum climb thrust, which steps at the breaks
        # while the idle thrust itself does not.
        self.idle_knots_ft = (phys.band_knots(*self.idle_range_ft, 2, s.breaks_ft)
                              if s.idle_altitude_term else ())
        climbs = {(r.schedule or {}).get("cas_kt", 0) for r in self.rows if not r.idle}
        self.mach_knots = s.mach_shape == "auto" and len(climbs) > 1
        tag = [f"{k:.0f}ft" + ("+" if k in self.knots_ft[:i] else "")
               for i, k in enumerate(self.knots_ft)]
        if s.mach_form not in (*MACH_FORMS, "cv"):
            raise ValueError(f"mach_form {s.mach_form!r}: one of {', '.join(MACH_FORMS)}, cv")
        self.names = ([f"s_{t}" for t in tag] + ([f"m_{t}" for t in tag] if self.mach_knots
                                                 else [])
                      + (["s_mach"] if s.mach_term else [])
                      + self.polar_names
                      + ([f"idle_{a:.0f}ft" + ("+" if a in self.idle_knots_ft[:i] else "")
                          for i, a in enumerate(self.idle_knots_ft)]
                         if s.idle_altitude_term else ["idle_fraction"]))
        self._cols = [self._columns(r) for r in self.rows]

    # --- layout ------------------------------------------------------------------------
    @property
    def polar_names(self) -> list[str]:
        if self.settings.polar_mach_degree == 0:
            return ["cd0", "k", "c_wave"]
        return ["cd0_lo", "cd0_hi", "k_lo", "k_hi", "c_wave"]

    @property
    def n_polar(self) -> int:
        return len(self.polar_names)

    @property
    def n_idle(self) -> int:
        return len(self.idle_knots_ft) if self.settings.idle_altitude_term else 1

    def idle_basis(self, altitude_ft) -> np.ndarray:
        """(n, n_idle): f(h) = basis @ idle values (linear between the idle knots)."""
        h = np.asarray(altitude_ft, dtype=float)
        if self.n_idle == 1:
            return np.ones(h.shape + (1,))
        return phys.hat_basis(h, self.idle_knots_ft)

    def idle_schedule(self, theta) -> phys.IdleSchedule:
        """The descent throttle the idle values of ``theta`` give (the prediction's model)."""
        return phys.IdleSchedule(self.idle_knots_ft or self.idle_range_ft,
                                 tuple(float(x) for x in theta[-self.n_idle:]))

    def idle_at(self, theta, altitude_ft) -> np.ndarray:
        return self.idle_basis(altitude_ft) @ theta[-self.n_idle:]

    @property
    def n_mach(self) -> int:
        return len(self.knots_ft) if self.mach_knots else 0

    @property
    def n_thrust(self) -> int:
        return len(self.knots_ft) + self.n_mach + int(self.settings.mach_term)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo_s, hi_s = self.settings.correction_bounds
        nk, nm = len(self.knots_ft), self.n_mach
        lo = [lo_s] * nk + [-3.0] * nm + ([-2.0] if self.settings.mach_term else [])
        hi = [hi_s] * nk + [3.0] * nm + ([2.0] if self.settings.mach_term else [])
        lo += [0.0] * (self.n_polar + self.n_idle)
        hi += [0.2] * (self.n_polar - 1) + [200.0] + [self.settings.idle_max] * self.n_idle
        return np.array(lo), np.array(hi)

    def typical(self, theta) -> np.ndarray:
        """Scale of each parameter for the identifiability study: its own size, with a
        floor where it may sit at zero."""
        floor = np.array([0.1] * len(self.knots_ft) + [0.5] * self.n_mach
                         + ([0.1] if self.settings.mach_term else [])
                         + [1e-3] * (self.n_polar - 1) + [1.0] + [0.01] * self.n_idle)
        return np.maximum(np.abs(theta), floor)

    def _columns(self, r: Rows):
        """Per row: d(rate)/d(thrust parameter) per unit throttle, and the (negative)
        d(rate)/d(polar parameter); rates in ft/min."""
        # d(rate)/d(thrust) of Eq. (1) [(ft/min)/N]: its rate at 1 N of excess thrust
        per_n = m_s_to_ft_min(physics.rate_of_climb_m_s(1.0, 0.0, r.tas_m_s, r.mass_kg,
                                                        r.factor))
        basis = phys.hat_basis(r.altitude_ft, self.knots_ft)
        thrust_cols = [basis]
        if self.mach_knots and r.idle:
            # The idle thrust f(h) x s(h) x T_ref(M, h) has no Mach terms: the climbs'
            # Mach shape says nothing at the descents' Mach (CorrectedThrust.for_idle).
            thrust_cols.append(np.zeros_like(basis))
        elif self.mach_knots:
            # x of thrust_correction: M - M_ref, or the reference engine's log Mach lapse
            x = (phys.lapse_log(r.reference, r.mach, r.altitude_ft, self.mach_ref)
                 if self.mach_variable == "lapse" else r.mach - self.mach_ref)
            thrust_cols.append(basis * x[:, None])
        if self.settings.mach_term:
            thrust_cols.append((r.mach - self.mach_ref)[:, None])
        rating = tt.thrust_temperature_factor(r.isa_deviation_k, *self.settings.temperature)
        thrust = np.hstack(thrust_cols) * (r.thrust_ref_n * per_n * rating)[:, None]
        u = phys.mach_fraction(r.mach, self.mach_range)
        wave_unit = phys.wave_drag_coefficient(r.mach, r.cl, 1.0, self.sweep_rad,
                                               self.thickness_to_chord,
                                               self.settings.technology_factor)
        qs = r.q_pa * self.wing_area_m2 * per_n
        if self.settings.polar_mach_degree == 0:
            polar = -np.stack([np.ones_like(u), r.cl**2, wave_unit], axis=-1)
        else:
            polar = -np.stack([1 - u, u, (1 - u) * r.cl**2, u * r.cl**2, wave_unit], axis=-1)
        polar = polar * qs[:, None]
        obs = m_s_to_ft_min(r.rate_m_s)
        if self.settings.relative_rate:  # dt = dh / rate: a time error is a relative rate error
            w = np.mean(np.abs(obs)) / np.abs(obs)
            return thrust * w[:, None], polar * w[:, None], obs * w
        return thrust, polar, obs

    # --- residual ------------------------------------------------------------------------
    def residual(self, theta) -> np.ndarray:
        """Predicted minus table rate [ft/min] of every row (+ the prior's row)."""
        nt = self.n_thrust
        out = []
        for r, (tc, pc, obs) in zip(self.rows, self._cols, strict=True):
            throttle = self.idle_at(theta, r.altitude_ft) if r.idle else 1.0
            out.append(throttle * (tc @ theta[:nt]) + pc @ theta[nt:nt + self.n_polar] - obs)
        out.extend(self._prior(theta))
        return np.concatenate(out)

    def jacobian(self, theta) -> np.ndarray:
        nt = self.n_thrust
        blocks = []
        for r, (tc, pc, _) in zip(self.rows, self._cols, strict=True):
            if r.idle:
                throttle = self.idle_at(theta, r.altitude_ft)[:, None]
                d_idle = (tc @ theta[:nt])[:, None] * self.idle_basis(r.altitude_ft)
            else:
                throttle, d_idle = 1.0, np.zeros((r.size, self.n_idle))
            blocks.append(np.hstack([throttle * tc, pc, d_idle]))
        prior = self.settings.idle_prior
        if prior is not None:
            rows = np.zeros((self.n_idle, theta.size))
            rows[:, -self.n_idle:] = np.eye(self.n_idle) * (self.settings.prior_rate_sigma_ft_min
                                                            / prior[1])
            blocks.append(rows)
        if self._shrink:
            rows = np.zeros((self.n_mach, theta.size))
            nk = len(self.knots_ft)
            # (a ridge: smoothness across altitude measured worse against the truth)
            rows[:, nk:nk + self.n_mach] = np.eye(self.n_mach) * self._shrink
            blocks.append(rows)
        return np.vstack(blocks)

    @property
    def _shrink(self) -> float:
        """Weight of the rows that pull each Mach slope m_j to 0 (the reference engine's
        Mach shape): sqrt(lambda N) x the RMS rate change [ft/min] of a 100 % thrust
        change, so lambda is dimensionless (lambda ~ dM^2 weighs them like the data)."""
        lam = self.settings.mach_smoothing
        if not self.mach_knots or not lam:
            return 0.0
        per = np.concatenate([c[0][:, :len(self.knots_ft)].sum(axis=1) for c in self._cols])
        return float(np.sqrt(lam * per.size * np.mean(per ** 2)))

    def _prior(self, theta):
        prior = self.settings.idle_prior
        out = []
        if prior is not None:
            out.append(self.settings.prior_rate_sigma_ft_min * (theta[-self.n_idle:] - prior[0])
                       / prior[1])
        if self._shrink:
            nk = len(self.knots_ft)
            out.append(self._shrink * theta[nk:nk + self.n_mach])
        return out

    def n_data(self) -> int:
        return sum(r.size for r in self.rows)

    def data_rms_ft_min(self, theta) -> float:
        return float(np.sqrt(np.mean(self.residual(theta)[:self.n_data()] ** 2)))

    # --- the models the prediction uses --------------------------------------------------
    def polar(self, theta) -> phys.PhysicalPolar:
        nt = self.n_thrust
        c = [float(x) for x in theta[nt:nt + self.n_polar]]
        if self.n_polar == 3:
            c = [c[0], c[0], c[1], c[1], c[2]]
        cl = np.concatenate([r.cl for r in self.rows])
        return phys.PhysicalPolar((c[0], c[1]), (c[2], c[3]), c[4], self.mach_range,
                                  self.sweep_rad, self.thickness_to_chord,
                                  self.settings.technology_factor,
                                  (float(cl.min()), float(cl.max())))

    def mach_values(self, theta) -> tuple[float, ...]:
        nk = len(self.knots_ft)
        return tuple(float(x) for x in theta[nk:nk + self.n_mach])

    def mach_slope(self, theta) -> float:
        return float(theta[len(self.knots_ft) + self.n_mach]) if self.settings.mach_term else 0.0

    def thrust(self, theta, base) -> phys.CorrectedThrust:
        nk = len(self.knots_ft)
        return phys.CorrectedThrust(base, tuple(float(k) for k in self.knots_ft),
                                    tuple(float(x) for x in theta[:nk]), self.mach_slope(theta),
                                    self.mach_ref, self.mach_values(theta), self.mach_variable)

    @property
    def mach_variable(self) -> str:
        """What the knots' Mach terms multiply (CorrectedThrust.mach_form)."""
        return "lapse" if self.mach_knots and self.settings.mach_form == "lapse" else "slope"

    def correction(self, theta, r: Rows) -> np.ndarray:
        """s of the rows' thrust: an idle row's without the Mach terms (:meth:`_columns`)."""
        nk = len(self.knots_ft)
        lapse = (phys.lapse_log(r.reference, r.mach, r.altitude_ft, self.mach_ref)
                 if self.mach_variable == "lapse" and not r.idle else None)
        return phys.thrust_correction(r.altitude_ft, r.mach, theta[:nk], self.knots_ft,
                                      self.mach_slope(theta), self.mach_ref,
                                      () if r.idle else self.mach_values(theta), lapse)


MACH_FORMS = ("slope", "lapse")  # Settings.mach_form, besides "cv"


@dataclass
class Fit:
    problem: Problem
    theta: np.ndarray
    free: np.ndarray          # which parameters were fitted (the idle fraction may be fixed)
    profile: list[tuple[float, float]]   # (f, data RMS ft/min) over the grid
    status: str
    study: dict = field(default_factory=dict)  # fit_case: the Mach smoothing, temperature law

    @property
    def idle_fraction(self) -> float:
        """The idle fraction (its mean over the idle rows' altitudes, with an altitude term)."""
        return float(np.mean(self.theta[-self.problem.n_idle:]))

    @property
    def idle_values(self) -> list[float]:
        return [float(x) for x in self.theta[-self.problem.n_idle:]]

    def coefficients(self) -> dict:
        return dict(zip(self.problem.names, map(float, self.theta), strict=True))


def _solve_linear(problem: Problem, f: float, keep=None):
    """The global optimum of every parameter but ``f`` (bounded linear least squares);
    ``keep``: a mask of the residual's rows to fit on (cross-validation), default all."""
    ni = problem.n_idle
    theta = np.zeros(len(problem.names))
    theta[-ni:] = f
    lo, hi = problem.bounds()
    # Columns scaled to their parameters' typical sizes: C_D0 and c_wave differ by 1e4.
    sc = problem.typical(np.r_[np.ones(problem.n_thrust), [0.03] * (problem.n_polar - 1),
                               20.0, np.broadcast_to(f, (ni,))])[:-ni]
    A = problem.jacobian(theta)[:, :-ni] * sc
    b = -problem.residual(theta)  # residual at zero parameters = -obs (+ prior, constant)
    if keep is not None:
        A, b = A[keep], b[keep]
    res = lsq_linear(A, b, bounds=(lo[:-ni] / sc, hi[:-ni] / sc), method="bvls", tol=1e-15,
                     max_iter=None)
    theta[:-ni] = res.x * sc
    return theta


def fit(problem: Problem) -> Fit:
    """Profile the idle fraction, then refine every parameter together (module docs)."""
    s = problem.settings
    if s.idle_prior is not None and s.prior_rate_sigma_ft_min is None and s.idle_fixed is None:
        at_prior = fixed_idle(problem, s.idle_prior[0])
        sigma = at_prior.data_rms_ft_min(_solve_linear(at_prior, s.idle_prior[0]))
        problem = replace(problem, settings=replace(s, prior_rate_sigma_ft_min=sigma))
        s = problem.settings
    lo, hi = problem.bounds()
    free = np.ones(len(problem.names), dtype=bool)
    if s.idle_fixed is not None:
        grid = [np.broadcast_to(np.asarray(s.idle_fixed, dtype=float), (problem.n_idle,))]
        free[-problem.n_idle:] = False
    else:
        grid = list(np.linspace(0.0, s.idle_max, s.idle_grid))

    def cost(th):
        return float(np.sum(problem.residual(th) ** 2))

    profile, best, best_cost = [], None, np.inf
    n = problem.n_data()
    for f in grid:
        th = _solve_linear(problem, f)
        r = problem.residual(th)  # once per grid point: the profile's RMS and the cost
        profile.append((float(np.mean(f)), float(np.sqrt(np.mean(r[:n] ** 2)))))
        c = float(np.sum(r ** 2))
        if best is None or c < best_cost:
            best, best_cost = th, c
    best = np.clip(best, lo, hi)  # bvls may overshoot a bound by its tolerance
    status = "bounded linear least squares at the fixed idle fraction"
    if free[-1]:
        res = least_squares(problem.residual, best, jac=problem.jacobian, bounds=(lo, hi),
                            method="trf", x_scale=problem.typical(best), xtol=1e-15,
                            ftol=1e-15, gtol=1e-15, max_nfev=500)
        if cost(res.x) <= cost(best):
            best = res.x
        status = f"least_squares (trf): {res.message}"
    return Fit(problem, np.asarray(best, dtype=float), free, profile, status)


def identifiability(fit_: Fit, fix_idle: bool = False) -> dict:
    """Singular values of the Jacobian at the fit, each free parameter scaled to its
    typical size (a unit change = a 100 % change), divided by sqrt(N) so that they
    are ft/min of RMS rate per unit change; condition number; the weakest direction,
    and what 1 ft/min of RMS misfit along it is worth in thrust and C_D.

    Parameters held by a bound (an active constraint) are left out and listed;
    ``fix_idle`` leaves the idle values out too (the idle level known)."""
    p, theta = fit_.problem, fit_.theta
    lo, hi = p.bounds()
    at_bound = (theta <= lo + 1e-9 * np.maximum(1.0, np.abs(lo))) | (
        theta >= hi - 1e-9 * np.maximum(1.0, np.abs(hi)))
    free = fit_.free & ~at_bound
    if fix_idle:
        free[-p.n_idle:] = False
    scale = p.typical(theta)
    n = p.n_data()
    J = p.jacobian(theta)[:n][:, free] * scale[free] / np.sqrt(n)
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    weakest = vt[-1]
    names = [nm for nm, f in zip(p.names, free, strict=True) if f]
    # Move along the weakest direction by what costs 1 ft/min RMS, and measure.
    step = np.zeros_like(theta)
    step[free] = weakest * scale[free] / sv[-1]
    worth = _quantity_change(p, theta, theta + step)
    return {
        "parameters": names,
        "at_bound": [nm for nm, b in zip(p.names, at_bound & fit_.free, strict=True) if b],
        "typical": dict(zip(names, map(float, scale[free]), strict=True)),
        "singular_values_ft_min": [float(x) for x in sv],
        "condition_number": float(sv[0] / sv[-1]),
        "weakest_direction": dict(zip(names, map(float, weakest), strict=True)),
        "per_ft_min_rms_along_weakest": worth,
    }


def _quantity_change(p: Problem, a, b) -> dict:
    """RMS relative change [%] of the climb thrust and of C_D (all rows) from a to b."""
    dt, dcd = [], []
    pa, pb = p.polar(a), p.polar(b)
    for r in p.rows:
        if not r.idle:
            dt.append(p.correction(b, r) / p.correction(a, r) - 1.0)
        dcd.append(pb.cd(r.cl, r.mach) / pa.cd(r.cl, r.mach) - 1.0)
    out = {"cd_rms_pct": float(100 * np.sqrt(np.mean(np.concatenate(dcd) ** 2)))}
    if dt:
        out["climb_thrust_rms_pct"] = float(100 * np.sqrt(np.mean(np.concatenate(dt) ** 2)))
    return out


def fixed_idle(problem: Problem, f) -> Problem:
    """The problem with the idle value(s) fixed at ``f`` (a number or one per value)."""
    f = float(f) if np.ndim(f) == 0 else tuple(float(x) for x in f)
    return replace(problem, settings=replace(problem.settings, idle_fixed=f,
                                             idle_prior=None))


def idle_sensitivity(problem: Problem, f, delta: float = 0.01) -> dict:
    """What an idle fraction wrong by ``delta`` costs: the thrust and C_D of the fit with
    the idle value(s) fixed at ``f + delta`` against the fit at ``f``."""
    f = np.asarray(f, dtype=float)
    a = fit(fixed_idle(problem, f))
    b = fit(fixed_idle(problem, f + delta))
    return {"delta": delta, **_quantity_change(problem, a.theta, b.theta),
            "rms_ft_min": [a.problem.data_rms_ft_min(a.theta),
                           b.problem.data_rms_ft_min(b.theta)]}


def per_table_residuals(fit_: Fit) -> list[np.ndarray]:
    """The rate residual [ft/min] of each table's rows, in the problem's table order."""
    p = fit_.problem
    return np.split(p.residual(fit_.theta)[:p.n_data()], np.cumsum([r.size for r in p.rows])[:-1])


def table_records(fit_: Fit) -> list[dict]:
    """One entry per table: its path and case key, phase, schedule, rows, mass and
    altitude ranges, and the RMS rate misfit of the fit on its rows [ft/min]."""
    out = []
    for r, res in zip(fit_.problem.rows, per_table_residuals(fit_), strict=True):
        out.append({"path": r.source, "key": r.key, "phase": r.phase, "rows": r.size,
                    "schedule": r.schedule, "isa_deviation_k": r.isa_deviation_k,
                    "mass_kg": [float(r.mass_kg.min()), float(r.mass_kg.max())],
                    "altitude_ft": [float(r.altitude_ft.min()), float(r.altitude_ft.max())],
                    "rms_ft_min": float(np.sqrt(np.mean(res ** 2)))})
    return out


def record(fit_: Fit, with_study: bool = True) -> dict:
    """identification.json's content (the models, the fit and its identifiability)."""
    p = fit_.problem
    s = p.settings
    rec = {
        "method": "bounded least squares of the table rates (profile over the idle fraction, "
                  "then scipy least_squares trf with the analytic Jacobian)",
        "residual": "predicted minus table dh/dt [ft/min] at every climb and descent row",
        "rows": {ph: sum(r.size for r in p.rows if r.phase == ph)
                 for ph in dict.fromkeys(r.phase for r in p.rows)},
        "tables": table_records(fit_),
        "thrust_correction": {"knots_ft": list(p.knots_ft),
                              "values": [float(x) for x in fit_.theta[:len(p.knots_ft)]],
                              "mach_slope": p.mach_slope(fit_.theta),
                              "mach_ref": p.mach_ref,
                              **({"mach_values": list(p.mach_values(fit_.theta)),
                                  "mach_form": p.mach_variable} if p.mach_knots else {}),
                              "bounds": list(s.correction_bounds)},
        "polar": p.polar(fit_.theta).record(),
        "idle_fraction": fit_.idle_fraction,
        "idle_altitude_ft": list(p.idle_knots_ft or p.idle_range_ft),
        "idle_values": fit_.idle_values,
        "idle": {"fixed": s.idle_fixed, "bounds": [0.0, s.idle_max],
                 "prior": (None if s.idle_prior is None else
                           {"fraction": s.idle_prior[0], "sigma": s.idle_prior[1],
                            "rate_sigma_ft_min": s.prior_rate_sigma_ft_min,
                            "source": s.prior_source})},
        "coefficients": fit_.coefficients(),
        "rms_ft_min": {ph: float(np.sqrt(np.mean(np.concatenate(
            [res for r, res in zip(p.rows, per_table_residuals(fit_), strict=True)
             if r.phase == ph]) ** 2))) for ph in dict.fromkeys(r.phase for r in p.rows)},
        "idle_profile": [{"idle_fraction": f, "rms_ft_min": e} for f, e in fit_.profile],
        "status": fit_.status,
        # parameter by parameter: value, standard error, and whether tables or a prior
        "parameters": parameter_errors(fit_),
        "temperature_law": fit_.study.get("temperature") or {
            "parameters": [{"name": n, "value": float(v), "se": None, "determined_by": "prior"}
                           for n, v in zip(("corner_k", "lapse_per_k"), s.temperature,
                                           strict=True)],
            "note": "no table above ISA: the case's engines.temperature"},
        **({"mach_smoothing": fit_.study["mach_smoothing"]}
           if "mach_smoothing" in fit_.study else {}),
    }
    if with_study:
        rec["identifiability"] = identifiability(fit_)
        if fit_.free[-1]:
            rec["identifiability_idle_fixed"] = identifiability(fit_, fix_idle=True)
    return rec


def reference_thrust_model(case):
    """The case's scaled reference engine, Eq. (4) per rating band fitted to the
    reference table by plain least squares (the optimum the GA's certificate gives),
    for studies run without a build folder."""
    from . import artefacts as art
    from .models import thrust as thr

    t = art.read_table(case.data.thrust, "thrust")
    m, h, lbf = t["mach"], t["altitude_ft"], t["thrust_lbf"]
    sc = thr.DEFAULT_SCALES
    breaks = tuple(case.engines.rating_breaks_ft) if case.uses("thrust_rating_breaks") else ()
    edges = [-np.inf, *breaks, np.inf]
    coefs = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (h > lo) & (h <= hi)
        X = thr.thrust_design(m[sel], h[sel] * sc["altitude_ft"])
        coefs.append(np.linalg.lstsq(X, lbf[sel] * sc["thrust_lbf"], rcond=None)[0])
    base = thr.ThrustModel(np.array(coefs) if breaks else coefs[0], sc,
                           (float(m.min()), float(m.max())), (float(h.min()), float(h.max())),
                           "takeoff", 1.0, 1.0, 35000.0, 1, thr.EQ4_DEGREES, breaks)
    return base.for_engines(case.engines)


@dataclass(frozen=True)
class TableSource:
    """A table of the identification: its phase, its columns (artefacts.read_table), the
    speed schedule it was flown on, and where it came from (path and case key)."""

    phase: str
    table: dict
    schedule: object  # SpeedSchedule
    path: str
    key: str
    isa_deviation_k: float = 0.0


def case_tables(case, climb: dict | None = None, descent: dict | None = None,
                extra: list[TableSource] | None = None) -> list[TableSource]:
    """The case's climb and descent tables (or the given ones) on the case's schedules,
    then the extra tables of ``data.training`` (or ``extra``) on their own, each checked
    for what the identification needs (the rate column, a descent mass)."""
    from . import artefacts as art

    sources = [
        TableSource("climb", climb if climb is not None else
                    art.read_table(case.data.climb, "climb"), case.climb_schedule,
                    str(case.data.climb), "data.climb"),
        TableSource("descent", descent if descent is not None else
                    art.read_table(case.data.descent, "descent"), case.descent_schedule,
                    str(case.data.descent), "data.descent"),
    ]
    if extra is None:
        # a descent table of several weights: one source per descent (artefacts.descents)
        extra = [TableSource(t.phase, part, t.schedule, str(t.table), t.key, t.isa_deviation_k)
                 for t in case.data.training for part in art.read_parts(t.table, t.phase)]
    out = []
    for i, src in enumerate([*sources, *extra]):
        col = "roc_ft_min" if src.phase == "climb" else "rod_ft_min"
        where = f"{src.path} ({src.key} of {case.path})"
        if col not in src.table:
            # Rates from the time column's differences would be 1.5-2.2 % RMS off (up to
            # 12 % at a table's ends, on the bundled 1000-ft tables): not used silently.
            raise InputError(f"{where}: method improved fits the table's rates: add a {col} "
                             f"column (ft/min, or {col[:3]}_m_s in m/s: docs/data.md)"
                             + (", or use method: paper" if i < 2 else ""))
        if src.phase == "descent" and "weight_kg" not in src.table:
            if i >= 2:
                raise InputError(f"{where}: no weight_kg column; an extra descent table gives "
                                 "the mass along the descent (kg) in weight_kg")
            if case.descent_weight_kg is None:
                raise InputError(f"{src.path}: no weight_kg column; set descent.weight_kg "
                                 f"in {case.path}")
            src = replace(src, table={**src.table, "weight_kg": np.full(
                src.table["altitude_ft"].shape, case.descent_weight_kg)})
        out.append(src)
    return out


def mass_along_climb(case, table) -> np.ndarray:
    """Mass [kg] at each table point: the initial weight (``paper``), less the fuel
    burnt so far where the table has ``fuel_kg`` (``improved.fuel_burn``)."""
    w = table["weight_kg"]
    if case.uses("fuel_burn") and "fuel_kg" in table:
        return w - table["fuel_kg"]
    return w.copy()


def case_problem(case, thrust_model, settings: Settings | None = None,
                 climb: dict | None = None, descent: dict | None = None,
                 extra: list[TableSource] | None = None) -> Problem:
    """The identification problem of a case over ``thrust_model``, the scaled reference
    engine: one :class:`Rows` per table of :func:`case_tables`, each on its schedule."""
    s = case.aircraft.wing_area_m2
    rows = [table_rows(src.phase, src.table, src.schedule, thrust_model, s,
                       mass_along_climb(case, src.table) if src.phase == "climb"
                       else src.table["weight_kg"], src.path, src.key, src.isa_deviation_k)
            for src in case_tables(case, climb, descent, extra)]
    return Problem(rows, settings or Settings(), s, float(np.radians(case.aircraft.sweep_deg)),
                   case.aircraft.thickness_to_chord)


def settings_for(case) -> Settings:
    """The case's ``identification:`` section (validated by config.py) as Settings."""
    d = dict(case.identification)
    if d.pop("correction_at_rating_breaks", True) and case.uses("thrust_rating_breaks"):
        d["breaks_ft"] = tuple(case.engines.rating_breaks_ft)
    d["temperature"] = (case.engines.temperature_corner_k, case.engines.temperature_lapse_per_k)
    prior = d.pop("idle_prior", None)
    if prior is not None:
        d.update(idle_prior=(prior["fraction"], prior["sigma"]),
                 prior_rate_sigma_ft_min=prior["rate_sigma_ft_min"],
                 prior_source=prior["source"])
    return Settings(**d)


def describe_table(src: TableSource) -> str:
    """An extra table in a few words: key, file, phase, schedule and mass."""
    from pathlib import Path

    sch = src.schedule
    w = src.table["weight_kg"] if "weight_kg" in src.table else [float("nan")]
    return (f"+ {src.key} {Path(src.path).name} ({src.phase}, {sch.cas_kt:g} kt / "
            f"M{sch.mach:g}, {np.max(w):,.0f} kg)")


def table_subset_fits(case, reference, settings: Settings,
                      sources: list[TableSource] | None = None, full: Fit | None = None):
    """The fit on the primary tables only, with each extra table of ``data.training``
    added alone, and with all of them: ``[(label, fit), ...]`` (just the primary fit when
    the case has no extra table). What each table adds to the identification.

    ``sources``: the case's tables as :func:`case_tables` read them, and ``full`` the fit
    on all of them with ``settings`` (derive-drag has both: not read or fitted again)."""
    sources = case_tables(case) if sources is None else sources
    extra = sources[2:]
    subsets = ([("primary tables only", [])] + [(describe_table(x), [x]) for x in extra]
               + ([("all tables", extra)] if len(extra) > 1 else []))
    return [(label, full if full is not None and len(subset) == len(extra) else
             fit(case_problem(case, reference, settings, sources[0].table, sources[1].table,
                              subset)))
            for label, subset in subsets]


def subset_effect(label: str, fit_: Fit) -> dict:
    """One line of the table-effect study: identifiability with the idle values free and
    fixed, what 1 ft/min of misfit along the weakest direction is worth, what every idle
    value 0.01 too high costs (in C_D, and in rate misfit: how firmly the tables hold the
    idle level), the idle values and the rate misfit."""
    free = identifiability(fit_)
    fixed = identifiability(fit_, fix_idle=True)
    worth = free["per_ft_min_rms_along_weakest"]
    sens = idle_sensitivity(fit_.problem, fit_.idle_values, 0.01)
    top = sorted(free["weakest_direction"].items(), key=lambda kv: -abs(kv[1]))[:3]
    return {"tables": label, "rows": fit_.problem.n_data(),
            "condition_idle_free": free["condition_number"],
            "condition_idle_fixed": fixed["condition_number"],
            "weakest_direction": dict(top),
            "per_ft_min_rms_along_weakest": worth,
            "idle_plus_0_01": {"cd_rms_pct": sens["cd_rms_pct"],
                               "rms_ft_min": sens["rms_ft_min"]},
            "idle_values": fit_.idle_values,
            "rms_ft_min": fit_.problem.data_rms_ft_min(fit_.theta)}


def table_effects(case, reference, settings: Settings,
                  sources: list[TableSource] | None = None, full: Fit | None = None
                  ) -> list[dict]:
    """:func:`subset_effect` of every :func:`table_subset_fits` line (identification.json's
    ``table_effects``; empty without extra tables)."""
    if not case.data.training:
        return []
    return [subset_effect(label, f) for label, f in
            table_subset_fits(case, reference, settings, sources, full)]


# --- what the other climb tables determine (issue 25) -----------------------------------
SMOOTHING_GRID = tuple(10.0 ** np.arange(-6, 2))  # lambda of Problem._shrink, and 0


def _folds(p: Problem) -> list[np.ndarray]:
    """Leave-one-table-out folds over the data rows: each descent table, and each climb
    table per initial weight (a climb table is one profile per weight, each a table of
    its own in a manual)."""
    out, start = [], 0
    for r in p.rows:
        ids = np.zeros(r.size) if r.profile is None else r.profile
        for w in np.unique(ids):
            mask = np.zeros(p.n_data(), dtype=bool)
            mask[start:start + r.size] = ids == w
            out.append(mask)
        start += r.size
    return out


def choose_mach_smoothing(p: Problem, idle, grid=None) -> tuple[float, list[dict]]:
    """lambda of the Mach slopes by leave-one-table-out cross-validation: for each lambda
    the linear problem (idle values fixed at ``idle``) fitted without each fold predicts
    its rows; the lambda of the least mean square rate error on the left-out rows."""
    curve = []
    for lam in (0.0, *SMOOTHING_GRID) if grid is None else grid:
        q = replace(p, settings=replace(p.settings, mach_smoothing=lam))
        n, sse = q.n_data(), 0.0
        for fold in _folds(q):
            keep = np.r_[~fold, np.ones(q.residual(np.zeros(len(q.names))).size - n, bool)]
            theta = _solve_linear(q, np.asarray(idle, dtype=float), keep)
            sse += float(np.sum(q.residual(theta)[:n][fold] ** 2))
        curve.append({"lambda": lam, "cv_rms_ft_min": float(np.sqrt(sse / n))})
    best = min(curve, key=lambda c: c["cv_rms_ft_min"])
    return best["lambda"], curve


def _cold(p: Problem) -> Problem:
    """The problem on its tables at or below ISA only."""
    q = replace(p, rows=[r for r in p.rows if r.isa_deviation_k <= 0])
    q.__post_init__()
    return q


def _temperature_fit(build, settings: Settings, start=None):
    """The rating's temperature law (corner, lapse) fitted with every other parameter:
    the profile of the rate misfit over the law plus its Gaussian prior (the case's
    engines.temperature, spread Settings.temperature_sigma), by least squares from
    ``start`` (default the prior)."""
    x0, sig = np.array(settings.temperature), np.array(settings.temperature_sigma)
    p0 = build(settings)
    # the prior's weight: the model-error level, the misfit of the fit on the tables the
    # law does not touch (at or below ISA), at least 1 ft/min (a manual's rate precision)
    rate_sigma = max(1.0, (lambda f: f.problem.data_rms_ft_min(f.theta))(fit(_cold(p0))))
    cache = {}

    def inner(x, grid=7):  # a coarser idle profile while searching (refined after it)
        key = (*np.round(x, 12), grid)
        if key not in cache:
            cache[key] = fit(build(replace(settings, temperature=(float(x[0]), float(x[1])),
                                           idle_grid=grid)))
        return cache[key]

    def fun(x):
        f = inner(x)
        return np.r_[f.problem.residual(f.theta)[:f.problem.n_data()], rate_sigma * (x - x0) / sig]

    res = least_squares(fun, x0 if start is None else np.asarray(start), x_scale=sig,
                        bounds=([-30.0, 0.0], [40.0, 0.05]),
                        diff_step=1e-4, xtol=1e-6, ftol=1e-8, max_nfev=40)
    J = res.jac
    cov = np.linalg.pinv(J.T @ J) * rate_sigma ** 2
    data_precision = J[:-2].T @ J[:-2] / rate_sigma ** 2  # the tables' share (bands.py)
    se = np.sqrt(np.diag(cov))
    best = inner(res.x, settings.idle_grid)
    dts = sorted({r.isa_deviation_k for r in best.problem.rows if r.isa_deviation_k})
    g = [float(tt.thrust_temperature_factor(d, *res.x)) for d in dts]
    grad = [np.array([tt.thrust_temperature_factor(d, res.x[0] + e[0], res.x[1] + e[1]) - gi
                      for e in np.eye(2) * [1e-4, 1e-7]]) / [1e-4, 1e-7]
            for d, gi in zip(dts, g, strict=True)]
    study = {
        "form": "T_max(dT) = T_max,ISA (1 - clip(lapse (dT - corner), 0, 0.4)) "
                "(models/thrust_temperature.py)",
        "parameters": [_param(n, v, e, s_) for n, v, e, s_ in
                       zip(("corner_k", "lapse_per_k"), res.x, se, sig, strict=True)],
        "prior": {"corner_k": float(x0[0]), "lapse_per_k": float(x0[1]),
                  "sigma": [float(x) for x in sig],
                  "source": "the case's engines.temperature; spread models/thrust_temperature"
                            ".PRIOR_SIGMA"},
        "thrust_ratio": [{"isa_deviation_k": d, "value": gi,
                          "se": float(np.sqrt(gr @ cov @ gr))}
                         for d, gi, gr in zip(dts, g, grad, strict=True)],
        "rate_sigma_ft_min": rate_sigma, "status": res.message,
        # (corner, lapse): the posterior's covariance and the tables' precision in it
        "covariance": cov.tolist(), "data_precision": data_precision.tolist(),
    }
    return best, study


def _param(name, value, se, prior_sigma=None) -> dict:
    """A parameter with its standard error and what determined it, by the tables' share
    of its precision, 1 - se^2 / prior_sigma^2 (1 without a prior): the tables from 0.75,
    the prior under 0.25, both between."""
    share = 1.0 if prior_sigma is None else max(0.0, 1.0 - (se / prior_sigma) ** 2)
    by = "tables" if share >= 0.75 else "prior" if share < 0.25 else "tables and prior"
    return {"name": name, "value": float(value), "se": float(se), "determined_by": by,
            "tables_share": float(share),
            **({} if prior_sigma is None else {"prior_sigma": float(prior_sigma)})}


def parameter_errors(fit_: Fit) -> list[dict]:
    """Every fitted parameter with its standard error (Gauss-Newton, the rate misfit per
    row as the noise) and whether the tables or a prior (the idle prior, the Mach slopes'
    shrinkage) determined it."""
    p, th = fit_.problem, fit_.theta
    n = p.n_data()
    J = p.jacobian(th)
    sigma = p.data_rms_ft_min(th)
    free = fit_.free.copy()
    cov = np.full((th.size, th.size), np.nan)
    cov[np.ix_(free, free)] = np.linalg.pinv(J[:, free].T @ J[:, free]) * sigma ** 2
    prior = np.sum(J[n:] ** 2, axis=0)  # precision the prior rows give, per parameter
    out = []
    for i, name in enumerate(p.names):
        if not free[i]:
            continue
        ps = sigma / np.sqrt(prior[i]) if prior[i] > 0 else None
        out.append(_param(name, th[i], np.sqrt(cov[i, i]), ps))
    return out


def fit_case(case, reference, settings: Settings, sources: list[TableSource]) -> Fit:
    """The identification of :func:`fit` with what the other climb tables determine: the
    Mach slopes' smoothing by cross-validation when the climbs fly two schedules, and the
    temperature law when a table lies above ISA (else the case's law, as before)."""
    def build(s):
        return case_problem(case, reference, s, sources[0].table, sources[1].table, sources[2:])

    forms = MACH_FORMS if settings.mach_form == "cv" else (settings.mach_form,)
    settings = replace(settings, mach_form=forms[0])
    p = build(settings)
    study: dict = {}
    warm = any(r.isa_deviation_k > 0 for r in p.rows)
    start = None
    if p.mach_knots and (settings.mach_smoothing is None or len(forms) > 1):
        # cross-validated at the law fitted with free slopes (a wrong law's misfit would
        # swamp it; the warm tables are folds too: they hold the polar at other C_L); each
        # form at its own law and idle values
        grid = None if settings.mach_smoothing is None else (settings.mach_smoothing,)
        tried = []
        for form in forms:
            s0 = replace(settings, mach_form=form, mach_smoothing=0.0)
            first = (_temperature_fit(build, s0)[0] if warm
                     else fit(build(s0)))  # (its problem has the idle prior's rate sigma)
            lam, curve = choose_mach_smoothing(first.problem, first.idle_values, grid)
            tried.append((min(c["cv_rms_ft_min"] for c in curve), form, lam, curve, first))
        _, form, lam, curve, first = min(tried, key=lambda t: t[0])
        settings = replace(settings, mach_form=form, mach_smoothing=lam)
        start = first.problem.settings.temperature
        study["mach_smoothing"] = {"lambda": lam, "cross_validation": curve,
                                   "folds": len(_folds(p)), "mach_form": form,
                                   "forms": [{"mach_form": f, "lambda": la,
                                              "cv_rms_ft_min": e}
                                             for e, f, la, _, _ in tried]}
    if warm:
        best, study["temperature"] = _temperature_fit(build, settings, start)
    else:
        best = fit(build(settings))
    best.study = study
    return best


def temperature_law(rec: dict) -> tuple[float, float]:
    """(corner K, lapse 1/K) of identification.json: fitted, or the case's prior."""
    v = {p["name"]: float(p["value"]) for p in rec["temperature_law"]["parameters"]}
    return v["corner_k"], v["lapse_per_k"]
