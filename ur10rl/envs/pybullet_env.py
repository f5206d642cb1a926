"""PyBullet reach env: M arms in one DIRECT world per process, under TorchRL's ParallelEnv.

Each arm is the project's URDF on a fixed base, placed ``ARM_SPACING`` m from its neighbours so arms
never touch (the broadphase never even pairs them). Joints are velocity motors limited to the
URDF's effort limits; each control period runs ``dt * physics_hz`` physics substeps. Self-collision
is checked after every step. Metrics come from the kinematics engine on the measured q, through the
same task code as the kinematic env.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from ur10rl.envs.base import ReachEnv

__all__ = ["ARM_SPACING", "PyBulletReachEnv", "save_gif"]

ARM_SPACING = 4.0  # m between arm bases: twice the reach plus margin
GRAVITY = -9.81  # m/s^2


class PyBulletReachEnv(ReachEnv):
    """The reach task on ``num_envs`` PyBullet arms in one world (one process).

    Args (beyond ``ReachEnv``):
        physics_hz: physics substep rate (Hz); ``dt * physics_hz`` must be a whole number.
        self_collision: check self-collision (terminates the episode).
        gui: open the PyBullet GUI (needs a display) instead of DIRECT.
    """

    def __init__(
        self, *args, physics_hz: float = 240.0, self_collision: bool = True, gui: bool = False, **kwargs
    ):
        import pybullet

        super().__init__(*args, **kwargs)
        self._p = pybullet
        substeps = self.task.dt * physics_hz
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(f"dt * physics_hz must be a whole number of substeps, got {substeps}")
        self.substeps = round(substeps)
        self.self_collision = self_collision
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        pybullet.setTimeStep(1.0 / physics_hz, physicsClientId=self.client)
        pybullet.setGravity(0.0, 0.0, GRAVITY, physicsClientId=self.client)
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        model = self.kin.model
        n = self.batch_size[0]
        side = math.ceil(math.sqrt(n))
        self.bodies: list[int] = []
        for i in range(n):
            # the arm's Base frame is base_link turned by pi: turn the body so Base = world frame
            pos = [ARM_SPACING * (i % side), ARM_SPACING * (i // side), 0.0]
            orn = pybullet.getQuaternionFromEuler([0.0, 0.0, math.pi])
            body = pybullet.loadURDF(
                str(model.urdf), pos, orn, useFixedBase=True, flags=flags, physicsClientId=self.client
            )
            self.bodies.append(body)
        names = {
            pybullet.getJointInfo(self.bodies[0], j, physicsClientId=self.client)[1].decode(): j
            for j in range(pybullet.getNumJoints(self.bodies[0], physicsClientId=self.client))
        }
        self.joints = [names[j] for j in model.joints]
        self.effort = list(model.effort)
        for body in self.bodies:
            for j in range(-1, pybullet.getNumJoints(body, physicsClientId=self.client)):
                pybullet.changeDynamics(
                    body, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=self.client
                )

    def close(self, *, raise_if_closed: bool = True) -> None:
        if getattr(self, "client", None) is not None and self._p.isConnected(self.client):
            self._p.disconnect(self.client)
        super().close(raise_if_closed=raise_if_closed)

    def _sim_reset(self, idx: Tensor, q: Tensor) -> None:
        p, c = self._p, self.client
        for i, qi in zip(idx.tolist(), q.detach().cpu().tolist(), strict=True):
            for j, angle in zip(self.joints, qi, strict=True):
                p.resetJointState(self.bodies[i], j, angle, 0.0, physicsClientId=c)
            p.setJointMotorControlArray(
                self.bodies[i], self.joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * 6,
                forces=self.effort, physicsClientId=c,
            )  # fmt: skip

    def _sim_step(self, qd_cmd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        p, c = self._p, self.client
        cmd = qd_cmd.detach().cpu().double().numpy()
        for body, qd in zip(self.bodies, cmd, strict=True):
            p.setJointMotorControlArray(
                body, self.joints, p.VELOCITY_CONTROL, targetVelocities=qd.tolist(), forces=self.effort,
                physicsClientId=c,
            )  # fmt: skip
        for _ in range(self.substeps):
            p.stepSimulation(physicsClientId=c)
        q = np.empty((len(self.bodies), 6))
        qd = np.empty((len(self.bodies), 6))
        collision = np.zeros(len(self.bodies), dtype=bool)
        for i, body in enumerate(self.bodies):
            states = p.getJointStates(body, self.joints, physicsClientId=c)
            q[i] = [s[0] for s in states]
            qd[i] = [s[1] for s in states]
            if self.self_collision:
                collision[i] = len(p.getContactPoints(bodyA=body, bodyB=body, physicsClientId=c)) > 0
        as_t = lambda a: torch.as_tensor(a, dtype=self.q.dtype, device=self.device)  # noqa: E731
        return as_t(q), as_t(qd), torch.as_tensor(collision, device=self.device)

    def render_rgb(self, arm: int = 0, width: int = 320, height: int = 240) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of one arm and its target, by the TinyRenderer."""
        p, c = self._p, self.client
        base = p.getBasePositionAndOrientation(self.bodies[arm], physicsClientId=c)[0]
        view = p.computeViewMatrixFromYawPitchRoll(
            [base[0], base[1], 0.5], 2.6, 45.0, -25.0, 0.0, 2, physicsClientId=c
        )
        proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.05, 10.0, physicsClientId=c)
        target = self.target[arm].detach().cpu().double().numpy() + np.asarray(base)
        marker = p.createVisualShape(
            p.GEOM_SPHERE, radius=0.03, rgbaColor=[1, 0.2, 0.2, 1], physicsClientId=c
        )
        ball = p.createMultiBody(baseVisualShapeIndex=marker, basePosition=target.tolist(), physicsClientId=c)
        try:
            img = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=c)[
                2
            ]
        finally:
            p.removeBody(ball, physicsClientId=c)
        return np.asarray(img, dtype=np.uint8).reshape(height, width, 4)[..., :3]


def save_gif(frames: list[np.ndarray], path: str, fps: float = 20.0) -> None:
    """Write RGB frames (H, W, 3) uint8, e.g. from ``render_rgb`` once per step, as an animated GIF."""
    from PIL import Image

    if not frames:
        raise ValueError("save_gif needs at least one frame")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
