"""Reward terms of eq. (4) as pure functions."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.envs import rewards
from ur10rl.envs.observations import limited_base_turn
from ur10rl.kinematics import load_kinematics
from ur10rl.safety import FuzzySafety


def _inputs(n: int = 4, **kw) -> rewards.RewardInputs:
    base = {
        "distance": torch.linspace(0.0, 1.2, n, dtype=torch.float64),
        "previous_distance": torch.full((n,), 0.5, dtype=torch.float64),
        "success": torch.zeros(n, dtype=torch.bool),
        "fuzzy_score": torch.ones(n, dtype=torch.float64),
        "qd_cmd": torch.zeros(n, 6, dtype=torch.float64),
        "qd_max": torch.tensor([2.0, 2.0, 4.0, 4.0, 4.0, 4.0], dtype=torch.float64),
        "held": torch.zeros(n, dtype=torch.bool),
        "stopped": torch.zeros(n, dtype=torch.bool),
    }
    return rewards.RewardInputs(**(base | kw))


def test_each_term_is_its_unweighted_quantity():
    d, before = torch.tensor([0.4, 0.5, 0.6], dtype=torch.float64), torch.full((3,), 0.5, dtype=torch.float64)
    x = _inputs(
        3,
        distance=d,
        previous_distance=before,
        success=torch.tensor([True, False, False]),
        fuzzy_score=torch.tensor([1.0, 0.25, 0.0], dtype=torch.float64),
        held=torch.tensor([False, True, False]),
        stopped=torch.tensor([False, False, True]),
    )
    t = {name: term(x) for name, term in rewards.REWARD_TERMS.items()}
    assert torch.equal(t["distance"], d)
    assert torch.allclose(t["progress"], torch.tensor([0.1, 0.0, -0.1], dtype=torch.float64))
    assert t["success"].tolist() == [1.0, 0.0, 0.0] and t["limit"].tolist() == [0.0, 1.0, 0.0]
    assert t["stop"].tolist() == [0.0, 0.0, 1.0]
    assert torch.allclose(t["singularity"], torch.tensor([0.0, 0.75, 1.0], dtype=torch.float64))
    assert all(v.shape == (3,) and v.dtype == torch.float64 for v in t.values())


def test_joint_velocity_term_is_the_mean_squared_fraction_of_the_limits():
    qd = torch.tensor([[2.0, 0, 0, 0, 0, 0], [2.0, -2.0, 4.0, -4.0, 4.0, 4.0]], dtype=torch.float64)
    v = rewards.REWARD_TERMS["velocity"](_inputs(2, qd_cmd=qd))
    assert torch.allclose(v, torch.tensor([1.0 / 6.0, 1.0], dtype=torch.float64))


def test_the_reward_is_the_weighted_sum_of_the_table():
    x = _inputs(
        4,
        success=torch.tensor([True, False, False, False]),
        stopped=torch.tensor([False, True, False, False]),
    )
    terms = {name: term(x) for name, term in rewards.REWARD_TERMS.items()}
    weights = {name: float(i + 1) * (-1) ** i for i, name in enumerate(rewards.REWARD_TERMS)}
    expected = sum(weights[k] * terms[k] for k in reversed(rewards.REWARD_TERMS))
    assert torch.allclose(rewards.weighted_sum(terms, weights), expected)
    with pytest.raises(KeyError):
        rewards.weighted_sum(terms, {k: 1.0 for k in list(rewards.REWARD_TERMS)[1:]})


def test_the_singularity_term_is_differentiable_through_the_soft_fuzzy_score():
    fuzzy = FuzzySafety.default(dtype=torch.float64)
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = torch.tensor(
        [kin.model.poses["ready"], kin.model.poses["home"]], dtype=torch.float64, requires_grad=True
    )
    m = kin.metrics(q)
    score = fuzzy(m.manipulability, m.condition_number, torch.zeros(2, dtype=torch.float64), hard=False).score
    p = rewards.REWARD_TERMS["singularity"](_inputs(2, fuzzy_score=score))
    assert 0.0 <= p[0].item() < 0.2 < 0.5 < p[1].item() <= 1.0
    p[0].backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_task_weights_name_every_term_and_nothing_else():
    from ur10rl.envs import compose_env_config

    _, task, _ = compose_env_config("kinematic")
    assert set(task.weights) == set(rewards.REWARD_TERMS)
    with pytest.raises(ValueError, match="unknown term 'stpo'"):
        replace(task, weights=task.weights | {"stpo": -1.0}).validate()
    with pytest.raises(ValueError, match="no weight for term 'stop'"):
        replace(task, weights={k: v for k, v in task.weights.items() if k != "stop"}).validate()


def _cylinder(r, azimuth, z):
    return torch.stack([r * torch.cos(azimuth), r * torch.sin(azimuth), z], -1)


@settings(max_examples=200, deadline=None)
@given(
    q1=st.floats(-2 * math.pi, 2 * math.pi),
    a=st.floats(-math.pi, math.pi),
    b=st.floats(-math.pi, math.pi),
)
def test_the_limited_base_turn_ends_inside_the_limit_at_the_target_azimuth(q1, a, b):
    tcp, target = (
        _cylinder(torch.tensor(0.8), torch.tensor(a), torch.tensor(0.3)),
        _cylinder(torch.tensor(0.5), torch.tensor(b), torch.tensor(0.6)),
    )
    lim = torch.tensor(2 * math.pi)
    turn = limited_base_turn(torch.tensor(q1), tcp, target, lim)
    assert abs(q1 + float(turn)) <= 2 * math.pi + 1e-9  # the base can get there
    assert abs(math.remainder(a + float(turn) - b, 2 * math.pi)) < 1e-6  # and it faces the target
    assert abs(float(turn)) < 2 * math.pi


def test_path_distance_is_the_straight_distance_for_a_small_turn_and_longer_for_a_long_one():
    r, z = torch.tensor(0.9), torch.tensor(0.4)
    tcp = _cylinder(r, torch.tensor(0.0), z)
    for theta in (1e-3, 0.05):
        target = _cylinder(r, torch.tensor(theta), z)
        straight = (target - tcp).norm()
        path = rewards.tcp_path_distance(tcp, target, torch.tensor(theta))
        assert abs(float(path - straight)) < 1e-2 * float(straight) + 1e-9
    target = _cylinder(r, torch.tensor(0.5), z)
    short = rewards.tcp_path_distance(tcp, target, torch.tensor(0.5))
    long = rewards.tcp_path_distance(tcp, target, torch.tensor(0.5 - 2 * math.pi))
    assert float((target - tcp).norm()) <= float(short) < float(long)
    assert abs(float(long) - r * (2 * math.pi - 0.5)) < 1e-5  # the arc the long way round


def test_turning_away_from_the_limit_is_progress_when_the_short_way_is_blocked():
    # base at 1.9 pi, target a quarter turn further on: the short way passes +2 pi, so each step
    # of the base backwards (the long way) lowers the path distance and the straight one rises
    lim, r, z = torch.tensor(2 * math.pi), torch.tensor(0.9), torch.tensor(0.4)
    q1 = torch.linspace(1.9 * math.pi, 1.0 * math.pi, 50)
    tcp = _cylinder(r.expand(50), q1, z.expand(50))
    target = _cylinder(r, torch.tensor(1.9 * math.pi + math.pi / 2), z).expand(50, 3)
    path = rewards.tcp_path_distance(tcp, target, limited_base_turn(q1, tcp, target, lim))
    straight = (target - tcp).norm(dim=-1)
    assert bool((path.diff() < 0).all()) and float(straight[-1]) > float(straight[0])


def test_path_distance_is_continuous_through_the_base_axis():
    target = _cylinder(torch.tensor(0.7), torch.tensor(2.0), torch.tensor(0.5))
    x = torch.linspace(-1e-4, 1e-4, 21)
    tcp = torch.stack([x, torch.zeros(21), torch.full((21,), 0.5)], -1)
    turn = limited_base_turn(torch.zeros(21), tcp, target.expand(21, 3), torch.tensor(2 * math.pi))
    path = rewards.tcp_path_distance(tcp, target.expand(21, 3), turn)
    assert float(path.max() - path.min()) < 1e-3
