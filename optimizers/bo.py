"""Bayesian optimisation as Evolution Gym's examples/bo runs it with GPyOpt, written on numpy, scipy
and scikit-learn.

Evolution Gym (examples/bo/run.py, lines 116-140) declares the 25 cells as one categorical
variable each (GPyOpt one-hot encodes them: 125 inputs), with the constraint "connected and has
an actuator"; it fits GPyOpt's default ``GPModel``, uses expected improvement and a
``ThompsonBatch`` of ``pop_size`` (25) designs per iteration with de-duplication, after a random
initial design of 25: 40 generations of 25 for a budget of 1000. Each generation here:

1. **Model** (GPyOpt models/gpmodel.py, core/bo.py): the costs (negated fitnesses) are
   standardised (mean 0, standard deviation 1); a GP with a Matern 5/2 kernel (one length scale,
   no ARD) and Gaussian noise (initial variance 0.01, bounded to [1e-9, 1e6]) is fitted by
   maximum marginal likelihood with ``restarts`` optimisations, the first from the previous
   generation's values (GPyOpt keeps its model and calls ``set_XY``).
2. **Anchors** (GPyOpt optimization/anchor_points_generator.py, ThompsonSamplingAnchorPointsGenerator):
   ``anchors`` (25 000) random designs, each cell uniform over the 5 materials, resampled until
   the constraint holds (experiment_design/random_design.py); repeats and designs evaluated
   before are dropped; each is scored by one draw from its posterior predictive
   ``N(mean, sd)`` of the cost, and the 5 x ``population`` lowest are kept, best first
   (core/evaluators/base.py: ``num_anchor = 5 * batch_size``).
3. **Batch** (core/evaluators/batch_thompson.py and base.py ``compute_batch``;
   optimization/optimizer.py ``apply_optimizer``): from each anchor in turn, L-BFGS-B (at most
   1000 iterations) minimises the negative expected improvement (jitter 0.01, the incumbent the
   lowest posterior mean at an evaluated design) over the relaxed one-hot box [0, 1]^125; the
   optimum is rounded (each cell to its largest entry). If the rounded design was evaluated
   before, the anchor is taken instead; if the result is already in the batch, the anchor is
   tried; otherwise nothing is added. The batch ends at ``population`` designs.

As in GPyOpt, the rounded optimum is not checked against the constraint: it may be an invalid
design, which the harness records with the task's penalty fitness (charged, as Evolution Gym
charges it: run.py's ``eval_genome_cost`` returns cost 10), and which enters the model at
that fitness. The last generation is cut to the budget.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import fmin_l_bfgs_b
from scipy.special import erfc
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel, Matern, WhiteKernel
from threadpoolctl import threadpool_limits

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DESIGN_DTYPE, MATERIALS, DesignSpace
from morphbench.optimizers._archive import DesignArchive, one_hot
from morphbench.params import Param

SEED_RANGE = 2**31 - 1
"""Random states handed to scikit-learn are drawn from [0, SEED_RANGE)."""
KERNEL_BOUNDS = (1e-6, 1e6)
"""Bounds of the kernel variance and length scale (GPy leaves them positive and unbounded)."""
NOISE_INIT = 0.01
"""GPyOpt's initial noise variance: 0.01 x the variance of the standardised costs."""
NOISE_BOUNDS = (1e-9, 1e6)
"""GPyOpt's bounds of the noise variance (models/gpmodel.py, line 76)."""
JITTER = 0.01
"""GPyOpt's expected-improvement jitter (acquisitions/EI.py)."""
MIN_SD = 1e-10
"""Predictive standard deviations are floored here, as GPyOpt's ``get_quantiles`` does."""
MIN_VARIANCE = 1e-10
"""Predictive variances are floored here, as GPyOpt's ``GPModel._predict`` does."""
LBFGS_ITERATIONS = 1000
"""GPyOpt's ``OptLbfgs`` iteration limit."""
ANCHORS_PER_DESIGN = 5
"""GPyOpt's ``num_anchor = 5 * batch_size``."""
INITIAL_ROUNDS = 100
"""Rounds of random designs drawn for a random design of new designs before settling for fewer."""
BLAS_THREADS = 1
"""BLAS threads while fitting and scoring: one is faster for these sizes on shared cores (and
makes the arithmetic independent of the machine's core count)."""
_SQRT5 = np.sqrt(5.0)


def valid_mask(designs: np.ndarray) -> np.ndarray:
    """Evolution Gym's constraint for a batch ``(n, rows, cols)``: 4-connected non-empty cells, an actuator.

    The same rule as :meth:`DesignSpace.validate` for designs of material ids, vectorised over
    the batch (a flood fill from each design's first non-empty cell).
    """
    solid = designs != MATERIALS[0]
    has_actuator = np.isin(designs, MATERIALS[3:]).reshape(len(designs), -1).any(axis=1)
    flat = solid.reshape(len(designs), -1)
    start = np.argmax(flat, axis=1)
    reached = np.zeros_like(flat)
    reached[np.arange(len(designs)), start] = flat[np.arange(len(designs)), start]
    reached = reached.reshape(solid.shape)
    while True:
        grown = reached.copy()
        grown[:, 1:, :] |= reached[:, :-1, :]
        grown[:, :-1, :] |= reached[:, 1:, :]
        grown[:, :, 1:] |= reached[:, :, :-1]
        grown[:, :, :-1] |= reached[:, :, 1:]
        grown &= solid
        if (grown == reached).all():
            break
        reached = grown
    connected = (reached == solid).reshape(len(designs), -1).all(axis=1)
    return connected & has_actuator & flat.any(axis=1)


class MaternGP:
    """The posterior of a fitted GP (Matern 5/2 + noise) and its gradients at relaxed one-hot inputs.

    Args:
        fitted: a scikit-learn regressor fitted with kernel ``C * Matern(nu=2.5) + White``.
    """

    def __init__(self, fitted: GaussianProcessRegressor) -> None:
        kernel = fitted.kernel_
        self.variance = float(kernel.k1.k1.constant_value)
        self.length = float(kernel.k1.k2.length_scale)
        self.noise = float(kernel.k2.noise_level)
        self.X = fitted.X_train_
        self.alpha = fitted.alpha_
        self.L = fitted.L_
        self.fmin = float((self._cross(self.X) @ self.alpha).min())
        """GPyOpt's incumbent: the lowest posterior mean at an evaluated design."""

    def _cross(self, x: np.ndarray) -> np.ndarray:
        distance = np.sqrt(np.maximum(_squared_distances(x, self.X), 0.0)) / self.length
        return self.variance * (1.0 + _SQRT5 * distance + 5.0 / 3.0 * distance**2) * np.exp(-_SQRT5 * distance)

    def predict(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior predictive mean and standard deviation (noise included, as GPyOpt's) at ``x`` ``(m, d)``."""
        cross = self._cross(x)
        solved = solve_triangular(self.L, cross.T, lower=True)
        variance = self.variance + self.noise - np.einsum("ij,ij->j", solved, solved)
        return cross @ self.alpha, np.sqrt(np.maximum(variance, MIN_VARIANCE))

    def negative_ei(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """GPyOpt's negative expected improvement of the cost at one relaxed input ``(d,)``, and its gradient."""
        x = x[None, :]
        difference = x - self.X
        distance = np.sqrt(np.maximum((difference**2).sum(axis=1), 0.0)) / self.length
        decay = np.exp(-_SQRT5 * distance)
        cross = self.variance * (1.0 + _SQRT5 * distance + 5.0 / 3.0 * distance**2) * decay
        d_cross = (-5.0 / (3.0 * self.length**2) * self.variance * (1.0 + _SQRT5 * distance) * decay)[:, None] * difference
        mean = float(cross @ self.alpha)
        weights = cho_solve((self.L, True), cross)
        variance = max(self.variance + self.noise - float(cross @ weights), MIN_VARIANCE)
        sd = max(np.sqrt(variance), MIN_SD)
        d_mean = self.alpha @ d_cross
        d_sd = (-2.0 * weights @ d_cross) / (2.0 * sd)
        u = (self.fmin - mean - JITTER) / sd
        pdf = np.exp(-0.5 * u**2) / np.sqrt(2.0 * np.pi)
        cdf = 0.5 * erfc(-u / np.sqrt(2.0))
        ei = sd * (u * cdf + pdf)
        return -ei, -(d_sd * pdf - cdf * d_mean)


def _squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a**2).sum(axis=1)[:, None] + (b**2).sum(axis=1)[None, :] - 2.0 * a @ b.T


def round_one_hot(x: np.ndarray, cells: int) -> np.ndarray:
    """GPyOpt's rounding of a relaxed one-hot input: each cell to the material of its largest entry."""
    return np.argmax(x.reshape(cells, len(MATERIALS)), axis=1).astype(DESIGN_DTYPE)


class BayesianOptimization(Optimizer):
    """GPyOpt's BO as Evolution Gym runs it: one-hot GP (Matern 5/2), EI, Thompson batches of 25."""

    name: ClassVar[str] = "bo"
    parameters: ClassVar[dict[str, Param]] = {
        "population": Param(25, "designs per generation: the random initial design, then each Thompson batch", low=1),
        "anchors": Param(25_000, "random valid designs scored by Thompson sampling per generation (GPyOpt's 25 000)", low=1),
        "restarts": Param(5, "optimisations of the GP's marginal likelihood per fit (GPyOpt's optimize_restarts)", low=1),
        "budget": Param(1000, "evaluations per task (the harness sets the run's budget); the last generation is cut to it", low=1),
    }

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.archive = DesignArchive(space, self.rng)
        self.kernel: Kernel = ConstantKernel(1.0, KERNEL_BOUNDS) * Matern(1.0, KERNEL_BOUNDS, nu=2.5) + WhiteKernel(
            NOISE_INIT, NOISE_BOUNDS
        )
        self.generation = 0
        self.regressor: GaussianProcessRegressor | None = None
        """The last fitted scikit-learn regressor (its hyperparameters start the next fit)."""

    def random_designs(self, count: int) -> np.ndarray:
        """``count`` random designs, each cell uniform over the materials, resampled until valid (GPyOpt's random design)."""
        found: list[np.ndarray] = []
        while len(found) < count:
            batch = self.rng.integers(0, len(MATERIALS), size=(count, *self.space.shape)).astype(DESIGN_DTYPE)
            found.extend(batch[valid_mask(batch)])
        return np.asarray(found[:count], dtype=DESIGN_DTYPE).reshape(count, *self.space.shape)

    def ask(self) -> list[Candidate]:
        """The random initial design in generation 0, then one Thompson batch per generation."""
        size = min(self.params["population"], max(1, self.params["budget"] - len(self.archive)))
        with threadpool_limits(limits=BLAS_THREADS):
            designs = self._initial(size) if self.generation == 0 else self._batch(size)
        if not designs:
            designs = [self.archive.fresh_random()]
        for design in designs:
            self.archive.mark_proposed(design)
        return [Candidate(self.task, design) for design in designs]

    def tell(self, results: list[Result]) -> None:
        """Record the results; the model is refitted at the next ask."""
        for result in results:
            self.archive.record(result)
        self.generation += 1

    def _initial(self, size: int) -> list[np.ndarray]:
        chosen: dict[str, np.ndarray] = {}
        for _ in range(INITIAL_ROUNDS):
            for design in self.random_designs(size):
                code = self.space.encode(design)
                if self.archive.is_new(design) and len(chosen) < size:
                    chosen.setdefault(code, design)
            if len(chosen) == size:
                break
        return list(chosen.values())

    def _fit(self) -> MaternGP | None:
        """Fit the GP on every told design's standardised cost; ``None`` before any result."""
        entries = list(self.archive.results.values())
        if not entries:
            return None
        features = one_hot(np.stack([e.design for e in entries]))
        costs = -np.array([e.fitness for e in entries])
        spread = costs.std()
        targets = (costs - costs.mean()) / (spread if spread > 0 else 1.0)
        regressor = GaussianProcessRegressor(
            self.kernel, normalize_y=False, n_restarts_optimizer=self.params["restarts"] - 1,
            random_state=int(self.rng.integers(SEED_RANGE)),
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            regressor.fit(features, targets)
        self.kernel = regressor.kernel_
        self.regressor = regressor
        return MaternGP(regressor)

    def _anchors(self, model: MaternGP, count: int) -> np.ndarray:
        """The ``count`` lowest Thompson draws among new random valid designs, lowest first."""
        designs = self.random_designs(self.params["anchors"])
        codes = [self.space.encode(d) for d in designs]
        first: dict[str, int] = {}
        for position, code in enumerate(codes):
            if code not in self.archive.proposed.codes:
                first.setdefault(code, position)
        if not first:
            return designs[:0]
        unique = designs[sorted(first.values())]
        mean, sd = model.predict(one_hot(unique))
        scores = self.rng.normal(mean, sd)
        return unique[np.argsort(scores, kind="stable")[:count]]

    def _batch(self, size: int) -> list[np.ndarray]:
        model = self._fit()
        if model is None:
            return self._initial(size)
        anchors = self._anchors(model, ANCHORS_PER_DESIGN * self.params["population"])
        bounds = [(0.0, 1.0)] * (self.space.n_cells * len(MATERIALS))
        batch: dict[str, np.ndarray] = {}
        for anchor in anchors:
            start = one_hot(anchor[None])[0]
            relaxed, _, info = fmin_l_bfgs_b(model.negative_ei, start, bounds=bounds, maxiter=LBFGS_ITERATIONS)
            if info["task"] == b"ABNORMAL_TERMINATION_IN_LNSRCH":
                relaxed = start
            optimum = round_one_hot(relaxed, self.space.n_cells).reshape(self.space.shape)
            if not self.archive.is_new(optimum):
                optimum = anchor
            for choice in (optimum, anchor):
                code = self.space.encode(choice)
                if code not in batch:
                    batch[code] = choice
                    break
            if len(batch) == size:
                break
        return list(batch.values())
