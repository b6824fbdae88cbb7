"""The shared open-loop gait and the episode runner."""

from __future__ import annotations

import math

import numpy as np

from morphbench.core import SineGait, run_episode
from morphbench.protocols._gait import actuator_cells, travelling_wave_phases

DESIGN = np.array(
    [
        [0, 3, 0, 0, 0],
        [4, 1, 3, 0, 0],
        [2, 2, 2, 4, 3],
        [0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0],
    ]
)


def test_actuators_are_listed_row_major_from_the_top():
    assert actuator_cells(DESIGN).tolist() == [[0, 1], [1, 0], [1, 2], [2, 3], [2, 4]]


def test_travelling_wave_phase_decreases_along_x():
    phases = travelling_wave_phases(DESIGN, wavelength=5.0)
    np.testing.assert_allclose(phases, -2 * math.pi * np.array([1, 0, 2, 3, 4]) / 5)


def test_sine_gait_spans_the_action_range_and_repeats_with_its_period():
    gait = SineGait(period=8.0, amplitude=0.5, centre=1.1, phases=(0.0, math.pi / 2))
    actions = np.array([gait.action(t) for t in range(16)])
    assert actions.dtype == np.float32
    assert actions.min() >= 0.6 and actions.max() <= 1.6
    np.testing.assert_allclose(actions[2], [1.6, 1.1], atol=1e-6)  # a quarter period in
    np.testing.assert_allclose(actions[:8], actions[8:], atol=1e-6)


def test_sine_gait_clips_large_amplitudes_to_the_action_range():
    gait = SineGait(period=4.0, amplitude=1.0, centre=1.1, phases=(0.0,))
    assert [gait.action(t)[0] for t in (1, 3)] == [np.float32(1.6), np.float32(0.6)]


def test_gait_round_trips_through_json_info():
    gait = SineGait(period=12.5, amplitude=0.3, centre=1.0, phases=(0.1, -2.0))
    assert SineGait.from_info(gait.to_info()) == gait


def test_episode_runs_to_the_time_limit(task, design):
    env = task.make_env(design)
    episode = run_episode(env, lambda obs, t: np.full(env.action_space.shape, 1.1, np.float32), 0, 1000)
    assert episode.length == task.max_episode_steps
    assert not episode.terminated and not episode.unstable
    assert math.isclose(episode.episode_return, 0.5 * task.max_episode_steps, rel_tol=0.05)


def test_episode_stops_at_an_instability_with_its_penalty(standin, design):
    task = standin.PhaseTrackingTask(unstable_at=5)
    env = task.make_env(design)
    episode = run_episode(env, lambda obs, t: np.full(env.action_space.shape, 1.1, np.float32), 0, 1000)
    assert (episode.length, episode.terminated, episode.unstable) == (6, True, True)
    assert episode.episode_return < 5 * 1.0 + standin.UNSTABLE_PENALTY + 1e-9


def test_episode_is_capped_at_max_steps(task, design):
    env = task.make_env(design)
    episode = run_episode(env, lambda obs, t: np.full(env.action_space.shape, 1.1, np.float32), 0, 10)
    assert episode.length == 10


def test_without_a_step_limit_the_episode_runs_until_the_environment_ends_it_and_is_watched_throughout(task, design):
    env = task.make_env(design)
    watched: list[int] = []
    episode = run_episode(env, lambda obs, t: np.full(env.action_space.shape, 1.1, np.float32), 0, watch=watched.append)
    assert episode.length == task.max_episode_steps and episode.truncated and not episode.terminated
    assert watched == list(range(task.max_episode_steps + 1))  # after the reset, then after every step
    assert isinstance(episode.info, dict)


def test_a_step_limit_below_the_time_limit_stops_the_episode_untruncated(task, design):
    env = task.make_env(design)
    episode = run_episode(env, lambda obs, t: np.full(env.action_space.shape, 1.1, np.float32), 0, 10)
    assert (episode.length, episode.truncated, episode.terminated) == (10, False, False)
