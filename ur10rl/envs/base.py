"""The reach task as a TorchRL env template: one task, several simulators.

``ReachEnv`` owns everything the task defines (specs, sampling, the safety filter in front of the
robot, observations, reward terms, termination) and leaves two hooks to a simulator subclass:

* ``_sim_reset(idx, q)``: put arms ``idx`` at configurations ``q`` (at rest);
* ``_sim_step(qd_cmd)``: hold the joint-velocity command (rad/s) for one control period ``dt`` and
  return the new joint positions, velocities and a per-arm self-collision flag.

Batched: ``batch_size = [N]``; partial resets through ``"_reset"``; every state tensor is (N, ...).
Frames and units: controller Base frame, m, rad, s.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ur10rl.envs import rewards
from ur10rl.envs.collision import SelfCollisionChecker
from ur10rl.envs.config import ShapingDistance, TaskConfig
from ur10rl.envs.observations import OBSERVATION_SIZE, build_observation, limited_base_turn
from ur10rl.envs.sampling import ReachSampler
from ur10rl.kinematics import Kinematics, Metrics
from ur10rl.kinematics.cells import SingularityCells
from ur10rl.safety import FuzzySafety, Response, SafetyFilter, emergency_response, shaping

__all__ = ["ReachEnv"]


def _normal_at_rest(thresholds) -> Callable[[Metrics], Tensor]:
    """Metrics -> (N,) bool: Algorithm 5 answers NORMAL for the arm at rest."""

    def check(m: Metrics) -> Tensor:
        rest = torch.zeros_like(m.manipulability)
        result = emergency_response(m.manipulability, m.condition_number, rest, thresholds)
        return result.response.eq(int(Response.NORMAL))

    return check


INFO_KEYS = (
    "distance", "manipulability", "condition_number", "sigma_min", "fuzzy_score", "fuzzy_class",
    "response", "success", "emergency_stop", "protective_stop", "collision",
    *rewards.REWARD_TERMS, "episode_return",
)  # fmt: skip


class ReachEnv(EnvBase):
    """Template for the reach task on N arms (see the module docstring for the hooks)."""

    batch_locked = True

    def __init__(
        self,
        kin: Kinematics,
        task: TaskConfig,
        safety_filter: SafetyFilter,
        fuzzy: FuzzySafety,
        num_envs: int,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.kin, self.task = kin, task.validate()
        self.safety_filter = safety_filter.to(self.device)
        self.fuzzy = fuzzy.to(self.device)
        plane = task.plane.value if task.plane is not None else None
        self.collision_checker = (
            SelfCollisionChecker(kin.model.urdf, kin.model.joints) if task.collision_free_samples else None
        )
        self.sampler = ReachSampler(
            kin,
            _normal_at_rest(self.safety_filter.thresholds),
            task.min_tcp_height,
            task.min_target_distance,
            plane,
            self.collision_checker,
            SingularityCells(kin.model) if task.targets_in_start_cell else None,
        )
        self.curriculum_radius = task.curriculum_radius
        self.filter_actions = True  # set_safety_filter(False): commands pass unfiltered (evaluation)
        self._eval_starts: Tensor | None = None
        self._eval_targets: Tensor | None = None
        self._eval_next = 0
        n, dtype = num_envs, torch.float32
        self.q = torch.zeros(n, 6, dtype=kin.dtype, device=self.device)
        self.qd = torch.zeros_like(self.q)
        self.target = torch.zeros(n, 3, dtype=kin.dtype, device=self.device)
        self.distance = torch.zeros(n, dtype=kin.dtype, device=self.device)
        self.shaping_distance = torch.zeros_like(self.distance)
        self.steps = torch.zeros(n, dtype=torch.long, device=self.device)
        self.episode_return = torch.zeros(n, dtype=torch.float32, device=self.device)
        self._make_specs(n, dtype)
        self._rng = torch.Generator(device=self.device)
        self.set_seed(seed)

    # ----------------------------------------------------------------- specs and configuration
    def _make_specs(self, n: int, dtype: torch.dtype) -> None:
        info = {k: Unbounded(shape=(n,), dtype=dtype, device=self.device) for k in INFO_KEYS}
        for k in ("success", "emergency_stop", "protective_stop", "collision"):
            info[k] = Categorical(2, shape=(n,), dtype=torch.bool, device=self.device)
        for k in ("fuzzy_class", "response"):
            info[k] = Unbounded(shape=(n,), dtype=torch.long, device=self.device)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, OBSERVATION_SIZE), dtype=dtype, device=self.device),
            info=Composite(info, shape=(n,)),
            shape=(n,),
        )
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, 6), dtype=dtype, device=self.device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=dtype, device=self.device)
        self.done_spec = Composite(
            done=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            terminated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            truncated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            shape=(n,),
        )

    def set_curriculum_radius(self, radius: float | None) -> None:
        """Targets of the next resets lie within ``radius`` m of the start TCP (None: anywhere)."""
        if radius is not None and radius <= self.task.min_target_distance:
            raise ValueError(f"curriculum radius {radius} m must exceed {self.task.min_target_distance} m")
        self.curriculum_radius = radius

    def set_safety_filter(self, enabled: bool) -> None:
        """Filter every command (default) or pass it through unchanged: for evaluations that filter
        commands themselves or measure a policy without the safety layer. Unfiltered, the filter still
        reports Algorithm 5's ``response`` in ``info`` but never stops (or latches) an arm."""
        self.filter_actions = bool(enabled)

    def set_evaluation_set(self, starts: Tensor | None, targets: Tensor | None) -> None:
        """Evaluation mode: resets take starts (M, 6) rad and targets (M, 3) m in order, cycling."""
        if starts is None or targets is None:
            self._eval_starts = self._eval_targets = None
            return
        if starts.shape[-1] != 6 or targets.shape[-1] != 3 or starts.shape[0] != targets.shape[0]:
            raise ValueError(
                f"evaluation set needs starts (M, 6) and targets (M, 3), got {starts.shape}, {targets.shape}"
            )
        self._eval_starts = starts.to(self.q)
        self._eval_targets = targets.to(self.target)
        self._eval_next = 0

    def close(self, *, raise_if_closed: bool = True) -> None:
        checker = getattr(self, "collision_checker", None)
        if checker is not None:
            checker.close()
        super().close(raise_if_closed=raise_if_closed)

    def _set_seed(self, seed: int | None) -> None:
        self._rng.manual_seed(int(seed) if seed is not None else torch.seed() % 2**63)

    # ----------------------------------------------------------------- simulator hooks
    def _sim_reset(self, idx: Tensor, q: Tensor) -> None:
        raise NotImplementedError

    def _sim_step(self, qd_cmd: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        raise NotImplementedError

    # ----------------------------------------------------------------- task
    def _draw(self, k: int) -> tuple[Tensor, Tensor]:
        if self._eval_starts is not None and self._eval_targets is not None:
            m = self._eval_starts.shape[0]
            order = (torch.arange(k, device=self.device) + self._eval_next) % m
            self._eval_next = (self._eval_next + k) % m
            return self._eval_starts[order], self._eval_targets[order]
        return self.sampler.pairs(k, self.curriculum_radius, self._rng)

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n)
        else:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        idx = mask.nonzero().squeeze(-1)
        if idx.numel():
            q, target = self._draw(idx.numel())
            self._sim_reset(idx, q)
            self.q[idx], self.qd[idx], self.target[idx] = q, 0.0, target
            self.steps[idx] = 0
            self.episode_return[idx] = 0.0
            self.safety_filter.reset(mask)
        state = self.kin.evaluate(self.q)
        tcp = state.pose[..., :3, 3]
        self.distance = (self.target - tcp).norm(dim=-1)
        self.shaping_distance = self._shaping_distance(self.q, tcp, self.distance)
        fuzzy = self.fuzzy(*state.metrics[:2], self.qd.abs().mean(-1), hard=False)
        zeros = torch.zeros(n, dtype=torch.bool, device=self.device)
        info = self._info(state.metrics, fuzzy, zeros, zeros, zeros, zeros, None)
        obs = self._observation(self.q, self.qd, tcp, state.metrics, fuzzy.score)
        return TensorDict(
            {"observation": obs, "info": info, "done": zeros[:, None], "terminated": zeros[:, None],
             "truncated": zeros[:, None]},
            batch_size=self.batch_size, device=self.device,
        )  # fmt: skip

    def _shaping_distance(self, q: Tensor, tcp: Tensor, distance: Tensor) -> Tensor:
        """The distance the reward shapes with (``task.shaping_distance``), m, (N,)."""
        if self.task.shaping_distance == ShapingDistance.euclidean:
            return distance
        turn = limited_base_turn(q[..., 0], tcp, self.target, self.kin.q_max[0])
        return rewards.tcp_path_distance(tcp, self.target, turn)

    def _observation(self, q: Tensor, qd: Tensor, tcp: Tensor, m: Metrics, score: Tensor) -> Tensor:
        return build_observation(
            q, qd, self.target, tcp, m.manipulability, m.condition_number, m.sigma_min, score,
            self.kin.q_max, self.kin.qd_max,
        )  # fmt: skip

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").to(self.q.dtype).clamp(-1.0, 1.0)
        qd_cmd = action * self.kin.qd_max
        if self.filter_actions:
            qd_safe, filt = self.safety_filter(self.q, qd_cmd)
        else:
            _, filt = self.safety_filter(self.q, qd_cmd, torch.zeros_like(self.steps, dtype=torch.bool))
            qd_safe, filt["emergency_stop"] = qd_cmd, torch.zeros_like(filt["emergency_stop"])
        q, qd, collision = self._sim_step(qd_safe)
        self.q, self.qd = q, qd
        self.steps = self.steps + 1
        state = self.kin.evaluate(q)
        tcp = state.pose[..., :3, 3]
        self.distance = (self.target - tcp).norm(dim=-1)
        previous, self.shaping_distance = self.shaping_distance, self._shaping_distance(q, tcp, self.distance)
        fuzzy = self.fuzzy(*state.metrics[:2], qd.abs().mean(-1), hard=False)
        emergency = filt["emergency_stop"].to(torch.bool)
        protective = ((q < self.kin.q_min) | (q > self.kin.q_max)).any(-1)
        stopped = emergency | protective | collision
        success = (self.distance <= self.task.success_tolerance) & ~stopped
        terminated = success | stopped
        truncated = (self.steps >= self.task.horizon_steps) & ~terminated
        w = self.task.weights
        terms = {
            "r_distance": rewards.tcp_distance_l2(self.shaping_distance),
            "r_success": rewards.reach_success_bonus(success),
            "r_progress": rewards.tcp_progress_delta(previous, self.shaping_distance),
            "p_singularity": shaping.singularity_fuzzy_penalty(fuzzy.score),
            "p_velocity": shaping.joint_vel_l2(qd_cmd, self.kin.qd_max),
            "p_limit": rewards.joint_limit_push(filt["position_limited"].to(torch.bool)),
            "p_stop": rewards.stop_indicator(emergency, protective, collision),
        }
        gains = (
            w.distance * terms["r_distance"]
            + w.success * terms["r_success"]
            + w.progress * terms["r_progress"]
        )
        costs = (
            w.singularity * terms["p_singularity"]
            + w.velocity * terms["p_velocity"]
            + w.limit * terms["p_limit"]
            + w.stop * terms["p_stop"]
        )
        reward = gains - costs
        self.episode_return = self.episode_return + reward.float()
        info = self._info(state.metrics, fuzzy, success, emergency, protective, collision, terms)
        info["response"] = filt["response"].to(torch.long)
        obs = self._observation(q, qd, tcp, state.metrics, fuzzy.score)
        done = terminated | truncated
        return TensorDict(
            {"observation": obs, "info": info, "reward": reward.float()[:, None], "done": done[:, None],
             "terminated": terminated[:, None], "truncated": truncated[:, None]},
            batch_size=self.batch_size, device=self.device,
        )  # fmt: skip

    def _info(self, metrics, fuzzy, success, emergency, protective, collision, terms) -> TensorDict:
        n = self.batch_size[0]
        zero = torch.zeros(n, dtype=torch.float32, device=self.device)
        out = {
            "distance": self.distance.float(),
            "manipulability": metrics.manipulability.float(),
            "condition_number": metrics.condition_number.float(),
            "sigma_min": metrics.sigma_min.float(),
            "fuzzy_score": fuzzy.score.float(),
            "fuzzy_class": fuzzy.label.to(torch.long),
            "response": torch.zeros(n, dtype=torch.long, device=self.device),
            "success": success,
            "emergency_stop": emergency,
            "protective_stop": protective,
            "collision": collision,
        }
        for k in rewards.REWARD_TERMS:
            out[k] = terms[k].float() if terms is not None else zero
        out["episode_return"] = self.episode_return.clone()
        return TensorDict(out, batch_size=[n], device=self.device)
