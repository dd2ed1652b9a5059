"""Joint identification (apm_cli/identify.py): what it must recover, and that it does not
let a thrust error hide in the polar."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from apm_cli import artefacts as art
from apm_cli import identify as idf
from apm_cli import physics
from apm_cli.config import load_case
from apm_cli.models import physical as phys
from apm_cli.units import m_s_to_ft_min


@pytest.fixture(scope="module")
def case(case):
    """The bundled case with its descent training tables only: these tests are about the
    identification on one climb schedule at ISA with the Settings given (the other climb
    tables, their Mach shape and temperature law: test_temperature_mach.py)."""
    import dataclasses

    keep = tuple(t for t in case.data.training if t.phase == "descent")
    return dataclasses.replace(case, data=dataclasses.replace(case.data, training=keep))


ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Scaled:
    """A reference engine with a uniform error injected: ``factor`` x its thrust."""

    base: object
    factor: float

    @property
    def breaks_ft(self):
        return self.base.breaks_ft

    def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
        return self.factor * self.base.thrust_n(mach, altitude_m, throttle, allow_extrapolation)


TRUE = {"s": [0.92, 1.04, 0.97, 1.08], "polar": [0.0195, 0.0215, 0.047, 0.041, 24.0],
        "idle": 0.065}


def synthetic_tables(case, thrust_model, theta, settings=None):
    """Climb and descent tables (the bundled ones' states) whose rates the model
    ``theta`` gives exactly: the rate and C_L (through gamma) solved by fixed point."""
    climb = dict(art.read_table(case.data.climb, "climb"))
    descent = dict(art.read_table(case.data.descent, "descent"))
    climb["roc_ft_min"] = np.full(climb["altitude_ft"].shape, 1000.0)
    descent["rod_ft_min"] = np.full(descent["altitude_ft"].shape, 1000.0)
    for _ in range(60):
        p = idf.case_problem(case, thrust_model, settings or idf.Settings(), climb, descent,
                             extra=[])
        n = p.rows[0].size
        obs = np.concatenate([m_s_to_ft_min(r.rate_m_s) for r in p.rows])
        pred = p.residual(theta) + obs
        climb["roc_ft_min"], descent["rod_ft_min"] = pred[:n], -pred[n:]
    return climb, descent


def true_theta():
    return np.array(TRUE["s"] + TRUE["polar"] + [TRUE["idle"]])


FORMS = {
    "C_D0, k linear in Mach, constant idle": (idf.Settings(), true_theta()),
    "C_D0, k constant, idle linear in altitude": (
        idf.Settings(polar_mach_degree=0, idle_altitude_term=True),
        np.array(TRUE["s"] + [0.0201, 0.0443, 24.0] + [0.095, 0.061])),
}


@pytest.mark.parametrize("form", FORMS)
def test_recovers_known_thrust_polar_and_idle(case, reference, form):
    settings, theta = FORMS[form]
    climb, descent = synthetic_tables(case, reference, theta, settings)
    p = idf.case_problem(case, reference, settings, climb, descent, extra=[])
    assert p.data_rms_ft_min(theta) < 1e-9  # the tables are the model's, exactly
    fit = idf.fit(p)
    np.testing.assert_allclose(fit.theta, theta, rtol=1e-6)


def test_injected_thrust_error_is_recovered_not_absorbed(case, reference):
    """The reference engine 30 % low: the correction takes it (s / 0.7), the polar and the
    idle fraction stay the truth's; a polar derived with that engine does not."""
    theta = true_theta()
    climb, descent = synthetic_tables(case, reference, theta)
    low = Scaled(reference, 0.7)
    fit = idf.fit(idf.case_problem(case, low, idf.Settings(), climb, descent, extra=[]))
    np.testing.assert_allclose(fit.theta[:4], np.array(TRUE["s"]) / 0.7, rtol=1e-6)
    np.testing.assert_allclose(fit.theta[4:], theta[4:], rtol=1e-6)
    # Eq. (1) solved for drag with the low engine, as derive-drag does: C_D absorbs it.
    r = idf.case_problem(case, low, idf.Settings(), climb, descent, extra=[]).rows[0]
    drag = physics.drag_from_climb_n(r.thrust_ref_n, r.mass_kg, r.tas_m_s, r.rate_m_s, r.factor)
    cd_absorbed = drag / (r.q_pa * case.aircraft.wing_area_m2)
    cd_true = fit.problem.polar(theta).cd(r.cl, r.mach)
    assert np.sqrt(np.mean((cd_absorbed / cd_true - 1) ** 2)) > 0.3


def test_injected_error_on_the_bundled_tables_changes_nothing_physical(case, reference):
    """On the real (imperfect) tables: a -30 % reference engine gives the same identified
    thrust, polar and idle fraction as the reference itself."""
    a = idf.fit(idf.case_problem(case, reference))
    b = idf.fit(idf.case_problem(case, Scaled(reference, 0.7)))
    np.testing.assert_allclose(b.theta[:4] * 0.7, a.theta[:4], rtol=1e-6)
    np.testing.assert_allclose(b.theta[4:], a.theta[4:], rtol=1e-5, atol=1e-15)


def test_bounds_hold_and_fixed_idle_is_kept(case, reference):
    p = idf.case_problem(case, reference, idf.Settings(idle_fixed=0.04))
    fit = idf.fit(p)
    lo, hi = p.bounds()
    assert np.all(fit.theta >= lo) and np.all(fit.theta <= hi)
    assert fit.idle_fraction == 0.04
    assert not fit.free[-1]


def test_identifiability_reports_the_weak_direction(case, reference):
    fit = idf.fit(idf.case_problem(case, reference))
    study = idf.identifiability(fit)
    sv = study["singular_values_ft_min"]
    assert sv == sorted(sv, reverse=True)
    # one singular value per free parameter off its bounds (those on a bound are listed)
    assert len(sv) == len(study["parameters"]) == len(fit.theta) - len(study["at_bound"])
    assert study["condition_number"] == pytest.approx(sv[0] / sv[-1])
    v = np.array(list(study["weakest_direction"].values()))
    assert np.linalg.norm(v) == pytest.approx(1.0)
    fixed = idf.identifiability(idf.fit(idf.fixed_idle(fit.problem, fit.idle_fraction)))
    assert "idle_fraction" not in fixed["parameters"]


def test_prior_pulls_the_idle_fraction(case, reference):
    p = idf.case_problem(case, reference, idf.Settings(idle_prior=(0.12, 0.005),
                                                        prior_rate_sigma_ft_min=10.0))
    free = idf.fit(idf.case_problem(case, reference)).idle_fraction
    pulled = idf.fit(p).idle_fraction
    assert abs(pulled - 0.12) < abs(free - 0.12)


# --- the flag through the pipeline, and the truth rows ----------------------------------


@pytest.fixture(scope="module")
def joint_build(improved, paper_method):
    """The session's improved build (its joint identification), and the paper's (the
    scaled reference engine and the GA-fitted polar)."""
    assert improved.case.uses("joint_identification")
    assert not paper_method.case.uses("joint_identification")
    return improved.case, improved.out, improved.summary, paper_method


def test_joint_identification_feeds_the_prediction(joint_build):
    from apm_cli import store

    case, out, summary, _ = joint_build
    ident = art.read_json(out / "identification.json")
    assert ident["provenance"]["config"]["sha256"] == case.sha256
    assert summary["fit-drag"]["selected"] == "physical"
    # the bundled case's three extra descents and two extra climbs (another schedule, ISA+20):
    # primary only, each alone, all of them
    assert len(case.data.training) == 5
    assert [e["rows"] for e in ident["table_effects"]] == [325, 353, 353, 353, 379, 406, 544]
    law = {p["name"]: p for p in ident["temperature_law"]["parameters"]}
    assert set(law) == {"corner_k", "lapse_per_k"} and law["lapse_per_k"]["se"] > 0
    assert ident["mach_smoothing"]["folds"] == 20  # 11 + 2 + 3 climb weights, 4 descents
    assert summary["predict-climb"]["polar"] == "physical"
    assert summary["predict-climb"]["failures"] == []
    assert summary["predict-descent"]["failures"] == []
    descent, _ = art.read_parquet(out / "descent_prediction.parquet")
    idle = phys.IdleSchedule(tuple(ident["idle_altitude_ft"]), tuple(ident["idle_values"]))
    np.testing.assert_allclose(descent["throttle"], idle(descent["altitude_ft"]), rtol=1e-15)
    assert all(0.0 <= f <= 0.15 for f in ident["idle_values"])
    # The climb prediction's thrust is the reference engine x the identified correction.
    climb, _ = art.read_parquet(out / "climb_prediction.parquet")
    ref = store.load_reference_thrust(case, out)
    h_m = climb["altitude_ft"] * 0.3048
    c = ident["thrust_correction"]
    s = phys.thrust_correction(climb["altitude_ft"], climb["mach"], c["values"], c["knots_ft"],
                               c["mach_slope"], c["mach_ref"], c["mach_values"])
    np.testing.assert_allclose(climb["thrust_n"], ref.thrust_n(climb["mach"], h_m) * s,
                               rtol=1e-12)
    # The descent's: the idle throttle x the correction without its Mach terms (as fitted).
    s_idle = phys.thrust_correction(descent["altitude_ft"], descent["mach"], c["values"],
                                    c["knots_ft"], c["mach_slope"], c["mach_ref"])
    np.testing.assert_allclose(descent["thrust_n"], descent["throttle"] * s_idle * ref.thrust_n(
        descent["mach"], descent["altitude_ft"] * 0.3048), rtol=1e-12)


def test_joint_thrust_is_closer_to_the_truth_than_the_scaled_reference(joint_build):
    from apm_cli import truth

    case, out, _, base = joint_build
    joint = {r["quantity"]: r for r in truth.build_rows(case, out, "improved")}
    plain = {r["quantity"]: r for r in truth.build_rows(base.case, base.out, "paper")}
    assert set(joint) == set(truth.QUANTITIES)
    assert joint["thrust_climb"]["rms_pct"] < plain["thrust_climb"]["rms_pct"]
    assert joint["cd_climb"]["rms_pct"] < plain["cd_climb"]["rms_pct"]
    for r in joint.values():
        assert np.isfinite(r["rms_pct"]) and r["max_pct"] >= r["rms_pct"]


def test_truth_rows_measure_a_known_error(case):
    """A polar 10 % above the truth and a thrust 20 % below it read as such."""
    from apm_cli import store, truth

    t = store.load_truth(case)

    class Polar:
        def cd(self, cl, mach, altitude_ft=None, allow_extrapolation=False):
            return 1.1 * store.truth_cd(t, cl, mach)

    class Thrust:
        def thrust_n(self, mach, altitude_m, throttle=1.0, allow_extrapolation=False):
            return 0.8 * store.truth_thrust_n(case, t, mach, np.asarray(altitude_m) / 0.3048)

    rows = {r["quantity"]: r for r in truth.truth_rows(case, t, "x", Thrust(), Polar(),
                                                       lambda h: np.full(np.shape(h), 0.07))}
    assert rows["cd_climb"]["rms_pct"] == pytest.approx(10.0, abs=0.01)
    assert rows["cd_descent"]["max_pct"] == pytest.approx(10.0, abs=0.01)
    # climb truth thrust is the generator's at the actual rate of climb, not the grid's
    assert 10.0 < rows["thrust_climb"]["rms_pct"] < 30.0
    f = rows["idle_fraction"]
    assert f["model_mean"] == pytest.approx(0.8 * 0.07)
    assert f["rms_pct"] == pytest.approx(
        100 * np.sqrt(np.mean((0.056 - t["descent_truth"]["thrust_n"]
                               / store.truth_thrust_n(case, t, t["descent_truth"]["mach"],
                                                      t["descent_truth"]["altitude_ft"])) ** 2)))


def test_truth_check_names_each_row_beyond_its_limit():
    from apm_cli import truth

    rows = [{"quantity": "cd_climb", "method": "improved", "rms_pct": 4.0, "max_pct": 4.5},
            {"quantity": "cd_climb", "method": "paper", "rms_pct": 9.0, "max_pct": 9.0},
            {"quantity": "thrust_climb", "method": "improved", "rms_pct": 2.0, "max_pct": 9.0}]
    limits = {"cd_climb": {"rms_pct": 3.0, "max_pct": 5.0}, "thrust_climb": {"rms_pct": 5.0}}
    assert truth.check(rows, limits, "improved") == [
        "cd_climb (improved): rms_pct 4 exceeds the limit 3"]
    assert truth.check(rows, limits, "paper") == [
        "cd_climb (paper): rms_pct 9 exceeds the limit 3",
        "cd_climb (paper): max_pct 9 exceeds the limit 5"]


def test_identification_section_is_validated(tmp_path):
    from apm_cli.errors import ConfigError

    text = (ROOT / "configs" / "b737-400.yaml").read_text().replace("../datasets",
                                                                     str(ROOT / "datasets"))
    text = text.replace("ga/fast.yaml", str(ROOT / "configs" / "ga" / "fast.yaml"))
    bad = text.replace("  polar_mach_degree: 0", "  polar_mach_degree: 2\n  n_knots: 1\n"
                       "  knots_ft: [20000, 10000]")
    bad = bad.replace("    cd_climb: {rms_pct: 3.0, max_pct: 5.0}",
                      "    cd_climb: {rms_pct: -3.0}\n    drag: {rms_pct: 1}")
    p = tmp_path / "bad.yaml"
    p.write_text(bad)
    with pytest.raises(ConfigError) as err:
        load_case(p)
    text_ = "\n".join(err.value.problems)
    for key in ("identification.polar_mach_degree", "identification.n_knots",
                "identification.knots_ft", "report.truth_limits.cd_climb.rms_pct",
                "report.truth_limits.drag"):
        assert key in text_, key


def test_default_case_with_the_flag_meets_its_truth_limits(joint_build):
    """What `apm report --check-truth` checks, on the default case with
    ``improved.joint_identification`` on (its YAML's identification settings and limits)."""
    from apm_cli import truth

    case, out, _, _ = joint_build
    rows = truth.build_rows(case, out, "improved")
    assert case.truth_limits
    assert truth.check(rows, case.truth_limits, "improved") == []


def test_cli_check_truth_exits_1_beyond_a_limit_and_2_without_truth(case):
    import typer

    from apm_cli import cli
    from apm_cli.errors import InputError

    good = [{"quantity": "cd_climb", "method": "improved", "rms_pct": 1.0, "max_pct": 2.0}]
    bad = [{"quantity": "cd_climb", "method": "improved", "rms_pct": 4.0, "max_pct": 6.0}]
    cli._check_truth(case, good)
    with pytest.raises(typer.Exit) as exit_:
        cli._check_truth(case, bad)
    assert exit_.value.exit_code == 1
    with pytest.raises(InputError, match="needs the truth"):
        cli._check_truth(case, [])


def test_tables_without_rates_are_input_errors(case, reference):
    from apm_cli.errors import InputError

    descent = dict(art.read_table(case.data.descent, "descent"))
    del descent["rod_ft_min"]
    with pytest.raises(InputError, match="rod_ft_min"):
        idf.case_problem(case, reference, descent=descent)


def test_same_inputs_same_bits(case, reference):
    a = idf.record(idf.fit(idf.case_problem(case, reference, idf.settings_for(case))))
    b = idf.record(idf.fit(idf.case_problem(case, reference, idf.settings_for(case))))
    assert a == b


# --- the flag in the scenario predictions (--scenario) ---------------------------------


def test_scenario_models_are_the_joint_identifications(joint_build):
    """The scenario path (--scenario) predicts with the flag's models: corrected thrust,
    physical polar, identified idle throttle."""
    from apm_cli import scenarios as sc
    from apm_cli import store
    from apm_cli.models import physical as phys

    case, out, _, _ = joint_build
    ident = art.read_json(out / "identification.json")
    climb = sc.ApmModels.from_build(case, out, "climb")
    descent = sc.ApmModels.from_build(case, out, "descent")
    for m in (climb, descent):
        assert isinstance(m.thrust, phys.CorrectedThrust)
        assert m.polar.form == "physical"
    assert climb.throttle is None
    assert isinstance(descent.throttle, phys.IdleSchedule)

    h_ft = np.linspace(10000.0, 37000.0, 28)
    h_m = h_ft * 0.3048
    mach = np.full(h_ft.shape, 0.7)
    ref = store.load_reference_thrust(case, out)
    c = ident["thrust_correction"]
    s = phys.thrust_correction(h_ft, mach, c["values"], c["knots_ft"], c["mach_slope"],
                               c["mach_ref"], c.get("mach_values", ()))
    assert len(c.get("mach_values", ())) == len(c["values"])  # two climb schedules: Mach shape
    np.testing.assert_allclose(climb.thrust.thrust_n(mach, h_m), ref.thrust_n(mach, h_m) * s,
                               rtol=1e-12)
    # the descent's idle multiplies the correction without the climbs' Mach terms
    s_idle = phys.thrust_correction(h_ft, mach, c["values"], c["knots_ft"], c["mach_slope"],
                                    c["mach_ref"])
    assert not np.allclose(s_idle, s)
    np.testing.assert_allclose(descent.thrust.thrust_n(mach, h_m),
                               ref.thrust_n(mach, h_m) * s_idle, rtol=1e-12)
    np.testing.assert_allclose(descent.throttle(h_ft), phys.IdleSchedule(
        tuple(ident["idle_altitude_ft"]), tuple(ident["idle_values"]))(h_ft), rtol=1e-15)
    cl = np.full(h_ft.shape, 0.5)
    np.testing.assert_allclose(climb.polar.cd(cl, mach),
                               store.load_polar(case, out, "physical").cd(cl, mach), rtol=1e-15)


def test_joint_training_conditions_reproduce_the_table_reprediction(joint_build, tmp_path):
    """With the flag, the training conditions as a scenario give the table re-prediction's
    times (to 1e-6 min), thrust and throttle."""
    from test_scenarios import CLIMB, DESCENT, TRAIN_CLIMB, TRAIN_DESCENT, write_scenarios

    from apm_cli import scenarios as sc

    case, out, _, _ = joint_build
    f = write_scenarios(tmp_path / "train.yaml", [
        {"name": "train-climb", "phase": "climb", "schedule": TRAIN_CLIMB,
         "levels_ft": {"from": 10000, "to": 36000, "step": 1000}, "reference": str(CLIMB)},
        {"name": "train-descent", "phase": "descent", "schedule": TRAIN_DESCENT,
         "levels_ft": {"from": 37000, "to": 10000, "step": 1000}, "reference": str(DESCENT)},
    ])
    by = {}
    for phase in ("climb", "descent"):
        models = sc.ApmModels.from_build(case, out, phase)
        for s in sc.load_scenarios(f):
            if s.phase == phase:
                start = sc._reference(s, np.sort(np.asarray(s.levels_ft)))
                by[phase] = sc.predict_scenario(models, s, start)["columns"]
    table, _ = art.read_parquet(out / "climb_prediction.parquet")
    t0 = np.repeat(table["time_min"][table["altitude_ft"] == 10000], 27)
    np.testing.assert_allclose(by["climb"]["time_pred_min"] + t0, table["time_pred_min"],
                               rtol=0, atol=1e-6)
    np.testing.assert_allclose(by["climb"]["thrust_n"], table["thrust_n"], rtol=1e-9)
    dtab, _ = art.read_parquet(out / "descent_prediction.parquet")
    t = dtab["time_pred_min"][::-1]
    np.testing.assert_allclose(by["descent"]["time_pred_min"], t[0] - t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(by["descent"]["throttle"], dtab["throttle"][::-1], rtol=1e-12)


def test_hat_basis_steps_at_a_knot_given_twice_and_band_knots_put_one_there():
    """A repeated knot is a rating break: linear within each band, the break's own altitude
    in the band below (as Eq. 4 per band, lo < h <= hi), constant beyond the ends."""
    knots = (10000.0, 20000.0, 30000.0, 30000.0, 37000.0)
    values = np.array([1.0, 2.0, 3.0, 5.0, 6.0])
    h = np.array([5000.0, 15000.0, 30000.0, 30000.001, 33500.0, 40000.0])
    got = phys.hat_basis(h, knots) @ values
    np.testing.assert_allclose(got, [1.0, 1.5, 3.0, 5.0 + 1e-3 / 7000.0, 5.5, 6.0], rtol=1e-12)
    np.testing.assert_allclose(phys.hat_basis(h, knots).sum(axis=-1), 1.0)
    assert phys.band_knots(10000.0, 37000.0, 4, (30000.0,)) == pytest.approx(
        (10000.0, 16666.67, 23333.33, 30000.0, 30000.0, 37000.0), rel=1e-6)
    assert phys.band_knots(10000.0, 37000.0, 4) == (10000.0, 19000.0, 28000.0, 37000.0)
    assert phys.band_knots(10000.0, 37000.0, 2, (30000.0, 50000.0)) == (
        10000.0, 30000.0, 30000.0, 37000.0)
