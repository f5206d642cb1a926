"""Schemas of ``conf/safety/default.yaml`` and the loader that validates it.

The numbers live in the YAML (which cites the paper); the dataclasses only fix names and types, so
no field has a default. ``as_config`` accepts a dataclass, a plain mapping or an OmegaConf node (the
``safety`` group of a composed Hydra config) and returns the validated dataclass.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from ur10rl.paths import asset_path, conf_dir
from ur10rl.safety.rules import CLASSES

__all__ = [
    "BarrierConfig",
    "BrakingConfig",
    "EmergencyConfig",
    "FilterConfig",
    "FuzzyConfig",
    "SafetyConfig",
    "as_config",
    "load_safety_config",
    "register_schema",
]

T = TypeVar("T")


@dataclass
class EmergencyConfig:
    """Algorithm 5's thresholds (strict inequalities), scales and monitoring rates.

    Units: manipulability as |det J| of the unscaled Jacobian, condition number dimensionless,
    ``qd_stop`` rad/s (on max |qd|), rates Hz. The one list of these names: scripted code takes them
    as ``ur10rl.safety.emergency.EmergencyThresholds``, a NamedTuple built from these fields (floats
    only), ``EmergencyThresholds.from_config(cfg)``.
    """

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

    def validate(self) -> EmergencyConfig:
        ok = (
            0.0 < self.mu_stop <= self.mu_critical <= self.mu_warning
            and 0.0 < self.kappa_warning <= self.kappa_critical <= self.kappa_stop
            and self.qd_stop > 0.0
            and 0.0 <= self.scale_critical <= self.scale_warning <= 1.0
            and min(self.rate_normal_hz, self.rate_warning_hz, self.rate_critical_hz, self.rate_stop_hz) > 0.0
        )
        if not ok:
            raise ValueError(
                "safety.emergency: need 0 < mu_stop <= mu_critical <= mu_warning, "
                "0 < kappa_warning <= kappa_critical <= kappa_stop, qd_stop > 0, "
                f"0 <= scale_critical <= scale_warning <= 1 and positive rates; got {self}"
            )
        return self


@dataclass
class BarrierConfig:
    """The singularity barrier: keep d(mu)/dt >= -rate * (mu - floor) while mu > floor."""

    enabled: bool
    rate: float
    floor: float


@dataclass
class BrakingConfig:
    """The braking-aware check (``SafetyFilter`` step 7): follow a command for a period, then brake.

    Units: rad (``limit_margin``), m (``clearance``); ``mu_margin`` and ``critical_margin`` are factors
    >= 1 on Algorithm 5's thresholds, ``speed_margin`` a factor in (0, 1] on qd_stop.
    """

    enabled: bool
    limit_margin: float
    mu_margin: float
    critical_margin: float
    speed_margin: float
    clearance: float
    collision: bool
    brake_samples: int
    scales: list[float]
    slide: bool

    def validate(self) -> BrakingConfig:
        bad = []
        if not 0.0 <= self.limit_margin < 0.5:
            bad.append(f"limit_margin {self.limit_margin} not in [0, 0.5) rad")
        if not (self.mu_margin >= 1.0 and self.critical_margin >= 1.0):
            bad.append(f"mu_margin {self.mu_margin} and critical_margin {self.critical_margin} must be >= 1")
        if not 0.0 < self.speed_margin <= 1.0:
            bad.append(f"speed_margin {self.speed_margin} not in (0, 1]")
        if not 0.0 <= self.clearance < 0.2:
            bad.append(f"clearance {self.clearance} not in [0, 0.2) m")
        if self.brake_samples < 1:
            bad.append(f"brake_samples {self.brake_samples} must be >= 1")
        s = list(self.scales)
        if not s or s != sorted(s, reverse=True) or s[0] != 1.0 or s[-1] != 0.0:
            bad.append(f"scales {s} must descend from 1.0 to 0.0")
        if bad:
            raise ValueError("safety.filter.braking: " + "; ".join(bad))
        return self


@dataclass
class FilterConfig:
    """The action safety filter: policy period (s), barrier, speed governor, fuzzy class -> scale and
    the braking-aware check."""

    dt: float
    barrier: BarrierConfig
    speed_governor: bool
    class_scale: dict[str, float] | None
    braking: BrakingConfig

    def validate(self) -> FilterConfig:
        if not self.dt > 0.0:
            raise ValueError(f"safety.filter.dt must be > 0 s, got {self.dt}")
        if not self.barrier.rate > 0.0:
            raise ValueError(f"safety.filter.barrier.rate must be > 0 1/s, got {self.barrier.rate}")
        self.braking.validate()
        if self.class_scale is not None:
            if set(self.class_scale) != set(CLASSES):
                raise ValueError(
                    f"safety.filter.class_scale must map exactly {list(CLASSES)}, got {self.class_scale}"
                )
            bad = {k: v for k, v in self.class_scale.items() if not 0.0 <= v <= 1.0}
            if bad:
                raise ValueError(f"safety.filter.class_scale: scales must lie in [0, 1], got {bad}")
        return self


@dataclass
class FuzzyConfig:
    """The rule file (relative to the project root, or absolute) and the soft-mode temperature."""

    rules: str
    temperature: float

    def rules_path(self) -> Path:
        return asset_path(self.rules)


@dataclass
class SafetyConfig:
    """Everything the safety layer reads: ``conf/safety/default.yaml``."""

    emergency: EmergencyConfig
    filter: FilterConfig
    fuzzy: FuzzyConfig

    def validate(self) -> SafetyConfig:
        self.emergency.validate()
        self.filter.validate()
        if not self.fuzzy.temperature > 0.0:
            raise ValueError(f"safety.fuzzy.temperature must be > 0, got {self.fuzzy.temperature}")
        return self


def as_config(cfg: Any, cls: type[T]) -> T:
    """Validate ``cfg`` (an instance of ``cls``, a mapping or an OmegaConf node) against ``cls``."""
    if isinstance(cfg, cls):
        return cfg
    from omegaconf import OmegaConf

    if not isinstance(cfg, Mapping) and not OmegaConf.is_config(cfg):
        raise TypeError(
            f"expected a {cls.__name__}, a mapping or an OmegaConf node, got {type(cfg).__name__}"
        )
    node = OmegaConf.merge(OmegaConf.structured(cls), cfg)
    out = OmegaConf.to_object(node)
    validate = getattr(out, "validate", None)
    return validate() if validate is not None else out


def load_safety_config(path: str | Path | None = None) -> SafetyConfig:
    """Load ``conf/safety/default.yaml`` (or another safety YAML), resolving its interpolations."""
    from omegaconf import OmegaConf

    path = Path(path) if path is not None else conf_dir() / "safety" / "default.yaml"
    return as_config(OmegaConf.load(path), SafetyConfig)


def register_schema(name: str = "safety_schema") -> None:
    """Store ``SafetyConfig`` in Hydra's ConfigStore (group ``safety``) for configs that extend it."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(group="safety", name=name, node=SafetyConfig)
