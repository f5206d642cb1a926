"""Algorithm 5 (the paper's emergency response decision tree), batched and TorchScript-ready.

    mu < mu_stop or kappa > kappa_stop                  -> EMERGENCY_STOP
    mu < mu_critical or kappa > kappa_critical:
        max |qd| > qd_stop                              -> EMERGENCY_STOP
        else                                            -> CRITICAL_WARNING (velocity x scale_critical)
    mu < mu_warning or kappa > kappa_warning            -> WARNING (velocity x scale_warning, 20 Hz)
    else                                                -> NORMAL

Inequalities are strict, as written. A non-finite input is an EMERGENCY_STOP (a NaN compares false
everywhere, so Algorithm 5 read literally would call it NORMAL). The thresholds come from
``conf/safety/default.yaml``; ``EmergencyThresholds`` carries them into scripted code. Their names
are defined once, by ``EmergencyConfig`` (the schema of that file's ``emergency`` section):
``EmergencyThresholds`` is a NamedTuple of the same fields, as floats, built from it.

No ``from __future__ import annotations`` here: TorchScript cannot resolve the NamedTuple types from
postponed (string) annotations.
"""

from dataclasses import fields
from enum import IntEnum
from typing import NamedTuple, get_type_hints

import torch
from torch import Tensor

from ur10rl.safety.config import EmergencyConfig, as_config, load_safety_config

__all__ = ["EmergencyResult", "EmergencyThresholds", "Response", "emergency_response"]


class Response(IntEnum):
    """Algorithm 5's outcomes, ordered by severity (a larger value is more severe)."""

    NORMAL = 0
    WARNING = 1
    CRITICAL_WARNING = 2
    EMERGENCY_STOP = 3


def _threshold_fields() -> list[tuple[str, type]]:
    """``EmergencyConfig``'s fields, in order: TorchScript reads each NamedTuple field's type."""
    hints = get_type_hints(EmergencyConfig)
    out = [(f.name, hints[f.name]) for f in fields(EmergencyConfig)]
    odd = [name for name, kind in out if kind is not float]
    if odd:
        raise TypeError(f"EmergencyConfig fields {odd} are not float: EmergencyThresholds holds floats")
    return out


# A NamedTuple, not the dataclass, because scripted code (emergency_response, SafetyFilter) takes it.
EmergencyThresholds = NamedTuple("EmergencyThresholds", _threshold_fields())
EmergencyThresholds.__doc__ = """Algorithm 5's numbers for scripted code: ``EmergencyConfig``'s fields
(``safety.emergency`` in ``conf/safety/default.yaml``) as floats; qd_stop in rad/s."""


def _from_config(cfg) -> EmergencyThresholds:
    """From an ``EmergencyConfig``, a mapping or an OmegaConf node (validated)."""
    c = as_config(cfg, EmergencyConfig)
    return EmergencyThresholds(*(float(getattr(c, name)) for name in EmergencyThresholds._fields))


def _default() -> EmergencyThresholds:
    """The numbers of ``conf/safety/default.yaml``."""
    return _from_config(load_safety_config().emergency)


EmergencyThresholds.from_config = staticmethod(_from_config)
EmergencyThresholds.default = staticmethod(_default)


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
