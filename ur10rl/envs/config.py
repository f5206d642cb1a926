"""Typed schemas of the env and task configs (``conf/env/*.yaml``, ``conf/task/*.yaml``).

OmegaConf merges each YAML into its dataclass, so an unknown key or a value of the wrong type is an
error that names it. Values are read, never written back; derived values are properties.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

__all__ = ["EnvConfig", "MotionRanges", "Plane", "ShapingDistance", "TargetSet", "TaskConfig"]


class Plane(StrEnum):
    """Where start and target TCPs may lie."""

    xz = "xz"


class ShapingDistance(StrEnum):
    """The TCP-to-target distance the reward's distance and progress terms use (``rewards.py``)."""

    euclidean = "euclidean"  # straight, the paper's eq. (4)
    path = "path"  # along the way the base can turn without passing its limit (ours)


class TargetSet(StrEnum):
    """How held-out targets are drawn (the starts are the env sampler's either way)."""

    cell = "cell"  # the env's sampler: the TCP of a configuration of the start's cell (training's)
    workspace = "workspace"  # as a user gives them: uniform in Cartesian space over the workspace shell


@dataclass
class TaskConfig:
    """The reach task, shared by every simulator. Units: m, s; frame: controller Base frame."""

    name: str = "reach3d"
    dt: float = 0.05
    horizon_s: float = 10.0
    success_tolerance: float = 0.02
    plane: Plane | None = None
    min_target_distance: float = 0.05
    min_tcp_height: float = 0.05
    curriculum_radius: float | None = None
    collision_free_samples: bool = True
    targets_in_start_cell: bool = True
    # the share of targets drawn by position, uniform in Cartesian space over what the start's cell
    # reaches (as a user gives them); the rest are the TCP of a configuration drawn from the cell. Needs
    # plane: null; without targets_in_start_cell (the first sampler) every target is by configuration
    workspace_targets: float = 0.5
    shaping_distance: ShapingDistance = ShapingDistance.path
    # one signed weight per term of ``rewards.REWARD_TERMS`` (gain > 0, cost < 0); the task YAML sets them
    weights: dict[str, float] = field(default_factory=dict)

    @property
    def horizon_steps(self) -> int:
        return max(1, round(self.horizon_s / self.dt))

    def validate(self) -> TaskConfig:
        checks = {
            "dt": self.dt > 0,
            "horizon_s": self.horizon_s >= self.dt,
            "success_tolerance": self.success_tolerance > 0,
            "min_target_distance": self.min_target_distance >= 0,
            "curriculum_radius": self.curriculum_radius is None
            or self.curriculum_radius > self.min_target_distance,
            "workspace_targets": 0.0 <= self.workspace_targets <= 1.0
            and (self.workspace_targets == 0.0 or self.plane is None),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"task config: invalid {', '.join(bad)} in {self}")
        from ur10rl.envs.rewards import REWARD_TERMS

        problems = [f"no weight for term {k!r}" for k in REWARD_TERMS if k not in self.weights]
        problems += [f"unknown term {k!r}" for k in self.weights if k not in REWARD_TERMS]
        if problems:
            raise ValueError(
                f"task.weights: {'; '.join(problems)} (the terms of ur10rl/envs/rewards.py: "
                f"{', '.join(REWARD_TERMS)})"
            )
        return self


@dataclass
class MotionRanges:
    """How each simulated arm follows its commands (the robot's ``motion``), drawn per arm at every
    reset: speedJ's acceleration in rad/s^2, log-uniform over [lo, hi] ([a, a]: fixed), and the
    latency in controller cycles, uniform over [lo, hi] (None: 0 to the robot's ``latency_cycles``,
    what the safety filter allows for)."""

    acceleration: list[float] = field(default_factory=lambda: [2.0, 10.0])
    latency_cycles: list[int] | None = None

    def validate(self) -> MotionRanges:
        a, lat = list(self.acceleration), self.latency_cycles
        if len(a) != 2 or not 0.0 < a[0] <= a[1]:
            raise ValueError(f"env.motion.acceleration must be [lo, hi] with 0 < lo <= hi rad/s^2, got {a}")
        if lat is not None and (len(lat) != 2 or not 0 <= lat[0] <= lat[1]):
            raise ValueError(f"env.motion.latency_cycles must be [lo, hi] with 0 <= lo <= hi, got {lat}")
        return self


def device_available(name: str) -> bool:
    """Whether torch can place tensors on device ``name`` (cpu, cuda, cuda:N) here; a malformed name
    is not available."""
    import torch

    try:
        device = torch.device(name)
    except RuntimeError:
        return False
    if device.type == "cpu":
        return True
    if device.type != "cuda" or not torch.cuda.is_available():
        return False
    return device.index is None or device.index < torch.cuda.device_count()


@dataclass
class EnvConfig:
    """A simulator: ``kinematic`` (batched tensors) or ``pybullet`` (worlds in worker processes)."""

    name: str = "kinematic"
    num_envs: int = 4096
    num_workers: int = 2
    arms_per_world: int = 16
    physics_hz: float = 240.0
    self_collision: bool = True
    gui: bool = False  # PyBullet GUI (needs a display) instead of DIRECT
    device: str = "cpu"  # kinematic: cpu | cuda | cuda:N (the learner runs there too); pybullet: cpu
    seed: int = 0
    motion: MotionRanges = field(default_factory=MotionRanges)

    def validate(self) -> EnvConfig:
        if not device_available(self.device):
            raise ValueError(f"env.device={self.device!r} is not available on this machine")
        if self.name != "kinematic" and self.device != "cpu":
            raise ValueError(f"env.device={self.device!r} needs env=kinematic ({self.name} runs on the CPU)")
        self.motion.validate()
        return self
