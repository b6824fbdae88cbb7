"""The optimizer API: :class:`Optimizer` with ask/tell, :class:`Candidate` and :class:`Result`.

A single-task optimizer gets one instance per task; a multitask optimizer
(``multitask = True``) gets every task of the run at once and tags each candidate with its
task. ``ask`` returns one batch (a generation) of any size >= 1; ``tell`` receives the results
of the last ask, in the same order. The harness charges the budget, answers repeated designs
from the run's records for free and tells invalid designs back with ``valid=False``.

Parameters are declared in ``parameters`` (name -> :class:`Param`), or, when a class declares
none, read from its ``__init__`` signature: every keyword argument with a default after
``space, tasks, seed`` is a parameter of that default's type (scikit-learn's convention). Either
way they are validated by name before a run starts and recorded with it. The base class enforces
that ``ask`` and ``tell`` alternate (as pyribs' schedulers do with ``_last_called``,
ribs/schedulers/_scheduler.py): a second ``ask`` before a ``tell``, or a ``tell`` without an
``ask``, raises :class:`AskTellError` naming the misuse.

Example plugin, parameters as keyword arguments::

    class Hillclimber(Optimizer):
        name = "hillclimber"

        def __init__(self, space, tasks, seed, rate=0.1):
            super().__init__(space, tasks, seed)
            self.rate = rate
            self.rng = np.random.default_rng(seed)
            self.best = None

        def ask(self):
            if self.best is None:
                return [Candidate(self.task, d) for d in self.space.sample(self.rng, 10)]
            child = self.space.mutate(self.best.design, self.rng, self.rate)
            return [Candidate(self.task, self.best.design if child is None else child)]

        def tell(self, results):
            for r in results:
                if r.valid and (self.best is None or r.fitness > self.best.fitness):
                    self.best = r
"""

from __future__ import annotations

import functools
import inspect
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

import numpy as np

from morphbench.design import DesignSpace
from morphbench.params import Param, resolve_params
from morphbench.rollouts import RolloutService


@dataclass
class Candidate:
    """A design proposed for one task.

    Attributes:
        task: registry name of the task, e.g. ``"Walker-v0"``.
        design: integer array of the run's design shape ``(rows, cols)``.
    """

    task: str
    design: np.ndarray


@dataclass
class Result:
    """The outcome of one candidate, told back to the optimizer.

    Attributes:
        task: the candidate's task.
        design: the candidate's design.
        fitness: the evaluated fitness (higher is better), or the task's penalty fitness when
            the design is invalid or its evaluation failed.
        valid: False when the design was not simulated because it violates the design space
            or the task (the reason is in ``info["reason"]``).
        info: JSON data about the evaluation, e.g. ``{"cached": True}`` for a repeated design.
        artifacts: the evaluation's named binary artifacts as kept in the run's store (e.g.
            ``actions.npz``, see :mod:`morphbench.rollouts`); empty when it kept none.
    """

    task: str
    design: np.ndarray
    fitness: float
    valid: bool
    info: dict[str, Any] = field(default_factory=dict)
    artifacts: Mapping[str, bytes] = field(default_factory=dict)


CONSTRUCTOR_ARGUMENTS = ("space", "tasks", "seed")
"""The arguments every optimizer's ``__init__`` takes first; they are never parameters."""
_Method = TypeVar("_Method", bound=Callable[..., Any])


class AskTellError(RuntimeError):
    """``ask`` and ``tell`` were called out of turn (the message names the misuse)."""


def _alternating(method: _Method, kind: str) -> _Method:
    """Wrap a subclass's ``ask`` or ``tell`` so that the outermost call checks the turn."""

    @functools.wraps(method)
    def guarded(self: Optimizer, *args: Any, **kwargs: Any) -> Any:
        state = self.__dict__
        if state.get("_in_call"):  # a nested call: super().ask(), or tell() calling ask()
            return method(self, *args, **kwargs)
        last = state.get("_last_called")
        name = type(self).__name__
        if kind == "ask" and last == "ask":
            raise AskTellError(f"{name}.ask() was called twice in a row, before tell() received the first batch's results")
        if kind == "tell" and last != "ask":
            raise AskTellError(
                f"{name}.tell() was called " + ("twice for one ask()" if last == "tell" else "before any ask()")
                + ": tell() takes the results of the last ask()"
            )
        state["_in_call"] = True
        try:
            result = method(self, *args, **kwargs)
        finally:
            state["_in_call"] = False
        state["_last_called"] = kind
        return result

    return guarded  # type: ignore[return-value]


class Optimizer:
    """Base class of every design optimizer.

    Subclasses set :attr:`name` (their registry key) and, when one instance should serve every
    task of a run, ``multitask = True``. They declare their parameters in :attr:`parameters`,
    or take them as keyword arguments of ``__init__`` with defaults (see
    :meth:`declared_parameters`); the base constructor validates the given ones into
    :attr:`params`. A subclass may set :attr:`task`, :attr:`tasks`, :attr:`space` and
    :attr:`seed` itself.

    Args:
        space: the design space of the run.
        tasks: registry names of the run's tasks (exactly one unless ``multitask``).
        seed: the run seed; all of the optimizer's randomness must derive from it.
        **params: values for the declared parameters.
    """

    name: ClassVar[str] = ""
    multitask: ClassVar[bool] = False
    version: ClassVar[str | None] = None
    """Optimizer version recorded with each run; ``None`` means its distribution's version."""
    parameters: ClassVar[Mapping[str, Param]] = {}
    protocol_options: ClassVar[Mapping[str, Any]] = {}
    """Protocol parameters that decide what an evaluation keeps, not its fitness, set for this
    optimizer's evaluations when the run's protocol declares them (e.g. ``{"keep_actions": True}``
    to get each evaluation's actions in :attr:`Result.artifacts`)."""
    uses_rollouts: ClassVar[bool] = False
    """True when the optimizer runs surrogate rollouts: the harness then binds :attr:`rollouts`."""
    rollouts: RolloutService | None = None
    """The harness's rollout service (:class:`~morphbench.rollouts.RolloutService`), bound before
    the first ask when :attr:`uses_rollouts` is set; ``None`` otherwise."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for kind in ("ask", "tell"):
            if kind in cls.__dict__:
                setattr(cls, kind, _alternating(cls.__dict__[kind], kind))

    @classmethod
    def declared_parameters(cls) -> dict[str, Param]:
        """The optimizer's parameters: :attr:`parameters`, or else those of its ``__init__``.

        Without declared ``parameters``, every argument of ``__init__`` after ``space, tasks,
        seed`` that has a default (and is not ``*args``/``**kwargs``) is a parameter whose type is
        that of its default; its doc names the constructor.
        """
        if cls.parameters:
            return dict(cls.parameters)
        found: dict[str, Param] = {}
        for argument in inspect.signature(cls.__init__).parameters.values():
            if argument.name in ("self", *CONSTRUCTOR_ARGUMENTS):
                continue
            if argument.kind in (argument.VAR_POSITIONAL, argument.VAR_KEYWORD) or argument.default is argument.empty:
                continue
            found[argument.name] = Param(argument.default, f"keyword argument of {cls.__name__}.__init__")
        return found

    @classmethod
    def check_parameters(cls, params: Mapping[str, Any]) -> None:
        """Refuse values that are each valid but not together (e.g. a range whose low end is above
        its high end); the default accepts every combination.

        ``params`` are the resolved parameters (every declared name, defaults filled in). The
        harness calls this when it plans a run, so a bad combination is refused before anything
        is recorded; :meth:`__init__` calls it too.

        Raises:
            ParameterError: naming the parameters and what they must satisfy.
        """

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        tasks = list(tasks)
        if not tasks:
            raise ValueError(f"{self.name or type(self).__name__}: needs at least one task")
        if not self.multitask and len(tasks) != 1:
            raise ValueError(
                f"{self.name or type(self).__name__} is single-task but was given {len(tasks)} tasks"
            )
        if len(set(tasks)) != len(tasks):
            raise ValueError(f"{self.name or type(self).__name__}: tasks must be distinct, got {tasks}")
        self.space = space
        self.tasks = tasks
        self.seed = int(seed)
        self.params: dict[str, Any] = resolve_params(self.name or type(self).__name__, self.declared_parameters(), params)
        self.check_parameters(self.params)

    @property
    def task(self) -> str:
        """The single task of a single-task optimizer (the first task of a multitask one), unless set."""
        return self.__dict__.get("_task") or self.tasks[0]

    @task.setter
    def task(self, value: str) -> None:
        self.__dict__["_task"] = value

    def record(self, data: Mapping[str, Any], task: str | None = None) -> None:
        """Report diagnostics of the current generation (e.g. a model's loss), kept with the run.

        Call it from :meth:`ask` or :meth:`tell`; the harness stores what was reported with the
        generation it belongs to (``bench report`` plots it, :meth:`RunStore.diagnostics` reads
        it back). Reports of one generation and task are merged, later keys winning. A resumed
        run replays its generations, so the same reports arrive again: that is harmless.

        Args:
            data: JSON values by name (numbers, strings, booleans, lists, objects; no NaN).
            task: the task the data concerns, or ``None`` for the whole run.

        Raises:
            ValueError: ``task`` is not a task of this optimizer, or ``data`` is not JSON.
        """
        if task is not None and task not in self.tasks:
            raise ValueError(f"{self.name or type(self).__name__}.record: task {task!r} is not one of {self.tasks}")
        try:
            json.dumps(dict(data), allow_nan=False)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{self.name or type(self).__name__}.record: data must be JSON values: {error}") from None
        self.__dict__.setdefault("_reported", []).append((task, dict(data)))

    def take_reports(self) -> list[tuple[str | None, dict[str, Any]]]:
        """The ``(task, data)`` reported through :meth:`record` since the last call (for the harness)."""
        return self.__dict__.pop("_reported", [])

    def ask(self) -> list[Candidate]:
        """Propose the next batch of candidates (at least one)."""
        raise NotImplementedError

    def tell(self, results: list[Result]) -> None:
        """Receive the results of the last :meth:`ask`, in the same order."""
        raise NotImplementedError
