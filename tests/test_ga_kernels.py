"""The paper variant's fused kernels: semantics of each step, and numpy == numba bit for bit."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from apm_cli.errors import ConfigError, FitError
from apm_cli.ga import GASettings, fit_linear, kernels, minimize, quadratic_form
from apm_cli.ga import operators as op
from apm_cli.ga.problems import drag_like, thrust_like

HAVE_NUMBA = importlib.util.find_spec("numba") is not None
_numba_marks = [pytest.mark.numba,
                pytest.mark.skipif(not HAVE_NUMBA, reason="needs the fast extra (numba)")]
BACKENDS = ["numpy", pytest.param("numba", marks=_numba_marks)]


def needs_numba(test):
    """Marked ``numba`` (so in the slow tier, which installs the extra) and skipped without it."""
    for mark in _numba_marks:
        test = mark(test)
    return test


def kernel(problem="thrust", pop=301, elites=1, size=2, rate=None, backend="numpy", bits=20,
           lower=None, upper=None):
    X, y = thrust_like() if problem == "thrust" else drag_like()
    n = X.shape[1]
    lower = -np.ones(n) if lower is None else lower
    upper = np.ones(n) if upper is None else upper
    rate = 1.0 / (n * bits) if rate is None else rate
    return kernels.PaperKernel(quadratic_form(X, y), lower, upper, bits, pop, elites, size,
                               0.85, rate, backend=backend)


def generation(k, seed=0):
    """A random population, its fitness, the elites and one generation's draws."""
    rng = np.random.Generator(np.random.PCG64DXSM(seed))
    G = op.random_population(rng, k.pop, k.n, k.bits)
    f = k.evaluate(G, np.empty(k.pop))
    keep = np.argsort(f, kind="stable")[: k.elites]
    return G, f, keep, k.draw(rng)


NO_FLIPS = np.iinfo(np.uint64).max  # a count word above every threshold: no flipped gene


# --- the documented derivation, written out one draw at a time in plain Python ---------


class Short(Exception):
    pass


def lemire(u, r, spare, s):
    """Uniform in 0 .. r-1 from the 32-bit u; rejected half words replaced from spare[s:]."""
    while True:
        m = u * r
        if m % 2**32 >= (2**32 - r) % r:
            return m >> 32, s
        if s >= len(spare):
            raise Short
        u, s = int(spare[s]) % 2**32, s + 1


def reference_breed(k, G, f, keep, d):
    """The next population as docs/ga.md (the fused kernels) describes it, pair by pair, child
    by child."""
    pop, n = G.shape
    e, T, L, bits = len(keep), k.tournament_size, k.length, k.bits
    n_pairs, n_kids = d.pairs.shape[0], pop - len(keep)
    spare, s = [int(w) for w in d.spare], 0
    out = np.empty_like(G)
    out[:e] = G[keep]

    def chromosome(row):
        return int("".join(format(int(w), f"0{bits}b") for w in row), 2)

    def words(x):
        return [(x >> (bits * (n - 1 - i))) & ((1 << bits) - 1) for i in range(n)]

    for i in range(n_pairs):
        winners = [None, None]
        for t in range(T):
            word = int(d.pairs[i, t])
            for side, u in enumerate((word % 2**32, word >> 32)):
                entrant, s = lemire(u, pop, spare, s)
                if winners[side] is None or f[entrant] < f[winners[side]]:
                    winners[side] = entrant
        word = int(d.pairs[i, T])
        c1, s = lemire(word % 2**32, L - 1, spare, s)
        c2, s = lemire(word >> 32, L - 1, spare, s)
        lo, hi = sorted((c1 + 1, c2 + 1))
        crossed = (int(d.pairs[i, T + 1]) >> 11) / 2**53 < k.crossover_rate
        a, b = chromosome(G[winners[0]]), chromosome(G[winners[1]])
        mask = sum(1 << (L - 1 - p) for p in range(lo, hi)) if crossed else 0
        swap = (a ^ b) & mask
        out[e + i] = words(a ^ swap)
        if i < n_kids - n_pairs:
            out[e + n_pairs + i] = words(b ^ swap)
    tail = [float(p) for p in scipy_tail(L, k.mutation_rate)]
    q = 0
    for j in range(n_kids):
        u = int(d.counts[j])
        count = sum(1 for p in tail if u < int(np.ldexp(p, 64)))  # u <= floor(2^64 P) - 1
        picked = []
        for i in range(count):
            word = int(d.positions[q // 2])
            half = word % 2**32 if q % 2 == 0 else word >> 32
            q += 1
            top = L - count + i
            t, s = lemire(half, top + 1, spare, s)
            picked.append(top if t in picked else t)
        x = chromosome(out[e + j]) ^ sum(1 << (L - 1 - p) for p in picked)
        out[e + j] = words(x)
    return out


def scipy_tail(L, rate):
    from scipy.special import bdtrc

    return np.minimum.accumulate(bdtrc(np.arange(L), L, rate))


def breed(k, G, f, keep, d):
    out = np.empty_like(G)
    assert k.breed(G, f, keep, d, out) == kernels.OK
    return out


# --- semantics of each step (numpy and numba) -------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("pop", "elites", "size", "rate"),
                         [(301, 1, 2, None), (300, 0, 3, 0.02), (40, 3, 1, 0.2), (64, 2, 2, 1.0)])
def test_breed_is_the_documented_derivation(backend, pop, elites, size, rate):
    k = kernel(pop=pop, elites=elites, size=size, rate=rate, backend=backend)
    G, f, keep, d = generation(k, seed=pop)
    np.testing.assert_array_equal(breed(k, G, f, keep, d), reference_breed(k, G, f, keep, d))


@pytest.mark.parametrize("backend", BACKENDS)
def test_rejected_half_words_are_replaced_from_the_spare_words_in_order(backend):
    # A half word 0 is rejected for every range that is not a power of two
    # (0 * r = 0 < 2^32 mod r): entrants, cut points and flipped genes alike.
    k = kernel(pop=301, backend=backend, rate=0.05)
    G, f, keep, d = generation(k, seed=8)
    pairs, positions = d.pairs.copy(), d.positions.copy()
    pairs[3, 0] &= np.uint64(0xFFFFFFFF00000000)  # parent a's first entrant of pair 3
    pairs[7, 1] = 0  # both second entrants of pair 7
    pairs[9, k.tournament_size] &= np.uint64(0xFFFFFFFF)  # pair 9's second cut point
    positions[0] = 0  # the first two flipped genes of the generation
    d = d._replace(pairs=pairs, positions=positions)
    np.testing.assert_array_equal(breed(k, G, f, keep, d), reference_breed(k, G, f, keep, d))
    # Five rejections (and any among the replacements): more than three spare words needed.
    out = np.empty_like(G)
    assert k.breed(G, f, keep, d._replace(spare=d.spare[:3]), out) == kernels.SHORT_SPARE


@pytest.mark.parametrize("backend", BACKENDS)
def test_short_blocks_are_extended_from_the_generator(backend):
    k = kernel(pop=301, backend=backend, rate=0.05)
    G, f, keep, d = generation(k, seed=4)
    out = np.empty_like(G)
    assert k.breed(G, f, keep, d._replace(positions=d.positions[:10]), out) == (
        kernels.SHORT_POSITIONS)
    # A rejection with no spare word is reported as such.
    pairs = d.pairs.copy()
    pairs[0, 0] = 0  # a rejection, with no spare word
    assert k.breed(G, f, keep, d._replace(pairs=pairs, spare=d.spare[:0]), out) == (
        kernels.SHORT_SPARE)
    # A generation whose blocks are too small still completes: extended, bred again, and
    # the result is the derivation from the extended blocks.
    k.position_words, k.spare_words = 10, 0
    rng = np.random.Generator(np.random.PCG64DXSM(1))
    f_out = np.empty(k.pop)
    best = k.generation(rng, G, f, keep, out, f_out)
    assert best == int(np.argmin(f_out)) and f_out[0] == f[keep[0]]
    rng = np.random.Generator(np.random.PCG64DXSM(1))
    d, extensions = k.draw(rng), 0
    while (status := k.breed(G, f, keep, d, np.empty_like(G))) != kernels.OK:
        d, extensions = kernels.extend(rng, d, status), extensions + 1
    assert extensions >= 5 and d.positions.size > 10 * 2**4
    np.testing.assert_array_equal(out, reference_breed(k, G, f, keep, d))


def test_lemire_matches_integer_arithmetic():
    rng = np.random.default_rng(0)
    u = rng.integers(0, 2**32, 20_000, dtype=np.uint64).astype(np.uint32)
    u[:4] = (0, 1, 2**32 - 1, 2**31)
    for r in (1, 2, 3, 119, 20_000, 2**31 + 1, 3 * 2**30, 2**32 - 1):
        values, rejected = kernels._bounded(u, np.uint32(r))
        t = (2**32 - r) % r
        m = u.astype(object) * r
        np.testing.assert_array_equal(values, (m >> 32).astype(np.int64))
        np.testing.assert_array_equal(rejected, np.array([x % 2**32 < t for x in m]))


def test_crossed_threshold_is_numpys_random_below_rate():
    rng = np.random.default_rng(3)
    words = rng.bit_generator.random_raw(50_000)
    for rate in (0.85, 0.5, 1.0, 0.0, 1 / 3):
        mine = (words >> np.uint64(11)) < kernels.crossed_threshold(rate)
        numpys = (words >> np.uint64(11)) * 2.0**-53 < rate
        np.testing.assert_array_equal(mine, numpys)


def test_flip_count_thresholds_are_the_binomial_tail():
    L, rate = 120, 1 / 120
    Q = kernels.flip_count_thresholds(L, rate)
    tail = scipy_tail(L, rate)
    assert np.all(np.diff(Q.astype(object)) <= 0) and 15 < Q.size < L
    for c in range(1, Q.size + 1):
        assert int(Q[c - 1]) + 1 == int(np.ldexp(tail[c - 1], 64))
    assert kernels.flip_count_thresholds(L, 0.0).size == 0
    assert kernels.flip_count_thresholds(4, 1.0).tolist() == [2**64 - 1] * 4  # every gene flips


@pytest.mark.parametrize("rate", [1 / 120, 1 / 2000, 0.2])
def test_mutation_flips_each_gene_with_the_rate(rate):
    # Every child gene flipped independently with probability rate: count per generation
    # Binomial(total, rate), every chromosome position alike, counts per child binomial.
    k = kernel(pop=2001, rate=rate)
    rng = np.random.Generator(np.random.PCG64DXSM(11))
    G = op.random_population(rng, k.pop, k.n, k.bits)
    f = k.evaluate(G, np.empty(k.pop))
    keep = np.array([0])
    L, kids = k.length, k.pop - 1
    hits, per_generation, per_child = np.zeros(L), [], []
    for _ in range(20):
        d = k.draw(rng)
        flipped = breed(k, G, f, keep, d) ^ breed(k, G, f, keep, d._replace(
            counts=np.full_like(d.counts, NO_FLIPS)))
        assert not flipped[0].any()  # the elite is never mutated
        bits = np.unpackbits(flipped[1:].astype(">u4").view(np.uint8)).reshape(kids, k.n, 32)
        bits = bits[:, :, 32 - k.bits:].reshape(kids, L)  # the top 12 bits never set
        per_generation.append(int(bits.sum()))
        per_child.append(bits.sum(axis=1))
        hits += bits.sum(axis=0)
    total = kids * L
    expected = total * rate
    assert abs(np.mean(per_generation) - expected) < 5 * np.sqrt(expected * (1 - rate) / 20)
    assert np.std(per_generation) == pytest.approx(np.sqrt(expected * (1 - rate)), rel=0.5)
    per_child = np.concatenate(per_child)
    assert per_child.var() == pytest.approx(L * rate * (1 - rate), rel=0.1)
    mean = hits.mean()
    chi2 = float(((hits - mean) ** 2 / mean).sum())
    assert chi2 < (L - 1) + 6 * np.sqrt(2 * (L - 1))


def test_tournament_entrants_cuts_and_crossings_are_uniform():
    k = kernel(pop=1000, rate=0.0)
    rng = np.random.Generator(np.random.PCG64DXSM(2))
    G = op.random_population(rng, k.pop, k.n, k.bits)
    keep = np.array([0])
    # With every fitness equal the first entrant wins: parent a is the low half of the
    # first entrant word, so the winners' distribution is the entrants'.
    f = np.zeros(k.pop)
    counts, cut_counts, crossed = np.zeros(k.pop), np.zeros(k.length + 1), []
    index = {row.tobytes(): i for i, row in enumerate(G)}
    assert len(index) == k.pop
    n_pairs = (k.pop - 1 + 1) // 2
    for _ in range(50):
        d = k.draw(rng)
        plain = d._replace(pairs=d.pairs.copy())
        plain.pairs[:, k.tournament_size + 1] = NO_FLIPS  # no pair crossed: children = parents
        out = breed(k, G, f, keep, plain)
        for row in out[1:n_pairs + 1]:
            counts[index[row.tobytes()]] += 1
        values, _ = kernels._bounded(kernels._halves(d.pairs[:, k.tournament_size:][:, :1]),
                                     np.uint32(k.length - 1))
        cut_counts += np.bincount(values.reshape(-1) + 1, minlength=k.length + 1)
        crossed.append(np.mean((d.pairs[:, -1] >> np.uint64(11)) < k.crossed_threshold))
    n = 50 * n_pairs
    chi2 = float(((counts - n / k.pop) ** 2 / (n / k.pop)).sum())
    assert chi2 < (k.pop - 1) + 6 * np.sqrt(2 * (k.pop - 1))
    assert cut_counts[0] == 0 and cut_counts[k.length] == 0  # cuts in 1 .. L-1
    cuts = cut_counts[1:k.length]
    chi2 = float(((cuts - cuts.mean()) ** 2 / cuts.mean()).sum())
    assert chi2 < (k.length - 2) + 6 * np.sqrt(2 * (k.length - 2))
    assert np.mean(crossed) == pytest.approx(0.85, abs=5 * np.sqrt(0.85 * 0.15 / n))


def test_geometric_gaps_are_numpys_geometric():
    # The general loop's mutation (operators.mutation_positions).
    for rate in (1 / 120, 1 / 300, 0.049, 1e-12, 2.2e-311):
        gaps = op._gaps(np.random.default_rng(5), rate, 50_000, 10**7)
        numpys = np.random.default_rng(5).geometric(rate, 50_000)
        # Gaps beyond the genes (10**7) are capped to one past them.
        np.testing.assert_array_equal(gaps, np.where(numpys > 10**7, 10**7 + 1, numpys))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("problem", ["thrust", "drag"])
def test_fused_fitness_is_the_quadratic_objective(backend, problem):
    k = kernel(problem, pop=500, backend=backend)
    G = op.random_population(np.random.default_rng(1), 500, k.n, k.bits)
    C = op.decode_box(G, k.lower, k.upper, k.bits)
    np.testing.assert_array_equal(k.decode(G), C)
    f = k.evaluate(G, np.empty(500))
    # Same value as the BLAS form up to summation order, never more than rounding.
    np.testing.assert_allclose(f, k.objective(C), rtol=1e-11, atol=0)


# --- numpy and numba: the same bits ------------------------------------------------


@needs_numba
@pytest.mark.parametrize("problem", ["thrust", "drag"])
@pytest.mark.parametrize(("pop", "elites", "size", "rate"),
                         [(2001, 1, 2, None), (64, 0, 3, 0.2), (99, 4, 1, 0.01)])
def test_backends_bit_identical_per_step(problem, pop, elites, size, rate):
    # Bounds off the unit box and a negative lower, so decode is not trivially exact.
    n = 6 if problem == "thrust" else 15
    lower = np.linspace(-2.0, -0.1, n)
    upper = lower + np.linspace(0.3, 3.0, n)
    a = kernel(problem, pop, elites, size, rate, "numpy", lower=lower, upper=upper)
    b = kernel(problem, pop, elites, size, rate, "numba", lower=lower, upper=upper)
    G, f, keep, d = generation(a, seed=pop)
    fa, fb = a.evaluate(G, np.empty(pop)), b.evaluate(G, np.empty(pop))
    assert fa.tobytes() == fb.tobytes()
    assert a.decode(G).tobytes() == b.decode(G).tobytes()
    oa, ob = np.empty_like(G), np.empty_like(G)
    assert a.breed(G, f, keep, d, oa) == b.breed(G, f, keep, d, ob) == kernels.OK
    np.testing.assert_array_equal(oa, ob)
    # A whole generation, also with blocks too small (extended from the generator).
    for budgets in ((a.position_words, a.spare_words), (3, 0)):
        outs = []
        for k in (a, b):
            k.position_words, k.spare_words = budgets
            rng = np.random.Generator(np.random.PCG64DXSM(7))
            out, f_out = np.empty_like(G), np.empty(pop)
            best = k.generation(rng, G, f, keep, out, f_out)
            outs.append((out.tobytes(), f_out.tobytes(), best, rng.bit_generator.random_raw()))
        assert outs[0] == outs[1]


@needs_numba
@pytest.mark.parametrize("problem", ["thrust", "drag"])
def test_backends_bit_identical_whole_fit(problem, monkeypatch):
    X, y = thrust_like() if problem == "thrust" else drag_like()
    s = GASettings(variant="paper", population=400, generations=150, runs=2, workers=1,
                   elites=2, seed=3)
    results = {}
    for backend in ("numpy", "numba"):
        monkeypatch.setenv(kernels.ENV, backend)
        assert kernels.backend() == backend
        r = fit_linear(X, y, -1.0, 1.0, s)
        results[backend] = (r.coef.tobytes(), r.history.tobytes(), r.run_mse)
    assert results["numpy"] == results["numba"]


def test_paper_results_identical_for_one_and_two_workers():
    X, y = drag_like()
    s = GASettings(variant="paper", population=500, generations=60, runs=3, seed=5, workers=1)
    a = fit_linear(X, y, -1.0, 1.0, s)
    b = fit_linear(X, y, -1.0, 1.0, s.replace(workers=2))
    assert a.coef.tobytes() == b.coef.tobytes() and a.history.tobytes() == b.history.tobytes()
    assert a.run_mse == b.run_mse and a.best_run == b.best_run


# --- the engine around the kernels ----------------------------------------------------


class Sphere:
    """A picklable non-quadratic objective (the kernel decodes, the objective scores)."""

    def __call__(self, C):
        return np.sum((C - 0.25) ** 2, axis=1) + np.abs(C[:, 0] - 0.25)


@pytest.mark.parametrize("backend", BACKENDS)
def test_paper_variant_on_a_general_objective(backend, monkeypatch):
    monkeypatch.setenv(kernels.ENV, backend)
    s = GASettings(variant="paper", population=200, generations=200, runs=1, workers=1)
    result = minimize(Sphere(), [-1.0] * 3, [1.0] * 3, s)
    np.testing.assert_allclose(result.coef, 0.25, atol=0.02)
    assert result.mse == pytest.approx(Sphere()(result.coef[None])[0], rel=0, abs=0)
    assert np.all(np.diff(result.history) <= 0.0)


def test_paper_variant_rejects_a_bad_objective():
    s = GASettings(variant="paper", population=20, generations=2, runs=1, workers=1)
    with pytest.raises(FitError, match="float64 \\(population,\\) array"):
        minimize(lambda C: C[:, :1], [-1.0], [1.0], s)


def test_backend_setting_is_checked(monkeypatch):
    monkeypatch.setenv(kernels.ENV, "cuda")
    with pytest.raises(ConfigError, match="APM_GA_KERNEL: must be one of auto, numpy, numba"):
        kernels.backend()
    monkeypatch.setenv(kernels.ENV, "numpy")
    assert kernels.backend() == "numpy"
    monkeypatch.setenv(kernels.ENV, "")
    assert kernels.backend() == ("numba" if HAVE_NUMBA else "numpy")
