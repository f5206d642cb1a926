"""Reward terms of eq. (4) as pure functions."""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.envs import rewards
from ur10rl.envs.observations import limited_base_turn


def test_distance_term_is_minus_the_distance():
    d = torch.tensor([0.0, 0.5, 1.2])
    assert torch.equal(rewards.tcp_distance_l2(d), -d)


def test_progress_is_positive_when_getting_closer():
    before, after = torch.tensor([0.5, 0.5, 0.5]), torch.tensor([0.4, 0.5, 0.6])
    assert torch.allclose(rewards.tcp_progress_delta(before, after), torch.tensor([0.1, 0.0, -0.1]))


def test_success_bonus_and_stop_indicator():
    success = torch.tensor([True, False])
    assert torch.equal(rewards.reach_success_bonus(success), torch.tensor([1.0, 0.0]))
    e, p, c = (
        torch.tensor([True, False, False, False]),
        torch.tensor([False, True, False, False]),
        torch.tensor([False, False, True, False]),
    )
    assert torch.equal(rewards.stop_indicator(e, p, c), torch.tensor([1.0, 1.0, 1.0, 0.0]))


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
