"""Descent throttle schedule beta_t(h): the thrust setting as a function of altitude.

The paper lets beta_t fall as the altitude falls without saying how. Here it
is an explicit model, ``beta_t = p0 + p1 h`` (h in ft normalised by 1e-5),
with the ``improved`` method adding a hinge at the crossover,
``+ p2 max(h - h_x, 0)``, since the descent changes from constant Mach to
constant CAS there. It is fitted by the GA to the descent table's times: the
objective integrates the descent for every individual, so it is not linear in
the coefficients. ``fixed`` uses the configured constant instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import ga
from .. import predict as pr

H_SCALE = 1e-5
INFEASIBLE_MSE = 1e6  # min^2: an individual whose descent stalls somewhere
GA_STEP_FT = 500.0


@dataclass(frozen=True)
class ThrottleSchedule:
    coef: tuple[float, ...]
    crossover_ft: float

    def __call__(self, altitude_ft):
        return throttle_beta(np.asarray(self.coef)[None, :], altitude_ft, self.crossover_ft)[0]


def throttle_beta(C, altitude_ft, crossover_ft):
    """beta_t for a population of coefficients C (P, 2 or 3) at altitudes (K,) -> (P, K).

    Clipped to [0, 1]: a throttle setting is a fraction of the climb rating.
    """
    h = np.asarray(altitude_ft, dtype=float) * H_SCALE
    beta = C[:, :1] + C[:, 1:2] * h[None, :]
    if C.shape[1] > 2:
        beta = beta + C[:, 2:3] * np.maximum(h - crossover_ft * H_SCALE, 0.0)[None, :]
    return np.clip(beta, 0.0, 1.0)


class ThrottleObjective:
    """MSE [min^2] of the predicted times to descend, vectorised over a population."""

    def __init__(self, model: pr.DescentModel, path: pr.DescentPath, time_min):
        self.model = model
        self.path = path
        self.time_min = np.asarray(time_min, dtype=float)

    def __call__(self, C):
        beta = throttle_beta(np.atleast_2d(C), self.path.nodes, self.model.crossover_ft)
        t, rate = pr.descent_times(self.model, self.path, beta)
        mse = np.mean((t - self.time_min) ** 2, axis=-1)
        stalled = ~np.all(rate > 0, axis=-1)
        return np.where(stalled | ~np.isfinite(mse), INFEASIBLE_MSE, mse)


def fit_or_fix(case, model: pr.DescentModel, table, settings, progress=None):
    """The throttle schedule of the case: fitted by the GA, or the configured constant."""
    if case.throttle == "fixed":
        sched = ThrottleSchedule((case.throttle_fixed, 0.0), model.crossover_ft)
        return sched, {"model": "fixed", "beta_t": case.throttle_fixed}, None
    names = ["p0", "p1"] + (["p2"] if case.uses("throttle_hinge") else [])
    # The GA's path is coarser than the prediction's: 3-point Gauss-Legendre over
    # 500 ft of this smooth integrand is already far below the data's precision,
    # and the objective is evaluated for every individual of every generation.
    path = pr.descent_path(model, table, max(model.step_ft, GA_STEP_FT))
    objective = ThrottleObjective(model, path, table["time_min"])
    lo, hi = case.model("throttle").bounds_for(names)
    res = ga.minimize(objective, np.array(lo), np.array(hi), settings, progress)
    sched = ThrottleSchedule(tuple(float(c) for c in res.coef), model.crossover_ft)
    record = {
        "model": "fitted",
        "expression": "beta_t = p0 + p1 h" + (" + p2 max(h - h_x, 0)" if len(names) > 2 else "")
        + ", h ft * 1e-5, clipped to [0, 1]",
        "coefficients": dict(zip(names, sched.coef, strict=True)),
        "crossover_ft": model.crossover_ft,
        "mse_min2": float(res.mse),
        "solver": res.to_dict(names),
    }
    return sched, record, res
