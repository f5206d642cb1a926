"""What ``ur10rl-eval`` writes: the printed table, trajectories_<method>.npz and the plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ur10rl.evaluation.metrics import Derived
from ur10rl.evaluation.rollout import Rollout
from ur10rl.safety import CLASSES

__all__ = ["format_table", "plot_methods", "save_trajectories"]


def _num(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def format_table(summaries: dict[str, dict]) -> str:
    """Metrics as rows, methods as columns (plain text)."""
    rows: list[tuple[str, list[str]]] = []

    def add(label: str, get) -> None:
        rows.append((label, [get(s) for s in summaries.values()]))

    add("episodes", lambda s: str(s["episodes"]))
    add("success rate [95% CI]", lambda s: f"{s['success_rate']:.3f} [{s['success_ci95'][0]:.3f}, "
                                          f"{s['success_ci95'][1]:.3f}]")  # fmt: skip
    add("final distance mean (m)", lambda s: _num(s["final_distance_m"]["mean"], ".4f"))
    add("final distance p95 (m)", lambda s: _num(s["final_distance_m"]["p95"], ".4f"))
    add("time to reach mean (s)", lambda s: _num(s["time_to_reach_s"]["mean"], ".2f"))
    add("min mu visited: mean / worst", lambda s: f"{_num(s['min_mu_visited']['mean'], '.4f')} / "
                                                 f"{_num(s['min_mu_visited']['worst'], '.4f')}")  # fmt: skip
    add("max kappa on path: mean / worst", lambda s: f"{_num(s['max_kappa']['mean'], '.1f')} / "
                                                    f"{_num(s['max_kappa']['worst'], '.1f')}")  # fmt: skip
    add("emergency stops (enforced)", lambda s: str(s["emergency_stops"]))
    add("episodes in Alg. 5's stop region", lambda s: str(s["algorithm5_stop_episodes"]))
    add("protective stops / collisions", lambda s: f"{s['outcomes']['protective_stop']} / "
                                                  f"{s['outcomes']['collision']}")  # fmt: skip
    add("joint pinned at a limit", lambda s: str(s["outcomes"]["limit_pinned"]))
    add("closest joint to a limit (rad)", lambda s: _num(s["min_limit_gap_rad"]["worst"], ".3f"))
    add("capsule contacts on states", lambda s: str(s["capsule_contact_episodes"]))
    level = lambda s, k: _num(s["time_in_alg5_level_s"][k], ".2f")  # noqa: E731
    add("time WARNING / CRITICAL (s/ep)", lambda s: f"{level(s, 'warning')} / {level(s, 'critical_warning')}")
    add("timeouts / no IK goal", lambda s: f"{s['outcomes']['timeout']} / {s['outcomes']['no_plan']}")
    if any(s["outcomes"]["aborted"] for s in summaries.values()):  # a robot backend's robot failed
        add("aborted (robot fault)", lambda s: str(s["outcomes"]["aborted"]))
    for c in CLASSES:
        add(f"time share {c}", lambda s, c=c: f"{s['fuzzy_class_share'][c]:.3f}")
    add("path length mean (m)", lambda s: _num(s["path_length_m"]["mean"], ".3f"))
    add("jerk RMS mean (rad/s^3)", lambda s: _num(s["jerk_rms_rad_s3"]["mean"], ".1f"))
    first = max(len(r[0]) for r in rows)
    widths = [max(len(name), *(len(r[1][i]) for r in rows)) for i, name in enumerate(summaries)]
    lines = [" " * first + "".join(f"  {n:>{w}}" for n, w in zip(summaries, widths, strict=True))]
    for label, cells in rows:
        lines.append(f"{label:<{first}}" + "".join(f"  {c:>{w}}" for c, w in zip(cells, widths, strict=True)))
    return "\n".join(lines)


def save_trajectories(path: Path, rollout: Rollout, d: Derived) -> Path:
    """Every step of every episode as flat rows (S = sum of lengths + 1 per episode).

    Row t of an episode is the state at t * dt and the command issued there; the last row of an episode
    is its final state, whose command fields are NaN (none was issued). ``response`` is Algorithm 5's
    (``Response`` codes, -1 on final rows), ``fuzzy_class`` an index into ``class_names``.
    """
    m = rollout.q.shape[0]
    parts: dict[str, list[np.ndarray]] = {k: [] for k in (
        "episode", "step", "time_s", "q", "qd", "qd_policy", "qd_cmd", "target", "tcp", "distance", "mu",
        "kappa", "sigma_min", "fuzzy_class", "response", "emergency_stop", "outcome")}  # fmt: skip
    for i in range(m):
        n = int(rollout.length[i])
        states = slice(0, n + 1)

        def cmd(x, fill, i=i, n=n):
            x = x[i, :n].numpy()
            return np.concatenate([x, np.full((1, *x.shape[1:]), fill, dtype=x.dtype)])

        parts["episode"].append(np.full(n + 1, i, dtype=np.int64))
        parts["step"].append(np.arange(n + 1, dtype=np.int64))
        parts["time_s"].append(np.arange(n + 1) * rollout.dt)
        parts["q"].append(rollout.q[i, states].numpy())
        parts["qd"].append(rollout.qd[i, states].numpy())
        parts["qd_policy"].append(cmd(rollout.qd_policy, np.nan))
        parts["qd_cmd"].append(cmd(rollout.qd_cmd, np.nan))
        parts["target"].append(np.repeat(rollout.targets[i : i + 1].numpy(), n + 1, 0))
        parts["tcp"].append(d.tcp[i, states].numpy())
        for key in ("distance", "mu", "kappa", "sigma_min", "fuzzy_class"):
            parts[key].append(getattr(d, key)[i, states].numpy())
        parts["response"].append(cmd(rollout.response, -1))
        parts["emergency_stop"].append(cmd(rollout.emergency_stop, False))
        parts["outcome"].append(np.full(n + 1, int(rollout.outcome[i]), dtype=np.int64))
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    np.savez_compressed(path, **arrays, class_names=np.array(CLASSES), dt_s=np.float64(rollout.dt))
    return path


def plot_methods(
    out: Path, results: dict[str, tuple[Rollout, Derived]], episodes: int, thresholds
) -> list[Path]:
    """tcp_paths.png (3-D TCP paths, start and target marked) and mu_distance.png (over time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    paths = []
    fig = plt.figure(figsize=(4.5 * len(names), 4.2))
    for j, name in enumerate(names):
        rollout, d = results[name]
        ax = fig.add_subplot(1, len(names), j + 1, projection="3d")
        for i in range(min(episodes, rollout.q.shape[0])):
            n = int(rollout.length[i]) + 1
            tcp = d.tcp[i, :n].numpy()
            (line,) = ax.plot(tcp[:, 0], tcp[:, 1], tcp[:, 2], linewidth=1.0)
            ax.scatter(*tcp[0], color=line.get_color(), marker="o", s=12)
            ax.scatter(*rollout.targets[i].numpy(), color=line.get_color(), marker="x", s=30)
        ax.set_title(f"{name}: TCP paths (o start, x target)")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.tight_layout()
    paths.append(out / "tcp_paths.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(names), figsize=(4.5 * len(names), 6.0), squeeze=False, sharex=True)
    for j, name in enumerate(names):
        rollout, d = results[name]
        for i in range(min(episodes, rollout.q.shape[0])):
            n = int(rollout.length[i]) + 1
            time = np.arange(n) * rollout.dt
            axes[0, j].semilogy(time, d.mu[i, :n].clamp_min(1e-6).numpy(), linewidth=1.0)
            axes[1, j].plot(time, d.distance[i, :n].numpy(), linewidth=1.0)
        for level, color in (
            (thresholds.mu_stop, "r"),
            (thresholds.mu_critical, "m"),
            (thresholds.mu_warning, "y"),
        ):
            axes[0, j].axhline(level, color=color, linestyle="--", linewidth=0.8)
        axes[0, j].set_title(f"{name}: manipulability (Alg. 5 levels dashed)")
        axes[1, j].set_title(f"{name}: distance to target (m)")
        axes[1, j].set_xlabel("time (s)")
    fig.tight_layout()
    paths.append(out / "mu_distance.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
