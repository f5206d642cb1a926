"""Reward terms from the safety layer: P_singularity and P_velocity."""

from __future__ import annotations

import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.safety import FuzzySafety, joint_vel_l2, singularity_fuzzy_penalty


def test_singularity_penalty_is_one_minus_the_soft_score_and_differentiable():
    fuzzy = FuzzySafety.default(dtype=torch.float64)
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = torch.tensor(
        [kin.model.poses["ready"], kin.model.poses["home"]], dtype=torch.float64, requires_grad=True
    )
    m = kin.metrics(q)
    score = fuzzy(m.manipulability, m.condition_number, torch.zeros(2, dtype=torch.float64), hard=False).score
    p = singularity_fuzzy_penalty(score)
    assert torch.allclose(p, 1.0 - score)
    assert 0.0 <= p[0].item() < 0.2 < 0.5 < p[1].item() <= 1.0
    p[0].backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_joint_velocity_penalty():
    qd_max = torch.tensor([2.0, 2.0, 4.0, 4.0, 4.0, 4.0])
    qd = torch.tensor([[2.0, 0.0, 0.0, 0.0, 0.0, 0.0], [2.0, -2.0, 4.0, -4.0, 4.0, 4.0]])
    assert torch.allclose(joint_vel_l2(qd, qd_max), torch.tensor([1.0 / 6.0, 1.0]))
    assert torch.allclose(joint_vel_l2(qd), (qd * qd).mean(-1))
    assert joint_vel_l2(torch.zeros(3, 4, 6)).shape == (3, 4)
