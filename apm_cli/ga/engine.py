"""The GA of section 4.1 of the paper, an improved variant, and the best-of-runs driver.

Paper variant: Gray-coded words on the box, tournament selection, two-point
crossover, bit-flip mutation, elitism, best of ``runs`` (on the fused kernels of
:mod:`apm_cli.ga.kernels` with two-point crossover). Improved variant: the same
operators on an adaptive encoding, a frame ``c = clip(m + B z, lower, upper)``
re-learnt every ``refresh`` generations from the elite (dynamic parameter
encoding with a rotated window; no gradient or least-squares step). Run r draws
only from ``SeedSequence(seed).spawn(runs)[r]``: the same bits on any executor.
How and why, at length: docs/ga.md, "How the two variants search".
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from apm_cli.errors import ApmError, FitError
from apm_cli.ga import executors, kernels, memory
from apm_cli.ga import operators as op
from apm_cli.ga.objective import certificate, check_bounds, lattice_limit, quadratic_form
from apm_cli.ga.settings import GASettings, worker_count

Progress = Callable[[int, int, float, bool], None]

# Calls of ``progress`` per run while running (plus one with done=True).
PROGRESS_CALLS = 20


@dataclass
class GAResult:
    """Outcome of a fit: best coefficients, per-run MSE, and the certificate."""

    coef: np.ndarray
    mse: float
    run_mse: list[float]
    best_run: int
    history: np.ndarray
    settings: dict
    solver: str
    certificate_coef: np.ndarray | None
    certificate_mse: float | None
    gap: float | None
    at_bound: list[int]
    wall_time_s: float
    lattice_mse: float | None = None
    lattice_gap: float | None = None
    generations_run: list[int] = field(default_factory=list)

    def to_dict(self, names: list[str] | None = None) -> dict[str, Any]:
        """JSON-able form; coefficients keyed by ``names`` when given."""

        def coefs(values):
            if values is None:
                return None
            values = [float(v) for v in values]
            return dict(zip(names, values, strict=True)) if names is not None else values

        def num(value):
            return None if value is None else float(value)

        return {
            "solver": self.solver,
            "coef": coefs(self.coef),
            "mse": float(self.mse),
            "certificate_coef": coefs(self.certificate_coef),
            "certificate_mse": num(self.certificate_mse),
            "gap": num(self.gap),
            "lattice_mse": num(self.lattice_mse),
            "lattice_gap": num(self.lattice_gap),
            "at_bound": [names[i] for i in self.at_bound] if names is not None else self.at_bound,
            "run_mse": [float(v) for v in self.run_mse],
            "best_run": int(self.best_run),
            "generations_run": [int(g) for g in self.generations_run],
            "history": [float(v) for v in self.history],
            "settings": dict(self.settings),
            "wall_time_s": float(self.wall_time_s),
        }


@dataclass
class _Frame:
    """Encoding frame of the improved variant: ``c = clip(m + B z, lower, upper)``.

    ``B = V diag(width * sqrt(lam))`` where ``V diag(lam) V^T`` is the learnt
    shape matrix (geometric mean of ``lam`` is 1) and ``width`` the window's
    half-width in that metric.
    """

    m: np.ndarray
    V: np.ndarray
    lam: np.ndarray
    width: float

    @classmethod
    def box(cls, lower, upper):
        """The paper's encoding window: the box itself."""
        half = (upper - lower) / 2.0
        gm = float(np.exp(np.mean(np.log(half))))
        return cls(m=lower + half, V=np.eye(half.size), lam=(half / gm) ** 2, width=gm)

    @property
    def B(self):
        return self.V * (self.width * np.sqrt(self.lam))

    @property
    def scale(self) -> float:
        """Largest half-width of the window along its axes."""
        return self.width * float(np.sqrt(self.lam.max()))

    def decode(self, G, lower, upper, bits):
        half = float(1 << (bits - 1))
        z = (op.gray_decode(G).astype(np.float64) - half) / half
        return np.clip(self.m + z @ self.B.T, lower, upper)

    def encode(self, C, bits):
        half = float(1 << (bits - 1))
        z = ((C - self.m) @ self.V) / (self.width * np.sqrt(self.lam))
        k = np.clip(np.rint(z * half + half), 0, (1 << bits) - 1)
        return op.gray_encode(k.astype(np.uint32))


def _learn_frame(C, f, s: GASettings, previous: _Frame) -> _Frame:
    """Re-learn the frame from the best ``learn_fraction`` of the population.

    The elite set's deviations from the best individual are whitened with the
    previous shape, ``u = diag(lam)^-1/2 V^T (c - best)``; their rms ``r`` sets
    the new half-width (``window_sigmas * r`` in the shape metric), and their
    normalised second moment updates the shape with learning rate
    ``learn_rate``, ``S <- S^1/2 ((1 - a) I + a E[u u^T] / r^2) S^1/2``, as in
    the rank-mu covariance update of covariance-matrix adaptation.  A shape
    accumulated over re-encodings can represent the 1e6-1e12 elongations of
    an ill-conditioned quadratic that one elite sample cannot.
    """
    n = C.shape[1]
    n_learn = max(2, math.ceil(s.learn_fraction * C.shape[0]))
    order = np.argsort(f, kind="stable")
    best = C[order[0]]
    root = np.sqrt(previous.lam)
    u = ((C[order[1:n_learn]] - best) @ previous.V) / (previous.width * root)
    r2 = float(np.mean(u * u))
    if not r2 > 0.0:  # the elite set has collapsed onto the best: stop shrinking here
        return _Frame(m=best.copy(), V=previous.V, lam=previous.lam, width=0.0)
    moment = (u.T @ u) / (u.shape[0] * r2)
    # Rank-one term: the best individual's move since the last re-encoding.
    move = ((best - previous.m) @ previous.V) / (previous.width * root)
    move2 = float(move @ move)
    if move2 > 0.0:
        moment = moment + np.outer(move, move) / min(move2, max(r2, 1e-300) * 4.0 * n) * n / 4.0
        moment = moment * (n / np.trace(moment))
    a = s.learn_rate
    M = (1.0 - a) * np.eye(n) + a * moment
    lam, W = np.linalg.eigh((root[:, None] * M) * root[None, :])
    lam = np.maximum(lam, lam.max() * 1e-16)
    lam = lam / np.exp(np.mean(np.log(lam)))
    width = s.window_sigmas * previous.width * np.sqrt(r2)
    return _Frame(m=best.copy(), V=previous.V @ W, lam=lam, width=width)


class _Watch:
    """After each generation: the progress report and the stall rule (``stall_generations``)."""

    def __init__(self, s: GASettings, run: int, progress: Progress | None):
        self.s, self.run, self.progress = s, run, progress
        self.every = max(1, s.generations // PROGRESS_CALLS)
        self.stall, self.best = 0, math.inf

    def stop(self, g: int, best) -> bool:
        """Report generation ``g``'s ``best``; True when the stall rule ends the run there."""
        if self.progress is not None and (g + 1) % self.every == 0 and g + 1 < self.s.generations:
            self.progress(self.run, g + 1, float(best), False)
        if not self.s.stall_generations:
            return False
        self.stall = self.stall + 1 if best >= self.best else 0
        self.best = min(self.best, best)
        return self.stall >= self.s.stall_generations


def _run(objective, lower, upper, s: GASettings, seed: np.random.SeedSequence,
         run: int, progress: Progress | None = None):
    """One GA run; returns (coef, mse, history, generations actually run)."""
    if s.variant == "paper" and s.crossover == "two-point":
        return _run_paper(objective, lower, upper, s, seed, run, progress)
    rng = np.random.default_rng(seed)
    n = lower.shape[0]
    bits, pop, gens = s.bits, s.population, s.generations
    rate = s.mutation_rate if s.mutation_rate is not None else 1.0 / (n * bits)
    n_kids = pop - s.elites
    n_pairs = (n_kids + 1) // 2
    masks = op.two_point_masks if s.crossover == "two-point" else op.uniform_masks
    improved = s.variant == "improved"
    if improved:
        frame = _Frame.box(lower, upper)

        def decode(G):
            return frame.decode(G, lower, upper, bits)
    else:

        def decode(G):
            return op.decode_box(G, lower, upper, bits)

    G = op.random_population(rng, pop, n, bits)
    C = decode(G)
    f = objective(C)
    _check_fitness(f, pop)
    history = np.empty(gens)
    watch = _Watch(s, run, progress)
    done = gens
    e = s.elites
    for g in range(gens):
        if improved and g > 0 and g % s.refresh == 0:
            frame = _learn_frame(C, f, s, frame)
            if frame.scale <= s.min_scale * float((upper - lower).max()):
                done = g
                break
            G = frame.encode(C, bits)
            C = decode(G)
            f = objective(C)
        if e == 1:
            keep = np.array([np.argmin(f)])
        else:
            keep = np.argsort(f, kind="stable")[:e]
        parents = op.tournament(rng, f, 2 * n_pairs, s.tournament_size)
        pa, pb = op.crossover(G[parents[:n_pairs]], G[parents[n_pairs:]],
                              masks(rng, n_pairs, n, bits, s.crossover_rate))
        G_next = np.empty_like(G)
        G_next[:e] = G[keep]
        G_next[e:e + n_pairs] = pa
        G_next[e + n_pairs:] = pb[: n_kids - n_pairs]
        kids = G_next[e:]
        kids ^= op.mutation_masks(rng, kids.shape, bits, rate)
        C_kids = decode(kids)
        f_next = np.empty(pop)
        f_next[:e] = f[keep]
        f_next[e:] = objective(C_kids)
        if improved:  # the paper variant decodes its final population once, below
            C_next = np.empty_like(C_kids, shape=(pop, n))
            C_next[:e] = C[keep]
            C_next[e:] = C_kids
            C = C_next
        G, f = G_next, f_next
        history[g] = f.min()
        if watch.stop(g, history[g]):
            done = g + 1
            break
    if not improved:
        C = decode(G)
    history[done:] = history[done - 1]
    best = int(np.argmin(f))
    return C[best].copy(), float(f[best]), history, done


def _run_paper(objective, lower, upper, s: GASettings, seed: np.random.SeedSequence,
               run: int, progress: Progress | None = None):
    """One run of the paper variant on the fused kernels of :mod:`apm_cli.ga.kernels`.

    The operators of the general loop of :func:`_run` (same semantics), with
    the children bred into a second buffer that is swapped with the first
    each generation, decode and fitness fused for a quadratic objective, and
    every random choice of a generation derived from one block of raw words
    of a PCG64DXSM generator seeded by the run's ``SeedSequence`` (see
    :mod:`apm_cli.ga.kernels`): a different random stream from the general
    loop's, as deterministic.  The fused fitness sums in a fixed order, so its
    last bits can differ from the BLAS product of
    :class:`~apm_cli.ga.objective.QuadraticObjective`; the numpy and numba
    backends give the same bits.
    """
    rng = np.random.Generator(np.random.PCG64DXSM(seed))
    n = lower.shape[0]
    bits, pop, gens, e = s.bits, s.population, s.generations, s.elites
    rate = s.mutation_rate if s.mutation_rate is not None else 1.0 / (n * bits)
    kernel = kernels.PaperKernel(objective, lower, upper, bits, pop, e, s.tournament_size,
                                 s.crossover_rate, rate)
    G = op.random_population(rng, pop, n, bits)
    f = kernel.evaluate(G, np.empty(pop))
    best = int(np.argmin(f))
    G_next, f_next = np.empty_like(G), np.empty_like(f)
    keep = np.empty(e, dtype=np.int64)
    history = np.empty(gens)
    watch = _Watch(s, run, progress)
    done = gens
    for g in range(gens):
        if e == 1:
            keep[0] = best
        elif e > 1:
            keep[:] = np.argsort(f, kind="stable")[:e]
        best = kernel.generation(rng, G, f, keep, G_next, f_next)
        G, G_next, f, f_next = G_next, G, f_next, f
        history[g] = f[best]
        if watch.stop(g, history[g]):
            done = g + 1
            break
    history[done:] = history[done - 1]
    return kernel.decode(G[best:best + 1])[0], float(f[best]), history, done


def _check_fitness(f, pop):
    if f.shape != (pop,) or f.dtype != np.float64:
        raise FitError(
            f"objective must map (population, n_coef) to a float64 (population,) array, "
            f"got {f.dtype} {f.shape}"
        )


def _run_job(args):
    """Module-level entry point of one run in a worker process or Dask task (picklable).

    ``args`` is ``(objective, lower, upper, settings, seed, run)``: the seed is
    the run's own ``SeedSequence`` child, so the run needs nothing else.
    """
    objective, lower, upper, settings, seed, run = args
    return run, _run(objective, lower, upper, settings, seed, run)


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _best_of_runs(objective, lower, upper, s: GASettings, progress: Progress | None):
    memory.check(s, len(lower))  # before any population is allocated
    seeds = np.random.SeedSequence(s.seed).spawn(s.runs)
    workers = min(worker_count(s.workers), s.runs)
    results: dict[int, tuple] = {}
    if s.executor == "local" and workers <= 1:
        for r in range(s.runs):
            results[r] = _run(objective, lower, upper, s, seeds[r], r, progress)
            if progress is not None:
                progress(r, results[r][3], results[r][1], True)
    else:
        jobs = [(objective, lower, upper, s, seeds[r], r) for r in range(s.runs)]
        results = executors.run_jobs(_run_job, jobs, s, _mp_context(), progress)
    missing = [r for r in range(s.runs) if r not in results]
    if missing:  # never a best-of over the runs that happened to come back
        raise ApmError(
            f"executor {s.executor}: {len(missing)} of {s.runs} GA runs lost "
            f"(runs {missing[:10]}); no best-of is taken over the rest"
        )
    run_mse = [results[r][1] for r in range(s.runs)]
    best_run = int(np.argmin(run_mse))  # first minimum: ties go to the lowest run index
    coef, mse, history, _ = results[best_run]
    return coef, mse, run_mse, best_run, history, [results[r][3] for r in range(s.runs)]


def _at_bound(coef, lower, upper, bits) -> list[int]:
    step = (upper - lower) / ((1 << bits) - 1)
    return np.flatnonzero((coef - lower <= step) | (upper - coef <= step)).tolist()


def minimize(objective, lower, upper, settings: GASettings,
             progress: Progress | None = None) -> GAResult:
    """Minimise a vectorised objective ``f(C (pop, n)) -> (pop,)`` with the GA.

    ``objective`` must be picklable (a module-level function or object) when
    ``settings.workers`` allows several processes or ``settings.executor`` is
    ``"dask"`` (it is then sent to the workers with each run).  The
    certificate fields of the result are None.
    """
    if settings.solver != "ga":
        raise FitError(f"solver {settings.solver!r} needs a linear model; use fit_linear")
    lower, upper = check_bounds(lower, upper)
    start = time.perf_counter()
    coef, mse, run_mse, best_run, history, gens = _best_of_runs(
        objective, lower, upper, settings, progress)
    return GAResult(
        coef=coef, mse=mse, run_mse=run_mse, best_run=best_run, history=history,
        settings=settings.to_dict(), solver=settings.solver_name, certificate_coef=None,
        certificate_mse=None, gap=None, at_bound=_at_bound(coef, lower, upper, settings.bits),
        wall_time_s=time.perf_counter() - start, generations_run=gens,
    )


def fit_linear(X, y, lower, upper, settings: GASettings,
               progress: Progress | None = None) -> GAResult:
    """Fit ``y ~ X c`` within bounds: GA on the quadratic form, or the certificate.

    Always computes the bound-constrained least-squares certificate, the gap
    ``(mse - certificate_mse) / certificate_mse`` and the paper lattice's own
    limit (``lattice_mse``, ``lattice_gap``; see :func:`lattice_limit`).
    With ``settings.solver == "lsq"`` the certificate is the result.
    """
    start = time.perf_counter()
    objective = quadratic_form(X, y)
    lower, upper = check_bounds(lower, upper, objective.n_coef)
    cert_coef, cert_mse = certificate(X, y, lower, upper, objective)
    _, lat_mse = lattice_limit(objective, lower, upper, settings.bits, cert_coef)
    if settings.solver == "lsq":
        coef, mse, run_mse, best_run = cert_coef.copy(), cert_mse, [cert_mse], 0
        history, gens = np.array([cert_mse]), [0]
    else:
        coef, mse, run_mse, best_run, history, gens = _best_of_runs(
            objective, lower, upper, settings, progress)
    return GAResult(
        coef=coef, mse=mse, run_mse=run_mse, best_run=best_run, history=history,
        settings=settings.to_dict(), solver=settings.solver_name,
        certificate_coef=cert_coef, certificate_mse=cert_mse,
        gap=_gap(mse, cert_mse), at_bound=_at_bound(coef, lower, upper, settings.bits),
        wall_time_s=time.perf_counter() - start, lattice_mse=lat_mse,
        lattice_gap=_gap(lat_mse, cert_mse), generations_run=gens,
    )


def _gap(mse: float, reference: float) -> float:
    if reference > 0.0:
        return (mse - reference) / reference
    return 0.0 if mse <= reference else math.inf
