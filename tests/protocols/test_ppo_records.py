"""A fixed ``ppo`` evaluation's records are the recorded ones, to the bit.

PPO's speed-ups must not change what it learns: the protocol-fidelity study and every stored
``ppo`` evaluation stay comparable only while a (task, design, seed, parameters) gives the same
fitness, evaluation curve and ``policy.npz`` bytes as before. The figures below were recorded
with main at 5b44e27 (before the flat-buffer Adam), four updates each, so they cover Adam's state
across steps, the learning-rate schedule, both running normalisers across rollouts and the
kept policy.

They are torch's, numpy's and Chipmunk's floating-point results on one platform (x86-64,
AVX512 kernels, the versions below); elsewhere they may legitimately differ, so the comparison
is skipped there.
"""

from __future__ import annotations

import hashlib
import platform

import numpy as np
import pymunk
import pytest
import torch

from morphbench.protocols.ppo import POLICY_ARTIFACT, PPOProtocol
from morphbench.registry import TASKS

RECORDED_PLATFORM = ("x86_64", "AVX512", "2.13.0+cpu", "2.4.6", "7.4.0")
"""(machine, torch's CPU kernels, torch, numpy, pymunk) the records were made on."""
DESIGN = np.array([[3, 3, 3, 3, 3], [3, 2, 2, 2, 3], [4, 4, 0, 4, 4], [4, 4, 0, 4, 4], [1, 1, 0, 1, 1]])
SEED = 7
SHORT_PAPER = {"preset": "paper", "steps": 2048, "eval_interval": 2, "eval_min_episodes": 0}
"""The paper's PPO for four updates, evaluated after updates 1 and 3."""
RECORDED = {
    ("Walker-v0", "defaults"): (
        {"steps": 2048, "eval_interval": 2},
        ["0x1.eeba2bd577800p-13", "0x1.a81bc12832800p-12"],
        "187cd56373cd3580cc33c390b9e47551cb767b2e02b1d6e6f466b04b4421f4f9",
    ),
    ("Walker-v0", "paper"): (
        SHORT_PAPER,
        ["-0x1.5bf2d6e086e80p-8", "0x1.140c4a5a8fa8cp-3"],
        "b837c87fbfaa3cd0015a5622dbe4b4c22342c4e4dce26d529a32333090a74843",
    ),
    ("Catcher-v0", "paper"): (
        SHORT_PAPER,
        ["-0x1.ecf1aa1ddf49bp+1", "-0x1.e923b23c9aca4p+1"],
        "5d0a2e33e3140b91494e2bdb578845ec1a6575775029cdd5db76abd6c99e82fc",
    ),
}
"""(task, parameters) -> (parameters, the evaluation returns as float.hex, sha256 of policy.npz)."""


def this_platform() -> tuple[str, str, str, str, str]:
    """The fingerprint :data:`RECORDED_PLATFORM` is compared with."""
    return (platform.machine(), torch.backends.cpu.get_cpu_capability(), torch.__version__, np.__version__, pymunk.version)


@pytest.mark.skipif(this_platform() != RECORDED_PLATFORM, reason="the records are this platform's floating-point results")
@pytest.mark.parametrize(("task_name", "label"), list(RECORDED))
def test_a_fixed_ppo_evaluation_reproduces_its_records_to_the_bit(task_name, label):
    params, returns, policy_digest = RECORDED[(task_name, label)]
    evaluation = PPOProtocol(**params).evaluate(TASKS.get(task_name), DESIGN, SEED)
    assert [point["return"].hex() for point in evaluation.info["evaluations"]] == returns
    assert evaluation.fitness == max(float.fromhex(value) for value in returns)
    assert hashlib.sha256(evaluation.artifacts[POLICY_ARTIFACT]).hexdigest() == policy_digest
