"""The speedJ command-following model in tensor ops: batched, differentiable, TorchScript-ready.

Shapes: joint tensors are (*B, 6) (rad, rad/s); ``accel`` is the per-joint acceleration bound in
rad/s^2, broadcastable to (*B, 6): ``min(a, qdd_max)`` for speedJ's a. Per controller cycle of ``h``
seconds the velocity moves toward the command by the same fraction on every joint (a straight line
in velocity space, the slowest joint to get there at its bound), and the position by the trapezoid
of the two velocities, as ``ur10rl-ursim``'s arm integrates it:

    need = max_j |cmd_j - qd_j| / accel_j                   (s the ramp still needs)
    qd'  = qd + (cmd - qd) * min(1, h / need)
    q'   = q + h (qd + qd') / 2

``speedj_cycle`` is one cycle (every simulator iterates it); ``speedj_follow`` the same K cycles in
closed form (the filter's prediction: identical up to rounding, since ``need`` shrinks by h per cycle);
``braking_distance`` where speedJ(0, a) comes to rest (a straight line, every joint stopping at once).
The saturation ``min`` is piecewise linear: gradients exist almost everywhere, as for a clamp.

No ``from __future__ import annotations`` here: TorchScript compiles these functions.
"""

import torch
from torch import Tensor

__all__ = ["braking_distance", "braking_time", "speedj_at", "speedj_cycle", "speedj_follow", "speedj_period"]


def speedj_cycle(q: Tensor, qd: Tensor, cmd: Tensor, accel: Tensor, cycle_s: float) -> tuple[Tensor, Tensor]:
    """One controller cycle of speedJ(cmd): (q, qd) -> (q', qd'), each (*B, 6)."""
    dv = cmd - qd
    need = (dv.abs() / accel).amax(-1, keepdim=True)
    qd_new = qd + dv * torch.clamp(cycle_s / need.clamp_min(1.0e-30), max=1.0)
    return q + (0.5 * cycle_s) * (qd + qd_new), qd_new


def speedj_follow(
    q: Tensor, qd: Tensor, cmd: Tensor, accel: Tensor, cycle_s: float, cycles: int
) -> tuple[Tensor, Tensor]:
    """The states after 1..K cycles of speedJ(cmd) from (q, qd): q_k, qd_k, each (*B, K, 6)."""
    dv = cmd - qd
    need = (dv.abs() / accel).amax(-1, keepdim=True)  # (*B, 1)
    t = torch.arange(1, cycles + 1, dtype=q.dtype, device=q.device) * cycle_s  # (K,)
    f = torch.clamp(t / need.clamp_min(1.0e-30), max=1.0)  # (*B, K): share of the ramp done
    f_prev = torch.cat([torch.zeros_like(f[..., :1]), f[..., :-1]], -1)
    area = torch.cumsum(0.5 * (f_prev + f), -1) * cycle_s  # (*B, K)
    qd_k = qd.unsqueeze(-2) + dv.unsqueeze(-2) * f.unsqueeze(-1)
    q_k = q.unsqueeze(-2) + t.unsqueeze(-1) * qd.unsqueeze(-2) + area.unsqueeze(-1) * dv.unsqueeze(-2)
    return q_k, qd_k


def speedj_at(
    q: Tensor, qd: Tensor, cmd: Tensor, accel: Tensor, cycle_s: float, cycles: list[int]
) -> tuple[Tensor, Tensor]:
    """``speedj_follow``'s states after the given numbers of cycles only, (*B, len(cycles), 6) each.

    With T = need / h cycles to finish the ramp, f_i = min(1, i / T) and the trapezoid's area after k
    cycles sum_{i<=k} (f_{i-1} + f_i) / 2 is k^2 / 2T while k <= m = floor(T), then m^2 / 2T for the
    full ramp cycles, (f_m + 1) / 2 for the cycle it ends in and 1 for each one after.
    """
    dv = cmd - qd
    need = (dv.abs() / accel).amax(-1, keepdim=True) / cycle_s  # (*B, 1) cycles the ramp still needs
    k = torch.tensor(cycles, dtype=q.dtype, device=q.device)  # (C,)
    inv = 1.0 / need.clamp_min(1.0e-30)
    f = torch.clamp(k * inv, max=1.0)  # (*B, C)
    m = torch.floor(need)
    ramp = 0.5 * k * k * inv
    done = 0.5 * m * m * inv + 0.5 * (m * inv + 1.0) + (k - m - 1.0)
    area = torch.where(k <= m, ramp, done) * cycle_s  # (*B, C)
    qd_k = qd.unsqueeze(-2) + dv.unsqueeze(-2) * f.unsqueeze(-1)
    q_k = (
        q.unsqueeze(-2)
        + (k * cycle_s).unsqueeze(-1) * qd.unsqueeze(-2)
        + area.unsqueeze(-1) * dv.unsqueeze(-2)
    )
    return q_k, qd_k


def braking_time(qd: Tensor, accel: Tensor) -> Tensor:
    """s until speedJ(0, a) brings qd (*B, 6) to rest: max_j |qd_j| / accel_j, (*B,)."""
    return (qd.abs() / accel).amax(-1)


def braking_distance(qd: Tensor, accel: Tensor, cycle_s: float) -> Tensor:
    """The displacement (*B, 6) rad until rest under speedJ(0, a) from velocity qd, cycle by cycle.

    qd (1 - f) with f = min(1, k h / T) over K = ceil(T / h) cycles, integrated by the trapezoid:
    qd * h (K - 1/2 - (h / T) K (K - 1) / 2), slightly more than the continuous qd T / 2.
    """
    t_stop = braking_time(qd, accel)
    k = torch.ceil(t_stop / cycle_s)
    share = cycle_s * (k - 0.5 - (cycle_s / t_stop.clamp_min(1.0e-30)) * k * (k - 1.0) * 0.5)
    share = torch.where(t_stop > 0.0, share, torch.zeros_like(share))
    return qd * share.unsqueeze(-1)


def speedj_period(
    q: Tensor,
    qd: Tensor,
    cmd: Tensor,
    previous: Tensor,
    accel: Tensor,
    latency: Tensor,
    cycle_s: float,
    cycles: int,
) -> tuple[Tensor, Tensor]:
    """One policy period of a simulated arm: ``latency`` (*B,) cycles still toward ``previous`` (the
    command in effect), then toward ``cmd``. Returns every cycle's state q_k, qd_k (*B, K, 6)."""
    qs, qds = [], []
    late = latency.unsqueeze(-1)
    for k in range(cycles):
        target = torch.where(late > k, previous, cmd)
        q, qd = speedj_cycle(q, qd, target, accel, cycle_s)
        qs.append(q)
        qds.append(qd)
    return torch.stack(qs, -2), torch.stack(qds, -2)
