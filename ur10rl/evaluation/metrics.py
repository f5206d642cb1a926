"""From a ``Rollout`` to per-step quantities (TCP, metrics, fuzzy class) and the table's numbers.

Everything is recomputed from the recorded joint states with the kinematics and the fuzzy layer (float64,
hard mode: Algorithm 2 as written), so every backend is judged the same way. The one exception is the TCP:
a robot backend reports its own (``Rollout.tcp``, from ``actual_TCP_pose``), and distances use it.

Safety figures come from the states the arm went through, never from what a filter predicted: Algorithm 5
on every recorded (q, qd), the least mu over every controller cycle (``Rollout.mu_min``, where the backend
recorded it), how close a joint came to its limit, capsule contacts on the recorded states. An episode
that timed out with a joint within ``PIN_BAND_RAD`` of its limit counts as ``LIMIT_PINNED``, a failure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from ur10rl.evaluation.rollout import Outcome, Rollout
from ur10rl.safety import CLASSES, Response

__all__ = ["PIN_BAND_RAD", "Derived", "derive", "judge_executed", "summarize", "wilson_interval"]

Z95 = 1.959963984540054  # two-sided 95% quantile of the standard normal
#: A joint this close to its position limit (rad, 2.9 deg) at a timeout is pinned there: on a real
#: controller an arm pressing on a limit ends in a protective stop. The filter keeps 0.02 rad.
PIN_BAND_RAD = 0.05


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
    response: Tensor  # (M, T + 1) int64, Algorithm 5 on the recorded (q, qd)
    clearance: (
        Tensor  # (M, T + 1) m, capsule clearance (self-collision, mounting surface); +inf without a model
    )
    limit_gap: Tensor  # (M, T + 1) rad, the least distance of a joint to its position limit


@torch.no_grad()
def derive(rollout: Rollout, kin, fuzzy, capsules=None, thresholds=None) -> Derived:
    """TCP, distance, mu, kappa, sigma_min, the fuzzy class, Algorithm 5, capsule clearance and the
    limit gap at every recorded state (the TCP is the robot's own reading when the rollout has one,
    else the kinematics' tool0). ``capsules``: a ``CapsuleCollision`` (None: no clearance)."""
    from ur10rl.safety import emergency_response

    m, t1 = rollout.q.shape[:2]
    q = rollout.q.double().reshape(-1, 6)
    state = kin.evaluate(q)
    tcp = state.pose[..., :3, 3].reshape(m, t1, 3) if rollout.tcp is None else rollout.tcp.double()
    metrics = [x.reshape(m, t1) for x in state.metrics]
    speed = rollout.qd.double().abs().mean(-1).reshape(-1)
    label = fuzzy(state.metrics.manipulability, state.metrics.condition_number, speed, True).label
    distance = torch.linalg.vector_norm(rollout.targets.double().unsqueeze(1) - tcp, dim=-1)
    valid = torch.arange(t1).unsqueeze(0) <= rollout.length.unsqueeze(1)
    qd = rollout.qd.double().reshape(-1, 6)
    alg5 = emergency_response(state.metrics.manipulability, state.metrics.condition_number, qd, thresholds)
    clearance = (
        torch.full((m, t1), math.inf, dtype=torch.float64)
        if capsules is None
        else capsules.clearance(q).reshape(m, t1)
    )
    gap = torch.minimum(q - kin.q_min.double().cpu(), kin.q_max.double().cpu() - q).amin(-1).reshape(m, t1)
    return Derived(
        tcp, distance, *metrics, label.reshape(m, t1), valid, alg5.response.reshape(m, t1), clearance, gap
    )


def judge_executed(rollout: Rollout, d: Derived, contacts: bool = False) -> Tensor:
    """Outcomes (M,) int64 after what the arm did: a timeout with a joint pinned at its limit is
    ``LIMIT_PINNED``; with ``contacts`` (a backend that does not check collisions itself, a robot) an
    episode whose recorded states touch (capsule clearance < 0) and that no stop ended is ``COLLISION``."""
    m = rollout.q.shape[0]
    rows = torch.arange(m)
    outcome = rollout.outcome.clone()
    pinned = (outcome == int(Outcome.TIMEOUT)) & (d.limit_gap[rows, rollout.length] < PIN_BAND_RAD)
    outcome = torch.where(pinned, int(Outcome.LIMIT_PINNED), outcome)
    if contacts:
        touched = ((d.clearance < 0.0) & d.valid).any(1)
        open_ended = (outcome == int(Outcome.SUCCESS)) | (outcome == int(Outcome.TIMEOUT))
        open_ended |= outcome == int(Outcome.LIMIT_PINNED)
        outcome = torch.where(touched & open_ended, int(Outcome.COLLISION), outcome)
    return outcome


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
    alg5_stop = (d.valid & (d.response == int(Response.EMERGENCY_STOP))).any(1)
    if rollout.executed_stop is not None:  # Algorithm 5 judged every controller cycle by the backend
        alg5_stop |= (acting & rollout.executed_stop).any(1)
    visited = min_mu
    if rollout.mu_min is not None:  # the least mu over every controller cycle, not only the recorded states
        visited = torch.minimum(min_mu, torch.where(acting, rollout.mu_min.double(), inf).amin(1))
    level_time = {
        r.name.lower(): _stat(((d.response == int(r)) & d.valid).sum(1).double() * dt, "mean")
        for r in (Response.WARNING, Response.CRITICAL_WARNING, Response.EMERGENCY_STOP)
    }
    gap = torch.where(d.valid, d.limit_gap, inf).amin(1)
    if rollout.limit_gap is not None:
        gap = torch.minimum(gap, torch.where(acting, rollout.limit_gap.double(), inf).amin(1))
    contact = ((d.clearance < 0.0) & d.valid).any(1)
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
        "min_mu_visited": {"mean": _stat(visited, "mean"), "worst": _stat(visited, "min")},
        "time_in_alg5_level_s": level_time,  # mean per episode, recorded states (one per step)
        "min_limit_gap_rad": {"mean": _stat(gap, "mean"), "worst": _stat(gap, "min")},
        "capsule_contact_episodes": int(contact.sum()),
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
