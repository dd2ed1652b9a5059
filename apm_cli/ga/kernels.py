"""Fused generation kernels of the paper variant: numpy, and numba when installed.

A generation is :func:`draw` (one block of raw 64-bit words from the run's bit
generator, split into a :class:`Draws`), ``breed`` (the next population from
those words, integer operations only), ``evaluate`` (decode and fitness; fused
for a :class:`~apm_cli.ga.objective.QuadraticObjective`, see
:func:`quadratic_numpy`) and :meth:`PaperKernel.generation` (the three and the
next elite, one compiled call with numba). ``breed`` and ``evaluate`` exist in
numpy and in :mod:`apm_cli.ga._numba_kernels`, with the same integer and IEEE
operations in the same order: the same bits either way (``APM_GA_KERNEL=numpy``
or ``numba`` forces one). How each random choice is derived from the raw words
(Lemire's rejection, numpy's crossing test, binomial flip counts with Floyd's
subsets, the spare block): docs/ga.md, "The paper variant's fused kernels".
"""

from __future__ import annotations

import functools
import math
import os
import sys
from typing import NamedTuple

import numpy as np

from apm_cli.errors import ConfigError, FitError
from apm_cli.ga import operators as op
from apm_cli.ga.objective import QuadraticObjective

BACKENDS = ("numpy", "numba")
ENV = "APM_GA_KERNEL"


@functools.cache
def _numba_module():
    try:
        from apm_cli.ga import _numba_kernels
    except ImportError:
        return None
    return _numba_kernels


def backend() -> str:
    """The kernel backend in use: ``$APM_GA_KERNEL``, else numba when importable."""
    wanted = os.environ.get(ENV, "").strip().lower()
    if wanted not in ("", "auto") + BACKENDS:
        raise ConfigError([f"{ENV}: must be one of auto, numpy, numba, got {wanted!r}"])
    if wanted == "numpy":
        return "numpy"
    if _numba_module() is not None:
        return "numba"
    if wanted == "numba":
        raise ConfigError([
            f"{ENV}: numba is not installed; pip install 'apm-cli[fast]' or set {ENV}=numpy"
        ])
    return "numpy"


class Draws(NamedTuple):
    """The raw 64-bit words of one generation (views of one ``random_raw`` block)."""

    pairs: np.ndarray  # (n_pairs, tournament_size + 2): entrant words, cut word, crossed word
    counts: np.ndarray  # (n_kids,): one word per child, its number of flipped genes
    positions: np.ndarray  # (m,): 32-bit half words (low first) for the flipped genes
    spare: np.ndarray  # (r,): replacements of rejected half words, in order


# Status of a breed: done, or which block of the draws ran short.
OK, SHORT_POSITIONS, SHORT_SPARE = 0, 1, 2

M32 = np.uint64(0xFFFFFFFF)
SPARE_WORDS = 32  # expected rejections per generation: well below one
POSITION_SIGMAS = 8.0  # positions block: mean flips + 8 standard deviations


def _pairs(pop, elites):
    return (pop - elites + 1) // 2


def draw(rng: np.random.Generator, pop: int, elites: int, tournament_size: int,
         position_words: int, spare_words: int = SPARE_WORDS) -> Draws:
    """One generation's words, in one call of the bit generator."""
    n_pairs, n_kids = _pairs(pop, elites), pop - elites
    width = tournament_size + 2
    raw = rng.bit_generator.random_raw(n_pairs * width + n_kids + position_words + spare_words)
    a = n_pairs * width
    b = a + n_kids
    c = b + position_words
    return Draws(raw[:a].reshape(n_pairs, width), raw[a:b], raw[b:c], raw[c:])


def extend(rng: np.random.Generator, d: Draws, status: int) -> Draws:
    """The draws with the block that ran short (``status``) doubled by further words."""
    if status == SHORT_POSITIONS:
        more = rng.bit_generator.random_raw(max(16, d.positions.size))
        return d._replace(positions=np.concatenate([d.positions, more]))
    if status == SHORT_SPARE:
        more = rng.bit_generator.random_raw(max(16, d.spare.size))
        return d._replace(spare=np.concatenate([d.spare, more]))
    raise ValueError(f"breed status {status} needs no extension")


def position_words(n_kids: int, length: int, rate: float) -> int:
    """Words of the positions block: two half words per flip, mean + 8 sd + 16 flips."""
    mean = n_kids * length * rate
    flips = mean + POSITION_SIGMAS * math.sqrt(mean * max(1.0 - rate, 0.0)) + 16
    return int(math.ceil(flips / 2.0))


def flip_count_thresholds(length: int, rate: float) -> np.ndarray:
    """Decreasing uint64 ``Q``: a child has at least c flips iff its word ``u <= Q[c-1]``.

    ``Q[c-1] = floor(2^64 P(X >= c)) - 1`` for X ~ binomial(length, rate);
    counts whose probability is below 2^-64 are left out.
    """
    if rate <= 0.0:
        return np.zeros(0, dtype=np.uint64)
    from scipy.special import bdtrc

    tail = np.minimum.accumulate(np.clip(bdtrc(np.arange(length), length, rate), 0.0, 1.0))
    out = []
    for p in tail:  # exact integers: 2^64 p is a float scaled by a power of two
        top = int(math.ldexp(float(p), 64))
        if top < 1:
            break
        out.append(top - 1)
    return np.array(out, dtype=np.uint64)


def crossed_threshold(rate: float) -> np.uint64:
    """``t`` with ``(word >> 11) < t`` iff numpy's ``random() < rate`` for that word."""
    return np.uint64(math.ceil(math.ldexp(min(max(rate, 0.0), 1.0), 53)))


# The two uint32 halves of a uint64 in a (..., 2) uint32 view of it.
LOW, HIGH = (0, 1) if sys.byteorder == "little" else (1, 0)


def _halves(words):
    """uint32 view (..., 2 * k) of uint64 words (..., k): low half, then high half, each."""
    pairs = words.view(np.uint32).reshape(*words.shape, 2)
    if LOW == 0:
        return pairs.reshape(*words.shape[:-1], 2 * words.shape[-1])
    return np.ascontiguousarray(pairs[..., ::-1]).reshape(*words.shape[:-1], -1)


def _bounded(u, r):
    """Lemire: ``floor(u r / 2^32)`` for uint32 ``u`` and uint32 ranges ``r`` (> 0).

    Returns the values (int64) and which of them are rejected.
    """
    m = np.multiply(u, r, dtype=np.uint64)
    low = m.astype(np.uint32)
    rejected = low < r
    if rejected.any():  # only then the exact threshold 2^32 mod r
        idx = np.flatnonzero(rejected)
        rr = np.broadcast_to(r, m.shape)[np.unravel_index(idx, m.shape)].astype(np.int64)
        rejected.reshape(-1)[idx] = low.reshape(-1)[idx] < ((1 << 32) - rr) % rr
    m >>= np.uint64(32)
    return m.view(np.int64), rejected


def _replacement(r: int, spare: np.ndarray, s: int):
    """A uniform integer in ``0 .. r-1`` from spare words ``s, s+1, ...``: (value, next s).

    Value None when the spare words ran out.
    """
    t = ((1 << 32) - r) % r
    while s < spare.size:
        m = (int(spare[s]) & 0xFFFFFFFF) * r
        s += 1
        if (m & 0xFFFFFFFF) >= t:
            return m >> 32, s
    return None, s


def _replace_rejected(values, rejected, ranges, spare, s):
    """``values`` (a copy) with the rejected ones (in flat order) replaced from the spare
    words from ``s`` on, and the next s; (None, s) when the spare words ran out."""
    values = np.array(values)
    flat_values = values.reshape(-1)
    flat_ranges = np.broadcast_to(ranges, values.shape).reshape(-1)
    for j in np.flatnonzero(rejected.reshape(-1)):
        value, s = _replacement(int(flat_ranges[j]), spare, s)
        if value is None:
            return None, s
        flat_values[j] = value
    return values, s


def flip_counts_numpy(words, Q):
    """Number of flipped genes of each child (int64) from its word: ``#{c: u <= Q[c-1]}``."""
    counts = np.zeros(words.shape[0], dtype=np.int64)
    head = min(3, Q.size)
    for c in range(head):  # Q is decreasing: count c+1 implies every count below
        counts += words <= Q[c]
    if Q.size > head:
        tail = np.flatnonzero(words <= Q[head])
        if tail.size:
            ascending = Q[head:][::-1]
            counts[tail] += Q.size - head - np.searchsorted(ascending, words[tail], side="left")
    return counts


class _Buffers:
    """Work arrays of the numpy backend, allocated once per shape and reused."""

    def __init__(self):
        self._arrays: dict[tuple, np.ndarray] = {}

    def get(self, name, shape, dtype):
        key = (name, shape, np.dtype(dtype).str)
        array = self._arrays.get(key)
        if array is None:
            array = self._arrays[key] = np.empty(shape, dtype=dtype)
        return array


def breed_numpy(G, f, keep, d: Draws, k: PaperKernel, out) -> int:
    """Next population into ``out``: elites ``G[keep]``, then the mutated children.

    Pair i draws its two parents by tournament (the first entrant with the
    lowest fitness wins; entrants of parent a from the low halves of its
    entrant words, of parent b from the high halves) and, when crossed,
    exchanges the genes between its two cut points; its first child goes to
    row ``e + i``, its second to row ``e + n_pairs + i`` while there is room.
    Then child j (row ``e + j``) gets its flipped genes.  Returns ``OK`` or
    which block of ``d`` ran short.
    """
    pop, n = G.shape
    e, T = keep.shape[0], k.tournament_size
    n_kids = pop - e
    n_pairs = d.pairs.shape[0]
    n_second = n_kids - n_pairs
    counts = flip_counts_numpy(d.counts, k.flip_thresholds)
    total = int(counts.sum())
    if total > 2 * d.positions.size:
        return SHORT_POSITIONS
    # Entrants (pair, t, a|b), then cuts (pair, 1|2): the order rejections are replaced in.
    halves = _halves(d.pairs[:, :T + 1])
    ranges = np.full(2 * T + 2, pop, dtype=np.uint32)
    ranges[2 * T:] = k.length - 1
    values, rejected = _bounded(halves, ranges)
    s = 0
    if rejected.any():
        values, s = _replace_rejected(values, rejected, ranges, d.spare, s)
        if values is None:
            return SHORT_SPARE
    winners = []  # parent a, then b: one 1-D column per entrant (long inner loops)
    for side in (0, 1):
        winner = values[:, side]
        best = f[winner]
        for t in range(1, T):
            other = values[:, 2 * t + side]
            fitness = f[other]
            better = fitness < best
            winner = np.where(better, other, winner)
            if t + 1 < T:
                best = np.where(better, fitness, best)
        winners.append(winner)
    cuts = values[:, 2 * T:] + 1
    crossed = (d.pairs[:, T + 1] >> np.uint64(11)) < k.crossed_threshold
    buffers = k._buffers
    shape = (n_pairs, n)
    pa = np.take(G, winners[0], axis=0, out=buffers.get("pa", shape, G.dtype))
    pb = np.take(G, winners[1], axis=0, out=buffers.get("pb", shape, G.dtype))
    mask = np.take(k.prefix, cuts[:, 0], axis=0, out=buffers.get("mask", shape, G.dtype))
    mask ^= np.take(k.prefix, cuts[:, 1], axis=0, out=buffers.get("swap", shape, G.dtype))
    mask &= np.where(crossed, np.uint32(0xFFFFFFFF), np.uint32(0))[:, None]
    swap = np.bitwise_xor(pa, pb, out=buffers.get("swap", shape, G.dtype))
    swap &= mask
    out[:e] = G[keep]
    np.bitwise_xor(pa, swap, out=out[e:e + n_pairs])
    np.bitwise_xor(pb[:n_second], swap[:n_second], out=out[e + n_pairs:])
    if total == 0:
        return OK
    # Flip q (0 .. total-1) is draw i of child j, in child order: Floyd's algorithm
    # picks from 0 .. L-c+i, and takes L-c+i itself when the pick is already taken.
    child = np.repeat(np.arange(n_kids), counts)
    starts = np.cumsum(counts)
    starts -= counts
    draw_i = np.arange(total)
    draw_i -= starts[child]
    top = counts[child]
    np.subtract(k.length + draw_i, top, out=top)  # j = L - c + i
    ranges = (top + 1).astype(np.uint32)
    picks, rejected = _bounded(_halves(d.positions)[:total], ranges)
    if rejected.any():
        picks, s = _replace_rejected(picks, rejected, ranges, d.spare, s)
        if picks is None:
            return SHORT_SPARE
    # Floyd changes a pick only in a child whose draws repeat a value (until then every
    # pick is its draw): find those children (a few per thousand), then run the
    # algorithm draw by draw for them alone.
    repeats = np.zeros(total, dtype=bool)
    for back in range(1, int(counts.max())):
        repeats[back:] |= (picks[back:] == picks[:-back]) & (draw_i[back:] >= back)
    if repeats.any():
        for j in np.unique(child[repeats]):
            first = int(starts[j])
            taken = set()
            for q in range(first, first + int(counts[j])):
                pick = int(picks[q])
                if pick in taken:
                    pick = picks[q] = top[q]
                taken.add(int(pick))
    genes = (child + e) * n
    genes += k.gene_word[picks]
    np.bitwise_xor.at(out.reshape(-1), genes, k.gene_mask[picks])
    return OK


def decode_numpy(G, lower, step, upper):
    """Paper decoding, as :func:`apm_cli.ga.operators.decode_box` (same bits)."""
    C = op.gray_decode(G).astype(np.float64)
    C *= step
    C += lower
    np.minimum(C, upper, out=C)
    return C


def quadratic_numpy(G, lower, step, upper, centre, RT, r_u, out,
                    buffers: _Buffers | None = None, triangular: bool = False):
    """MSE of each decoded row of ``G``, in a fixed order of operations.

    ``d = decode(g) - centre``; ``e_j = ((d_0 RT_0j + d_1 RT_1j) + ...)``;
    ``out = ((e_0^2 + e_1^2) + ...) + r_u``: the form of
    :class:`~apm_cli.ga.objective.QuadraticObjective`, summed left to right
    (no fused multiply-add) so that the compiled loop gives the same bits.
    With ``triangular`` (``RT[k, j] == 0`` for k < j, as for the QR factor of
    the objective) the sum for e_j starts at k = j: leaving out terms that are
    exactly zero changes no bit, and saves a third of the products at 6
    coefficients.  Computed on the transpose (one contiguous row per
    coefficient, every numpy call over the whole population) in reused buffers.
    """
    buffers = buffers if buffers is not None else _Buffers()
    m, n = G.shape
    words = buffers.get("words", (n, m), np.uint32)
    shifted = buffers.get("shifted", (n, m), np.uint32)
    np.copyto(words, G.T)
    for shift in (1, 2, 4, 8, 16):  # Gray -> binary, as operators.gray_decode
        np.right_shift(words, shift, out=shifted)
        words ^= shifted
    Dt = buffers.get("d", (n, m), np.float64)
    np.copyto(Dt, words)
    Dt *= step[:, None]
    Dt += lower[:, None]
    np.minimum(Dt, upper[:, None], out=Dt)
    Dt -= centre[:, None]
    E = buffers.get("e", (n, m), np.float64)
    tmp = buffers.get("tmp", (n, m), np.float64)
    if triangular:  # e_j's first term d_j RT_jj for every j at once, then k = j+1 ..
        np.multiply(np.diagonal(RT)[:, None], Dt, out=E)
        for k in range(1, n):
            E[:k] += np.multiply(RT[k, :k, None], Dt[k], out=tmp[:k])
    else:
        np.multiply(RT[0][:, None], Dt[0], out=E)
        for k in range(1, n):
            E += np.multiply(RT[k][:, None], Dt[k], out=tmp)
    np.multiply(E, E, out=tmp)
    np.copyto(out, tmp[0])
    for j in range(1, n):
        out += tmp[j]
    out += r_u
    return out


class PaperKernel:
    """The paper variant's generation for one problem, on one backend."""

    def __init__(self, objective, lower, upper, bits: int, pop: int, elites: int,
                 tournament_size: int, crossover_rate: float, mutation_rate: float,
                 backend: str | None = None):
        self.objective = objective
        self.lower = np.ascontiguousarray(lower, dtype=np.float64)
        self.upper = np.ascontiguousarray(upper, dtype=np.float64)
        self.n = self.lower.shape[0]
        self.bits, self.pop, self.elites = bits, pop, elites
        self.length = self.n * bits
        if not 2 <= self.length < 2**32 or pop >= 2**32:
            raise FitError(f"paper GA kernels need 2 .. 2^32-1 genes per chromosome and a "
                           f"population below 2^32, got {self.length} and {pop}")
        self.tournament_size = tournament_size
        self.crossover_rate, self.mutation_rate = crossover_rate, mutation_rate
        self.step = (self.upper - self.lower) / ((1 << bits) - 1)
        self.prefix = op.prefix_masks(self.n, bits)
        genes = np.arange(self.length)
        self.gene_word = genes // bits  # gene p: bit bits-1-p%bits of word p//bits
        self.gene_mask = np.left_shift(np.uint32(1), (bits - 1 - genes % bits).astype(np.uint32))
        self.flip_thresholds = flip_count_thresholds(self.length, mutation_rate)
        self.crossed_threshold = crossed_threshold(crossover_rate)
        self.position_words = position_words(pop - elites, self.length, mutation_rate)
        self.spare_words = SPARE_WORDS
        self.backend = backend if backend is not None else globals()["backend"]()
        # Exactly the class (a subclass may score differently): its form is fused below.
        self.quadratic = type(objective) is QuadraticObjective
        if self.quadratic:
            self.centre = np.ascontiguousarray(objective.unconstrained, dtype=np.float64)
            self.RT = np.ascontiguousarray(objective.R.T, dtype=np.float64)
            self.r_u = float(objective.r_u)
            self.triangular = bool(np.all(np.triu(self.RT, 1) == 0.0))
        self._nb = _numba_module() if self.backend == "numba" else None
        self._buffers = _Buffers()
        self._flips = np.empty(max(pop - elites, 0), dtype=np.int64)  # numba work arrays
        self._picks = np.empty(0, dtype=np.int64)
        self._used = np.zeros(2, dtype=np.int64)

    def draw(self, rng) -> Draws:
        return draw(rng, self.pop, self.elites, self.tournament_size, self.position_words,
                    self.spare_words)

    def _picks_for(self, d: Draws):
        """The numba kernels' pick buffer: a slot per possible flip, plus four."""
        if self._picks.size < 2 * d.positions.size + 4:
            self._picks = np.empty(2 * d.positions.size + 4, dtype=np.int64)
        return self._picks

    def breed(self, G, f, keep, d: Draws, out) -> int:
        """Next population into ``out`` (see :func:`breed_numpy`); ``OK`` or the short block."""
        if self._nb is not None:
            return self._nb.breed(G, f, keep, *d, self.flip_thresholds, self.crossed_threshold,
                                  self.prefix, self.gene_word, self.gene_mask, out, self._flips,
                                  self._picks_for(d), self._used)
        return breed_numpy(G, f, keep, d, self, out)

    def decode(self, G):
        if self._nb is not None:
            C = np.empty(G.shape, dtype=np.float64)
            self._nb.decode(G, self.lower, self.step, self.upper, C)
            return C
        return decode_numpy(G, self.lower, self.step, self.upper)

    def evaluate(self, G, out):
        """Fitness of every row of ``G`` into ``out`` (float64)."""
        if not self.quadratic:
            f = self.objective(self.decode(G))
            if not isinstance(f, np.ndarray) or f.shape != out.shape or f.dtype != np.float64:
                raise FitError(
                    f"objective must map (population, n_coef) to a float64 (population,) "
                    f"array, got {getattr(f, 'dtype', type(f))} {np.shape(f)}"
                )
            out[...] = f
        elif self._nb is not None:
            self._nb.quadratic(G, 0, self.lower, self.step, self.upper, self.centre, self.RT,
                               self.triangular, self.r_u, out)
        else:
            quadratic_numpy(G, self.lower, self.step, self.upper, self.centre, self.RT,
                            self.r_u, out, self._buffers, self.triangular)
        return out

    def generation(self, rng, G, f, keep, out, f_out) -> int:
        """One generation from ``G, f`` into ``out, f_out``; the index of the best of ``f_out``.

        The first minimum, as ``np.argmin``.  A block of the draws that runs
        short is extended (:func:`extend`) and the generation bred again.
        """
        d = self.draw(rng)
        e = keep.shape[0]
        while True:
            if self._nb is not None and self.quadratic:
                status, best = self._nb.generation(
                    G, f, keep, *d, self.flip_thresholds, self.crossed_threshold, self.prefix,
                    self.gene_word, self.gene_mask, out, self._flips, self._picks_for(d),
                    self._used,
                    self.lower, self.step, self.upper, self.centre, self.RT, self.triangular,
                    self.r_u, f_out)
            else:
                status = self.breed(G, f, keep, d, out)
                if status == OK:
                    f_out[:e] = f[keep]
                    self.evaluate(out[e:], f_out[e:])
                    best = int(np.argmin(f_out))
            if status == OK:
                return best
            d = extend(rng, d, status)
