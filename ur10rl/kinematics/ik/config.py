"""Settings and outcome codes of the singularity-aware IK (``conf/ik/default.yaml``)."""

from __future__ import annotations

import copy
import functools
from dataclasses import dataclass, fields, replace
from enum import Enum, IntEnum
from pathlib import Path

import yaml

from ur10rl.paths import conf_dir

__all__ = ["IKConfig", "IKReason", "IKSeeding", "ik_settings", "load_ik_config"]


class IKReason(IntEnum):
    """Per-target outcome codes in ``IKResult.reason`` (first that applies, in this order)."""

    OK = 0
    INVALID_INPUT = 1  # NaN or inf in the target, orientation or seed
    OFF_PLANE = 2  # plane="xz" and |y| > tolerance
    OUT_OF_REACH = 3  # no configuration reaches the position (beyond ~1.3 m, or too close to axis 1)
    IN_BASE_COLUMN = 4  # inside the base and shoulder housing, widened by the wrist radius
    NOT_CONVERGED = 5  # no guess reached the tolerance
    JOINT_LIMITS = 6  # solutions exist, none inside the joint limits
    BELOW_THRESHOLDS = 7  # solutions inside the limits, none passes mu / kappa / sigma_min


class IKSeeding(Enum):
    """Where the solver's starting points come from."""

    guesses = "guesses"  # the fixed postures of ``IKConfig.guesses_deg`` (Algorithm 1)
    analytic = "analytic"  # the best closed-form solutions (pose: all 8; position: sampled self-motion)


@dataclass
class IKConfig:
    """Algorithm 1 settings; the values and their sources are in ``conf/ik/default.yaml``.

    Attributes:
        mu_th, kappa_th, sigma_th: acceptance thresholds on the unscaled tool0 Jacobian (m, rad).
        seeding: ``guesses`` or ``analytic``.
        guesses_deg: rows [q1 - atan2(y, x), q2, q3, q4, q5, q6] in degrees, the initial postures.
        num_guesses: starts per target: the first rows of ``guesses_deg`` or the best closed-form ones.
        analytic_samples: (q5, phi) samples of a position target's self-motion (x 4 branches) to seed from.
        iterations: Levenberg-Marquardt iterations.
        refine_iterations: null-space manipulability steps (position targets only).
        polish_iterations: plain Levenberg-Marquardt steps after the refinement.
        damping: the constant part of the damping lambda (m^2).
        refine_gain: step along the gradient of log mu (rad per unit of d log mu / dq).
        max_step: largest joint change per iteration (rad).
        tolerance: accepted position error (m); also the plane tolerance on |y| in XZ mode.
        rot_tolerance: accepted orientation error for pose targets (rad).
    """

    mu_th: float
    kappa_th: float
    sigma_th: float
    seeding: IKSeeding
    guesses_deg: list[list[float]]
    num_guesses: int
    analytic_samples: int
    iterations: int
    refine_iterations: int
    polish_iterations: int
    damping: float
    refine_gain: float
    max_step: float
    tolerance: float
    rot_tolerance: float

    def validated(self) -> IKConfig:
        """This config with ``seeding`` as an enum, or ValueError naming the first bad field."""
        cfg = replace(self, seeding=IKSeeding(getattr(self.seeding, "value", self.seeding)))
        for name in ("num_guesses", "analytic_samples", "iterations"):
            if int(getattr(cfg, name)) < 1:
                raise ValueError(f"ik.{name} must be >= 1, got {getattr(cfg, name)}")
        for name in ("refine_iterations", "polish_iterations"):
            if int(getattr(cfg, name)) < 0:
                raise ValueError(f"ik.{name} must be >= 0, got {getattr(cfg, name)}")
        for name in ("damping", "max_step", "tolerance", "rot_tolerance", "kappa_th"):
            if not float(getattr(cfg, name)) > 0:
                raise ValueError(f"ik.{name} must be > 0, got {getattr(cfg, name)}")
        if not (cfg.mu_th >= 0 and cfg.sigma_th >= 0 and cfg.refine_gain >= 0):
            raise ValueError("ik.mu_th, ik.sigma_th and ik.refine_gain must be >= 0")
        few = cfg.seeding is IKSeeding.guesses and cfg.num_guesses > len(cfg.guesses_deg)
        if few or any(len(g) != 6 for g in cfg.guesses_deg):
            raise ValueError(f"ik.guesses_deg must be rows of 6 angles, >= ik.num_guesses={cfg.num_guesses}")
        return cfg


@functools.lru_cache(maxsize=8)
def _read_yaml(path: str, mtime_ns: int) -> dict[str, object]:
    with open(path) as f:
        return yaml.safe_load(f) or {}


def load_ik_config(path: str | Path | None = None, **overrides: object) -> IKConfig:
    """Read ``conf/ik/default.yaml`` (or ``path``) into a validated IKConfig, with keyword overrides."""
    path = Path(path or conf_dir() / "ik" / "default.yaml")
    raw = copy.deepcopy(_read_yaml(str(path), path.stat().st_mtime_ns))  # parsed once per file version
    raw.pop("defaults", None)
    return _settings(raw | overrides)


def ik_settings(config: IKConfig | None = None, **overrides: object) -> IKConfig:
    """``config`` (default: ``conf/ik/default.yaml``) with keyword overrides of its fields, validated."""
    return load_ik_config(**overrides) if config is None else _settings(vars(config) | overrides)


def _settings(values: dict[str, object]) -> IKConfig:
    known = {f.name for f in fields(IKConfig)}
    if set(values) != known:
        unknown, missing = sorted(set(values) - known), sorted(known - set(values))
        raise ValueError(f"IK settings: unknown {unknown}, missing {missing}; expected {sorted(known)}")
    return IKConfig(**values).validated()
