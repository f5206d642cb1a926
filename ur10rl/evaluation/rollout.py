"""What an episode runner returns: ``Rollout``, M episodes padded to one length, and their ``Outcome``."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import torch
from torch import Tensor

from ur10rl.outcome import Outcome

__all__ = ["Outcome", "Rollout"]


_STATES = ("q", "qd", "tcp")
_STEPS = ("qd_policy", "qd_cmd", "response", "emergency_stop", "mu_min", "limit_gap", "executed_stop")


@dataclass
class Rollout:
    """M episodes, padded to the longest (T steps); row i is valid for steps < ``length[i]``.

    Attributes:
        q, qd: (M, T + 1, 6) measured joint positions (rad) and velocities (rad/s); index t is the
            state at time t * dt, the last valid one at ``length``.
        qd_policy, qd_cmd: (M, T, 6) rad/s, the method's command and what the robot executed.
        response: (M, T) int64, Algorithm 5 per step; emergency_stop: (M, T) bool.
        targets: (M, 3) m, Base frame. length: (M,) int64 steps run. outcome: (M,) int64 ``Outcome``.
        dt: control period in s.
        tcp: (M, T + 1, 3) m, the TCP position the robot itself reported (a robot backend's
            ``actual_TCP_pose``; NaN where nothing was measured), or None: the metrics compute it
            from ``q`` with the kinematics (the simulators).
        details: one dict per episode (a robot backend's outcome, reason, final TCP, ...), or None.
        mu_min, limit_gap: (M, T) what the arm went through during each step, judged every controller
            cycle: the least mu (closed-form |det J|) and how close a joint came to its limit (rad,
            negative past it); executed_stop: (M, T) bool, Algorithm 5 stopped on an executed state
            (mu every cycle, kappa where measured). None where the backend did not record them.
    """

    q: Tensor
    qd: Tensor
    qd_policy: Tensor
    qd_cmd: Tensor
    response: Tensor
    emergency_stop: Tensor
    targets: Tensor
    length: Tensor
    outcome: Tensor
    dt: float
    tcp: Tensor | None = None
    details: list[dict[str, Any]] | None = None
    mu_min: Tensor | None = None
    limit_gap: Tensor | None = None
    executed_stop: Tensor | None = None

    @property
    def episodes(self) -> int:
        return int(self.q.shape[0])

    @staticmethod
    def stack(parts: list[Rollout]) -> Rollout:
        """One rollout from several (e.g. one per episode), padded with the last valid values."""
        steps = max(int(p.q.shape[1]) for p in parts) - 1

        def pad(x: Tensor, total: int) -> Tensor:
            if x.shape[1] == total:
                return x
            if x.shape[1] == 0:  # an episode without a step: nothing to repeat
                return x.new_zeros(x.shape[0], total, *x.shape[2:])
            tail = x[:, -1:].expand(x.shape[0], total - x.shape[1], *x.shape[2:])
            return torch.cat([x, tail], 1)

        out: dict[str, Any] = {"dt": parts[0].dt}
        for f in fields(Rollout):
            if f.name == "dt":
                continue
            xs = [getattr(p, f.name) for p in parts]
            if f.name == "details":
                out[f.name] = None if any(x is None for x in xs) else [d for x in xs for d in x]
                continue
            if f.name in ("tcp", "mu_min", "limit_gap", "executed_stop") and any(x is None for x in xs):
                out[f.name] = None
                continue
            if f.name in _STATES:
                xs = [pad(x, steps + 1) for x in xs]
            elif f.name in _STEPS:
                xs = [pad(x, steps) for x in xs]
            out[f.name] = torch.cat(xs, 0)
        return Rollout(**out)
