"""PyBullet reach env: M arms in one DIRECT world per process, under TorchRL's ParallelEnv.

Each arm is the project's URDF on a fixed base, placed ``ARM_SPACING`` m from its neighbours so arms
never touch (the broadphase never even pairs them), on one mounting plane z = 0. Joints are velocity
motors limited to the URDF's effort limits. Every controller cycle of the period the controller's
velocity set-point ramps toward the command as speedJ does (``ur10rl.motion.speedj_cycle``, each
arm's acceleration and latency), the motors take it as their target, and ``physics_hz`` / control
rate physics substeps run; the measured joint states of every cycle go to the task. Self-collision
and contact with the mounting surface are checked after every period (``arm_contacts``). Metrics come
from the kinematics engine on the measured q, through the same task code as the kinematic env.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from ur10rl.envs.base import ReachEnv, SimStep
from ur10rl.envs.collision import add_mounting_plane, arm_contacts
from ur10rl.motion import speedj_cycle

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
        substeps = self.timing.cycle_s * physics_hz
        if abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
            raise ValueError(
                "physics_hz must run a whole number of substeps per controller cycle of "
                f"{self.timing.cycle_s} s, got {substeps}"
            )
        self.substeps = round(substeps)  # per controller cycle
        self.self_collision = self_collision
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        pybullet.setTimeStep(1.0 / physics_hz, physicsClientId=self.client)
        pybullet.setGravity(0.0, 0.0, GRAVITY, physicsClientId=self.client)
        flags = pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        self.plane = add_mounting_plane(pybullet, self.client)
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
        self.setpoint = torch.zeros(n, 6, dtype=self.q.dtype)  # the controllers' velocity set-points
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
        self.setpoint[idx.cpu()] = 0.0
        for i, qi in zip(idx.tolist(), q.detach().cpu().tolist(), strict=True):
            for j, angle in zip(self.joints, qi, strict=True):
                p.resetJointState(self.bodies[i], j, angle, 0.0, physicsClientId=c)
            p.setJointMotorControlArray(
                self.bodies[i], self.joints, p.VELOCITY_CONTROL, targetVelocities=[0.0] * 6,
                forces=self.effort, physicsClientId=c,
            )  # fmt: skip

    def _sim_step(self, qd_cmd: Tensor) -> SimStep:
        p, c, n = self._p, self.client, len(self.bodies)
        cmd, prev = qd_cmd.detach().cpu().double(), self.qd_cmd.detach().cpu().double()
        accel, late = self.joint_accel_bound().detach().cpu().double(), self.latency.cpu().unsqueeze(-1)
        zero = torch.zeros_like(cmd)
        setpoint = self.setpoint.double()
        qs = np.empty((n, self.timing.cycles, 6))
        qds = np.empty((n, self.timing.cycles, 6))
        for k in range(self.timing.cycles):
            target = torch.where(late > k, prev, cmd)
            _, setpoint = speedj_cycle(zero, setpoint, target, accel, self.timing.cycle_s)
            for body, v in zip(self.bodies, setpoint.numpy(), strict=True):
                p.setJointMotorControlArray(
                    body, self.joints, p.VELOCITY_CONTROL, targetVelocities=v.tolist(), forces=self.effort,
                    physicsClientId=c,
                )  # fmt: skip
            for _ in range(self.substeps):
                p.stepSimulation(physicsClientId=c)
            for i, body in enumerate(self.bodies):
                states = p.getJointStates(body, self.joints, physicsClientId=c)
                qs[i, k] = [s[0] for s in states]
                qds[i, k] = [s[1] for s in states]
        self.setpoint = setpoint.to(self.setpoint.dtype)
        collision = np.zeros(n, dtype=bool)
        if self.self_collision:
            for i, body in enumerate(self.bodies):
                collision[i] = arm_contacts(p, c, body, self.plane)
        as_t = lambda a: torch.as_tensor(a, dtype=self.q.dtype, device=self.device)  # noqa: E731
        q = as_t(qs)
        collided = torch.as_tensor(collision, device=self.device)
        return SimStep(q, as_t(qds), collided, self.capsules.separations(q[:, -1]))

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
