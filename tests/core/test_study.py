"""The protocol-fidelity study: its shipped sample, its runs through the harness, its analysis."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from morphbench.cli import main
from morphbench.design import DesignSpace
from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs
from morphbench.leaderboard.protocol_fidelity import Scores, agreement, write_report
from morphbench.store import EvaluationRecord, Provenance, RunSpec, RunStore
from morphbench.study import (
    OPTIMISED_DESIGNS,
    RANDOM_DESIGNS,
    SAMPLE_OPTIMIZER,
    SampleDesign,
    interleave,
    load_sample,
    study_protocol,
)
from morphbench.tasks.examples import load_examples


def test_the_shipped_sample_holds_the_example_optimised_and_random_designs_of_every_robot_task() -> None:
    sample = load_sample()
    space = DesignSpace()
    examples = load_examples()
    assert set(sample) == {"Walker-v0", "Climber-v0", "UpStepper-v0", "Catcher-v0", "Carrier-v0", "Pusher-v0"}
    for task, designs in sample.items():
        digits = [d.digits for d in designs]
        assert len(set(digits)) == len(digits) >= 30
        assert all(space.validate(space.decode(d)) is None for d in digits)
        sources = [d.source for d in designs]
        assert sources.count("random") == RANDOM_DESIGNS and sources.count("optimised") == OPTIMISED_DESIGNS
        assert digits[0] == space.encode(examples[task].design) and sources[0] == "example"


def test_every_prefix_of_the_sample_mixes_its_sources_in_proportion() -> None:
    groups = {
        "example": [SampleDesign("e", "example")],
        "optimised": [SampleDesign(f"o{i}", "optimised") for i in range(8)],
        "random": [SampleDesign(f"r{i}", "random") for i in range(24)],
    }
    order = interleave(groups)
    assert sorted(d.digits for d in order) == sorted(d.digits for g in groups.values() for d in g)
    first_twelve = [d.source for d in order[:12]]
    assert first_twelve.count("example") == 1 and first_twelve.count("optimised") == 3 and first_twelve.count("random") == 8


def test_a_study_run_scores_the_sample_in_its_order_through_the_harness(tmp_path: Path) -> None:
    specs = plan_runs([SAMPLE_OPTIMIZER], ["Walker-v0"], budget=4, protocol="sine")
    with RunStore(tmp_path / "study.sqlite") as store:
        [summary] = execute(specs, store, InlineExecutor())
        records = store.evaluations(summary.run_id)
    assert summary.status == "finished"
    assert [r.design for r in records] == [d.digits for d in load_sample()["Walker-v0"][:4]]
    assert all(r.info["env_steps"] == r.info["episode_length"] for r in records)


def test_runs_are_told_apart_by_their_most_specific_study_protocol() -> None:
    assert study_protocol("ppo", {"preset": "paper", "keep_policy": False, "steps": 512000}).label == "ppo-paper"
    assert study_protocol("ppo", {"preset": "none", "keep_policy": False}).label == "ppo"
    assert study_protocol("ppo", {"keep_policy": True}) is None
    assert study_protocol("sine", {"period": 8.0}).label == "sine"


def scores(values: dict[str, float]) -> Scores:
    return Scores(fitness=values, seconds=1.0, env_steps=500.0)


def test_agreement_is_perfect_for_the_same_order_inverted_for_the_reverse_and_undefined_for_a_flat_protocol() -> None:
    designs = [f"d{i}" for i in range(12)]
    reference = scores({d: float(i) for i, d in enumerate(designs)})
    same = agreement("T", "same", scores({d: 10.0 + 2 * i for i, d in enumerate(designs)}), reference)
    assert same.spearman == pytest.approx(1.0) and same.kendall == pytest.approx(1.0) and same.top_overlap == 1.0
    assert same.spearman_low == pytest.approx(1.0) and same.common == 12
    reverse = agreement("T", "reverse", scores({d: -float(i) for i, d in enumerate(designs)}), reference)
    assert reverse.spearman == pytest.approx(-1.0) and reverse.top_overlap == 0.0
    flat = agreement("T", "flat", scores({d: 0.5 for d in designs}), reference)
    assert flat.spearman is None and flat.spread_range == 0.0


def test_a_noisy_protocol_gets_an_interval_that_holds_its_correlation() -> None:
    rng = np.random.default_rng(3)
    truth = rng.normal(size=30)
    designs = [f"d{i}" for i in range(30)]
    noisy = agreement(
        "T", "noisy", scores({d: float(t + rng.normal(scale=0.5)) for d, t in zip(designs, truth)}),
        scores({d: float(t) for d, t in zip(designs, truth)}),
    )
    assert 0.5 < noisy.spearman < 1.0
    assert noisy.spearman_low < noisy.spearman < noisy.spearman_high


def _study_store(path: Path) -> None:
    with RunStore(path) as store:
        for protocol, params, offset in (("sine", {}, 0.0), ("ppo", {"preset": "paper", "keep_policy": False}, 1.0)):
            spec = RunSpec(SAMPLE_OPTIMIZER, ("Walker-v0",), 0, protocol, params, {"batch": 12, "budget": 5}, 5, (5, 5))
            store.ensure_run(spec, Provenance("1", "1", "x", {}))
            for i in range(5):
                store.add_evaluation(
                    EvaluationRecord(spec.run_id, "Walker-v0", i, 0, str(i) * 25, offset + i * (1 + offset), True, 0.5, None, {"env_steps": 500})
                )


def test_the_study_report_is_written_and_byte_identical_when_built_twice(tmp_path: Path) -> None:
    _study_store(tmp_path / "study.sqlite")
    assert main(["study", "report", "--store", str(tmp_path / "study.sqlite"), "--out", str(tmp_path / "a")]) == 0
    assert main(["study", "report", "--store", str(tmp_path / "study.sqlite"), "--out", str(tmp_path / "b")]) == 0
    for name in ("protocol-fidelity.md", "protocol-fidelity.json", "protocol-fidelity.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    table = (tmp_path / "a" / "protocol-fidelity.md").read_text()
    assert "| Walker-v0 | sine | 5 | 5 | 1.00" in table


def test_study_run_refuses_an_unknown_protocol_in_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["study", "run", "--protocol", "nope", "--store", str(tmp_path / "s.sqlite")]) == 2
    assert "unknown protocol 'nope'; the study's protocols are sine, sine-es, ars, ppo, ppo-paper" in capsys.readouterr().err


@pytest.mark.slow
def test_study_run_scores_only_the_tasks_asked_for(tmp_path: Path) -> None:
    store_path = tmp_path / "s.sqlite"
    assert main(["study", "run", "--protocol", "sine", "--task", "Catcher-v0", "--store", str(store_path),
                 "--executor", "inline"]) == 0
    with RunStore(store_path, readonly=True) as store:
        assert [run.spec.tasks for run in store.runs()] == [("Catcher-v0",)]


def test_study_run_refuses_a_task_outside_the_study_in_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["study", "run", "--task", "Match-v0", "--store", str(tmp_path / "s.sqlite")]) == 2
    assert "'Match-v0' is not a task of the study; its tasks are Carrier-v0" in capsys.readouterr().err


def test_write_report_reads_only_study_runs(tmp_path: Path) -> None:
    _study_store(tmp_path / "study.sqlite")
    with RunStore(tmp_path / "study.sqlite") as store:
        execute(plan_runs(["random"], ["Match-v0"], budget=3), store, InlineExecutor())
    written = write_report([tmp_path / "study.sqlite"], tmp_path / "out", lambda n, p: n, ["sine", "ppo"], "ppo")
    assert [p.name for p in written] == ["protocol-fidelity.md", "protocol-fidelity.json", "protocol-fidelity.png"]
    assert "Match-v0" not in written[0].read_text()


def test_the_vectorised_correlations_equal_scipys_with_ties() -> None:
    from scipy import stats

    from morphbench.leaderboard.protocol_fidelity import _correlations

    rng = np.random.default_rng(0)
    x = rng.integers(0, 5, (20, 12)).astype(float)
    y = x + rng.integers(0, 3, (20, 12))
    rho, tau = _correlations(x, y)
    for row in range(20):
        assert rho[row] == pytest.approx(stats.spearmanr(x[row], y[row]).statistic, abs=1e-12)
        assert tau[row] == pytest.approx(stats.kendalltau(x[row], y[row]).statistic, abs=1e-12)
