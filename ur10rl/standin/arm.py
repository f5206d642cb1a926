"""The stand-in's arm: joint positions and velocities of a UR10/UR10e under the controller's motion modes.

Every controller cycle ``step(dt)`` moves the joints toward the active mode's velocity with the joint
acceleration and speed limits of ``conf/robot/<model>.yaml`` enforced (the commanded acceleration, if
lower, too). speedj and the stops follow ``ur10rl.motion.speedj_cycle``, the model the safety filter
predicts: the leading joint at the commanded acceleration, the others in proportion. A joint reaching its
position limit stops the arm with a protective stop, as a real controller does. The TCP pose comes from
the project's kinematics (tool0 in the Base frame, no TCP offset), as RTDE's ``actual_TCP_pose`` [x, y,
z, rx, ry, rz] (m, rotation vector in rad).

This is a kinematic model: no dynamics, no blending, no controller-side trajectory generation beyond
the trapezoids below.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.motion import speedj_cycle
from ur10rl.robot.pose import pose_from_matrix

__all__ = ["Mode", "SimArm"]


class Mode:
    """Motion modes of the arm."""

    IDLE = "idle"
    SPEED = "speed"  # speedj: hold a joint velocity
    SERVO = "servo"  # servoj: track a joint target
    MOVE = "move"  # movej: trapezoid to a joint target
    STOP = "stop"  # stopj / speed_stop / protective stop: decelerate to rest


@dataclass
class _Command:
    mode: str = Mode.IDLE
    target: np.ndarray = field(default_factory=lambda: np.zeros(6))  # rad/s (speed) or rad (servo/move)
    acceleration: float = 0.0  # rad/s^2 (0: the joint limit)
    velocity: float = 0.0  # rad/s (move)
    time: float = 0.0  # s (servo: command horizon)
    lookahead: float = 0.1  # s (servo)


class SimArm:
    """Kinematic UR arm with velocity and acceleration limits.

    Args:
        model: "ur10" or "ur10e" (``conf/robot``).
        q0: initial joint positions (6,) in rad; None uses the model's ``ready`` pose.
    """

    def __init__(self, model: str, q0: np.ndarray | None = None) -> None:
        self.kin = load_kinematics(model, dtype=torch.float64)
        m = self.kin.model
        self.q_min, self.q_max = np.array(m.q_min), np.array(m.q_max)
        self.qd_max, self.qdd_max = np.array(m.qd_max), np.array(m.qdd_max)
        self.q = np.array(m.poses["ready"] if q0 is None else q0, dtype=np.float64)
        self.qd = np.zeros(6)
        self.qdd = np.zeros(6)
        self.command = _Command()
        self.limit_violation: str | None = None
        self._tcp: np.ndarray | None = None
        self._jacobian: np.ndarray | None = None

    @property
    def moving(self) -> bool:
        return bool(np.any(np.abs(self.qd) > 1e-9))

    def speed(self, qd: np.ndarray, acceleration: float) -> None:
        self.command = _Command(Mode.SPEED, np.asarray(qd, dtype=np.float64), abs(acceleration))

    def servo(self, q: np.ndarray, time: float, lookahead: float) -> None:
        self.command = _Command(Mode.SERVO, np.asarray(q, dtype=np.float64), time=time, lookahead=lookahead)

    def move(self, q: np.ndarray, velocity: float, acceleration: float) -> None:
        target = np.clip(np.asarray(q, dtype=np.float64), self.q_min, self.q_max)
        self.command = _Command(Mode.MOVE, target, abs(acceleration), abs(velocity))

    def stop(self, deceleration: float = 0.0) -> None:
        self.command = _Command(Mode.STOP, np.zeros(6), abs(deceleration))

    def _desired_velocity(self, dt: float) -> np.ndarray:
        c = self.command
        if c.mode == Mode.SPEED:
            return c.target
        if c.mode == Mode.SERVO:
            return (c.target - self.q) / max(c.time, c.lookahead, dt)
        if c.mode == Mode.MOVE:
            # synchronized trapezoid: the joint with the longest way sets the pace, the others scale
            dist = c.target - self.q
            span = float(np.max(np.abs(dist)))
            if span < 1e-9:
                return np.zeros(6)
            share = np.abs(dist) / span
            v = max(c.velocity, 1e-6) * share
            a = max(c.acceleration, 1e-6) * share
            return np.sign(dist) * np.minimum(v, np.sqrt(2.0 * a * np.abs(dist)))
        return np.zeros(6)

    def step(self, dt: float) -> None:
        """Advance one controller cycle of ``dt`` s."""
        c = self.command
        if c.mode == Mode.IDLE and not self.moving:
            self.qdd = np.zeros(6)
            return
        want = np.clip(self._desired_velocity(dt), -self.qd_max, self.qd_max)
        accel = self.qdd_max if c.acceleration <= 0.0 else np.minimum(self.qdd_max, c.acceleration)
        if c.mode in (Mode.SPEED, Mode.STOP):  # speedj and stopj / speedStop: the shared speedJ ramp
            t = torch.from_numpy
            q_t, qd_t = speedj_cycle(
                t(self.q), t(self.qd), t(want), t(np.asarray(accel, dtype=np.float64)), dt
            )
            q_new, qd_new = q_t.numpy(), qd_t.numpy()
        else:
            qd_new = self.qd + np.clip(want - self.qd, -accel * dt, accel * dt)
            q_new = self.q + 0.5 * (self.qd + qd_new) * dt
        if c.mode == Mode.MOVE and np.max(np.abs(c.target - q_new)) < 1e-4:
            q_new, qd_new = c.target.copy(), np.zeros(6)  # arrived: land exactly
        self.qdd = (qd_new - self.qd) / dt
        beyond = (q_new < self.q_min) | (q_new > self.q_max)
        if np.any(beyond):
            j = int(np.argmax(beyond))
            self.limit_violation = f"joint {j + 1} reached its position limit"
            q_new = np.clip(q_new, self.q_min, self.q_max)
            qd_new = np.zeros(6)
            self.command = _Command(Mode.IDLE)
        self.q, self.qd = q_new, qd_new
        self._tcp = self._jacobian = None
        if c.mode in (Mode.STOP, Mode.MOVE) and not self.moving:
            self.command = _Command(Mode.IDLE)

    @property
    def settled(self) -> bool:
        """No motion and no mode that would start one (a stop or move has finished)."""
        return self.command.mode in (Mode.IDLE, Mode.SPEED, Mode.SERVO) and not self.moving

    def _kinematics(self) -> None:
        if self._tcp is None:
            pose, jacobian = self.kin.forward_and_jacobian(torch.from_numpy(self.q))  # no metrics needed
            self._tcp = pose_from_matrix(pose.numpy())
            self._jacobian = jacobian.numpy()

    @property
    def tcp_pose(self) -> np.ndarray:
        """actual_TCP_pose (6,): tool0 in the Base frame, [x, y, z] m + rotation vector rad."""
        self._kinematics()
        return self._tcp

    @property
    def tcp_speed(self) -> np.ndarray:
        """actual_TCP_speed (6,): J(q) qd, [v (m/s); omega (rad/s)] in the Base frame."""
        self._kinematics()
        return self._jacobian @ self.qd
