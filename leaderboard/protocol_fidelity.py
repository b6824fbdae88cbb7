"""The protocol-fidelity study's analysis: how closely each protocol ranks designs like a reference.

Input: run stores made by ``bench study run`` (runs of the ``study-sample`` stand-in optimizer,
one per task and protocol, each scoring a fixed design sample). For every task and protocol it
reports, against the reference protocol (the paper's PPO preset) on the designs both scored:

* Spearman's rho and Kendall's tau-b, each with a 95 % percentile-bootstrap interval over
  designs (paired resampling, :data:`BOOTSTRAP_RESAMPLES` resamples from a fixed seed, so the
  report is the same every time it is built);
* top-k overlap: the share of the reference's k best designs among the protocol's k best;
* the protocol's fitness spread over all the designs it scored (standard deviation and range):
  a protocol under which every design scores alike cannot rank them;
* its cost: mean CPU seconds (the worker's time per evaluation) and environment steps per design.

Records are read through :class:`morphbench.store.RunStore` (schema and types checked); the
protocol of a run is identified by the caller's labels, since the same protocol may appear with
several parameter sets (``ppo`` at its default and as the paper preset). Each row of the table
also carries what the study's runs recorded of the protocol (its registry name and its
parameters as canonical JSON, as :class:`morphbench.leaderboard.loading.ComparisonKey` holds
them), the task version and the simulator version, so that a leaderboard can find the row of
exactly the protocol, task and simulator its runs used.

The study's result ships with the package (:data:`SHIPPED_STUDY`, written by ``bench study
report`` and copied here); :func:`load_study` reads it, or another study file, for the
leaderboard's tables. Two rules turn a row into a verdict, each defined once here:
:data:`AGREEMENT_THRESHOLD` (:func:`discriminates`) and :data:`DEFAULT_SPEARMAN_BAR`
(:func:`is_close`); a third turns the study into the default protocol (:func:`evidence_default`,
which :data:`morphbench.harness.DEFAULT_PROTOCOL` is tested to follow).
"""

from __future__ import annotations

import html
import importlib.resources
import json
import math
import os
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from morphbench.leaderboard.loading import UNKNOWN_VERSION, ComparisonKey
from morphbench.store import RunStore, canonical_json

BOOTSTRAP_RESAMPLES = 2000
"""Resamples of each bootstrap interval."""
BOOTSTRAP_SEED = 0
"""Seed of the bootstrap: intervals are identical whenever the report is rebuilt."""
TOP_K = 5
"""k of the top-k overlap."""
INTERVAL = 0.95
"""Coverage of the bootstrap intervals."""
ENV_STEPS_KEY = "env_steps"
"""The ``info`` key where protocols record the environment steps of an evaluation."""
STUDY_OPTIMIZER = "study-sample"
"""The stand-in optimizer whose runs hold the study's scores."""

AGREEMENT_THRESHOLD = 0.0
"""A task does not discriminate under a protocol when the study's Spearman lower bound is at or below
this: the interval then holds no agreement at all, so there is no evidence the protocol ranks the
task's designs as the paper preset does, and a leaderboard column of that task ranks noise."""
DEFAULT_SPEARMAN_BAR = 0.5
"""Spearman's rho a protocol must reach against the paper preset on a task to count as close there:
half-way from no agreement to the same order, the level at which the top designs of one ranking are
mostly near the top of the other, which is what an optimizer comparison needs; the default protocol
is the cheapest one that is close on most tasks."""
SHIPPED_STUDY = "protocol_fidelity.json"
"""The study's current result, a file of the package ``morphbench.leaderboard`` (``bench study report``'s JSON)."""
STUDY_FORMAT = 1
"""Version of the study file's layout (:func:`write_report`, :func:`load_study`)."""
MAX_STUDY_BYTES = 10_000_000
"""Largest study file read; a genuine one has a row per task and protocol."""

Labeller = Callable[[str, Mapping[str, Any]], "str | None"]
ResultFree = Callable[[str], "Collection[str]"]
"""Protocol name -> the parameters that never change a fitness (what an evaluation keeps, its time
limit): the study leaves them out of a row's identity, so its agreement holds for runs that set
them otherwise. ``bench study`` gives each protocol's ``result_free``."""


def _identity_params(params: Mapping[str, Any], result_free: Collection[str]) -> str:
    """``params`` without the result-free names, as canonical JSON."""
    return canonical_json({name: value for name, value in params.items() if name not in result_free})
"""Maps a run's (protocol, protocol parameters) to the study's label of it, or ``None`` to skip the run."""


@dataclass(frozen=True, kw_only=True)
class StudyIdentity:
    """What a study's scores of one protocol on one task were measured under.

    Attributes:
        protocol_name: the protocol's registry name (a :class:`ComparisonKey`'s ``protocol``).
        protocol_params: its parameters as canonical JSON, as the runs recorded them, without the
            result-free ones (a key's ``protocol_params`` once those are left out).
        task_version: the task version the runs recorded.
        sim_version: the simulator version they recorded (a key's ``sim_version``).
        result_free: the parameters left out of ``protocol_params`` (sorted; see :data:`ResultFree`).
        cpu_measured: True when the cost figure (``seconds``) is CPU time, False when it is the wall
            time of evaluations recorded without their CPU time (stores of schema 2 and older).
    """

    protocol_name: str = ""
    protocol_params: str = "{}"
    task_version: str = UNKNOWN_VERSION
    sim_version: str = UNKNOWN_VERSION
    result_free: tuple[str, ...] = ()
    cpu_measured: bool = False


@dataclass(frozen=True, kw_only=True)
class Scores(StudyIdentity):
    """What one protocol recorded for the designs of one task (and, inherited, what under).

    Attributes:
        fitness: design digits -> fitness (valid, successful evaluations only).
        seconds: mean worker CPU seconds per evaluation (wall seconds unless ``cpu_measured``).
        env_steps: mean environment steps per evaluation, or ``None`` when not recorded.
    """

    fitness: dict[str, float]
    seconds: float
    env_steps: float | None


@dataclass(frozen=True, kw_only=True)
class Agreement(StudyIdentity):
    """One protocol against the reference on one task (``None`` where it cannot be computed), and
    (inherited) what it was measured under.

    Attributes:
        task: the task.
        protocol: the protocol's label.
        designs: designs the protocol scored.
        common: designs both it and the reference scored (the correlations' sample).
        spearman, spearman_low, spearman_high: Spearman's rho and its bootstrap interval.
        kendall, kendall_low, kendall_high: Kendall's tau-b and its bootstrap interval.
        top_overlap: share of the reference's top-k among the protocol's top-k (k = min(TOP_K, common)).
        spread_std: standard deviation of the protocol's fitness over its designs.
        spread_range: max minus min of that fitness.
        seconds: mean CPU seconds per design (wall seconds unless ``cpu_measured``).
        env_steps: mean environment steps per design.
    """

    task: str
    protocol: str
    designs: int
    common: int
    spearman: float | None
    spearman_low: float | None
    spearman_high: float | None
    kendall: float | None
    kendall_low: float | None
    kendall_high: float | None
    top_overlap: float | None
    spread_std: float
    spread_range: float
    seconds: float
    env_steps: float | None

    def matches(self, key: ComparisonKey, task: str, task_version: str) -> bool:
        """True when this row measured the protocol, parameters and simulator of ``key`` on this
        task version (parameters compared without the row's result-free ones)."""
        try:
            params = _identity_params(json.loads(key.protocol_params), self.result_free)
        except (TypeError, ValueError, AttributeError):
            return False
        return (self.protocol_name, self.protocol_params, self.sim_version, self.task, self.task_version) == (
            key.protocol, params, key.sim_version, task, task_version)


def read_scores(
    paths: Sequence[str | os.PathLike[str]], label: Labeller, result_free: ResultFree | None = None
) -> dict[tuple[str, str], Scores]:
    """The study's scores in ``paths``, by (task, protocol label).

    ``result_free`` names, per protocol, the parameters left out of the rows' identities.

    Raises:
        morphbench.store.StoreError: a file is not a readable run store.
        ValueError: two runs give the same (task, label) different fitness for one design, or
            recorded different protocol parameters, task versions or simulator versions.
    """
    fitness: dict[tuple[str, str], dict[str, float]] = {}
    seconds: dict[tuple[str, str], list[float]] = {}
    cpu: dict[tuple[str, str], list[float | None]] = {}
    steps: dict[tuple[str, str], list[float]] = {}
    identities: dict[tuple[str, str], tuple[str, str, str, str]] = {}
    free: dict[tuple[str, str], tuple[str, ...]] = {}
    for path in paths:
        with RunStore(path, readonly=True) as store:
            for run in store.runs():
                if run.spec.optimizer != STUDY_OPTIMIZER:
                    continue
                name = label(run.spec.protocol, run.spec.protocol_params)
                if name is None:
                    continue
                ignored = tuple(sorted(result_free(run.spec.protocol))) if result_free is not None else ()
                for task in run.spec.tasks:
                    free[(task, name)] = ignored
                    identity = (run.spec.protocol, _identity_params(run.spec.protocol_params, ignored),
                                run.provenance.task_versions.get(task, UNKNOWN_VERSION),
                                run.provenance.sim_version or UNKNOWN_VERSION)
                    known_identity = identities.setdefault((task, name), identity)
                    if known_identity != identity:
                        raise ValueError(
                            f"{path}: run {run.run_id} scored {task} under {name} with protocol {identity[0]} "
                            f"{identity[1]}, task version {identity[2]}, simulator {identity[3]}; another run with "
                            f"{known_identity[0]} {known_identity[1]}, task version {known_identity[2]}, simulator "
                            f"{known_identity[3]}: report such runs from separate stores"
                        )
                for record in store.evaluations(run.run_id):
                    if not record.valid or record.error is not None:
                        continue
                    key = (record.task, name)
                    known = fitness.setdefault(key, {})
                    if record.design in known and known[record.design] != record.fitness:
                        raise ValueError(
                            f"{path}: {record.task} design {record.design} under {name} has fitness "
                            f"{record.fitness} here and {known[record.design]} in another run"
                        )
                    if record.design not in known:
                        known[record.design] = record.fitness
                        seconds.setdefault(key, []).append(record.seconds)
                        cpu.setdefault(key, []).append(record.cpu_seconds)
                        value = record.info.get(ENV_STEPS_KEY)
                        if isinstance(value, int | float) and not isinstance(value, bool):
                            steps.setdefault(key, []).append(float(value))
    return {
        key: Scores(
            fitness=values,
            seconds=float(np.mean(cpu[key] if None not in cpu[key] else seconds[key])),
            cpu_measured=None not in cpu[key], result_free=free[key],
            env_steps=float(np.mean(steps[key])) if len(steps.get(key, [])) == len(values) else None,
            protocol_name=identities[key][0], protocol_params=identities[key][1],
            task_version=identities[key][2], sim_version=identities[key][3],
        )
        for key, values in fitness.items()
    }


def _correlations(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spearman's rho and Kendall's tau-b of each row pair of ``x`` and ``y`` (shape ``(m, n)``).

    Vectorised over rows (the bootstrap's resamples): rho is the Pearson correlation of the
    average ranks, tau-b the sum of concordance signs over pairs divided by the geometric mean
    of the untied pairs, exactly as scipy's ``spearmanr`` and ``kendalltau`` (tested). NaN
    where a row is constant.
    """
    rx, ry = stats.rankdata(x, axis=1), stats.rankdata(y, axis=1)
    rx, ry = rx - rx.mean(axis=1, keepdims=True), ry - ry.mean(axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = (rx * ry).sum(axis=1) / np.sqrt((rx * rx).sum(axis=1) * (ry * ry).sum(axis=1))
        sx = np.sign(x[:, :, None] - x[:, None, :])
        sy = np.sign(y[:, :, None] - y[:, None, :])
        tau = (sx * sy).sum(axis=(1, 2)) / np.sqrt((sx * sx).sum(axis=(1, 2)) * (sy * sy).sum(axis=(1, 2)))
    return rho, tau


def _interval(values: np.ndarray) -> tuple[float | None, float | None]:
    finite = values[np.isfinite(values)]
    if finite.size < BOOTSTRAP_RESAMPLES // 2:
        return None, None
    tail = (1.0 - INTERVAL) / 2.0 * 100.0
    low, high = np.percentile(finite, [tail, 100.0 - tail])
    return float(low), float(high)


def _finite(value: float) -> float | None:
    return None if math.isnan(value) else value


def agreement(task: str, protocol: str, scores: Scores, reference: Scores | None) -> Agreement:
    """``scores`` against ``reference`` on the designs both scored (see :class:`Agreement`)."""
    values = np.array(list(scores.fitness.values()))
    common = sorted(set(scores.fitness) & set(reference.fitness)) if reference is not None else []
    rho = tau = None
    rho_ci = tau_ci = (None, None)
    overlap = None
    if reference is not None and len(common) >= 3:
        x = np.array([reference.fitness[d] for d in common])
        y = np.array([scores.fitness[d] for d in common])
        rho_value, tau_value = _correlations(x[None, :], y[None, :])
        rho, tau = _finite(float(rho_value[0])), _finite(float(tau_value[0]))
        rng = np.random.default_rng(BOOTSTRAP_SEED)
        resamples = rng.integers(0, len(common), (BOOTSTRAP_RESAMPLES, len(common)))
        boot_rho, boot_tau = _correlations(x[resamples], y[resamples])
        rho_ci, tau_ci = _interval(boot_rho), _interval(boot_tau)
        k = min(TOP_K, len(common))
        order = sorted(range(len(common)), key=lambda i: (-x[i], common[i]))[:k]
        mine = sorted(range(len(common)), key=lambda i: (-y[i], common[i]))[:k]
        overlap = len(set(order) & set(mine)) / k
    return Agreement(
        task=task, protocol=protocol, designs=len(values), common=len(common),
        spearman=rho, spearman_low=rho_ci[0], spearman_high=rho_ci[1],
        kendall=tau, kendall_low=tau_ci[0], kendall_high=tau_ci[1],
        top_overlap=overlap, spread_std=float(np.std(values)), spread_range=float(np.ptp(values)),
        seconds=scores.seconds, env_steps=scores.env_steps,
        **{f.name: getattr(scores, f.name) for f in fields(StudyIdentity)},
    )


def study_table(scores: Mapping[tuple[str, str], Scores], protocols: Sequence[str], reference: str) -> list[Agreement]:
    """One :class:`Agreement` per (task, protocol) present, tasks sorted, protocols in the given order."""
    tasks = sorted({task for task, _ in scores})
    return [
        agreement(task, protocol, scores[(task, protocol)], scores.get((task, reference)))
        for task in tasks
        for protocol in protocols
        if (task, protocol) in scores
    ]


def _number(value: float | None, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _with_interval(value: float | None, low: float | None, high: float | None) -> str:
    if value is None:
        return "n/a"
    if low is None or high is None:
        return f"{value:.2f}"
    return f"{value:.2f} [{low:.2f}, {high:.2f}]"


def markdown_table(rows: Sequence[Agreement], reference: str) -> str:
    """The study's table as Markdown, one block of rows per task."""
    lines = [
        f"| task | protocol | designs | vs {reference}: n | Spearman [95 % CI] | Kendall [95 % CI] | top-{TOP_K} overlap "
        "| fitness sd | fitness range | CPU s / design | env steps / design |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row.task} | {row.protocol} | {row.designs} | {row.common} "
            f"| {_with_interval(row.spearman, row.spearman_low, row.spearman_high)} "
            f"| {_with_interval(row.kendall, row.kendall_low, row.kendall_high)} "
            f"| {_number(row.top_overlap)} | {row.spread_std:.3f} | {row.spread_range:.3f} "
            f"| {row.seconds:.2f}{'' if row.cpu_measured else ' (wall)'} "
            f"| {'n/a' if row.env_steps is None else f'{row.env_steps:,.0f}'} |"
        )
    return "\n".join(lines) + "\n"


def figure(scores: Mapping[tuple[str, str], Scores], protocols: Sequence[str], reference: str) -> Any:
    """Fitness under each protocol against the reference's, one panel per task (a matplotlib Figure)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    tasks = sorted({task for task, _ in scores})
    columns = 3
    rows = max(1, math.ceil(len(tasks) / columns))
    fig = Figure(figsize=(4.2 * columns, 3.6 * rows), layout="constrained")
    axes = fig.subplots(rows, columns, squeeze=False).ravel()
    markers = "osD^v<>"
    for ax, task in zip(axes, tasks, strict=False):
        ref = scores.get((task, reference))
        ax.set_title(task)
        ax.set_xlabel(f"fitness under {reference}")
        ax.set_ylabel("fitness under the cheap protocol")
        if ref is None:
            ax.text(0.5, 0.5, f"no {reference} scores yet", ha="center", va="center", transform=ax.transAxes)
            continue
        for index, protocol in enumerate(p for p in protocols if p != reference):
            mine = scores.get((task, protocol))
            if mine is None:
                continue
            common = sorted(set(mine.fitness) & set(ref.fitness))
            ax.scatter(
                [ref.fitness[d] for d in common], [mine.fitness[d] for d in common],
                marker=markers[index % len(markers)], label=protocol, alpha=0.8, s=24,
            )
        ax.legend(fontsize="small")
    for ax in axes[len(tasks):]:
        ax.set_visible(False)
    return fig


def study_data(rows: Sequence[Agreement], reference: str) -> dict[str, Any]:
    """The study's table as the JSON data of ``protocol-fidelity.json`` (what :func:`load_study` reads)."""
    return {"format": STUDY_FORMAT, "reference": reference, "interval": INTERVAL,
            "bootstrap_resamples": BOOTSTRAP_RESAMPLES, "rows": [asdict(row) for row in rows]}


_TEXT_FIELDS = ("task", "protocol", "protocol_name", "protocol_params", "task_version", "sim_version")
_COUNT_FIELDS = ("designs", "common")
_OPTIONAL_NUMBERS = ("spearman", "spearman_low", "spearman_high", "kendall", "kendall_low", "kendall_high",
                     "top_overlap", "env_steps")
_NUMBERS = ("spread_std", "spread_range", "seconds")


@dataclass(frozen=True)
class Study:
    """A protocol-fidelity study's result, as the leaderboard reads it.

    Attributes:
        reference: the label of the protocol every row was compared with (the paper preset).
        rows: one :class:`Agreement` per task and protocol.
        source: where it was read from (for the tables' notes).
    """

    reference: str
    rows: tuple[Agreement, ...]
    source: str

    def find(self, key: ComparisonKey, task: str, task_version: str) -> Agreement | None:
        """The row of exactly ``key``'s protocol, parameters and simulator on this task version, or ``None``."""
        return next((row for row in self.rows if row.matches(key, task, task_version)), None)


def load_study(path: str | os.PathLike[str] | None = None) -> Study:
    """Read a study file (``bench study report``'s ``protocol-fidelity.json``); the shipped one by default.

    Raises:
        ValueError: the file cannot be read or is not a study of this format (names the file and the problem).
    """
    if path is None:
        resource = importlib.resources.files("morphbench.leaderboard").joinpath(SHIPPED_STUDY)
        source, opener = f"the shipped study ({SHIPPED_STUDY})", resource.open
    else:
        source, opener = Path(path).name, Path(path).open
    try:
        with opener("rb") as handle:
            raw = handle.read(MAX_STUDY_BYTES + 1)
    except OSError as error:
        raise ValueError(f"{source}: cannot read the protocol-fidelity study ({error.strerror or error})") from None
    if len(raw) > MAX_STUDY_BYTES:
        raise ValueError(f"{source}: a protocol-fidelity study is at most {MAX_STUDY_BYTES} bytes")
    try:
        data = json.loads(raw, parse_constant=_refuse_json_constant)
    except (ValueError, RecursionError) as error:
        raise ValueError(f"{source}: not a protocol-fidelity study ({type(error).__name__}: not JSON data); "
                         "write one with `bench study report`") from None
    if not isinstance(data, dict) or data.get("format") != STUDY_FORMAT or not isinstance(data.get("rows"), list) \
            or not isinstance(data.get("reference"), str):
        raise ValueError(f"{source}: not a protocol-fidelity study of format {STUDY_FORMAT} (an object with "
                         "format, reference and rows); write one with `bench study report`")
    rows = []
    for number, item in enumerate(data["rows"]):
        try:
            rows.append(_study_row(item))
        except (TypeError, ValueError, KeyError) as error:
            raise ValueError(f"{source}: row {number} is malformed ({error})") from None
    seen: set[tuple[str, ...]] = set()
    for row in rows:
        identity = (row.protocol_name, row.protocol_params, row.sim_version, row.task, row.task_version)
        if identity in seen:
            raise ValueError(f"{source}: two rows for {row.task} version {row.task_version} under {row.protocol_name} "
                             f"{row.protocol_params}, simulator {row.sim_version}")
        seen.add(identity)
    return Study(data["reference"], tuple(rows), source)


def _refuse_json_constant(name: str) -> float:
    raise ValueError(f"JSON constant {name} is not data")


def _study_row(item: Any) -> Agreement:
    """One row of a study file, every field checked (``ValueError``/``TypeError``/``KeyError`` naming it)."""
    if not isinstance(item, dict):
        raise TypeError("not an object")
    values: dict[str, Any] = {}
    for name in _TEXT_FIELDS:
        if not isinstance(item[name], str):
            raise TypeError(f"{name} is not text")
        values[name] = item[name]
    values["protocol_params"] = canonical_json(json.loads(values["protocol_params"]))
    for name in _COUNT_FIELDS:
        if isinstance(item[name], bool) or not isinstance(item[name], int) or item[name] < 0:
            raise ValueError(f"{name} is not a count")
        values[name] = item[name]
    for name in (*_OPTIONAL_NUMBERS, *_NUMBERS):
        value = item[name] if name in _NUMBERS else item.get(name)
        if value is None and name in _OPTIONAL_NUMBERS:
            values[name] = None
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name} is not a finite number")
        values[name] = float(value)
    free = item.get("result_free", [])
    if not isinstance(free, list) or not all(isinstance(name, str) for name in free):
        raise TypeError("result_free is not a list of names")
    values["result_free"] = tuple(sorted(free))
    cpu_measured = item.get("cpu_measured", False)
    if not isinstance(cpu_measured, bool):
        raise TypeError("cpu_measured is not true or false")
    values["cpu_measured"] = cpu_measured
    return Agreement(**values)


def discriminates(row: Agreement | None) -> bool | None:
    """Whether the protocol of ``row`` discriminates designs on its task (:data:`AGREEMENT_THRESHOLD`).

    ``None`` when not measured (no row, or the reference scored too few designs for a correlation);
    ``False`` when the correlation was measured but its lower bound is at or below the threshold (or
    there is no interval: no evidence of agreement either).
    """
    if row is None or row.spearman is None:
        return None
    return row.spearman_low is not None and row.spearman_low > AGREEMENT_THRESHOLD


def is_close(row: Agreement | None) -> bool:
    """True when the protocol of ``row`` ranks its task's designs close to the reference (:data:`DEFAULT_SPEARMAN_BAR`)."""
    return row is not None and row.spearman is not None and row.spearman >= DEFAULT_SPEARMAN_BAR


def evidence_default(study: Study) -> str | None:
    """The protocol the study's evidence makes the default: the cheapest of those that rank designs
    close to the reference on most of the study's tasks (more than half of them), or ``None``
    when no protocol does.

    On a task, a protocol counts when it is close (:func:`is_close`: rho reaches
    :data:`DEFAULT_SPEARMAN_BAR`) and discriminates (:func:`discriminates`: the interval's lower
    bound is above :data:`AGREEMENT_THRESHOLD`): the same evidence every leaderboard table shows
    under its task columns, so the default's own tables mark at most a minority of their columns
    as noise. A task the reference has not scored does not count. "Cheapest" is the fewest
    environment steps per design, the mean over the protocol's rows: the count the study records
    for every evaluation, the same on any machine (CPU seconds follow it, but depend on the
    machine and, for evaluations recorded before store schema 3, are wall times). Ties keep the
    study's order.
    """
    tasks = {row.task for row in study.rows}
    best: tuple[float, str] | None = None
    for protocol in dict.fromkeys(row.protocol for row in study.rows if row.protocol != study.reference):
        rows = [row for row in study.rows if row.protocol == protocol]
        steps = [row.env_steps for row in rows if row.env_steps is not None]
        if 2 * len(_supporting(rows)) <= len(tasks) or not steps:
            continue
        cost = float(np.mean(steps))
        if best is None or cost < best[0]:
            best = (cost, protocol)
    return None if best is None else best[1]


def _supporting(rows: Sequence[Agreement]) -> list[str]:
    """The tasks of ``rows`` on which the protocol is close to the reference and discriminates."""
    return [row.task for row in rows if is_close(row) and discriminates(row) is True]


def evidence_sentence(study: Study) -> str:
    """One sentence: which protocol the rule of :func:`evidence_default` chooses, and on which tasks it counts."""
    chosen = evidence_default(study)
    tasks = sorted({row.task for row in study.rows})
    rule = (f"the cheapest protocol, in environment steps per design, whose Spearman against {study.reference} "
            f"reaches {DEFAULT_SPEARMAN_BAR} with a lower bound above {AGREEMENT_THRESHOLD:g} on most tasks")
    if chosen is None:
        return f"No protocol meets the default's rule ({rule}) on most of the {len(tasks)} tasks."
    supporting = _supporting([row for row in study.rows if row.protocol == chosen])
    return (f"The default by the rule ({rule}): {chosen}, on {len(supporting)} of {len(tasks)} tasks "
            f"({', '.join(supporting)}).")


def write_report(
    paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str], label: Labeller,
    protocols: Sequence[str], reference: str, result_free: ResultFree | None = None,
) -> list[Path]:
    """Write ``protocol-fidelity.md``, ``.json`` and ``.png`` into ``out``; return their paths."""
    scores = read_scores(paths, label, result_free)
    rows = study_table(scores, protocols, reference)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    markdown = folder / "protocol-fidelity.md"
    markdown.write_text(
        f"# Protocol fidelity against {html.escape(reference)}\n\n"
        f"Rank agreement with {reference} on the designs both scored; bootstrap intervals from "
        f"{BOOTSTRAP_RESAMPLES} paired resamples (seed {BOOTSTRAP_SEED}); n/a where fewer than 3 "
        "common designs or a constant fitness.\n\n" + markdown_table(rows, reference)
        + "\n" + evidence_sentence(Study(reference, tuple(rows), markdown.name)) + "\n"
    )
    data = folder / "protocol-fidelity.json"
    data.write_text(json.dumps(study_data(rows, reference), indent=1, sort_keys=True) + "\n")
    picture = folder / "protocol-fidelity.png"
    figure(scores, protocols, reference).savefig(picture, dpi=110, metadata={"Software": None})
    return [markdown, data, picture]
