"""The classical baseline worth beating: a cell-aware IK goal and a time-optimal joint trajectory.

``TimeOptimalPlanner`` (``classical.mode=time_optimal``, the default) is a ``Command`` like
``ClassicalPlanner``, run through the same safety filter:

1. the goal: ``cells.reachable`` on the episode's start, the configuration of the start's
   singularity-free cell with the largest mu that puts tool0 at the target within the limits and free
   of contact, Algorithm 5 NORMAL at rest where one exists, else NORMAL or WARNING (no goal: a zero
   command, reported ``no_plan``). q1 and q4 take the whole turn nearest the arm, q6 stays where it
   is (it moves neither tool0 nor the metrics);
2. every period, a time-optimal trajectory from the measured state (q, qd) to the goal at rest within
   each joint's speed limit (``max_speed``, capped by the robot's) and speedJ's acceleration, phase
   synchronized (a straight line in joint space), by ruckig; the command is its velocity one period
   ahead. Planning again from the measured state each period is the re-planning: when the filter
   slows or stops a command, or the arm lags it, the next plan starts from where the arm is.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from ur10rl.evaluation.controllers import GoalPlanner
from ur10rl.kinematics import Kinematics

__all__ = ["TimeOptimalPlanner"]

_JERK = 1.0e4  # rad/s^3: effectively unbounded (speedJ bounds the acceleration, not the jerk)


class TimeOptimalPlanner(GoalPlanner):
    """Args:
    kin: the arm (float64); thresholds: Algorithm 5's numbers (``EmergencyThresholds``); dt: the
    control period, s; max_speed: rad/s per joint (the robot's limits cap it); acceleration:
    speedJ's, rad/s^2; clearance: m the goal keeps from contact (the filter's)."""

    def __init__(
        self,
        kin: Kinematics,
        thresholds,
        dt: float,
        max_speed: float,
        acceleration: float,
        clearance: float = 0.0,
    ) -> None:
        from ruckig import InputParameter, OutputParameter, Ruckig, Synchronization

        super().__init__()
        self.kin, self.th, self.dt, self.clearance = kin, thresholds, float(dt), float(clearance)
        self.speed = kin.qd_max.double().clamp(max=max_speed).numpy()
        self.acceleration = float(acceleration)
        self._otg, self._out = Ruckig(6, self.dt), OutputParameter(6)
        self._inp = InputParameter(6)
        self._inp.synchronization = Synchronization.Phase
        self._inp.max_velocity = self.speed.tolist()
        self._inp.max_acceleration = [self.acceleration] * 6
        self._inp.max_jerk = [_JERK] * 6
        self._inp.current_acceleration = [0.0] * 6  # speedJ's ramp: the arm is not measured accelerating
        self._inp.target_velocity = [0.0] * 6  # the goal at rest

    def _goals(self, q: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
        """(goal (K, 6) rad, found (K,)) for arms at q (K, 6) and targets (K, 3) m."""
        from ur10rl.kinematics.cells import reachable

        th = self.th
        normal = reachable(self.kin, q, target, min_mu=th.mu_warning, max_kappa=th.kappa_warning,
                           clearance=self.clearance)  # fmt: skip
        goal, found = normal.q.double(), normal.ok.clone()
        if not bool(found.all()):
            rest = (~found).nonzero().squeeze(-1)
            fair = reachable(self.kin, q[rest], target[rest], min_mu=th.mu_critical,
                             max_kappa=th.kappa_critical, clearance=self.clearance)  # fmt: skip
            goal[rest], found[rest] = fair.q.double(), fair.ok
        lo, hi, turn = self.kin.q_min.double(), self.kin.q_max.double(), 2 * math.pi
        for j in (0, 3):  # the whole turn nearest the arm, within the limits
            g = goal[:, j] + turn * torch.round((q[:, j] - goal[:, j]) / turn)
            g = torch.where(g > hi[j], g - turn, g)
            goal[:, j] = torch.where(g < lo[j], g + turn, g)
        goal[:, 5] = q[:, 5]
        return torch.where(found.unsqueeze(-1), goal, q), found

    @torch.no_grad()
    def __call__(self, q: Tensor, qd: Tensor, target: Tensor, qd_prev: Tensor | None = None) -> Tensor:
        from ruckig import Result

        qx, vx = q.double().cpu(), qd.double().cpu()
        self._plan(qx, target.double().cpu())
        goal, planned = self.goal.numpy(), self.planned.numpy()
        pos, vel = qx.numpy(), np.clip(vx.numpy(), -self.speed, self.speed)
        out = np.zeros_like(pos)
        inp, otg, res = self._inp, self._otg, self._out
        for i in np.flatnonzero(planned):
            inp.current_position, inp.current_velocity = pos[i].tolist(), vel[i].tolist()
            inp.target_position = goal[i].tolist()
            if otg.update(inp, res) in (Result.Working, Result.Finished):
                out[i] = res.new_velocity
        return torch.from_numpy(out).to(q.dtype).to(q.device)
