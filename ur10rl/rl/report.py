"""After training: the paper's Figures 2-4 (policy loss, value loss, success). The held-out evaluation is
``ur10rl.evaluation.evaluate`` (what ``ur10rl-eval`` runs)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["plot_training"]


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
