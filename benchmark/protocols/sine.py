"""The ``sine`` protocol: a fixed open-loop travelling-wave gait, one episode, no learning.

Every actuator follows ``1.1 + 0.5 sin(2 pi t / period + phase)`` (the whole action range
[0.6, 1.6]) where ``t`` counts control steps from 0 and the phase is ``-2 pi col / wavelength``
for an actuator in design column ``col``: a wave of contraction travelling towards +x, the
direction the locomotion tasks reward. The fitness is the return of one episode started with
``env.reset(seed=evaluation seed)``; nothing is random, so a design's fitness is a pure function
of (task, design, seed, period, wavelength).

Cost: one episode, at most ``task.max_episode_steps`` environment steps per evaluation.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from morphbench.core import ACTION_CENTRE, ACTION_HALF_RANGE, Controller, SineGait, run_episode
from morphbench.evaluation import ENV_STEPS_KEY, Evaluation
from morphbench.params import Param
from morphbench.protocols._gait import travelling_wave_phases
from morphbench.protocols.base import Protocol
from morphbench.rollouts import ACTIONS_ARTIFACT, KEEP_ACTIONS, encode_actions
from morphbench.tasks.spec import EnvTask

DEFAULT_PERIOD = 8.0
"""Gait period in control steps; see docs/protocols.md for the measurement behind it."""
DEFAULT_WAVELENGTH = 5.0
"""Wavelength in voxels: one full wave across a default 5-column design."""


class SineProtocol(Protocol):
    """Fixed open-loop travelling-wave gait, one deterministic episode; fitness = its return."""

    name: ClassVar[str] = "sine"
    description: ClassVar[str] = "fixed open-loop travelling-wave gait, one episode (cheapest)"
    parameters: ClassVar[dict[str, Param]] = {
        "period": Param(DEFAULT_PERIOD, "gait period in control steps", low=2.0, high=1000.0),
        "wavelength": Param(DEFAULT_WAVELENGTH, "travelling-wave length along x in voxels", low=0.5, high=1000.0),
        KEEP_ACTIONS: Param(False, f"keep the episode's actions as the artifact {ACTIONS_ARTIFACT}"),
    }
    cross_cpu_rtol: ClassVar[float | None] = 1e-9
    """Honest records made on another x86-64 CPU reproduce within this relative tolerance.

    Measured on the shipped reference (docs/verify.md): its records made on an AVX-512 machine,
    re-simulated on an AVX2 one (OpenBLAS's Haswell kernels), differed in
    166 of 190 sampled records, by a median relative 9e-16 and at most 1.7e-10 (a fitness of
    -1.6e-6; in absolute terms at most 2.3e-13). The simulator's dynamics reproduce to the bit
    (tests/sim/test_bit_identity.py); the matrix products the rewards are measured with (a body's
    centre of mass) round differently under another BLAS kernel. 1e-9 leaves a margin of five over
    the largest, far below the four significant digits a table shows.
    """

    def gait(self, design: np.ndarray) -> SineGait:
        """The gait this protocol plays on ``design``."""
        phases = travelling_wave_phases(design, self.params["wavelength"])
        return SineGait(
            period=self.params["period"],
            amplitude=ACTION_HALF_RANGE,
            centre=ACTION_CENTRE,
            phases=tuple(float(phase) for phase in phases),
        )

    def evaluate(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        """Play the gait for one episode from ``reset(seed=seed)``; fitness = the episode return."""
        gait = self.gait(design)
        env = task.make_env(design)
        try:
            episode = run_episode(env, gait, seed, task.max_episode_steps, self.params[KEEP_ACTIONS])
        finally:
            env.close()
        info = episode.to_info() | {"reset_seed": int(seed), "gait": gait.to_info(), ENV_STEPS_KEY: episode.length}
        artifacts = {} if episode.actions is None else {ACTIONS_ARTIFACT: encode_actions(episode.actions)}
        return Evaluation(fitness=episode.episode_return, info=info, artifacts=artifacts)

    def cost(self, task: EnvTask) -> int:
        """One episode: ``task.max_episode_steps`` environment steps at most."""
        return task.max_episode_steps

    def controller(self, design: np.ndarray, evaluation: Evaluation) -> Controller:
        """The controller that produced ``evaluation`` (replay it from ``info["reset_seed"]``)."""
        return SineGait.from_info(evaluation.info["gait"])
