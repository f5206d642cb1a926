"""Episode runners: where a ``Controller`` drives arms, one runner per backend.

The seam for a new backend (URSim through ``ur10rl.robot``): write a class with the ``EpisodeRunner``
shape, i.e. ``run(controller, starts, targets) -> Rollout``, and add it to ``BACKENDS`` (and the name
to ``config.Backend``). A per-episode robot runner that takes any ``policy(q, qd, target)`` callable fits
by running one episode per (start, target) row with B = 1 and stacking the results with
``Rollout.stack``. Everything after the rollout (metrics, plots, the trajectory dataset) is computed
from the recorded joint states alone, the same way for every backend.

``EnvRunner`` runs the reach env in this process (kinematic tensors or one PyBullet world of M arms) with
its own filter switched to pass-through: the controller has already filtered (or deliberately not)
the command. Episodes end at the first of: emergency stop (from the controller's filter), collision,
protective stop (a joint past its limit), success (within the task tolerance), the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from enum import IntEnum
from typing import Any, Protocol

import torch
from tensordict import TensorDict
from torch import Tensor

from ur10rl.evaluation.controllers import Controller

__all__ = ["BACKENDS", "EnvRunner", "EpisodeRunner", "Outcome", "Rollout"]


class Outcome(IntEnum):
    """How an episode ended (first that applies)."""

    SUCCESS = 0
    EMERGENCY_STOP = 1
    PROTECTIVE_STOP = 2
    COLLISION = 3
    TIMEOUT = 4
    NO_PLAN = 5  # the classical planner found no IK goal


@dataclass
class Rollout:
    """M episodes, padded to the longest (T steps); row i is valid for steps < ``length[i]``.

    Attributes:
        q, qd: (M, T + 1, 6) measured joint positions (rad) and velocities (rad/s); index t is the
            state at time t * dt, the last valid one at ``length``.
        qd_policy, qd_cmd: (M, T, 6) rad/s, the method's command and what the robot executed.
        response: (M, T) int64, Algorithm 5 per step; emergency_stop: (M, T) bool.
        targets: (M, 3) m, Base frame. length: (M,) int64 steps run. outcome: (M,) int64 ``Outcome``.
        dt: control period in s.
    """

    q: Tensor
    qd: Tensor
    qd_policy: Tensor
    qd_cmd: Tensor
    response: Tensor
    emergency_stop: Tensor
    targets: Tensor
    length: Tensor
    outcome: Tensor
    dt: float

    @staticmethod
    def stack(parts: list[Rollout]) -> Rollout:
        """One rollout from several (e.g. one per episode), padded with the last valid values."""
        steps = max(int(p.q.shape[1]) for p in parts) - 1

        def pad(x: Tensor, total: int) -> Tensor:
            if x.shape[1] == total:
                return x
            tail = x[:, -1:].expand(x.shape[0], total - x.shape[1], *x.shape[2:])
            return torch.cat([x, tail], 1)

        out: dict[str, Any] = {"dt": parts[0].dt}
        for f in fields(Rollout):
            if f.name == "dt":
                continue
            xs = [getattr(p, f.name) for p in parts]
            if f.name in ("q", "qd"):
                xs = [pad(x, steps + 1) for x in xs]
            elif f.name in ("qd_policy", "qd_cmd", "response", "emergency_stop"):
                xs = [pad(x, steps) for x in xs]
            out[f.name] = torch.cat(xs, 0)
        return Rollout(**out)


class EpisodeRunner(Protocol):
    """Runs one episode per row of starts (M, 6) rad / targets (M, 3) m with a ``Controller``."""

    dt: float

    def run(self, controller: Controller, starts: Tensor, targets: Tensor) -> Rollout: ...


class EnvRunner:
    """The reach env in this process as an ``EpisodeRunner`` (``backend`` kinematic or pybullet).

    Args:
        backend: "kinematic" or "pybullet".
        task: the run's ``TaskConfig``; robot: robot name; safety: the run's ``SafetyConfig``.
        env: the run's env settings (physics_hz, self_collision for PyBullet), a mapping.
        seed: env seed (used only by sampling).
    """

    def __init__(
        self, backend: str, task, robot: str, safety, env: dict[str, Any] | None = None, seed: int = 0
    ):
        self.backend, self.task, self.robot, self.safety = backend, task, robot, safety
        self.env_settings, self.seed = dict(env or {}), seed
        self.dt = float(task.dt)

    def make_env(self, n: int):
        """An in-process ``ReachEnv`` of n arms (the caller closes it)."""
        from ur10rl.kinematics import load_kinematics
        from ur10rl.safety import FuzzySafety, SafetyFilter

        kin = load_kinematics(self.robot, dtype=torch.float32)
        args = (kin, self.task, SafetyFilter.from_config(self.safety, robot=self.robot, dt=self.dt),
                FuzzySafety.from_config(self.safety.fuzzy))  # fmt: skip
        if self.backend == "kinematic":
            from ur10rl.envs.kinematic import KinematicReachEnv

            return KinematicReachEnv(*args, num_envs=n, seed=self.seed)
        from ur10rl.envs.pybullet_env import PyBulletReachEnv

        sim = {k: self.env_settings[k] for k in ("physics_hz", "self_collision") if k in self.env_settings}
        return PyBulletReachEnv(*args, num_envs=n, seed=self.seed, **sim)

    @torch.no_grad()
    def run(self, controller: Controller, starts: Tensor, targets: Tensor) -> Rollout:
        m = starts.shape[0]
        env = self.make_env(m)
        try:
            env.set_safety_filter(False)  # the controller filters (or, for the ablation, does not)
            env.set_evaluation_set(starts, targets)
            env.reset()
            return self._episodes(env, controller, targets)
        finally:
            env.close()

    def _episodes(self, env, controller: Controller, targets: Tensor) -> Rollout:
        m, horizon = env.batch_size[0], env.task.horizon_steps
        q = torch.zeros(m, horizon + 1, 6)
        qd = torch.zeros_like(q)
        cmd = torch.zeros(m, horizon, 6)
        asked = torch.zeros_like(cmd)
        response = torch.zeros(m, horizon, dtype=torch.long)
        stops = torch.zeros(m, horizon, dtype=torch.bool)
        q[:, 0], qd[:, 0] = env.q.float(), env.qd.float()
        alive = torch.ones(m, dtype=torch.bool)
        outcome = torch.full((m,), int(Outcome.TIMEOUT), dtype=torch.long)
        length = torch.full((m,), horizon, dtype=torch.long)
        steps = 0
        for t in range(horizon):
            step = controller(env.q.float(), env.qd.float(), env.target.float())
            action = (step.qd_cmd.to(env.q.dtype) / env.kin.qd_max).clamp(-1.0, 1.0)
            info = env.step(TensorDict({"action": action}, batch_size=env.batch_size))["next", "info"]
            asked[:, t], cmd[:, t] = step.qd_policy.float(), step.qd_cmd.float()
            response[:, t], stops[:, t] = step.response, step.emergency_stop
            q[:, t + 1], qd[:, t + 1] = env.q.float(), env.qd.float()
            # first that applies, as the env orders them: a stop is never a success
            ends = [
                (Outcome.EMERGENCY_STOP, step.emergency_stop),
                (Outcome.COLLISION, info["collision"]),
                (Outcome.PROTECTIVE_STOP, info["protective_stop"]),
                (Outcome.SUCCESS, info["success"]),
            ]
            ended = torch.zeros(m, dtype=torch.bool)
            for code, flag in ends:
                hit = alive & ~ended & flag.reshape(m).cpu()
                outcome = torch.where(hit, int(code), outcome)
                ended |= hit
            length = torch.where(ended, t + 1, length)
            alive &= ~ended
            steps = t + 1
            if not bool(alive.any()):
                break
        return Rollout(
            q[:, : steps + 1], qd[:, : steps + 1], asked[:, :steps], cmd[:, :steps], response[:, :steps],
            stops[:, :steps], targets.float().cpu(), length, outcome, self.dt,
        )  # fmt: skip


BACKENDS = {"kinematic": EnvRunner, "pybullet": EnvRunner}
