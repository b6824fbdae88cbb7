"""The ``sine-es`` protocol: an open-loop sinusoidal gait tuned per design by CMA-ES.

The gait is the one of the ``sine`` protocol, with more freedom (see ``_gait.py``)::

    action_i(t) = clip(centre + amplitude * sin(2 pi t / period + phase_i), 0.6, 1.6)

CMA-ES (the ``cma`` package) searches ``n_actuators + 3`` numbers, each scaled so that one unit
is a large change and the initial step size ``sigma0`` applies to all of them:

* ``phase_i / (2 pi)`` for every actuator (in cycles; unbounded, the sinusoid is periodic),
* ``log2(period / initial period)``, bounded so the period stays in [4, 100] control steps,
* ``amplitude`` in [0, 1] action units (above 0.5 the clipped sinusoid turns square-ish),
* ``centre`` in [0.6, 1.6] action units.

The search starts from the ``sine`` protocol's gait: rollout 1 plays it exactly (so ``sine-es``
never scores below ``sine`` with the same initial period and wavelength), and the remaining
``rollouts - 1`` episodes go to CMA-ES generations of ``popsize`` candidates (a last partial
generation is played but not told). Every episode starts from ``env.reset(seed=evaluation
seed)``, so the objective is deterministic and the best gait replays exactly. The fitness is the
best return found; ``info["gait"]`` holds the best gait and ``info["returns"]`` every return.

Cost: ``rollouts`` episodes, at most ``rollouts * task.max_episode_steps`` environment steps.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import cma
import numpy as np

from morphbench.core import (
    ACTION_CENTRE,
    ACTION_HALF_RANGE,
    ACTION_HIGH,
    ACTION_LOW,
    Controller,
    Episode,
    SineGait,
    run_episode,
)
from morphbench.evaluation import ENV_STEPS_KEY, Evaluation
from morphbench.params import Param
from morphbench.protocols._gait import travelling_wave_phases
from morphbench.protocols.base import Protocol
from morphbench.protocols.sine import DEFAULT_PERIOD, DEFAULT_WAVELENGTH
from morphbench.rollouts import ACTIONS_ARTIFACT, KEEP_ACTIONS, encode_actions
from morphbench.tasks.spec import EnvTask

DEFAULT_ROLLOUTS = 32
"""Episodes per evaluation; see docs/protocols.md for the measurement behind it."""
DEFAULT_POPSIZE = 6
"""CMA-ES candidates per generation: at 32 rollouts on 20 Walker designs 4 and 6 were within noise
of each other and better than 8 (docs/protocols.md); 6 leaves CMA-ES a less degenerate sample."""
DEFAULT_SIGMA0 = 0.2
"""Initial CMA-ES step size in the scaled coordinates (a fifth of a cycle of phase)."""
PERIOD_RANGE = (4.0, 100.0)
"""Allowed gait periods in control steps: actuators need about 5 steps to follow a target."""
AMPLITUDE_RANGE = (0.0, 1.0)
"""Allowed amplitudes in action units."""
CMA_SEED_MODULUS = 2**32 - 1
"""numpy seeds are below 2**32; the evaluation seed is folded into [0, 2**32 - 1)."""


class SineESProtocol(Protocol):
    """Open-loop sinusoidal gait tuned by CMA-ES under a fixed rollout budget; fitness = best return."""

    name: ClassVar[str] = "sine-es"
    description: ClassVar[str] = "open-loop sinusoidal gait tuned per design by CMA-ES (default protocol)"
    parameters: ClassVar[dict[str, Param]] = {
        "rollouts": Param(DEFAULT_ROLLOUTS, "episodes per evaluation (the tuning budget)", low=1, high=100_000),
        "popsize": Param(DEFAULT_POPSIZE, "CMA-ES candidates per generation", low=2, high=1000),
        "sigma0": Param(DEFAULT_SIGMA0, "initial CMA-ES step size in scaled coordinates", low=1e-3, high=2.0),
        "period": Param(
            DEFAULT_PERIOD, "initial gait period in control steps", low=PERIOD_RANGE[0], high=PERIOD_RANGE[1]
        ),
        "wavelength": Param(
            DEFAULT_WAVELENGTH, "initial travelling-wave length along x in voxels", low=0.5, high=1000.0
        ),
        KEEP_ACTIONS: Param(False, f"keep the best episode's actions as the artifact {ACTIONS_ARTIFACT}"),
    }

    def initial_gait(self, design: np.ndarray) -> SineGait:
        """The gait the search starts from: the ``sine`` protocol's travelling wave."""
        phases = travelling_wave_phases(design, self.params["wavelength"])
        return SineGait(
            period=self.params["period"],
            amplitude=ACTION_HALF_RANGE,
            centre=ACTION_CENTRE,
            phases=tuple(float(phase) for phase in phases),
        )

    def _encode(self, gait: SineGait) -> np.ndarray:
        """Scaled search coordinates of ``gait``, shape ``(n_actuators + 3,)``."""
        cycles = np.asarray(gait.phases) / (2.0 * math.pi)
        shared = [math.log2(gait.period / self.params["period"]), gait.amplitude, gait.centre]
        return np.concatenate([cycles, shared])

    def _decode(self, x: np.ndarray) -> SineGait:
        """The gait at scaled search coordinates ``x`` (the inverse of :meth:`_encode`)."""
        x = np.asarray(x, dtype=np.float64)
        period = self.params["period"] * 2.0 ** x[-3]
        return SineGait(
            period=float(np.clip(period, *PERIOD_RANGE)),
            amplitude=float(np.clip(x[-2], *AMPLITUDE_RANGE)),
            centre=float(np.clip(x[-1], ACTION_LOW, ACTION_HIGH)),
            phases=tuple(float(c * 2.0 * math.pi) for c in x[:-3]),
        )

    def _bounds(self, n_actuators: int) -> list[list[float | None]]:
        """cma's ``bounds`` option: phases unbounded, the shared coordinates boxed."""
        period = self.params["period"]
        low = [None] * n_actuators + [math.log2(PERIOD_RANGE[0] / period), AMPLITUDE_RANGE[0], ACTION_LOW]
        high = [None] * n_actuators + [math.log2(PERIOD_RANGE[1] / period), AMPLITUDE_RANGE[1], ACTION_HIGH]
        return [low, high]

    def _strategy(self, x0: np.ndarray, seed: int) -> cma.CMAEvolutionStrategy:
        """A quiet CMA-ES (no output, no files) drawing its samples from a generator seeded by ``seed``."""
        rng = np.random.default_rng(seed)
        options = {
            "popsize": self.params["popsize"],
            "bounds": self._bounds(len(x0) - 3),
            "randn": lambda *shape: rng.standard_normal(shape),
            "seed": math.nan,
            "verbose": -9,
            "verb_disp": 0,
            "verb_log": 0,
            "verb_filenameprefix": "",
        }
        return cma.CMAEvolutionStrategy(x0, self.params["sigma0"], options)

    def evaluate(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        """Tune the gait with ``rollouts`` episodes from ``reset(seed=seed)``; fitness = best return."""
        env = task.make_env(design)
        try:
            start = self.initial_gait(design)

            def play(gait: SineGait) -> Episode:
                return run_episode(env, gait, seed, task.max_episode_steps, self.params[KEEP_ACTIONS])

            best_gait, best = start, play(start)
            returns = [best.episode_return]
            env_steps = best.length
            unstable = int(best.unstable)
            rollouts = self.params["rollouts"]
            if rollouts > 1:
                strategy = self._strategy(self._encode(start), seed % CMA_SEED_MODULUS)
                while len(returns) < rollouts:
                    candidates = strategy.ask()[: rollouts - len(returns)]
                    losses = []
                    for x in candidates:
                        gait = self._decode(x)
                        episode = play(gait)
                        returns.append(episode.episode_return)
                        env_steps += episode.length
                        unstable += int(episode.unstable)
                        losses.append(-episode.episode_return)
                        if episode.episode_return > best.episode_return:
                            best_gait, best = gait, episode
                    if len(candidates) == strategy.popsize:
                        strategy.tell(candidates, losses)
        finally:
            env.close()
        info: dict[str, Any] = best.to_info() | {
            "reset_seed": int(seed),
            "gait": best_gait.to_info(),
            "initial_return": returns[0],
            "returns": returns,
            "unstable_rollouts": unstable,
            ENV_STEPS_KEY: env_steps,
        }
        artifacts = {} if best.actions is None else {ACTIONS_ARTIFACT: encode_actions(best.actions)}
        return Evaluation(fitness=best.episode_return, info=info, artifacts=artifacts)

    def cost(self, task: EnvTask) -> int:
        """``rollouts`` episodes: ``rollouts * task.max_episode_steps`` environment steps at most."""
        return self.params["rollouts"] * task.max_episode_steps

    def controller(self, design: np.ndarray, evaluation: Evaluation) -> Controller:
        """The best gait of ``evaluation`` (replay it from ``info["reset_seed"]``)."""
        return SineGait.from_info(evaluation.info["gait"])
