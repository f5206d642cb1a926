"""Policy and value networks of the paper's PPO: MLPs with LayerNorm and bounded (tanh) activations.

The observation normalizer is the first layer of both networks, so its statistics travel with the
policy (checkpoints, export). The actor outputs a TanhNormal over normalized joint-velocity
commands in [-1, 1] with a state-independent, learnable scale.
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule
from torch import Tensor, nn
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

__all__ = ["RunningNorm", "StateIndependentScale", "make_actor_critic"]

ACTOR_OUT_GAIN = 0.01  # scale of the actor's last layer at initialization


class RunningNorm(nn.Module):
    """Observation normalization (x - mean) / std with running statistics, clipped to +-``clip``.

    ``update`` merges a batch's statistics (Chan et al.'s parallel algorithm); ``forward`` never
    changes them, so evaluation and export are deterministic.
    """

    def __init__(self, size: int, clip: float = 10.0, eps: float = 1e-6) -> None:
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).double()
        n = float(x.shape[0])
        if n == 0 or not torch.isfinite(x).all():
            return
        mean, var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = mean - self.mean
        # in place: collectors and exported copies may share these tensors
        new_var = (self.var * self.count + var * n + delta.square() * self.count * n / total) / total
        self.mean.add_(delta * n / total)
        self.var.copy_(new_var)
        self.count.copy_(total)

    def forward(self, x: Tensor) -> Tensor:
        z = (x - self.mean.to(x.dtype)) / torch.sqrt(self.var.to(x.dtype) + self.eps)
        return z.clamp(-self.clip, self.clip)


class StateIndependentScale(nn.Module):
    """Maps the network's output to (loc, scale) with a learnable per-dimension log-scale."""

    def __init__(self, size: int, init_scale: float) -> None:
        super().__init__()
        self.log_scale = nn.Parameter(torch.full((size,), math.log(init_scale)))

    def forward(self, loc: Tensor) -> tuple[Tensor, Tensor]:
        return loc, self.log_scale.clamp(-5.0, 2.0).exp().expand_as(loc)


def _mlp(in_size: int, out_size: int, hidden: list[int], out_gain: float = 1.0) -> MLP:
    mlp = MLP(
        in_features=in_size, out_features=out_size, num_cells=hidden, activation_class=nn.Tanh,
        norm_class=nn.LayerNorm, norm_kwargs=[{"normalized_shape": h} for h in hidden],
    )  # fmt: skip
    last = mlp[-1]
    with torch.no_grad():  # a small output layer: the untrained actor holds still instead of drifting
        last.weight.mul_(out_gain)
        last.bias.zero_()
    return mlp


def make_actor_critic(
    obs_size: int, action_size: int, hidden: list[int], init_std: float
) -> tuple[ProbabilisticActor, ValueOperator, RunningNorm]:
    """Actor (``observation`` -> ``action``, log-prob kept) and critic (-> ``state_value``)."""
    norm = RunningNorm(obs_size)
    actor_net = nn.Sequential(
        norm,
        _mlp(obs_size, action_size, hidden, ACTOR_OUT_GAIN),
        StateIndependentScale(action_size, init_std),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
    )  # fmt: skip
    critic = ValueOperator(nn.Sequential(norm, _mlp(obs_size, 1, hidden)), in_keys=["observation"])
    return actor, critic, norm
