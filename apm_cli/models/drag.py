"""Drag polars: CCDRDP, Eq. (13), and the baselines SCDP, Eq. (5), and CCDP, Eq. (8).

C_L, C_D and M enter unnormalised, as in the paper (its coefficients are of
order one in those units). The ``improved`` method flies the joint
identification's physical polar (models/physical.py); these three are its
report's baselines.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import RangeError

CCDRDP_NAMES = [f"{c}{i}" for i in range(4, 9) for c in "abc"]  # a4 b4 c4 ... a8 b8 c8
CCDP_NAMES = ["a_cd0", "b_cd0", "c_cd0", "a_k1", "b_k1", "c_k1", "a_k2", "b_k2", "c_k2"]
SCDP_NAMES = ["a_cdmin", "b_cdmin", "c_cdmin", "a_k", "b_k", "c_k", "a_clmin", "b_clmin",
              "c_clmin"]
FORMS = {
    "ccdrdp": "C_D = f4 + f5 C_L + f6 C_L^2 + f7 C_L^3 + f8 C_L^4, f_i = a_i + b_i M + c_i M^2",
    "ccdp": "C_D = C_D0 - K1 C_L + K2 C_L^2, each a + b M + c M^2",
    "scdp": "C_D = C_Dmin + K (C_L - C_Lmin)^2, each a + b M + c M^2",
}
EQUATIONS = {"ccdrdp": "13", "ccdp": "8", "scdp": "5"}


def _mach_powers(mach):
    m = np.asarray(mach, dtype=float)
    return np.stack([np.ones_like(m), m, m**2], axis=-1)


def ccdrdp_design(cl, mach) -> np.ndarray:
    """Columns of Eq. (13): C_L^i M^j, i = 0..4, j = 0..2, ordered a4 b4 c4 a5 ..."""
    cl = np.asarray(cl, dtype=float)
    mp = _mach_powers(mach)
    clp = np.stack([cl**i for i in range(5)], axis=-1)
    return (clp[..., :, None] * mp[..., None, :]).reshape(*cl.shape, 15)


def ccdrdp_eq13(coef, cl, mach):
    """Eq. (13): C_D = sum_{i=4..8} f_i C_L^(i-4), f_i = a_i + b_i M + c_i M^2."""
    return ccdrdp_design(cl, mach) @ np.asarray(coef, dtype=float)


def ccdp_design(cl, mach) -> np.ndarray:
    """Columns of Eq. (8) with C_D0, K1, K2 quadratic in M (K1 enters with a minus)."""
    cl = np.asarray(cl, dtype=float)
    mp = _mach_powers(mach)
    clp = np.stack([np.ones_like(cl), -cl, cl**2], axis=-1)
    return (clp[..., :, None] * mp[..., None, :]).reshape(*cl.shape, 9)


def ccdp_eq8(coef, cl, mach):
    """Eq. (8): C_D = C_D0 - K1 C_L + K2 C_L^2, each a quadratic in Mach."""
    return ccdp_design(cl, mach) @ np.asarray(coef, dtype=float)


def scdp_eq5(coef, cl, mach):
    """Eq. (5): C_D = C_Dmin + K (C_L - C_Lmin)^2; C_Dmin, K, C_Lmin quadratic in Mach.

    ``coef`` may be (9,) or a population (p, 9): then the result is (p, n).
    """
    c = np.asarray(coef, dtype=float)
    mp = _mach_powers(mach)  # (n, 3)
    cdmin = c[..., 0:3] @ mp.T
    k = c[..., 3:6] @ mp.T
    clmin = c[..., 6:9] @ mp.T
    return cdmin + k * (np.asarray(cl, dtype=float) - clmin) ** 2


class ScdpObjective:
    """MSE of Eq. (5) over the derived points, vectorised over a GA population."""

    def __init__(self, cl, mach, cd):
        self.cl = np.asarray(cl, dtype=float)
        self.mach = np.asarray(mach, dtype=float)
        self.cd = np.asarray(cd, dtype=float)

    def __call__(self, C):
        return np.mean((scdp_eq5(C, self.cl, self.mach) - self.cd) ** 2, axis=-1)


@dataclass
class DragPolar:
    """A fitted polar of one of the three forms, with the range it was fitted on."""

    form: str
    coef: np.ndarray
    cl_range: tuple[float, float]
    mach_range: tuple[float, float]
    altitude_degree: ClassVar[int] = 0  # no altitude terms (removed, issue 22); read by limits

    def cd(self, cl, mach, altitude_ft=None, allow_extrapolation=False):
        """C_D at (C_L, M); ``altitude_ft`` is accepted like the physical polar's, unused."""
        cl = np.asarray(cl, dtype=float)
        m = np.asarray(mach, dtype=float)
        if not allow_extrapolation:
            for name, x, (lo, hi) in (("C_L", cl, self.cl_range), ("Mach", m, self.mach_range)):
                tol = 1e-9
                if np.any(x < lo - tol) or np.any(x > hi + tol):
                    bad = x[(x < lo - tol) | (x > hi + tol)].ravel()[0]
                    raise RangeError(
                        f"{self.form} polar asked for {name} {bad:.4f}, outside its fitted "
                        f"range {lo:.4f}..{hi:.4f}"
                    )
        if self.form == "ccdrdp":
            return ccdrdp_eq13(self.coef, cl, m)
        if self.form == "ccdp":
            return ccdp_eq8(self.coef, cl, m)
        return scdp_eq5(self.coef, cl, m)

    def cl_polynomial(self, mach, altitude_ft=None) -> np.ndarray:
        """Coefficients (..., 5) of C_D as a quartic in C_L at each M (``altitude_ft``
        unused, as in :meth:`cd`).

        Every form is a polynomial in C_L with Mach-dependent coefficients, so
        the prediction evaluates the polar by Horner's rule once the Mach
        number along the path is known.
        """
        m = np.asarray(mach, dtype=float)
        mp = _mach_powers(m)  # (..., 3)
        c = self.coef
        out = np.zeros(m.shape + (5,))
        if self.form == "ccdrdp":
            out[...] = mp @ c[:15].reshape(5, 3).T
        elif self.form == "ccdp":
            f = mp @ c[:9].reshape(3, 3).T
            out[..., 0], out[..., 1], out[..., 2] = f[..., 0], -f[..., 1], f[..., 2]
        else:
            cdmin, k, clmin = mp @ c[0:3], mp @ c[3:6], mp @ c[6:9]
            out[..., 0] = cdmin + k * clmin**2
            out[..., 1] = -2.0 * k * clmin
            out[..., 2] = k
        return out

    @property
    def names(self):
        return {"ccdrdp": CCDRDP_NAMES, "ccdp": CCDP_NAMES, "scdp": SCDP_NAMES}[self.form]

    def record(self) -> dict:
        return {
            "form": self.form,
            "equation": EQUATIONS[self.form],
            "expression": FORMS[self.form],
            "normalisation": {},
            "coefficients": dict(zip(self.names, map(float, self.coef), strict=True)),
            "valid": {"cl": list(self.cl_range), "mach": list(self.mach_range)},
        }

    @classmethod
    def from_record(cls, record: dict) -> DragPolar:
        form = record.get("form", "ccdrdp")
        if form == "physical":  # the joint identification's polar (models/physical.py)
            from .physical import PhysicalPolar

            return PhysicalPolar.from_record(record)
        if record.get("altitude_degree"):
            raise ValueError("a polar with altitude terms (improved before issue 22): "
                             "rerun fit-drag")
        proto = cls(form, np.zeros(0), (0, 0), (0, 0))
        coef = np.array([record["coefficients"][n] for n in proto.names])
        v = record.get("valid", {})
        return cls(form, coef, tuple(v.get("cl", (0.0, 2.0))), tuple(v.get("mach", (0.0, 1.0))))
