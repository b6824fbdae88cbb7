"""MorphVAE's selection distribution, schedules and design similarity (paper Sec. 3.3, Alg. 2).

* continuous natural selection: ``p_i = exp(tau s_i) / sum_k exp(tau s_k)`` inside a task's pool,
  where the score ``s`` is the raw fitness (the paper's ``raw`` selection) or a scale-free score
  of it (``standardised``, ``rank``: see :func:`selection_scores`);
* batch per task per update: ``n_t = min(floor(0.5 |pool|), 50)``;
* updates per generation: ``m_t = int(50 + 200 t / (T - 1))``, t = 0 .. T - 1;
* exploration quota of generation t: ``ceil(P * 0.5 * (T - 1 - t) / (T - 1))``;
* similarity of two designs: the fraction of cells holding the same material.

Generations beyond the planned ``T`` (a budget larger than T x P) keep the final values, and a
run planned with ``T = 1`` is at its final values from the start (``m = 250``, no exploration).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from scipy import special, stats

RAW, STANDARDISED, RANK = "raw", "standardised", "rank"
SELECTIONS = (RAW, STANDARDISED, RANK)
"""What the selection softmax is taken over: the raw fitness (the paper's rule), the fitness
standardised over the task's pool, or the normal scores of its ranks (see :func:`selection_scores`)."""
REFERENCE_SPREAD = 1.75
"""Standard deviation of fitness under the paper preset (``ppo:preset=paper``) over the
protocol-fidelity study's reference designs, the median over the robot tasks measured so far:
Carrier-v0 2.14, Catcher-v0 1.75 and Climber-v0 0.06, 12 designs each, 2026-12-15
(``python scripts/calibrate_selection.py``; docs/fidelity.md, "Selection pressure and fitness
scale"). The scale-free selections multiply their unit-variance scores by it, so that ``tau``
keeps the paper's meaning: on a pool whose fitness has this spread they select as the paper's
``softmax(tau x raw fitness)`` does."""


def selection_scores(fitness: np.ndarray, selection: str, spread: float = REFERENCE_SPREAD) -> np.ndarray:
    """The scores the selection softmax is taken over, for the finite entries of ``fitness``.

    * ``raw``: the fitness itself (the paper, ``MorphVAE.py`` line 360).
    * ``standardised``: ``(f - mean) / sd`` over the pool, times ``spread`` (0 for every design
      when the pool's fitness is constant).
    * ``rank``: the normal scores ``Phi^-1((r - 1/2) / K)`` of the designs' ranks ``r`` (ties
      share their mean rank), times ``spread``. Unlike ``standardised`` it is also blind to
      outliers (a Carrier-v0 package that falls off the world scores about -600).

    Both scale-free scores keep the order of the designs, and equal the raw fitness up to a
    shift when the pool's fitness is normal with standard deviation ``spread``.

    Args:
        fitness: ``(K,)`` finite fitness of a task's pool, K >= 1.
        selection: one of :data:`SELECTIONS`.
        spread: the standard deviation the scale-free scores are given (> 0).

    Returns:
        ``(K,)`` float64 scores.
    """
    values = np.asarray(fitness, dtype=np.float64).reshape(-1)
    if selection == RAW:
        return values
    if selection == STANDARDISED:
        deviation = values.std()
        if deviation == 0 or not math.isfinite(deviation):
            return np.zeros(values.size)
        return (values - values.mean()) / deviation * spread
    if selection == RANK:
        quantiles = (stats.rankdata(values, method="average") - 0.5) / values.size
        return special.ndtri(quantiles) * spread
    raise ValueError(f"unknown selection {selection!r}; choose one of {', '.join(SELECTIONS)}")


def selection_probabilities(
    fitness: np.ndarray, tau: float, selection: str = RAW, spread: float = REFERENCE_SPREAD
) -> np.ndarray:
    """The softmax ``exp(tau s_i) / sum_k exp(tau s_k)`` of the pool's scores, computed stably.

    ``s`` is :func:`selection_scores` of the finite fitness values (the raw fitness by default).

    The maximum is subtracted before exponentiating, so fitness of any magnitude or sign gives
    finite probabilities. Non-finite entries are handled explicitly: NaN and -inf get
    probability 0, +inf entries share all the mass; if no entry is usable the distribution is
    uniform.

    Args:
        fitness: ``(K,)`` raw fitness of a task's pool, K >= 1.
        tau: selection temperature (>= 0; 0 gives the uniform distribution).
        selection: one of :data:`SELECTIONS`.
        spread: the scale-free scores' standard deviation (see :func:`selection_scores`).

    Returns:
        ``(K,)`` float64 probabilities summing to 1.
    """
    values = np.asarray(fitness, dtype=np.float64).reshape(-1)
    if values.size == 0:
        raise ValueError("selection over an empty pool")
    if tau < 0 or not math.isfinite(tau):
        raise ValueError(f"selection temperature tau must be finite and >= 0, got {tau}")
    positive_infinite = np.isposinf(values)
    if positive_infinite.any():
        return positive_infinite / positive_infinite.sum()
    finite = np.isfinite(values)
    if not finite.any():
        return np.full(values.size, 1.0 / values.size)
    scores = np.full(values.size, -np.inf)
    scores[finite] = selection_scores(values[finite], selection, spread)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow gives -inf, i.e. weight 0
        shifted = np.where(finite, scores - scores[finite].max(), -np.inf)
        weights = np.exp(tau * shifted) if tau > 0 else finite.astype(np.float64)
    weights = np.where(finite, weights, 0.0)
    return weights / weights.sum()


def progress(generation: int, generations: int) -> Fraction:
    """Position ``t / (T - 1)`` of a generation in the planned run, clamped to [0, 1] (1 when T = 1)."""
    if generations < 1 or generation < 0:
        raise ValueError(f"need generations >= 1 and generation >= 0, got {generations}, {generation}")
    if generations == 1 or generation >= generations - 1:
        return Fraction(1)
    return Fraction(generation, generations - 1)


def updates_per_generation(generation: int, generations: int, first: int = 50, last: int = 250) -> int:
    """``m_t = int(first + (last - first) t / (T - 1))``: gradient steps after generation t."""
    return int(first + (last - first) * progress(generation, generations))


def batch_size(pool_size: int, fraction: float = 0.5, cap: int = 50) -> int:
    """``n_t = min(floor(fraction |pool|), cap)``: designs drawn per task per update."""
    return min(math.floor(Fraction(repr(fraction)) * pool_size), cap)


def exploration_quota(generation: int, generations: int, population: int, first_share: float = 0.5) -> int:
    """``ceil(P * first_share * (T - 1 - t) / (T - 1))``: exploration samples wanted in generation t."""
    share = Fraction(repr(first_share)) * (1 - progress(generation, generations))
    return math.ceil(population * share)


def max_similarity(samples: np.ndarray, pool: np.ndarray) -> np.ndarray:
    """For each sample, its largest similarity to any pooled design (0 when the pool is empty).

    Args:
        samples: ``(n, rows, cols)`` designs.
        pool: ``(K, rows, cols)`` designs.

    Returns:
        ``(n,)`` fractions of equal cells in [0, 1].
    """
    samples = np.asarray(samples)
    pool = np.asarray(pool)
    if len(pool) == 0 or len(samples) == 0:
        return np.zeros(len(samples))
    samples = samples.reshape(len(samples), -1)
    pool = pool.reshape(len(pool), -1)
    if samples.shape[1] != pool.shape[1]:
        raise ValueError(f"samples have {samples.shape[1]} cells but the pool has {pool.shape[1]}")
    equal = (samples[:, None, :] == pool[None, :, :]).mean(axis=2)
    return equal.max(axis=1)
