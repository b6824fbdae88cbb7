"""The MorphVAE paper's claims checked on reference tables written with hand-chosen fitness: a claim
holds only with every method it needs, one competitor ahead contradicts it at once, and a table
that lacks methods, or has them on fewer than five seeds, leaves it undecided."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pytest

from morphbench.leaderboard.claims import (
    COMPETITORS,
    MORPHVAE_B,
    MORPHVAE_H,
    MORPHVAE_H_ALONE,
    ClaimTable,
    Verdict,
    check_claims,
)
from morphbench.leaderboard.loading import load_stores
from morphbench.reference import REFERENCE_PLAN, PlannedMethod
from tests.leaderboard.conftest import write_run
from tests.verify._stores import bench

SEEDS = (0, 1, 2, 3, 4)
NEARLY_ONE_DESIGN = ["1" * 25, "1" * 24 + "2", "1" * 24 + "3", "1" * 24 + "4"]
"""Four designs one cell apart: a run cannot evaluate one design twice."""


def write_method(path: Path, method: PlannedMethod, level: float | dict[str, float], seeds: Sequence[int] = SEEDS,
                 spread: float = 0.1, designs: Sequence[str] | None = None, steps: Sequence[float] = (3, 2, 1, 0),
                 tasks: Sequence[str] = REFERENCE_PLAN.tasks) -> None:
    """Runs of a planned method on ``tasks``: run of seed s scores ``level + spread * s`` on a task
    (``level`` per task, or one for all) minus each of ``steps``, one evaluation per step."""
    levels = level if isinstance(level, dict) else dict.fromkeys(tasks, level)
    groups = [tuple(tasks)] if method.shared else [(task,) for task in tasks]
    for tasks in groups:
        for seed in seeds:
            fitness = {task: [levels[task] + spread * seed - step for step in steps] for task in tasks}
            chosen = None if designs is None else {task: list(designs) for task in tasks}
            write_run(path, method.optimizer, fitness, seed=seed, designs=chosen)


def checks(path: Path) -> dict[int, object]:
    dataset = load_stores([path])
    (key,) = dataset.keys()
    return {check.claim.number: check for check in check_claims(ClaimTable(key, dataset.runs_of(key)))}


def verdicts(check) -> dict[str, Verdict]:
    return {finding.scope: finding.verdict for finding in check.findings}


def test_one_competitor_ahead_contradicts_the_claim_even_in_a_partial_table(tmp_path: Path) -> None:
    store = tmp_path / "partial.sqlite"
    write_method(store, MORPHVAE_H, 5.0)
    write_method(store, PlannedMethod("random"), {**dict.fromkeys(REFERENCE_PLAN.tasks, 1.0), "Carrier-v0": 9.0})
    first = checks(store)[1]
    assert first.verdict == Verdict.CONTRADICTED
    assert verdicts(first) == {"Carrier-v0": Verdict.CONTRADICTED, "Pusher-v0": Verdict.UNDECIDED,
                               "Climber-v0": Verdict.UNDECIDED, "UpStepper-v0": Verdict.UNDECIDED}
    carrier = first.findings[0].evidence
    assert "below 0.5: random 0.00 [0.00, 0.00]" in carrier and "not yet in the table: ga, bo" in carrier


def test_comparisons_on_fewer_than_five_seeds_are_shown_but_decide_nothing(tmp_path: Path) -> None:
    store = tmp_path / "thin.sqlite"
    seeds = (0, 1, 2)  # every pair in one order: a bootstrap over three runs gives [0, 0]
    write_method(store, MORPHVAE_H, 1.0, seeds=seeds)
    write_method(store, PlannedMethod("random"), 9.0, seeds=seeds)
    first = checks(store)[1]
    assert first.verdict == Verdict.UNDECIDED
    assert "on fewer than 5 seeds, not counted: random 0.00 [0.00, 0.00]" in first.findings[0].evidence


def test_the_first_claims_hold_only_when_every_competitor_is_beaten(tmp_path: Path) -> None:
    store = tmp_path / "table.sqlite"
    write_method(store, MORPHVAE_H, 20.0)
    for rank, competitor in enumerate(COMPETITORS):
        write_method(store, competitor, 1.0 + rank)
    found = checks(store)
    assert found[1].verdict == Verdict.HOLDS and found[2].verdict == Verdict.HOLDS
    assert found[5].verdict == Verdict.HOLDS  # every design of MorphVAE-H above every competitor's
    assert found[3].verdict == Verdict.UNDECIDED and "not yet in the table: morphvae-b" in found[3].findings[0].evidence
    assert found[7].verdict == Verdict.UNDECIDED


def test_a_competitor_level_with_morphvae_h_leaves_the_claim_not_shown(tmp_path: Path) -> None:
    store = tmp_path / "level.sqlite"
    write_method(store, MORPHVAE_H, 20.0, spread=1.0)
    for rank, competitor in enumerate(COMPETITORS):
        level = 20.5 if competitor == PlannedMethod("ga") else 1.0 + rank
        write_method(store, competitor, level, spread=1.0 if level > 20 else 0.1, seeds=(4, 3, 0, 1, 2))
    first = checks(store)[1]
    assert first.verdict == Verdict.NOT_SHOWN
    assert all(finding.verdict == Verdict.NOT_SHOWN for finding in first.findings)
    assert "not separated from 0.5: ga" in first.findings[0].evidence


def test_the_ablation_claim_compares_morphvae_h_over_six_tasks_with_it_on_each_alone(tmp_path: Path) -> None:
    store = tmp_path / "ablation.sqlite"
    write_method(store, MORPHVAE_H, 3.0)
    write_method(store, MORPHVAE_H_ALONE, 1.0)
    ablation = checks(store)[7]
    assert ablation.verdict == Verdict.HOLDS and len(ablation.findings) == len(REFERENCE_PLAN.tasks)
    assert "P(morphvae-h (6 tasks) > morphvae-h (1 task))" in ablation.findings[0].evidence


def test_morphvae_b_alone_diverse_among_the_pooled_top_holds_the_diversity_claim(tmp_path: Path) -> None:
    store = tmp_path / "diversity.sqlite"
    flat = (0, 0, 0, 0)  # every design ties for the top: each method's four designs are in the pool's top
    write_method(store, MORPHVAE_B, 1.0, spread=0.0, designs=["2" * 25, "3" * 25, "1" * 25, "4" * 25], steps=flat)
    for method in (MORPHVAE_H, *COMPETITORS):
        write_method(store, method, 1.0, spread=0.0, designs=NEARLY_ONE_DESIGN, steps=flat)
    diversity = checks(store)[4]
    assert diversity.verdict == Verdict.HOLDS, diversity.findings
    assert [f.scope for f in diversity.findings] == ["diversity top 10 %", "diversity top 5 %"]
    assert "of the ranks): morphvae-b 1.00 (spread 0.00), " in diversity.findings[0].evidence


def test_a_method_without_runs_on_every_task_is_named_and_left_out_of_the_diversity_ranks(tmp_path: Path) -> None:
    store = tmp_path / "partial-diversity.sqlite"
    flat = (0, 0, 0, 0)
    write_method(store, MORPHVAE_B, 1.0, spread=0.0, designs=["2" * 25, "3" * 25, "1" * 25, "4" * 25], steps=flat)
    partial, *complete = COMPETITORS
    write_method(store, partial, 1.0, spread=0.0, designs=["4" * 25, "1" * 25, "3" * 25, "2" * 25], steps=flat,
                 tasks=REFERENCE_PLAN.tasks[:2])
    for method in (MORPHVAE_H, *complete):
        write_method(store, method, 1.0, spread=0.0, designs=NEARLY_ONE_DESIGN, steps=flat)
    diversity = checks(store)[4]
    name = REFERENCE_PLAN.describe(partial)
    evidence = diversity.findings[0].evidence
    assert diversity.verdict == Verdict.UNDECIDED
    assert f"of the {len(complete) + 2} methods with runs on every task" in evidence
    assert "of the ranks): morphvae-b 1.00 (spread 0.00), " in evidence
    ranks = evidence[evidence.index("of the ranks): "):evidence.index("; the paper:")]
    assert f"{name} " not in ranks and f"Not ranked, without runs on every task yet: {name};" in evidence


def test_bench_reference_claims_checks_a_store_being_computed_and_says_it_is_partial(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "reference.sqlite"
    write_method(store, MORPHVAE_H, 5.0, seeds=(0, 1, 2))
    write_method(store, PlannedMethod("random"), 1.0, seeds=(0, 1, 2))
    assert bench("reference", "claims", "--store", store) == 0
    out = capsys.readouterr().out
    assert "(PARTIAL table)" in out and "2 of 11 methods, seeds 0, 1, 2." in out
    assert "| 1 | MorphVAE-H outperforms the other methods" in out and "**undecided** |" in out


def test_bench_reference_claims_refuses_runs_outside_the_plan_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "mine.sqlite"
    write_run(store, "hillclimber", {"Walker-v0": [1.0, 2.0]})
    assert bench("reference", "claims", "--store", store) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench reference claims: ") and "not a method of the reference's plan" in err
    assert len(err.splitlines()) == 1


def test_morphvae_b_level_with_the_others_does_not_show_the_diversity_claim(tmp_path: Path) -> None:
    store = tmp_path / "level-diversity.sqlite"
    for method in (MORPHVAE_B, MORPHVAE_H, *COMPETITORS):
        write_method(store, method, 1.0, spread=0.0, designs=NEARLY_ONE_DESIGN, steps=(0, 0, 0, 0))
    assert checks(store)[4].verdict == Verdict.NOT_SHOWN


def test_the_report_and_the_site_check_the_claims_on_a_table_of_the_references_methods(tmp_path: Path) -> None:
    from morphbench.leaderboard.report import ReportOptions
    from morphbench.leaderboard.site import build_site

    store, tasks = tmp_path / "reference.sqlite", ("Carrier-v0", "Walker-v0")
    write_method(store, MORPHVAE_H, 5.0, tasks=tasks)
    write_method(store, PlannedMethod("random"), 1.0, tasks=tasks)
    build_site(load_stores([store]), tmp_path / "site", ReportOptions(gallery=False, figure_formats=("png",)))
    index = (tmp_path / "site" / "index.html").read_text()
    assert "<h3>The MorphVAE paper's claims, checked on this table</h3>" in index
    assert "<td>MorphVAE-H outperforms the other methods on Carrier-v0" in index
    assert "2 of 11 methods, seeds 0, 1, 2, 3, 4." in index
    report = (tmp_path / "site" / "report.md").read_text()
    assert "### The MorphVAE paper's claims, checked on this table" in report and "| 7 | Walker-v0 | undecided |" in report


def test_a_table_without_morphvae_or_with_methods_outside_the_plan_has_no_claims(tmp_path: Path) -> None:
    from morphbench.leaderboard.claims import reference_claims

    baselines, mine = tmp_path / "baselines.sqlite", tmp_path / "mine.sqlite"
    write_method(baselines, PlannedMethod("random"), 1.0)
    write_method(mine, MORPHVAE_H, 5.0)
    write_run(mine, "hillclimber", {"Walker-v0": [1.0, 2.0, 3.0, 4.0]})
    for path in (baselines, mine):
        dataset = load_stores([path])
        (key,) = dataset.keys()
        assert reference_claims(key, dataset.runs_of(key)) is None
