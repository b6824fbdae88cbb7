"""The ``ppo`` protocol: the paper's inner loop, a PPO controller trained per design.

Proximal Policy Optimisation (Schulman et al. 2017) in the style of CleanRL's
``ppo_continuous_action.py``, meant to be read top to bottom: the hyperparameters below default
to the values Evolution Gym and the MorphVAE paper used (lr 2.5e-4 linearly decayed, 128 steps
per rollout, 4 environments, 4 epochs, 4 minibatches, clip 0.1, entropy 0.01, value coefficient
0.5, gradient norm 0.5, gamma 0.99, GAE lambda 0.95, observation and return normalisation,
actor and critic MLPs of 2 x 64 tanh units, a deterministic evaluation episode every 50 updates).

``preset=paper`` (:data:`PAPER_PRESET`) reproduces the paper's evaluation, MorphVAE's
``ppo/run.py`` on ikostrikov's PPO, in every value that differs: 1001 updates, the learning
rate's 10M-step decay horizon, advantages standardised over the whole rollout, ikostrikov's
head gains (mean 1, value sqrt 2), Evolution Gym 1.x's action map ``clip(1 + a, 0.6, 1.6)``,
evaluations after updates 1, 51, ... once two training episodes have ended. Each value cites
its source line; docs/fidelity.md lists them. Only its numbers compare with the paper's.

How a design becomes a fitness:

1. ``envs`` copies of the task's environment run in lockstep in one gymnasium vector env (one
   process: one evaluation uses one core; the harness runs evaluations in parallel):
   :class:`~morphbench.protocols._vector.EpisodeEndVectorEnv`, ``SyncVectorEnv``'s same-step
   autoreset without merging every step's info. Sub-environment ``k`` is reset with seed
   ``evaluation seed + 1 + k``.
2. Observations are normalised by running mean and variance shared by all sub-environments and
   clipped to +-``obs_clip`` (:class:`ObservationNormaliser`, one compiled call per step where
   the helper is built); rewards are divided by the running standard deviation of the
   discounted return and clipped to +-``reward_clip`` (as baselines' ``VecNormalize``).
3. Torch learns, with the minibatch gradients written out by hand (:class:`PPOLossGradients`,
   autograd's kernels in autograd's order: its bits without its per-node bookkeeping); acting
   runs the actor in numpy (:class:`NumpyActor`, weights copied after every update): on a
   batch of 4 observations torch's per-operation overhead costs several times the network's
   arithmetic. By default the Gaussian policy acts in a normalised action
   space: ``a`` in [-1, 1] maps to the task's [0.6, 1.6] by ``1.1 + 0.5 a`` (samples are
   clipped when sent to the environment and stored unclipped for the likelihood ratio), so the
   untrained policy's mean is the neutral action; ``action_map=offset`` sends ``1 + a``
   clipped, as Evolution Gym 1.x did.
4. Every ``eval_interval`` updates and after the last one (``eval_from_first``: after updates
   1, 1 + ``eval_interval``, ...), the deterministic policy (the mean action, with the
   normalisation statistics frozen) plays one episode from ``reset(seed=evaluation seed)``.
   The fitness is the best of these returns, the best policy's weights are kept as the
   artifact ``policy.npz`` (float32 arrays, see :func:`load_policy`). ``info["env_steps"]``
   counts every environment step simulated, training and evaluation episodes.

Episodes that end by the time limit are treated as terminal (no bootstrapping), as in CleanRL.
Training runs ``steps // (envs * rollout_steps)`` updates.

Cost: ``updates * envs * rollout_steps`` training steps plus one evaluation episode (at most
``task.max_episode_steps`` steps) per evaluation point: see :meth:`PPOProtocol.cost`.

Determinism: torch draws from a ``torch.Generator`` seeded with the evaluation seed, runs one
intra-op thread without autograd, and the environments are seeded as above; the same (task, design, seed,
parameters) gives the same fitness in any process.
"""

from __future__ import annotations

import io
import itertools
import math
from functools import partial
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from morphbench.core import ACTION_CENTRE, ACTION_HALF_RANGE, ACTION_HIGH, ACTION_LOW, Controller, run_episode
from morphbench.evaluation import Evaluation
from morphbench.params import Param, ParameterError
from morphbench.protocols._vector import EpisodeEndVectorEnv
from morphbench.protocols.base import Protocol
from morphbench.tasks.spec import EnvTask
from morphbench.threads import single_threaded_torch

try:
    from morphbench.protocols import _observe
except ImportError:  # not built: no compiler at install time, or a source checkout
    _observe = None

DEFAULT_STEPS = 65_536
"""Default training steps (128 updates): an eighth of the paper's, see docs/protocols.md."""
HIDDEN_LAYERS = 2
"""Hidden layers of the actor and of the critic."""
NORMALISER_EPSILON = 1e-8
"""Added to running variances before the square root."""
INITIAL_COUNT = 1e-4
"""Pseudo-count of the running statistics' prior (mean 0, variance 1), as in baselines."""
ADAM_EPSILON = 1e-5
"""Adam's epsilon, as in CleanRL and baselines' PPO."""
GRAD_NORM_EPSILON = 1e-6
"""Added to the gradients' global norm before dividing by it, as ``nn.utils.clip_grad_norm_``."""
BUFFER_ALIGNMENT = 16
"""Elements (64 bytes of float32, torch's CPU allocation alignment) each tensor of
:class:`ClippedAdam`'s flat buffer starts on."""
HALF_LOG_TWO_PI = 0.5 * math.log(2.0 * math.pi)
"""The constant term of a unit Gaussian's log-density."""
GAUSSIAN_ENTROPY_CONSTANT = 0.5 + HALF_LOG_TWO_PI
"""Entropy of a unit Gaussian; a Gaussian with log-std ``s`` has ``s`` more."""
TANH_BACKWARD = torch.ops.aten.tanh_backward.default
"""The kernel autograd runs for the gradient through ``tanh`` (``grad * (1 - y * y)``, one kernel)."""
POLICY_ARTIFACT = "policy.npz"
"""Name of the best policy's weights in :attr:`Evaluation.artifacts`."""
EVOGYM_ACTION_OFFSET = 1.0
"""Evolution Gym 1.x adds 1 to the policy's action before clipping it to [0.6, 1.6]
(evogym@7db4202 evogym/envs/base.py:368-375 and 39-41): the paper's action map."""
ACTION_MAPS = ("normalised", "offset")
"""How a policy output ``a`` becomes a command: ``1.1 + 0.5 clip(a, -1, 1)`` or ``clip(1 + a, 0.6, 1.6)``."""
PAPER_PRESET: dict[str, Any] = {
    # WoodySJR/MorphVAE ppo/run.py with MorphVAE/MorphVAE.py's overrides; its ppo package is
    # Evolution Gym's examples/ppo (evogym@7db4202) on ikostrikov/pytorch-a2c-ppo-acktr-gail@41332b7.
    "steps": 1001 * 4 * 128,  # updates j = 0..1000: run.py:126,233-237, utils/algo_utils.py:42-43, MorphVAE.py:421,444-445
    "learning_rate": 2.5e-4,  # ppo/arguments.py:28-29
    "anneal_lr": True,  # ppo/arguments.py:154-158, run.py:128-132
    "lr_horizon": 10_000_000,  # --num-env-steps, ppo/arguments.py:122-126; run.py:118-119
    "envs": 4,  # MorphVAE.py:444
    "rollout_steps": 128,  # MorphVAE.py:445
    "update_epochs": 4,  # ppo/arguments.py:87-91
    "minibatches": 4,  # ppo/arguments.py:92-96
    "gamma": 0.99,  # ppo/arguments.py:40-44
    "gae_lambda": 0.95,  # ppo/arguments.py:45-54 (use_gae true); no proper time limits, :144-148
    "clip_coef": 0.1,  # ppo/arguments.py:97-101
    "clip_vloss": True,  # a2c_ppo_acktr/algo/ppo.py:18,68-75 (clipped by clip_param)
    "norm_adv": True,  # a2c_ppo_acktr/algo/ppo.py:35-37
    "adv_norm_scope": "batch",  # a2c_ppo_acktr/algo/ppo.py:35-37 (whole rollout, before the epochs)
    "adv_norm_eps": 1e-5,  # a2c_ppo_acktr/algo/ppo.py:37
    "ent_coef": 0.01,  # ppo/arguments.py:55-59
    "vf_coef": 0.5,  # ppo/arguments.py:60-64
    "max_grad_norm": 0.5,  # ppo/arguments.py:65-69
    "hidden": 64,  # a2c_ppo_acktr/model.py:199 (MLPBase hidden_size, 2 tanh layers: 208-214)
    "actor_gain": 1.0,  # a2c_ppo_acktr/distributions.py:80-83 (utils.init's default gain 1)
    "critic_gain": math.sqrt(2.0),  # a2c_ppo_acktr/model.py:205-206,216
    "action_map": "offset",  # evogym@7db4202 evogym/envs/base.py:39-41,368-375
    "obs_clip": 10.0,  # stable_baselines3 VecNormalize clip_obs (evogym examples/ppo/envs.py:101-105)
    "reward_clip": 10.0,  # stable_baselines3 VecNormalize clip_reward
    "eval_interval": 50,  # ppo/arguments.py:117-121
    "eval_from_first": True,  # run.py:205-206: after update j (0-based) when j % eval_interval == 0
    "eval_min_episodes": 2,  # run.py:205: len(episode_rewards) > 1
}
"""``preset=paper``: the paper's PPO, every value pinned to its source (file:line)."""
PRESETS: dict[str, dict[str, Any]] = {"none": {}, "paper": PAPER_PRESET}
"""Parameter values each ``preset`` sets (values given explicitly override them)."""


# ---------------------------------------------------------------------------------------------
# Running normalisation of observations and returns
# ---------------------------------------------------------------------------------------------


class RunningMeanStd:
    """Running mean and variance over batches (Chan et al.'s parallel update), float64.

    Args:
        shape: the shape of one sample.
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.mean = np.zeros(shape, np.float64)
        self.var = np.ones(shape, np.float64)
        self.count = INITIAL_COUNT

    def update(self, batch: np.ndarray) -> None:
        """Fold in a batch of samples, shape ``(n, *shape)``.

        Plain ufuncs, in place where the result has the operand's type (this runs every step);
        each operation and its operand types as in ``m2 = var * count + batch_var * n + delta**2 * k``.
        """
        batch_count = batch.shape[0]
        batch_mean = np.add.reduce(batch, axis=0)
        batch_mean /= batch_count
        deviation = batch - batch_mean
        deviation *= deviation
        batch_var = np.add.reduce(deviation, axis=0)
        batch_var /= batch_count
        delta = batch_mean - self.mean
        total = self.count + batch_count
        m2 = self.var * self.count
        batch_var *= batch_count
        m2 += batch_var
        self.mean = self.mean + delta * (batch_count / total)
        delta *= delta
        delta *= self.count * batch_count / total
        m2 += delta
        m2 /= total
        self.var = m2
        self.count = total

    def update_each(self, batches: np.ndarray) -> np.ndarray:
        """Fold in the rows of ``batches`` ``(steps, n)`` one after another, as :meth:`update`
        on each row would, bit for bit; returns the variance after each row, shape ``(steps,)``.

        For scalar samples (``shape == ()``). The rows' means and variances are independent of
        each other, so they are computed at once with :meth:`update`'s ufuncs; only the
        combination is sequential, in Python floats (the same IEEE double operations as
        numpy's 0-d ones, a tenth of their cost).
        """
        assert self.mean.shape == (), "update_each folds in scalar samples"
        batch_count = batches.shape[1]
        batch_means = np.add.reduce(batches, axis=1)
        batch_means /= batch_count
        deviations = batches - batch_means[:, None]
        deviations *= deviations
        batch_vars = np.add.reduce(deviations, axis=1)
        batch_vars /= batch_count
        mean, var, count = float(self.mean), float(self.var), self.count
        variances = []
        for batch_mean, batch_var in zip(batch_means.tolist(), batch_vars.tolist(), strict=True):
            delta = batch_mean - mean
            total = count + batch_count
            m2 = var * count + batch_var * batch_count
            mean = mean + delta * (batch_count / total)
            m2 = m2 + delta * delta * (count * batch_count / total)
            var = m2 / total
            count = total
            variances.append(var)
        self.mean, self.var, self.count = np.float64(mean), np.float64(var), count
        return np.array(variances)


class ReturnNormaliser:
    """Scales rewards by the running standard deviation of the discounted return, per env.

    As baselines' ``VecNormalize``, step by step: the return of every sub-environment is
    discounted and accumulated, folded into the running statistics, and that step's rewards
    are divided by the running standard deviation. Nothing in a rollout depends on the scaled
    rewards, so a whole rollout is scaled at once after it (bit for bit the per-step result).

    Args:
        num_envs: number of sub-environments.
        gamma: the discount of the return whose spread is tracked.
        clip: rewards are clipped to +-``clip`` after scaling.
    """

    def __init__(self, num_envs: int, gamma: float, clip: float) -> None:
        self.returns = np.zeros(num_envs, np.float64)
        self.stats = RunningMeanStd(())
        self.gamma = gamma
        self.clip = clip

    def __call__(self, rewards: np.ndarray, episode_ends: np.ndarray) -> np.ndarray:
        """Scaled rewards of a rollout ``(num_steps, num_envs)``; returns are reset where an
        episode ended (``episode_ends``, bool, same shape) after that step."""
        returns = np.empty_like(rewards)
        for step, (step_rewards, step_ends) in enumerate(zip(rewards, episode_ends, strict=True)):
            self.returns *= self.gamma
            self.returns += step_rewards
            returns[step] = self.returns
            self.returns[step_ends] = 0.0
        variances = self.stats.update_each(returns)
        return clip(rewards / np.sqrt(variances + NORMALISER_EPSILON)[:, None], -self.clip, self.clip)


def clip(values: np.ndarray, low: float, high: float) -> np.ndarray:
    """``np.clip(values, low, high)`` in place on a fresh array, as two ufuncs (np.clip's Python
    layers cost more than its arithmetic on a few numbers)."""
    np.maximum(values, low, out=values)
    return np.minimum(values, high, out=values)


def normalise(observations: np.ndarray, mean: np.ndarray, var: np.ndarray, clip_to: float, out: np.ndarray | None = None) -> np.ndarray:
    """Observations standardised by ``mean`` and ``var`` and clipped to +-``clip_to``, float32 (into ``out`` if given)."""
    scaled = observations - mean
    scaled /= np.sqrt(var + NORMALISER_EPSILON)
    clip(scaled, -clip_to, clip_to)
    if out is None:
        return scaled.astype(np.float32)
    np.copyto(out, scaled, casting="same_kind")
    return out


class ObservationNormaliser:
    """The observations' running statistics and the observations normalised by them, per vector step.

    Each call folds a batch into :attr:`stats` (:meth:`RunningMeanStd.update`) and returns it
    normalised with the updated statistics (:func:`normalise`), as baselines' ``VecNormalize``.
    Where the compiled helper ``morphbench.protocols._observe`` is installed (see
    ``benchmark/protocols/_observe_build.py``) that is one C call doing numpy's arithmetic in
    numpy's order, with the same bits, instead of about 22 numpy calls; :attr:`stats` is then
    updated in place.

    Args:
        num_envs: rows of each batch.
        obs_dim: columns of each batch.
        clip_to: normalised observations are clipped to +-this.
        dtype: the observations' type.
        compiled: use the helper (``None``: where it is installed and fits, that is for float32
            observations of at least two columns; numpy sums a single column pairwise, not row
            by row).
    """

    def __init__(self, num_envs: int, obs_dim: int, clip_to: float, dtype: np.dtype | type = np.float32, compiled: bool | None = None) -> None:
        self.stats = RunningMeanStd((obs_dim,))
        self.clip_to = clip_to
        self.out = np.zeros((num_envs, obs_dim), np.float32)
        if compiled is None:
            compiled = _observe is not None and obs_dim > 1 and np.dtype(dtype) == np.float32
        self.compiled = compiled
        if self.compiled:
            pointer = _observe.ffi.from_buffer
            self._buffers = (pointer("double[]", self.stats.mean), pointer("double[]", self.stats.var))
            self._out = pointer("float[]", self.out)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """Fold in observations ``(num_envs, obs_dim)``; returns them normalised (float32), in
        :attr:`out` (overwritten by the next call)."""
        stats = self.stats
        if not self.compiled:
            stats.update(observations)
            return normalise(observations, stats.mean, stats.var, self.clip_to, out=self.out)
        if observations.dtype != np.float32:
            raise TypeError(f"ObservationNormaliser: float32 observations expected, got {observations.dtype}")
        rows, columns = self.out.shape
        mean, var = self._buffers
        stats.count = _observe.lib.mb_observe(
            _observe.ffi.from_buffer("float[]", observations), rows, columns, mean, var, stats.count,
            NORMALISER_EPSILON, self.clip_to, self._out,
        )
        return self.out


# ---------------------------------------------------------------------------------------------
# The agent: actor and critic MLPs
# ---------------------------------------------------------------------------------------------


def mlp(n_in: int, hidden: int, n_out: int, output_gain: float, generator: torch.Generator | None) -> nn.Sequential:
    """A ``HIDDEN_LAYERS`` x ``hidden`` tanh MLP, orthogonally initialised as in CleanRL and ikostrikov's PPO.

    Hidden layers get gain sqrt(2), the output layer ``output_gain``; biases start at 0.
    """
    sizes = [n_in] + [hidden] * HIDDEN_LAYERS + [n_out]
    layers: list[nn.Module] = []
    for index, (size_in, size_out) in enumerate(itertools.pairwise(sizes)):
        linear = nn.Linear(size_in, size_out)
        is_output = index == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, output_gain if is_output else math.sqrt(2.0), generator=generator)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not is_output:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


def linear_layers(network: nn.Sequential) -> list[tuple[nn.Parameter, nn.Parameter]]:
    """The ``(weight, bias)`` parameters of an :func:`mlp`'s linear layers, in order."""
    return [(layer.weight, layer.bias) for layer in network if isinstance(layer, nn.Linear)]


def forward_mlp(x: torch.Tensor, layers: list[tuple[nn.Parameter, nn.Parameter]], hidden: list[torch.Tensor] | None = None) -> torch.Tensor:
    """An :func:`mlp`'s forward pass from its :func:`linear_layers`: the same kernels as calling
    the ``nn.Sequential``, without its per-module Python overhead (a third of a 128-row pass).

    The hidden layers' outputs are appended to ``hidden`` if given (:func:`backward_mlp` needs them).
    """
    for weight, bias in layers[:-1]:
        x = torch.tanh(nn.functional.linear(x, weight, bias))
        if hidden is not None:
            hidden.append(x)
    weight, bias = layers[-1]
    return nn.functional.linear(x, weight, bias)


def backward_mlp(grad: torch.Tensor, x: torch.Tensor, layers: list[tuple[nn.Parameter, nn.Parameter]], hidden: list[torch.Tensor]) -> None:
    """Write into each parameter's ``.grad`` its gradient, given ``grad``, the gradient of the
    :func:`forward_mlp` output computed from ``x`` (with its ``hidden`` outputs).

    Autograd's kernels on autograd's operands (``linear`` is ``addmm(bias, x, weight.t())``):
    the weight's gradient ``grad.t().mm(input)``, the bias's ``grad.sum(0)``, the input's
    ``grad.mm(weight)`` and ``tanh_backward``; none for ``x``. The results overwrite ``.grad``
    (autograd adds them to it).
    """
    inputs = [x, *hidden]
    for index in range(len(layers) - 1, -1, -1):
        weight, bias = layers[index]
        torch.mm(grad.t(), inputs[index], out=weight.grad)
        torch.sum(grad, 0, out=bias.grad)
        if index:
            grad = TANH_BACKWARD(grad.mm(weight), inputs[index])


class Agent(nn.Module):
    """Gaussian actor with a state-independent log-std, and a separate value critic.

    Args:
        obs_dim: observation size.
        act_dim: number of actuators.
        hidden: units per hidden layer.
        generator: the seeded generator used for the initial weights.
        actor_gain: orthogonal-init gain of the mean head (CleanRL 0.01, ikostrikov 1).
        critic_gain: orthogonal-init gain of the value head (CleanRL 1, ikostrikov sqrt 2).
    """

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: int, generator: torch.Generator,
        actor_gain: float = 0.01, critic_gain: float = 1.0,
    ) -> None:
        super().__init__()
        self.critic = mlp(obs_dim, hidden, 1, critic_gain, generator)
        self.actor_mean = mlp(obs_dim, hidden, act_dim, actor_gain, generator)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))
        self._critic_layers = linear_layers(self.critic)
        self._actor_layers = linear_layers(self.actor_mean)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State values, shape ``(batch,)``."""
        return forward_mlp(obs, self._critic_layers).squeeze(-1)

    def evaluate_actions(
        self, obs: torch.Tensor, action: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """For stored actions: ``(log-probabilities, entropies, values)`` under the current policy."""
        mean = forward_mlp(obs, self._actor_layers)
        logstd = self.actor_logstd.expand_as(mean)
        entropy = (logstd + GAUSSIAN_ENTROPY_CONSTANT).sum(-1)
        return gaussian_log_prob(action, mean, logstd), entropy, self.value(obs)


class ClippedAdam:
    """Adam on the gradients after clipping their global 2-norm, on one flat buffer.

    The arithmetic of ``nn.utils.clip_grad_norm_(foreach=True)`` followed by
    ``torch.optim.Adam(foreach=True)`` (without weight decay or amsgrad), kernel for kernel, so
    the bits agree (tests/protocols/test_ppo.py checks them against torch's). Torch's foreach
    functions loop over PPO's 13 small tensors on CPU, paying a dispatch and a scalar-to-tensor
    copy per tensor and kernel; here the parameters, their gradients and Adam's moments each
    live in one buffer (the parameters become views of it), so each of Adam's elementwise
    kernels runs once. Only the norms stay per tensor, as torch computes them. Every tensor
    starts on a :data:`BUFFER_ALIGNMENT` boundary, as torch's allocator places them, so the
    matrix kernels of the forward pass see the same alignment. Not the fused kernel: it rounds
    differently.

    Args:
        parameters: the tensors to optimise (all receive a gradient every step; they are moved
            into the flat buffer, keeping their values).
        lr: the learning rate (set :attr:`lr` between steps to schedule it).
        eps: added to the root of the second-moment estimate.
        betas: the moments' decay rates.
    """

    def __init__(self, parameters: list[nn.Parameter], lr: float, eps: float, betas: tuple[float, float] = (0.9, 0.999)) -> None:
        self.lr = lr
        self.eps = eps
        self.beta1, self.beta2 = betas
        self.steps = 0
        offsets = [0]
        for parameter in parameters:  # padding between tensors: their moments and steps stay 0
            offsets.append(offsets[-1] + -(-parameter.numel() // BUFFER_ALIGNMENT) * BUFFER_ALIGNMENT)
        self.flat = torch.zeros(offsets[-1])
        self.flat_grad = torch.zeros(offsets[-1])
        self.exp_avg = torch.zeros(offsets[-1])
        self.exp_avg_sq = torch.zeros(offsets[-1])
        for parameter, offset in zip(parameters, offsets[:-1], strict=True):
            view = self.flat[offset : offset + parameter.numel()].view_as(parameter)
            view.copy_(parameter.detach())
            parameter.data = view
            parameter.grad = self.flat_grad[offset : offset + parameter.numel()].view_as(parameter)
        self.grads = [parameter.grad for parameter in parameters]

    def zero_grad(self) -> None:
        """Zero the gradient buffer; the next backward pass adds the gradients into it."""
        self.flat_grad.zero_()

    @torch.no_grad()
    def step(self, max_grad_norm: float) -> None:
        """Scale the gradients to a global norm of at most ``max_grad_norm``, then one Adam step."""
        total_norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(self.grads, 2.0)), 2.0)
        self.flat_grad.mul_(torch.clamp(max_grad_norm / (total_norm + GRAD_NORM_EPSILON), max=1.0))
        self.steps += 1
        self.exp_avg.lerp_(self.flat_grad, 1 - self.beta1)
        self.exp_avg_sq.mul_(self.beta2)
        self.exp_avg_sq.addcmul_(self.flat_grad, self.flat_grad, value=1 - self.beta2)
        step_size = (self.lr / (1 - self.beta1**self.steps)) * -1
        denominator = self.exp_avg_sq.sqrt()
        denominator.div_((1 - self.beta2**self.steps) ** 0.5)
        denominator.add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denominator, value=step_size)


class PPOLossGradients:
    """The gradients of PPO's minibatch loss, written out: autograd's kernels in autograd's order.

    On a minibatch of ``rows`` rows, with ``r = exp(log_prob - old_log_prob)`` and advantages ``A``::

        policy_loss = mean(max(-A * r, -A * clamp(r, 1 - clip, 1 + clip)))
        value_loss = 0.5 * mean(max((v - R)^2, (v_old + clamp(v - v_old, -clip, clip) - R)^2))
                     (without clip_vloss: 0.5 * mean((v - R)^2))
        loss = policy_loss - ent_coef * mean(entropy) + vf_coef * value_loss

    :meth:`__call__` runs the forward pass and the backward pass by hand, each gradient by the
    kernel autograd's derivative formula runs, on the same operands, summed in the order
    autograd's engine sums them, so the gradients are autograd's to the bit
    (tests/protocols/test_ppo.py compares them on training minibatches). They are written into
    the parameters' ``.grad``, then ``gradients`` (the one tensor that holds them all,
    :attr:`ClippedAdam.flat_grad`) gets ``+ 0.0``: autograd adds into zeroed buffers, ``0 + g``,
    which differs from ``g`` only in turning a ``-0.0`` into ``+0.0``. Autograd would record
    about 45 nodes per minibatch and run them through its engine; at 128 rows that bookkeeping,
    not the arithmetic, was most of an update's cost. The gradients that reach each ``mean``
    (``1 / rows`` times the loss coefficients) are the same for every minibatch and computed once.
    The loss value itself is never needed, so it is not formed.

    Args:
        agent: the agent whose parameters' ``.grad`` receive the gradients.
        gradients: the tensor holding every ``.grad`` of ``agent`` (:attr:`ClippedAdam.flat_grad`).
        rows: the minibatch size.
        clip_coef, clip_vloss, ent_coef, vf_coef: as the protocol's parameters.
    """

    def __init__(
        self, agent: Agent, gradients: torch.Tensor, rows: int, clip_coef: float, clip_vloss: bool, ent_coef: float, vf_coef: float,
    ) -> None:
        self.agent = agent
        self.gradients = gradients
        self.low, self.high = 1.0 - clip_coef, 1.0 + clip_coef
        self.clip_coef = clip_coef
        self.clip_vloss = clip_vloss
        act_dim = agent.actor_logstd.shape[-1]
        seed = torch.ones(())  # loss.backward()'s initial gradient; below, each node's formula
        value_mean = torch.mul(torch.mul(seed, vf_coef), 0.5)  # vf_coef * value_loss, 0.5 * mean(...)
        self.value_rows = value_mean.expand(rows) / rows  # mean's gradient
        self.value_halves = self.value_rows / 2  # maximum's gradient where its operands tie
        self.policy_rows = seed.expand(rows) / rows
        self.policy_halves = self.policy_rows / 2
        entropy_mean = torch.mul(seed.neg(), ent_coef)  # - ent_coef * mean(entropy)
        self.entropy_grad = (entropy_mean.expand(rows) / rows).unsqueeze(-1).expand(rows, act_dim)
        self.zero = torch.scalar_tensor(0.0)  # clamp's gradient outside its range

    def __call__(
        self, obs: torch.Tensor, actions: torch.Tensor, old_log_probs: torch.Tensor,
        advantages: torch.Tensor, returns: torch.Tensor, old_values: torch.Tensor,
    ) -> None:
        """Set every parameter's ``.grad`` to the loss's gradient on this minibatch, as
        ``zero_grad()`` and ``loss.backward()`` would (run it under ``torch.no_grad``)."""
        agent = self.agent
        actor_hidden: list[torch.Tensor] = []
        critic_hidden: list[torch.Tensor] = []
        mean = forward_mlp(obs, agent._actor_layers, actor_hidden)
        logstd = agent.actor_logstd.expand_as(mean)
        log_prob, diff, inv_std, z = gaussian_log_prob_terms(actions, mean, logstd)
        value = forward_mlp(obs, agent._critic_layers, critic_hidden).squeeze(-1)

        # policy_loss: torch.max's gradient goes to the larger operand, half to each where they tie.
        ratio = (log_prob - old_log_probs).exp()
        negative_advantages = -advantages
        unclipped = negative_advantages * ratio
        clipped = negative_advantages * ratio.clamp(self.low, self.high)
        tie = unclipped == clipped
        grad_unclipped = torch.where(tie, self.policy_halves, self.policy_rows).masked_fill_(unclipped < clipped, 0)
        grad_clipped = torch.where(tie, self.policy_halves, self.policy_rows).masked_fill_(unclipped > clipped, 0)
        in_range = (ratio >= self.low).logical_and_(ratio <= self.high)
        grad_ratio = torch.where(in_range, grad_clipped * negative_advantages, self.zero) + grad_unclipped * negative_advantages
        grad_log_prob = grad_ratio * ratio

        # value_loss: square's gradient is pow's, grad * (2 * x).
        if self.clip_vloss:
            change = value - old_values
            error = value - returns
            clipped_error = old_values + change.clamp(-self.clip_coef, self.clip_coef) - returns
            squared, clipped_squared = error.square(), clipped_error.square()
            tie = squared == clipped_squared
            grad_squared = torch.where(tie, self.value_halves, self.value_rows).masked_fill_(squared < clipped_squared, 0)
            grad_clipped_squared = torch.where(tie, self.value_halves, self.value_rows).masked_fill_(squared > clipped_squared, 0)
            grad_change = grad_clipped_squared * (clipped_error * 2.0)
            in_range = (change >= -self.clip_coef).logical_and_(change <= self.clip_coef)
            grad_value = grad_squared * (error * 2.0) + torch.where(in_range, grad_change, self.zero)
        else:
            grad_value = self.value_rows * ((value - returns) * 2.0)

        # log_prob = sum(-0.5 * z^2 - logstd - c): logstd's three uses (this "- logstd", z's
        # exp(-logstd), the entropy) add up in that order, then the expansion sums over the rows.
        grad_terms = grad_log_prob.unsqueeze(-1).expand_as(mean)
        grad_z = (grad_terms * -0.5) * (z * 2.0)
        grad_logstd_expanded = (grad_terms.neg() + ((grad_z * diff) * inv_std).neg()) + self.entropy_grad
        grad_mean = (grad_z * inv_std).neg()

        torch.sum(grad_logstd_expanded, 0, keepdim=True, out=agent.actor_logstd.grad)
        backward_mlp(grad_mean, obs, agent._actor_layers, actor_hidden)
        backward_mlp(grad_value.unsqueeze(-1), obs, agent._critic_layers, critic_hidden)
        self.gradients.add_(0.0)


def gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, logstd: torch.Tensor) -> torch.Tensor:
    """Log-density of ``action`` under a diagonal Gaussian, summed over the last axis.

    Written out rather than through ``torch.distributions.Normal``, whose construction and
    argument checks cost more than the networks on a 4-row batch.
    """
    return gaussian_log_prob_terms(action, mean, logstd)[0]


def gaussian_log_prob_terms(
    action: torch.Tensor, mean: torch.Tensor, logstd: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`gaussian_log_prob` and the terms its gradient needs: ``(log_prob, action - mean,
    exp(-logstd), z)`` with ``z = (action - mean) * exp(-logstd)``."""
    diff = action - mean
    inv_std = torch.exp(-logstd)
    z = diff * inv_std
    return (-0.5 * z.square() - logstd - HALF_LOG_TWO_PI).sum(-1), diff, inv_std, z


def generalised_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    dones: np.ndarray,
    next_value: np.ndarray,
    next_done: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> np.ndarray:
    """GAE(lambda) advantages of one rollout, shape ``(num_steps, num_envs)``, float32.

    ``dones[t]`` is 1 where the observation at step ``t`` starts a new episode; ``next_value``
    and ``next_done`` describe the observation after the last step (the bootstrap).
    """
    next_nonterminal = 1.0 - np.concatenate([dones[1:], next_done[None]])
    next_values = np.concatenate([values[1:], next_value[None]])
    deltas = rewards + gamma * next_values * next_nonterminal - values
    decays = gamma * gae_lambda * next_nonterminal
    advantages = np.empty_like(deltas)
    last_gae = np.zeros_like(next_value)
    for t in range(rewards.shape[0] - 1, -1, -1):  # only the recursion is sequential
        last_gae = deltas[t] + decays[t] * last_gae
        advantages[t] = last_gae
    return advantages.astype(np.float32)


def to_env_action(action: np.ndarray) -> np.ndarray:
    """Map normalised actions (any real) to the task's range: ``1.1 + 0.5 clip(a, -1, 1)``."""
    return np.asarray(ACTION_CENTRE + ACTION_HALF_RANGE * clip(np.array(action), -1.0, 1.0), np.float32)


def offset_env_action(action: np.ndarray) -> np.ndarray:
    """Evolution Gym 1.x's map of raw policy actions: ``clip(1 + a, 0.6, 1.6)`` (the paper's)."""
    return np.asarray(clip(action + EVOGYM_ACTION_OFFSET, ACTION_LOW, ACTION_HIGH), np.float32)


# ---------------------------------------------------------------------------------------------
# The deterministic policy: evaluation during training, the kept artifact, replay
# ---------------------------------------------------------------------------------------------


class NumpyActor:
    """The actor-mean MLP evaluated in numpy, float32: ``HIDDEN_LAYERS`` tanh layers and a linear output.

    Args:
        weights: the MLP's ``nn.Sequential`` state-dict entries as float32 arrays
            (``"0.weight"``, ``"0.bias"``, ``"2.weight"``, ...; weights ``(out, in)``).
    """

    def __init__(self, weights: dict[str, np.ndarray]) -> None:
        linear = [2 * layer for layer in range(HIDDEN_LAYERS + 1)]  # Linear modules sit between the Tanh ones
        self.layers = [
            (np.ascontiguousarray(np.asarray(weights[f"{i}.weight"], np.float32).T), np.asarray(weights[f"{i}.bias"], np.float32))
            for i in linear
        ]

    @classmethod
    def of(cls, actor: nn.Sequential) -> NumpyActor:
        """A numpy copy of a torch actor-mean MLP's current weights."""
        return cls({key: value.detach().numpy() for key, value in actor.state_dict().items()})

    @property
    def sizes(self) -> tuple[int, int, int]:
        """``(obs_dim, hidden, act_dim)``."""
        return self.layers[0][0].shape[0], self.layers[0][0].shape[1], self.layers[-1][0].shape[1]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Mean actions ``(batch, act_dim)`` for float32 observations ``(batch, obs_dim)``."""
        x = obs
        for weight, bias in self.layers[:-1]:
            x = np.dot(x, weight)  # the same BLAS call as ``@``, with less dispatch
            x += bias
            np.tanh(x, out=x)
        weight, bias = self.layers[-1]
        x = np.dot(x, weight)
        x += bias
        return x


class DeterministicPolicy:
    """The mean action of a trained actor behind frozen observation normalisation.

    Built from the float32 arrays of :func:`policy_arrays` (the content of ``policy.npz``), so the
    policy evaluated during training and the one replayed from the artifact act identically.

    Args:
        arrays: ``actor.<name>`` weights of the actor-mean MLP, ``obs_mean``, ``obs_var`` and
            ``obs_clip`` (0-d); ``action_offset`` (0-d, 1.0) when the policy acts through
            :func:`offset_env_action`, absent for :func:`to_env_action`.
    """

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = arrays
        self.actor = NumpyActor({key.removeprefix("actor."): value for key, value in arrays.items() if key.startswith("actor.")})
        self.obs_mean, self.obs_var = arrays["obs_mean"], arrays["obs_var"]
        self.obs_clip = float(arrays["obs_clip"])
        self.env_action = offset_env_action if "action_offset" in arrays else to_env_action

    def __call__(self, observation: np.ndarray, step: int) -> np.ndarray:
        """Controller interface: the action for one observation (``step`` is unused)."""
        obs = normalise(np.asarray(observation, np.float32), self.obs_mean, self.obs_var, self.obs_clip)
        return self.env_action(self.actor(obs[None])[0])

    def to_bytes(self) -> bytes:
        """The ``.npz`` bytes of the arrays (load them back with :func:`load_policy`)."""
        buffer = io.BytesIO()
        np.savez(buffer, **self.arrays)
        return buffer.getvalue()


def policy_arrays(agent: Agent, obs_stats: RunningMeanStd, obs_clip: float, action_map: str) -> dict[str, np.ndarray]:
    """A float32 snapshot of the actor, the observation statistics and the action map."""
    arrays = {
        f"actor.{key}": value.detach().numpy().astype(np.float32)
        for key, value in agent.actor_mean.state_dict().items()
    }
    arrays["obs_mean"] = obs_stats.mean.astype(np.float32)
    arrays["obs_var"] = obs_stats.var.astype(np.float32)
    arrays["obs_clip"] = np.asarray(obs_clip, np.float32)
    if action_map == "offset":
        arrays["action_offset"] = np.asarray(EVOGYM_ACTION_OFFSET, np.float32)
    return arrays


def load_policy(data: bytes) -> DeterministicPolicy:
    """Rebuild the deterministic policy from the bytes of a ``policy.npz`` artifact (no pickles)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        return DeterministicPolicy({key: archive[key] for key in archive.files})


# ---------------------------------------------------------------------------------------------
# The protocol
# ---------------------------------------------------------------------------------------------


class PPOProtocol(Protocol):
    """PPO controller trained per design (the paper's inner loop); fitness = best deterministic return."""

    name: ClassVar[str] = "ppo"
    result_free: ClassVar[frozenset[str]] = Protocol.result_free | {"keep_policy"}
    description: ClassVar[str] = (
        "PPO controller trained per design (slow); ppo:preset=paper is the paper's evaluation, "
        "the only one comparable with its figures"
    )
    parameters: ClassVar[dict[str, Param]] = {
        "preset": Param(
            "none", "paper: every other parameter at the paper's value (MorphVAE ppo/run.py) unless given; "
            "none: the defaults below", choices=tuple(PRESETS),
        ),
        "steps": Param(DEFAULT_STEPS, f"training environment steps (the paper used {PAPER_PRESET['steps']})", low=1),
        "learning_rate": Param(2.5e-4, "Adam learning rate at the start", low=0.0, high=1.0),
        "anneal_lr": Param(True, "decay the learning rate linearly (to 0 at lr_horizon)"),
        "lr_horizon": Param(
            0, "environment steps over which the rate would reach 0 (0: this run's steps; the paper: 10000000)",
            low=0,
        ),
        "envs": Param(4, "parallel sub-environments in the vector env", low=1, high=256),
        "rollout_steps": Param(128, "steps per sub-environment per rollout", low=1, high=100_000),
        "update_epochs": Param(4, "passes over each rollout", low=1, high=100),
        "minibatches": Param(4, "minibatches per pass", low=1, high=100_000),
        "gamma": Param(0.99, "discount factor", low=0.0, high=1.0),
        "gae_lambda": Param(0.95, "GAE lambda", low=0.0, high=1.0),
        "clip_coef": Param(0.1, "PPO ratio clip range", low=0.0, high=10.0),
        "clip_vloss": Param(True, "clip the value loss around the old values"),
        "norm_adv": Param(True, "standardise advantages"),
        "adv_norm_scope": Param(
            "minibatch", "standardise advantages per minibatch, or over the whole rollout (the paper)",
            choices=("minibatch", "batch"),
        ),
        "adv_norm_eps": Param(1e-8, "added to the advantages' standard deviation (the paper: 1e-5)", low=0.0, high=1.0),
        "ent_coef": Param(0.01, "entropy bonus coefficient", low=0.0, high=10.0),
        "vf_coef": Param(0.5, "value loss coefficient", low=0.0, high=100.0),
        "max_grad_norm": Param(0.5, "gradient norm clip", low=0.0, high=1e6),
        "hidden": Param(64, "units per hidden layer of actor and critic (2 layers, tanh)", low=1, high=4096),
        "actor_gain": Param(0.01, "orthogonal-init gain of the action-mean head (the paper: 1)", low=0.0, high=100.0),
        "critic_gain": Param(1.0, "orthogonal-init gain of the value head (the paper: sqrt 2)", low=0.0, high=100.0),
        "action_map": Param(
            "normalised", "normalised: command 1.1 + 0.5 clip(a, -1, 1); offset: clip(1 + a, 0.6, 1.6), "
            "Evolution Gym 1.x's (the paper)", choices=ACTION_MAPS,
        ),
        "obs_clip": Param(10.0, "normalised observations are clipped to +-this", low=0.0, high=1e6),
        "reward_clip": Param(10.0, "normalised rewards are clipped to +-this", low=0.0, high=1e6),
        "eval_interval": Param(50, "updates between deterministic evaluation episodes", low=1, high=1_000_000),
        "eval_from_first": Param(
            False, "evaluate after updates 1, 1 + eval_interval, ... (the paper) instead of after "
            "every eval_interval-th and the last",
        ),
        "eval_min_episodes": Param(
            0, "skip an evaluation point until this many training episodes have ended (the paper: 2)", low=0,
        ),
        "keep_policy": Param(True, "keep the best policy's weights as the artifact policy.npz"),
    }

    def __init__(self, **params: Any) -> None:
        preset = self.parameters["preset"].coerce(self.name, "preset", params.get("preset", "none"))
        super().__init__(**(PRESETS[preset] | params))
        batch = self.params["envs"] * self.params["rollout_steps"]
        if self.params["steps"] < batch:
            raise ParameterError(
                f"ppo: parameter 'steps' must be at least envs * rollout_steps = {batch}, got {self.params['steps']}"
            )
        if 0 < self.params["lr_horizon"] < self.params["steps"]:
            raise ParameterError(
                f"ppo: parameter 'lr_horizon' ({self.params['lr_horizon']}) must be 0 or at least 'steps' "
                f"({self.params['steps']}): a shorter horizon would drive the learning rate below 0"
            )
        if batch % self.params["minibatches"]:
            raise ParameterError(
                f"ppo: parameter 'minibatches' ({self.params['minibatches']}) must divide "
                f"envs * rollout_steps = {batch}"
            )

    @property
    def updates(self) -> int:
        """Number of PPO updates: ``steps // (envs * rollout_steps)``."""
        return self.params["steps"] // (self.params["envs"] * self.params["rollout_steps"])

    @property
    def lr_horizon_updates(self) -> int:
        """Updates over which the learning rate decays to 0: ``lr_horizon`` (or ``steps``) // batch.

        The original divides as ``int(num_env_steps) // num_steps // num_processes`` (run.py:118-119).
        """
        horizon = self.params["lr_horizon"] or self.params["steps"]
        return max(1, horizon // (self.params["envs"] * self.params["rollout_steps"]))

    def evaluation_updates(self) -> list[int]:
        """The updates (counted from 1) after which the deterministic policy may be evaluated.

        With ``eval_from_first``: 1, 1 + interval, ... (run.py:205-206 evaluates after the
        0-based update j when j % interval == 0); otherwise every interval-th and the last.
        A point is skipped while fewer than ``eval_min_episodes`` training episodes have ended.
        """
        interval = self.params["eval_interval"]
        if self.params["eval_from_first"]:
            return list(range(1, self.updates + 1, interval))
        points = list(range(interval, self.updates + 1, interval))
        return points if points and points[-1] == self.updates else points + [self.updates]

    def cost(self, task: EnvTask) -> int:
        """Training steps plus one evaluation episode per evaluation point (and the fallback), at most."""
        training = self.updates * self.params["envs"] * self.params["rollout_steps"]
        points = self.evaluation_updates()
        fallback = self.params["eval_min_episodes"] > 0 and points[-1] != self.updates
        return training + (len(points) + fallback) * task.max_episode_steps

    def evaluate(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        """Train PPO on ``design`` for ``steps`` steps; fitness = the best deterministic return."""
        with single_threaded_torch(), torch.no_grad():  # gradients are computed by hand (PPOLossGradients)
            return self._train(task, design, int(seed))

    def _train(self, task: EnvTask, design: np.ndarray, seed: int) -> Evaluation:
        p = self.params
        num_envs, num_steps = p["envs"], p["rollout_steps"]
        batch_size = num_envs * num_steps
        minibatch_size = batch_size // p["minibatches"]
        evaluation_points = set(self.evaluation_updates())
        generator = torch.Generator().manual_seed(seed)

        envs = EpisodeEndVectorEnv([partial(task.make_env, design) for _ in range(num_envs)])
        eval_env = task.make_env(design)
        try:
            obs_dim = int(np.prod(envs.single_observation_space.shape))
            act_dim = int(np.prod(envs.single_action_space.shape))
            agent = Agent(obs_dim, act_dim, p["hidden"], generator, p["actor_gain"], p["critic_gain"])
            env_action = offset_env_action if p["action_map"] == "offset" else to_env_action
            lr_horizon = self.lr_horizon_updates
            batch_norm_adv = p["norm_adv"] and p["adv_norm_scope"] == "batch"
            minibatch_norm_adv = p["norm_adv"] and p["adv_norm_scope"] == "minibatch"
            optimizer = ClippedAdam(list(agent.parameters()), lr=p["learning_rate"], eps=ADAM_EPSILON)
            loss_gradients = PPOLossGradients(
                agent, optimizer.flat_grad, minibatch_size, p["clip_coef"], p["clip_vloss"], p["ent_coef"], p["vf_coef"]
            )
            observe = ObservationNormaliser(num_envs, obs_dim, p["obs_clip"], envs.single_observation_space.dtype)
            obs_stats = observe.stats
            return_normaliser = ReturnNormaliser(num_envs, p["gamma"], p["reward_clip"])

            # Rollout storage (numpy; the torch tensors of the update share its memory).
            obs = np.zeros((num_steps, num_envs, obs_dim), np.float32)
            actions = np.zeros((num_steps, num_envs, act_dim), np.float32)
            raw_rewards = np.zeros((num_steps, num_envs), np.float64)
            episode_ends = np.zeros((num_steps, num_envs), np.bool_)  # an episode ended at this step
            dones = np.zeros((num_steps, num_envs), np.float32)  # obs[t] starts a new episode

            # Bookkeeping of training episodes (raw rewards) and deterministic evaluations.
            episode_returns = np.zeros(num_envs)
            finished_returns: list[float] = []
            unstable_episodes = 0
            evaluations: list[dict[str, Any]] = []
            best: dict[str, Any] | None = None
            eval_steps = 0

            raw_obs, _ = envs.reset(seed=seed + 1)
            next_obs = observe(raw_obs.reshape(num_envs, obs_dim))
            next_done = np.zeros(num_envs, np.float32)

            for update in range(1, self.updates + 1):
                if p["anneal_lr"]:
                    fraction = 1.0 - (update - 1.0) / lr_horizon
                    optimizer.lr = fraction * p["learning_rate"]

                # 1. Collect a rollout of num_steps steps in every sub-environment with the
                #    current policy, acting in numpy. The scaled rewards, log-probabilities and
                #    values (nothing in the rollout depends on them) are computed for the whole
                #    rollout at once afterwards.
                actor = NumpyActor.of(agent.actor_mean)
                scaled_noise = (agent.actor_logstd.detach().exp() * torch.randn((num_steps, num_envs, act_dim), generator=generator)).numpy()
                for step in range(num_steps):
                    obs[step] = next_obs
                    np.add(actor(next_obs), scaled_noise[step], out=actions[step])

                    raw_obs, reward, terminated, truncated, infos = envs.step(env_action(actions[step]))
                    done = np.logical_or(terminated, truncated, out=episode_ends[step])
                    raw_rewards[step] = reward
                    episode_returns += reward
                    if infos:
                        for index in np.flatnonzero(done):
                            finished_returns.append(float(episode_returns[index]))
                            episode_returns[index] = 0.0
                        unstable_flags = infos["final_info"].get("unstable")
                        if unstable_flags is not None:
                            unstable_episodes += int(np.count_nonzero(np.asarray(unstable_flags, bool) & done))

                    observe(raw_obs.reshape(num_envs, obs_dim))  # into next_obs
                dones[0], dones[1:] = next_done, episode_ends[:-1]
                next_done = episode_ends[-1].astype(np.float32)
                rewards = return_normaliser(raw_rewards, episode_ends).astype(np.float32)

                # 2. Generalised advantage estimates, bootstrapped from the last observation.
                b_obs = torch.from_numpy(obs.reshape(batch_size, obs_dim))
                b_actions = torch.from_numpy(actions.reshape(batch_size, act_dim))
                b_logprobs, _, b_values = agent.evaluate_actions(b_obs, b_actions)
                values = b_values.numpy().reshape(num_steps, num_envs)
                next_value = agent.value(torch.from_numpy(next_obs)).numpy()
                advantages = generalised_advantages(
                    rewards, values, dones, next_value, next_done, p["gamma"], p["gae_lambda"]
                )
                returns = advantages + values
                if batch_norm_adv:  # ikostrikov's algo/ppo.py:35-37
                    advantages = (advantages - advantages.mean()) / (advantages.std(ddof=1) + p["adv_norm_eps"])

                # 3. Optimise the clipped surrogate objective on shuffled minibatches (the batch
                #    is permuted once per epoch and split into consecutive minibatches).
                batch = (b_obs, b_actions, b_logprobs, torch.from_numpy(advantages.reshape(-1)), torch.from_numpy(returns.reshape(-1)), b_values)
                for _ in range(p["update_epochs"]):
                    order = torch.randperm(batch_size, generator=generator)
                    minibatches = zip(*(column[order].split(minibatch_size) for column in batch), strict=True)
                    for mb_obs, mb_actions, mb_logprobs, mb_advantages, mb_returns, mb_values in minibatches:
                        if minibatch_norm_adv:
                            mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + p["adv_norm_eps"])
                        loss_gradients(mb_obs, mb_actions, mb_logprobs, mb_advantages, mb_returns, mb_values)
                        optimizer.step(p["max_grad_norm"])

                # 4. Evaluate the deterministic policy; keep the best one. If no point qualified
                #    (too few training episodes), the last update is evaluated: the original
                #    would return -inf.
                qualifies = update in evaluation_points and len(finished_returns) >= p["eval_min_episodes"]
                if qualifies or (best is None and update == self.updates):
                    policy = DeterministicPolicy(policy_arrays(agent, obs_stats, p["obs_clip"], p["action_map"]))
                    episode = run_episode(eval_env, policy, seed, task.max_episode_steps)
                    eval_steps += episode.length
                    evaluations.append(
                        {"update": update, "steps": update * batch_size, "return": episode.episode_return}
                    )
                    if best is None or episode.episode_return > best["episode"].episode_return:
                        best = {"update": update, "episode": episode, "policy": policy}
        finally:
            envs.close()
            eval_env.close()

        assert best is not None  # the last update is evaluated when no point was
        recent = finished_returns[-10:]
        info: dict[str, Any] = best["episode"].to_info() | {
            "reset_seed": seed,
            "best_update": best["update"],
            "evaluations": evaluations,
            "train_steps": self.updates * batch_size,
            "env_steps": self.updates * batch_size + eval_steps,
            "train_episodes": len(finished_returns),
            "train_recent_mean_return": float(np.mean(recent)) if recent else None,
            "unstable_train_episodes": unstable_episodes,
        }
        artifacts = {POLICY_ARTIFACT: best["policy"].to_bytes()} if p["keep_policy"] else {}
        return Evaluation(fitness=best["episode"].episode_return, info=info, artifacts=artifacts)

    def controller(self, design: np.ndarray, evaluation: Evaluation) -> Controller:
        """The best policy of ``evaluation`` (replay it from ``info["reset_seed"]``).

        Raises:
            KeyError: the evaluation kept no policy (``keep_policy=false``).
        """
        if POLICY_ARTIFACT not in evaluation.artifacts:
            raise KeyError(f"ppo: the evaluation kept no {POLICY_ARTIFACT} (it ran with keep_policy=false)")
        return load_policy(evaluation.artifacts[POLICY_ARTIFACT])
