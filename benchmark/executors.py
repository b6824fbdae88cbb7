"""Executors: where evaluations run, behind one seam.

An :class:`Executor` is a stream: :meth:`~Executor.submit` queues an :class:`EvaluationJob` at
any time and returns its ticket, :meth:`~Executor.collect` waits for finished jobs and returns
``(ticket, outcome)`` pairs from whatever was submitted, in the order they finish, and
:meth:`~Executor.cancel` drops jobs no longer wanted. So the harness can keep the generations of
several runs in flight on one pool, and a worker takes the next queued job, whichever run it
belongs to, the moment it is free. :meth:`~Executor.run` is the one-batch form (submit a list,
yield ``(position, outcome)`` as each finishes). Every job is a pure function of its fields
(:func:`run_job`), so the records do not depend on the executor, the worker count or the order.

* :class:`InlineExecutor` runs one queued job per :meth:`~Executor.collect` in this process
  (tests, debugging); it cannot stop an evaluation that exceeds its time limit.
* :class:`ProcessExecutor` keeps ``workers`` single-threaded worker processes. A worker is a
  fresh ``python -c`` interpreter that imports morphbench only, never the caller's ``__main__``,
  so a script without an ``if __name__ == "__main__":`` guard, a script piped into ``python -``
  and a notebook all work. A dispatcher thread owns the pool and hands the next queued job to a
  worker the moment it is free, so the pool stays busy while the caller works on what it
  collected (or sits in an optimizer's ``tell``). A worker that dies mid-evaluation (segfault, ``os._exit``, OOM
  kill) or cannot be sent its job is replaced and the job retried once, then reported failed
  with the reason; an evaluation that exceeds its time limit is reported failed and its worker
  replaced; a worker that cannot start at all raises :class:`ExecutorError` instead of being
  retried.
* :class:`RayExecutor` submits jobs as Ray tasks to a local cluster it starts, or to an existing
  cluster at an address; Ray retries a task whose worker died once, then it is reported failed.
  It keeps at most one task per CPU in flight (the rest wait in its queue), so that a task's
  time limit counts from its start; it hands out queued jobs when called (``submit``,
  ``collect``), so a CPU that frees while the caller is busy elsewhere waits for its next call.
"""

from __future__ import annotations

import itertools
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from multiprocessing.connection import Connection, wait
from typing import IO, Any

import numpy as np

from morphbench.design import DesignSpace
from morphbench.evaluation import Evaluation
from morphbench.registry import PROTOCOLS, TASKS
from morphbench.tasks.spec import DirectTask, EnvTask

RETRIES = 1
"""A job whose worker died is tried this many more times before it is reported failed."""
RAY_LOOPBACK_VARIABLE = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
"""Set to 1 in every worker so that N workers use N cores, not N x cores threads."""
WORKER_MEMORY_BYTES = 256 * 2**20
"""Memory set aside per worker process when capping the worker count (a PPO worker with torch
loaded uses about 200 MB; a sine worker about 35 MB)."""
WORKER_STOP_S = 5.0
"""Seconds a worker gets to exit after it is told to stop, before it is killed."""
RAY_CONNECT_S = 5.0
"""Seconds to wait for a Ray cluster's address to accept a connection before giving up."""
READY = "ready"
"""The first message of a worker that started: it can import morphbench and run jobs."""
STARTED = "started"
"""A worker's message that it has loaded a job's task and protocol and begins evaluating: a
job's time limit counts from here, so module imports in a fresh worker never count."""
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"
_HTTP2_EMPTY_SETTINGS = bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
"""An HTTP/2 frame header: length 0, type SETTINGS (4), no flags, stream 0."""
_HTTP2_SETTINGS_TYPE = 4
_INTERPRETER_CODE = (
    "import sys; from multiprocessing.connection import Connection; "
    "connection = Connection(int(sys.argv[1])); sys.path[:] = connection.recv(); "
    "from {module} import {function}; {function}(connection)"
)
"""What a helper interpreter runs: take the caller's import path, then serve the connection."""


def start_interpreter(
    module: str, function: str, environment: Mapping[str, str], output: IO[bytes] | None
) -> tuple[subprocess.Popen[bytes], Connection]:
    """Start a fresh Python interpreter that takes this process's import path and runs
    ``module.function(connection)``; return the process and this side's connection.

    The interpreter runs in a session of its own, so a Ctrl-C at the terminal reaches only the
    command, which stops its helpers itself; it imports nothing of the caller's ``__main__``.
    Its standard output and error go to ``output`` (``None``: the caller's).
    """
    ours, theirs = socket.socketpair()
    process = subprocess.Popen(
        [sys.executable, "-c", _INTERPRETER_CODE.format(module=module, function=function), str(theirs.fileno())],
        pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=output,
        stderr=None if output is None else subprocess.STDOUT, env=dict(environment), start_new_session=True,
    )
    theirs.close()
    connection = Connection(ours.detach())
    connection.send(list(sys.path))
    return process, connection


class ExecutorError(RuntimeError):
    """The executor cannot run evaluations at all (workers cannot start, a cluster is unreachable)."""


@dataclass(frozen=True)
class EvaluationJob:
    """One evaluation to run: everything its result depends on, as plain data.

    Attributes:
        task: task registry name.
        design: design digits.
        shape: the design shape ``(rows, cols)``.
        protocol: protocol registry name (ignored by tasks that do not use protocols).
        protocol_params: the protocol's resolved parameters.
        seed: the evaluation seed (:func:`morphbench.evaluation.evaluation_seed`).
        time_limit: seconds the evaluation may take before it is stopped and reported failed;
            0 means no limit. It does not change the result of an evaluation that finishes.
    """

    task: str
    design: str
    shape: tuple[int, int]
    protocol: str
    protocol_params: tuple[tuple[str, Any], ...]
    seed: int
    time_limit: float = 0.0


@dataclass
class JobOutcome:
    """What a job produced: an evaluation, or the error that stopped it."""

    fitness: float | None
    info: dict[str, Any] = field(default_factory=dict)
    artifacts: dict[str, bytes] = field(default_factory=dict)
    seconds: float = 0.0
    error: str | None = None
    cpu_seconds: float | None = None


@lru_cache(maxsize=32)
def _protocol(name: str, params: tuple[tuple[str, Any], ...]) -> Any:
    return PROTOCOLS.get(name)(**dict(params))


def run_job(job: EvaluationJob) -> JobOutcome:
    """Evaluate one job in this process; an exception becomes an outcome with its traceback."""
    start, cpu_start = time.perf_counter(), time.process_time()
    try:
        task = TASKS.get(job.task)
        design = DesignSpace(job.shape).decode(job.design)
        if isinstance(task, DirectTask):
            fitness, info = task.fitness(design, job.seed)
            evaluation = Evaluation(float(fitness), dict(info))
        elif isinstance(task, EnvTask):
            evaluation = _protocol(job.protocol, job.protocol_params).evaluate(task, design, job.seed)
        else:
            raise TypeError(f"task {job.task!r} is a {type(task).__name__}, neither a DirectTask nor an EnvTask")
        fitness = float(evaluation.fitness)
        if not np.isfinite(fitness):
            raise ValueError(f"evaluation returned a non-finite fitness ({fitness})")
        return JobOutcome(
            fitness, evaluation.info, evaluation.artifacts, time.perf_counter() - start,
            cpu_seconds=time.process_time() - cpu_start,
        )
    except Exception:
        return JobOutcome(
            None, seconds=time.perf_counter() - start, error=traceback.format_exc(limit=-4).strip(),
            cpu_seconds=time.process_time() - cpu_start,
        )


def timed_out(job: EvaluationJob, seconds: float) -> JobOutcome:
    """The outcome of a job stopped at its time limit: failed, with the limit named."""
    return JobOutcome(
        None, seconds=seconds,
        error=(f"evaluation exceeded its time limit of {job.time_limit:g} s and was stopped "
               "(raise the protocol parameter time_limit, e.g. --protocol NAME:time_limit=600)"),
    )


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes of memory available to new processes, or ``None`` where it cannot be read."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def worker_limit() -> int:
    """The most worker processes this machine runs usefully: its cores, fewer if memory is short."""
    memory = available_memory()
    by_memory = max(1, memory // WORKER_MEMORY_BYTES) if memory is not None else None
    return min(available_cores(), by_memory) if by_memory is not None else available_cores()


def _checked_workers(workers: int | None) -> int:
    if workers is None:
        return available_cores()
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    return int(workers)


class Executor(ABC):
    """Runs evaluation jobs as a stream: submit any time, collect outcomes as they finish.

    A job is queued by :meth:`submit` and starts as soon as the executor has a free worker;
    :meth:`collect` returns finished jobs from every submission alike, so one executor serves
    several callers' batches at once.
    """

    workers: int

    def __init__(self) -> None:
        self._queue: deque[tuple[int, EvaluationJob]] = deque()
        self._finished: list[tuple[int, JobOutcome]] = []
        self._tickets = itertools.count()

    def submit(self, job: EvaluationJob) -> int:
        """Queue ``job`` and return its ticket, unique within this executor.

        Raises:
            ExecutorError: the executor cannot run evaluations at all (a worker cannot start).
        """
        ticket = next(self._tickets)
        self._queue.append((ticket, job))
        self._start_queued()
        return ticket

    def _start_queued(self) -> None:
        """Hand queued jobs to free workers (an executor that evaluates only in :meth:`collect` does nothing)."""

    @abstractmethod
    def collect(self, timeout: float | None = None) -> list[tuple[int, JobOutcome]]:
        """Wait until a submitted job has finished and return every finished ``(ticket, outcome)``.

        Args:
            timeout: the most seconds to wait; ``None`` waits as long as it takes.

        Returns:
            The jobs finished since the last call, each once; ``[]`` when the timeout passed or
            no job is submitted.
        """

    def cancel(self, tickets: Iterable[int]) -> None:
        """Drop submitted jobs: queued ones never start, finished ones are not returned."""
        dropped = set(tickets)
        self._queue = deque(entry for entry in self._queue if entry[0] not in dropped)
        self._finished = [entry for entry in self._finished if entry[0] not in dropped]

    def _take_finished(self) -> list[tuple[int, JobOutcome]]:
        finished, self._finished = self._finished, []
        return finished

    def run(self, jobs: Sequence[EvaluationJob]) -> Iterator[tuple[int, JobOutcome]]:
        """Submit ``jobs`` and yield ``(position in jobs, outcome)`` for each, as it finishes.

        Jobs still out when the caller stops iterating are cancelled.
        """
        positions = {self.submit(job): position for position, job in enumerate(jobs)}
        try:
            while positions:
                for ticket, outcome in self.collect():
                    if ticket in positions:
                        yield positions.pop(ticket), outcome
        finally:
            self.cancel(list(positions))

    def close(self) -> None:
        """Release workers and connections."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InlineExecutor(Executor):
    """Runs jobs one at a time in the calling process, one per :meth:`collect` (time limits are not enforced)."""

    workers = 1

    def collect(self, timeout: float | None = None) -> list[tuple[int, JobOutcome]]:
        """Evaluate the oldest queued job and return it (``[]`` when none is queued)."""
        if not self._queue:
            return []
        ticket, job = self._queue.popleft()
        return [(ticket, run_job(job))]


def _worker_environment() -> dict[str, str]:
    environment = dict(os.environ)
    environment.update({variable: "1" for variable in THREAD_VARIABLES})
    return environment


def _load(job: EvaluationJob) -> None:
    """Import a job's task and protocol; a failure is left for :func:`run_job` to report."""
    try:
        task = TASKS.get(job.task)
        if isinstance(task, EnvTask):
            _protocol(job.protocol, job.protocol_params)
    except Exception:
        return


def worker_main(connection: Connection) -> None:
    """A worker's loop: announce readiness, then load, announce and evaluate each job until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        connection.send(READY)
        while True:
            job = connection.recv()
            if job is None:
                return
            _load(job)
            connection.send(STARTED)
            connection.send(run_job(job))
    except (EOFError, OSError):  # the caller went away
        return


class _Worker:
    """One worker interpreter and the connection to it."""

    def __init__(self) -> None:
        self.output: IO[bytes] = tempfile.TemporaryFile()
        self.process, self.connection = start_interpreter("morphbench.executors", "worker_main", _worker_environment(),
                                                          self.output)
        self.ready = False
        self.job: tuple[int, EvaluationJob] | None = None
        self.started: float | None = None
        """When the current job's evaluation began (the worker's :data:`STARTED`), else ``None``."""

    def last_output(self) -> str:
        """The last line the worker printed (its error, when it died), or ``""``."""
        self.output.seek(0)
        lines = self.output.read().decode(errors="replace").strip().splitlines()
        return lines[-1].strip() if lines else ""

    def death_reason(self) -> str:
        """Why the worker's process ended, from its exit status and last output."""
        try:
            code = self.process.wait(timeout=WORKER_STOP_S)
        except subprocess.TimeoutExpired:
            return "worker process stopped answering"
        if code < 0:
            try:
                reason = f"worker process died from signal {signal.Signals(-code).name}"
            except ValueError:
                reason = f"worker process died from signal {-code}"
        else:
            reason = f"worker process exited with code {code} during the evaluation"
        last = self.last_output()
        return f"{reason} ({last})" if last else reason

    def kill(self) -> None:
        """End the worker at once."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        self.connection.close()
        self.output.close()

    def stop(self) -> None:
        """Ask the worker to exit; kill it if it does not within :data:`WORKER_STOP_S`."""
        try:
            self.connection.send(None)
        except OSError:
            pass
        try:
            self.process.wait(timeout=WORKER_STOP_S)
        except subprocess.TimeoutExpired:
            pass
        self.kill()


class ProcessExecutor(Executor):
    """A pool of single-threaded worker processes that survives workers dying or hanging.

    A dispatcher thread owns the pool: it hands a queued job to a worker the moment the worker
    is free and reads outcomes as they come, so the workers keep evaluating while the caller is
    busy elsewhere (recording results, an optimizer's ``tell``). The pool starts with the first
    submitted job.

    Args:
        workers: number of worker processes (default: every core this process may use).
        retries: further tries of a job whose worker died.

    Raises:
        ValueError: ``workers`` is below 1.
    """

    def __init__(self, workers: int | None = None, retries: int = RETRIES) -> None:
        super().__init__()
        self.workers = _checked_workers(workers)
        self.retries = retries
        self._pool: list[_Worker] = []
        """The workers; only the dispatcher thread changes it while that thread runs."""
        self._deaths: dict[int, int] = {}
        """Ticket -> how many workers died running it (the dispatcher's own)."""
        self._changed = threading.Condition()
        """Guards the queue, the finished outcomes, the running and cancelled tickets, the error
        and the closing flag; notified whenever a job finishes or the dispatcher stops."""
        self._running: set[int] = set()
        self._cancelled: set[int] = set()
        self._error: ExecutorError | None = None
        self._closing = False
        self._wake_in, self._wake_out = socket.socketpair()
        self._wake_out.setblocking(False)
        self._dispatcher: threading.Thread | None = None

    def submit(self, job: EvaluationJob) -> int:
        """Queue ``job`` for the next free worker; return its ticket.

        Raises:
            ExecutorError: a worker could not start (raised by the call after it happened).
        """
        with self._changed:
            self._raise_error()
            ticket = next(self._tickets)
            self._queue.append((ticket, job))
            if self._dispatcher is None or not self._dispatcher.is_alive():
                self._closing = False
                self._dispatcher = threading.Thread(target=self._serve, name="process-executor", daemon=True)
                self._dispatcher.start()
        self._wake()
        return ticket

    def collect(self, timeout: float | None = None) -> list[tuple[int, JobOutcome]]:
        """Wait for the dispatcher to finish a job (see the module doc for deaths and time limits).

        Raises:
            ExecutorError: a worker could not start.
        """
        until = None if timeout is None else time.monotonic() + timeout
        with self._changed:
            while not self._finished and self._error is None and (self._queue or self._running):
                remaining = None if until is None else until - time.monotonic()
                if remaining is not None and remaining <= 0:
                    break
                self._changed.wait(remaining)
            self._raise_error()
            return self._take_finished()

    def cancel(self, tickets: Iterable[int]) -> None:
        """Drop jobs; a worker running one of them is killed (and replaced when needed)."""
        dropped = set(tickets)
        with self._changed:
            super().cancel(dropped)
            self._cancelled |= dropped & self._running
        self._wake()

    def close(self) -> None:
        """Stop the dispatcher and every worker, and forget every queued job."""
        with self._changed:
            self._closing = True
            self._queue.clear()
            self._finished.clear()
        self._wake()
        if self._dispatcher is not None:
            self._dispatcher.join()
            self._dispatcher = None
        for worker in self._pool:
            if worker.job is None:
                worker.stop()
            else:  # its job is dropped: no need to wait for it
                worker.kill()
        self._pool = []
        self._running.clear()
        self._cancelled.clear()

    def _raise_error(self) -> None:
        if self._error is not None:
            raise self._error

    def _wake(self) -> None:
        """Wake the dispatcher from its wait (a full wake-up buffer already wakes it)."""
        try:
            self._wake_out.send(b"!")
        except OSError:
            pass

    # the dispatcher thread --------------------------------------------------------------------

    def _serve(self) -> None:
        try:
            while True:
                with self._changed:
                    if self._closing:
                        return
                    cancelled, self._cancelled = self._cancelled, set()
                for worker in [w for w in self._pool if w.job is not None and w.job[0] in cancelled]:
                    self._pool.remove(worker)
                    worker.kill()
                    self._deaths.pop(worker.job[0], None)
                    with self._changed:
                        self._running.discard(worker.job[0])
                        self._changed.notify_all()
                self._start_queued()
                self._serve_busy()
        except Exception as error:
            failure = error if isinstance(error, ExecutorError) else ExecutorError(f"the worker pool stopped: {_first_line(error)}")
            with self._changed:
                self._error = failure
                self._changed.notify_all()

    def _ensure_pool(self) -> None:
        """Start missing workers and wait until each one has said it is ready."""
        while len(self._pool) < self.workers:
            self._pool.append(_Worker())
        for worker in self._pool:
            if worker.ready:
                continue
            try:
                message = worker.connection.recv()
            except (EOFError, OSError):
                message = None
            if message != READY:
                reason = worker.death_reason().replace(" during the evaluation", " before it was ready")
                self._pool.remove(worker)
                worker.kill()
                raise ExecutorError(f"a worker process could not start: {reason}; run `python -c 'import morphbench.executors'` to see why")
            worker.ready = True

    def _start_queued(self) -> None:
        """Send queued jobs to idle workers, replacing any that died while idle."""
        while True:
            with self._changed:
                if not self._queue:
                    return
            self._ensure_pool()
            idle = [worker for worker in self._pool if worker.job is None]
            if not idle:
                return
            for worker in idle:
                with self._changed:
                    if not self._queue:
                        return
                    worker.job = self._queue.popleft()
                    self._running.add(worker.job[0])
                worker.started = None
                try:
                    worker.connection.send(worker.job[1])
                except OSError:
                    self._fail_worker(worker)

    def _serve_busy(self) -> None:
        """Wait for a busy worker's message, a time limit or a wake-up, and handle what came."""
        busy = [worker for worker in self._pool if worker.job is not None]
        deadlines = [w.started + w.job[1].time_limit for w in busy
                     if w.job is not None and w.started is not None and w.job[1].time_limit > 0]
        wait_s = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
        ready = set(wait([worker.connection for worker in busy] + [self._wake_in], wait_s))
        if self._wake_in in ready:
            self._wake_in.recv(4096)
        now = time.monotonic()
        for worker in busy:
            assert worker.job is not None
            ticket, job = worker.job
            if worker.connection not in ready:
                if worker.started is not None and job.time_limit > 0 and now - worker.started >= job.time_limit:
                    self._pool.remove(worker)
                    worker.kill()
                    self._finish(ticket, timed_out(job, now - worker.started))
                continue
            try:
                message = worker.connection.recv()
            except (EOFError, OSError):
                self._fail_worker(worker)
                continue
            if message == STARTED:
                worker.started = now
                continue
            worker.job = None
            self._finish(ticket, message)
            self._start_queued()  # the freed worker takes the next job at once

    def _fail_worker(self, worker: _Worker) -> None:
        """Replace a dead worker; requeue its job first in line, or finish it failed once retries are spent."""
        assert worker.job is not None
        ticket, job = worker.job
        reason = worker.death_reason()
        self._pool.remove(worker)
        worker.kill()
        self._deaths[ticket] = self._deaths.get(ticket, 0) + 1
        if self._deaths[ticket] <= self.retries:
            with self._changed:
                self._running.discard(ticket)
                if ticket not in self._cancelled:
                    self._queue.appendleft((ticket, job))
                self._changed.notify_all()
            return
        self._finish(ticket, JobOutcome(None, error=f"{reason} (tried {self._deaths[ticket]} times)"))

    def _finish(self, ticket: int, outcome: JobOutcome) -> None:
        """Hand a finished job to :meth:`collect`, unless it was cancelled meanwhile."""
        self._deaths.pop(ticket, None)
        with self._changed:
            self._running.discard(ticket)
            if ticket in self._cancelled:
                self._cancelled.discard(ticket)
            else:
                self._finished.append((ticket, outcome))
            self._changed.notify_all()


def _ray_run_job(job: EvaluationJob) -> JobOutcome:
    for variable in THREAD_VARIABLES:
        os.environ[variable] = "1"
    return run_job(job)


def _ray_unreachable(address: str) -> str | None:
    """Why no Ray cluster answers at a ``host:port`` address, or ``None`` when one does.

    Ray's head (its GCS) is a gRPC server, and a gRPC server answers the HTTP/2 connection
    preface with a SETTINGS frame (RFC 9113, section 3.4): a refused connection, or a listener
    that sends nothing back within :data:`RAY_CONNECT_S`, is not a Ray cluster, and
    ``ray.init`` would wait minutes for it.
    """
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return None  # "auto" and client addresses are resolved by Ray itself
    try:
        with socket.create_connection((host, int(port)), timeout=RAY_CONNECT_S) as connection:
            connection.sendall(_HTTP2_PREFACE + _HTTP2_EMPTY_SETTINGS)
            reply = connection.recv(9)
    except OSError as error:
        return f"no Ray cluster answers at {address} ({error.strerror or error})"
    if len(reply) < 4 or reply[3] != _HTTP2_SETTINGS_TYPE:
        return f"no Ray cluster answers at {address} (something listens there but does not speak Ray's protocol)"
    return None


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return f"{type(error).__name__}: {text.splitlines()[0] if text else ''}".rstrip(": ")


class RayExecutor(Executor):
    """Evaluations as Ray tasks, one CPU each.

    Args:
        address: an existing cluster's address (``"127.0.0.1:6379"``, ``"auto"``); ``None``
            starts a local cluster for the lifetime of this executor, listening on the loopback
            address only.
        workers: CPUs of the local cluster (default: every core); ignored when joining.
        retries: further tries of a task whose worker died.

    Raises:
        ExecutorError: nothing answers at ``address`` (checked within :data:`RAY_CONNECT_S`
            seconds), or Ray refuses to connect or start; the message names the address.
    """

    def __init__(self, address: str | None = None, workers: int | None = None, retries: int = RETRIES) -> None:
        super().__init__()
        cpus = _checked_workers(workers)
        if address:
            problem = _ray_unreachable(address)
            if problem:
                raise ExecutorError(f"{problem}; start one there with `ray start --head`, or check the address")
        elif "ray" not in sys.modules:
            # Ray's own switch for "this node's address is the loopback one", read when ray is
            # imported: a cluster started here for this machine alone listens on 127.0.0.1 only.
            os.environ.setdefault(RAY_LOOPBACK_VARIABLE, "0")
        try:
            import ray
        except ImportError as error:
            raise ExecutorError(f"the ray executor needs Ray: pip install 'morphbench[ray]' ({error})") from error

        self._ray = ray
        self._started = not ray.is_initialized()
        if self._started:
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
            where = f"the Ray cluster at {address}" if address else "a local Ray cluster"
            try:
                if address:
                    ray.init(address=address, **options)
                else:
                    ray.init(address="local", num_cpus=cpus, **options)
            except Exception as error:
                raise ExecutorError(
                    f"could not connect to {where}: {_first_line(error)}; check it with `ray status`"
                    + (f" --address {address}" if address else "")
                ) from error
        self.workers = int(ray.cluster_resources().get("CPU", 1))
        self._remote = ray.remote(num_cpus=1, max_retries=retries)(_ray_run_job)
        self._running: dict[Any, tuple[int, EvaluationJob, float]] = {}
        """Ray task reference -> (ticket, job, when it was submitted)."""

    def _start_queued(self) -> None:
        """Submit queued jobs as Ray tasks while fewer than one per CPU are in flight."""
        while self._queue and len(self._running) < self.workers:
            ticket, job = self._queue.popleft()
            self._running[self._remote.remote(job)] = (ticket, job, time.monotonic())

    def collect(self, timeout: float | None = None) -> list[tuple[int, JobOutcome]]:
        """Wait for Ray tasks to finish and return their outcomes.

        A task still running at its job's time limit is cancelled (its worker killed) and
        reported failed.
        """
        until = None if timeout is None else time.monotonic() + timeout
        while True:
            self._start_queued()
            if self._finished:
                return self._take_finished()
            if not self._running:
                return []
            deadlines = [started + job.time_limit for _, job, started in self._running.values() if job.time_limit > 0]
            if until is not None:
                deadlines.append(until)
            wait_s = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            done, _ = self._ray.wait(list(self._running), num_returns=1, timeout=wait_s)
            if done:  # take every task finished by now, not only the first
                done, _ = self._ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
            for reference in done:
                ticket, _, _ = self._running.pop(reference)
                try:
                    outcome = self._ray.get(reference)
                except self._ray.exceptions.RayError as error:
                    outcome = JobOutcome(None, error=f"ray task failed: {_first_line(error)}")
                self._finished.append((ticket, outcome))
            now = time.monotonic()
            for reference, (ticket, job, started) in list(self._running.items()):
                if job.time_limit > 0 and now - started >= job.time_limit:
                    self._ray.cancel(reference, force=True)
                    del self._running[reference]
                    self._finished.append((ticket, timed_out(job, now - started)))
            if self._finished:
                self._start_queued()
                return self._take_finished()
            if until is not None and time.monotonic() >= until:
                return []

    def cancel(self, tickets: Iterable[int]) -> None:
        """Drop jobs; a Ray task running one of them is cancelled (its worker killed)."""
        dropped = set(tickets)
        super().cancel(dropped)
        for reference, (ticket, _, _) in list(self._running.items()):
            if ticket in dropped:
                self._ray.cancel(reference, force=True)
                del self._running[reference]

    def close(self) -> None:
        """Cancel what is in flight, then shut down the local cluster this executor started (or disconnect from a joined one)."""
        self.cancel([ticket for ticket, _, _ in self._running.values()])
        self._queue.clear()
        if self._started:
            self._ray.shutdown()


def parse_executor(kind: str) -> tuple[str, str]:
    """``(name, address)`` of the CLI's ``--executor`` value: ``process``, ``inline``, ``ray`` or
    ``ray:ADDRESS`` (the address is ``""`` unless given).

    Raises:
        ValueError: an unknown kind, naming the ones there are.
    """
    name, _, address = kind.partition(":")
    if (name in ("process", "inline") and not address) or name == "ray":
        return name, address
    raise ValueError(f"unknown executor {kind!r}; use process, inline, ray or ray:ADDRESS")


def make_executor(kind: str, workers: int | None = None) -> Executor:
    """Executor from the CLI's ``--executor`` value (see :func:`parse_executor`).

    Raises:
        ValueError: an unknown kind, or ``workers`` below 1.
        ExecutorError: a Ray cluster that cannot be reached or started.
    """
    name, address = parse_executor(kind)
    if name == "process":
        return ProcessExecutor(workers)
    if name == "inline":
        return InlineExecutor()
    return RayExecutor(address or None, workers)
