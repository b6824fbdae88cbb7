"""bench verify on stores made by the harness: honest ones pass, every kind of tampering is named."""

from __future__ import annotations

from pathlib import Path

import pytest

from morphbench.design import DesignSpace
from morphbench.executors import InlineExecutor
from morphbench.registry import PROTOCOLS, TASKS
from morphbench.sim import SIM_VERSION
from morphbench.states import VerificationStatus
from morphbench.store import RunStore
from morphbench.harness import floating_point_kernels
from morphbench.verify import sample_records, statuses, verify_stores

from tests.verify._stores import MATCH_BUDGET, bench, make_store, run_ids, sql, uninstall

INLINE = ("--executor", "inline")


def _record(path: Path, run_id: str, index: int) -> tuple[str, str, float]:
    with RunStore(path, readonly=True) as store:
        record = next(r for r in store.evaluations(run_id) if r.index == index)
    return record.task, record.design, record.fitness


def _valid_change_of_fitness(design: str, fitness: float) -> str:
    """``design`` with one cell changed, still valid, scoring differently on Match-v0."""
    space, task = DesignSpace((5, 5)), TASKS.get("Match-v0")
    for position in range(len(design)):
        for digit in "1234":
            changed = design[:position] + digit + design[position + 1:]
            array = space.decode(changed)
            if space.validate(array) is None and task.fitness(array, 0)[0] != fitness:
                return changed
    raise AssertionError(f"no one-cell change of {design} changes its fitness")


def test_an_honest_store_is_verified_and_exits_0(match_store: Path, capsys) -> None:
    assert bench("verify", "--store", match_store, "--all", *INLINE) == 0
    out = capsys.readouterr().out
    assert f"checked {MATCH_BUDGET}, reproduced {MATCH_BUDGET}, differing 0" in out
    assert "2 run(s): 2 verified, 0 unverified, 0 failed" in out


def test_a_changed_fitness_is_named_with_both_values(match_store: Path, capsys) -> None:
    run_id = run_ids(match_store)["random/none"]
    task, design, fitness = _record(match_store, run_id, 4)
    sql(match_store, f"UPDATE evaluations SET fitness = fitness + 0.25 WHERE run_id = '{run_id}' AND idx = 4")
    assert bench("verify", "--store", match_store, "--all", *INLINE) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS run {run_id} {task} design {design}: recorded {fitness + 0.25!r}, replayed {fitness!r}" in out
    assert "1 verified, 0 unverified, 1 failed" in out


def test_a_changed_fitness_makes_a_fitness_driven_optimizer_diverge(match_store: Path) -> None:
    run_id = run_ids(match_store)["ga/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = 1.0 WHERE run_id = '{run_id}' AND idx = 0")
    [ga] = [v for v in verify_stores([match_store], InlineExecutor(), sample=0) if v.run.run_id == run_id]
    assert ga.status == VerificationStatus.FAILED
    assert any("replay diverged" in problem or "charged" in problem for problem in ga.problems), ga.problems


def test_a_replay_that_diverges_on_a_run_of_another_cpu_names_its_kernels(match_store: Path) -> None:
    run_id = run_ids(match_store)["ga/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = 1.0 WHERE run_id = '{run_id}' AND idx = 0")
    [here] = [v for v in verify_stores([match_store], InlineExecutor(), sample=0) if v.run.run_id == run_id]
    assert [p for p in here.problems if p.startswith("replay diverged")] and not any("CPU" in p for p in here.problems)
    sql(match_store, f"""UPDATE runs SET machine = json_set(machine, '$.simd', json('["X86_V2","X86_V4"]'))
                         WHERE run_id = '{run_id}'""")
    [elsewhere] = [v for v in verify_stores([match_store], InlineExecutor(), sample=0) if v.run.run_id == run_id]
    simd = "+".join(floating_point_kernels()["simd"])
    assert any(p.startswith("replay diverged") and f"(possible cause: another CPU's kernels (simd X86_V2+X86_V4 "
               f"recorded, {simd} here): an optimizer whose own arithmetic" in p for p in elsewhere.problems), \
        elsewhere.problems


def test_replays_in_two_processes_find_what_replays_in_this_one_find(match_store: Path, walker_store: Path) -> None:
    ga = run_ids(match_store)["ga/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = 1.0 WHERE run_id = '{ga}' AND idx = 0")
    stores = [match_store, walker_store]

    def findings(replay_workers: int) -> list[tuple[str, list[str], list[str], VerificationStatus]]:
        verifications = verify_stores(stores, InlineExecutor(), sample=1, replay_workers=replay_workers)
        return [(v.run.run_id, v.problems, v.notes, v.status) for v in verifications]

    apart = findings(replay_workers=2)
    assert apart == findings(replay_workers=1)
    assert [status for run_id, *_, status in apart if run_id == ga] == [VerificationStatus.FAILED]
    assert sum(status == VerificationStatus.VERIFIED for *_, status in apart) == len(apart) - 1


AIEA_SMALL = {"aiea.population": 3, "aiea.offspring": 3, "aiea.local": 1, "aiea.min_evaluated": 2}
"""An AIEA that screens its children with a few surrogate rollouts per generation."""


def test_an_optimizer_with_surrogate_rollouts_replays_them_as_recorded_and_a_changed_count_diverges(
        tmp_path: Path) -> None:
    store = make_store(tmp_path / "aiea.sqlite", ["aiea"], ["Walker-v0"], 7, optimizer_params=AIEA_SMALL)
    [verification] = verify_stores([store], InlineExecutor(), sample=0)
    assert verification.status == VerificationStatus.VERIFIED, verification.problems
    with RunStore(store, readonly=True) as opened:
        [run] = opened.runs()
        generation, rollouts, steps = opened.surrogate_rollouts(run.run_id)[0]
    assert rollouts > 0
    sql(store, f"UPDATE surrogate_rollouts SET steps = {steps + 1} WHERE run_id = '{run.run_id}' AND generation = {generation}")
    [verification] = verify_stores([store], InlineExecutor(), sample=0)
    assert verification.status == VerificationStatus.FAILED
    assert any(f"replay diverged: generation {generation} ran {rollouts} surrogate rollouts of {steps} steps, "
               f"the run recorded {rollouts} of {steps + 1}" in problem for problem in verification.problems)


def test_a_changed_design_is_named(match_store: Path, capsys) -> None:
    run_id = run_ids(match_store)["random/none"]
    _, design, fitness = _record(match_store, run_id, 2)
    changed = _valid_change_of_fitness(design, fitness)
    sql(match_store, f"UPDATE evaluations SET design = '{changed}' WHERE run_id = '{run_id}' AND idx = 2")
    assert bench("verify", "--store", match_store, "--all", *INLINE) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS run {run_id} Match-v0 design {changed}" in out
    assert f"proposed Match-v0 design {design}, which is not in the records" in out


def test_records_duplicated_beyond_the_budget_break_the_rules(match_store: Path, capsys) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(
        match_store,
        "CREATE TABLE copied AS SELECT * FROM evaluations",
        f"INSERT INTO copied SELECT run_id, task, idx + {MATCH_BUDGET}, generation, design, fitness, valid, seconds, "
        f"error, info, cpu_seconds FROM evaluations WHERE run_id = '{run_id}'",
        "DROP TABLE evaluations",
        "ALTER TABLE copied RENAME TO evaluations",
    )
    assert bench("verify", "--store", match_store, "--sample", "1", *INLINE) == 1
    out = capsys.readouterr().out
    assert f"PROBLEM run {run_id}: Match-v0 has {2 * MATCH_BUDGET} records, above the run's budget of {MATCH_BUDGET}" in out
    assert "is recorded 2 times (designs must be distinct per task)" in out


def test_an_edited_budget_no_longer_matches_the_run_id(match_store: Path) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(match_store, f"UPDATE runs SET budget = {MATCH_BUDGET - 2} WHERE run_id = '{run_id}'")
    [random] = [v for v in verify_stores([match_store], InlineExecutor(), sample=0) if v.run.run_id == run_id]
    assert any("not the hash of its recorded spec" in problem for problem in random.problems)
    assert any("above the run's budget" in problem for problem in random.problems)


def test_an_invalid_design_must_carry_the_penalty(tmp_path: Path, install_plugin) -> None:
    install_plugin(
        "invalid-first",
        {"morphbench.optimizers": {"invalid-first": "invalid_first:InvalidFirst"}},
        {"invalid_first": INVALID_FIRST},
    )
    path = make_store(tmp_path / "s.sqlite", ["invalid-first"], ["Match-v0"], 4)
    [honest] = verify_stores([path], InlineExecutor(), sample=None)
    assert honest.status == VerificationStatus.VERIFIED, honest.problems
    sql(path, "UPDATE evaluations SET fitness = 0.5 WHERE valid = 0")
    [tampered] = verify_stores([path], InlineExecutor(), sample=None)
    assert any(problem.endswith("is invalid but carries fitness 0.5, not the penalty -1.0") for problem in tampered.problems)
    sql(path, "UPDATE evaluations SET valid = 1, fitness = -1.0 WHERE valid = 0")
    [marked_valid] = verify_stores([path], InlineExecutor(), sample=None)
    assert any("is recorded valid but is invalid (design has no voxels)" in p for p in marked_valid.problems), marked_valid.problems


INVALID_FIRST = '''
import numpy as np

from morphbench import Candidate, Optimizer


class InvalidFirst(Optimizer):
    """An empty design first, then seeded random designs."""

    name = "invalid-first"

    def __init__(self, space, tasks, seed):
        super().__init__(space, tasks, seed)
        self.rng = np.random.default_rng(seed)
        self.first = True

    def ask(self):
        if self.first:
            self.first = False
            return [Candidate(self.tasks[0], np.zeros(self.space.shape, int))]
        return [Candidate(self.tasks[0], self.space.sample(self.rng, 1)[0])]

    def tell(self, results):
        pass
'''


def test_records_whose_protocol_is_gone_leave_the_run_unverified(tmp_path: Path, install_plugin, capsys) -> None:
    root = install_plugin(
        "constant-protocol",
        {"morphbench.protocols": {"constant": "constant_protocol:Constant"}},
        {"constant_protocol": CONSTANT_PROTOCOL},
    )
    path = make_store(tmp_path / "s.sqlite", ["random"], ["Walker-v0"], 2, "constant")
    assert bench("verify", "--store", path, *INLINE) == 0
    uninstall(root, "constant_protocol")
    capsys.readouterr()
    assert bench("verify", "--store", path, *INLINE) == 1
    out = capsys.readouterr().out
    assert "UNCHECKED run" in out and "protocol constant is not installed" in out
    assert "0 verified, 1 unverified, 0 failed" in out


CONSTANT_PROTOCOL = '''
from morphbench.evaluation import Evaluation
from morphbench.protocols.base import Protocol


class Constant(Protocol):
    """Fitness = number of voxels; no simulation."""

    name = "constant"

    def evaluate(self, task, design, seed):
        return Evaluation(float((design > 0).sum()), {"reset_seed": int(seed)})

    def cost(self, task):
        return 0
'''


def test_rtol_accepts_a_difference_that_bit_identity_refuses(match_store: Path) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = fitness * (1 + 1e-12) WHERE run_id = '{run_id}' AND idx = 0")
    assert bench("verify", "--store", match_store, "--all", "--no-replay", *INLINE) == 1
    assert bench("verify", "--store", match_store, "--all", "--no-replay", "--rtol", "1e-9", *INLINE) == 0


def _nudge_and_verify(store: Path, run_id: str, *changes: str) -> int:
    """Scale the run's first record by 1 + 1e-12 (another CPU's last digits), apply ``changes``,
    and verify the run's records; returns the exit status."""
    sql(store, f"UPDATE evaluations SET fitness = fitness * (1 + 1e-12) WHERE run_id = '{run_id}' AND idx = 0", *changes)
    return bench("verify", "--store", store, "--run", run_id, "--all", "--no-replay", *INLINE)


def test_a_sine_record_off_in_its_last_digits_is_refused_with_a_note_that_names_the_tolerance(
        walker_store: Path, capsys) -> None:
    run_id = run_ids(walker_store)["random/sine"]
    tolerance = PROTOCOLS.get("sine").cross_cpu_rtol
    assert _nudge_and_verify(walker_store, run_id) == 1
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("note: every differing fitness is within a relative 1.0e-12 of its record")
    assert last.endswith(f"--rtol {tolerance:g} accepts them")
    assert bench("verify", "--store", walker_store, "--run", run_id, "--all", "--no-replay", "--rtol", tolerance, *INLINE) == 0


def test_a_difference_larger_than_another_cpus_gets_no_note(walker_store: Path, capsys) -> None:
    run_id = run_ids(walker_store)["random/sine"]
    assert _nudge_and_verify(walker_store, run_id,
                             f"UPDATE evaluations SET fitness = fitness + 0.25 WHERE run_id = '{run_id}' AND idx = 1") == 1
    assert "note: every differing fitness" not in capsys.readouterr().out


def test_a_run_records_its_floating_point_kernels_and_verify_names_another_cpus(walker_store: Path, capsys) -> None:
    runs = run_ids(walker_store)
    with RunStore(walker_store, readonly=True) as store:
        recorded = next(run for run in store.runs() if run.run_id == runs["random/sine"]).provenance.machine
    here = floating_point_kernels()
    assert {name: recorded[name] for name in here} == here and here["simd"]
    other_cpu = """UPDATE runs SET machine = json_set(machine, '$.simd', json('["X86_V2","X86_V4"]'))"""
    kernels = f"another CPU's kernels (simd X86_V2+X86_V4 recorded, {'+'.join(here['simd'])} here)"
    assert _nudge_and_verify(walker_store, runs["random/sine"], other_cpu) == 1
    assert f"{kernels}, floating point may differ in the last digits: --rtol 1e-09 accepts another CPU's" in capsys.readouterr().out
    assert _nudge_and_verify(walker_store, runs["random/sine-es"], other_cpu) == 1
    out = capsys.readouterr().out
    assert f"{kernels}, sine-es records reproduce only on the kind of CPU they were made on" in out
    assert "note: every differing fitness" not in out


def test_the_sample_takes_each_tasks_best_first_and_depends_on_the_seed(match_store: Path) -> None:
    run_id = run_ids(match_store)["ga/none"]
    with RunStore(match_store, readonly=True) as store:
        records = store.evaluations(run_id)
    best = max(records, key=lambda r: r.fitness)
    samples = {seed: sample_records(run_id, records, 4, seed) for seed in range(6)}
    assert all(sample[0].fitness == best.fitness and len(sample) == 4 for sample in samples.values())
    assert len({tuple(r.index for r in sample) for sample in samples.values()}) > 1
    assert sample_records(run_id, records, 4, 3) == samples[3]
    assert len(sample_records(run_id, records, None)) == MATCH_BUDGET


def test_statuses_map_every_run_and_take_the_worst_of_two_stores(match_store_master: Path, match_store: Path) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(match_store, f"UPDATE evaluations SET fitness = -1 WHERE run_id = '{run_id}'")
    result = statuses(verify_stores([match_store_master, match_store], InlineExecutor(), sample=2))
    assert result[run_id] == VerificationStatus.FAILED
    assert set(result.values()) == {VerificationStatus.VERIFIED, VerificationStatus.FAILED}
    assert VerificationStatus.UNVERIFIED not in result.values()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--store", "missing.sqlite"], "missing.sqlite: no such store"),
        (["--store", "{store}", "--sample", "-1"], "--sample must be >= 0"),
        (["--store", "{store}", "--rtol", "-0.1"], "--rtol must be a finite number >= 0"),
        (["--store", "{store}", "--executor", "threads"], "unknown executor 'threads'"),
    ],
)
def test_bad_input_gets_one_line(argv: list[str], message: str, match_store: Path, capsys) -> None:
    assert bench("verify", *[a.replace("{store}", str(match_store)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_a_differing_record_names_the_versions_that_differ(match_store: Path, capsys) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(match_store,
        f"UPDATE evaluations SET fitness = fitness / 2 WHERE run_id = '{run_id}' AND idx = 1",
        f"""UPDATE runs SET task_versions = '{{"Match-v0":"0"}}', sim_version = '0' WHERE run_id = '{run_id}'""")
    assert bench("verify", "--store", match_store, "--all", *INLINE) == 1
    out = capsys.readouterr().out
    installed = TASKS.get("Match-v0").version
    assert (f"possible causes: simulator version 0 recorded, {SIM_VERSION} installed; "
            f"task Match-v0 version 0 recorded, {installed} installed") in out


def test_missing_provenance_is_a_problem(match_store: Path) -> None:
    run_id = run_ids(match_store)["random/none"]
    sql(match_store, f"UPDATE runs SET sim_version = 'unknown', task_versions = '{{}}', git_revision = '' WHERE run_id = '{run_id}'")
    [random] = [v for v in verify_stores([match_store], InlineExecutor(), sample=0) if v.run.run_id == run_id]
    assert {"no git revision recorded", "no simulator version recorded", "no task version recorded for Match-v0"} <= set(random.problems)


@pytest.mark.slow
def test_a_ppo_store_verifies_its_policies_and_names_a_missing_one(ppo_store: Path, capsys) -> None:
    assert bench("verify", "--store", ppo_store, "--all", *INLINE) == 0
    [run_id] = run_ids(ppo_store).values()
    _, design, _ = _record(ppo_store, run_id, 0)
    sql(ppo_store, f"DELETE FROM artifacts WHERE design = '{design}'")
    capsys.readouterr()
    assert bench("verify", "--store", ppo_store, "--all", *INLINE) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS run {run_id} Walker-v0 design {design}" in out and "(missing artifact policy.npz)" in out


def test_a_replay_that_proposes_an_unrecorded_invalid_design_diverges(tmp_path: Path, install_plugin) -> None:
    install_plugin(
        "invalid-first",
        {"morphbench.optimizers": {"invalid-first": "invalid_first:InvalidFirst"}},
        {"invalid_first": INVALID_FIRST},
    )
    path = make_store(tmp_path / "s.sqlite", ["invalid-first"], ["Match-v0"], 3)
    sql(path, "UPDATE evaluations SET design = '" + "1" * 24 + "3' WHERE valid = 0")
    [run] = verify_stores([path], InlineExecutor(), sample=0)
    assert f"replay diverged: Match-v0 design {'0' * 25} was proposed, which is not in the records" in run.problems


REPORTING = '''
import numpy as np
from morphbench import Candidate, Optimizer


class Reporting(Optimizer):
    """Random designs, reporting a diagnostic every generation."""

    name = "reporting"

    def __init__(self, space, tasks, seed):
        super().__init__(space, tasks, seed)
        self.rng = np.random.default_rng(seed)

    def ask(self):
        self.record({"draws": 2})
        return [Candidate(self.tasks[0], design) for design in self.space.sample(self.rng, 2)]

    def tell(self, results):
        self.record({"best": max(r.fitness for r in results)})
'''


def test_an_optimizer_that_reports_diagnostics_replays_without_writing(tmp_path: Path, install_plugin) -> None:
    install_plugin("reporting", {"morphbench.optimizers": {"reporting": "reporting:Reporting"}}, {"reporting": REPORTING})
    path = make_store(tmp_path / "s.sqlite", ["reporting"], ["Match-v0"], 6)
    with RunStore(path, readonly=True) as store:
        [run] = store.runs()
        assert len(store.diagnostics(run.run_id)) == 3
    [verified] = verify_stores([path], InlineExecutor(), sample=None)
    assert verified.status == VerificationStatus.VERIFIED, verified.problems


def test_an_edited_gait_is_named_although_the_fitness_reproduces(walker_store: Path, capsys) -> None:
    run_id = run_ids(walker_store)["random/sine-es"]
    sql(walker_store, f"UPDATE evaluations SET info = json_set(info, '$.gait.period', 9.5) WHERE run_id = '{run_id}' AND idx = 0")
    assert bench("verify", "--store", walker_store, "--all", *INLINE) == 1
    out = capsys.readouterr().out
    assert "(recorded info differs in gait)" in out
    assert "2 run(s): 1 verified, 0 unverified, 1 failed" in out


COUNT_TASK = '''
from morphbench.tasks.spec import DirectTask


class Count(DirectTask):
    def fitness(self, design, seed):
        return float((design > 0).sum()), {}


COUNT = Count("Count-v0", "voxels of the design", -1.0)
'''


def test_records_of_a_task_that_is_gone_leave_the_run_unverified(tmp_path: Path, install_plugin, capsys) -> None:
    root = install_plugin("count-task", {"morphbench.tasks": {"Count-v0": "count_task:COUNT"}}, {"count_task": COUNT_TASK})
    path = make_store(tmp_path / "s.sqlite", ["random"], ["Count-v0"], 3)
    assert bench("verify", "--store", path, *INLINE) == 0
    uninstall(root, "count_task")
    capsys.readouterr()
    assert bench("verify", "--store", path, *INLINE) == 1
    out = capsys.readouterr().out
    assert "task Count-v0 is not installed" in out and "optimizer not replayed: task Count-v0 not installed" in out
    assert "0 verified, 1 unverified, 0 failed" in out
