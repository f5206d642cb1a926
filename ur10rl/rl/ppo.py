"""PPO on TorchRL for the reach task: collector, GAE, clipped loss, KL-adaptive learning rate.

The update is visible top to bottom in ``PPOTrainer.update``. Library pieces: ``Collector``, ``GAE``,
``ClipPPOLoss``, ``ProbabilisticActor``/``TanhNormal``, ``ValueOperator``. Written here: the
KL-adaptive learning rate, the divergence guard (a non-finite loss or gradient skips the update and
restores the last good state) and the curriculum bookkeeping.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.collectors import BaseCollector, Collector
from torchrl.envs.batched_envs import BatchedEnvBase
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from ur10rl.envs.observations import OBSERVATION_SIZE
from ur10rl.envs.rewards import REWARD_TERMS, info_key
from ur10rl.rl.curriculum import Curriculum
from ur10rl.rl.distributed import RayEnvs
from ur10rl.rl.models import make_actor_critic

__all__ = ["PPOConfig", "PPOTrainer"]

log = logging.getLogger(__name__)

# averaged over an update's steps: ClipPPOLoss's outputs, then the gradient norms
LOSS_KEYS = ("loss_objective", "loss_critic", "entropy", "kl_approx", "clip_fraction")
STAT_KEYS = (*LOSS_KEYS, "grad_norm", "grad_norm_actor", "grad_norm_critic")


@dataclass
class PPOConfig:
    """Hyper-parameters (``conf/algo/ppo.yaml``)."""

    frames_per_batch: int = 65536
    epochs: int = 4
    minibatches: int = 8
    lr: float = 5e-4
    lr_min: float = 1e-5
    lr_max: float = 2e-3
    target_kl: float = 0.02  # the learning rate shrinks above 2x, grows below 1/2x
    gamma: float = 0.99
    lmbda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coeff: float = 1e-3
    critic_coeff: float = 0.5
    max_grad_norm: float = 1.0
    hidden: list[int] = field(default_factory=lambda: [128, 128])
    init_std: float = 0.25


class PPOTrainer:
    """Owns the networks, optimizer, collector and curriculum; one ``iteration`` = collect + update."""

    def __init__(
        self, env, cfg: PPOConfig, curriculum: Curriculum, device: str | torch.device = "cpu"
    ) -> None:
        self.env, self.cfg, self.curriculum = env, cfg, curriculum
        self.device = torch.device(device)
        # the networks (the shared normalizer inside) live on the learner's device before the loss and
        # the optimizer take their parameters: GAE, the loss and the update all run there
        actor, critic, norm = make_actor_critic(OBSERVATION_SIZE, 6, list(cfg.hidden), cfg.init_std)
        self.actor, self.critic, self.norm = actor.to(self.device), critic.to(self.device), norm
        self.loss = ClipPPOLoss(
            self.actor, self.critic, clip_epsilon=cfg.clip_epsilon, entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff, normalize_advantage=True, loss_critic_type="l2",
        )  # fmt: skip
        # deactivate_vmap: the critic runs on the batch and on its next states in two plain calls, not
        # under functorch's vmap; the same advantages, ~20 % less GAE time on the CPU (docs/training.md)
        self.gae = GAE(
            gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=self.critic, average_gae=False,
            deactivate_vmap=True,
        )  # fmt: skip
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=cfg.lr, eps=1e-5)
        self.lr = cfg.lr
        self.frames = 0
        self.iteration = 0
        self.skipped_updates = 0
        self.collector: BaseCollector | None = None
        self._apply_curriculum()

    # --------------------------------------------------------------------------- collection
    def _apply_curriculum(self) -> None:
        if isinstance(self.env, BatchedEnvBase) and self.env.is_closed:  # workers start lazily
            self.env.start()
        self.env.set_curriculum_radius(self.curriculum.radius)

    def _collector(self) -> BaseCollector:
        """A TorchRL ``Collector`` on the env, or the one the env makes for the actor (``RayEnvs``:
        remote collectors, ``ur10rl.rl.distributed``)."""
        if self.collector is None:
            if isinstance(self.env, RayEnvs):  # not getattr: a ParallelEnv forwards it to its workers
                self.collector = self.env.make_collector(self.actor, self.cfg.frames_per_batch, self.device)
            else:
                self.collector = Collector(
                    self.env, self.actor, frames_per_batch=self.cfg.frames_per_batch, total_frames=-1,
                    device=self.device,
                )  # fmt: skip
        return self.collector

    def collect(self) -> TensorDictBase:
        batch = next(iter(self._collector()))
        self.frames += batch.numel()
        return batch

    # --------------------------------------------------------------------------- update
    def _state(self) -> dict[str, Any]:
        return {
            "loss": copy.deepcopy(self.loss.state_dict()),
            "optim": copy.deepcopy(self.optim.state_dict()),
        }

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """GAE, then ``epochs`` x ``minibatches`` clipped-PPO steps with gradient-norm clipping."""
        cfg = self.cfg
        good = self._state()
        with torch.no_grad():
            self.gae(batch)
        # only what the loss reads: indexing a minibatch copies every key, and "info" has ~30 of them
        k = self.loss.tensor_keys
        needed = [k.sample_log_prob, k.action, "observation", k.advantage, k.value_target, k.value]
        flat = batch.select(*needed, strict=False).reshape(-1)
        size = flat.shape[0] // cfg.minibatches
        steps: list[Tensor] = []  # STAT_KEYS per step, on the learner's device: read once, at the end
        for _ in range(cfg.epochs):
            perm = torch.randperm(flat.shape[0], device=flat.device)
            for i in range(cfg.minibatches):
                mb = flat[perm[i * size : (i + 1) * size]]
                out = self.loss(mb)
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optim.zero_grad(set_to_none=True)
                total.backward()
                # actor and critic clipped apart: the critic's larger gradient must not shrink the actor's
                actor_norm = torch.nn.utils.clip_grad_norm_(self.actor.parameters(), cfg.max_grad_norm)
                critic_norm = torch.nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.max_grad_norm)
                grad_norm = torch.hypot(actor_norm, critic_norm)
                # the guard, before the step: one read of the device per minibatch
                loss_ok, grad_ok = torch.stack([torch.isfinite(total), torch.isfinite(grad_norm)]).tolist()
                if not (loss_ok and grad_ok):
                    return self._diverged(good, "loss" if not loss_ok else "gradient")
                self.optim.step()
                losses = [out[key].detach() for key in LOSS_KEYS]
                steps.append(torch.stack([*losses, grad_norm, actor_norm, critic_norm]))
        stats = dict(zip(STAT_KEYS, torch.stack(steps).mean(0).tolist(), strict=True))
        self._adapt_lr(stats["kl_approx"])
        self.norm.update(batch["observation"])  # new statistics apply from the next collection on
        self._sync_collector()
        stats["lr"] = self.lr
        return stats

    def _sync_collector(self) -> None:
        """The collector acts with its own copy of the policy: push the new weights and statistics."""
        if self.collector is not None:
            self.collector.update_policy_weights_()

    def _adapt_lr(self, kl: float) -> None:
        if kl > 2.0 * self.cfg.target_kl:
            self.lr = max(self.cfg.lr_min, self.lr / 1.5)
        elif kl < 0.5 * self.cfg.target_kl:
            self.lr = min(self.cfg.lr_max, self.lr * 1.5)
        for group in self.optim.param_groups:
            group["lr"] = self.lr

    def _diverged(self, good: dict[str, Any], what: str) -> dict[str, float]:
        self.loss.load_state_dict(good["loss"])
        self.optim.load_state_dict(good["optim"])
        self._sync_collector()
        self.skipped_updates += 1
        log.warning(
            "non-finite %s: update skipped, last good state restored (%d so far)", what, self.skipped_updates
        )
        return {"diverged": 1.0, "lr": self.lr}

    # --------------------------------------------------------------------------- one iteration
    def iteration_step(self) -> dict[str, float]:
        t0 = time.perf_counter()
        batch = self.collect()
        t_collect = time.perf_counter() - t0
        stats = self.update(batch)
        stats.update(episode_stats(batch))
        # curriculum: finished episodes in the order they finished (time step, then env)
        done = batch["next", "done"].squeeze(-1)
        success = batch["next", "info", "success"]
        order = done.transpose(0, -1)
        advanced = self.curriculum.record(success.transpose(0, -1)[order], step=self.frames - batch.numel())
        if advanced:
            self._apply_curriculum()
        self.iteration += 1
        elapsed = max(time.perf_counter() - t0, 1e-9)
        stats.update(
            frames=float(self.frames),
            stage=float(self.curriculum.stage + 1),
            skipped_updates=float(self.skipped_updates),
            fps=batch.numel() / elapsed,
            collect_fps=batch.numel() / max(t_collect, 1e-9),
        )
        return stats

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optim": self.optim.state_dict(),
            "lr": self.lr,
            "frames": self.frames,
            "iteration": self.iteration,
            "skipped": self.skipped_updates,
            "curriculum": self.curriculum.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optim.load_state_dict(state["optim"])
        self.lr, self.frames, self.iteration = state["lr"], state["frames"], state["iteration"]
        self.skipped_updates = state["skipped"]
        self.curriculum.load_state_dict(state["curriculum"])
        self._adapt_lr(self.cfg.target_kl)  # re-applies self.lr to the optimizer
        self._apply_curriculum()


def episode_stats(batch: TensorDictBase) -> dict[str, float]:
    """Per-batch task metrics: success rate and stops among finished episodes, reward terms, metrics."""
    info = batch["next", "info"]
    done = batch["next", "done"].squeeze(-1)
    finished = max(int(done.sum()), 1)
    out = {
        "episodes": float(done.sum()),
        "success_rate": float((info["success"] & done).sum()) / finished,
        "emergency_stops": float(info["emergency_stop"].sum()),
        "protective_stops": float(info["protective_stop"].sum()),
        "collisions": float(info["collision"].sum()),
        "reward": float(batch["next", "reward"].mean()),
        "mu_min": float(info["manipulability"].min()),
        "mu_mean": float(info["manipulability"].mean()),
        "kappa_max": float(info["condition_number"].max()),
        "distance_final": float(info["distance"][done].mean()) if done.any() else math.nan,
        "episode_return": float(info["episode_return"][done].mean()) if done.any() else math.nan,
    }
    for name in REWARD_TERMS:
        out[f"reward_terms/{name}"] = float(info[info_key(name)].mean())
    classes = info["fuzzy_class"].reshape(-1)
    hist = torch.bincount(classes.clamp_min(0), minlength=6).float() / max(classes.numel(), 1)
    for i, share in enumerate(hist.tolist()[:6]):
        out[f"fuzzy_class/{i}"] = share
    return out
