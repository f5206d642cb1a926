"""Is a target position fair from a start, and where to go instead: the check every runner makes first.

    near = check_targets(kin, q_start, target, thresholds, clearance=0.01)
    near.reach.ok, near.describe(0), near.point, near.distance

A target is *reachable* when some configuration of the start's singularity-free cell
(``ur10rl.kinematics.cells``) puts tool0 there within the joint limits, free of contact, and
Algorithm 5 at rest says NORMAL or WARNING there (mu >= mu_critical, kappa <= kappa_critical): a
motion to any other target passes det J = 0, where Algorithm 5 stops the arm. Where it is not, the
point offered instead is the nearest one whose goal configuration is NORMAL at rest (mu >=
mu_warning, kappa <= kappa_warning) and keeps ``clearance`` from contact: a point on the edge of
CRITICAL would be a goal the filter slows to a crawl near.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import Tensor

from ur10rl.kinematics.cells import Nearest, nearest_reachable, reachable
from ur10rl.safety.emergency import EmergencyThresholds

if TYPE_CHECKING:
    from ur10rl.kinematics.chain import Kinematics

__all__ = ["check_targets"]


def check_targets(
    kin: Kinematics, q_start: Tensor, target: Tensor, thresholds: EmergencyThresholds, clearance: float
) -> Nearest:
    """``reachable`` at Algorithm 5's critical thresholds; for the pairs it refuses, the nearest point
    (``cells.nearest_reachable``) NORMAL at rest with ``clearance`` m from contact.

    Args:
        kin: the arm (float64 recommended); q_start (B, 6) rad; target (B, 3) m, Base frame.
        thresholds: Algorithm 5's numbers; clearance: m (the filter's ``clearance``).

    Returns:
        ``Nearest``: ``reach`` the verdict on each target, ``point`` / ``distance`` / ``q`` the target
        where reachable, else the NORMAL point offered instead.
    """
    th = thresholds
    reach = reachable(kin, q_start, target, min_mu=th.mu_critical, max_kappa=th.kappa_critical)
    target = target.to(kin.dtype)
    point, distance, q = target.clone(), torch.zeros_like(target[:, 0]), reach.q.clone()
    no = (~reach.ok).nonzero().flatten()
    if no.numel():
        near = nearest_reachable(
            kin,
            q_start[no],
            target[no],
            min_mu=th.mu_warning,
            max_kappa=th.kappa_warning,
            clearance=clearance,
        )
        point[no], distance[no], q[no] = near.point, near.distance, near.q
    return Nearest(point, distance, q, reach, target)
