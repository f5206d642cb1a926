"""After training: the held-out evaluation and the paper's Figures 2-4 (policy loss, value loss, success)."""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict.nn import InteractionType, set_interaction_type

__all__ = ["evaluate_policy", "plot_training"]


@torch.no_grad()
def evaluate_policy(env, actor) -> dict[str, float]:
    """One episode per arm of ``env`` with the deterministic (mean) action; first outcome counts."""
    n = env.batch_size.numel()
    td = env.reset()
    finished = torch.zeros(n, dtype=torch.bool)
    success = torch.zeros(n, dtype=torch.bool)
    stops = torch.zeros(n, dtype=torch.bool)
    distance = torch.zeros(n)
    with set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(env.task.horizon_steps):
            td = env.step(actor(td))["next"]
            done = td["done"].reshape(n) & ~finished
            info = td["info"]
            success |= done & info["success"].reshape(n)
            stops |= done & (info["emergency_stop"] | info["protective_stop"] | info["collision"]).reshape(n)
            distance = torch.where(done, info["distance"].reshape(n), distance)
            finished |= done
            if bool(finished.all()):
                break
    return {
        "episodes": float(n),
        "success_rate": float(success.float().mean()),
        "emergency_or_protective_stops": float(stops.sum()),
        "final_distance_mean": float(distance.mean()),
    }


def plot_training(rows: list[dict[str, float]], stage_steps: list[float], out: Path) -> Path:
    """training.png: policy loss, value loss and success rate against frames, stage changes marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = [r["frames"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, key, title in zip(
        axes,
        ("loss_objective", "loss_critic", "success_rate"),
        ("policy loss", "value loss", "success rate"),
        strict=True,
    ):
        ax.plot(frames, [r.get(key, float("nan")) for r in rows])
        for s in stage_steps:
            ax.axvline(s, color="grey", linestyle="--", linewidth=0.8)
        ax.set_title(title)
        ax.set_xlabel("env steps")
    fig.suptitle("training (dashed: curriculum stage changes)")
    fig.tight_layout()
    path = out / "training.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
