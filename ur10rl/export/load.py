"""Rebuild a trained policy from a checkpoint: networks from the checkpoint's own config, not fixed sizes."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ur10rl.export.module import DeployedPolicy, actor_network

__all__ = ["TrainedPolicy", "load_trained_policy"]

_NORM_MEAN = (
    "module.0.module.0.mean"  # the actor's RunningNorm (make_actor_critic): its size is the observation's
)


@dataclass
class TrainedPolicy:
    """What a checkpoint holds for deployment.

    Attributes:
        actor: the eager ``ProbabilisticActor`` with the trained weights (the parity reference).
        robot: robot name (``conf/robot``).
        task: the resolved task config (a dict: dt, horizon_s, success_tolerance, ...).
        config: the whole resolved training config (a dict).
        checkpoint: the file it came from.
        frames, iteration: training progress at the checkpoint.
    """

    actor: Any
    robot: str
    task: dict[str, Any]
    config: dict[str, Any]
    checkpoint: Path
    frames: int
    iteration: int

    @property
    def dt(self) -> float:
        return float(self.task["dt"])

    def task_config(self, **overrides: Any):
        """The run's ``TaskConfig`` (validated), with ``overrides`` of its fields."""
        from omegaconf import OmegaConf

        from ur10rl.envs.config import TaskConfig

        node = OmegaConf.merge(OmegaConf.structured(TaskConfig), self.task, overrides)
        return OmegaConf.to_object(node).validate()

    @functools.cached_property
    def safety(self) -> Any:
        """The run's ``SafetyConfig``; fields it predates (or a run without one) take today's defaults."""
        from omegaconf import OmegaConf

        from ur10rl.safety import SafetyConfig, load_safety_config
        from ur10rl.safety.config import as_config

        current = load_safety_config()
        stored = self.config.get("safety")
        if stored is None:
            return current
        return as_config(OmegaConf.merge(OmegaConf.structured(current), stored), SafetyConfig)

    def safety_dict(self) -> dict[str, Any]:
        """``safety`` as plain data (for policy.json)."""
        import dataclasses

        return dataclasses.asdict(self.safety)

    def safety_filter(self):
        """The run's ``SafetyFilter`` in front of a robot: the run's safety config, the task's policy
        period in whole controller cycles (``timing="deployed"``)."""
        from ur10rl.safety import SafetyFilter

        return SafetyFilter.from_config(self.safety, robot=self.robot, dt=self.dt, timing="deployed")

    def deployed(self, with_filter: bool = True, acceleration: float | None = None) -> DeployedPolicy:
        """The policy as one module (eval mode, float32, CPU), with its safety filter or without;
        ``acceleration``: speedJ's a (rad/s^2) the robot is sent (None: the robot's ``motion``)."""
        from ur10rl.kinematics import load_kinematics
        from ur10rl.kinematics.collision import CapsuleCollision
        from ur10rl.safety import FuzzySafety

        kin = load_kinematics(self.robot, dtype=torch.float32)
        fuzzy = FuzzySafety.from_config(self.safety.fuzzy)
        safety = self.safety_filter() if with_filter else None
        accel = kin.model.motion.acceleration if acceleration is None else float(acceleration)
        capsules = CapsuleCollision(kin.model).float()
        module = DeployedPolicy(kin, fuzzy, actor_network(self.actor), safety, accel, capsules)
        return module.eval().requires_grad_(False)


def load_trained_policy(where: str | Path) -> TrainedPolicy:
    """The actor of a checkpoint file or run directory, rebuilt from its stored ``algo`` config.

    Raises:
        FileNotFoundError: no checkpoint there.
        ValueError: the file is not a training checkpoint (names what is missing).
    """
    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.rl.checkpoint import find_checkpoint, load_checkpoint
    from ur10rl.rl.models import make_actor_critic

    path = find_checkpoint(where)
    try:
        state = load_checkpoint(path)
    except Exception as err:
        raise ValueError(f"{path} is not a readable checkpoint: {err}") from None
    if not isinstance(state, dict):
        raise ValueError(f"{path} is not a training checkpoint (no dict inside)")
    missing = [k for k in ("trainer", "config") if k not in state]
    if missing or "actor" not in state.get("trainer", {}):
        raise ValueError(f"{path} is not a training checkpoint: missing {missing or ['trainer.actor']}")
    config, trainer = state["config"], state["trainer"]
    algo, robot, task = config.get("algo", {}), config.get("robot", {}), config.get("task", {})
    needed = {"algo.hidden": algo.get("hidden"), "robot.name": robot.get("name"), "task.dt": task.get("dt")}
    absent = [k for k, v in needed.items() if v is None]
    if absent:
        raise ValueError(f"{path}: its config lacks {', '.join(absent)}")
    # init_std only seeds the log-scale parameter, which the stored weights overwrite
    actor, _, _ = make_actor_critic(
        OBSERVATION_SIZE, 6, list(algo["hidden"]), float(algo.get("init_std", 1.0))
    )
    expected = actor.state_dict()
    stored = trainer["actor"]
    if (
        _NORM_MEAN in stored
        and _NORM_MEAN in expected
        and stored[_NORM_MEAN].shape != expected[_NORM_MEAN].shape
    ):
        raise ValueError(
            f"{path}: its policy reads {stored[_NORM_MEAN].shape[0]} observation features, this ur10rl "
            f"builds {OBSERVATION_SIZE} (the observation layout changed since that run; retrain or export "
            "it with the ur10rl version that trained it)"
        )
    try:
        actor.load_state_dict(stored)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise ValueError(f"{path}: actor weights do not match its config's networks: {first}") from None
    actor.eval().requires_grad_(False)
    return TrainedPolicy(
        actor=actor,
        robot=str(robot["name"]),
        task=dict(task),
        config=config,
        checkpoint=path,
        frames=int(trainer.get("frames", 0)),
        iteration=int(trainer.get("iteration", 0)),
    )
