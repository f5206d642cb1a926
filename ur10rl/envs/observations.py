"""The policy's observation vector of the reach task: what the paper names plus what helps learning.

Layout (float32, ``OBSERVATION_LAYOUT``), Base frame, unitless after scaling:

    q_frac        (6)  q / q_max: where each joint stands within its +-limit (sin/cos alone hide the
                       +-2 pi limits, and arms then pin themselves against one: REFERENCE §5)
    sin_q, cos_q  (12) joint positions
    qd_frac       (6)  qd / qd_max, the measured velocity
    cmd_frac      (6)  the command in effect (the last one sent) / qd_max: the velocity the arm is ramping
                       to, at a bounded acceleration (a slow ramp takes several periods)
    target        (3)  m
    tcp           (3)  m
    to_target     (3)  target - tcp, m
    distance      (1)  m
    direction     (3)  to_target / (distance + 1 mm): full-size even in the last centimetres, where
                       to_target itself is a tiny input and the mean action stalls a few cm short
    bearing       (2)  sin, cos of the target's azimuth minus the TCP's about the Base z axis: how far
                       and which way the base joint must turn, which together with q_frac tells the
                       policy when to go the long way round instead of into the base's limit
    base_turn     (1)  that turn, taken the long way (-+ 2 pi) where the short way would pass the
                       base's limit (limits symmetric, +-q_max), /pi: the base joint at its limit
                       was the commonest end of failed episodes
    log_distance  (1)  log10(distance + 1 mm), /3
    log_mu        (1)  log10(manipulability), /3 (spans decades)
    log_kappa     (1)  log10(condition number), /3
    sigma_min     (1)  smallest singular value
    fuzzy_score   (1)  soft fuzzy safety score in [0, 1]
    log_accel     (1)  log10 of speedJ's acceleration a (rad/s^2) the arm follows commands with: the
                       deployer knows it (it sends it), and how early the arm must brake depends on it
    clearance     (1)  capsule clearance to self-collision and the mounting surface (m, at most 0.25),
                       x 4: the filter holds the arm 1 cm from contact, and the joints alone hide it

Everything is a function of (q, qd, target), the command sent last and the acceleration (the clearance is
one of q), so a deployed policy builds the same vector from the robot's state and what it sent
(``build_observation`` is TorchScript-compatible; the export scripts it). qd is the measured velocity,
which lags the command (``ur10rl.motion``). No time-left feature: GAE bootstraps truncated episodes, and
a robot has no episode clock."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["OBSERVATION_LAYOUT", "OBSERVATION_SIZE", "build_observation", "limited_base_turn"]

OBSERVATION_LAYOUT = (
    ("q_frac", 6), ("sin_q", 6), ("cos_q", 6), ("qd_frac", 6), ("cmd_frac", 6), ("target", 3), ("tcp", 3),
    ("to_target", 3), ("distance", 1), ("direction", 3), ("bearing", 2), ("base_turn", 1),
    ("log_distance", 1),
    ("log_mu", 1), ("log_kappa", 1), ("sigma_min", 1), ("fuzzy_score", 1), ("log_accel", 1),
    ("clearance", 1),
)  # fmt: skip
OBSERVATION_SIZE = sum(size for _, size in OBSERVATION_LAYOUT)


def limited_base_turn(q1: Tensor, tcp: Tensor, target: Tensor, q1_max: Tensor) -> Tensor:
    """The base turn (rad) that brings the TCP's azimuth to the target's without passing the base's
    limit (+-q1_max, symmetric): the short way round, or the long way (-+ 2 pi) where the short way
    would end beyond the limit. (...,) from q1 (...,) rad, tcp and target (..., 3) m Base frame."""
    turn = torch.atan2(target[..., 1], target[..., 0]) - torch.atan2(tcp[..., 1], tcp[..., 0])
    short = torch.remainder(turn + torch.pi, 2 * torch.pi) - torch.pi  # (-pi, pi]
    goal = q1 + short
    return torch.where(
        goal > q1_max, short - 2 * torch.pi, torch.where(goal < -q1_max, short + 2 * torch.pi, short)
    )


def build_observation(
    q: Tensor,
    qd: Tensor,
    target: Tensor,
    tcp: Tensor,
    manipulability: Tensor,
    condition_number: Tensor,
    sigma_min: Tensor,
    fuzzy_score: Tensor,
    q_max: Tensor,
    qd_max: Tensor,
    acceleration: Tensor,
    qd_cmd: Tensor,
    clearance: Tensor,
) -> Tensor:
    """(N, OBSERVATION_SIZE) float32 from the arm state (rad, rad/s), the task (m), the limits,
    speedJ's acceleration (N,) rad/s^2, the command in effect (N, 6) rad/s and the capsule clearance
    (N,) m."""
    to_target = target - tcp
    distance = torch.linalg.vector_norm(to_target, dim=-1, keepdim=True)
    base_turn = limited_base_turn(q[..., 0], tcp, target, q_max[0])  # the azimuth gap, +- 2 pi
    scalars = torch.stack(
        [
            torch.log10(distance.squeeze(-1) + 1e-3) / 3.0,
            torch.log10(manipulability.clamp_min(1e-6)) / 3.0,
            torch.log10(condition_number) / 3.0,
            sigma_min,
            fuzzy_score.to(q.dtype),
            torch.log10(acceleration.to(q.dtype).expand(q.shape[:-1])),
            4.0 * torch.clamp(clearance.to(q.dtype), max=0.25),
        ],
        -1,
    )
    bearing = torch.stack([torch.sin(base_turn), torch.cos(base_turn), base_turn / torch.pi], -1)
    parts = [
        q / q_max, torch.sin(q), torch.cos(q), qd / qd_max, qd_cmd.to(q.dtype) / qd_max, target, tcp,
        to_target,
        distance, to_target / (distance + 1e-3), bearing, scalars,
    ]  # fmt: skip
    return torch.cat(parts, -1).float()
