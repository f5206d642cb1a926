"""Self-collision of the arm's URDF geometry at given configurations (a PyBullet DIRECT world of one).

The sampler uses it so that no episode starts or aims at a self-colliding configuration, whichever
simulator runs the episode: the evaluation distribution is the same for every backend.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import Tensor

__all__ = ["SelfCollisionChecker"]


class SelfCollisionChecker:
    """``checker(q)`` -> (N,) bool, True where configuration q (N, 6) rad is free of self-collision."""

    def __init__(self, urdf: Path, joint_names: tuple[str, ...]) -> None:
        import pybullet

        self._p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self.body = pybullet.loadURDF(str(urdf), useFixedBase=True, flags=flags, physicsClientId=self.client)
        names = {
            pybullet.getJointInfo(self.body, j, physicsClientId=self.client)[1].decode(): j
            for j in range(pybullet.getNumJoints(self.body, physicsClientId=self.client))
        }
        self.joints = [names[j] for j in joint_names]

    def __call__(self, q: Tensor) -> Tensor:
        p, c, body = self._p, self.client, self.body
        free = np.ones(q.shape[0], dtype=bool)
        for i, qi in enumerate(q.detach().cpu().double().numpy()):
            for j, angle in zip(self.joints, qi, strict=True):
                p.resetJointState(body, j, float(angle), physicsClientId=c)
            p.performCollisionDetection(physicsClientId=c)
            free[i] = len(p.getContactPoints(bodyA=body, bodyB=body, physicsClientId=c)) == 0
        return torch.as_tensor(free, device=q.device)

    def close(self) -> None:
        if self._p.isConnected(self.client):
            self._p.disconnect(self.client)
