"""``make_env``: how users, tests and the trainer build reach envs.

    env = make_env("kinematic", num_envs=4096)                   # EnvBase, batch_size [4096]
    env = make_env("pybullet", num_workers=2, arms_per_world=16)  # ParallelEnv of PyBullet worlds

Keyword overrides map onto ``conf/env/<name>.yaml``; ``task=`` and ``robot=`` pick
``conf/task/*.yaml`` and ``conf/robot/*.yaml``; ``task_overrides`` set task fields. Configs are
composed by Hydra and validated against the dataclasses in ``config.py``.
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import OmegaConf

from ur10rl.envs.config import EnvConfig, TaskConfig
from ur10rl.paths import conf_dir

__all__ = ["ENV_NAMES", "build_env", "compose_env_config", "make_env", "make_env_from_config"]

ENV_NAMES = ("kinematic", "pybullet")


def _override(key: str, value: Any) -> str:
    return f"{key}={'null' if value is None else value}"


def compose_env_config(
    name: str,
    task: str = "reach3d",
    robot: str = "ur10",
    task_overrides: dict[str, Any] | None = None,
    **env: Any,
) -> tuple[EnvConfig, TaskConfig, str]:
    """Compose and validate (EnvConfig, TaskConfig, robot name) from ``conf/`` plus overrides."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if name not in ENV_NAMES:
        raise ValueError(f"unknown env {name!r}; expected one of {ENV_NAMES}")
    overrides = [f"+env={name}", f"+task={task}", f"+robot={robot}"]
    overrides += [_override(f"env.{k}", v) for k, v in env.items()]
    overrides += [_override(f"task.{k}", v) for k, v in (task_overrides or {}).items()]
    if GlobalHydra.instance().is_initialized():
        cfg = compose(overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            cfg = compose(overrides=overrides)
    env_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(EnvConfig), cfg.env))
    task_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TaskConfig), cfg.task))
    return env_cfg, task_cfg.validate(), str(cfg.robot.name)


def _safety(safety: Any, robot: str, dt: float):
    """(SafetyFilter, FuzzySafety) of a safety config (``conf/safety/default.yaml`` when None); the
    filter predicts the env's own controller cycles (``timing="simulated"``)."""
    from ur10rl.safety import FuzzySafety, SafetyFilter
    from ur10rl.safety.config import load_safety_config

    cfg = load_safety_config() if safety is None else safety
    return (
        SafetyFilter.from_config(cfg, robot=robot, dt=dt, timing="simulated"),
        FuzzySafety.from_config(cfg.fuzzy),
    )


def build_env(
    env_cfg: EnvConfig, task_cfg: TaskConfig, robot: str, num_envs: int, seed: int, safety: Any = None,
    **sim: Any,
):  # fmt: skip
    """One in-process env of ``num_envs`` arms (a kinematic batch, or one PyBullet world of them): what
    a ParallelEnv worker builds, and what the evaluation runs. ``safety``: a ``SafetyConfig`` or None."""
    from ur10rl.kinematics import load_kinematics

    device = torch.device(env_cfg.device)
    kin = load_kinematics(robot, dtype=torch.float32, device=device)
    args = (kin, task_cfg, *_safety(safety, robot, task_cfg.dt))
    common = {"num_envs": num_envs, "device": device, "seed": seed, "motion": env_cfg.motion}
    if env_cfg.name == "kinematic":
        from ur10rl.envs.kinematic import KinematicReachEnv

        return KinematicReachEnv(*args, **common)
    from ur10rl.envs.pybullet_env import PyBulletReachEnv

    return PyBulletReachEnv(
        *args, **common, physics_hz=env_cfg.physics_hz, self_collision=env_cfg.self_collision,
        gui=env_cfg.gui, **sim,
    )  # fmt: skip


def _pybullet_worker(env_cfg: EnvConfig, task_cfg: TaskConfig, robot: str, seed: int, safety: Any = None):
    torch.set_num_threads(1)
    return build_env(env_cfg, task_cfg, robot, env_cfg.arms_per_world, seed, safety)


def make_env_from_config(env_cfg: EnvConfig, task_cfg: TaskConfig, robot: str = "ur10", safety: Any = None):
    """Build the env a composed config describes; ``safety``: a ``SafetyConfig`` (None: the default)."""
    if env_cfg.name == "kinematic":
        return build_env(env_cfg, task_cfg, robot, env_cfg.num_envs, env_cfg.seed, safety)
    from torchrl.envs import ParallelEnv

    kwargs = [
        {
            "env_cfg": env_cfg,
            "task_cfg": task_cfg,
            "robot": robot,
            "seed": env_cfg.seed + 1000 * w,
            "safety": safety,
        }
        for w in range(env_cfg.num_workers)
    ]
    return ParallelEnv(
        env_cfg.num_workers, _pybullet_worker, create_env_kwargs=kwargs, mp_start_method="spawn",
        serial_for_single=False,
    )  # fmt: skip


def make_env(name: str = "kinematic", *, task: str = "reach3d", robot: str = "ur10", **overrides: Any):
    """A reach env by name; see the module docstring."""
    task_overrides = overrides.pop("task_overrides", None)
    env_cfg, task_cfg, robot_name = compose_env_config(name, task, robot, task_overrides, **overrides)
    return make_env_from_config(env_cfg, task_cfg, robot_name)
