"""The training config's schema (``conf/train.yaml`` and its groups), registered in Hydra's ConfigStore.

Hydra merges the YAML into these dataclasses, so an unknown key or a value of the wrong type fails
before anything is written; ``validate`` checks the values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from omegaconf import MISSING

from ur10rl.envs.config import EnvConfig, TargetSet, TaskConfig
from ur10rl.rl.curriculum import CurriculumConfig
from ur10rl.rl.distributed import CollectorConfig, arms_per_worker
from ur10rl.rl.ppo import PPOConfig
from ur10rl.safety.config import SafetyConfig

__all__ = ["LoggerConfig", "TrainConfig", "register_schemas"]

LOGGERS = ("csv", "tensorboard", "wandb", "mlflow")


@dataclass
class LoggerConfig:
    """Experiment tracking (``conf/logger/*.yaml``): ``csv`` (no account, no network), ``tensorboard``,
    ``wandb`` (offline unless ``online``) or ``mlflow`` (a file store in the run directory unless
    ``tracking_uri`` is set)."""

    name: str = "csv"
    project: str = "ur10rl"
    online: bool = False
    tracking_uri: str | None = None


@dataclass
class TrainConfig:
    """``conf/train.yaml``. Its own defaults are that file's values (``tests/test_config_defaults.py``
    keeps them equal). A group's node defaults to its dataclass, whose defaults are the group member
    ``conf/train.yaml`` picks; ``robot``, ``safety`` and ``curriculum`` have no default here: their
    group files are the only source (the robot description; Algorithm 5's numbers; ``conf/train.yaml``
    changes the curriculum's window)."""

    robot: dict[str, Any] = MISSING  # conf/robot/ur10.yaml: a RobotModel description
    env: EnvConfig = field(default_factory=EnvConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    safety: SafetyConfig = MISSING  # conf/safety/default.yaml: Algorithm 5, the filter, the fuzzy layer
    algo: PPOConfig = field(default_factory=PPOConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)  # conf/collector/local.yaml
    curriculum: CurriculumConfig = MISSING  # conf/curriculum/none.yaml, window from conf/train.yaml
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    seed: int = 0
    total_frames: int = 60_000_000
    time_budget_s: float | None = 760.0  # s of PPO iterations, then stop collecting; None: no budget
    checkpoint_every: int = 10  # iterations
    eval_episodes: int = 1000  # held-out episodes at the end, whole workspace, per target set
    # held-out target sets (ur10rl.envs.config.TargetSet), side by side; the first is eval.json's
    eval_targets: list[TargetSet] = field(default_factory=lambda: [TargetSet.cell, TargetSet.workspace])
    eval_seed: int = 12345  # differs from training seeds
    resume: str | None = None  # a run directory or checkpoint file
    export_formats: list[str] = field(default_factory=lambda: ["pt", "pt2"])  # ur10rl-export

    def validate(self) -> TrainConfig:
        bad = []
        if self.total_frames < self.algo.frames_per_batch:
            bad.append(
                f"total_frames {self.total_frames} < algo.frames_per_batch {self.algo.frames_per_batch}"
            )
        if self.algo.frames_per_batch % self.algo.minibatches:
            bad.append("algo.frames_per_batch must be a multiple of algo.minibatches")
        if self.logger.name not in LOGGERS:
            bad.append(f"logger.name {self.logger.name!r} not in {LOGGERS}")
        if self.checkpoint_every < 1 or self.eval_episodes < 1:
            bad.append("checkpoint_every and eval_episodes must be >= 1")
        if not self.eval_targets or len(set(self.eval_targets)) != len(self.eval_targets):
            bad.append(f"eval_targets must name each target set once, got {self.eval_targets}")
        if bad:
            raise ValueError("; ".join(bad))
        self.env.validate()
        self.task.validate()
        self.safety.validate()
        if self.collector.validate().backend == "ray":
            arms_per_worker(self.collector, self.env, self.algo.frames_per_batch)
        return self


def register_schemas() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="train_schema", node=TrainConfig)
