"""Batched, differentiable kinematic reach env: q <- q + qd_safe * dt on tensors (CPU or CUDA).

The arm follows the filtered velocity command exactly (an ideal velocity-controlled joint), so a
step is a few tensor ops and N = 16384 arms step together. The step is differentiable: a gradient
flows from the reward to the action through the filter and the kinematics.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ur10rl.envs.base import ReachEnv

__all__ = ["KinematicReachEnv"]


class KinematicReachEnv(ReachEnv):
    """The reach task on the kinematic model alone (no dynamics, no self-collision)."""

    def _sim_reset(self, idx: Tensor, q: Tensor) -> None:
        """Nothing to do: the env's own ``q`` is the simulator state."""

    def _sim_step(self, qd_cmd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        q = self.q + qd_cmd * self.task.dt
        return q, qd_cmd, torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
