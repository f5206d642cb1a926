"""Reward terms of the reach task, eq. (4).

R = R_distance + R_success + R_progress - P_singularity - P_velocity (minus a terminal stop penalty
and, ours, P_limit for pushing a joint against its position limit). R_distance and R_progress
measure the TCP's distance to the target either straight (the paper) or, by default, along the
way the base can turn (``tcp_path_distance``, ``task.shaping_distance``); success is always the
straight distance.

Each term is a pure function of the step's quantities returning an unweighted (B,) tensor, named
``<quantity>_<kernel>``; weights live in ``conf/task/*.yaml`` and every term is logged on its own.
P_singularity and P_velocity come from the safety layer (``ur10rl.safety.shaping``).
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "REWARD_TERMS", "joint_limit_push", "reach_success_bonus", "stop_indicator", "tcp_distance_l2",
    "tcp_path_distance", "tcp_progress_delta",
]  # fmt: skip

# Every term the env computes and logs, in ``info``: gains r_*, costs p_*.
REWARD_TERMS = ("r_distance", "r_success", "r_progress", "p_singularity", "p_velocity", "p_limit", "p_stop")


def tcp_distance_l2(distance: Tensor) -> Tensor:
    """R_distance: minus the TCP-to-target distance (m), (B,)."""
    return -distance


def tcp_path_distance(tcp: Tensor, target: Tensor, base_turn: Tensor) -> Tensor:
    """How far the TCP is from the target along the way the base can turn (m), (B,).

    In cylindrical coordinates about the Base z axis (radius r, height z),
    sqrt((r_p - r_t)^2 + r_p r_t theta^2 + (z_p - z_t)^2) with theta the base turn that respects the
    base's limit (``observations.limited_base_turn``). Equal to the Euclidean distance to second
    order in theta, larger the farther round the base must go, and continuous through the base
    axis (r = 0). Where the short way would pass the limit, theta is the long way: as a shaping
    potential it rewards turning away from the limit (ours; the paper shapes with the Euclidean
    distance, which rewards pushing into the limit)."""
    r_p = torch.linalg.vector_norm(tcp[..., :2], dim=-1)
    r_t = torch.linalg.vector_norm(target[..., :2], dim=-1)
    dz = tcp[..., 2] - target[..., 2]
    return torch.sqrt((r_p - r_t).square() + r_p * r_t * base_turn.square() + dz.square())


def reach_success_bonus(success: Tensor) -> Tensor:
    """R_success: 1 on the step the target is reached, (B,)."""
    return success.to(torch.get_default_dtype())


def tcp_progress_delta(previous_distance: Tensor, distance: Tensor) -> Tensor:
    """R_progress: how much closer the TCP came this step (m), a potential-based shaping term, (B,)."""
    return previous_distance - distance


def joint_limit_push(held: Tensor) -> Tensor:
    """P_limit (ours): 1 on a step where the safety filter held the arm against a joint limit or an
    obstacle (itself, the mounting surface) against the command, (B,). The filter makes both
    impossible to reach, so an arm pressed there would otherwise pay nothing but lost time (REFERENCE
    §5: the prototype's dominant failure was a joint pinned at its limit; with the capsule model, a
    wrist folded onto the forearm is the other)."""
    return held.to(torch.get_default_dtype())


def stop_indicator(emergency: Tensor, protective: Tensor, collision: Tensor) -> Tensor:
    """1 where the episode ended in an emergency stop, a protective stop or a collision, (B,)."""
    return (emergency | protective | collision).to(torch.get_default_dtype())
