"""PyBullet's judgement of the arm's collisions: self-contact and contact with the mounting surface.

The sampler uses ``SelfCollisionChecker`` so that no episode starts or aims at a colliding
configuration, whichever simulator runs the episode: the evaluation distribution is the same for
every backend. ``add_mounting_plane`` and ``arm_contacts`` are the pieces any PyBullet world needs to
judge an arm the same way (the PyBullet env, after each step). The torch model of the same capsules
is ``ur10rl.kinematics.collision.CapsuleCollision``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ur10rl.kinematics.geometry import MOUNTING_SURFACE_LINKS

__all__ = ["SelfCollisionChecker", "add_mounting_plane", "arm_contacts"]


def add_mounting_plane(pybullet_module: Any, client: int) -> int:
    """Add the surface the arms are mounted on, a static plane z = 0, to a PyBullet world.

    The arms' Base frames must lie on it (loaded at z = 0, upright). Its body id goes to
    ``arm_contacts``.
    """
    p = pybullet_module
    shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    return p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, physicsClientId=client)


def arm_contacts(pybullet_module: Any, client: int, body: int, plane: int) -> bool:
    """Whether an arm touches itself, or the mounting plane with a link of ``MOUNTING_SURFACE_LINKS``.

    Reads the contacts of the last ``performCollisionDetection`` or ``stepSimulation``. PyBullet
    reports a contact point as soon as two shapes come within its contact threshold (a few mm), so
    a pair that is about to touch counts too. base_link stands on the plane and is not judged there.
    """
    p = pybullet_module
    if p.getContactPoints(bodyA=body, bodyB=body, physicsClientId=client):
        return True
    links = {c[3] for c in p.getContactPoints(bodyA=body, bodyB=plane, physicsClientId=client)}
    return any(
        i >= 0 and p.getJointInfo(body, i, physicsClientId=client)[12].decode() in MOUNTING_SURFACE_LINKS
        for i in links
    )


class SelfCollisionChecker:
    """``checker(q)`` -> (N,) bool, True where configuration q (N, 6) rad is free of collisions.

    Checks self-collision AND the mounting surface: an arm at q touches neither itself nor the plane
    z = 0 it stands on (``arm_contacts``), in a PyBullet DIRECT world of one arm and that plane.
    """

    def __init__(self, urdf: Path, joint_names: tuple[str, ...]) -> None:
        import pybullet

        self._p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self.body = pybullet.loadURDF(str(urdf), useFixedBase=True, flags=flags, physicsClientId=self.client)
        self.plane = add_mounting_plane(pybullet, self.client)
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
            free[i] = not arm_contacts(p, c, body, self.plane)
        return torch.as_tensor(free, device=q.device)

    def close(self) -> None:
        if self._p.isConnected(self.client):
            self._p.disconnect(self.client)
