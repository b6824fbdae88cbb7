"""Executors: where evaluations run, behind one seam.

An :class:`Executor` takes a batch of :class:`EvaluationJob` and yields ``(position, outcome)``
pairs as evaluations finish, in any order. Every job is a pure function of its fields
(:func:`run_job`), so the records do not depend on the executor, the worker count or the order.

* :class:`InlineExecutor` runs jobs one after another in this process (tests, debugging); it
  cannot stop an evaluation that exceeds its time limit.
* :class:`ProcessExecutor` keeps ``workers`` single-threaded worker processes. A worker is a
  fresh ``python -c`` interpreter that imports morphbench only, never the caller's ``__main__``,
  so a script without an ``if __name__ == "__main__":`` guard, a script piped into ``python -``
  and a notebook all work. A worker that dies mid-evaluation (segfault, ``os._exit``, OOM kill)
  or cannot be sent its job is replaced and the job retried once, then reported failed with the
  reason; an evaluation that exceeds its time limit is reported failed and its worker replaced;
  a worker that cannot start at all raises :class:`ExecutorError` instead of being retried.
* :class:`RayExecutor` submits jobs as Ray tasks to a local cluster it starts, or to an existing
  cluster at an address; Ray retries a task whose worker died once, then it is reported failed.
  It keeps at most one task per CPU in flight, so that a task's time limit counts from its start.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import traceback
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator, Sequence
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
_WORKER_CODE = (
    "import sys; from multiprocessing.connection import Connection; "
    "connection = Connection(int(sys.argv[1])); sys.path[:] = connection.recv(); "
    "from morphbench.executors import worker_main; worker_main(connection)"
)
"""What a worker interpreter runs: take the caller's import path, then serve jobs."""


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
    """Runs batches of evaluation jobs."""

    workers: int

    @abstractmethod
    def run(self, jobs: Sequence[EvaluationJob]) -> Iterator[tuple[int, JobOutcome]]:
        """Yield ``(position in jobs, outcome)`` for every job, as each finishes."""

    def close(self) -> None:
        """Release workers and connections."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class InlineExecutor(Executor):
    """Runs jobs sequentially in the calling process (time limits are not enforced)."""

    workers = 1

    def run(self, jobs: Sequence[EvaluationJob]) -> Iterator[tuple[int, JobOutcome]]:
        """Evaluate each job in order."""
        for position, job in enumerate(jobs):
            yield position, run_job(job)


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
        ours, theirs = socket.socketpair()
        self.output: IO[bytes] = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            [sys.executable, "-c", _WORKER_CODE, str(theirs.fileno())],
            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, stdout=self.output, stderr=subprocess.STDOUT,
            env=_worker_environment(), start_new_session=True,
        )
        theirs.close()
        self.connection = Connection(ours.detach())
        self.connection.send(list(sys.path))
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

    Args:
        workers: number of worker processes (default: every core this process may use).
        retries: further tries of a job whose worker died.

    Raises:
        ValueError: ``workers`` is below 1.
    """

    def __init__(self, workers: int | None = None, retries: int = RETRIES) -> None:
        self.workers = _checked_workers(workers)
        self.retries = retries
        self._pool: list[_Worker] = []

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

    def run(self, jobs: Sequence[EvaluationJob]) -> Iterator[tuple[int, JobOutcome]]:
        """Dispatch jobs to idle workers; replace dead or timed-out workers (see the module doc)."""
        queue: deque[tuple[int, EvaluationJob]] = deque(enumerate(jobs))
        deaths: dict[int, int] = {}
        try:
            yield from self._dispatch(queue, deaths)
        finally:
            for worker in [w for w in self._pool if w.job is not None]:
                self._pool.remove(worker)
                worker.kill()

    def _fail_worker(self, worker: _Worker, deaths: dict[int, int], queue: deque[tuple[int, EvaluationJob]]) -> JobOutcome | None:
        """Replace a dead worker; requeue its job, or return the job's failure once retries are spent."""
        assert worker.job is not None
        position, job = worker.job
        reason = worker.death_reason()
        self._pool.remove(worker)
        worker.kill()
        deaths[position] = deaths.get(position, 0) + 1
        if deaths[position] <= self.retries:
            queue.appendleft((position, job))
            return None
        return JobOutcome(None, error=f"{reason} (tried {deaths[position]} times)")

    def _dispatch(self, queue: deque[tuple[int, EvaluationJob]], deaths: dict[int, int]) -> Iterator[tuple[int, JobOutcome]]:
        while queue or any(w.job is not None for w in self._pool):
            self._ensure_pool()
            for worker in list(self._pool):
                if worker.job is None and queue:
                    worker.job, worker.started = queue.popleft(), None
                    try:
                        worker.connection.send(worker.job[1])
                    except OSError:
                        failure = self._fail_worker(worker, deaths, queue)
                        if failure is not None:
                            yield worker.job[0], failure
            busy = [w for w in self._pool if w.job is not None]
            if not busy:
                continue
            deadlines = [w.started + w.job[1].time_limit for w in busy
                         if w.job is not None and w.started is not None and w.job[1].time_limit > 0]
            timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
            ready = set(wait([w.connection for w in busy], timeout))
            now = time.monotonic()
            for worker in busy:
                assert worker.job is not None
                position, job = worker.job
                if worker.connection not in ready:
                    if worker.started is not None and job.time_limit > 0 and now - worker.started >= job.time_limit:
                        self._pool.remove(worker)
                        worker.kill()
                        yield position, timed_out(job, now - worker.started)
                    continue
                try:
                    outcome = worker.connection.recv()
                except (EOFError, OSError):
                    failure = self._fail_worker(worker, deaths, queue)
                    if failure is not None:
                        yield position, failure
                    continue
                if outcome == STARTED:
                    worker.started = now
                    continue
                worker.job = None
                yield position, outcome

    def close(self) -> None:
        """Stop every worker."""
        for worker in self._pool:
            worker.stop()
        self._pool = []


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

    def run(self, jobs: Sequence[EvaluationJob]) -> Iterator[tuple[int, JobOutcome]]:
        """Submit jobs (one per CPU in flight) and yield outcomes as Ray reports them.

        A task still running at its job's time limit is cancelled (its worker killed) and
        reported failed.
        """
        waiting = deque(enumerate(jobs))
        pending: dict[Any, tuple[int, EvaluationJob, float]] = {}
        try:
            while waiting or pending:
                while waiting and len(pending) < self.workers:
                    position, job = waiting.popleft()
                    pending[self._remote.remote(job)] = (position, job, time.monotonic())
                deadlines = [started + job.time_limit for _, job, started in pending.values() if job.time_limit > 0]
                timeout = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
                done, _ = self._ray.wait(list(pending), num_returns=1, timeout=timeout)
                for reference in done:
                    position, _, _ = pending.pop(reference)
                    try:
                        outcome = self._ray.get(reference)
                    except self._ray.exceptions.RayError as error:
                        outcome = JobOutcome(None, error=f"ray task failed: {_first_line(error)}")
                    yield position, outcome
                now = time.monotonic()
                for reference, (position, job, started) in list(pending.items()):
                    if job.time_limit > 0 and now - started >= job.time_limit:
                        self._ray.cancel(reference, force=True)
                        del pending[reference]
                        yield position, timed_out(job, now - started)
        finally:
            for reference in pending:
                self._ray.cancel(reference, force=True)

    def close(self) -> None:
        """Shut down the local cluster this executor started (or disconnect from a joined one)."""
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
