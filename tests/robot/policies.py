"""Small policies for the robot tests: the exported-policy signature ``qd_cmd = policy(q, qd, target)``."""

from __future__ import annotations

import torch

from ur10rl.kinematics import load_kinematics


class DLSPolicy:
    """Damped least squares on the position Jacobian: qd = J^T (J J^T + lambda^2 I)^-1 k (target - p),
    scaled down to ``speed`` rad/s on the fastest joint. float32 in, float32 out, batched (B, 6)."""

    def __init__(
        self, model: str = "ur10", gain: float = 2.0, damping: float = 0.05, speed: float = 0.6
    ) -> None:
        self.kin = load_kinematics(model, dtype=torch.float64)
        self.gain, self.damping, self.speed = gain, damping, speed

    def __call__(self, q: torch.Tensor, qd: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        pose, jac = self.kin.forward_and_jacobian(q.double())
        err = target.double() - pose[..., :3, 3]
        jp = jac[..., :3, :]
        eye = torch.eye(3, dtype=torch.float64)
        step = jp.transpose(-1, -2) @ torch.linalg.solve(
            jp @ jp.transpose(-1, -2) + self.damping**2 * eye, (self.gain * err).unsqueeze(-1)
        )
        cmd = step.squeeze(-1)
        peak = cmd.abs().amax(-1, keepdim=True).clamp(min=1e-9)
        return (cmd * torch.clamp(self.speed / peak, max=1.0)).float()


def constant(qd: list[float]):
    """A policy that always commands the joint velocity ``qd`` (rad/s)."""
    cmd = torch.tensor([qd], dtype=torch.float32)
    return lambda q, qd_, target: cmd.expand(q.shape[0], 6)
