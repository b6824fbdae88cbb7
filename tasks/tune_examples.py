"""Re-tune the example gaits of ``examples.json`` on the current simulator with CMA-ES.

    python -m morphbench.tasks.tune_examples [--task NAME ...] [--generations 30] [--out FILE] [--refine]
        [--seed 0] [--step S] [--perturbed K]

For each task, every hand-made design of :data:`CANDIDATE_DESIGNS` gets a periodic gait
(period, centre, amplitude, one phase per actuator; :class:`~morphbench.core.SineGait`)
tuned by CMA-ES (population :data:`POPULATION`, seeded, so a run is reproducible) to maximise
the mean episode return over :data:`TUNING_SEEDS` (plus :data:`ARRIVAL_WEIGHT` per step left
when the goal is reached early); the best (design, gait) is written with what it achieved.
``--refine`` continues from the gait already recorded for a task instead, and keeps it if no
candidate beats it (so repeated refinements never lose ground); ``--seed`` picks the CMA-ES
seed, so a chain of refinements with different seeds explores differently; ``--step`` sets the
CMA-ES step size (a chaotic gait's basin can be narrower than :data:`REFINE_STEP`: refine it
with 0.03-0.1); ``--perturbed K`` tunes for robustness, scoring each gait by the mean minus the
standard deviation of its score over itself and ``K - 1`` copies with every phase moved by up to
:data:`PHASE_NOISE`. The recorded
gaits came from fresh searches followed by one or two refinements (the Climber's from a
hand-set inch-worm phase pattern: grip rows in antiphase, stretching rows a quarter period
between; the Pusher's from several, see docs/tasks.md); a fresh run of 30 generations reaches
most but not all of their returns. Run it again whenever the simulator's physics changes: the
examples are a property of the physics.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import cma
import gymnasium
import numpy as np

from morphbench.core import ACTUATORS, SineGait
from morphbench.tasks.examples import EXAMPLES_FILE, Example, load_examples, play, standing_still
from morphbench.tasks.robot_tasks import ROBOT_TASKS

SLAB = [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [3, 3, 3, 3, 3]]
HOPPER = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [4, 4, 0, 4, 4], [4, 4, 0, 4, 4], [4, 4, 0, 4, 4]]
RIGID_FOOTED_HOPPER = [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [4, 4, 0, 4, 4], [4, 4, 0, 4, 4], [1, 4, 0, 4, 1]]
"""Pusher: the hopper with a rigid outer foot on each leg. With amplitudes capped at 1.5 it pushed
farther than the hopper (return 11.5 against 9.8 after several refinements); with the nearly
square waves :data:`AMPLITUDE_MAX` now allows, the plain hopper reached the goal and won."""
INCHWORM = [[3, 3, 3, 3, 3], [4, 4, 4, 4, 4], [4, 4, 4, 4, 4], [4, 4, 4, 4, 4], [3, 3, 3, 3, 3]]
"""Climber: the top and bottom rows grip the pipe's walls in turn while the rows between stretch."""
CANDIDATE_DESIGNS: dict[str, list[list[list[int]]]] = {
    "Walker-v0": [HOPPER, SLAB],
    "Climber-v0": [INCHWORM, [[4, 4, 4, 4, 4], [3, 3, 3, 3, 3], [4, 4, 4, 4, 4], [3, 3, 3, 3, 3], [4, 4, 4, 4, 4]]],
    "UpStepper-v0": [HOPPER, SLAB],
    "Catcher-v0": [SLAB, [[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [1, 2, 2, 2, 1], [3, 3, 3, 3, 3], [3, 3, 3, 3, 3]]],
    "Carrier-v0": [HOPPER, [[1, 1, 1, 1, 1], [3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 3, 3, 3]]],
    "Pusher-v0": [RIGID_FOOTED_HOPPER, HOPPER],
}
"""Hand-made designs tried for each task (5 x 5, row 0 on top)."""
CLAIMS: dict[str, str] = {
    "Walker-v0": "walks right along the ground",
    "Climber-v0": "climbs the pipe",
    "UpStepper-v0": "walks right and up the staircase",
    "Catcher-v0": "moves towards the falling package",
    "Carrier-v0": "walks right with the package on top",
    "Pusher-v0": "pushes the package right",
}
POPULATION = 12
INITIAL_STEP = 1.0
"""CMA-ES step size of a fresh search (phases in radians, period in tens of steps)."""
REFINE_STEP = 0.3
"""CMA-ES step size when refining a recorded gait (``--refine``)."""
TUNING_SEEDS: dict[str, tuple[int, ...]] = {"Catcher-v0": tuple(range(8))}
"""Reset seeds the return is averaged over (default (0,)); Catcher's offset is random."""
CENTRE_BOUNDS = (-4.0, 6.2)
"""Range searched for a gait's centre. It reaches beyond the action range [0.6, 1.6]: with an
amplitude above the range the wave saturates, and a centre outside the range then sets its duty
cycle (the share of each period spent at the top or bottom command)."""
AMPLITUDE_MAX = 10.0
"""Largest amplitude searched: at 10 the wave spends all but a few per cent of each period at the
ends of the action range (a nearly square wave; the Pusher's gait has 6.1)."""
ARRIVAL_WEIGHT = 0.1
"""Tuning score added per control step left when an episode ends at the task's goal. The return
alone does not care when the goal is reached (the episode then ends); this rewards arriving early,
which leaves a margin for a gait that reaches a goal only near the time limit (the pushing hopper's
chaotic dynamics move its final position by a few hundredths for a change of 1e-6 in a phase).
At 0.02 it hardly moved the search; at 0.1 one refinement of the Walker arrived 66 steps earlier."""
PHASE_NOISE = 1e-6
"""Largest change of a phase (radians) in the perturbed copies ``--perturbed`` scores a gait on."""
MARGIN = 0.8
"""An example's recorded ``min_return`` is this fraction of the return it reached (a margin
for floating-point differences between machines)."""


def _gait(x: np.ndarray) -> SineGait:
    return SineGait(
        period=float(np.clip(10.0 * x[0], 3.0, 60.0)),
        centre=float(np.clip(x[1], *CENTRE_BOUNDS)),
        amplitude=float(np.clip(x[2], 0.0, AMPLITUDE_MAX)),
        phases=tuple(float(p % (2 * math.pi)) for p in x[3:]),
    )


def _score(example: Example, gait: SineGait, seeds: Sequence[int], env: gymnasium.Env) -> float:
    """The tuning score of ``gait``: the mean over ``seeds`` of the episode return plus
    :data:`ARRIVAL_WEIGHT` x the control steps left when the episode ends at the goal."""
    limit = env.unwrapped.max_episode_steps
    scores = []
    for seed in seeds:
        outcome = play(example, gait, seed, env)
        scores.append(outcome.episode_return + (ARRIVAL_WEIGHT * (limit - outcome.length) if outcome.goal_reached else 0.0))
    return float(np.mean(scores))


def _robust_score(
    example: Example, gait: SineGait, seeds: Sequence[int], env: gymnasium.Env, copies: int, rng: np.random.Generator
) -> float:
    """Mean minus standard deviation of :func:`_score` over ``gait`` and ``copies - 1`` copies of
    it with every phase moved by up to :data:`PHASE_NOISE` (``copies`` 1: plain :func:`_score`)."""
    gaits = [gait]
    for _ in range(copies - 1):
        noise = rng.uniform(-PHASE_NOISE, PHASE_NOISE, len(gait.phases))
        gaits.append(dataclasses.replace(gait, phases=tuple((np.asarray(gait.phases) + noise).tolist())))
    scores = [_score(example, each, seeds, env) for each in gaits]
    return float(np.mean(scores) - np.std(scores))


def tune(
    task: str,
    design: np.ndarray,
    generations: int,
    seed: int = 0,
    start: SineGait | None = None,
    step: float | None = None,
    copies: int = 1,
) -> tuple[SineGait, float]:
    """The best gait CMA-ES finds for ``design`` on ``task`` and its tuning score.

    Without ``start`` the search starts from a travelling wave with step size
    :data:`INITIAL_STEP`; from ``start`` (a gait for the same design) with :data:`REFINE_STEP`,
    and ``start`` itself is returned if no candidate beats it; ``step`` overrides either. Gaits
    are scored by :func:`_robust_score` over ``copies`` (the perturbations are drawn from
    ``seed`` and the generation, the same for every candidate of a generation).
    """
    if start is None:
        columns = np.nonzero(np.isin(design, ACTUATORS))[1]
        x0 = np.concatenate([[1.0, 1.1, 0.5], -2 * math.pi * columns / design.shape[1]])
        step = INITIAL_STEP if step is None else step
    else:
        x0 = np.concatenate([[start.period / 10.0, start.centre, start.amplitude], start.phases])
        step = REFINE_STEP if step is None else step
    strategy = cma.CMAEvolutionStrategy(x0, step, {"popsize": POPULATION, "seed": seed + 1, "verbose": -9})
    seeds = TUNING_SEEDS.get(task, (0,))
    example = Example(task, design, _gait(x0), "", 0.0)
    env = ROBOT_TASKS[task].make_env(design)

    def score_of(gait: SineGait, generation: int) -> float:
        return _robust_score(example, gait, seeds, env, copies, np.random.default_rng([seed, generation]))

    best: tuple[float, SineGait] = (-math.inf, _gait(x0))
    if start is not None:
        best = (score_of(start, generations), start)
    for generation in range(generations):
        candidates = strategy.ask()
        scores = [score_of(_gait(x), generation) for x in candidates]
        strategy.tell(candidates, [-score for score in scores])
        i = int(np.argmax(scores))
        if scores[i] > best[0]:
            best = (scores[i], _gait(candidates[i]))
    return best[1], best[0]


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """Tune the chosen tasks' examples and merge them into the examples file."""
    parser = argparse.ArgumentParser(prog="python -m morphbench.tasks.tune_examples", description=__doc__.splitlines()[0])
    parser.add_argument("--task", nargs="+", default=list(CANDIDATE_DESIGNS), choices=list(CANDIDATE_DESIGNS))
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--out", type=Path, default=EXAMPLES_FILE)
    parser.add_argument("--refine", action="store_true", help="refine the gait recorded in --out instead of searching afresh")
    parser.add_argument("--seed", type=int, default=0, help="CMA-ES seed (default 0)")
    parser.add_argument("--step", type=_positive_float, help=f"CMA-ES step size (default {INITIAL_STEP}, refining {REFINE_STEP})")
    parser.add_argument(
        "--perturbed", type=_positive_int, default=1, metavar="K", help="score each gait over itself and K - 1 perturbed copies (default 1)"
    )
    args = parser.parse_args(argv)
    entries = {e["task"]: e for e in json.loads(args.out.read_text())} if args.out.exists() else {}
    for task in args.task:
        results = []
        if args.refine and task in entries:
            recorded = load_examples(args.out)[task]
            candidates = [(recorded.design, recorded.gait)]
        else:
            candidates = [(np.array(rows), None) for rows in CANDIDATE_DESIGNS[task]]
        for design, start in candidates:
            gait, score = tune(task, design, args.generations, seed=args.seed, start=start, step=args.step, copies=args.perturbed)
            results.append((score, design, gait))
            print(f"{task} {design.reshape(-1).tolist()}: tuning score {score:.3f}", flush=True)
        score, design, gait = max(results, key=lambda r: r[0])
        example = Example(task, design, gait, CLAIMS[task], 0.0)
        outcome = play(example)
        baseline = play(example, standing_still(design)).episode_return
        entries[task] = {
            "task": task,
            "claim": CLAIMS[task] + (" and reaches the goal" if outcome.goal_reached else ""),
            "design": design.tolist(),
            "period": gait.period,
            "centre": gait.centre,
            "amplitude": gait.amplitude,
            "phases": list(gait.phases),
            "min_return": round(MARGIN * outcome.episode_return if outcome.episode_return > 0 else outcome.episode_return - 0.5, 3),
            "episode_return": round(outcome.episode_return, 3),
            "standing_return": round(baseline, 3),
            "goal_reached": outcome.goal_reached,
        }
        print(f"{task}: return {outcome.episode_return:.3f} (standing still {baseline:.3f}), goal {outcome.goal_reached}", flush=True)
        order = list(CANDIDATE_DESIGNS)
        ordered = sorted(entries.values(), key=lambda e: order.index(e["task"]))
        args.out.write_text("[\n" + ",\n".join("  " + json.dumps(e) for e in ordered) + "\n]\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
