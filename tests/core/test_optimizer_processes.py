"""Optimizers in optimizer processes (``execute(optimizer_processes=N)``, ``bench run
--optimizer-processes N``): the records, diagnostics and surrogate rollouts are those of
optimizers in the command's process, a misbehaving optimizer fails its run with the same
reason, and a process that dies fails only the runs it held."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from morphbench.executors import InlineExecutor, ProcessExecutor
from morphbench.harness import SilentReporter, execute, plan_runs
from morphbench.store import RunStore

from tests.core.test_concurrent_runs import Events, table

ROBOTS = dict(optimizers=["ga", "bo", "aiea", "morphvae-h"], tasks=["Walker-v0"], seeds=[0], budget=12,
              protocol="sine", optimizer_params={
                  "ga.population": 4, "bo.population": 4, "aiea.population": 3, "aiea.offspring": 3,
                  "aiea.local": 1, "aiea.min_evaluated": 2, "bo.anchors": 200, "morphvae-h.population": 4,
                  "morphvae-h.updates_first": 2, "morphvae-h.updates_last": 4, "morphvae-h.latent_size": 8,
                  "morphvae-h.hidden_size": 8, "morphvae-h.embed_size": 8,
              })
"""Built-in optimizers whose own work is the kind optimizer processes are for: a GA, BO's GP
fits, AIEA's surrogate rollouts and diagnostics, MorphVAE's training (three generations each)."""


def _everything(path: Path) -> dict[str, tuple]:
    """Per run: the records table, the diagnostics and the surrogate rollouts."""
    records = table(path)
    with RunStore(path, readonly=True) as store:
        return {
            run_id: (rows, [(d.generation, d.task, d.data) for d in store.diagnostics(run_id)],
                     store.surrogate_rollouts(run_id))
            for run_id, rows in records.items()
        }


def _run(path: Path, processes: int, **specs) -> dict[str, tuple]:
    with RunStore(path) as store:
        execute(plan_runs(**specs), store, InlineExecutor(), optimizer_processes=processes)
    return _everything(path)


def test_built_in_optimizers_record_the_same_in_optimizer_processes(tmp_path: Path) -> None:
    here = _run(tmp_path / "here.sqlite", 0, **ROBOTS)
    there = _run(tmp_path / "there.sqlite", 2, **ROBOTS)
    assert there == here
    assert all(rows[0][0] == "finished" for rows, _, _ in here.values())
    assert any(rollouts for _, _, rollouts in here.values())
    assert any(diagnostics for _, diagnostics, _ in here.values())


@pytest.mark.parametrize("optimizer", ["raises-in-ask", "raises-in-tell", "wrong-type", "not-candidates",
                                       "unknown-task", "malformed", "repeater", "greedy", "invalid"])
def test_a_misbehaving_optimizer_fails_or_stalls_its_run_alike_in_a_process(
    optimizer: str, faulty_optimizers: None, tmp_path: Path
) -> None:
    specs = dict(optimizers=[optimizer, "random"], tasks=["Match-v0"], seeds=[0], budget=40)
    here = _run(tmp_path / "here.sqlite", 0, **specs)
    there = _run(tmp_path / "there.sqlite", 2, **specs)
    assert there == here


BROKEN = '''
import os

from paced_random import PacedRandom


class Dies(PacedRandom):
    """Its process dies in the second ask."""
    name = "dies"
    asked = 0

    def ask(self):
        self.asked += 1
        if self.asked == 2:
            os._exit(7)
        return super().ask()


class Unsendable(PacedRandom):
    """Answers with candidates that cannot leave the process."""
    name = "unsendable"

    def ask(self):
        candidates = super().ask()
        candidates[0].note = lambda: None
        return candidates


class Unbuildable(PacedRandom):
    """Cannot be constructed."""
    name = "unbuildable"

    def __init__(self, space, tasks, seed, **params):
        raise RuntimeError("no parts")
'''


@pytest.fixture
def broken(paced_random: None, install_plugin: Callable[..., Path]) -> None:
    install_plugin("broken-optimizers", {"morphbench.optimizers": {
        "dies": "broken_optimizers:Dies", "unsendable": "broken_optimizers:Unsendable",
        "unbuildable": "broken_optimizers:Unbuildable",
    }}, {"broken_optimizers": BROKEN})


def _reasons(path: Path) -> dict[str, tuple[str, str | None]]:
    with RunStore(path, readonly=True) as store:
        return {run.spec.optimizer: (run.status, run.reason) for run in store.runs()}


def test_a_process_that_dies_fails_its_runs_and_the_others_finish(broken: None, tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        execute(plan_runs(["dies", "random"], ["Match-v0"], [0, 1], 12), store, InlineExecutor(), optimizer_processes=2)
        runs = store.runs()
    by_optimizer = {(run.spec.optimizer, run.spec.seed): run for run in runs}
    for seed in (0, 1):
        died = by_optimizer[("dies", seed)]
        assert died.status == "failed"
        assert died.reason == "dies: the optimizer process died (exit code 7)"
    assert {by_optimizer[("random", seed)].status for seed in (0, 1)} == {"finished"}
    with RunStore(path, readonly=True) as store:
        assert all(len(store.evaluations(by_optimizer[("dies", seed)].run_id)) == 2 for seed in (0, 1))


def test_an_answer_that_cannot_be_sent_and_a_failed_construction_fail_their_runs(broken: None, tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        execute(plan_runs(["unsendable", "unbuildable", "random"], ["Match-v0"], [0], 12), store, InlineExecutor(),
                optimizer_processes=1)
    reasons = _reasons(path)
    assert reasons["unsendable"][0] == "failed"
    assert reasons["unsendable"][1].startswith("unsendable's answer could not be sent from its optimizer process:")
    assert reasons["unbuildable"][0] == "failed"
    assert reasons["unbuildable"][1].startswith("unbuildable could not be constructed:")
    assert "RuntimeError: no parts" in reasons["unbuildable"][1]
    assert reasons["random"] == ("finished", None)


class _StopAfter(SilentReporter):
    """Stops the command (as Ctrl-C does) at its ``records``-th recorded evaluation."""

    def __init__(self, records: int) -> None:
        self.left = records

    def progress(self, run_id, done, best) -> None:
        self.left -= 1
        if self.left == 0:
            raise KeyboardInterrupt


def test_runs_begun_in_this_process_resume_in_optimizer_processes_as_if_never_stopped(tmp_path: Path) -> None:
    specs = {**ROBOTS, "optimizers": ["ga", "bo", "aiea"], "optimizer_params": {
        key: value for key, value in ROBOTS["optimizer_params"].items() if not key.startswith("morphvae-h.")}}
    whole = _run(tmp_path / "whole.sqlite", 0, **specs)
    path = tmp_path / "resumed.sqlite"
    with RunStore(path) as store, pytest.raises(KeyboardInterrupt):
        execute(plan_runs(**specs), store, InlineExecutor(), _StopAfter(16))
    assert sum(len(rows) - 1 for rows, _, _ in _everything(path).values()) == 16
    assert _run(path, 2, **specs) == whole


def test_no_more_runs_are_open_than_workers_and_optimizer_processes(
    tmp_path: Path, paced_random: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MORPHBENCH_TEST_TELL_SECONDS", "0.02")
    events = Events()
    specs = plan_runs(["paced-random"], ["Match-v0"], list(range(16)), 8, optimizer_params={"batch": 1})
    with RunStore(tmp_path / "s.sqlite") as store, ProcessExecutor(2) as executor:
        summaries = execute(specs, store, executor, events, optimizer_processes=2)
    assert [s.status for s in summaries] == ["finished"] * 16
    assert 3 <= events.most_open() <= 4
