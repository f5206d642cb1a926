"""From a ``Rollout`` to per-step quantities (TCP, metrics, fuzzy class) and the table's numbers.

Everything is recomputed from the recorded joint states with the kinematics and the fuzzy layer (float64,
hard mode: Algorithm 2 as written), so every backend is judged the same way. The one exception is the TCP:
a robot backend reports its own (``Rollout.tcp``, from ``actual_TCP_pose``), and distances use it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ur10rl.evaluation.rollout import Outcome, Rollout
from ur10rl.safety import CLASSES, Response

__all__ = ["Derived", "derive", "summarize", "wilson_interval"]

Z95 = 1.959963984540054  # two-sided 95% quantile of the standard normal


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (better than the normal one near 0 and 1)."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the bounds at k = 0 and k = n are exactly 0 and 1; rounding would leave ~1e-17
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


@dataclass
class Derived:
    """Per-state quantities (M, T + 1, ...) of a rollout and the valid-state mask."""

    tcp: Tensor  # (M, T + 1, 3) m
    distance: Tensor  # (M, T + 1) m
    mu: Tensor
    kappa: Tensor
    sigma_min: Tensor
    fuzzy_class: Tensor  # (M, T + 1) int64, CLASSES index (hard mode)
    valid: Tensor  # (M, T + 1) bool: t <= length


@torch.no_grad()
def derive(rollout: Rollout, kin, fuzzy) -> Derived:
    """TCP, distance, mu, kappa, sigma_min and the fuzzy class at every recorded state (the TCP is the
    robot's own reading when the rollout has one, else the kinematics' tool0)."""
    m, t1 = rollout.q.shape[:2]
    q = rollout.q.double().reshape(-1, 6)
    state = kin.evaluate(q)
    tcp = state.pose[..., :3, 3].reshape(m, t1, 3) if rollout.tcp is None else rollout.tcp.double()
    metrics = [x.reshape(m, t1) for x in state.metrics]
    speed = rollout.qd.double().abs().mean(-1).reshape(-1)
    label = fuzzy(state.metrics.manipulability, state.metrics.condition_number, speed, True).label
    distance = torch.linalg.vector_norm(rollout.targets.double().unsqueeze(1) - tcp, dim=-1)
    valid = torch.arange(t1).unsqueeze(0) <= rollout.length.unsqueeze(1)
    return Derived(tcp, distance, *metrics, label.reshape(m, t1), valid)


def _stat(x: Tensor, how: str) -> float | None:
    x = x[torch.isfinite(x)]
    if x.numel() == 0:
        return None
    if how == "mean":
        return float(x.mean())
    if how == "p95":
        return float(torch.quantile(x, 0.95))
    if how == "median":
        return float(x.median())
    return float(x.min()) if how == "min" else float(x.max())


def summarize(rollout: Rollout, d: Derived) -> dict:
    """The table's numbers for one method (plain floats and ints, JSON-ready)."""
    m = rollout.q.shape[0]
    dt, length = rollout.dt, rollout.length
    rows = torch.arange(m)
    success = rollout.outcome == int(Outcome.SUCCESS)
    k = int(success.sum())
    final = d.distance[rows, length]
    inf = torch.tensor(math.inf, dtype=torch.float64)
    min_mu = torch.where(d.valid, d.mu, inf).amin(1)
    max_kappa = torch.where(d.valid, d.kappa, -inf).amax(1)
    steps = rollout.response.shape[1]
    acting = torch.arange(steps).unsqueeze(0) < length.unsqueeze(1)  # states where a command was issued
    alg5_stop = (acting & (rollout.response == int(Response.EMERGENCY_STOP))).any(1)
    held = d.fuzzy_class[:, :steps][acting]
    share = {c: float((held == i).sum()) / max(1, held.numel()) for i, c in enumerate(CLASSES)}
    seg = torch.linalg.vector_norm(d.tcp[:, 1:] - d.tcp[:, :-1], dim=-1)
    path = (seg * acting).sum(1)
    jerk = _jerk_rms(rollout)
    outcomes = {o.name.lower(): int((rollout.outcome == int(o)).sum()) for o in Outcome}
    lo, hi = wilson_interval(k, m)
    return {
        "episodes": m,
        "success_rate": k / m,
        "success_ci95": [lo, hi],
        "final_distance_m": {"mean": _stat(final, "mean"), "p95": _stat(final, "p95")},
        "time_to_reach_s": {
            "mean": _stat(length[success].double() * dt, "mean"),
            "median": _stat(length[success].double() * dt, "median"),
        },
        "min_mu": {"mean": _stat(min_mu, "mean"), "worst": _stat(min_mu, "min")},
        "max_kappa": {"mean": _stat(max_kappa, "mean"), "worst": _stat(max_kappa, "max")},
        "emergency_stops": outcomes["emergency_stop"],
        "algorithm5_stop_episodes": int(alg5_stop.sum()),
        "outcomes": outcomes,
        "fuzzy_class_share": share,
        "path_length_m": {"mean": _stat(path, "mean")},
        "jerk_rms_rad_s3": {"mean": _stat(jerk, "mean")},
    }


def _jerk_rms(rollout: Rollout) -> Tensor:
    """Per-episode RMS joint jerk (rad/s^3), finite differences of the measured velocities (NaN if < 3)."""
    dt = rollout.dt
    qd = rollout.qd.double()
    jerk = (qd[:, 2:] - 2 * qd[:, 1:-1] + qd[:, :-2]) / (dt * dt)  # (M, T - 1, 6)
    index = torch.arange(jerk.shape[1]).unsqueeze(0)
    ok = (index + 2 <= rollout.length.unsqueeze(1)).unsqueeze(-1)
    count = ok.sum((1, 2)) * 1.0
    total = (jerk.square() * ok).sum((1, 2))
    return torch.where(count > 0, torch.sqrt(total / count.clamp_min(1.0)), math.nan)
