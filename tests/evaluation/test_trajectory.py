"""The classical baseline: a cell-aware IK goal and a time-optimal joint trajectory (ruckig)."""

from __future__ import annotations

import math

import pytest
import torch

pytest.importorskip("ruckig")

from ur10rl.evaluation.trajectory import TimeOptimalPlanner
from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.cells import SingularityCells
from ur10rl.safety import EmergencyThresholds


@pytest.fixture(scope="module")
def pairs():
    from ur10rl.envs import make_env

    env = make_env("kinematic", num_envs=32, seed=12345)
    env.reset()
    return env.q.double().clone(), env.target.double().clone()


def _planner(accel: float = 4.0, speed: float = math.inf) -> TimeOptimalPlanner:
    kin = load_kinematics("ur10", dtype=torch.float64)
    return TimeOptimalPlanner(kin, EmergencyThresholds.default(), 0.05, speed, accel, 0.01)


def test_the_goal_is_in_the_start_cell_at_the_target_and_the_command_within_the_limits(pairs):
    q0, target = pairs
    p = _planner(speed=1.0)
    far = torch.tensor([[3.0, 0.0, 0.5]], dtype=torch.float64)  # out of reach: no plan
    q, tgt = torch.cat([q0, q0[:1]]), torch.cat([target, far])
    cmd = p(q, torch.zeros_like(q), tgt)
    assert bool(p.planned[:-1].all()) and not bool(p.planned[-1])
    assert torch.equal(cmd[-1], torch.zeros(6, dtype=cmd.dtype))  # nothing to plan: hold still
    goal = p.goal[:-1]
    assert bool(SingularityCells(p.kin.model).same(goal, q0).all())
    assert float((p.kin.position(goal) - target).norm(dim=-1).max()) < 1e-9
    torch.testing.assert_close(goal[:, 5], q0[:, 5])  # wrist 3 does not move tool0: it stays
    lo, hi = p.kin.q_min.double(), p.kin.q_max.double()
    for j in (0, 3):  # the nearest whole turn of the base and wrist 1 that the limits allow
        for other in (goal[:, j] - 2 * math.pi, goal[:, j] + 2 * math.pi):
            nearer = (other - q0[:, j]).abs() < (goal[:, j] - q0[:, j]).abs() - 1e-9
            assert not bool((nearer & (other >= lo[j]) & (other <= hi[j])).any())
    assert float(cmd.abs().max()) <= 1.0 + 1e-9
    # from rest, one period of speedJ's acceleration at most
    assert float(cmd.abs().max()) <= 4.0 * 0.05 + 1e-6
    assert not bool(p.planned_for(far)[0]) and bool(p.planned_for(target[:3]).all())


def test_at_the_goal_and_at_rest_the_command_is_zero(pairs):
    q0, target = pairs
    p = _planner()
    p(q0, torch.zeros_like(q0), target)
    cmd = p(p.goal.clone(), torch.zeros_like(q0), target)
    assert float(cmd.abs().max()) < 1e-9


def test_it_follows_its_plan_to_the_goal_on_an_arm_that_follows_speedj():
    """The arm ramps to each command at speedJ's acceleration (ur10rl.motion): the planner, re-planning
    from the measured state every period, brings it to the goal and to rest."""
    from ur10rl.envs import make_env

    env = make_env("kinematic", num_envs=8, seed=7)
    env.reset()
    q, target = env.q.double().clone(), env.target.double().clone()
    p = _planner()
    qd = torch.zeros_like(q)
    for _ in range(200):  # 10 s
        cmd = p(q, qd, target)
        step = (cmd - qd).clamp(-4.0 * 0.05, 4.0 * 0.05)  # one period at 4 rad/s^2
        q, qd = q + (qd + 0.5 * step) * 0.05, qd + step
    assert float((p.kin.position(q) - target).norm(dim=-1).max()) < 0.02
    assert float(qd.abs().max()) < 0.05
