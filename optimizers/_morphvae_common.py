"""Pieces shared by the generative optimizers (MorphVAE and roboGAN).

* :class:`TaskRecords`: per task, every design told back (so only new designs are proposed)
  and the pool of valid evaluated designs with their raw fitness.
* :func:`collect_new_designs`: the bounded query loop that keeps the valid, new, unique
  samples of a generative model and falls back to random valid designs.
* :func:`init_linear`: PyTorch's default ``nn.Linear`` initialisation drawn from an explicit
  ``torch.Generator`` instead of the global RNG, or a normal one of weights and biases.
* :func:`one_hot_designs`: designs ``(n, rows, cols)`` to the flat one-hot model input.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

from morphbench.api import Result
from morphbench.design import DESIGN_DTYPE, MATERIALS, DesignSet, DesignSpace

N_MATERIALS = len(MATERIALS)
RANDOM_FALLBACK_ROUNDS = 64
"""Rounds of random sampling (each of at least ``n`` designs) before the fallback gives up.

Only tiny design spaces (e.g. 1 x 2) run out of new valid designs; on 5 x 5 one round almost
always suffices."""


def init_linear(layer: nn.Linear, generator: torch.Generator, std: float | None = None) -> None:
    """Initialise ``layer`` from ``generator`` without touching torch's global RNG.

    Args:
        layer: the layer to initialise in place.
        generator: source of randomness.
        std: if given, weights and biases are drawn from N(0, std^2) (MorphVAE's hidden layers,
            custom_mlp.py lines 119-120); otherwise from PyTorch's default
            U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    """
    bound = 1.0 / math.sqrt(layer.in_features)
    with torch.no_grad():
        if std is None:
            layer.weight.uniform_(-bound, bound, generator=generator)
            if layer.bias is not None:
                layer.bias.uniform_(-bound, bound, generator=generator)
        else:
            layer.weight.normal_(0.0, std, generator=generator)
            if layer.bias is not None:
                layer.bias.normal_(0.0, std, generator=generator)


def one_hot_designs(designs: np.ndarray) -> torch.Tensor:
    """Designs ``(n, rows, cols)`` of material ids to float one-hots ``(n, rows * cols * 5)``.

    The layout is row-major over cells, the 5 materials of a cell adjacent.
    """
    flat = torch.as_tensor(np.asarray(designs, dtype=np.int64).reshape(len(designs), -1))
    return nn.functional.one_hot(flat, N_MATERIALS).reshape(len(designs), -1).float()


class TaskRecords:
    """What a multitask optimizer knows about each task of its run.

    Args:
        space: the run's design space.
        tasks: the run's task names.

    Attributes:
        seen: per task, every design told back (valid or not, cached or not).
        pool_designs: per task, the valid evaluated designs in the order told, each
            ``(rows, cols)``.
        pool_fitness: per task, their raw fitness, aligned with ``pool_designs``.
    """

    def __init__(self, space: DesignSpace, tasks: Sequence[str]) -> None:
        self.space = space
        self.seen: dict[str, DesignSet] = {task: DesignSet(space) for task in tasks}
        self.pool_designs: dict[str, list[np.ndarray]] = {task: [] for task in tasks}
        self.pool_fitness: dict[str, list[float]] = {task: [] for task in tasks}

    def add(self, result: Result, repeats: bool = False) -> bool:
        """Record one result; returns True when it entered the task's pool.

        A design enters the pool when it is told back valid, without an evaluation error, for
        the first time, or (with ``repeats``) every time it is told back so (a design proposed
        again in a later generation is a new pool entry, as in MorphVAE's released code).
        Invalid designs and failed evaluations (penalty fitness, ``info["error"]``) are only
        marked as seen, never trained on. Results the harness rejected unevaluated because the
        task's budget is spent (``info["rejected"]``) are ignored.

        Raises:
            ValueError: when the result's task is not one of the run's tasks.
        """
        if result.task not in self.seen:
            raise ValueError(
                f"result for unknown task {result.task!r}; this optimizer serves {sorted(self.seen)}"
            )
        if "rejected" in result.info:
            return False
        first_time = self.seen[result.task].add(np.asarray(result.design))
        if not ((first_time or repeats) and result.valid) or "error" in result.info:
            return False
        self.pool_designs[result.task].append(np.asarray(result.design, dtype=DESIGN_DTYPE))
        self.pool_fitness[result.task].append(float(result.fitness))
        return True

    def pool_size(self, task: str) -> int:
        """Number of valid evaluated designs of ``task``."""
        return len(self.pool_fitness[task])

    def pool_array(self, task: str) -> np.ndarray:
        """The pool's designs of ``task`` as ``(K, rows, cols)``."""
        if not self.pool_designs[task]:
            return np.zeros((0, *self.space.shape), dtype=DESIGN_DTYPE)
        return np.stack(self.pool_designs[task])


def random_new_designs(
    space: DesignSpace, rng: np.random.Generator, n: int, exclude: set[str]
) -> list[np.ndarray]:
    """Up to ``n`` random valid designs whose encodings are not in ``exclude`` (updated in place).

    Fewer are returned only when :data:`RANDOM_FALLBACK_ROUNDS` rounds of sampling found no more
    new designs (a nearly exhausted, tiny design space).
    """
    found: list[np.ndarray] = []
    for _ in range(RANDOM_FALLBACK_ROUNDS):
        if len(found) >= n:
            break
        for design in space.sample(rng, max(n, 16)):
            code = space.encode(design)
            if code not in exclude:
                exclude.add(code)
                found.append(design)
                if len(found) == n:
                    break
    return found


def collect_new_designs(
    space: DesignSpace,
    sample: Callable[[int], np.ndarray],
    n: int,
    exclude: set[str],
    max_queries: int,
    rng: np.random.Generator,
) -> tuple[list[np.ndarray], int]:
    """Keep valid, new, unique model samples until ``n`` are found; fill up with random designs.

    Args:
        space: the design space (validity and encoding).
        sample: ``sample(k)`` returns ``k`` model samples ``(k, rows, cols)``.
        n: how many designs are wanted.
        exclude: encodings not to propose (already evaluated or already chosen); every design
            returned is added to it.
        max_queries: at most this many calls of ``sample(n)``.
        rng: randomness of the random fallback.

    Returns:
        The designs (``n`` unless the design space is nearly exhausted) and how many of them are
        random fallbacks (they come last).
    """
    chosen: list[np.ndarray] = []
    for _ in range(max_queries):
        if len(chosen) >= n:
            break
        for design in sample(n):
            code = space.encode(design)
            if code in exclude or space.validate(design) is not None:
                continue
            exclude.add(code)
            chosen.append(design)
            if len(chosen) == n:
                break
    missing = n - len(chosen)
    fallback = random_new_designs(space, rng, missing, exclude) if missing else []
    return chosen + fallback, len(fallback)
