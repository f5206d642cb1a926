"""Test helper: reachable start/target pairs with a known IK solution, and a joint-space drive to it."""

from __future__ import annotations

import torch


def pairs_with_solution(kin, n: int, seed: int = 0, spread: float = 0.3):
    """Starts near the ready pose, targets the TCP of a nearby configuration (an exact IK solution)."""
    ready = torch.tensor(kin.model.poses["ready"], dtype=kin.dtype)
    g = torch.Generator().manual_seed(seed)
    starts = ready + (torch.rand(n, 6, generator=g, dtype=kin.dtype) * 2 - 1) * spread
    goals = starts + (torch.rand(n, 6, generator=g, dtype=kin.dtype) * 2 - 1) * spread
    return starts, kin.forward(goals)[:, :3, 3], goals


def drive(env, td, goal: torch.Tensor, gain: float = 0.5) -> torch.Tensor:
    """Joint-space proportional motion towards ``goal`` until every arm is done; returns successes."""
    reached = torch.zeros(goal.shape[0], dtype=torch.bool)
    for _ in range(env.task.horizon_steps):
        qd = gain * (goal - env.q) / env.task.dt
        td = env.step(td.set("action", (qd / env.kin.qd_max).clamp(-1, 1)))["next"]
        reached |= td["info", "success"].reshape(-1)
        if bool(td["done"].all()):
            break
    return reached
