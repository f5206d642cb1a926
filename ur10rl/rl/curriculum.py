"""Curriculum over target radii: the paper's Algorithm 3, with its success bug fixed.

Stages (``conf/curriculum/*.yaml``) are (radius, threshold) pairs; radius None is the whole
workspace. A stage advances when the mean success of the last ``window`` *finished* episodes reaches
its threshold; the window is then cleared and the event logged. An episode is a success only if the
target was reached (the paper's line 13 also counted a timeout as a success; we don't).

With N parallel envs, episodes finish many at a time: the window holds the last ``window`` episodes
in the order they finished (time step, then env index), whichever envs they came from. Right after a
stage starts, the episodes that finish first are the quick ones (successes), while the failures are
still running to their timeout; a window filled then overrates the policy and skips stages. So the
first ``settle_frames`` frames of a stage (the trainer uses one horizon of every env: all episodes
that began before the stage have ended) are not recorded.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import torch

__all__ = ["Curriculum", "CurriculumConfig", "Stage"]

log = logging.getLogger(__name__)


@dataclass
class Stage:
    radius: float | None  # m; None = whole workspace
    threshold: float  # success rate over the window that advances past this stage


@dataclass
class CurriculumConfig:
    """The stages (``conf/curriculum/*.yaml``). The defaults are ``none.yaml``, ``make train``'s: one
    stage, targets anywhere (under its 15 minutes the paper's stages cost about 5 points of held-out
    success, docs/training.md); ``paper()`` is the paper's (``paper.yaml``, §IV.C)."""

    name: str = "none"
    window: int = 20
    stages: list[Stage] = field(default_factory=lambda: [Stage(None, 1.0)])

    @classmethod
    def paper(cls) -> CurriculumConfig:
        """The paper's four stages (``paper.yaml``): target radii 0.10, 0.15, 0.20 m, then anywhere."""
        return cls(
            name="paper",
            stages=[Stage(0.10, 0.60), Stage(0.15, 0.70), Stage(0.20, 0.80), Stage(None, 0.85)],
        )


class Curriculum:
    """Tracks the stage; ``record`` takes the success flags of episodes that just finished."""

    def __init__(self, cfg: CurriculumConfig, settle_frames: int = 0) -> None:
        if not cfg.stages:
            raise ValueError("curriculum needs at least one stage")
        if cfg.window < 1:
            raise ValueError(f"curriculum window must be >= 1, got {cfg.window}")
        for i, s in enumerate(cfg.stages):
            if not 0.0 < s.threshold <= 1.0:
                raise ValueError(f"curriculum stage {i + 1}: threshold {s.threshold} not in (0, 1]")
            if s.radius is not None and s.radius <= 0:
                raise ValueError(f"curriculum stage {i + 1}: radius {s.radius} must be > 0 m")
        if settle_frames < 0:
            raise ValueError(f"curriculum settle_frames must be >= 0, got {settle_frames}")
        self.cfg = cfg
        self.settle_frames = settle_frames
        self.stage = 0
        self.stage_start = 0  # frames at which the current stage began
        self.window: deque[bool] = deque(maxlen=cfg.window)
        self.events: list[dict[str, Any]] = []

    @property
    def radius(self) -> float | None:
        return self.cfg.stages[self.stage].radius

    @property
    def is_last(self) -> bool:
        return self.stage == len(self.cfg.stages) - 1

    def record(self, success: torch.Tensor, step: int = 0) -> bool:
        """Add finished episodes' successes (flattened in finishing order); True if the stage advanced.

        ``step``: frames collected before the batch these episodes finished in.
        """
        if step < self.stage_start + self.settle_frames:
            return False
        for ok in success.reshape(-1).tolist():
            self.window.append(bool(ok))
            full = len(self.window) == self.cfg.window
            if full and not self.is_last and self.mean() >= self.cfg.stages[self.stage].threshold:
                self.stage += 1
                self.stage_start = step
                self.window.clear()
                self.events.append({"step": step, "stage": self.stage + 1, "radius": self.radius})
                log.info("Advanced to curriculum stage %d (radius %s m)", self.stage + 1, self.radius)
                return True  # the rest of this batch began in the stage before: not recorded
        return False

    def mean(self) -> float:
        return sum(self.window) / len(self.window) if self.window else 0.0

    def state_dict(self) -> dict[str, Any]:
        return {"stage": self.stage, "stage_start": self.stage_start, "window": list(self.window),
                "events": list(self.events)}  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if not 0 <= state["stage"] < len(self.cfg.stages):
            raise ValueError(f"checkpoint curriculum stage {state['stage']} does not exist in this config")
        self.stage = int(state["stage"])
        self.stage_start = int(state.get("stage_start", 0))
        self.window = deque((bool(x) for x in state["window"]), maxlen=self.cfg.window)
        self.events = list(state["events"])
