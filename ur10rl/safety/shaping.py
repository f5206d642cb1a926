"""Reward-shaping terms of the paper's eq. (4) that come from the safety layer, as pure functions.

Each term is ``f(state, **params) -> Tensor (*B,)``, unweighted (the weights live in the task config)
and named ``<quantity>_<kernel>``:

* ``singularity_fuzzy_penalty``: P_singularity from the soft fuzzy safety score;
* ``joint_vel_l2``: P_velocity from the commanded joint velocity.
"""

from __future__ import annotations

from torch import Tensor

__all__ = ["joint_vel_l2", "singularity_fuzzy_penalty"]


def singularity_fuzzy_penalty(score: Tensor) -> Tensor:
    """P_singularity = 1 - score, in [0, 1]: 0 in optimal states, 1 at an emergency stop.

    Args:
        score: (*B,) fuzzy safety score, normally ``FuzzySafety(..., hard=False).score`` (smooth in
            the state, so its gradient is informative).
    """
    return 1.0 - score


def joint_vel_l2(qd: Tensor, qd_max: Tensor | None = None) -> Tensor:
    """P_velocity = mean over joints of (qd / qd_max)^2, (*B,).

    Args:
        qd: (*B, n) commanded joint velocities, rad/s.
        qd_max: (n,) joint speed limits in rad/s; the term is then in [0, 1] for commands within the
            limits. None: mean of qd^2 in rad^2/s^2.
    """
    x = qd if qd_max is None else qd / qd_max
    return (x * x).mean(-1)
