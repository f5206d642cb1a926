"""An in-process robot for fast tests: speedJ ramps as a UR controller does (``ur10rl.motion``), one
controller cycle per ``wait_period``, in virtual time."""

from __future__ import annotations

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.motion import speedj_cycle
from ur10rl.robot.base import GuardedRobot, RobotState
from ur10rl.robot.pose import pose_from_matrix


class FakeRobot(GuardedRobot):
    """Virtual time (no sleeping); ``sent`` records every raw command; faults are set by attributes."""

    def __init__(self, model: str = "ur10", q0=None, period: float = 0.008) -> None:
        super().__init__()
        self.model, self.period = model, period
        self.kin = load_kinematics(model, dtype=torch.float64)
        self.q = np.array(self.kin.model.poses["ready"] if q0 is None else q0, dtype=np.float64)
        self.qd = np.zeros(6)
        self.time = 0.0
        self.sent: list[tuple[str, np.ndarray]] = []
        self.link_error: str | None = None
        self.corrupt: np.ndarray | None = None  # reported instead of q when set
        self.protective = False
        self.interrupt_at: float | None = None  # raise KeyboardInterrupt at this controller time
        self.target = np.zeros(6)  # speedJ's command and acceleration (None: the servo's velocity jumps)
        self.accel: float | None = None

    def state(self) -> RobotState:
        q = self.q.copy() if self.corrupt is None else self.corrupt.copy()
        tcp = pose_from_matrix(self.kin.forward(torch.from_numpy(self.q)).numpy())
        return RobotState(
            q,
            self.qd.copy(),
            tcp,
            self.time,
            0.0,
            self.link_error is None,
            self.link_error,
            self.protective,
            True,
        )

    def _speed_j(self, qd, acceleration, time):
        self.sent.append(("speed", qd.copy()))
        self.target, self.accel = qd.copy(), float(acceleration)
        return True

    def _servo_j(self, q, time, lookahead, gain):
        self.sent.append(("servo", q.copy()))
        self.qd, self.accel = (q - self.q) / self.period, None
        return True

    def _move_j(self, q, speed, acceleration):
        self.sent.append(("move", q.copy()))
        self.q, self.qd = q.copy(), np.zeros(6)

    def _stop(self, deceleration, mode):
        self.sent.append(("stop", np.zeros(6)))
        self.qd, self.target, self.accel = np.zeros(6), np.zeros(6), None

    def _protective_stop(self):
        self.sent.append(("protective_stop", np.zeros(6)))
        self.qd = np.zeros(6)
        self.protective = True

    def init_period(self):
        return self.time

    def wait_period(self, start):
        if self.accel is None:
            self.q = self.q + self.qd * self.period
        else:
            t = torch.from_numpy
            bound = t(np.minimum(self.accel, np.asarray(self.kin.model.qdd_max)))
            q, qd = speedj_cycle(t(self.q), t(self.qd), t(self.target), bound, self.period)
            self.q, self.qd = q.numpy(), qd.numpy()
        self.time += self.period
        if self.interrupt_at is not None and self.time >= self.interrupt_at:
            raise KeyboardInterrupt

    def close(self):
        self.stop()
