"""Descent throttle schedule beta_t(h): the thrust setting as a function of altitude.

The paper (section 5.2) supposes "descending beta_t values as the altitude
decreased" without saying how. Here it is an explicit model,
``beta_t = p0 + p1 h`` (h in ft normalised by 1e-5), fitted by the GA to the
descent table's times: the objective integrates the descent for every
individual, so it is not linear in the coefficients. It follows the paper's
reading, beta_t falls as the altitude falls (p1 >= 0). The line is clipped to
[0, 1]; where it is, the artefact says so (``clipping``). ``fixed`` uses the
configured constant instead. A throttle fitted to the descent times makes the
time-to-descend errors an in-sample fit, not a prediction. This is the
``paper`` method's throttle: ``improved`` flies the idle setting of its joint
identification (store.load_idle_throttle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import ga
from .. import predict as pr
from . import fitting

H_SCALE = 1e-5
INFEASIBLE_MSE = 1e6  # min^2: an individual whose descent stalls somewhere
GA_STEP_FT = 500.0


@dataclass(frozen=True)
class ThrottleSchedule:
    coef: tuple[float, ...]
    crossover_ft: float

    def __call__(self, altitude_ft):
        return throttle_beta(np.asarray(self.coef)[None, :], altitude_ft, self.crossover_ft)[0]


def throttle_beta(C, altitude_ft, crossover_ft, clip: bool = True):
    """beta_t for a population of coefficients C (P, 2) at altitudes (K,) -> (P, K).

    Clipped to [0, 1] (unless ``clip`` is False): a throttle setting is a
    fraction of the climb rating. ``crossover_ft`` is kept for the callers (unused:
    the hinge at the crossover was removed, issue 22).
    """
    h = np.asarray(altitude_ft, dtype=float) * H_SCALE
    beta = C[:, :1] + C[:, 1:2] * h[None, :]
    return np.clip(beta, 0.0, 1.0) if clip else beta


def clipping_record(unclipped, altitude_ft) -> dict:
    """Where a throttle schedule leaves [0, 1] at the given altitudes (the descent
    table's levels): how many, at which altitudes, and the unclipped range."""
    b = np.asarray(unclipped, dtype=float)
    h = np.asarray(altitude_ft, dtype=float)
    out = (b < 0.0) | (b > 1.0)
    return {"n_outside_0_1": int(out.sum()), "n": int(b.size),
            "altitude_ft": [float(x) for x in h[out]],
            "unclipped_range": [float(b.min()), float(b.max())]}


def direction_record(beta_at, altitude_ft) -> str:
    """Whether beta_t falls or rises as the altitude falls, over the table's levels."""
    h = np.asarray(altitude_ft, dtype=float)
    lo, hi = beta_at(np.array([h.min()])), beta_at(np.array([h.max()]))
    d = float(np.ravel(hi)[0] - np.ravel(lo)[0])
    if abs(d) < 1e-12:
        return "constant"
    return ("falls as the altitude falls (the paper's reading)" if d > 0
            else "rises as the altitude falls (against the paper's reading)")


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
    """The throttle schedule of the case: fitted by the GA, or a constant."""
    if case.throttle == "fixed":
        sched = ThrottleSchedule((case.throttle_fixed, 0.0), model.crossover_ft)
        return sched, {"model": "fixed", "beta_t": case.throttle_fixed}, None
    names = ["p0", "p1"]
    lo, hi = case.model("throttle").bounds_for(names)
    if case.method == "paper":
        # "descending beta_t values were supposed as the altitude decreased" (section
        # 5.2): beta_t falls as h falls, i.e. p1 >= 0.
        lo[1] = max(lo[1], 0.0)
        hi[1] = max(hi[1], lo[1] + 1e-6)
    # The GA's path is coarser than the prediction's: 3-point Gauss-Legendre over
    # 500 ft of this smooth integrand is already far below the data's precision,
    # and the objective is evaluated for every individual of every generation.
    path = pr.descent_path(model, table, max(model.step_ft, GA_STEP_FT))
    objective = ThrottleObjective(model, path, table["time_min"])
    res = ga.minimize(objective, np.array(lo), np.array(hi), settings, progress)
    sched = ThrottleSchedule(tuple(float(c) for c in res.coef), model.crossover_ft)
    h = table["altitude_ft"]
    clipping = clipping_record(
        throttle_beta(np.asarray(sched.coef)[None, :], h, model.crossover_ft, clip=False)[0], h)
    record = {
        "model": "fitted",
        "expression": "beta_t = p0 + p1 h, h ft * 1e-5, clipped to [0, 1]",
        "coefficients": dict(zip(names, sched.coef, strict=True)),
        "bounds": {n: [float(a), float(b)] for n, a, b in zip(names, lo, hi, strict=True)},
        "direction_rule": ("paper: beta_t falls as the altitude falls (p1 >= 0, section 5.2)"
                           if case.method == "paper" else "either direction, fitted to the times"),
        "direction": direction_record(sched, h),
        "clipping": {**clipping, "clipped": clipping["n_outside_0_1"] > 0},
        "fitted_to": "the descent table's times (time to descend is then in-sample)",
        "crossover_ft": model.crossover_ft,
        "mse_min2": float(res.mse),
        "solver": res.to_dict(names),
        "bound_warnings": (_direction_warnings(case, names, res, lo)
                           + _clipping_warning(clipping)),
    }
    return sched, record, res


def _direction_warnings(case, names, res, lo) -> list[str]:
    """Pinned coefficients; p1 on 0 under the paper's direction rule is said as such."""
    out = []
    for w, i in zip(fitting.pinned_warnings(names, res, "throttle"), res.at_bound, strict=True):
        if case.method == "paper" and i == 1 and abs(float(res.coef[1]) - lo[1]) < 1e-9:
            w = ("throttle: p1 at 0: the paper's rule that beta_t falls as the altitude falls "
                 "is binding (the descent times want it to rise): beta_t is constant")
        out.append(w)
    return out


def _clipping_warning(clipping: dict) -> list[str]:
    if not clipping["n_outside_0_1"]:
        return []
    lo, hi = clipping["unclipped_range"]
    return [f"throttle: beta_t clipped to [0, 1] at {clipping['n_outside_0_1']} of {clipping['n']} "
            f"descent levels (unclipped range {lo:.4g} .. {hi:.4g})"]
