"""The reach task's reward as one table of terms, eq. (4).

    reward = sum over REWARD_TERMS of weights[name] * term(inputs)

Each term is a pure, unweighted function of the step's quantities (``RewardInputs``) returning a (B,)
tensor; its weight, signed (a gain > 0, a cost < 0), is ``task.weights[name]`` in
``conf/task/*.yaml``, one per name. The sum (``weighted_sum``), the env's ``info`` (one unweighted
value per term, key ``reward_<name>``) and the trainer's per-term logging all derive from this table,
so a new term is one function and one row here plus its weight in the task config.

The paper's R = R_distance + R_success + R_progress - P_singularity - P_velocity, with ours added:
P_limit for pushing a joint against its limit or an obstacle, and a terminal stop penalty. The
distance and progress terms measure the TCP's distance to the target either straight (the paper) or,
by default, along the way the base can turn (``tcp_path_distance``, ``task.shaping_distance``);
success is always the straight distance.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import NamedTuple

import torch
from torch import Tensor

__all__ = ["REWARD_TERMS", "RewardInputs", "info_key", "tcp_path_distance", "weighted_sum"]


class RewardInputs(NamedTuple):
    """What the terms of one step read, every tensor (B, ...) in the env's dtype or bool.

    distance, previous_distance: the shaping distance (m) after and before the step; success: the
    target reached this step; fuzzy_score: the soft fuzzy safety score of the new state, in [0, 1];
    qd_cmd: the policy's command (B, 6) rad/s, before the safety filter; qd_max: (6,) rad/s; held: the
    filter held the arm at a joint limit or an obstacle against the command; stopped: the episode ended
    in an emergency stop, a protective stop or a collision.
    """

    distance: Tensor
    previous_distance: Tensor
    success: Tensor
    fuzzy_score: Tensor
    qd_cmd: Tensor
    qd_max: Tensor
    held: Tensor
    stopped: Tensor


def tcp_distance(x: RewardInputs) -> Tensor:
    """R_distance (a cost): the TCP-to-target shaping distance, m."""
    return x.distance


def reach_success(x: RewardInputs) -> Tensor:
    """R_success: 1 on the step the target is reached."""
    return x.success.to(x.distance.dtype)


def tcp_progress(x: RewardInputs) -> Tensor:
    """R_progress: how much closer the TCP came this step (m), potential-based shaping."""
    return x.previous_distance - x.distance


def singularity_fuzzy(x: RewardInputs) -> Tensor:
    """P_singularity (a cost): 1 - the soft fuzzy safety score, in [0, 1]: 0 in optimal states, 1 at an
    emergency stop. The soft score is smooth in the state, so its gradient is informative."""
    return 1.0 - x.fuzzy_score.to(x.distance.dtype)


def joint_velocity_l2(x: RewardInputs) -> Tensor:
    """P_velocity (a cost): mean over joints of (qd_cmd / qd_max)^2, in [0, 1] for commands within the
    limits."""
    v = x.qd_cmd / x.qd_max
    return (v * v).mean(-1)


def limit_hold(x: RewardInputs) -> Tensor:
    """P_limit (a cost, ours): 1 on a step where the safety filter held the arm against a joint limit or
    an obstacle (itself, the mounting surface) against the command. The filter makes both impossible
    to reach, so an arm pressed there would otherwise pay nothing but lost time (REFERENCE §5: the
    prototype's dominant failure was a joint pinned at its limit; with the capsule model, a wrist
    folded onto the forearm is the other)."""
    return x.held.to(x.distance.dtype)


def stop(x: RewardInputs) -> Tensor:
    """The stop penalty (a cost, terminal): 1 where the episode ended in an emergency stop, a
    protective stop or a collision. Termination must never pay: its weight exceeds what the per-step
    costs of a whole episode add up to (docs/training.md)."""
    return x.stopped.to(x.distance.dtype)


# name -> unweighted term; the order is the order of the sum and of the logs
REWARD_TERMS: dict[str, Callable[[RewardInputs], Tensor]] = {
    "distance": tcp_distance,
    "success": reach_success,
    "progress": tcp_progress,
    "singularity": singularity_fuzzy,
    "velocity": joint_velocity_l2,
    "limit": limit_hold,
    "stop": stop,
}


def info_key(name: str) -> str:
    """The env's ``info`` key of term ``name`` (its unweighted value)."""
    return f"reward_{name}"


def weighted_sum(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> Tensor:
    """sum of weights[name] * terms[name] over the table, (B,)."""
    return sum(weights[name] * terms[name] for name in REWARD_TERMS)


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
