"""Collection on Ray (``collector=ray``): TorchRL's ``RayCollector``, each remote collector a Ray actor
that owns its envs; the learner stays in the driver process.

``RayEnvs`` stands where the trainer otherwise holds its env: it builds the ``RayCollector`` for the
trainer's actor (``make_collector``), forwards the curriculum radius to every remote env
(``set_curriculum_radius``) and shuts the actors down (``close``; Ray too, if this process started
it). A kinematic batch of ``env.num_envs`` arms is split evenly over ``collector.workers`` actors (the
same arms as on one process: the same learning problem); with ``env=pybullet`` each actor owns one
PyBullet world of ``env.arms_per_world`` arms (``env.num_workers`` is the one-machine ParallelEnv's
count and is not used). Envs, policy copies and learner run on CPU (``env.device=cuda`` is refused:
the actors hold no GPU). A remote collector that dies ends the collection with ``CollectorLost``,
which names it; the trainer's last checkpoint is intact (``docs/scaling.md``).
"""

from __future__ import annotations

import functools
import importlib.util
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDictBase

from ur10rl.envs.config import EnvConfig, TaskConfig

__all__ = ["BACKENDS", "CollectorConfig", "CollectorLost", "RayEnvs", "arms_per_worker"]

BACKENDS = ("local", "ray")


@dataclass
class CollectorConfig:
    """``conf/collector/*.yaml``. ``local``: one TorchRL ``Collector`` in this process (the env's own
    workers, if any). ``ray``: ``workers`` remote collectors on a Ray cluster.

    Attributes:
        backend: "local" or "ray".
        workers: remote collectors (Ray actors).
        cpus_per_worker: the CPUs Ray reserves for each (and its torch threads).
        address: None: start a local Ray of ``num_cpus`` CPUs (None: all); "auto": attach to the
            cluster this node belongs to; "ray://host:10001" or "host:6379": that cluster.
        num_cpus: the local Ray's CPUs (only without ``address``).
    """

    backend: str = "local"
    workers: int = 2
    cpus_per_worker: float = 1.0
    address: str | None = None
    num_cpus: int | None = None

    def validate(self) -> CollectorConfig:
        bad = []
        if self.backend not in BACKENDS:
            bad.append(f"collector.backend {self.backend!r} not in {BACKENDS}")
        if self.workers < 1 or not self.cpus_per_worker > 0:
            bad.append(
                f"collector.workers ({self.workers}) and cpus_per_worker ({self.cpus_per_worker}) must be > 0"
            )
        if self.backend == "ray" and importlib.util.find_spec("ray") is None:
            bad.append("collector=ray needs Ray: pip install 'ur10rl[distributed]'")
        if bad:
            raise ValueError("; ".join(bad))
        return self


def arms_per_worker(cfg: CollectorConfig, env_cfg: EnvConfig, frames_per_batch: int | None = None) -> int:
    """The arms each remote collector owns; raises ValueError naming the setting that does not split:
    an env off the CPU, arms or frames that do not divide evenly into whole steps."""
    if env_cfg.device != "cpu":  # the actors hold no GPU, and the policy they get must not either
        raise ValueError(
            f"collector=ray runs its envs and policy copies on CPU; env.device={env_cfg.device!r} is not "
            "supported with it yet (use collector=local)"
        )
    w = cfg.workers
    if env_cfg.name == "kinematic" and env_cfg.num_envs % w:
        raise ValueError(f"env.num_envs {env_cfg.num_envs} must be a multiple of collector.workers {w}")
    arms = env_cfg.num_envs // w if env_cfg.name == "kinematic" else env_cfg.arms_per_world
    if frames_per_batch is not None and (frames_per_batch % w or (frames_per_batch // w) % arms):
        raise ValueError(
            f"algo.frames_per_batch {frames_per_batch} must split into {w} collectors x {arms} arms x "
            "whole steps"
        )
    return arms


class CollectorLost(RuntimeError):
    """A remote collector (Ray actor) died; the batch it owed was not collected."""


def _remote_env(env_cfg: EnvConfig, task_cfg: TaskConfig, robot: str, arms: int, seed: int, safety: Any,
                threads: int):  # fmt: skip
    """What one remote collector builds (in its actor): its share of the arms, its own seed."""
    from ur10rl.envs.factory import build_env

    torch.set_num_threads(threads)
    return build_env(env_cfg, task_cfg, robot, arms, seed, safety)


class RayEnvs:
    """The envs of ``workers`` remote collectors, as the trainer sees them (see the module docstring)."""

    def __init__(self, cfg: CollectorConfig, env_cfg: EnvConfig, task_cfg: TaskConfig, robot: str,
                 safety: Any = None) -> None:  # fmt: skip
        arms = arms_per_worker(cfg.validate(), env_cfg)
        self.cfg, self.env_cfg, self.arms = cfg, env_cfg, arms
        self.batch_size = torch.Size([arms * cfg.workers])
        threads = max(1, int(cfg.cpus_per_worker))
        build = functools.partial(_remote_env, env_cfg, task_cfg, robot, arms)
        self.makers = [
            functools.partial(build, seed=env_cfg.seed + 1000 * w, safety=safety, threads=threads)
            for w in range(cfg.workers)
        ]
        self.radius: float | None = None
        self.collector = None
        self._owns_ray = False

    def ray_init(self) -> dict[str, Any]:
        """``ray.init``'s arguments: attach to ``address``, or a local Ray (no dashboard)."""
        if self.cfg.address is not None:
            return {"address": self.cfg.address, "log_to_driver": False}
        return {"num_cpus": self.cfg.num_cpus, "include_dashboard": False, "log_to_driver": False}

    def make_collector(self, policy, frames_per_batch: int, device: str | torch.device = "cpu"):
        """The ``RayCollector`` for ``policy``: one batch of ``frames_per_batch`` frames per ``next``, as
        (arms, time) like the local collector's, on ``device`` (the learner's)."""
        arms_per_worker(self.cfg, self.env_cfg, frames_per_batch)
        self._start_ray()
        flatten = functools.partial(_flatten, device=torch.device(device))
        self.collector = _ray_collector_class()(
            self.makers, policy, frames_per_batch=frames_per_batch, total_frames=2**62, sync=True,
            remote_configs={"num_cpus": self.cfg.cpus_per_worker},  # Ray is up: _start_ray
            collector_kwargs={"device": "cpu"}, postproc=flatten,
        )  # fmt: skip
        self.collector.update_policy_weights_(policy)  # the actors start from the learner's weights
        if self.radius is not None:
            self.set_curriculum_radius(self.radius)
        return self.collector

    def _start_ray(self) -> None:
        """Start or attach to Ray (``ray_init``) unless this process already did, and check that the
        cluster has the CPUs the workers ask for: Ray would keep an actor it cannot place pending,
        and the first batch would never come."""
        import ray

        if not ray.is_initialized():
            ray.init(**self.ray_init())
            self._owns_ray = True
        need = self.cfg.workers * self.cfg.cpus_per_worker
        have = float(ray.cluster_resources().get("CPU", 0.0))
        if need > have:
            self.close()
            raise ValueError(
                f"collector.workers {self.cfg.workers} x cpus_per_worker {self.cfg.cpus_per_worker} = "
                f"{need:g} CPUs, but the Ray cluster has {have:g}: lower either, or add nodes"
            )

    def set_curriculum_radius(self, radius: float | None) -> None:
        """Every remote env's targets from its next resets on (``ReachEnvBase.set_curriculum_radius``)."""
        self.radius = radius
        if self.collector is not None:
            self.collector.map_fn("env.set_curriculum_radius", [(radius,)] * self.cfg.workers)

    def close(self) -> None:
        """Stop the actors (and Ray, if this process started it for them)."""
        if self.collector is not None:
            collector, self.collector = self.collector, None
            collector.shutdown()
        if self._owns_ray:
            import ray

            ray.shutdown()
            self._owns_ray = False


def _flatten(batch: TensorDictBase, device: torch.device) -> TensorDictBase:
    """(workers, arms, time) -> (workers * arms, time) on the learner's device."""
    return batch.reshape(-1, batch.shape[-1]).to(device)


def _ray_collector_class():
    """``RayCollector`` with a lost actor raised as ``CollectorLost`` (built on first use: ray is an
    extra, imported only with ``collector=ray``)."""
    from ray.exceptions import RayActorError
    from torchrl.collectors.distributed import RayCollector

    class RayCollection(RayCollector):
        """``RayCollector`` whose lost actor is a ``CollectorLost`` naming it."""

        def iterator(self):
            try:
                yield from super().iterator()
            except RayActorError as err:
                ids = [c._actor_id.hex() for c in self.remote_collectors]
                which = ids.index(err.actor_id) if getattr(err, "actor_id", None) in ids else None
                name = "a remote collector" if which is None else f"remote collector {which}"
                raise CollectorLost(
                    f"{name} of {len(ids)} died: {type(err).__name__}: {str(err).splitlines()[0]}"
                ) from err

    return RayCollection
