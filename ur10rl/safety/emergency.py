"""Algorithm 5 (the paper's emergency response decision tree), batched and TorchScript-ready.

    mu < mu_stop or kappa > kappa_stop                  -> EMERGENCY_STOP
    mu < mu_critical or kappa > kappa_critical:
        max |qd| > qd_stop                              -> EMERGENCY_STOP
        else                                            -> CRITICAL_WARNING (velocity x scale_critical)
    mu < mu_warning or kappa > kappa_warning            -> WARNING (velocity x scale_warning, 20 Hz)
    else                                                -> NORMAL

Inequalities are strict, as written. A non-finite input is an EMERGENCY_STOP (a NaN compares false
everywhere, so Algorithm 5 read literally would call it NORMAL). The thresholds come from
``conf/safety/default.yaml``; ``EmergencyThresholds`` carries them into scripted code.

No ``from __future__ import annotations`` here: TorchScript cannot resolve the NamedTuple types from
postponed (string) annotations.
"""

from enum import IntEnum
from typing import NamedTuple

import torch
from torch import Tensor

__all__ = ["EmergencyResult", "EmergencyThresholds", "Response", "emergency_response"]


class Response(IntEnum):
    """Algorithm 5's outcomes, ordered by severity (a larger value is more severe)."""

    NORMAL = 0
    WARNING = 1
    CRITICAL_WARNING = 2
    EMERGENCY_STOP = 3


class EmergencyThresholds(NamedTuple):
    """Algorithm 5's numbers (``safety.emergency`` in ``conf/safety/default.yaml``); qd_stop in rad/s."""

    mu_stop: float
    kappa_stop: float
    mu_critical: float
    kappa_critical: float
    qd_stop: float
    mu_warning: float
    kappa_warning: float
    scale_critical: float
    scale_warning: float
    rate_normal_hz: float
    rate_warning_hz: float
    rate_critical_hz: float
    rate_stop_hz: float

    @staticmethod
    def from_config(cfg) -> "EmergencyThresholds":
        """From an ``EmergencyConfig``, a mapping or an OmegaConf node."""
        from ur10rl.safety.config import EmergencyConfig, as_config

        c = as_config(cfg, EmergencyConfig)
        return EmergencyThresholds(**{name: float(getattr(c, name)) for name in EmergencyThresholds._fields})

    @staticmethod
    def default() -> "EmergencyThresholds":
        """The numbers of ``conf/safety/default.yaml``."""
        from ur10rl.safety.config import load_safety_config

        return EmergencyThresholds.from_config(load_safety_config().emergency)


class EmergencyResult(NamedTuple):
    """Algorithm 5's decision, each (*B,): ``response`` int64 ``Response`` values, ``scale`` the factor on
    the commanded velocity (0 for a stop), ``rate_hz`` the monitoring rate."""

    response: Tensor
    scale: Tensor
    rate_hz: Tensor


@torch.jit.unused
def _default_thresholds() -> EmergencyThresholds:
    return EmergencyThresholds.default()


def emergency_response(
    manipulability: Tensor,
    condition_number: Tensor,
    joint_velocities: Tensor,
    thresholds: EmergencyThresholds | None = None,
) -> EmergencyResult:
    """Algorithm 5 on a batch.

    Args:
        manipulability: (*B,) mu = |det J| (unscaled Jacobian at tool0).
        condition_number: (*B,) kappa.
        joint_velocities: (*B, n) joint velocities in rad/s, or (*B,) already max |qd|.
        thresholds: Algorithm 5's numbers; None loads ``conf/safety/default.yaml`` (eager mode only:
            scripted callers pass them, as ``SafetyFilter`` does).

    Returns:
        ``EmergencyResult`` (response, scale, rate_hz), each (*B,).
    """
    if thresholds is None:
        thresholds = _default_thresholds()
    th = thresholds
    if joint_velocities.dim() == manipulability.dim() + 1:
        speed = joint_velocities.abs().amax(-1)
    else:
        speed = joint_velocities.abs()
    mu, kappa, speed = torch.broadcast_tensors(manipulability, condition_number, speed)
    # |x| < inf is False for NaN and +-inf; amax propagates a NaN joint velocity into speed
    inf = float("inf")
    finite = (mu.abs() < inf) & (kappa.abs() < inf) & (speed < inf)
    stop = (mu < th.mu_stop) | (kappa > th.kappa_stop) | ~finite
    critical = (mu < th.mu_critical) | (kappa > th.kappa_critical)
    warning = (mu < th.mu_warning) | (kappa > th.kappa_warning)
    fast = speed > th.qd_stop
    response = torch.where(
        warning,
        torch.full_like(mu, Response.WARNING.value, dtype=torch.long),
        torch.full_like(mu, Response.NORMAL.value, dtype=torch.long),
    )
    response = torch.where(critical, torch.full_like(response, Response.CRITICAL_WARNING.value), response)
    response = torch.where(
        stop | (critical & fast), torch.full_like(response, Response.EMERGENCY_STOP.value), response
    )
    dtype = mu.dtype if mu.is_floating_point() else torch.float32
    return EmergencyResult(
        response,
        _by_level(response, [1.0, th.scale_warning, th.scale_critical, 0.0], dtype),
        _by_level(
            response, [th.rate_normal_hz, th.rate_warning_hz, th.rate_critical_hz, th.rate_stop_hz], dtype
        ),
    )


def _by_level(response: Tensor, values: list[float], dtype: torch.dtype) -> Tensor:
    """values[response] in ``dtype``, each value exact (TorchScript's torch.tensor(list, dtype) goes
    through float32: 0.1 would come back as 0.10000000149)."""
    out = torch.full(response.shape, values[0], dtype=dtype, device=response.device)
    for level in range(1, len(values)):
        out = torch.where(response == level, torch.full_like(out, values[level]), out)
    return out
