"""Where runs' optimizers live: in the command's process, or in optimizer processes.

An optimizer's own work (a Gaussian process's fits, a VAE's training, surrogate rollouts) runs
wherever its ``ask`` and ``tell`` run. In the command's process (:class:`LocalOptimizer`, the
default) that work of every open run takes turns on one core while the executor's workers
wait for the designs it will propose (docs/scheduling.md, "Limits"). :class:`OptimizerProcesses`
keeps the optimizers in N processes instead (``bench run --optimizer-processes N``),
each holding the optimizers of the runs given to it, so that N runs' optimizer work proceeds at
once, beside the evaluations of the others.

Either way one call does what the harness's loop does between two generations: tell the asked
generation's results, take what the optimizer reported and what its surrogate rollouts cost,
then ask the next generation (:meth:`HostedOptimizer.answer`). The harness sends
:class:`OptimizerRequest` and applies the :class:`OptimizerReply`; where the optimizer lives
changes nothing it records, since the optimizer gets the same calls with the same results in the
same order. An optimizer process is a fresh interpreter
(:func:`morphbench.executors.start_interpreter`, as the evaluation workers are, so it imports
nothing of a script's ``__main__``) with the command's environment (its BLAS and torch thread
settings) and output, in a session of its own, so that Ctrl-C reaches only the command, which
stops it.
"""

from __future__ import annotations

import os
import subprocess
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSpace
from morphbench.executors import start_interpreter
from morphbench.registry import OPTIMIZERS, TASKS
from morphbench.states import TextEnum
from morphbench.store import RunSpec
from morphbench.surrogate import SurrogateRollouts, bind_rollouts
from morphbench.tasks.spec import TaskSpec

class CallFailure(TextEnum):
    """What failed in a call on an optimizer (:attr:`OptimizerReply.failure`).

    Attributes:
        CONSTRUCTED: the optimizer could not be constructed.
        ASK: its ``ask`` raised.
        TELL: its ``tell`` raised.
        SENT: its answer could not be sent to the command's process.
        PROCESS: its optimizer process died.
    """

    CONSTRUCTED = "constructed"
    ASK = "ask"
    TELL = "tell"
    SENT = "sent"
    PROCESS = "process"


@dataclass(frozen=True)
class OptimizerRequest:
    """One call on a run's optimizer.

    Attributes:
        run_id: the run.
        results: the asked generation's results to tell, in the order of its candidates, or
            ``None`` (nothing asked yet).
        ask: ask the next generation after the tell.
    """

    run_id: str
    results: list[Result] | None
    ask: bool


@dataclass
class OptimizerReply:
    """What a call produced.

    Attributes:
        run_id: the run.
        told: the results were told.
        reports: what the optimizer reported through ``record`` up to the tell, as
            ``(task or None, data)``.
        rollouts: ``(steps, rollouts)`` its surrogate rollouts spent up to the tell; ``None``
            without a rollout service.
        candidates: the next generation, when it was asked.
        failure: ``(what failed, the traceback or the cause)`` when the call failed; what came
            before the failure is still in the reply.
    """

    run_id: str
    told: bool = False
    reports: list[tuple[str | None, dict[str, Any]]] = field(default_factory=list)
    rollouts: tuple[int, int] | None = None
    candidates: list[Candidate] | None = None
    failure: tuple[CallFailure, str] | None = None


class HostedOptimizer:
    """A run's optimizer and its surrogate-rollout service, in the process that runs its calls;
    constructed by the first call, so that a construction failure is a reply like any other.

    Args:
        spec: the run.
    """

    def __init__(self, spec: RunSpec) -> None:
        self.spec = spec
        self.optimizer: Optimizer | None = None
        self.service: SurrogateRollouts | None = None

    def _construct(self) -> None:
        space = DesignSpace(self.spec.design_shape)
        tasks: Mapping[str, TaskSpec] = {name: TASKS.get(name) for name in self.spec.tasks}
        optimizer_class = OPTIMIZERS.get(self.spec.optimizer)
        self.optimizer = optimizer_class(space, list(self.spec.tasks), self.spec.seed, **self.spec.optimizer_params)
        self.service = bind_rollouts(self.optimizer, self.spec.seed, space, tasks)

    def answer(self, request: OptimizerRequest) -> OptimizerReply:
        """Tell ``request.results`` (when given), take the reports and rollout costs, then ask
        (when ``request.ask``); an exception ends the call as a failure."""
        reply = OptimizerReply(request.run_id)
        if self.optimizer is None:
            try:
                self._construct()
            except Exception:
                reply.failure = CallFailure.CONSTRUCTED, traceback.format_exc()
                return reply
        assert self.optimizer is not None
        if request.results is not None:
            try:
                self.optimizer.tell(list(request.results))
            except Exception:
                reply.failure = CallFailure.TELL, traceback.format_exc()
                return reply
            reply.told = True
            reply.reports = self.optimizer.take_reports()
            if self.service is not None:
                reply.rollouts = self.service.take_steps()
        if request.ask:
            try:
                reply.candidates = self.optimizer.ask()
            except Exception:
                reply.failure = CallFailure.ASK, traceback.format_exc()
        return reply


class LocalOptimizer:
    """A run's optimizer in the command's process: each call is answered at once."""

    def __init__(self, spec: RunSpec) -> None:
        self.hosted = HostedOptimizer(spec)

    def call(self, request: OptimizerRequest) -> OptimizerReply:
        """The reply to ``request``."""
        return self.hosted.answer(request)

    def close(self) -> None:
        """Nothing to release."""


def host_main(connection: Connection) -> None:
    """An optimizer process: answer requests for the runs it holds until told to stop (or the
    command goes away)."""
    held: dict[str, HostedOptimizer] = {}
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        kind, payload = message
        if kind == "open":
            held[payload.run_id] = HostedOptimizer(payload)
        elif kind == "close":
            held.pop(payload, None)
        else:
            reply = held[payload.run_id].answer(payload)
            try:
                connection.send(reply)
            except OSError:  # the command went away
                return
            except Exception:
                connection.send(OptimizerReply(payload.run_id, reply.told, reply.reports, reply.rollouts,
                                               failure=(CallFailure.SENT, traceback.format_exc())))


class _Process:
    """One optimizer process, seen from the command: its connection, its runs and the calls out."""

    def __init__(self) -> None:
        self.process, self.connection = start_interpreter("morphbench.hosts", "host_main", os.environ, None)
        self.runs: set[str] = set()
        self.calls: list[str] = []
        """Run ids of the requests sent and not answered yet, in the order sent."""
        self.dead: str | None = None

    def send(self, message: Any) -> None:
        if self.dead is None:
            try:
                self.connection.send(message)
            except OSError as error:
                self._died(error)

    def _died(self, error: BaseException) -> None:
        try:
            code = self.process.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            code = None
        self.dead = f"the optimizer process died ({'exit code ' + str(code) if code is not None else error})"

    def stop(self) -> None:
        """Wait a second for the process to stop (asked with ``None``), else terminate it."""
        try:
            self.process.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            self.process.terminate()
            self.process.wait()
        self.connection.close()


class ProcessOptimizer:
    """A run's optimizer in an optimizer process: a call is sent and answered later
    (:meth:`OptimizerProcesses.replies`)."""

    def __init__(self, process: _Process, run_id: str) -> None:
        self.process, self.run_id = process, run_id

    def call(self, request: OptimizerRequest) -> OptimizerReply | None:
        """Send ``request``; ``None``, as its reply comes later (at once when the process is dead)."""
        if self.process.dead is not None:
            return OptimizerReply(self.run_id, failure=(CallFailure.PROCESS, self.process.dead))
        self.process.calls.append(self.run_id)
        self.process.send(("answer", request))
        return None

    def close(self) -> None:
        """Drop the optimizer from its process."""
        self.process.runs.discard(self.run_id)
        self.process.send(("close", self.run_id))


class OptimizerProcesses:
    """``count`` optimizer processes, started when the first run is given one; each run goes to
    the process holding the fewest runs. A process that dies fails the runs it held (their
    records are kept, ``--retry-failed`` resumes them) and is replaced for the runs after.

    Args:
        count: processes (>= 1).

    Raises:
        ValueError: ``count`` is below 1.
    """

    def __init__(self, count: int) -> None:
        if count < 1:
            raise ValueError(f"optimizer processes must be at least 1, got {count}")
        self.count = count
        self._processes: list[_Process] = []

    def optimizer(self, spec: RunSpec) -> ProcessOptimizer:
        """Give ``spec``'s run an optimizer in the process holding the fewest runs (a process that
        died is replaced first; the runs it held have failed)."""
        if not self._processes:
            self._processes = [_Process() for _ in range(self.count)]
        self._processes = [process if process.dead is None else _Process() for process in self._processes]
        process = min(self._processes, key=lambda p: len(p.runs))
        process.runs.add(spec.run_id)
        process.send(("open", spec))
        return ProcessOptimizer(process, spec.run_id)

    def idle(self) -> bool:
        """True when a process has no call out, or died (it is replaced for the next run), or
        none is started yet."""
        return not self._processes or any(p.dead is not None or not p.calls for p in self._processes)

    def calls_out(self) -> int:
        """Calls sent and not answered yet."""
        return sum(len(p.calls) for p in self._processes)

    def replies(self, timeout: float | None) -> list[OptimizerReply]:
        """The replies that have arrived, waiting up to ``timeout`` seconds (``None``: until one
        does) when none has; a process that died answers each of its calls with a failure."""
        busy = {p.connection: p for p in self._processes if p.calls}
        if not busy:
            return []
        replies = []
        for connection in wait(list(busy), timeout):
            process = busy[connection]  # type: ignore[index]
            while process.calls and process.dead is None and process.connection.poll():
                try:
                    reply = process.connection.recv()
                except (EOFError, OSError) as error:
                    process._died(error)
                    break
                process.calls.remove(reply.run_id)
                replies.append(reply)
            if process.dead is not None:
                replies += [OptimizerReply(run_id, failure=(CallFailure.PROCESS, process.dead)) for run_id in process.calls]
                process.calls.clear()
        return replies

    def close(self) -> None:
        """Stop every process (terminated if it does not stop within a second)."""
        for process in self._processes:
            process.send(None)
        for process in self._processes:
            process.stop()
        self._processes = []

    def __enter__(self) -> OptimizerProcesses:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
