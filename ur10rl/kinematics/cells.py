"""Singularity-free cells of UR joint space: which configurations a motion without a stop connects.

For the UR geometry det J = a2 a3 s3 s5 g with g = a2 c2 + a3 c23 + d5 s234 (REFERENCE §2), and
Algorithm 5 stops the arm wherever mu = |det J| < mu_stop (0.005). A continuous motion on which it
never stops therefore keeps every factor away from zero, and so keeps

- the half-turn of the elbow: ``floor(q3 / pi)`` (s3 = 0 at q3 = k pi),
- the half-turn of wrist 2: ``floor(q5 / pi)`` (s5 = 0 at q5 = k pi),
- the half-turn of the shoulder band: g vanishes twice per turn of q2. With
  a2 c2 + a3 c23 = -R cos(q2 + psi(q3)), R > 0 and psi in (-pi/2, pi/2) continuous in q3, the band
  of g < 0 is centred at theta = q2 + psi = 2k pi and the band of g > 0 at (2k + 1) pi; the index
  ``j`` counts these half-turns, so its parity is the sign of g. Where R > d5, j changes only
  where g crosses zero. R <= d5 only with the elbow folded past ~170 degrees (169.6 for the UR10,
  170.5 for the UR10e), where mu < 2 d5 |a2 a3| s3 (0.015, 0.016: never a start or a target) and
  the arm's collision geometry (URDF) always touches itself. Cells could join only there.

These three integers are the configuration's *cell*; the base (q1) and wrist 3 (q6) do not enter
det J, and wrist 1 (q4) only through g. Configurations in different cells are joined by no motion
that Algorithm 5 lets run without a self-collision, so a reach target is only fair if some
configuration of the start's cell reaches it (``ur10rl.envs.sampling`` draws target configurations
from the start's cell). The converse (a cell is connected within mu >= mu_critical and the joint
limits) is not proven here; the held-out evaluation measures it.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ur10rl.kinematics.model import RobotModel

__all__ = ["SingularityCells"]

_PI = math.pi


class SingularityCells:
    """Cell indices of UR configurations and the joint ranges a cell spans.

    Args:
        model: the arm (its DH lengths a2, a3, d5 and joint limits).
    """

    def __init__(self, model: RobotModel) -> None:
        self.a2, self.a3, self.d5 = model.a[1], model.a[2], model.d[4]

    def shoulder_factor(self, q: Tensor) -> Tensor:
        """g = a2 c2 + a3 c23 + d5 s234 (m), (...,): zero at a shoulder singularity."""
        q2, q23 = q[..., 1], q[..., 1] + q[..., 2]
        return self.a2 * torch.cos(q2) + self.a3 * torch.cos(q23) + self.d5 * torch.sin(q23 + q[..., 3])

    def band_phase(self, q3: Tensor) -> Tensor:
        """psi(q3) in (-pi/2, pi/2): a2 c2 + a3 c23 = -R cos(q2 + psi), R > 0 (rad)."""
        return torch.atan2(-self.a3 * torch.sin(q3), -(self.a2 + self.a3 * torch.cos(q3)))

    def index(self, q: Tensor) -> Tensor:
        """(..., 3) int64: elbow half-turn, wrist-2 half-turn and shoulder band j of each q (rad)."""
        positive = self.shoulder_factor(q) > 0
        theta = q[..., 1] + self.band_phase(q[..., 2])
        centre = torch.where(positive, _PI, 0.0)
        k = torch.round((theta - centre) / (2 * _PI))
        j = 2 * k + positive.to(k.dtype)
        return torch.stack([torch.floor(q[..., 2] / _PI), torch.floor(q[..., 4] / _PI), j], -1).long()

    def same(self, a: Tensor, b: Tensor) -> Tensor:
        """(...,) bool: configurations a and b (rad) lie in the same cell."""
        return (self.index(a) == self.index(b)).all(-1)

    def shoulder_centre(self, q3: Tensor, j: Tensor) -> Tensor:
        """q2 (rad) at the centre of shoulder band j for elbow angle q3 (theta = j pi)."""
        return j.to(q3.dtype) * _PI - self.band_phase(q3)
