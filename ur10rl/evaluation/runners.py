"""Episode runners: where a ``Controller`` drives arms, one runner per backend (``BACKENDS``).

An ``EpisodeRunner`` is ``run(controller, starts, targets, name) -> Rollout`` plus ``close()``, built
for ``ur10rl-eval`` by ``from_eval(cfg, subject, out)``. A new backend adds its class to ``BACKENDS``
and its name to ``config.Backend``. Everything after the rollout (metrics, plots, the trajectory
dataset) is computed from the recorded joint states (and a robot's own TCP readings), the same way for
every backend.

``EnvRunner`` (kinematic, pybullet) runs the reach env in this process (kinematic tensors or one
PyBullet world of M arms, ``envs.build_env``) with its own filter switched to pass-through: the
controller has already filtered (or deliberately not) the command. The arms follow speedJ at the
evaluation's fixed acceleration (``acceleration``) with a latency drawn per episode. Episodes end at
the first of: emergency stop (the controller's filter, or Algorithm 5 on a state the arm went
through), collision, protective stop (a joint past its limit), success (within the task tolerance),
the horizon. ``RobotRunner`` (ursim, ``robot_runner``) runs one episode per row with
B = 1 on a ur_rtde controller through ``ur10rl.robot.run_episode`` and joins them with
``Rollout.stack``.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch
from tensordict import TensorDict
from torch import Tensor

from ur10rl.evaluation.controllers import Controller
from ur10rl.evaluation.robot_runner import RobotRunner
from ur10rl.evaluation.rollout import Outcome, Rollout
from ur10rl.safety import Response

__all__ = ["BACKENDS", "EnvRunner", "EpisodeRunner", "Outcome", "RobotRunner", "Rollout"]


class EpisodeRunner(Protocol):
    """Runs one episode per row of starts (M, 6) rad / targets (M, 3) m with a ``Controller``.

    ``name`` labels the method in logs and event files; ``close`` releases the backend (idempotent).
    A runner that cannot finish (a robot backend losing its controller) raises ``EpisodesAborted``
    with the episodes it ran.
    """

    dt: float

    def run(self, controller: Controller, starts: Tensor, targets: Tensor, name: str = "") -> Rollout: ...

    def close(self) -> None: ...


class EnvRunner:
    """The reach env in this process as an ``EpisodeRunner`` (``backend`` kinematic or pybullet).

    Args:
        backend: "kinematic" or "pybullet".
        task: the run's ``TaskConfig``; robot: robot name; safety: the run's ``SafetyConfig``.
        env: the run's env settings (physics_hz, self_collision for PyBullet), a mapping.
        seed: env seed (sampling, the latency draw).
        acceleration: speedJ's a (rad/s^2) every arm follows; None: the robot's ``motion.acceleration``.
        latency_cycles: the latency of every arm; None: drawn per episode from 0 to the robot's.
        device: where the env's tensors live (kinematic: cpu or cuda; PyBullet: cpu); the controller
            gets the state there and its command is sent from there.
    """

    def __init__(
        self, backend: str, task, robot: str, safety, env: dict[str, Any] | None = None, seed: int = 0,
        acceleration: float | None = None, latency_cycles: int | None = None, device: str = "cpu",
    ):  # fmt: skip
        from ur10rl.kinematics import load_robot_model

        self.backend, self.task, self.robot, self.safety = backend, task, robot, safety
        self.env_settings, self.seed = dict(env or {}), seed
        self.device = str(device)
        self.dt = float(task.dt)
        motion = load_robot_model(robot).motion
        self.acceleration = motion.acceleration if acceleration is None else float(acceleration)
        lat = (0, motion.latency_cycles) if latency_cycles is None else (int(latency_cycles),) * 2
        self.latency_cycles = lat

    @classmethod
    def from_eval(cls, cfg, subject, out=None) -> EnvRunner:
        """For ``ur10rl-eval``: the backend of ``cfg`` (an ``EvalConfig``) with the run's settings."""
        return cls(
            str(cfg.backend), subject.task, subject.robot, subject.safety, subject.env, cfg.seed,
            cfg.speedj_acceleration(subject.robot), cfg.latency_cycles, cfg.device,
        )  # fmt: skip

    def close(self) -> None:
        """Nothing to release: each ``run`` builds and closes its own env."""

    def make_env(self, n: int):
        """An in-process ``ReachEnv`` of n arms at the runner's acceleration (the caller closes it)."""
        from omegaconf import OmegaConf

        from ur10rl.envs.config import EnvConfig
        from ur10rl.envs.factory import build_env

        known = {k: v for k, v in self.env_settings.items() if k in ("physics_hz", "self_collision")}
        env_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EnvConfig), known))
        env_cfg.name, env_cfg.device = self.backend, self.device
        env = build_env(env_cfg.validate(), self.task, self.robot, n, self.seed, self.safety)
        env.set_motion((self.acceleration, self.acceleration), self.latency_cycles)
        return env

    @torch.no_grad()
    def run(self, controller: Controller, starts: Tensor, targets: Tensor, name: str = "") -> Rollout:
        m = starts.shape[0]
        env = self.make_env(m)
        try:
            env.set_safety_filter(False)  # the controller filters (or, for the ablation, does not)
            env.set_evaluation_set(starts, targets)
            env.reset()
            if hasattr(controller, "reset"):
                controller.reset()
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
        mu_min, gap = torch.zeros(m, horizon), torch.zeros(m, horizon)
        executed = torch.zeros(m, horizon, dtype=torch.bool)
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
            mu_min[:, t], gap[:, t] = info["mu_min"].float().cpu(), info["limit_gap"].float().cpu()
            executed[:, t] = info["executed_response"].cpu() == int(Response.EMERGENCY_STOP)
            # first that applies, as the env orders them: a stop is never a success
            ends = [
                (Outcome.EMERGENCY_STOP, step.emergency_stop.cpu() | info["emergency_stop"].cpu()),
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
            mu_min=mu_min[:, :steps], limit_gap=gap[:, :steps], executed_stop=executed[:, :steps],
        )  # fmt: skip


BACKENDS = {"kinematic": EnvRunner, "pybullet": EnvRunner, "ursim": RobotRunner}
