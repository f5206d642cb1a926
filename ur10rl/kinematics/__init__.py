"""Batched differentiable UR kinematics: FK, geometric Jacobian and singularity metrics.

from ur10rl.kinematics import load_kinematics
kin = load_kinematics("ur10", dtype=torch.float64)
T = kin.forward(q)      # (*B, 4, 4) tool0 in the controller Base frame
J = kin.jacobian(q)     # (*B, 6, 6) rows [v; omega]
m = kin.metrics(q)      # .manipulability, .condition_number, .sigma_min
hit = CapsuleCollision(kin.model).collides(q)  # (*B,) self-collision or the mounting surface
"""

from __future__ import annotations

from ur10rl.kinematics.chain import Kinematics, KinematicState, load_kinematics
from ur10rl.kinematics.collision import CapsuleCollision
from ur10rl.kinematics.metrics import KAPPA_MAX, Metrics, singularity_metrics
from ur10rl.kinematics.model import ROBOT_NAMES, RobotModel, load_robot_model

__all__ = [
    "KAPPA_MAX",
    "ROBOT_NAMES",
    "CapsuleCollision",
    "KinematicState",
    "Kinematics",
    "Metrics",
    "RobotModel",
    "load_kinematics",
    "load_robot_model",
    "singularity_metrics",
]

# Singularity-aware IK (Algorithm 1): imported last, it builds on the names above.
from ur10rl.kinematics.ik import IKConfig, IKReason, IKResult, load_ik_config, solve_ik

__all__ += ["IKConfig", "IKReason", "IKResult", "load_ik_config", "solve_ik"]
