"""The example tuner: its scores, its robust variant and its command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from morphbench.tasks import WALKER
from morphbench.tasks.examples import EXAMPLES_FILE, load_examples
from morphbench.tasks.tune_examples import _robust_score, _score, main, tune


@pytest.fixture
def walker():  # type: ignore[no-untyped-def]
    example = load_examples()["Walker-v0"]
    return example, WALKER.make_env(example.design)


def test_the_score_adds_the_arrival_bonus_to_the_return(walker) -> None:
    example, env = walker
    score = _score(example, example.gait, (0,), env)
    assert score == pytest.approx(10.576 + 0.1 * (500 - 423), abs=1e-3)  # goal reached at step 423


def test_the_robust_score_of_one_copy_is_the_score_and_more_copies_cost_their_spread(walker) -> None:
    example, env = walker
    plain = _score(example, example.gait, (0,), env)
    assert _robust_score(example, example.gait, (0,), env, 1, np.random.default_rng(0)) == plain
    robust = _robust_score(example, example.gait, (0,), env, 3, np.random.default_rng(0))
    assert robust <= plain + 0.1  # the copies arrive within a few steps of the gait


def test_refining_never_loses_ground(walker) -> None:
    example, _ = walker
    gait, score = tune("Walker-v0", example.design, generations=1, seed=0, start=example.gait, step=1.0)
    assert score >= _score(example, example.gait, (0,), WALKER.make_env(example.design))


def test_the_command_line_refuses_a_bad_step_or_copy_count(capsys) -> None:
    for flags in (["--step", "0"], ["--perturbed", "0"]):
        with pytest.raises(SystemExit):
            main(["--task", "Walker-v0", *flags])
        assert "must be" in capsys.readouterr().err


def test_a_refinement_writes_the_task_entry_in_the_tuners_format(tmp_path) -> None:
    out = tmp_path / "examples.json"
    recorded = json.loads(EXAMPLES_FILE.read_text())
    out.write_text(json.dumps([entry for entry in recorded if entry["task"] == "Walker-v0"]))
    assert main(["--task", "Walker-v0", "--refine", "--generations", "1", "--step", "0.05", "--perturbed", "2", "--out", str(out)]) == 0
    (entry,) = json.loads(out.read_text())
    assert entry["task"] == "Walker-v0" and entry["goal_reached"] is True
    assert entry["min_return"] == round(0.8 * entry["episode_return"], 3)
