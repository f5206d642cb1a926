"""A tiny run directory for the export and eval tests: a checkpoint of a small, untrained, non-trivial actor.

The config is the training config composed as ``ur10rl-train`` does, with hidden sizes that differ from
the default (the export must read them from the checkpoint); the weights are perturbed so the policy
moves, and the observation normalizer has statistics from real observations.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ur10rl.paths import conf_dir

HIDDEN = [24, 16]


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small batches run faster on one thread, and the machine is shared (autouse in both conftests)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def make_tiny_run(run: Path, seed: int = 0, overrides: tuple[str, ...] = ()) -> Path:
    """Write ``run/checkpoint.pt`` in the trainer's layout (``overrides``: Hydra ones); returns ``run``."""
    from ur10rl.envs import make_env_from_config
    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.rl.checkpoint import save_checkpoint
    from ur10rl.rl.config import TrainConfig, register_schemas
    from ur10rl.rl.models import make_actor_critic

    register_schemas()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        hidden = f"algo.hidden=[{HIDDEN[0]},{HIDDEN[1]}]"
        raw = compose("train", overrides=[hidden, "env.num_envs=64", *overrides])
    cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig), raw))
    torch.manual_seed(seed)
    actor, critic, norm = make_actor_critic(OBSERVATION_SIZE, 6, list(cfg.algo.hidden), cfg.algo.init_std)
    env = make_env_from_config(cfg.env, cfg.task, cfg.robot["name"], getattr(cfg, "safety", None))
    try:
        norm.update(env.reset()["observation"])
    finally:
        env.close()
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.4 * torch.randn_like(p))
    state = {
        "trainer": {"actor": actor.state_dict(), "critic": critic.state_dict(), "frames": 0, "iteration": 0},
        "config": OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True),
    }
    run.mkdir(parents=True, exist_ok=True)
    save_checkpoint(run / "checkpoint.pt", state)
    return run
