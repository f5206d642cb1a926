"""``DeployedPolicy``: the whole control step of a trained policy as one stateless ``nn.Module``.

    qd_cmd = policy(q, qd, target)   # (B, 6) rad, (B, 6) rad/s, (B, 3) m in the Base frame, float32
                                     # -> (B, 6) rad/s, to hold for one control period dt

Inside, in the order the reach env runs them (``ur10rl/envs/base.py``): the closed-form kinematics
(FK, Jacobian, metrics), the soft fuzzy score, ``build_observation``, the actor network (its
``RunningNorm`` first), the deterministic action, scaling by the joint speed limits and, by default,
the ``SafetyFilter``. Nothing is re-implemented: the module holds the same submodules the env and the
trainer use, so scripting it (``torch.jit.script``) scripts them.

The deterministic action is what TorchRL's ``TanhNormal`` (low = -1, high = 1, no ``tanh_loc``) returns
as ``deterministic_sample`` in torchrl 0.14: its safe tanh of the Normal's mean, clipped to
+-(1 - resolution of the dtype) (1e-6 in float32).

The emergency-stop latch. The env's filter latches an emergency stop until its episode resets; the
episode ends on that step, so within an episode the latch never acts. A deployed function that looks
stateless must not hide state either (a batch that changes size, a process that restarts, torch.export
and ONNX would each treat a hidden latch differently), so the module passes an explicit all-False latch
on every call: an emergency stop zeroes this call's command and nothing is remembered. Latching is the
caller's job: ``forward_with_info`` reports ``emergency_stop`` per row, and a caller that sees it must
stop the robot and keep it stopped until an operator releases it (what the env does by ending the
episode, and what ``ur10rl-eval`` does).

No ``from __future__ import annotations`` here: TorchScript reads the class-level attribute annotations.
"""

import torch
from torch import Tensor, nn

from ur10rl.envs.observations import build_observation
from ur10rl.kinematics import Kinematics
from ur10rl.safety import FuzzySafety, SafetyFilter

__all__ = ["DeployedPolicy", "actor_network"]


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
    """A trained actor with its observation, action scaling and (optionally) the safety filter.

    Args:
        kinematics: the arm the policy was trained on (float32, as in the env); ``module`` is used.
        fuzzy: the env's fuzzy layer (soft score for the observation).
        actor_net: observation (B, OBSERVATION_SIZE) -> (loc, scale), see ``actor_network``.
        safety_filter: the env's ``SafetyFilter``, or None to export the bare policy.
    """

    action_limit: float
    with_filter: bool

    def __init__(
        self,
        kinematics: Kinematics,
        fuzzy: FuzzySafety,
        actor_net: nn.Module,
        safety_filter: "SafetyFilter | None",
    ) -> None:
        super().__init__()
        self.kinematics = kinematics.module
        self.fuzzy = fuzzy
        self.actor = actor_net
        self.safety_filter = safety_filter
        self.with_filter = safety_filter is not None
        self.action_limit = 1.0 - float(torch.finfo(torch.float32).resolution)
        self.register_buffer("q_max", kinematics.q_max.detach().float().clone())
        self.register_buffer("qd_max", kinematics.qd_max.detach().float().clone())

    def policy_command(self, q: Tensor, qd: Tensor, target: Tensor) -> Tensor:
        """The policy's joint-velocity command (B, 6) in rad/s, before the safety filter."""
        pose, _, mu, kappa, sigma_min = self.kinematics.evaluate(q)
        tcp = pose[..., :3, 3]
        score = self.fuzzy(mu, kappa, qd.abs().mean(-1), False, None).score
        obs = build_observation(q, qd, target, tcp, mu, kappa, sigma_min, score, self.q_max, self.qd_max)
        loc = self.actor(obs)[0]
        action = torch.tanh(loc).clamp(-self.action_limit, self.action_limit)
        return action.to(q.dtype) * self.qd_max

    @torch.jit.export
    def forward_with_info(self, q: Tensor, qd: Tensor, target: Tensor) -> dict[str, Tensor]:
        """The command and what the filter did, each per row (B,).

        Returns:
            ``qd_cmd`` (B, 6) rad/s (what ``forward`` returns), ``qd_policy`` (B, 6) rad/s (before the
            filter), ``response`` (B,) int64 Algorithm 5 on the predicted configuration, ``emergency_stop``
            (B,) bool (the caller must stop and latch). Without a filter ``qd_cmd`` is ``qd_policy``,
            ``response`` 0 and ``emergency_stop`` False.
        """
        qd_policy = self.policy_command(q, qd, target)
        n = q.shape[0]
        stop = torch.zeros(n, dtype=torch.bool, device=q.device)
        response = torch.zeros(n, dtype=torch.long, device=q.device)
        qd_cmd = qd_policy
        if self.safety_filter is not None:
            qd_cmd, info = self.safety_filter(q, qd_policy, stop)
            stop, response = info["emergency_stop"], info["response"]
        return {"qd_cmd": qd_cmd, "qd_policy": qd_policy, "response": response, "emergency_stop": stop}

    def forward(self, q: Tensor, qd: Tensor, target: Tensor) -> Tensor:
        """qd_cmd (B, 6) float32 rad/s from q (B, 6) rad, qd (B, 6) rad/s, target (B, 3) m (Base frame)."""
        qd_cmd = self.policy_command(q, qd, target)
        if self.safety_filter is not None:
            no_latch = torch.zeros(q.shape[0], dtype=torch.bool, device=q.device)
            qd_cmd = self.safety_filter(q, qd_cmd, no_latch)[0]
        return qd_cmd
