"""TorchRL reach envs: one task (``base.ReachEnv``), two simulators (kinematic, PyBullet).

Heavy pieces (PyBullet, Hydra) load only when an env that needs them is built.
"""

from __future__ import annotations

from ur10rl.envs.factory import ENV_NAMES, compose_env_config, make_env, make_env_from_config

__all__ = ["ENV_NAMES", "compose_env_config", "make_env", "make_env_from_config"]
