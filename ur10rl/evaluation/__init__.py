"""Evaluation of a trained or exported policy against baselines (``ur10rl-eval``).

    from ur10rl.evaluation import EvalConfig, evaluate
    doc = evaluate(EvalConfig(checkpoint="outputs/train/<run>", episodes=100), "outputs/eval/x")
    print(doc["table"])

Pieces: held-out sets (``episodes``), controllers and the classical planner (``controllers``), the
per-backend episode runners and the seam for new backends (``runners``; ``robot_runner`` for ur_rtde),
what they return (``rollout``), metrics (``metrics``), files and plots (``report``), the job (``run``).
"""

from __future__ import annotations

from ur10rl.evaluation.config import (
    Backend,
    ClassicalConfig,
    EvalConfig,
    HeldOutConfig,
    MonitorSettings,
    Preset,
    RobotSettings,
)
from ur10rl.evaluation.episodes import HeldOutError, read_pairs
from ur10rl.evaluation.robot_runner import EpisodesAborted, RobotRunner
from ur10rl.evaluation.run import EvaluationAborted, evaluate
from ur10rl.evaluation.runners import BACKENDS, EnvRunner, EpisodeRunner, Outcome, Rollout

__all__ = [
    "BACKENDS",
    "Backend",
    "ClassicalConfig",
    "EnvRunner",
    "EpisodeRunner",
    "EpisodesAborted",
    "EvalConfig",
    "EvaluationAborted",
    "HeldOutConfig",
    "HeldOutError",
    "MonitorSettings",
    "Outcome",
    "Preset",
    "RobotRunner",
    "RobotSettings",
    "Rollout",
    "evaluate",
    "read_pairs",
]
