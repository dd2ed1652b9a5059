"""Fitness of models linear in their coefficients, and its least-squares certificate.

For a design matrix ``X`` (n_points, n_coef) and targets ``y`` the mean squared
error is the quadratic form

    MSE(c) = c^T A c - 2 b^T c + c0,   A = X^T X / n,  b = X^T y / n,  c0 = y^T y / n,

so a fitness evaluation costs O(n_coef^2) and never touches the data.
"""

from __future__ import annotations

import numpy as np

from apm_cli.errors import InputError


class QuadraticObjective:
    """``MSE(c) = c^T A c - 2 b^T c + c0`` evaluated for a population at once.

    Evaluated in the equivalent, cancellation-free form
    ``MSE(c) = |R (c - c_u)|^2 + r_u`` where ``A = R^T R`` (QR of ``X / sqrt(n)``),
    ``c_u`` is the unconstrained least-squares solution and ``r_u`` its MSE
    computed from the residuals: near the optimum the expanded form loses
    every significant digit of the excess ``MSE(c) - MSE(c*)`` that a gap of
    1e-6 is made of.  Module-level and made of arrays, so it pickles to workers.
    """

    def __init__(self, X: np.ndarray, y: np.ndarray):
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if X.ndim != 2 or y.ndim != 1 or X.shape[0] != y.shape[0] or X.shape[0] == 0:
            raise InputError(
                f"design matrix must be (n_points, n_coef) and targets (n_points,), "
                f"got {X.shape} and {y.shape}"
            )
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise InputError("design matrix and targets must be finite (no NaN or inf)")
        n = X.shape[0]
        self.A = X.T @ X / n
        self.b = X.T @ y / n
        self.c0 = float(y @ y / n)
        self.n_coef = X.shape[1]
        self.unconstrained = np.linalg.lstsq(X, y, rcond=None)[0]
        residual = y - X @ self.unconstrained
        self.r_u = float(residual @ residual / n)
        self.R = np.linalg.qr(X / np.sqrt(n), mode="r")
        self._RT = np.ascontiguousarray(self.R.T)

    def __call__(self, C: np.ndarray) -> np.ndarray:
        """MSE of each row of ``C`` (pop, n_coef) -> (pop,), float64."""
        D = np.asarray(C, dtype=np.float64) - self.unconstrained
        E = D @ self._RT
        return np.einsum("ij,ij->i", E, E) + self.r_u

    def expanded(self, C: np.ndarray) -> np.ndarray:
        """The same MSE from ``A, b, c0`` directly (for checks)."""
        C = np.asarray(C, dtype=np.float64)
        return np.einsum("ij,ij->i", C @ self.A, C) - 2.0 * C @ self.b + self.c0


def quadratic_form(X: np.ndarray, y: np.ndarray) -> QuadraticObjective:
    """The MSE of the linear model ``X c`` against ``y`` as a :class:`QuadraticObjective`."""
    return QuadraticObjective(X, y)


def check_bounds(lower, upper, n_coef: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bounds as float64 arrays, checked: finite, ``lower < upper``, right length."""
    lower = np.atleast_1d(np.asarray(lower, dtype=np.float64))
    upper = np.atleast_1d(np.asarray(upper, dtype=np.float64))
    if n_coef is not None:
        lower = np.broadcast_to(lower, (n_coef,)).copy() if lower.size == 1 else lower
        upper = np.broadcast_to(upper, (n_coef,)).copy() if upper.size == 1 else upper
    if lower.shape != upper.shape or lower.ndim != 1 or (
        n_coef is not None and lower.shape[0] != n_coef
    ):
        raise InputError(
            f"bounds must have one value per coefficient ({n_coef}), "
            f"got lower {lower.shape} and upper {upper.shape}"
        )
    if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
        raise InputError("coefficient bounds must be finite")
    if np.any(lower >= upper):
        bad = np.flatnonzero(lower >= upper).tolist()
        raise InputError(f"coefficient bounds need lower < upper, not so for indices {bad}")
    return lower, upper


def certificate(X, y, lower, upper, objective: QuadraticObjective | None = None
                ) -> tuple[np.ndarray, float]:
    """Bound-constrained least-squares optimum of ``|X c - y|^2 / n`` and its MSE.

    The unconstrained solution is taken when it lies within the bounds;
    otherwise ``scipy.optimize.lsq_linear`` with the bounded-variable
    least-squares method (an exact active-set method that ends with a
    least-squares solve on the free variables), polished by repeating that
    solve on the free set it found.  The MSE is evaluated with the same
    :class:`QuadraticObjective` the GA uses, so gaps compare like with like
    (pass it as ``objective`` when it is already built).
    """
    objective = objective if objective is not None else quadratic_form(X, y)
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    lower, upper = check_bounds(lower, upper, X.shape[1])
    coef = objective.unconstrained
    if np.all(coef >= lower) and np.all(coef <= upper):
        return coef.copy(), float(objective(coef[None, :])[0])
    from scipy.optimize import lsq_linear

    result = lsq_linear(X, y, bounds=(lower, upper), method="bvls", tol=1e-15, max_iter=None)
    coef = np.clip(result.x, lower, upper)
    # Polish: exact least squares on the free set with the active bounds fixed.
    span = upper - lower
    active = (coef - lower <= 1e-12 * span) | (upper - coef <= 1e-12 * span)
    coef[active] = np.where(coef[active] - lower[active] < upper[active] - coef[active],
                            lower[active], upper[active])
    free = ~active
    if np.any(free):
        rhs = y - X[:, active] @ coef[active]
        polished = coef.copy()
        polished[free] = np.linalg.lstsq(X[:, free], rhs, rcond=None)[0]
        if np.all(polished >= lower) and np.all(polished <= upper):
            mse_p, mse_c = objective(np.stack([polished, coef]))
            if mse_p <= mse_c:
                coef = polished
    return coef, float(objective(coef[None, :])[0])


def lattice_limit(
    objective, lower, upper, bits: int, start: np.ndarray, sweeps: int = 50
) -> tuple[np.ndarray, float]:
    """An achievable MSE on the fixed ``bits``-bit lattice over ``[lower, upper]``.

    The lattice is the paper's: coefficient i takes the values
    ``lower_i + k (upper_i - lower_i) / (2^bits - 1)``, k = 0 .. 2^bits - 1.
    ``start`` (the certificate) is rounded to the nearest lattice point, then
    improved by a coordinate search over +-1, +-2, +-4 ... lattice steps until
    no step helps (at most ``sweeps`` sweeps).  The result is an upper bound
    on the best MSE the paper variant can possibly reach; a GA on that lattice
    cannot be expected to beat it.
    """
    lower, upper = check_bounds(lower, upper, np.size(start))
    top = (1 << bits) - 1
    step = (upper - lower) / top
    k = np.clip(np.rint((np.asarray(start, dtype=np.float64) - lower) / step), 0, top)
    n = k.size
    offsets = np.array([s * (1 << e) for e in range(8) for s in (1, -1)], dtype=np.float64)
    best = float(objective((lower + k * step)[None, :])[0])
    for _ in range(sweeps):
        improved = False
        for i in range(n):
            cand = np.repeat(k[None, :], offsets.size, axis=0)
            cand[:, i] = np.clip(cand[:, i] + offsets, 0, top)
            mse = objective(lower + cand * step)
            j = int(np.argmin(mse))
            if mse[j] < best:
                best, k, improved = float(mse[j]), cand[j], True
        if not improved:
            break
    return lower + k * step, best
