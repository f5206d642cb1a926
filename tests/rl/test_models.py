"""Actor/critic construction and the running observation normalizer."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from ur10rl.rl.models import RunningNorm, make_actor_critic


def test_running_norm_matches_batch_statistics():
    norm = RunningNorm(3)
    g = torch.Generator().manual_seed(0)
    chunks = [torch.randn(100, 3, generator=g) * torch.tensor([1.0, 5.0, 0.1]) + 2 for _ in range(5)]
    for c in chunks:
        norm.update(c)
    full = torch.cat(chunks).double()
    assert torch.allclose(norm.mean, full.mean(0), atol=1e-10)
    assert torch.allclose(norm.var, full.var(0, unbiased=False), atol=1e-10)
    z = norm(full.float())
    assert torch.allclose(z.mean(0), torch.zeros(3), atol=1e-4) and torch.allclose(
        z.std(0), torch.ones(3), atol=1e-2
    )


def test_running_norm_ignores_non_finite_batches():
    norm = RunningNorm(2)
    norm.update(torch.tensor([[1.0, float("nan")]]))
    assert norm.count == 0


def test_actor_outputs_bounded_actions_and_critic_values():
    actor, critic, norm = make_actor_critic(10, 6, [32, 32], init_std=0.25)
    td = TensorDict({"observation": torch.randn(7, 10)}, batch_size=[7])
    out = critic(actor(td))
    assert out["action"].shape == (7, 6) and out["action"].abs().max() <= 1.0
    assert out["state_value"].shape == (7, 1) and "action_log_prob" in out.keys()
    # the normalizer is shared: one set of statistics travels with both networks
    assert actor.module[0].module[0] is norm and critic.module[0] is norm


def test_running_norm_updates_its_buffers_in_place():
    # collectors and exported policies may hold views of the same tensors: updates must reach them
    norm = RunningNorm(2)
    views = [norm.mean, norm.var, norm.count]
    pointers = [t.data_ptr() for t in views]
    norm.update(torch.tensor([[1.0, 2.0], [3.0, 6.0]]))
    assert [t.data_ptr() for t in (norm.mean, norm.var, norm.count)] == pointers
    assert torch.allclose(views[1], torch.tensor([1.0, 4.0], dtype=torch.float64))
