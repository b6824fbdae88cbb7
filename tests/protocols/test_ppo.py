"""The ``ppo`` protocol: the paper's PPO inner loop."""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np
import pytest
import torch

from morphbench.params import ParameterError
from morphbench.protocols import ppo
from morphbench.threads import single_threaded_torch
from morphbench.protocols._rollout import run_episode
from morphbench.protocols.ppo import (
    POLICY_ARTIFACT,
    Agent,
    ClippedAdam,
    NumpyActor,
    ObservationNormaliser,
    PPOLossGradients,
    PPOProtocol,
    ReturnNormaliser,
    RunningMeanStd,
    generalised_advantages,
    load_policy,
    offset_env_action,
    to_env_action,
)

SHORT = {"steps": 1024, "eval_interval": 1}
"""Two updates of 4 x 128 steps, evaluated after each."""


def test_defaults_are_the_papers_hyperparameters():
    p = PPOProtocol().params
    assert (p["learning_rate"], p["anneal_lr"], p["rollout_steps"], p["envs"]) == (2.5e-4, True, 128, 4)
    assert (p["update_epochs"], p["minibatches"], p["clip_coef"], p["ent_coef"]) == (4, 4, 0.1, 0.01)
    assert (p["vf_coef"], p["max_grad_norm"], p["gamma"], p["gae_lambda"]) == (0.5, 0.5, 0.99, 0.95)
    assert (p["hidden"], p["eval_interval"]) == (64, 50)


def test_paper_preset_pins_every_value_to_the_source():
    # WoodySJR/MorphVAE ppo/run.py, ppo/arguments.py and MorphVAE/MorphVAE.py; Evolution Gym's
    # examples/ppo and evogym/envs/base.py at 7db4202; ikostrikov/pytorch-a2c-ppo-acktr-gail at 41332b7.
    p = PPOProtocol(preset="paper").params
    assert p["steps"] == 1001 * 4 * 128  # run.py:126,233-237 + algo_utils.py:42-43: j = 0..1000
    assert (p["envs"], p["rollout_steps"]) == (4, 128)  # MorphVAE.py:444-445
    assert (p["learning_rate"], p["anneal_lr"], p["lr_horizon"]) == (2.5e-4, True, 10_000_000)  # arguments.py:28,122-126,154-158
    assert (p["update_epochs"], p["minibatches"], p["clip_coef"]) == (4, 4, 0.1)  # arguments.py:87-101
    assert (p["ent_coef"], p["vf_coef"], p["max_grad_norm"]) == (0.01, 0.5, 0.5)  # arguments.py:55-69
    assert (p["gamma"], p["gae_lambda"]) == (0.99, 0.95)  # arguments.py:40-54
    assert p["clip_vloss"] is True  # algo/ppo.py:18,68-75
    assert (p["norm_adv"], p["adv_norm_scope"], p["adv_norm_eps"]) == (True, "batch", 1e-5)  # algo/ppo.py:35-37
    assert (p["hidden"], p["actor_gain"], p["critic_gain"]) == (64, 1.0, math.sqrt(2.0))  # model.py:199-216, distributions.py:80-84
    assert p["action_map"] == "offset"  # evogym@7db4202 envs/base.py:39-41,368-375
    assert (p["obs_clip"], p["reward_clip"]) == (10.0, 10.0)  # SB3 VecNormalize defaults, examples/ppo/envs.py:101-105
    assert (p["eval_interval"], p["eval_from_first"], p["eval_min_episodes"]) == (50, True, 2)  # arguments.py:117-121, run.py:205-206


def test_paper_schedule_evaluates_from_the_first_update_and_barely_decays_the_rate(task):
    protocol = PPOProtocol(preset="paper")
    assert protocol.updates == 1001
    assert protocol.evaluation_updates() == list(range(1, 1002, 50))  # 0-based j = 0, 50, ..., 1000
    assert protocol.lr_horizon_updates == 19_531  # int(10e6) // 128 // 4, run.py:118-119
    assert 1.0 - (protocol.updates - 1) / protocol.lr_horizon_updates == pytest.approx(0.9488, abs=1e-4)
    assert protocol.cost(task) == 1001 * 512 + 21 * task.max_episode_steps


def test_values_given_with_a_preset_override_it():
    p = PPOProtocol(preset="paper", steps=2048, eval_interval=1).params
    assert (p["steps"], p["eval_interval"], p["action_map"], p["preset"]) == (2048, 1, "offset", "paper")
    assert PPOProtocol().params["action_map"] == "normalised"


def test_an_unknown_preset_is_refused_with_the_choices():
    with pytest.raises(ParameterError, match="'preset' must be one of none, paper; got 'papers'"):
        PPOProtocol(preset="papers")


def test_evaluation_points_are_every_interval_and_the_last_update(task):
    protocol = PPOProtocol(steps=512 * 120, eval_interval=50)
    assert protocol.evaluation_updates() == [50, 100, 120]
    assert protocol.cost(task) == 120 * 512 + 3 * task.max_episode_steps
    assert PPOProtocol(steps=512 * 100).evaluation_updates() == [50, 100]


def test_too_few_steps_for_one_rollout_is_refused():
    with pytest.raises(ParameterError, match="'steps' must be at least envs \\* rollout_steps = 512"):
        PPOProtocol(steps=500)


def test_a_learning_rate_horizon_shorter_than_the_run_is_refused():
    with pytest.raises(ParameterError, match="'lr_horizon' \\(1024\\) must be 0 or at least 'steps' \\(2048\\)"):
        PPOProtocol(steps=2048, lr_horizon=1024)


def test_minibatches_must_divide_the_batch():
    with pytest.raises(ParameterError, match="'minibatches' \\(3\\) must divide"):
        PPOProtocol(minibatches=3)


def test_running_statistics_match_numpy_over_batches():
    rng = np.random.default_rng(0)
    data = rng.normal(3.0, 2.0, size=(400, 3))
    stats = RunningMeanStd((3,))
    for chunk in np.split(data, 10):
        stats.update(chunk)
    np.testing.assert_allclose(stats.mean, data.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(stats.var, data.var(axis=0), rtol=1e-4)


@pytest.mark.parametrize("num_envs", [1, 4, 9])
def test_folding_in_rows_at_once_is_folding_them_in_one_by_one_to_the_bit(num_envs):
    rng = np.random.default_rng(num_envs)
    rows = rng.normal(5.0, 3.0, size=(64, num_envs)) * rng.choice([1e-3, 1.0, 1e3], size=(64, 1))
    one_by_one, at_once = RunningMeanStd(()), RunningMeanStd(())
    at_once.update(rows[0])  # the same history before
    one_by_one.update(rows[0])
    variances = []
    for row in rows[1:]:
        one_by_one.update(row)
        variances.append(one_by_one.var)
    assert at_once.update_each(rows[1:]).tolist() == variances
    assert (at_once.mean, at_once.var, at_once.count) == (one_by_one.mean, one_by_one.var, one_by_one.count)


def test_a_rollouts_rewards_are_scaled_as_vecnormalize_does_step_by_step():
    rng = np.random.default_rng(3)
    rewards = rng.normal(0.5, 2.0, size=(2, 50, 4))
    ends = rng.random((2, 50, 4)) < 0.1
    normaliser = ReturnNormaliser(4, gamma=0.99, clip=1.5)
    returns, stats, expected = np.zeros(4), RunningMeanStd(()), []
    for step_rewards, step_ends in zip(rewards.reshape(100, 4), ends.reshape(100, 4), strict=True):
        returns = returns * 0.99 + step_rewards  # baselines' VecNormalize.step_wait
        stats.update(returns)
        expected.append(np.clip(step_rewards / np.sqrt(stats.var + 1e-8), -1.5, 1.5))
        returns[step_ends] = 0.0
    scaled = [normaliser(rollout_rewards, rollout_ends) for rollout_rewards, rollout_ends in zip(rewards, ends, strict=True)]
    assert np.array_equal(np.concatenate(scaled), np.array(expected))


def test_advantages_bootstrap_from_the_last_value_and_stop_at_episode_starts():
    rewards = np.ones((3, 1), np.float32)
    values = np.zeros((3, 1), np.float32)
    dones = np.array([[0.0], [0.0], [1.0]], np.float32)  # step 2 starts a new episode
    advantages = generalised_advantages(
        rewards, values, dones, np.array([5.0], np.float32), np.array([0.0], np.float32), gamma=0.5, gae_lambda=1.0
    )
    np.testing.assert_allclose(advantages[:, 0], [1.5, 1.0, 3.5])


def test_policy_actions_map_onto_the_action_range():
    actions = to_env_action(np.array([-3.0, -1.0, 0.0, 0.5, 7.0]))
    np.testing.assert_allclose(actions, [0.6, 0.6, 1.1, 1.35, 1.6], rtol=1e-6)


def test_evolution_gym_offset_adds_one_and_clips():
    actions = offset_env_action(np.array([-1.0, -0.4, 0.0, 0.3, 2.0], np.float32))
    np.testing.assert_allclose(actions, [0.6, 0.6, 1.0, 1.3, 1.6], rtol=1e-6)


def test_head_gains_set_the_initial_output_layers():
    agent = Agent(obs_dim=10, act_dim=3, hidden=64, generator=torch.Generator().manual_seed(0), actor_gain=1.0, critic_gain=math.sqrt(2.0))
    mean_head, value_head = agent.actor_mean[-1].weight.detach(), agent.critic[-1].weight.detach()
    torch.testing.assert_close(mean_head @ mean_head.T, torch.eye(3), atol=1e-5, rtol=0)  # orthogonal rows, gain 1
    assert value_head.norm().item() == pytest.approx(math.sqrt(2.0), rel=1e-5)
    assert torch.equal(agent.actor_logstd, torch.zeros(1, 3))  # distributions.py:84: log-std 0


def test_paper_code_path_skips_points_before_two_training_episodes(standin, design):
    task = standin.PhaseTrackingTask(episode_steps=256)  # 4 x 128 steps per update: first episodes end in update 2
    evaluation = PPOProtocol(preset="paper", steps=3 * 512, eval_interval=1).evaluate(task, design, 4)
    assert [e["update"] for e in evaluation.info["evaluations"]] == [2, 3]
    assert evaluation.fitness == max(e["return"] for e in evaluation.info["evaluations"])
    assert evaluation.info["env_steps"] == 3 * 512 + 2 * 256
    policy = load_policy(evaluation.artifacts[POLICY_ARTIFACT])
    assert policy.env_action is offset_env_action
    replay = run_episode(task.make_env(design), policy, evaluation.info["reset_seed"], task.max_episode_steps)
    assert replay.episode_return == evaluation.fitness


def test_without_a_qualifying_point_the_last_update_is_evaluated(standin, design):
    task = standin.PhaseTrackingTask(episode_steps=600)  # no training episode ends in 2 x 128 steps
    evaluation = PPOProtocol(preset="paper", steps=2 * 512, eval_interval=1).evaluate(task, design, 4)
    assert [e["update"] for e in evaluation.info["evaluations"]] == [2]
    assert evaluation.info["train_episodes"] == 0


def test_short_run_is_deterministic_and_records_its_evaluations(task, design):
    first = PPOProtocol(**SHORT).evaluate(task, design, 21)
    again = PPOProtocol(**SHORT).evaluate(task, design, 21)
    assert first.fitness == again.fitness
    assert first.artifacts[POLICY_ARTIFACT] == again.artifacts[POLICY_ARTIFACT]
    assert [e["update"] for e in first.info["evaluations"]] == [1, 2]
    assert first.fitness == max(e["return"] for e in first.info["evaluations"])
    assert first.info["train_steps"] == 1024
    assert first.info["train_episodes"] == 1024 // task.max_episode_steps
    assert first.info["env_steps"] == 1024 + 2 * task.max_episode_steps


def test_torch_thread_count_is_restored(task, design):
    before = torch.get_num_threads()
    PPOProtocol(**SHORT).evaluate(task, design, 0)
    assert torch.get_num_threads() == before


def test_kept_policy_is_plain_float32_arrays_and_replays_the_fitness(task, design):
    protocol = PPOProtocol(**SHORT)
    evaluation = protocol.evaluate(task, design, 5)
    blob = evaluation.artifacts[POLICY_ARTIFACT]
    with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
        assert all(archive[key].dtype == np.float32 for key in archive.files)
    assert zipfile.is_zipfile(io.BytesIO(blob))
    policy = load_policy(blob)
    replay = run_episode(task.make_env(design), policy, evaluation.info["reset_seed"], task.max_episode_steps)
    assert replay.episode_return == evaluation.fitness
    assert protocol.controller(design, evaluation)(np.zeros(policy.actor.sizes[0], np.float32), 0).shape == (
        task.make_env(design).action_space.shape
    )


def test_the_numpy_actor_computes_what_the_torch_actor_does():
    agent = Agent(obs_dim=7, act_dim=3, hidden=16, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for parameter in agent.actor_mean.parameters():  # leave the near-zero initial output layer
            parameter.normal_(generator=torch.Generator().manual_seed(1))
    obs = np.random.default_rng(0).normal(size=(5, 7)).astype(np.float32)
    with torch.no_grad():
        expected = agent.actor_mean(torch.from_numpy(obs)).numpy()
    actor = NumpyActor.of(agent.actor_mean)
    assert actor.sizes == (7, 16, 3)
    np.testing.assert_allclose(actor(obs), expected, rtol=1e-5, atol=1e-6)
    assert actor(obs).dtype == np.float32


def test_clipped_adam_computes_torchs_clipping_and_adam_bit_for_bit():
    shapes = [(64, 10), (64,), (64, 64), (64,), (3, 64), (3,), (1, 3)]
    ours = [torch.nn.Parameter(torch.randn(shape, generator=torch.Generator().manual_seed(i))) for i, shape in enumerate(shapes)]
    theirs = [torch.nn.Parameter(tensor.detach().clone()) for tensor in ours]
    clipped_adam = ClippedAdam(ours, lr=2.5e-4, eps=1e-5)
    adam = torch.optim.Adam(theirs, lr=2.5e-4, eps=1e-5, foreach=True)
    assert all(torch.equal(mine, reference) for mine, reference in zip(ours, theirs, strict=True))
    generator = torch.Generator().manual_seed(99)
    for step in range(30):
        lr = 2.5e-4 * (1.0 - step / 40)
        clipped_adam.lr = adam.param_groups[0]["lr"] = lr
        scale = 0.01 if step % 2 else 10.0  # alternately below and above the clip norm
        clipped_adam.zero_grad()
        for mine, reference in zip(ours, theirs, strict=True):
            reference.grad = scale * torch.randn(mine.shape, generator=generator)
            if step == 3:
                reference.grad[0] = -0.0  # a zero of either sign updates alike
            mine.grad += reference.grad  # as autograd accumulates into the buffer
        clipped_adam.step(0.5)
        torch.nn.utils.clip_grad_norm_(theirs, 0.5, foreach=True)
        adam.step()
    assert all(torch.equal(mine, reference) for mine, reference in zip(ours, theirs, strict=True))


def test_clipped_adam_holds_the_agents_parameters_and_gradients_in_its_buffers():
    agent = Agent(obs_dim=7, act_dim=3, hidden=16, generator=torch.Generator().manual_seed(0))
    before = {name: value.detach().clone() for name, value in agent.state_dict().items()}
    optimizer = ClippedAdam(list(agent.parameters()), lr=2.5e-4, eps=1e-5)
    assert all(torch.equal(value, before[name]) for name, value in agent.state_dict().items())
    obs, actions = torch.randn(5, 7), torch.randn(5, 3)
    optimizer.zero_grad()
    log_prob, entropy, value = agent.evaluate_actions(obs, actions)
    (log_prob.sum() + entropy.sum() + value.sum()).backward()
    for parameter in agent.parameters():
        assert within(parameter.grad, optimizer.flat_grad) and within(parameter, optimizer.flat)
        assert parameter.data_ptr() % 64 == 0  # where torch's allocator would place it
    assert optimizer.flat_grad.count_nonzero() > 0
    optimizer.step(0.5)
    assert not any(torch.equal(value, before[name]) for name, value in agent.state_dict().items())


def autograd_loss(agent, obs, actions, old_log_probs, advantages, returns, old_values, clip, clip_vloss, ent_coef, vf_coef):
    """PPO's minibatch loss as the protocol computed it with autograd before the gradients were written out."""
    log_prob, entropy, value = agent.evaluate_actions(obs, actions)
    ratio = (log_prob - old_log_probs).exp()
    policy_loss = torch.max(-advantages * ratio, -advantages * ratio.clamp(1.0 - clip, 1.0 + clip)).mean()
    if clip_vloss:
        clipped = old_values + (value - old_values).clamp(-clip, clip)
        value_loss = 0.5 * torch.max((value - returns).square(), (clipped - returns).square()).mean()
    else:
        value_loss = 0.5 * (value - returns).square().mean()
    return policy_loss - ent_coef * entropy.mean() + vf_coef * value_loss, ratio


@pytest.mark.parametrize(
    ("rows", "obs_dim", "act_dim", "clip_vloss", "ent_coef", "vf_coef"),
    [(128, 64, 8, True, 0.01, 0.5), (100, 7, 3, False, 0.0, 1.0), (5, 69, 8, True, 0.3, 0.5)],
)
def test_hand_written_gradients_are_autograds_to_the_bit(rows, obs_dim, act_dim, clip_vloss, ent_coef, vf_coef):
    with single_threaded_torch():  # as in an evaluation (two threads on a busy machine cost seconds)
        check_hand_written_gradients(rows, obs_dim, act_dim, clip_vloss, ent_coef, vf_coef)


def check_hand_written_gradients(rows, obs_dim, act_dim, clip_vloss, ent_coef, vf_coef):
    """Twelve Adam steps on one minibatch, comparing the gradients with autograd's before each."""
    agent = Agent(obs_dim, act_dim, 64, torch.Generator().manual_seed(rows), actor_gain=1.0, critic_gain=math.sqrt(2.0))
    optimizer = ClippedAdam(list(agent.parameters()), lr=3e-3, eps=1e-5)
    gradients = PPOLossGradients(agent, optimizer.flat_grad, rows, 0.1, clip_vloss, ent_coef, vf_coef)
    generator = torch.Generator().manual_seed(1)
    obs = torch.randn(rows, obs_dim, generator=generator).clamp(-10, 10)
    obs[:, 0] = 0.0  # a constant input: its weights' gradients are sums of zeros
    with torch.no_grad():
        actions = agent.actor_mean(obs) + torch.randn(rows, act_dim, generator=generator)
        old_log_probs, _, old_values = agent.evaluate_actions(obs, actions)  # ratio 1: every max ties at first
    advantages = torch.randn(rows, generator=generator)
    advantages[::7] = 0.0
    returns = old_values + torch.randn(rows, generator=generator) * 0.2
    clipped_rows = 0
    for _ in range(12):  # Adam steps move the ratios and values past the clip range
        optimizer.zero_grad()
        loss, ratio = autograd_loss(agent, obs, actions, old_log_probs, advantages, returns, old_values, 0.1, clip_vloss, ent_coef, vf_coef)
        loss.backward()
        expected = optimizer.flat_grad.clone()
        optimizer.flat_grad.fill_(float("nan"))  # the hand-written pass must overwrite every gradient
        with torch.no_grad():
            gradients(obs, actions, old_log_probs, advantages, returns, old_values)
        padding = torch.isnan(optimizer.flat_grad)  # between the tensors of the flat buffer
        assert torch.equal(optimizer.flat_grad[~padding].view(torch.int32), expected[~padding].view(torch.int32))
        clipped_rows += int(((ratio - 1.0).abs() > 0.1).sum())
        optimizer.step(0.5)
    assert clipped_rows > 0


@pytest.mark.skipif(ppo._observe is None, reason="the compiled observation step is not built")
@pytest.mark.parametrize(("num_envs", "obs_dim", "clip"), [(4, 64, 10.0), (1, 2, 10.0), (9, 69, 1.0), (13, 5, 0.0)])
def test_the_compiled_observation_step_is_numpys_to_the_bit(num_envs, obs_dim, clip):
    rng = np.random.default_rng(obs_dim)
    compiled, numpy_path = ObservationNormaliser(num_envs, obs_dim, clip), ObservationNormaliser(num_envs, obs_dim, clip, compiled=False)
    assert compiled.compiled and not numpy_path.compiled
    for step in range(60):
        observations = (rng.normal(size=(num_envs, obs_dim)) * 10.0 ** rng.integers(-15, 15)).astype(np.float32)
        observations[:, step % obs_dim] = -0.0 if step % 2 else 0.0
        if step % 3 == 0:
            observations[:] = observations[0]  # no spread across the rows
        assert compiled(observations).tobytes() == numpy_path(observations).tobytes()
        assert compiled.stats.mean.tobytes() == numpy_path.stats.mean.tobytes()
        assert compiled.stats.var.tobytes() == numpy_path.stats.var.tobytes()
        assert compiled.stats.count == numpy_path.stats.count


def test_a_single_observation_column_takes_the_numpy_path():
    assert not ObservationNormaliser(4, 1, 10.0).compiled  # numpy sums one column pairwise
    assert not ObservationNormaliser(4, 8, 10.0, np.float64).compiled


def within(tensor: torch.Tensor, buffer: torch.Tensor) -> bool:
    """True when ``tensor``'s memory lies inside ``buffer``'s."""
    start = buffer.data_ptr()
    return start <= tensor.data_ptr() < start + buffer.element_size() * buffer.numel()


def test_no_artifact_when_the_policy_is_not_kept(task, design):
    protocol = PPOProtocol(**SHORT, keep_policy=False)
    evaluation = protocol.evaluate(task, design, 5)
    assert evaluation.artifacts == {}
    with pytest.raises(KeyError, match="keep_policy=false"):
        protocol.controller(design, evaluation)


def test_unstable_training_episodes_are_counted(standin, design):
    task = standin.PhaseTrackingTask(unstable_at=7)
    evaluation = PPOProtocol(**SHORT).evaluate(task, design, 1)
    assert evaluation.info["unstable_train_episodes"] == evaluation.info["train_episodes"] == 1024 // 8
    assert evaluation.info["unstable"] is True


@pytest.mark.slow
def test_ppo_learns_the_stand_in_task(task, design):
    evaluation = PPOProtocol(steps=512 * 30, eval_interval=5).evaluate(task, design, 3)
    returns = [e["return"] for e in evaluation.info["evaluations"]]
    assert returns[-1] > returns[0] + 10.0
    assert evaluation.fitness > 0.8 * task.max_episode_steps
