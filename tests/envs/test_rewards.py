"""Reward terms of eq. (4) as pure functions."""

from __future__ import annotations

import torch

from ur10rl.envs import rewards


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
