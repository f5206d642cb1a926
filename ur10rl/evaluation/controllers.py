"""What ``ur10rl-eval`` compares: controllers that map the robot state to a joint-velocity command.

A ``Controller`` is called once per control period with the batch of arms it drives and returns a
``StepCommand``. Every command goes through the same ``SafetyFilter`` (``guarded``) unless a method is
evaluated without the safety layer, in which case the filter only reports what Algorithm 5 would have
done. Three methods, one table:

* ``policy``: the trained policy with its safety filter (``from_module`` on a ``DeployedPolicy`` or an
  exported policy.pt, which carry the filter inside);
* ``no_safety``: the same policy, its command passed through unfiltered;
* ``classical``: Algorithm 1's singularity-aware IK goal, then joint-space or resolved-rate motion
  (``ClassicalPlanner``), through the filter.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol

import torch
from torch import Tensor

from ur10rl.evaluation.config import ClassicalConfig, ClassicalMode
from ur10rl.kinematics import Kinematics

__all__ = [
    "ClassicalPlanner",
    "Controller",
    "GoalPlanner",
    "Guarded",
    "ModuleController",
    "StepCommand",
    "from_module",
    "guarded",
]

Command = Callable[[Tensor, Tensor, Tensor, Tensor], Tensor]  # (q, qd, target, qd_prev) -> qd (B, 6) rad/s


class StepCommand(NamedTuple):
    """One control step for B arms.

    Attributes:
        qd_policy: (B, 6) rad/s, what the method asked for.
        qd_cmd: (B, 6) rad/s, what the robot executes (after the filter, if it is on).
        response: (B,) int64, Algorithm 5 on the predicted end of the period (reported even when off).
        emergency_stop: (B,) bool, the filter stopped the arm (Algorithm 5 on the measured state, a
            non-finite input): the episode ends (the latch).
    """

    qd_policy: Tensor
    qd_cmd: Tensor
    response: Tensor
    emergency_stop: Tensor


class Controller(Protocol):
    """(q (B, 6) rad, qd (B, 6) rad/s measured, target (B, 3) m, Base frame) -> ``StepCommand``;
    float32. ``reset()`` starts new episodes (latches and previous commands cleared)."""

    def __call__(self, q: Tensor, qd: Tensor, target: Tensor) -> StepCommand: ...

    def reset(self) -> None: ...


class ModuleController:
    """A ``DeployedPolicy`` or a loaded policy.pt as a ``Controller``: its ``forward_with_info`` with its
    own latch and previous command; ``reset()`` before each batch of episodes; it is told speedJ's
    ``acceleration`` (rad/s^2) the arms follow (None: leave the module's)."""

    def __init__(self, module, acceleration: float | None = None) -> None:
        self.module = module
        if acceleration is not None:
            module.set_acceleration(float(acceleration))

    def reset(self) -> None:
        self.module.reset()

    @torch.no_grad()
    def __call__(self, q: Tensor, qd: Tensor, target: Tensor) -> StepCommand:
        out = self.module.forward_with_info(q, qd, target)
        return StepCommand(out["qd_policy"], out["qd_cmd"], out["response"], out["emergency_stop"])


def from_module(module, acceleration: float | None = None) -> ModuleController:
    """A controller from a ``DeployedPolicy`` or a loaded policy.pt (its ``forward_with_info``)."""
    return ModuleController(module, acceleration)


class Guarded:
    """``command(q, qd, target, qd_prev)`` through ``safety_filter`` with a latch and the previous
    command per row, told speedJ's ``acceleration``; ``enforce=False``: the command passes unchanged
    and the filter only reports Algorithm 5's response (the no-safety ablation). ``reset()`` before
    each batch."""

    def __init__(
        self, command: Command, safety_filter, enforce: bool = True, acceleration: float | None = None
    ):
        self.command, self.filter, self.enforce = command, safety_filter, enforce
        self.acceleration = float(safety_filter.acceleration if acceleration is None else acceleration)
        self.previous: Tensor | None = None
        self.latched: Tensor | None = None

    def reset(self) -> None:
        self.previous = self.latched = None

    @torch.no_grad()
    def __call__(self, q: Tensor, qd: Tensor, target: Tensor) -> StepCommand:
        n = q.shape[0]
        if self.previous is None or self.previous.shape[0] != n:
            self.previous = torch.zeros_like(q)
            self.latched = torch.zeros(n, dtype=torch.bool, device=q.device)
        raw = self.command(q, qd, target, self.previous.to(q.dtype))
        accel = torch.full((n,), self.acceleration, dtype=q.dtype, device=q.device)
        safe, info = self.filter(q, qd, raw, self.latched, accel, self.previous)
        if self.enforce:
            self.previous, self.latched = safe, info["emergency_stop"]
            return StepCommand(raw, safe, info["response"], info["emergency_stop"])
        self.previous = raw
        return StepCommand(raw, raw, info["response"], torch.zeros_like(self.latched))


def guarded(
    command: Command, safety_filter, enforce: bool = True, acceleration: float | None = None
) -> Guarded:
    """``command`` through ``safety_filter`` (see ``Guarded``)."""
    return Guarded(command, safety_filter, enforce, acceleration)


class GoalPlanner:
    """A goal configuration per arm, solved when a row's target changes (the first call of an episode;
    ``_goals``, the subclass's), and which targets got one over every episode so far (``planned_for``):
    ``goal`` (B, 6) rad, ``planned`` (B,) bool (False: no goal, the arm holds still)."""

    def __init__(self) -> None:
        self.target: Tensor | None = None
        self.goal: Tensor | None = None
        self.planned: Tensor | None = None
        self._solved: dict[tuple[float, ...], bool] = {}  # float32 target -> a goal was found

    @staticmethod
    def _key(target: Tensor) -> tuple[float, ...]:
        return tuple(target.float().tolist())

    def _goals(self, q: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
        """(goal (K, 6) rad, q where none; found (K,)) for arms at q (K, 6) and targets (K, 3) m."""
        raise NotImplementedError

    def _plan(self, q: Tensor, target: Tensor) -> None:
        """Goals for the rows whose target changed; q (B, 6), target (B, 3), float64."""
        if self.target is None or self.target.shape != target.shape:
            self.target = torch.full_like(target, float("nan"))
            self.goal = torch.zeros_like(q)
            self.planned = torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
        new = (self.target != target).any(-1)
        if bool(new.any()):
            self.goal[new], self.planned[new] = self._goals(q[new], target[new])
            self.target[new] = target[new]
            for t, ok in zip(target[new].cpu(), self.planned[new].cpu().tolist(), strict=True):
                self._solved[self._key(t)] = bool(ok)

    def planned_for(self, targets: Tensor) -> Tensor:
        """(M,) bool: whether the latest solve for each target (M, 3) m found a goal (True if never
        solved: an episode that ended before its first command had nothing to plan)."""
        return torch.tensor([self._solved.get(self._key(t), True) for t in targets.cpu()], dtype=torch.bool)


class ClassicalPlanner(GoalPlanner):
    """Algorithm 1's IK goal for each target, then motion toward it (a ``Command``, unfiltered).

    Goals are solved when a row's target changes (the first call of an episode), seeded with the
    current configuration, so the 2 pi representatives are the nearest ones. A target without a
    solution (``planned`` False) gets a zero command. ``planned_for(targets)`` answers per target for
    every episode so far, whether they ran as one batch or one at a time (a robot backend).

    Args:
        kin: the arm (float64 recommended); its speed limits also cap the motion.
        cfg: mode and gains (``ClassicalConfig``).
        dt: control period in s.
    """

    def __init__(self, kin: Kinematics, cfg: ClassicalConfig, dt: float) -> None:
        super().__init__()
        self.kin, self.cfg, self.dt = kin, cfg, float(dt)

    def _goals(self, q: Tensor, target: Tensor) -> tuple[Tensor, Tensor]:
        from ur10rl.kinematics import solve_ik

        res = solve_ik(self.kin, target, q_seed=q)
        return torch.where(res.ok.unsqueeze(-1), res.q.double(), q), res.ok

    @torch.no_grad()
    def __call__(self, q: Tensor, qd: Tensor, target: Tensor, qd_prev: Tensor | None = None) -> Tensor:
        self._plan(q.double(), target.double())
        qd_max = self.kin.qd_max.double().clamp(max=self.cfg.max_speed)
        qx = q.double()
        err = self.goal - qx
        if self.cfg.mode is ClassicalMode.joint:
            qd_cmd = err / self.dt
        else:
            qd_cmd = self._resolved_rate(qx, target.double(), err)
        ratio = (qd_cmd.abs() / qd_max).amax(-1, keepdim=True).clamp(min=1.0)  # direction kept
        qd_cmd = torch.where(self.planned.unsqueeze(-1), qd_cmd / ratio, torch.zeros_like(qd_cmd))
        return qd_cmd.to(q.dtype)

    def _resolved_rate(self, q: Tensor, target: Tensor, err: Tensor) -> Tensor:
        """Damped least squares on the TCP error, plus the null-space pull toward the IK goal."""
        c = self.cfg
        pose, jac = self.kin.forward_and_jacobian(q)
        jv = jac[..., :3, :]
        e = target - pose[..., :3, 3]
        speed = torch.linalg.vector_norm(e, dim=-1, keepdim=True)
        v = e * c.tcp_gain * torch.clamp(c.max_tcp_speed / (c.tcp_gain * speed).clamp_min(1e-12), max=1.0)
        eye3 = torch.eye(3, dtype=q.dtype, device=q.device)
        pinv = jv.mT @ torch.linalg.inv(jv @ jv.mT + c.damping**2 * eye3)
        null = torch.eye(6, dtype=q.dtype, device=q.device) - pinv @ jv
        qd = (pinv @ v.unsqueeze(-1)).squeeze(-1) + c.null_gain * (null @ err.unsqueeze(-1)).squeeze(-1)
        return qd
