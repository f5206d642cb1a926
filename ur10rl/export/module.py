"""``DeployedPolicy``: the whole control step of a trained policy as one ``nn.Module``, with its latch.

    policy = torch.jit.load("policy.pt")
    policy.reset()                       # a new episode: clears the latch and the previous command
    qd_cmd = policy(q, qd, target)       # (B, 6) rad, (B, 6) rad/s measured, (B, 3) m Base frame, float32
                                         # -> (B, 6) rad/s for speedJ(qd_cmd, a) over one period dt
    info = policy.forward_with_info(q, qd, target)   # the same step, with its flags

Inside, in the order the reach env runs them (``ur10rl/envs/base.py``): the closed-form kinematics
(FK, Jacobian, metrics), the soft fuzzy score, the ``Observation`` table, the actor network (its
``RunningNorm`` first), the deterministic action, scaling by the joint speed limits and, by default,
the ``SafetyFilter`` (Algorithm 5 on the measured state, the barrier, the braking-aware check), told
speedJ's acceleration ``acceleration`` (rad/s^2: what the deployer sends; ``set_acceleration``) and the
command sent last (the arm still follows it during the latency). Nothing is re-implemented: the
module holds the same submodules the env and the trainer use.

The emergency-stop latch. An emergency stop (Algorithm 5's, on the measured state, or a non-finite
input) is latched per row inside the module: every later call returns zeros and
``forward_with_info()["emergency_stop"]`` stays True for that row until ``reset()`` (all rows) or
``reset(mask)``. A batch of another size while a row is latched raises. The module also remembers the
command it returned (per row) as the command in effect. ``step`` is the same computation with this
state passed in and out explicitly; the torch.export and ONNX files are built from it (``ExplicitState``)
because those formats hold no state: their caller feeds ``latched`` and ``qd_prev`` back (policy.json).

The deterministic action is what TorchRL's ``TanhNormal`` (low = -1, high = 1, no ``tanh_loc``) returns
as ``deterministic_sample`` in torchrl 0.14: its safe tanh of the Normal's mean, clipped to
+-(1 - resolution of the dtype) (1e-6 in float32).

No ``from __future__ import annotations`` here: TorchScript reads the class-level attribute annotations.
"""

import torch
from torch import Tensor, nn

from ur10rl.envs.observations import Observation
from ur10rl.kinematics import Kinematics
from ur10rl.safety import FuzzySafety, SafetyFilter

__all__ = ["DeployedPolicy", "ExplicitState", "actor_network"]


def actor_network(actor: nn.Module) -> nn.Sequential:
    """The actor's observation -> (loc, scale) network as plain, scriptable modules (shared parameters).

    ``make_actor_critic`` wraps ``Sequential(RunningNorm, MLP, StateIndependentScale)`` in a
    ``ProbabilisticActor``; TorchRL's ``MLP.forward`` takes ``*inputs``, which TorchScript cannot
    compile, so its layers move into an ``nn.Sequential`` (same objects, same order).
    """
    net = actor.module[0].module
    norm, mlp, scale = net[0], net[1], net[2]
    return nn.Sequential(norm, nn.Sequential(*mlp.children()), scale)


class DeployedPolicy(nn.Module):
    """A trained actor with its observation, action scaling, (optionally) the safety filter and a latch.

    Args:
        kinematics: the arm the policy was trained on (float32, as in the env); ``module`` is used.
        fuzzy: the env's fuzzy layer (soft score for the observation).
        actor_net: observation (B, OBSERVATION_SIZE) -> (loc, scale), see ``actor_network``.
        safety_filter: a ``SafetyFilter`` (deployed timing), or None to export the bare policy.
        acceleration: speedJ's a in rad/s^2 the robot is sent (observation and filter).
        collision: the arm's ``CapsuleCollision`` (the observation's clearance, which the filter reuses).
    """

    action_limit: float
    with_filter: bool

    def __init__(
        self,
        kinematics: Kinematics,
        fuzzy: FuzzySafety,
        actor_net: nn.Module,
        safety_filter: "SafetyFilter | None",
        acceleration: float,
        collision: nn.Module,
    ) -> None:
        super().__init__()
        self.kinematics = kinematics.module
        self.collision = collision
        self.fuzzy = fuzzy
        self.observation = Observation()
        self.actor = actor_net
        self.safety_filter = safety_filter
        self.with_filter = safety_filter is not None
        self.action_limit = 1.0 - float(torch.finfo(torch.float32).resolution)
        self.register_buffer("q_max", kinematics.q_max.detach().float().clone())
        self.register_buffer("qd_max", kinematics.qd_max.detach().float().clone())
        self.register_buffer("acceleration", torch.tensor(float(acceleration)))
        self.register_buffer("latched", torch.zeros(0, dtype=torch.bool), persistent=False)
        self.register_buffer("qd_prev", torch.zeros(0, 6), persistent=False)
        self.set_acceleration(float(acceleration))

    @torch.jit.export
    def set_acceleration(self, acceleration: float) -> None:
        """speedJ's acceleration (rad/s^2) the robot is sent from now on; the filter assumes it."""
        if not acceleration > 0.0 or acceleration == float("inf"):
            raise ValueError("acceleration must be a finite number of rad/s^2 > 0")
        self.acceleration = torch.full_like(self.acceleration, acceleration)

    @torch.jit.export
    def reset(self, mask: Tensor | None = None) -> None:
        """A new episode: release latched stops and forget the previous command (all rows, or the rows
        where ``mask`` (B,) is True)."""
        if mask is None or self.latched.numel() == 0:
            self.latched = torch.zeros_like(self.latched)
            self.qd_prev = torch.zeros_like(self.qd_prev)
        else:
            keep = ~mask.reshape(self.latched.shape).to(self.latched.device, torch.bool)
            self.latched = self.latched & keep
            self.qd_prev = self.qd_prev * keep.unsqueeze(-1).to(self.qd_prev.dtype)

    @torch.jit.export
    def policy_command(self, q: Tensor, qd: Tensor, target: Tensor, qd_prev: Tensor) -> Tensor:
        """The policy's joint-velocity command (B, 6) in rad/s, before the safety filter; ``qd_prev``
        (B, 6) rad/s is the command in effect (the observation has it)."""
        return self._command(q, qd, target, qd_prev)[0]

    def _command(
        self, q: Tensor, qd: Tensor, target: Tensor, qd_prev: Tensor
    ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(command (B, 6) rad/s, mu (B,), kappa (B,) and the capsule separations (B, S) of q): the
        filter reuses them."""
        pose, _, mu, kappa, sigma_min = self.kinematics.evaluate(q)
        tcp = pose[..., :3, 3]
        score = self.fuzzy(mu, kappa, qd.abs().mean(-1), False, None).score
        separation = self.collision.separations(q)
        obs = self.observation(
            q, qd, target, tcp, mu, kappa, sigma_min, score, self.q_max, self.qd_max, self.acceleration,
            qd_prev, separation.amin(-1), self.kinematics.manipulability_and_grad(q)[1],
        )  # fmt: skip
        loc = self.actor(obs)[0]
        action = torch.tanh(loc).clamp(-self.action_limit, self.action_limit)
        return action.to(q.dtype) * self.qd_max, mu, kappa, separation

    @torch.jit.export
    def step(
        self, q: Tensor, qd: Tensor, target: Tensor, latched: Tensor, qd_prev: Tensor
    ) -> dict[str, Tensor]:
        """One control step with the state passed explicitly (the module's buffers are untouched).

        Args:
            q, qd: (B, 6) measured, rad and rad/s; target: (B, 3) m, Base frame.
            latched: (B,) bool, the latch of the previous call (all False at an episode's start).
            qd_prev: (B, 6) rad/s, the command returned by the previous call (zeros at the start).

        Returns:
            ``qd_cmd`` (B, 6) rad/s (zeros where stopped), ``qd_policy`` (B, 6) (before the filter),
            ``emergency_stop`` (B,) bool: the latch after this call (feed it back); ``current_response``
            (B,) int64 Algorithm 5 on the measured state; ``response`` on the predicted end of the
            period; ``admissible_scale`` (B,) the braking-aware check's scale; ``braking`` (B,) bool.
            Without a filter: ``qd_cmd`` is ``qd_policy``, the flags False / 0, scale 1.
        """
        qd_policy, mu, kappa, separation = self._command(q, qd, target, qd_prev.to(q.dtype))
        n = q.shape[0]
        stop = latched.reshape(n).to(torch.bool)
        zero = torch.zeros(n, dtype=torch.long, device=q.device)
        info: dict[str, Tensor] = {
            "qd_cmd": qd_policy,
            "qd_policy": qd_policy,
            "emergency_stop": stop,
            "current_response": zero,
            "response": zero,
            "admissible_scale": torch.ones(n, dtype=q.dtype, device=q.device),
            "braking": torch.zeros(n, dtype=torch.bool, device=q.device),
        }
        if self.safety_filter is not None:  # in float64, the filter's own precision (no buffer casts)
            f64 = torch.float64
            accel = self.acceleration.to(f64).expand(n)
            qd_cmd, f = self.safety_filter(
                q.to(f64),
                qd.to(f64),
                qd_policy.to(f64),
                stop,
                accel,
                qd_prev.to(f64),
                (mu, kappa),
                separation,
            )
            info["qd_cmd"] = qd_cmd.to(q.dtype)
            for key in ("emergency_stop", "current_response", "response", "braking"):
                info[key] = f[key]
            info["admissible_scale"] = f["admissible_scale"].to(q.dtype)
        return info

    @torch.jit.export
    def forward_with_info(self, q: Tensor, qd: Tensor, target: Tensor) -> dict[str, Tensor]:
        """One control step with the module's own latch and previous command (see ``step``)."""
        n = q.shape[0]
        if self.latched.shape[0] != n:
            if bool(self.latched.any()):
                raise RuntimeError(
                    f"the policy holds latched emergency stops for {self.latched.shape[0]} rows; call "
                    f"reset() before a batch of {n}"
                )
            self.latched = torch.zeros(n, dtype=torch.bool, device=q.device)
            self.qd_prev = torch.zeros(n, 6, dtype=q.dtype, device=q.device)
        info = self.step(q, qd, target, self.latched, self.qd_prev)
        self.latched = info["emergency_stop"].clone()
        self.qd_prev = info["qd_cmd"].detach().clone()
        return info

    def forward(self, q: Tensor, qd: Tensor, target: Tensor) -> Tensor:
        """qd_cmd (B, 6) float32 rad/s from q (B, 6) rad, qd (B, 6) rad/s, target (B, 3) m (Base frame)."""
        return self.forward_with_info(q, qd, target)["qd_cmd"]


class ExplicitState(nn.Module):
    """``DeployedPolicy.step`` as ``forward``, for formats that hold no state (torch.export, ONNX):

        qd_cmd, latched, current_response = program(q, qd, target, latched, qd_prev)

    The caller starts an episode with ``latched`` all False and ``qd_prev`` zeros, and feeds the
    returned ``latched`` and ``qd_cmd`` back as the next call's ``latched`` and ``qd_prev``.
    """

    def __init__(self, policy: DeployedPolicy) -> None:
        super().__init__()
        self.policy = policy

    def forward(
        self, q: Tensor, qd: Tensor, target: Tensor, latched: Tensor, qd_prev: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        out = self.policy.step(q, qd, target, latched, qd_prev)
        return out["qd_cmd"], out["emergency_stop"], out["current_response"]
