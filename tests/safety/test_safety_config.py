"""conf/safety/default.yaml: composes with Hydra, validates, and builds the configured layer."""

from __future__ import annotations

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from ur10rl.paths import conf_dir
from ur10rl.safety import CLASSES, FuzzySafety, SafetyFilter, load_safety_config
from ur10rl.safety.config import SafetyConfig, as_config, register_schema


@pytest.fixture()
def composed():
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        yield compose(overrides=["+safety=default", "+robot=ur10"])
    GlobalHydra.instance().clear()


def test_hydra_composes_and_builds_the_filter(composed):
    f = SafetyFilter.from_config(composed.safety, robot=composed.robot.name, dt=0.05)
    assert (
        f.dt == 0.05
        and f.thresholds.mu_stop == 0.005
        and f.barrier_rate == composed.safety.filter.barrier.rate
    )
    _, info = f(torch.zeros(2, 6), torch.zeros(2, 6), torch.zeros(2, 6))
    assert bool(info["emergency_stop"].all())  # q = 0 is singular (s3 = s5 = 0)
    fuzzy = FuzzySafety.from_config(composed.safety.fuzzy)
    assert len(fuzzy.rule_ids) == 45


def test_interpolations_resolve_in_both_loaders(composed):
    standalone = load_safety_config()
    via_hydra = as_config(composed.safety, SafetyConfig)
    assert standalone == via_hydra
    assert standalone.emergency.rate_stop_hz == standalone.emergency.rate_warning_hz


def test_braking_margins_are_checked():
    raw = OmegaConf.load(conf_dir() / "safety" / "default.yaml")
    for bad, match in (
        ({"mu_margin": 0.5}, "mu_margin"),
        ({"scales": [1.0, 0.5]}, "scales"),
        ({"speed_margin": 0.0}, "speed_margin"),
    ):
        with pytest.raises(ValueError, match=match):
            as_config(OmegaConf.merge(raw, {"filter": {"braking": bad}}), SafetyConfig)


def test_bad_values_are_rejected():
    raw = OmegaConf.load(conf_dir() / "safety" / "default.yaml")
    bad = OmegaConf.merge(raw, {"filter": {"class_scale": {c: 1.0 for c in CLASSES[:-1]}}})
    with pytest.raises(ValueError, match="class_scale must map exactly"):
        as_config(bad, SafetyConfig)
    bad = OmegaConf.merge(raw, {"emergency": {"mu_stop": 0.02}})
    with pytest.raises(ValueError, match="mu_stop <= mu_critical"):
        as_config(bad, SafetyConfig)
    with pytest.raises(Exception, match="kappa_stp"):
        as_config(OmegaConf.merge(raw, {"emergency": {"kappa_stp": 3.0}}), SafetyConfig)


def test_schema_registers_in_the_config_store():
    from hydra.core.config_store import ConfigStore

    register_schema()
    assert "safety_schema.yaml" in ConfigStore.instance().list("safety")
