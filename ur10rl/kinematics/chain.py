"""The kinematics API: ``load_kinematics(name)`` and the ``Kinematics`` object it returns.

Two engines compute the same quantities:

* ``"analytic"`` (default): the closed-form UR chain in ``analytic.py``: fast, TorchScript-ready.
* ``"pk"``: pytorch-kinematics on the URDF: the generic engine (any URDF, e.g. with a tool), and
  the cross-check of the analytic one.

Frames and units: the UR controller Base frame, tool0, m, rad; Jacobian rows [v; omega].
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import torch
from torch import Tensor

from ur10rl.kinematics.analytic import URAnalytic
from ur10rl.kinematics.metrics import Metrics, singularity_metrics
from ur10rl.kinematics.model import RobotModel, load_robot_model

__all__ = ["KinematicState", "Kinematics", "load_kinematics"]

_ENGINES = ("analytic", "pk")


class KinematicState(NamedTuple):
    """Everything a step needs at configurations q: tool0 pose (*B, 4, 4), Jacobian (*B, 6, 6), metrics."""

    pose: Tensor
    jacobian: Tensor
    metrics: Metrics


class Kinematics:
    """Batched, differentiable kinematics of one UR arm, carrying its dtype and device.

    Attributes:
        model: the robot description (DH, limits, poses) from ``conf/robot``.
        q_min, q_max, qd_max, qdd_max: joint limits (6,) in rad, rad/s, rad/s^2, as tensors.
        module: the closed-form ``URAnalytic`` module (scriptable; export it with a policy).
    """

    def __init__(self, model: RobotModel, dtype: torch.dtype, device: torch.device | str, engine: str):
        if engine not in _ENGINES:
            raise ValueError(f"unknown kinematics engine {engine!r}; expected one of {_ENGINES}")
        if not dtype.is_floating_point:
            raise ValueError(f"kinematics needs a floating-point dtype, got {dtype}")
        self.model = model
        self.dtype = dtype
        self.device = torch.device(device)
        self.engine = engine
        self.module = URAnalytic(model.d, model.a, model.alpha).to(dtype=dtype, device=self.device)
        as_tensor = lambda v: torch.tensor(v, dtype=dtype, device=self.device)  # noqa: E731
        self.q_min, self.q_max = as_tensor(model.q_min), as_tensor(model.q_max)
        self.qd_max, self.qdd_max = as_tensor(model.qd_max), as_tensor(model.qdd_max)
        self._chain = None

    def __repr__(self) -> str:
        name, engine = self.model.name, self.engine
        return f"Kinematics({name!r}, dtype={self.dtype}, device={self.device}, engine={engine!r})"

    @property
    def chain(self):
        """The pytorch-kinematics serial chain from the URDF's ``base`` to ``tool0`` (built lazily)."""
        if self._chain is None:
            import pytorch_kinematics as pk

            chain = pk.build_serial_chain_from_urdf(Path(self.model.urdf).read_bytes(), "tool0", "base")
            self._chain = chain.to(dtype=self.dtype, device=self.device)
        return self._chain

    def _check(self, q: Tensor) -> Tensor:
        if not isinstance(q, Tensor):
            raise TypeError(f"q must be a torch.Tensor (*B, 6) in rad, got {type(q).__name__}")
        if q.shape[-1:] != (6,):
            raise ValueError(f"q must have shape (*B, 6) (rad), got {tuple(q.shape)}")
        return q.to(dtype=self.dtype, device=self.device)

    def forward(self, q: Tensor) -> Tensor:
        """Pose of tool0 in the Base frame, (*B, 4, 4); q (*B, 6) in rad."""
        q = self._check(q)
        if self.engine == "pk":
            flat = q.reshape(-1, 6)
            pose = self.chain.forward_kinematics(flat).get_matrix()
            return pose.reshape(*q.shape[:-1], 4, 4)
        return self.module.forward_kinematics(q)

    def position(self, q: Tensor) -> Tensor:
        """Position of tool0 in the Base frame, (*B, 3) m: ``forward(q)[..., :3, 3]`` for less work."""
        q = self._check(q)
        if self.engine == "pk":
            return self.forward(q)[..., :3, 3]
        return self.module.position(q)

    def jacobian(self, q: Tensor) -> Tensor:
        """Geometric Jacobian of tool0, (*B, 6, 6), rows [v (m/s); omega (rad/s)] in the Base frame."""
        q = self._check(q)
        if self.engine == "pk":
            return self.chain.jacobian(q.reshape(-1, 6)).reshape(*q.shape[:-1], 6, 6)
        return self.module.fk_jacobian(q)[1]

    def forward_and_jacobian(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Both at once (one pass of the chain)."""
        q = self._check(q)
        if self.engine == "pk":
            return self.forward(q), self.jacobian(q)
        return self.module.fk_jacobian(q)

    def evaluate(self, q: Tensor) -> KinematicState:
        """Pose, Jacobian and metrics at once (one pass of the chain): what an env step needs."""
        q = self._check(q)
        if self.engine == "pk":
            pose, jac = self.forward(q), self.jacobian(q)
            return KinematicState(pose, jac, singularity_metrics(jac))
        pose, jac, mu, kappa, smin = self.module.evaluate(q)
        return KinematicState(pose, jac, Metrics(mu, kappa, smin))

    def metrics(self, q: Tensor) -> Metrics:
        """Manipulability, condition number (capped at ``KAPPA_MAX``) and sigma_min at q, each (*B,)."""
        q = self._check(q)
        if self.engine == "pk":
            return singularity_metrics(self.jacobian(q))
        return Metrics(*self.module.metrics(q))


def load_kinematics(
    robot: str | Path | RobotModel = "ur10",
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
    engine: str = "analytic",
) -> Kinematics:
    """Kinematics of ``"ur10"``, ``"ur10e"``, a robot YAML path, or a ``RobotModel``."""
    model = robot if isinstance(robot, RobotModel) else load_robot_model(robot)
    return Kinematics(model, dtype, device, engine)
