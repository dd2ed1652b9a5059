"""Climb and descent prediction: quadrature accuracy, the bundled case, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from test_physics import KNOWN_POLAR, WING_AREA_M2, exact_rate_m_s, known_thrust_n
from test_pipeline import build, case_for

from apm_cli import artefacts as art
from apm_cli import predict, stages, store
from apm_cli.errors import InputError
from apm_cli.models import drag as dragm
from apm_cli.models.velocity import ScheduleVelocity
from apm_cli.schedule import SpeedSchedule
from apm_cli.units import ft_to_m, m_s_to_ft_min, m_to_ft

CLIMB_SCHEDULE = SpeedSchedule(250, 10000, 280, 0.74)

# Bounds on the bundled B737-400 case (fast GA profile), in percent: the targets of
# the predict issue (measured: climb 0.035 / 0.18, descent 0.003 / 0.010).
CLIMB_MAPE, CLIMB_MAX = 0.2, 0.5
DESCENT_MAPE, DESCENT_MAX = 0.4, 1.0


# --- Quadrature against a high-accuracy reference ---------------------------------------------


class KnownThrust:
    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        return np.asarray(throttle) * known_thrust_n(mach, altitude_m)


class AnyWeight:
    """Stands in for the altitude model: the weight range and a reference rate."""

    weight_range_kg = (30000.0, 70000.0)

    def roc_at(self, weight_kg, altitude_ft, time_min=None, allow_extrapolation=False):
        return np.full(np.shape(altitude_ft), 1000.0)


def known_model(step_ft=50.0):
    return predict.ClimbModel(
        thrust=KnownThrust(),
        polar=dragm.DragPolar("ccdrdp", KNOWN_POLAR, (0.0, 2.0), (0.0, 1.0)),
        velocity=ScheduleVelocity(CLIMB_SCHEDULE),
        altitude=AnyWeight(),
        crossover_ft=float(m_to_ft(CLIMB_SCHEDULE.crossover_altitude_m)),
        wing_area_m2=WING_AREA_M2,
        fuel_burn=False,
        step_ft=step_ft,
    )


def reference_times(weight_kg, h_ft, t0_min, crossover_ft):
    """t(h) = t0 + int dh / (dh/dt), by adaptive quadrature split at the crossover."""

    def dt_dh(h):  # min/ft
        return 1.0 / m_s_to_ft_min(exact_rate_m_s(weight_kg, ft_to_m(h)))

    t = [t0_min]
    for a, b in zip(h_ft[:-1], h_ft[1:], strict=True):
        cuts = [a] + ([crossover_ft] if a < crossover_ft < b else []) + [b]
        t.append(t[-1] + sum(quad(dt_dh, lo, hi, epsabs=1e-11, epsrel=1e-11)[0]
                             for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)))
    return np.array(t)


def test_climb_quadrature_matches_an_adaptive_reference():
    model = known_model()
    h = np.arange(10000.0, 36001.0, 1000.0)
    weights = (40000.0, 62500.0)
    table = {"weight_kg": np.repeat(weights, h.size), "altitude_ft": np.tile(h, 2),
             "time_min": np.concatenate([reference_times(w, h, 2.5, model.crossover_ft)
                                         for w in weights])}
    result = predict.predict_climb(case_for("improved"), model, table)
    err = result["columns"]["error_min"]
    print(f"\nknown polar and thrust: max |t - t_ref| {np.abs(err).max():.2e} min over "
          f"{table['time_min'].min():.2f}..{table['time_min'].max():.2f} min")
    assert result["failures"] == []
    assert np.abs(err).max() <= 1e-8
    # The crossover is a real break: the rates on either side differ.
    hx = model.crossover_ft
    below, above = (exact_rate_m_s(50000.0, ft_to_m(x)) for x in (hx - 1.0, hx + 1.0))
    assert above / below > 1.2


# --- The bundled B737-400 case -------------------------------------------------------------------


def _percent_errors(out, name):
    """Percent errors of the predicted rows, without the copied start rows (their
    error is zero by construction)."""
    cols, _ = art.read_parquet(out / name)
    pct = 100.0 * (cols["time_pred_min"] - cols["time_min"]) / cols["time_min"]
    copied = cols["initial_condition"].astype(bool)
    assert np.all(pct[copied] == 0.0)
    return {k: v[~copied] for k, v in cols.items()}, pct[~copied]


def _band(cols, pct, crossover_ft):
    above = cols["altitude_ft"] >= crossover_ft
    return (f"MAPE {np.mean(np.abs(pct)):.3f}%, range {pct.min():+.3f}..{pct.max():+.3f}%"
            f" (above the crossover {pct[above].min():+.3f}..{pct[above].max():+.3f}%, "
            f"n = {above.sum()})")


def test_time_to_climb_improved_within_bounds(improved, paper_method):
    cols, pct = _percent_errors(improved.out, "climb_prediction.parquet")
    _, pct_paper = _percent_errors(paper_method.out, "climb_prediction.parquet")
    hx = improved.summary["predict-climb"]["errors"]["time"]["crossover_ft"]
    print(f"\ntime to climb, improved: {_band(cols, pct, hx)}")
    print(f"time to climb, paper:    {_band(*_percent_errors(paper_method.out, 'climb_prediction.parquet'), hx)}")  # noqa: E501
    assert pct.size == 297 - 11  # 11 weights x 27 levels, less each climb's start
    assert np.mean(np.abs(pct)) <= CLIMB_MAPE
    assert np.abs(pct).max() <= CLIMB_MAX
    assert np.mean(np.abs(pct)) < np.mean(np.abs(pct_paper))
    summary = improved.summary["predict-climb"]["errors"]["time"]["all"]
    assert summary["mape_pct"] == pytest.approx(np.mean(np.abs(pct)), rel=1e-9)


def test_time_to_descend_improved_within_bounds(improved, paper_method):
    cols, pct = _percent_errors(improved.out, "descent_prediction.parquet")
    _, pct_paper = _percent_errors(paper_method.out, "descent_prediction.parquet")
    hx = improved.summary["predict-descent"]["errors"]["time"]["crossover_ft"]
    print(f"\ntime to descend, improved: {_band(cols, pct, hx)}")
    print(f"time to descend, paper:    {_band(*_percent_errors(paper_method.out, 'descent_prediction.parquet'), hx)}")  # noqa: E501
    assert pct.size == 28 - 1
    above = cols["altitude_ft"] >= hx
    assert above.sum() >= 2  # 35,000-37,000 ft are checked too
    assert np.mean(np.abs(pct)) <= DESCENT_MAPE
    assert np.abs(pct).max() <= DESCENT_MAX
    assert np.mean(np.abs(pct)) < np.mean(np.abs(pct_paper))
    summary = improved.summary["predict-descent"]["errors"]["time"]["all"]
    assert summary["mape_pct"] == pytest.approx(np.mean(np.abs(pct)), rel=1e-9)


def _descent_throttle(build_):
    """The descent throttle the build predicted with: the GA-fitted beta_t(h), or the
    identified idle (improved.joint_identification)."""
    from apm_cli.scenarios import throttle_from_record

    _, meta = art.read_parquet(build_.out / "descent_prediction.parquet")
    return throttle_from_record(meta["throttle"])


@pytest.mark.parametrize("method", ["improved", "paper"])
def test_halving_the_step_changes_no_time_by_more_than_0_001_min(tmp_path_factory, method):
    b = build(method, tmp_path_factory)
    climb_table = art.read_table(b.case.data.climb, "climb")
    descent_table = art.read_table(b.case.data.descent, "descent")
    changes = {}
    model = predict.ClimbModel.from_stage(b.case, b.out)
    times = []
    for step in (model.step_ft, model.step_ft / 2):
        model.step_ft = step
        times.append(predict.predict_climb(b.case, model, climb_table)["columns"]["time_pred_min"])
    changes["climb"] = float(np.abs(times[0] - times[1]).max())
    dmodel = predict.DescentModel.from_stage(b.case, b.out, descent_table)
    throttle = _descent_throttle(b)
    times = []
    for step in (dmodel.step_ft, dmodel.step_ft / 2):
        dmodel.step_ft = step
        times.append(predict.predict_descent(b.case, dmodel, descent_table, throttle)
                     ["columns"]["time_pred_min"])
    changes["descent"] = float(np.abs(times[0] - times[1]).max())
    print(f"\n{method}: largest change on halving the {b.case.step_ft:g} ft step: {changes}")
    assert max(changes.values()) <= 1e-6
    assert b.summary["predict-climb"]["convergence"]["max_change_halving_min"] <= 1e-3
    assert b.summary["predict-descent"]["convergence"]["max_change_halving_min"] <= 1e-3


# --- Bad input ------------------------------------------------------------------------------------


@pytest.fixture
def weak_engines(improved, monkeypatch):
    """The improved build with 80% of its thrust: the two heaviest weights stall."""
    real = store.load_thrust

    def weak(case, out, phase="climb"):
        t = real(case, out, phase)
        return t.with_scaling(ratio_takeoff=0.8 * t.ratio_takeoff,
                              ratio_reference=0.8 * t.ratio_reference)

    monkeypatch.setattr(store, "load_thrust", weak)
    return improved


def test_a_climb_that_stalls_stops_that_weight_and_keeps_its_rows(weak_engines):
    b = weak_engines
    result = stages.predict_climb(b.case, b.out, write=False)
    failures = result["failures"]
    assert [f.split(':')[0] for f in failures] == ['weight 60,000 kg', 'weight 62,500 kg']
    assert all("thrust below drag" in f for f in failures)
    assert failures[-1].startswith("weight 62,500 kg: cannot climb past ")
    model = predict.ClimbModel.from_stage(b.case, b.out)
    table = art.read_table(b.case.data.climb, "climb")
    cols = predict.predict_climb(b.case, model, table)["columns"]
    heavy = cols["weight_kg"] == 62500.0
    light = cols["weight_kg"] == 37500.0
    assert light.sum() == 27  # the other weights are complete
    assert 1 <= heavy.sum() < 27  # the stalled one keeps the levels it reached
    assert np.all(np.isfinite(cols["time_pred_min"][heavy]))
    reached = cols["altitude_ft"][heavy].max()
    assert f"stopped after {reached:,.0f} ft" in failures[-1]
    with pytest.raises(predict.PredictionError, match=r"weight 62,500 kg: cannot climb past "
                                                      r"[\d,]+ ft"):
        stages.predict_climb(b.case, b.out, strict=True, write=False)


@pytest.mark.parametrize("weight_kg", [35000.0, 70000.0])
def test_weights_outside_the_fitted_range_are_refused(improved, weight_kg):
    model = predict.ClimbModel.from_stage(improved.case, improved.out)
    table = art.read_table(improved.case.data.climb, "climb")
    table["weight_kg"] = np.where(table["weight_kg"] == 62500.0, weight_kg, table["weight_kg"])
    with pytest.raises(InputError, match=rf"weight {weight_kg:g} kg is outside the fitted "
                                         r"range 37500\.\.62500 kg"):
        predict.predict_climb(improved.case, model, table)
