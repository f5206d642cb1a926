"""Reinforcement learning for the reach task: the curriculum (Algorithm 3) and the PPO networks.

The trainer (``ur10rl-train``) arrives with the training issue; these are its tested building blocks.
"""

from __future__ import annotations

from ur10rl.rl.curriculum import Curriculum, CurriculumConfig, Stage
from ur10rl.rl.models import RunningNorm, StateIndependentScale, make_actor_critic

__all__ = [
    "Curriculum",
    "CurriculumConfig",
    "RunningNorm",
    "Stage",
    "StateIndependentScale",
    "make_actor_critic",
]
