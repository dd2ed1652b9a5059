"""The physical APM of ``method: improved`` (its joint identification): its equations and models.

Eq. (1) sees only T - D, so a drag polar derived with a wrong thrust model
absorbs the thrust error (ERRATA). The joint identification (apm_cli/identify.py)
fits instead the parts a real aircraft has, each with a physical form:

- maximum climb thrust = the scaled reference engine (Eq. 4) x a bounded
  correction ``s(h, M)``, piecewise linear in altitude over a few knots (free to
  step at the engines' rating breaks, where a rating's segments change), with an
  optional slope in Mach, or a Mach term per knot when climbs at two schedules
  determine it (a slope in M, or a power of the reference engine's own Mach lapse:
  :func:`lapse_log`);
- a parabolic polar ``C_D = C_D0(M) + k(M) C_L^2 + C_D,wave(M, C_L)`` with
  ``C_D0`` and ``k`` linear in Mach between the data's Mach limits (each
  stored by its two end values, so ``C_D0 >= 0`` and ``k >= 0`` are box
  bounds) and a wave term from Korn's critical Mach number and Lock's
  fourth-power law;
- idle thrust = ``f_idle`` x the corrected maximum climb thrust without the per-knot
  Mach terms (:meth:`CorrectedThrust.for_idle`): the climbs determine the climb rating's
  Mach shape only at the climbs' Mach, and the fitted idle level absorbs the rest.

Everything here is SI; nothing is aircraft-specific (sweep, t/c and the
engine come from the case).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..units import ft_to_m, m_to_ft

# Lock's fourth-power law: C_D,wave = 20 (M - M_crit)^4 at unit ``c_wave`` scaling;
# M_crit from the drag-divergence Mach number by Lock's
# dC_D/dM = 0.1 condition: M_crit = M_dd - (0.1 / 80)^(1/3).
LOCK_OFFSET = (0.1 / 80.0) ** (1.0 / 3.0)


def korn_drag_divergence_mach(cl, sweep_rad, thickness_to_chord, technology_factor=0.95):
    """Korn's equation with simple sweep theory:
    ``M_dd = kappa / cos L - (t/c) / cos^2 L - C_L / (10 cos^3 L)``.

    ``technology_factor`` kappa: 0.87 for a conventional section, 0.95 for a
    supercritical one (Mason, Configuration Aerodynamics, ch. 7).
    """
    c = np.cos(sweep_rad)
    return (technology_factor / c - thickness_to_chord / c**2
            - np.asarray(cl, dtype=float) / (10.0 * c**3))


def wave_drag_coefficient(mach, cl, c_wave, sweep_rad, thickness_to_chord,
                          technology_factor=0.95):
    """Lock's law ``C_D,wave = c_wave max(M - M_crit, 0)^4``, ``M_crit = M_dd - 0.108``.

    Lock's own coefficient is c_wave = 20; here it is fitted (>= 0). C_D,wave
    grows with C_L at fixed Mach, since M_crit falls as C_L rises.
    """
    m_crit = korn_drag_divergence_mach(cl, sweep_rad, thickness_to_chord,
                                       technology_factor) - LOCK_OFFSET
    over = np.asarray(mach, dtype=float) - m_crit
    # The fourth power only where M > M_crit (and NaN): the same numbers as
    # c_wave * max(over, 0)^4 everywhere, without the power of the zeros, most of the path.
    out = np.zeros(np.shape(over))
    beyond = ~(over <= 0.0)
    out[beyond] = c_wave * over[beyond] ** 4
    return out if out.ndim else out[()]


def mach_fraction(mach, mach_range):
    """Where M lies between the two Mach limits, clipped to [0, 1] (the end values
    hold outside them: a linear C_D0 or k is not extrapolated)."""
    lo, hi = mach_range
    return np.clip((np.asarray(mach, dtype=float) - lo) / max(hi - lo, 1e-9), 0.0, 1.0)


def parabolic_polar_cd(cl, mach, cd0_lo, cd0_hi, k_lo, k_hi, c_wave, mach_range, sweep_rad,
                       thickness_to_chord, technology_factor=0.95):
    """``C_D = C_D0(M) + k(M) C_L^2 + C_D,wave(M, C_L)``, C_D0 and k linear in Mach
    between their values at ``mach_range``'s ends."""
    u = mach_fraction(mach, mach_range)
    cl = np.asarray(cl, dtype=float)
    cd0 = cd0_lo + (cd0_hi - cd0_lo) * u
    k = k_lo + (k_hi - k_lo) * u
    return cd0 + k * cl**2 + wave_drag_coefficient(mach, cl, c_wave, sweep_rad,
                                                   thickness_to_chord, technology_factor)


def hat_basis(altitude_ft, knots_ft) -> np.ndarray:
    """Piecewise-linear interpolation weights (..., n_knots) on ``knots_ft``, constant
    beyond the end knots.

    A knot given twice is a break: the function may step there (a thrust rating's
    segment changes). The altitude of the break itself belongs to the band below it,
    as in the thrust model (Eq. 4 per band ``lo < h <= hi``)."""
    h = np.asarray(altitude_ft, dtype=float)
    k = np.asarray(knots_ft, dtype=float)
    out = np.zeros(h.shape + (k.size,))
    cuts = [i for i in range(1, k.size) if k[i] == k[i - 1]]
    starts, ends = [0, *cuts], [*cuts, k.size]
    for n, (a, b) in enumerate(zip(starts, ends, strict=True)):
        lo = -np.inf if n == 0 else k[a]
        hi = np.inf if b == k.size else k[b - 1]
        band = (h > lo) & (h <= hi)
        eye = np.eye(b - a)
        for j in range(b - a):
            out[..., a + j] = np.where(band, np.interp(h, k[a:b], eye[j]), 0.0)
    return out


def band_knots(lo_ft: float, hi_ft: float, n_knots: int, breaks_ft=()) -> tuple[float, ...]:
    """Knots from ``lo_ft`` to ``hi_ft``: without breaks ``n_knots`` evenly; with breaks
    inside, each band between them gets evenly spaced knots no further apart than
    ``(hi - lo) / (n_knots - 1)``, its ends included, so each break appears twice."""
    inner = [b for b in sorted(breaks_ft) if lo_ft < b < hi_ft]
    if not inner:
        return tuple(float(x) for x in np.linspace(lo_ft, hi_ft, n_knots))
    spacing = (hi_ft - lo_ft) / max(n_knots - 1, 1)
    edges = [lo_ft, *inner, hi_ft]
    knots: list[float] = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        n = max(1, int(np.ceil((b - a) / spacing - 1e-9)))
        knots += [float(x) for x in np.linspace(a, b, n + 1)]
    return tuple(knots)


def thrust_correction(altitude_ft, mach, knot_values, knots_ft, mach_slope=0.0,
                      mach_ref=0.0, mach_values=(), lapse=None):
    """``s(h, M) = sum_j phi_j(h) (s_j + m_j x) + s_M (M - M_ref)``: the factor on the
    scaled reference engine's maximum climb thrust; ``mach_values`` m_j (a Mach term per
    knot, so the Mach dependence may change with altitude) or none. ``x`` is ``M - M_ref``,
    or with ``lapse`` (:func:`lapse_log` at the same points) the reference engine's own
    log Mach lapse: the engine's lapse then is the reference's to the power 1 + m / s."""
    phi = hat_basis(altitude_ft, knots_ft)
    dm = np.asarray(mach, dtype=float) - mach_ref
    out = phi @ np.asarray(knot_values, dtype=float) + mach_slope * dm
    if len(mach_values):
        out = out + (phi @ np.asarray(mach_values, dtype=float)) * (dm if lapse is None
                                                                    else lapse)
    return out


def lapse_log(base, mach, altitude_ft, mach_ref):
    """``ln(T_ref(M, h) / T_ref(M_ref, h))``: the reference engine's own Mach lapse, the
    variable of the ``lapse`` Mach form (the engine's lapse a power of the reference's)."""
    h_m = ft_to_m(np.asarray(altitude_ft, dtype=float))
    m = np.asarray(mach, dtype=float)
    return np.log(base.thrust_n(m, h_m, 1.0, allow_extrapolation=True)
                  / base.thrust_n(np.full_like(m, mach_ref), h_m, 1.0, allow_extrapolation=True))


@dataclass(frozen=True)
class PhysicalPolar:
    """The identified polar, usable wherever a :class:`DragPolar` is (predict)."""

    cd0: tuple[float, float]
    k: tuple[float, float]
    c_wave: float
    mach_range: tuple[float, float]
    sweep_rad: float
    thickness_to_chord: float
    technology_factor: float = 0.95
    cl_range: tuple[float, float] = (0.0, 2.0)
    form: str = "physical"
    altitude_degree: int = 0

    def cd(self, cl, mach, altitude_ft=None, allow_extrapolation=False):
        return parabolic_polar_cd(cl, mach, *self.cd0, *self.k, self.c_wave, self.mach_range,
                                  self.sweep_rad, self.thickness_to_chord,
                                  self.technology_factor)

    def cl_polynomial(self, mach, altitude_ft=None):
        """C_D as a function of C_L at these Mach numbers (the wave term is not a
        polynomial in C_L; predict evaluates the callable where it would Horner)."""
        m = np.asarray(mach, dtype=float)
        return lambda cl: self.cd(cl, m)

    def record(self) -> dict:
        return {
            "form": "physical",
            "equation": "parabolic polar + Korn/Lock wave drag (joint identification)",
            "expression": "C_D = C_D0(M) + k(M) C_L^2 + c_wave max(M - M_crit(C_L), 0)^4, "
                          "C_D0, k linear in M between valid.mach; M_crit = kappa/cos L - "
                          "(t/c)/cos^2 L - C_L/(10 cos^3 L) - (0.1/80)^(1/3)",
            "normalisation": {},
            "altitude_degree": 0,
            "coefficients": {"cd0_lo": self.cd0[0], "cd0_hi": self.cd0[1], "k_lo": self.k[0],
                             "k_hi": self.k[1], "c_wave": self.c_wave},
            "wave": {"sweep_rad": self.sweep_rad, "thickness_to_chord": self.thickness_to_chord,
                     "technology_factor": self.technology_factor},
            "valid": {"cl": list(self.cl_range), "mach": list(self.mach_range)},
        }

    @classmethod
    def from_record(cls, record: dict) -> PhysicalPolar:
        c, w, v = record["coefficients"], record["wave"], record["valid"]
        return cls((c["cd0_lo"], c["cd0_hi"]), (c["k_lo"], c["k_hi"]), c["c_wave"],
                   tuple(v["mach"]), w["sweep_rad"], w["thickness_to_chord"],
                   w["technology_factor"], tuple(v.get("cl", (0.0, 2.0))))


@dataclass(frozen=True)
class CorrectedThrust:
    """The scaled reference engine x ``s(h, M)``: same interface as ThrustModel."""

    base: object  # a ThrustModel, scaled to the case's engines
    knots_ft: tuple[float, ...]
    knot_values: tuple[float, ...]
    mach_slope: float = 0.0
    mach_ref: float = 0.0
    mach_values: tuple[float, ...] = ()  # m_j of thrust_correction (none: no Mach shape)
    # what m_j multiplies: "slope" M - M_ref, "lapse" the base's log Mach lapse (lapse_log)
    mach_form: str = "slope"

    @property
    def breaks_ft(self):
        return self.base.breaks_ft

    def correction(self, mach, altitude_ft):
        lapse = (lapse_log(self.base, mach, altitude_ft, self.mach_ref)
                 if self.mach_form == "lapse" and len(self.mach_values) else None)
        return thrust_correction(altitude_ft, mach, self.knot_values, self.knots_ft,
                                 self.mach_slope, self.mach_ref, self.mach_values, lapse)

    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        t = self.base.thrust_n(mach, altitude_m, throttle, allow_extrapolation)
        return t * self.correction(mach, m_to_ft(np.asarray(altitude_m, dtype=float)))

    def for_idle(self) -> CorrectedThrust:
        """The thrust the idle fraction multiplies: s(h) without the per-knot Mach terms
        (the single ``mach_slope`` stays: with one climb schedule the descents determine it)."""
        return replace(self, mach_values=()) if len(self.mach_values) else self

    def with_scaling(self, **kwargs) -> CorrectedThrust:
        """The same correction on the base model scaled otherwise (ThrustModel.with_scaling)."""
        return replace(self, base=self.base.with_scaling(**kwargs))

    def __getattr__(self, name):  # everything else (ranges, scaling) is the base model's
        if name == "base":
            raise AttributeError(name)
        return getattr(self.base, name)


def idle_thrust(thrust):
    """The maximum climb thrust model a descent's throttle multiplies: ``thrust.for_idle()``
    where the model has one (a corrected thrust), else ``thrust`` itself."""
    for_idle = getattr(thrust, "for_idle", None)
    return thrust if for_idle is None else for_idle()


@dataclass(frozen=True)
class IdleSchedule:
    """The descent throttle of the identified idle: ``f(h)`` x the corrected maximum climb
    thrust, piecewise linear on the knots ``altitude_ft`` (a knot given twice: a step at a
    rating break, see :func:`hat_basis`); one value: constant."""

    altitude_ft: tuple[float, ...]
    values: tuple[float, ...]

    def __call__(self, altitude_ft):
        h = np.asarray(altitude_ft, dtype=float)
        if len(self.values) == 1:
            return np.full(h.shape, self.values[0])
        return hat_basis(h, self.altitude_ft) @ np.asarray(self.values, dtype=float)
