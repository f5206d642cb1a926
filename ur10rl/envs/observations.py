"""The policy's observation vector of the reach task, as one ordered table of features.

``OBSERVATION_FEATURES`` is the single source: each row is (name, size, fn) with fn a pure function of
``ObservationInputs`` returning (N, size); the vector is their concatenation in table order, float32,
Base frame, unitless after scaling. ``OBSERVATION_LAYOUT`` (name, size), ``OBSERVATION_SIZE``, the
export's ``policy.json`` layout and the table in docs/training.md (``layout_markdown``, checked by a
test) derive from it, so a new feature is one function and one row here.

Everything is a function of (q, qd, target), the command sent last and the acceleration (the clearance is
one of q), so a deployed policy builds the same vector from the robot's state and what it sent
(``Observation`` is TorchScript-compatible: the export scripts it). qd is the measured velocity, which
lags the command (``ur10rl.motion``). No time-left feature: GAE bootstraps truncated episodes, and a
robot has no episode clock.

No ``from __future__ import annotations`` here: TorchScript reads the NamedTuple's annotations.
"""

from collections.abc import Callable
from typing import NamedTuple

import torch
from torch import Tensor, nn

__all__ = [
    "OBSERVATION_FEATURES", "OBSERVATION_LAYOUT", "OBSERVATION_SIZE", "Observation", "ObservationInputs",
    "build_observation", "layout_markdown", "limited_base_turn",
]  # fmt: skip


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


class ObservationInputs(NamedTuple):
    """What the features read, (N, ...) in the arm's dtype: q (N, 6) rad, qd (N, 6) rad/s measured,
    target and tcp (N, 3) m, the metrics of q (N,), the soft fuzzy score (N,), the limits q_max and
    qd_max (6,), speedJ's acceleration (N,) rad/s^2, the command in effect (N, 6) rad/s, the capsule
    clearance (N,) m, the gradient of mu at q (N, 6) (``manipulability_and_grad``); and, computed
    once for several features, to_target (N, 3) m, distance (N, 1) m and the limited base turn (N,)
    rad."""

    q: Tensor
    qd: Tensor
    target: Tensor
    tcp: Tensor
    manipulability: Tensor
    condition_number: Tensor
    sigma_min: Tensor
    fuzzy_score: Tensor
    q_max: Tensor
    qd_max: Tensor
    acceleration: Tensor
    qd_cmd: Tensor
    clearance: Tensor
    mu_grad: Tensor
    to_target: Tensor
    distance: Tensor
    base_turn: Tensor


def _column(x: Tensor) -> Tensor:
    return x.unsqueeze(-1)


def q_frac(x: ObservationInputs) -> Tensor:
    """q / q_max: where each joint stands within its +-limit (sin/cos alone hide the +-2 pi limits,
    and arms then pin themselves against one: REFERENCE §5)."""
    return x.q / x.q_max


def sin_q(x: ObservationInputs) -> Tensor:
    """sin q."""
    return torch.sin(x.q)


def cos_q(x: ObservationInputs) -> Tensor:
    """cos q."""
    return torch.cos(x.q)


def qd_frac(x: ObservationInputs) -> Tensor:
    """qd / qd_max, the measured velocity."""
    return x.qd / x.qd_max


def cmd_frac(x: ObservationInputs) -> Tensor:
    """The command in effect (the last one sent) / qd_max: the velocity the arm is ramping to at a
    bounded acceleration (a slow ramp takes several periods)."""
    return x.qd_cmd.to(x.q.dtype) / x.qd_max


def target(x: ObservationInputs) -> Tensor:
    """The target, m."""
    return x.target


def tcp(x: ObservationInputs) -> Tensor:
    """The TCP (tool0 origin), m."""
    return x.tcp


def to_target(x: ObservationInputs) -> Tensor:
    """target - tcp, m."""
    return x.to_target


def distance(x: ObservationInputs) -> Tensor:
    """The length of to_target, m."""
    return x.distance


def direction(x: ObservationInputs) -> Tensor:
    """to_target / (distance + 1 mm): full-size even in the last centimetres, where to_target itself
    is a tiny input and the mean action stalls a few cm short."""
    return x.to_target / (x.distance + 1e-3)


def bearing(x: ObservationInputs) -> Tensor:
    """sin, cos of the base turn: how far and which way the base joint must turn, which together with
    q_frac tells the policy when to go the long way round instead of into the base's limit."""
    return torch.stack([torch.sin(x.base_turn), torch.cos(x.base_turn)], -1)


def base_turn(x: ObservationInputs) -> Tensor:
    """The target's azimuth minus the TCP's about the Base z axis, taken the long way (-+ 2 pi) where
    the short way would pass the base's limit (limits symmetric, +-q_max), / pi: the base joint at
    its limit was the commonest end of failed episodes."""
    return _column(x.base_turn / torch.pi)


def log_distance(x: ObservationInputs) -> Tensor:
    """log10(distance + 1 mm) / 3."""
    return torch.log10(x.distance + 1e-3) / 3.0


def log_mu(x: ObservationInputs) -> Tensor:
    """log10(manipulability) / 3 (spans decades; floored at 1e-6)."""
    return _column(torch.log10(x.manipulability.clamp_min(1e-6)) / 3.0)


def log_kappa(x: ObservationInputs) -> Tensor:
    """log10(condition number) / 3."""
    return _column(torch.log10(x.condition_number) / 3.0)


def sigma_min(x: ObservationInputs) -> Tensor:
    """The Jacobian's smallest singular value."""
    return _column(x.sigma_min)


def fuzzy_score(x: ObservationInputs) -> Tensor:
    """The soft fuzzy safety score, in [0, 1]."""
    return _column(x.fuzzy_score.to(x.q.dtype))


def log_accel(x: ObservationInputs) -> Tensor:
    """log10 of speedJ's acceleration a (rad/s^2) the arm follows commands with: the deployer knows it
    (it sends it), and how early the arm must brake depends on it."""
    return _column(torch.log10(x.acceleration.to(x.q.dtype).expand(x.q.shape[:-1])))


def clearance(x: ObservationInputs) -> Tensor:
    """The capsule clearance to self-collision and the mounting surface (m, at most 0.25) x 4: the
    filter holds the arm 1 cm from contact, and the joints alone hide it."""
    return _column(4.0 * torch.clamp(x.clearance.to(x.q.dtype), max=0.25))


def mu_rise(x: ObservationInputs) -> Tensor:
    """The unit joint direction in which mu rises fastest (grad mu over its norm; 0 where grad mu = 0):
    the singularity barrier removes a command's part against it, and mu alone does not say which
    joints lead away from the singularity the arm is nearing (ours)."""
    g = x.mu_grad.to(x.q.dtype)
    return g / (torch.linalg.vector_norm(g, dim=-1, keepdim=True) + 1e-9)


# (name, size, fn): the observation, in order
OBSERVATION_FEATURES: tuple[tuple[str, int, Callable[[ObservationInputs], Tensor]], ...] = (
    ("q_frac", 6, q_frac),
    ("sin_q", 6, sin_q),
    ("cos_q", 6, cos_q),
    ("qd_frac", 6, qd_frac),
    ("cmd_frac", 6, cmd_frac),
    ("target", 3, target),
    ("tcp", 3, tcp),
    ("to_target", 3, to_target),
    ("distance", 1, distance),
    ("direction", 3, direction),
    ("bearing", 2, bearing),
    ("base_turn", 1, base_turn),
    ("log_distance", 1, log_distance),
    ("log_mu", 1, log_mu),
    ("log_kappa", 1, log_kappa),
    ("sigma_min", 1, sigma_min),
    ("fuzzy_score", 1, fuzzy_score),
    ("log_accel", 1, log_accel),
    ("clearance", 1, clearance),
    ("mu_rise", 6, mu_rise),
)
OBSERVATION_LAYOUT = tuple((name, size) for name, size, _ in OBSERVATION_FEATURES)
OBSERVATION_SIZE = sum(size for _, size in OBSERVATION_LAYOUT)


class _Feature(nn.Module):
    """One row of the table as a module (TorchScript compiles ``fn`` for this instance)."""

    def __init__(self, fn: Callable[[ObservationInputs], Tensor]) -> None:
        super().__init__()
        self.fn = fn

    def forward(self, x: ObservationInputs) -> Tensor:
        return self.fn(x)


class Observation(nn.Module):
    """The observation (N, OBSERVATION_SIZE) float32 from the arm state (rad, rad/s), the task (m),
    the metrics of q, the fuzzy score, the limits, speedJ's acceleration (N,) rad/s^2, the command in
    effect (N, 6) rad/s, the capsule clearance (N,) m and the gradient of mu at q (N, 6): the
    table's features, concatenated."""

    def __init__(self) -> None:
        super().__init__()
        self.features = nn.ModuleList([_Feature(fn) for _, _, fn in OBSERVATION_FEATURES])

    def forward(
        self,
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
        mu_grad: Tensor,
    ) -> Tensor:
        to_target = target - tcp
        distance = torch.linalg.vector_norm(to_target, dim=-1, keepdim=True)
        turn = limited_base_turn(q[..., 0], tcp, target, q_max[0])
        x = ObservationInputs(
            q, qd, target, tcp, manipulability, condition_number, sigma_min, fuzzy_score, q_max, qd_max,
            acceleration, qd_cmd, clearance, mu_grad, to_target, distance, turn,
        )  # fmt: skip
        return torch.cat([feature(x) for feature in self.features], -1).float()


build_observation = Observation()  # the env's and tests' instance (stateless)


def layout_markdown() -> str:
    """The table of docs/training.md: offset, name, size and the feature's docstring."""
    rows, offset = ["| offset | feature | size | what |", "| ---: | --- | ---: | --- |"], 0
    for name, size, fn in OBSERVATION_FEATURES:
        what = " ".join((fn.__doc__ or "").split())
        rows.append(f"| {offset} | `{name}` | {size} | {what} |")
        offset += size
    return "\n".join(rows)
