"""The evaluation-protocol interface: how a design of an :class:`EnvTask` becomes a fitness.

Protocols are registered in the ``morphbench.protocols`` entry-point group (name -> subclass).
A protocol's result must depend only on (task, design, evaluation seed, parameters).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from morphbench.core import Controller
from morphbench.evaluation import Evaluation
from morphbench.params import Param, resolve_params
from morphbench.rollouts import KEEP_ACTIONS
from morphbench.tasks.spec import EnvTask

TIME_LIMIT_PARAMETER = "time_limit"
TIME_LIMIT_BASE_S = 60.0
TIME_LIMIT_PER_STEP_S = 0.005
"""The automatic per-evaluation time limit is 60 s plus 5 ms per environment step of ``cost``:
at least 30 x the measured seconds per evaluation of ``sine``, ``sine-es`` and ``ppo`` on one
core (docs/protocols.md, Speed; ppo's is the tightest), so only a hung evaluation reaches it."""
TIME_LIMIT = Param(
    0.0, "seconds one evaluation may take before it is stopped and recorded failed; 0: 60 s + 5 ms per step of its cost",
    low=0.0,
)


class Protocol(ABC):
    """Base class of evaluation protocols.

    Subclasses set :attr:`name`, a one-line :attr:`description` and their :attr:`parameters`;
    the constructor validates the given values into :attr:`params`. Every protocol also takes
    :data:`TIME_LIMIT` as ``time_limit`` (added to its :attr:`parameters`).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    parameters: ClassVar[Mapping[str, Param]] = {}
    result_free: ClassVar[frozenset[str]] = frozenset({TIME_LIMIT_PARAMETER, KEEP_ACTIONS})
    """Parameters that decide only what an evaluation keeps or how long it may take, never its
    fitness: runs that differ only in them measure the same thing (the protocol-fidelity study's
    agreement applies to both)."""
    cross_cpu_rtol: ClassVar[float | None] = None
    """The relative tolerance within which this protocol's records reproduce on another kind of
    CPU (``bench verify --rtol``), or ``None`` when they do not: a protocol that tunes or trains
    a controller carries a last-digit difference of one CPU's kernels into its search, which
    then goes elsewhere. Declared from a measurement (docs/verify.md)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.parameters = {**cls.parameters, TIME_LIMIT_PARAMETER: TIME_LIMIT}

    def __init__(self, **params: Any) -> None:
        self.params: dict[str, Any] = resolve_params(self.name or type(self).__name__, self.parameters, params)

    @abstractmethod
    def evaluate(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        """Evaluate a valid ``design`` on ``task`` with all randomness derived from ``seed``."""

    @abstractmethod
    def cost(self, task: EnvTask) -> int:
        """Environment steps one evaluation on ``task`` takes at most."""

    def evaluation_time_limit(self, task: EnvTask) -> float:
        """Seconds an evaluation on ``task`` may take: ``time_limit``, or the automatic limit from :meth:`cost`."""
        given = float(self.params[TIME_LIMIT_PARAMETER])
        return given or TIME_LIMIT_BASE_S + TIME_LIMIT_PER_STEP_S * self.cost(task)

    def controller(self, design: np.ndarray, evaluation: Evaluation) -> Controller:
        """The controller that scored ``evaluation`` of ``design``, for replays (`bench show`).

        Protocols that can rebuild it override this; replayed from
        ``reset(seed=evaluation.info["reset_seed"])`` it earns the evaluation's fitness.
        """
        raise NotImplementedError(f"protocol {self.name or type(self).__name__!r} cannot replay its controller")
