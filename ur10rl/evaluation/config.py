"""The schema of ``conf/evaluate/eval.yaml`` (``ur10rl-eval``), registered in Hydra's ConfigStore."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

__all__ = ["BASELINES", "Backend", "ClassicalConfig", "ClassicalMode", "EvalConfig", "HeldOutConfig"]

BASELINES = ("classical", "no_safety")


class Backend(StrEnum):
    """Where episodes run (``runners.BACKENDS`` maps each to its episode runner)."""

    kinematic = "kinematic"
    pybullet = "pybullet"


class ClassicalMode(StrEnum):
    """How the classical planner moves to its IK goal."""

    joint = "joint"  # straight line in joint space at a capped joint speed
    resolved_rate = "resolved_rate"  # damped least squares on the TCP error, null space toward the goal


@dataclass
class HeldOutConfig:
    """Held-out start/target pairs from CSV files (both or neither); None: sampled with ``seed``."""

    starts_file: str | None = None  # header q1..q6, rad
    targets_file: str | None = None  # header x,y,z, m, Base frame


@dataclass
class ClassicalConfig:
    """The classical baseline: Algorithm 1's IK goal, then joint-space or resolved-rate motion."""

    mode: ClassicalMode = ClassicalMode.joint
    max_speed: float = 0.5  # rad/s on every joint
    tcp_gain: float = 2.0  # 1/s, resolved-rate: TCP velocity = gain * error
    max_tcp_speed: float = 0.25  # m/s, resolved-rate
    damping: float = 0.05  # m, resolved-rate damped least squares
    null_gain: float = 1.0  # 1/s, resolved-rate: null-space pull toward the IK goal


@dataclass
class EvalConfig:
    """``conf/evaluate/eval.yaml``: what to evaluate (``checkpoint`` or ``policy``), where, against what."""

    checkpoint: str | None = None  # checkpoint.pt or run directory
    policy: str | None = None  # an exported policy.pt (policy.json beside it)
    backend: Backend = Backend.kinematic
    episodes: int | None = None  # None: every row of the files, else 200 sampled pairs
    seed: int = 12345  # sampled pairs; differs from every training seed
    eval: HeldOutConfig = field(default_factory=HeldOutConfig)
    baselines: list[str] = field(default_factory=lambda: list(BASELINES))
    classical: ClassicalConfig = field(default_factory=ClassicalConfig)
    plots: bool = True
    plot_episodes: int = 10  # episodes drawn per method
    trajectories: bool = True  # write trajectories_<method>.npz

    def validate(self) -> EvalConfig:
        bad = []
        if (self.checkpoint is None) == (self.policy is None):
            bad.append("give exactly one of checkpoint=<run or checkpoint.pt> and policy=<policy.pt>")
        if self.episodes is not None and self.episodes < 1:
            bad.append(f"episodes must be >= 1, got {self.episodes}")
        if (self.eval.starts_file is None) != (self.eval.targets_file is None):
            bad.append("give both eval.starts_file and eval.targets_file, or neither")
        unknown = sorted(set(self.baselines) - set(BASELINES))
        if unknown:
            bad.append(f"unknown baselines {unknown}; expected some of {list(BASELINES)}")
        c = self.classical
        if min(c.max_speed, c.tcp_gain, c.max_tcp_speed, c.damping) <= 0 or c.null_gain < 0:
            bad.append("classical: max_speed, tcp_gain, max_tcp_speed, damping must be > 0, null_gain >= 0")
        if self.plot_episodes < 0:
            bad.append("plot_episodes must be >= 0")
        if bad:
            raise ValueError("; ".join(bad))
        return self


def register_schema() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="eval_schema", node=EvalConfig)
