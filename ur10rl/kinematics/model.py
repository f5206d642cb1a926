"""The robot model: DH parameters, limits and poses read from ``conf/robot/<name>.yaml``.

Every number here comes from that file (which cites its sources); nothing is repeated in code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ur10rl.motion import CommandFollowing
from ur10rl.paths import asset_path, conf_dir

__all__ = ["ROBOT_NAMES", "RobotModel", "load_robot_model"]

ROBOT_NAMES = ("ur10", "ur10e")
NUM_JOINTS = 6


def _vec(raw: dict[str, Any], key: str, where: str, n: int = NUM_JOINTS) -> tuple[float, ...]:
    if key not in raw:
        raise ValueError(f"{where}: missing '{key}'")
    value = raw[key]
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ValueError(f"{where}.{key}: expected a list of {n} numbers, got {value!r}")
    out = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{where}.{key}: non-finite value in {value!r}")
    return out


@dataclass(frozen=True)
class RobotModel:
    """A UR arm described by standard DH parameters (m, rad), its joint limits and how its controller
    follows a speedJ command (``motion``).

    Frames: the DH base frame is the UR controller Base frame (RTDE ``actual_TCP_pose``).
    """

    name: str
    controller: str
    urdf: Path
    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    joints: tuple[str, ...]
    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    qd_max: tuple[float, ...]
    qdd_max: tuple[float, ...]
    effort: tuple[float, ...]
    motion: CommandFollowing
    inertial: dict[str, dict[str, Any]] = field(repr=False)
    geometry: dict[str, float] = field(repr=False)
    poses: dict[str, tuple[float, ...]] = field(repr=False)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str = "robot") -> RobotModel:
        """Validate and build a model from a parsed ``conf/robot/*.yaml``."""
        for key in ("name", "urdf", "dh", "limits", "joints", "motion"):
            if key not in raw:
                raise ValueError(f"{where}: missing '{key}'")
        dh, lim = raw["dh"], raw["limits"]
        model = cls(
            name=str(raw["name"]),
            controller=str(raw.get("controller", "cb3")),
            urdf=asset_path(raw["urdf"]),
            d=_vec(dh, "d", f"{where}.dh"),
            a=_vec(dh, "a", f"{where}.dh"),
            alpha=_vec(dh, "alpha", f"{where}.dh"),
            joints=tuple(str(j) for j in raw["joints"]),
            q_min=_vec(lim, "q_min", f"{where}.limits"),
            q_max=_vec(lim, "q_max", f"{where}.limits"),
            qd_max=_vec(lim, "qd_max", f"{where}.limits"),
            qdd_max=_vec(lim, "qdd_max", f"{where}.limits"),
            effort=_vec(lim, "effort", f"{where}.limits"),
            motion=CommandFollowing.from_dict(raw["motion"], f"{where}.motion"),
            inertial=dict(raw.get("inertial", {})),
            geometry={k: float(v) for k, v in raw.get("geometry", {}).items()},
            poses={k: _vec(raw.get("poses", {}), k, f"{where}.poses") for k in raw.get("poses", {})},
        )
        if len(model.joints) != NUM_JOINTS:
            raise ValueError(f"{where}.joints: expected {NUM_JOINTS} names, got {model.joints}")
        for i, (lo, hi) in enumerate(zip(model.q_min, model.q_max, strict=True)):
            if not lo < hi:
                raise ValueError(f"{where}.limits: joint {i + 1} has q_min {lo} >= q_max {hi}")
        for key in ("qd_max", "qdd_max", "effort"):
            if any(v <= 0 for v in getattr(model, key)):
                raise ValueError(f"{where}.limits.{key}: every value must be > 0")
        if model.controller not in ("cb3", "e-series"):
            raise ValueError(f"{where}.controller: expected 'cb3' or 'e-series', got {model.controller!r}")
        return model


def load_robot_model(name_or_path: str | Path) -> RobotModel:
    """Load ``conf/robot/<name>.yaml`` ("ur10", "ur10e") or a robot YAML at a given path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        if str(name_or_path) not in ROBOT_NAMES:
            raise ValueError(f"unknown robot {name_or_path!r}; expected one of {ROBOT_NAMES} or a .yaml path")
        path = conf_dir() / "robot" / f"{name_or_path}.yaml"
    with open(path) as f:
        raw = yaml.safe_load(f)
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: expected a mapping at the top level")
    return RobotModel.from_dict(raw, where=str(path))
