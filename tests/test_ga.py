"""Tests of the GA: operators (property tests), determinism, convergence, settings."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from apm_cli.errors import ConfigError, InputError
from apm_cli.ga import (
    GASettings,
    certificate,
    fit_linear,
    lattice_limit,
    load_profile,
    minimize,
    quadratic_form,
)
from apm_cli.ga import operators as op
from apm_cli.ga.problems import drag_like, thrust_like

PAPER_SMALL = GASettings(variant="paper", population=300, generations=300, runs=2, workers=1)
IMPROVED = GASettings(
    variant="improved", population=200, generations=2000, runs=1, workers=1,
    mutation_rate=0.02, stall_generations=300,
)


def small_problem(n_coef=4, seed=0, noise=1e-3):
    """A well-posed random linear least-squares problem with optimum inside [-1, 1]."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([np.ones(200), rng.uniform(-1, 1, (200, n_coef - 1))])
    truth = rng.uniform(-0.5, 0.5, n_coef)
    return X, X @ truth + noise * rng.standard_normal(200)


# --- operators -------------------------------------------------------------


@given(st.integers(2, 30).flatmap(lambda b: st.tuples(st.just(b), st.lists(
    st.integers(0, (1 << b) - 1), min_size=1, max_size=50))))
def test_gray_round_trip(case):
    bits, values = case
    binary = np.array(values, dtype=np.uint32)
    gray = op.gray_encode(binary)
    assert gray.dtype == np.uint32
    assert np.all(gray < (1 << bits))
    np.testing.assert_array_equal(op.gray_decode(gray), binary)
    # Neighbouring integers differ in exactly one Gray bit.
    step = op.gray_encode(binary[binary > 0]) ^ op.gray_encode(binary[binary > 0] - 1)
    assert all(bin(int(v)).count("1") == 1 for v in step)


@given(st.integers(2, 30), st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_decoded_coefficients_within_bounds(bits, n_coef, seed):
    rng = np.random.default_rng(seed)
    lower = rng.uniform(-5, 0, n_coef)
    upper = lower + rng.uniform(1e-6, 5, n_coef)
    G = op.random_population(rng, 64, n_coef, bits)
    G[0] = 0
    G[1] = op.gray_encode(np.full(n_coef, (1 << bits) - 1, dtype=np.uint32))
    C = op.decode_box(G, lower, upper, bits)
    assert C.dtype == np.float64 and C.shape == (64, n_coef)
    assert np.all(C >= lower) and np.all(C <= upper)
    np.testing.assert_array_equal(C[0], lower)
    # The top of the lattice is upper up to rounding of lower + k * step.
    assert np.all(upper - C[1] <= 8 * np.finfo(float).eps * np.maximum(-lower, np.abs(upper)))


@given(st.integers(2, 30), st.integers(1, 8), st.integers(1, 40),
       st.sampled_from(["two-point", "uniform"]), st.integers(0, 2**32 - 1))
def test_crossover_keeps_shape_dtype_and_genes(bits, n_coef, n_pairs, kind, seed):
    rng = np.random.default_rng(seed)
    pa = op.random_population(rng, n_pairs, n_coef, bits)
    pb = op.random_population(rng, n_pairs, n_coef, bits)
    make = op.two_point_masks if kind == "two-point" else op.uniform_masks
    mask = make(rng, n_pairs, n_coef, bits, 0.85)
    ca, cb = op.crossover(pa, pb, mask)
    for child in (ca, cb):
        assert child.shape == pa.shape and child.dtype == np.uint32
        assert np.all(child < (1 << bits))
    # Each gene comes from one parent, and the other child gets the other one.
    np.testing.assert_array_equal(ca ^ cb, pa ^ pb)
    np.testing.assert_array_equal(ca, (pa & ~mask) | (pb & mask))
    if kind == "two-point":
        # The exchanged genes form one contiguous segment of the chromosome.
        for row in mask:
            genes = "".join(format(int(w), f"0{bits}b") for w in row)
            assert re.fullmatch("0*1*0*", genes)


@given(st.integers(2, 30), st.integers(1, 8), st.integers(1, 300),
       st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_mutation_masks_touch_only_valid_bits(bits, n_coef, pop, rate, seed):
    rng = np.random.default_rng(seed)
    mask = op.mutation_masks(rng, (pop, n_coef), bits, rate)
    assert mask.shape == (pop, n_coef) and mask.dtype == np.uint32
    assert np.all(mask < (1 << bits))
    if rate == 0.0:
        assert not mask.any()


@pytest.mark.parametrize("rate", [1 / 120, 0.2])
def test_mutation_rate_is_per_gene(rate):
    rng = np.random.default_rng(1)
    mask = op.mutation_masks(rng, (4000, 6), 20, rate)
    flips = np.unpackbits(mask.view(np.uint8)).sum()
    expected = 4000 * 6 * 20 * rate
    assert abs(flips - expected) < 5 * np.sqrt(expected)


def test_tournament_prefers_fitter():
    rng = np.random.default_rng(0)
    f = np.arange(100, dtype=np.float64)
    for size in (1, 2, 5):
        winners = op.tournament(rng, f, 10_000, size)
        assert winners.shape == (10_000,) and winners.min() >= 0 and winners.max() < 100
    assert op.tournament(rng, f, 10_000, 5).mean() < op.tournament(rng, f, 10_000, 2).mean()


# --- objective and certificate ---------------------------------------------


def test_quadratic_form_matches_data():
    X, y = small_problem(5)
    obj = quadratic_form(X, y)
    C = np.random.default_rng(0).uniform(-1, 1, (50, 5))
    direct = ((C @ X.T - y) ** 2).mean(axis=1)
    np.testing.assert_allclose(obj(C), direct, rtol=1e-12)
    np.testing.assert_allclose(obj.expanded(C), direct, rtol=1e-9)
    np.testing.assert_allclose(obj.A, X.T @ X / 200)


def test_certificate_with_active_bound():
    X, y = small_problem(4)
    free, _ = certificate(X, y, -np.ones(4), np.ones(4))
    upper = np.ones(4)
    upper[1] = free[1] - 0.2 if free[1] > -0.7 else 1.0
    lower = -np.ones(4)
    lower[1] = -1.0 if free[1] > -0.7 else free[1] + 0.2
    coef, mse = certificate(X, y, lower, upper)
    assert coef[1] in (upper[1], lower[1])
    from scipy.optimize import lsq_linear

    ref = lsq_linear(X, y, bounds=(lower, upper), method="trf", tol=1e-14)
    assert mse <= quadratic_form(X, y)(ref.x[None, :])[0] * (1 + 1e-12)


def test_lattice_limit_is_on_the_lattice():
    X, y = thrust_like()
    obj = quadratic_form(X, y)
    cert, cert_mse = certificate(X, y, -np.ones(6), np.ones(6))
    coef, mse = lattice_limit(obj, -np.ones(6), np.ones(6), 20, cert)
    k = (coef + 1.0) / 2.0 * ((1 << 20) - 1)
    np.testing.assert_allclose(k, np.rint(k), atol=1e-6)
    assert mse >= cert_mse


# --- GA runs ----------------------------------------------------------------


@pytest.mark.parametrize("variant", ["paper", "improved"])
def test_history_non_increasing_with_elitism(variant):
    X, y = small_problem(4)
    s = GASettings(variant=variant, population=60, generations=200, runs=1, workers=1)
    result = fit_linear(X, y, -1.0, 1.0, s)
    assert result.history.shape == (200,)
    assert np.all(np.diff(result.history) <= 0.0)
    assert result.mse == pytest.approx(result.history[-1], rel=0, abs=0)


def test_same_seed_same_result_in_process_and_in_workers():
    X, y = small_problem(4)
    s = GASettings(variant="paper", population=50, generations=40, runs=3, seed=7, workers=1)
    a = fit_linear(X, y, -1.0, 1.0, s)
    b = fit_linear(X, y, -1.0, 1.0, s.replace(workers=2))
    np.testing.assert_array_equal(a.coef, b.coef)
    assert a.run_mse == b.run_mse and a.best_run == b.best_run
    np.testing.assert_array_equal(a.history, b.history)
    c = fit_linear(X, y, -1.0, 1.0, s.replace(seed=8))
    assert c.run_mse != a.run_mse
    assert len(set(a.run_mse)) == 3  # the runs themselves differ


def test_progress_is_called_sparingly():
    X, y = small_problem(3)
    calls = []
    s = GASettings(variant="paper", population=30, generations=500, runs=2, workers=1)
    fit_linear(X, y, -1.0, 1.0, s, progress=lambda *a: calls.append(a))
    done = [c for c in calls if c[3]]
    assert [c[0] for c in done] == [0, 1]
    assert len(calls) <= 2 * 21


@pytest.mark.parametrize("bounded", [False, True], ids=["interior", "at-bound"])
def test_paper_variant_close_to_certificate(bounded):
    X, y = small_problem(4)
    lower, upper = -np.ones(4), np.ones(4)
    if bounded:
        free, _ = certificate(X, y, lower, upper)
        upper[2] = free[2] - 0.1
    result = fit_linear(X, y, lower, upper, PAPER_SMALL)
    assert result.solver == "ga-paper"
    assert 0.0 <= result.gap < 0.1
    # The coefficients returned are the ones whose MSE is reported.
    assert quadratic_form(X, y)(result.coef[None])[0] == pytest.approx(result.mse, rel=1e-12)
    assert np.all(result.coef >= lower) and np.all(result.coef <= upper)
    if bounded:  # the set-up does make a bound active at the optimum
        cert = result.certificate_coef
        assert np.any((cert <= lower) | (cert >= upper))


@pytest.mark.parametrize("problem", ["thrust", "thrust-at-bound", "drag", "drag-at-bound"])
def test_improved_variant_reaches_certificate(problem):
    X, y = thrust_like() if problem.startswith("thrust") else drag_like()
    n = X.shape[1]
    lower, upper = -np.ones(n), np.ones(n)
    if problem == "thrust-at-bound":
        upper[3] = 0.8  # the M h coefficient is 0.93 in the paper
    if problem == "drag-at-bound":
        lower, upper = 0.2 * lower, 0.2 * upper  # cuts the coefficients of up to 0.3
    result = fit_linear(X, y, lower, upper, IMPROVED)
    assert result.solver == "ga-improved"
    assert quadratic_form(X, y)(result.coef[None])[0] == pytest.approx(result.mse, rel=1e-12)
    assert np.all(result.coef >= lower) and np.all(result.coef <= upper)
    assert result.gap <= 1e-6
    assert result.gap >= -1e-9
    if problem.endswith("at-bound"):
        active = np.flatnonzero((result.certificate_coef <= lower) |
                                (result.certificate_coef >= upper))
        assert active.size and set(active.tolist()) <= set(result.at_bound)
    assert result.lattice_gap is not None and result.lattice_gap >= 0.0


def test_lsq_solver_returns_certificate():
    X, y = small_problem(4)
    result = fit_linear(X, y, -1.0, 1.0, GASettings(solver="lsq"))
    assert result.solver == "lsq" and result.gap == 0.0
    np.testing.assert_array_equal(result.coef, result.certificate_coef)


class Rosenbrockish:
    """A picklable non-quadratic objective."""

    def __call__(self, C):
        return (C[:, 0] - 0.3) ** 2 + 10.0 * (C[:, 1] - C[:, 0] ** 2) ** 2


def test_minimize_general_objective_and_to_dict():
    s = GASettings(population=100, generations=300, runs=2, workers=1, mutation_rate=0.05)
    result = minimize(Rosenbrockish(), [-1.0, -1.0], [1.0, 1.0], s)
    assert result.certificate_mse is None and result.gap is None
    np.testing.assert_allclose(result.coef, [0.3, 0.09], atol=1e-3)
    d = result.to_dict(names=["x", "y"])
    import json

    json.dumps(d)
    assert set(d["coef"]) == {"x", "y"} and d["settings"]["population"] == 100


# --- settings ---------------------------------------------------------------


def test_from_mapping_accepts_profile_keys(tmp_path):
    s = GASettings.from_mapping({"population": 10, "crossover_rate": 1}, where="x.yaml")
    assert s.population == 10 and s.crossover_rate == 1.0
    assert isinstance(s.crossover_rate, float)
    assert GASettings.from_mapping(s.to_dict(), where="x") == s
    for name in ("fast", "paper", "paper-small"):
        load_profile(f"configs/ga/{name}.yaml")
    assert load_profile("configs/ga/paper.yaml").population == 20000


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({"popsize": 10}, "f.yaml: popsize: unknown key (valid: variant, "),
        ({"population": "many"}, "f.yaml: population: must be an integer, got 'many'"),
        ({"population": True}, "f.yaml: population: must be an integer, got True"),
        ({"population": 0}, "f.yaml: population: must be >= 2, got 0"),
        ({"crossover_rate": 1.5}, "f.yaml: crossover_rate: must be in [0, 1], got 1.5"),
        ({"variant": "fancy"}, "f.yaml: variant: must be one of paper, improved, got 'fancy'"),
        ({"bits": 32}, "f.yaml: bits: must be <= 30 (genes are packed in uint32 words), got 32"),
        ({"workers": 0}, "f.yaml: workers: must be >= 1, got 0"),
        ({"elites": 5, "population": 5}, "f.yaml: elites: must be < population (5), got 5"),
    ],
)
def test_from_mapping_errors(mapping, message):
    with pytest.raises(ConfigError) as info:
        GASettings.from_mapping(mapping, where="f.yaml")
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(message)


def test_from_mapping_collects_every_problem():
    with pytest.raises(ConfigError) as info:
        GASettings.from_mapping({"population": 0, "runs": -1, "x": 1}, where="f.yaml")
    assert len(info.value.problems) == 3


def test_load_profile_errors(tmp_path):
    with pytest.raises(InputError, match="GA profile not found"):
        load_profile(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("population: [1\n")
    with pytest.raises(InputError, match="not valid YAML"):
        load_profile(bad)
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("population: 1\n")
    with pytest.raises(ConfigError, match=r"wrong.yaml: population: must be >= 2, got 1"):
        load_profile(wrong)


@settings(max_examples=20, deadline=None)
@given(st.integers(2, 10), st.integers(0, 1000))
def test_improved_decoding_respects_bounds(n_coef, seed):
    from apm_cli.ga.engine import _Frame

    rng = np.random.default_rng(seed)
    lower, upper = -np.ones(n_coef), np.ones(n_coef)
    V = np.linalg.qr(rng.standard_normal((n_coef, n_coef)))[0]
    frame = _Frame(m=rng.uniform(-1, 1, n_coef), V=V, lam=np.exp(rng.normal(0, 3, n_coef)),
                   width=float(rng.uniform(0.01, 10)))
    G = op.random_population(rng, 100, n_coef, 20)
    C = frame.decode(G, lower, upper, 20)
    assert np.all(C >= lower) and np.all(C <= upper)
    # The centre is exactly representable (elitism survives re-encoding).
    centre = frame.encode(frame.m[None, :], 20)
    np.testing.assert_array_equal(frame.decode(centre, lower, upper, 20)[0],
                                  np.clip(frame.m, lower, upper))
