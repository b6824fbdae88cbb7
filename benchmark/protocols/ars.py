"""The ``ars`` protocol: a closed-loop linear policy tuned per design by Augmented Random Search.

Augmented Random Search (Mania, Guy and Recht 2018, "Simple random search provides a competitive
approach to reinforcement learning", Algorithm 2, version V2-t) tunes a linear map ``M`` from
normalised observations to actions. Each iteration draws ``directions`` Gaussian perturbations
``d_k`` of ``M`` (each observation weight N(0, noise^2), each clock weight N(0, clock_noise^2)),
plays ``M + d_k`` and ``M - d_k`` for one episode each, keeps the ``top`` directions ranked by
``max(r+, r-)`` and steps::

    M <- M + step_size / (noise * top * sigma_R) * sum_k (r+_k - r-_k) d_k

where ``sigma_R`` is the standard deviation of the ``2 top`` returns used (the ``-t`` of V2-t).
On the observation weights this is the paper's update (``d_k = noise delta_k``); the clock
weights move in proportion to their own, larger perturbations (ARS in coordinates where a clock
weight is scaled by ``noise / clock_noise``).
The observation normaliser (V2) is the running mean and standard deviation of every state met in
the training episodes so far, frozen during an iteration and updated at its end (``mu_0 = 0``,
``sigma_0 = 1``, a component whose deviation is below :data:`STD_FLOOR` is divided by 1); with
``normalise=false`` observations are used raw (V1).

The policy's features are the normalised observation ``z`` and, with ``clock=true`` (the
default), a clock ``(sin(2 pi t / period), cos(2 pi t / period))`` of the control step ``t``; the
action of actuator ``i`` is::

    action_i = clip(1.1 + 0.5 * (M z_and_clock)_i, 0.6, 1.6)

(centre and half-width of the action range [0.6, 1.6], as the gaits use). ``M`` starts at zero on
the observation and with the ``sine`` protocol's travelling wave on the clock (``cos phase_i``,
``sin phase_i``), so the first episode plays the ``sine`` gait and the search adds feedback to it
(the paper starts from ``M = 0``; without a clock, ``clock=false``, so do we: every actuator then
starts at 1.1). This start is what makes a budget of a few dozen episodes useful: from ``M = 0``
a linear policy needs hundreds of iterations to find a gait (measured in docs/protocols.md).

Every episode starts from ``env.reset(seed=evaluation seed)``, and the directions are drawn from
a generator seeded by it, so an evaluation is a pure function of (task, design, seed,
parameters). Rollout 1 plays the initial policy; then come iterations of ``2 directions``
episodes (a last iteration with fewer episodes left uses fewer directions; a single episode left
plays the current ``M``). The fitness is the best return of any episode played; that policy
(``M``, the normaliser it ran with and the clock period) is kept as the artifact ``policy.npz``,
and :meth:`ARSProtocol.controller` rebuilds it: replayed from ``info["reset_seed"]`` it earns the
fitness exactly.

Cost: ``rollouts`` episodes, at most ``rollouts * task.max_episode_steps`` environment steps,
like ``sine-es`` with the same ``rollouts``.
"""

from __future__ import annotations

import io
import math
from typing import Any, ClassVar

import numpy as np

from morphbench.core import ACTION_CENTRE, ACTION_HALF_RANGE, ACTION_HIGH, ACTION_LOW, Controller, Episode, run_episode
from morphbench.evaluation import Evaluation
from morphbench.params import Param, ParameterError
from morphbench.protocols._gait import travelling_wave_phases
from morphbench.protocols.base import Protocol
from morphbench.protocols.sine import DEFAULT_PERIOD, DEFAULT_WAVELENGTH
from morphbench.tasks.spec import EnvTask

DEFAULT_ROLLOUTS = 32
"""Episodes per evaluation: the budget of ``sine-es``, so the two cost the same."""
DEFAULT_DIRECTIONS = 4
"""Directions per iteration (``N``): 8 episodes, so 32 rollouts give 3 updates and a final check."""
DEFAULT_TOP = 2
"""Directions used in each update (``b``); see docs/protocols.md."""
DEFAULT_STEP_SIZE = 0.02
"""ARS step size (``alpha``) in half-action-range units per unit of normalised feature."""
DEFAULT_NOISE = 0.03
"""Exploration noise (``nu``): the standard deviation of each observation weight's perturbation."""
DEFAULT_GAIT_NOISE = 0.3
"""Standard deviation of each open-loop (bias and clock) weight's perturbation: the clock weights
have magnitude 1 (``cos phase``, ``sin phase``), so 0.3 moves a phase by about 0.3 radians, and
a bias of 0.3 moves a mean command by 0.15."""
STD_FLOOR = 1e-8
"""Observation components whose running standard deviation is below this are not rescaled."""
POLICY_ARTIFACT = "policy.npz"
"""Name of the best policy's arrays in :attr:`Evaluation.artifacts`."""


class LinearPolicy:
    """``action = clip(1.1 + 0.5 M [(obs - mean) / std, 1, sin, cos], 0.6, 1.6)`` (see the module docstring).

    Args:
        weights: ``M``, shape ``(n_actuators, n_observations [+ 1 bias] [+ 2 clock])``; the
            bias column is there when the shape leaves room for it.
        obs_mean, obs_std: the normaliser (``std`` already floored), shape ``(n_observations,)``.
        period: the clock's period in control steps, or 0 for no clock.
        record: if given, every observation the policy sees is appended to it (training episodes).
    """

    def __init__(
        self, weights: np.ndarray, obs_mean: np.ndarray, obs_std: np.ndarray, period: float, record: list[np.ndarray] | None = None
    ) -> None:
        self.weights = np.asarray(weights, np.float64)
        self.obs_mean = np.asarray(obs_mean, np.float64)
        self.obs_std = np.asarray(obs_std, np.float64)
        self.period = float(period)
        self._record = record
        n_obs = len(self.obs_mean)
        self.bias = self.weights.shape[1] - n_obs - (2 if self.period > 0 else 0)
        if self.bias not in (0, 1):
            raise ValueError(f"weights of shape {self.weights.shape} fit neither {n_obs} observations with nor without a bias")
        self._features = np.zeros(self.weights.shape[1])
        self._features[n_obs : n_obs + self.bias] = 1.0
        self._z = self._features[:n_obs]
        self._action = np.zeros(self.weights.shape[0])
        self._omega = 2.0 * math.pi / self.period if self.period > 0 else 0.0

    def __call__(self, observation: np.ndarray, step: int) -> np.ndarray:
        """Controller interface: the action for ``observation`` at control step ``step``."""
        if self._record is not None:
            self._record.append(np.array(observation, np.float64))
        np.subtract(observation, self.obs_mean, out=self._z)
        np.divide(self._z, self.obs_std, out=self._z)
        if self._omega:
            angle = self._omega * step
            self._features[-2] = math.sin(angle)
            self._features[-1] = math.cos(angle)
        action = np.dot(self.weights, self._features, out=self._action)
        action *= ACTION_HALF_RANGE
        action += ACTION_CENTRE
        return np.clip(action, ACTION_LOW, ACTION_HIGH).astype(np.float32)

    def to_bytes(self) -> bytes:
        """The ``.npz`` bytes of the policy (load them back with :func:`load_policy`)."""
        buffer = io.BytesIO()
        np.savez(buffer, weights=self.weights, obs_mean=self.obs_mean, obs_std=self.obs_std, period=np.asarray(self.period))
        return buffer.getvalue()


def load_policy(data: bytes) -> LinearPolicy:
    """Rebuild a :class:`LinearPolicy` from the bytes of a ``policy.npz`` artifact (no pickles)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        return LinearPolicy(archive["weights"], archive["obs_mean"], archive["obs_std"], float(archive["period"]))


class RunningStats:
    """Running mean and standard deviation of observation vectors (Chan et al.'s parallel update)."""

    def __init__(self, size: int) -> None:
        self.count = 0
        self.mean = np.zeros(size)
        self._squares = np.zeros(size)

    def update(self, batch: np.ndarray) -> None:
        """Add the rows of ``batch`` (shape ``(n, size)``) to the statistics."""
        n = len(batch)
        if n == 0:
            return
        batch_mean = batch.mean(axis=0)
        delta = batch_mean - self.mean
        total = self.count + n
        self._squares += ((batch - batch_mean) ** 2).sum(axis=0) + delta**2 * self.count * n / total
        self.mean = self.mean + delta * n / total
        self.count = total

    def std(self) -> np.ndarray:
        """The standard deviation, with components below :data:`STD_FLOOR` replaced by 1."""
        if self.count < 2:
            return np.ones_like(self.mean)
        std = np.sqrt(self._squares / self.count)
        return np.where(std < STD_FLOOR, 1.0, std)


class ARSProtocol(Protocol):
    """Linear closed-loop policy tuned by Augmented Random Search (V2-t); fitness = best return."""

    name: ClassVar[str] = "ars"
    description: ClassVar[str] = "closed-loop linear policy tuned per design by Augmented Random Search"
    parameters: ClassVar[dict[str, Param]] = {
        "rollouts": Param(DEFAULT_ROLLOUTS, "episodes per evaluation (the tuning budget)", low=1, high=100_000),
        "directions": Param(DEFAULT_DIRECTIONS, "random directions per iteration (2 episodes each)", low=1, high=10_000),
        "top": Param(DEFAULT_TOP, "best directions used in each update (at most directions)", low=1, high=10_000),
        "step_size": Param(DEFAULT_STEP_SIZE, "ARS step size alpha", low=0.0, high=10.0),
        "noise": Param(DEFAULT_NOISE, "standard deviation nu of the perturbation of each observation weight", low=1e-6, high=10.0),
        "gait_noise": Param(DEFAULT_GAIT_NOISE, "standard deviation of the perturbation of each bias and clock weight", low=1e-6, high=10.0),
        "normalise": Param(True, "normalise observations by their running mean and deviation (ARS V2; false: V1)"),
        "clock": Param(True, "add a sin/cos clock to the features and start from the sine gait (false: M = 0)"),
        "bias": Param(True, "add a constant feature 1, so the policy can shift each actuator's mean command (the paper has none)"),
        "period": Param(DEFAULT_PERIOD, "clock period in control steps (as the sine protocol's gait)", low=2.0, high=1000.0),
        "wavelength": Param(DEFAULT_WAVELENGTH, "initial travelling-wave length along x in voxels", low=0.5, high=1000.0),
    }

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        if self.params["top"] > self.params["directions"]:
            raise ParameterError(
                f"ars: parameter 'top' ({self.params['top']}) must be at most 'directions' ({self.params['directions']})"
            )

    def initial_weights(self, design: np.ndarray, n_observations: int) -> np.ndarray:
        """``M`` at the start: zero on the observation; the ``sine`` travelling wave on the clock."""
        phases = travelling_wave_phases(design, self.params["wavelength"])
        clock = 2 if self.params["clock"] else 0
        weights = np.zeros((len(phases), n_observations + int(self.params["bias"]) + clock))
        if clock:
            weights[:, -2] = np.cos(phases)
            weights[:, -1] = np.sin(phases)
        return weights

    def evaluate(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        """Tune ``M`` with ``rollouts`` episodes from ``reset(seed=seed)``; fitness = best return."""
        p = self.params
        period = p["period"] if p["clock"] else 0.0
        rng = np.random.default_rng(seed)
        env = task.make_env(design)
        try:
            n_obs = int(env.observation_space.shape[0])
            weights = self.initial_weights(design, n_obs)
            stats = RunningStats(n_obs)
            mean, std = np.zeros(n_obs), np.ones(n_obs)
            returns: list[float] = []
            steps = unstable = iterations = 0
            best: tuple[Episode, LinearPolicy] | None = None
            scale = np.full(weights.shape[1], p["noise"])
            scale[n_obs:] = p["gait_noise"]

            def play(matrix: np.ndarray, states: list[np.ndarray] | None) -> float:
                nonlocal best, steps, unstable
                policy = LinearPolicy(matrix, mean, std, period, record=states)
                episode = run_episode(env, policy, seed, task.max_episode_steps)
                returns.append(episode.episode_return)
                steps += episode.length
                unstable += int(episode.unstable)
                if best is None or episode.episode_return > best[0].episode_return:
                    best = (episode, LinearPolicy(matrix, mean, std, period))
                return episode.episode_return

            play(weights, None)
            while len(returns) < p["rollouts"]:
                left = p["rollouts"] - len(returns)
                if left == 1:
                    play(weights, None)
                    break
                n = min(p["directions"], left // 2)
                deltas = rng.standard_normal((n, *weights.shape)) * scale
                states: list[np.ndarray] = []
                pairs = np.array([[play(weights + d, states), play(weights - d, states)] for d in deltas])
                used = np.argsort(-pairs.max(axis=1), kind="stable")[: min(p["top"], n)]
                spread = float(np.std(pairs[used]))
                if spread > 0.0:
                    differences = pairs[used, 0] - pairs[used, 1]
                    step = p["step_size"] / (p["noise"] * len(used) * spread)
                    weights = weights + step * np.tensordot(differences, deltas[used], axes=1)
                if p["normalise"]:
                    stats.update(np.asarray(states))
                    mean, std = stats.mean.copy(), stats.std()
                iterations += 1
        finally:
            env.close()
        assert best is not None
        episode, policy = best
        info: dict[str, Any] = episode.to_info() | {
            "reset_seed": int(seed),
            "initial_return": returns[0],
            "returns": returns,
            "iterations": iterations,
            "unstable_rollouts": unstable,
            "env_steps": steps,
        }
        return Evaluation(fitness=episode.episode_return, info=info, artifacts={POLICY_ARTIFACT: policy.to_bytes()})

    def cost(self, task: EnvTask) -> int:
        """``rollouts`` episodes: ``rollouts * task.max_episode_steps`` environment steps at most."""
        return self.params["rollouts"] * task.max_episode_steps

    def controller(self, design: np.ndarray, evaluation: Evaluation) -> Controller:
        """The best policy of ``evaluation``, rebuilt from its ``policy.npz`` artifact.

        Raises:
            KeyError: the evaluation carries no ``policy.npz`` (e.g. it was read back without
                its artifacts).
        """
        if POLICY_ARTIFACT not in evaluation.artifacts:
            raise KeyError(f"ars: the evaluation carries no {POLICY_ARTIFACT} artifact")
        return load_policy(evaluation.artifacts[POLICY_ARTIFACT])
