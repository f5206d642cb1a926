"""The reach task as a TorchRL env template: one task, several simulators.

``ReachEnv`` owns everything the task defines (specs, sampling, the safety filter in front of the
robot, observations, reward terms, termination) and leaves two hooks to a simulator subclass:

* ``_sim_reset(idx, q)``: put arms ``idx`` at configurations ``q`` (at rest);
* ``_sim_step(qd_cmd)``: send speedJ(qd_cmd) (rad/s) for one policy period ``dt`` and return every
  controller cycle's joint positions and velocities and a per-arm collision flag (self-collision or
  the mounting surface) at the end of the period (``SimStep``).

Every arm follows its commands as a UR controller does (``ur10rl.motion``, the robot's ``motion``):
speedJ's acceleration and the latency are drawn per arm at each reset from ``env.motion``
(``self.acceleration`` (N,) rad/s^2, ``self.latency`` (N,) cycles); the command in effect is
``self.qd_cmd``. The safety filter is told each arm's acceleration and previous command. The episode
ends on what the arm did, judged every controller cycle: a joint past its limit (a protective stop),
Algorithm 5's stop on the executed state (mu every cycle, kappa at the end of the period), a collision
(at the end of the period), success, or the horizon.

Batched: ``batch_size = [N]``; partial resets through ``"_reset"``; every state tensor is (N, ...).
Frames and units: controller Base frame, m, rad, s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ur10rl.envs import rewards
from ur10rl.envs.config import MotionRanges, ShapingDistance, TaskConfig
from ur10rl.envs.observations import OBSERVATION_SIZE, build_observation, limited_base_turn
from ur10rl.envs.sampling import ReachSampler, WorkspaceTargets
from ur10rl.kinematics import Kinematics, Metrics
from ur10rl.kinematics.cells import SingularityCells
from ur10rl.safety import FuzzySafety, Response, SafetyFilter, emergency_response

__all__ = ["ReachEnv", "SimStep"]


class SimStep(NamedTuple):
    """What a simulator did in one policy period: q, qd (N, K, 6) rad, rad/s after each of the K
    controller cycles (the last is the new state), collision (N,) bool at the end of the period, and
    the capsule separations (N, S) m of the new state (``CapsuleCollision.separations``: what the
    safety filter starts from next and, their least, the observation's clearance)."""

    q: Tensor
    qd: Tensor
    collision: Tensor
    separation: Tensor


def _normal_at_rest(thresholds) -> Callable[[Metrics], Tensor]:
    """Metrics -> (N,) bool: Algorithm 5 answers NORMAL for the arm at rest."""

    def check(m: Metrics) -> Tensor:
        rest = torch.zeros_like(m.manipulability)
        result = emergency_response(m.manipulability, m.condition_number, rest, thresholds)
        return result.response.eq(int(Response.NORMAL))

    return check


INFO_KEYS = (
    "distance", "manipulability", "condition_number", "sigma_min", "fuzzy_score", "fuzzy_class",
    "response", "executed_response", "mu_min", "limit_gap", "critical_cycles", "warning_cycles",
    "success", "emergency_stop", "protective_stop", "collision",
    *map(rewards.info_key, rewards.REWARD_TERMS), "episode_return",
)  # fmt: skip
_LONG_KEYS = ("fuzzy_class", "response", "executed_response", "critical_cycles", "warning_cycles")
POOL_PAIRS = 16384  # start/target pairs drawn per call of the sampler (at most 4 per arm)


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
        motion: MotionRanges | None = None,
    ) -> None:
        from ur10rl.kinematics.collision import CapsuleCollision

        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.kin, self.task = kin, task.validate()
        # in the env's dtype (no casts per call); scripted: at N = 4096, ~20 % faster than eager with
        # uniform actions, about the same with smooth ones (AMD EPYC); ~1.5 s more for the first env
        self.safety_filter = torch.jit.script(safety_filter.to(self.device, kin.dtype))
        self.fuzzy = fuzzy.to(self.device)
        self.capsules = CapsuleCollision(kin.model).to(device=self.device, dtype=kin.dtype)
        self.timing = kin.model.motion.simulated(task.dt)
        if (self.timing.cycles, self.timing.cycle_s) != (
            self.safety_filter.cycles,
            self.safety_filter.cycle_s,
        ):
            raise ValueError(
                f"the safety filter predicts {self.safety_filter.cycles} cycles of "
                f"{self.safety_filter.cycle_s} s per period, the env simulates {self.timing}: build it "
                "with timing='simulated', dt=task.dt"
            )
        motion = (motion or MotionRanges()).validate()
        latency = motion.latency_cycles or [0, kin.model.motion.latency_cycles]
        self.acceleration_range = (float(motion.acceleration[0]), float(motion.acceleration[1]))
        self.latency_range = (int(latency[0]), int(latency[1]))
        plane = task.plane.value if task.plane is not None else None
        margin = self.safety_filter.margins.clearance
        self.sampler = ReachSampler(
            kin,
            _normal_at_rest(self.safety_filter.thresholds),
            task.min_tcp_height,
            task.min_target_distance,
            plane,
            (lambda q: ~self.capsules.collides(q, margin)) if task.collision_free_samples else None,
            SingularityCells(kin.model) if task.targets_in_start_cell else None,
            WorkspaceTargets(
                task.workspace_targets if task.targets_in_start_cell else 0.0,
                self.safety_filter.thresholds.mu_warning,
                self.safety_filter.thresholds.kappa_warning,
                margin if task.collision_free_samples else float("-inf"),
            ),
        )
        self.curriculum_radius = task.curriculum_radius
        self.filter_actions = True  # set_safety_filter(False): commands pass unfiltered (evaluation)
        self._eval_starts: Tensor | None = None
        self._eval_targets: Tensor | None = None
        self._eval_next = 0
        self._pool: tuple[float | None, Tensor, Tensor] | None = None  # (radius, starts, targets)
        self._pool_next = 0
        n, dtype = num_envs, torch.float32
        self.q = torch.zeros(n, 6, dtype=kin.dtype, device=self.device)
        self.qd = torch.zeros_like(self.q)
        self.qd_cmd = torch.zeros_like(self.q)  # the command in effect (the latency still follows it)
        self.acceleration = torch.full(
            (n,), kin.model.motion.acceleration, dtype=kin.dtype, device=self.device
        )
        self.metrics: tuple[Tensor, Tensor] | None = None  # (mu, kappa) of q, for the filter
        self.separation: Tensor | None = None  # capsule separations of q (N, S), m
        self.latency = torch.zeros(n, dtype=torch.long, device=self.device)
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
        for k in _LONG_KEYS:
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

    def set_motion(
        self, acceleration: tuple[float, float], latency_cycles: tuple[int, int] | None = None
    ) -> None:
        """Draw speedJ's acceleration (rad/s^2, log-uniform) and the latency (cycles) of the next resets
        from these ranges; (a, a) fixes a value; latency None keeps the current range."""
        lat = None if latency_cycles is None else [int(x) for x in latency_cycles]
        ranges = MotionRanges([float(x) for x in acceleration], lat).validate()
        self.acceleration_range = (ranges.acceleration[0], ranges.acceleration[1])
        if lat is not None:
            self.latency_range = (lat[0], lat[1])

    def _set_seed(self, seed: int | None) -> None:
        self._rng.manual_seed(int(seed) if seed is not None else torch.seed() % 2**63)

    # ----------------------------------------------------------------- simulator hooks
    def _sim_reset(self, idx: Tensor, q: Tensor) -> None:
        raise NotImplementedError

    def _sim_step(self, qd_cmd: Tensor) -> SimStep:
        raise NotImplementedError

    # ----------------------------------------------------------------- task
    def _draw(self, k: int) -> tuple[Tensor, Tensor]:
        if self._eval_starts is not None and self._eval_targets is not None:
            m = self._eval_starts.shape[0]
            order = (torch.arange(k, device=self.device) + self._eval_next) % m
            self._eval_next = (self._eval_next + k) % m
            return self._eval_starts[order], self._eval_targets[order]
        # pairs come from a pool drawn in one batch (the sampler's cost is per call, not per pair: a
        # step's few dozen resets would each pay it), redrawn when used up or the radius changes
        pool = self._pool
        if pool is None or pool[0] != self.curriculum_radius or pool[1].shape[0] - self._pool_next < k:
            size = max(k, min(POOL_PAIRS, 4 * self.batch_size[0]))
            starts, targets = self.sampler.pairs(size, self.curriculum_radius, self._rng)
            self._pool, self._pool_next = (self.curriculum_radius, starts, targets), 0
        _, starts, targets = self._pool
        take = slice(self._pool_next, self._pool_next + k)
        self._pool_next += k
        return starts[take], targets[take]

    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n)
        else:
            mask = torch.ones(n, dtype=torch.bool, device=self.device)
        idx = mask.nonzero().squeeze(-1)
        if idx.numel():
            q, target = self._draw(idx.numel())
            self._draw_motion(idx)
            self._sim_reset(idx, q)
            self.q[idx], self.qd[idx], self.qd_cmd[idx], self.target[idx] = q, 0.0, 0.0, target
            self.steps[idx] = 0
            self.episode_return[idx] = 0.0
            self.safety_filter.reset(mask)
        state = self.kin.evaluate(self.q)
        self.metrics, self.separation = state.metrics[:2], self.capsules.separations(self.q)
        tcp = state.pose[..., :3, 3]
        self.distance = (self.target - tcp).norm(dim=-1)
        self.shaping_distance = self._shaping_distance(self.q, tcp, self.distance)
        fuzzy = self.fuzzy(*state.metrics[:2], self.qd.abs().mean(-1), hard=False)
        zeros = torch.zeros(n, dtype=torch.bool, device=self.device)
        info = self._info(state.metrics, fuzzy, zeros, zeros, zeros, zeros, None, None)
        obs = self._observation(self.q, self.qd, tcp, state.metrics, fuzzy.score)
        return TensorDict(
            {"observation": obs, "info": info, "done": zeros[:, None], "terminated": zeros[:, None],
             "truncated": zeros[:, None]},
            batch_size=self.batch_size, device=self.device,
        )  # fmt: skip

    def _draw_motion(self, idx: Tensor) -> None:
        """speedJ's acceleration and the latency of arms ``idx`` for their next episode."""
        k, (lo, hi), (l_lo, l_hi) = idx.numel(), self.acceleration_range, self.latency_range
        u = torch.rand(k, generator=self._rng, device=self.device, dtype=self.q.dtype)
        self.acceleration[idx] = torch.exp(math.log(lo) + u * (math.log(hi) - math.log(lo)))
        self.latency[idx] = torch.randint(l_lo, l_hi + 1, (k,), generator=self._rng, device=self.device)

    def joint_accel_bound(self) -> Tensor:
        """(N, 6) rad/s^2: each joint's acceleration bound, min(a, qdd_max)."""
        return torch.minimum(self.acceleration.unsqueeze(-1), self.kin.qdd_max)

    def _shaping_distance(self, q: Tensor, tcp: Tensor, distance: Tensor) -> Tensor:
        """The distance the reward shapes with (``task.shaping_distance``), m, (N,)."""
        if self.task.shaping_distance == ShapingDistance.euclidean:
            return distance
        turn = limited_base_turn(q[..., 0], tcp, self.target, self.kin.q_max[0])
        return rewards.tcp_path_distance(tcp, self.target, turn)

    def _observation(self, q: Tensor, qd: Tensor, tcp: Tensor, m: Metrics, score: Tensor) -> Tensor:
        return build_observation(
            q, qd, self.target, tcp, m.manipulability, m.condition_number, m.sigma_min, score,
            self.kin.q_max, self.kin.qd_max, self.acceleration, self.qd_cmd, self.separation.amin(-1),
            self.kin.module.manipulability_and_grad(q)[1],
        )  # fmt: skip

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").to(self.q.dtype).clamp(-1.0, 1.0)
        qd_cmd = action * self.kin.qd_max
        unlatched = None if self.filter_actions else torch.zeros_like(self.steps, dtype=torch.bool)
        with torch.jit.optimized_execution(False):  # no profiling runs: without a CPU fuser they buy nothing
            qd_safe, filt = self.safety_filter(
                self.q, self.qd, qd_cmd, unlatched, self.acceleration, self.qd_cmd, self.metrics,
                self.separation,
            )  # fmt: skip
        if not self.filter_actions:  # the filter only reports: the command runs as it is
            qd_safe, filt["emergency_stop"] = qd_cmd, torch.zeros_like(filt["emergency_stop"])
        sim = self._sim_step(qd_safe)
        self.qd_cmd = qd_safe
        q, qd = sim.q[:, -1], sim.qd[:, -1]
        self.q, self.qd, self.separation = q, qd, sim.separation
        self.steps = self.steps + 1
        state = self.kin.evaluate(q)
        self.metrics = state.metrics[:2]
        tcp = state.pose[..., :3, 3]
        self.distance = (self.target - tcp).norm(dim=-1)
        previous, self.shaping_distance = self.shaping_distance, self._shaping_distance(q, tcp, self.distance)
        fuzzy = self.fuzzy(*state.metrics[:2], qd.abs().mean(-1), hard=False)
        executed = self._executed(sim, state.metrics)
        emergency = filt["emergency_stop"].to(torch.bool) | (
            executed["executed_response"] == int(Response.EMERGENCY_STOP)
        )
        protective = ((sim.q < self.kin.q_min) | (sim.q > self.kin.q_max)).any(-1).any(-1)
        collision = sim.collision
        stopped = emergency | protective | collision
        success = (self.distance <= self.task.success_tolerance) & ~stopped
        terminated = success | stopped
        truncated = (self.steps >= self.task.horizon_steps) & ~terminated
        held = (filt["position_limited"] | filt["collision_limited"]).to(torch.bool)
        x = rewards.RewardInputs(
            self.shaping_distance, previous, success, fuzzy.score, qd_cmd, self.kin.qd_max, held, stopped
        )
        terms = {name: term(x) for name, term in rewards.REWARD_TERMS.items()}
        reward = rewards.weighted_sum(terms, self.task.weights)
        self.episode_return = self.episode_return + reward.float()
        info = self._info(state.metrics, fuzzy, success, emergency, protective, collision, terms, executed)
        info["response"] = filt["response"].to(torch.long)
        obs = self._observation(q, qd, tcp, state.metrics, fuzzy.score)
        done = terminated | truncated
        return TensorDict(
            {"observation": obs, "info": info, "reward": reward.float()[:, None], "done": done[:, None],
             "terminated": terminated[:, None], "truncated": truncated[:, None]},
            batch_size=self.batch_size, device=self.device,
        )  # fmt: skip

    def _executed(self, sim: SimStep, end: Metrics) -> dict[str, Tensor]:
        """What the arm went through this period, from its states: Algorithm 5 on mu (closed form) and
        speed every cycle, on kappa too at the end of the period; the least mu; how close a joint came
        to its limit (rad, negative: past it); the cycles below mu_critical and mu_warning."""
        th = self.safety_filter.thresholds
        s3, s5, g = self.kin.module.det_factors(sim.q)
        mu = abs(self.kin.model.a[1] * self.kin.model.a[2]) * (s3 * s5 * g).abs()  # (N, K)
        speed = sim.qd.abs().amax(-1)
        cycle_stop = ((mu < th.mu_stop) | ((mu < th.mu_critical) & (speed > th.qd_stop))).any(-1)
        response = emergency_response(end.manipulability, end.condition_number, sim.qd[:, -1], th).response
        response = torch.where(cycle_stop, torch.full_like(response, int(Response.EMERGENCY_STOP)), response)
        gap = torch.minimum(sim.q - self.kin.q_min, self.kin.q_max - sim.q).amin(-1).amin(-1)
        return {
            "executed_response": response,
            "mu_min": torch.minimum(mu.amin(-1), end.manipulability),
            "limit_gap": gap,
            "critical_cycles": (mu < th.mu_critical).sum(-1),
            "warning_cycles": (mu < th.mu_warning).sum(-1),
        }

    def _info(self, metrics, fuzzy, success, emergency, protective, collision, terms, executed) -> TensorDict:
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
        if executed is None:  # a reset: the arm is at rest where it was drawn
            gap = torch.minimum(self.q - self.kin.q_min, self.kin.q_max - self.q).amin(-1)
            zero_long = torch.zeros(n, dtype=torch.long, device=self.device)
            executed = {"executed_response": zero_long, "mu_min": metrics.manipulability, "limit_gap": gap,
                        "critical_cycles": zero_long, "warning_cycles": zero_long}  # fmt: skip
        for k, v in executed.items():
            out[k] = v if k in _LONG_KEYS else v.float()
        for k in rewards.REWARD_TERMS:
            out[rewards.info_key(k)] = terms[k].float() if terms is not None else zero
        out["episode_return"] = self.episode_return.clone()
        return TensorDict(out, batch_size=[n], device=self.device)
