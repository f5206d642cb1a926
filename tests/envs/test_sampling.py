"""Start and target sampling: the distribution evaluation reports on."""

from __future__ import annotations

import pytest
import torch

from ur10rl.envs.sampling import ReachSampler
from ur10rl.kinematics import load_kinematics


def normal(m):
    # Algorithm 5 NORMAL at rest: mu >= 0.05 and kappa <= 50 (independent of the safety package)
    return (m.manipulability >= 0.05) & (m.condition_number <= 50.0)


@pytest.fixture
def sampler():
    kin = load_kinematics("ur10", dtype=torch.float64)
    return ReachSampler(kin, normal, min_tcp_height=0.05, min_target_distance=0.05)


def test_starts_are_normal_above_the_floor_and_inside_limits(sampler):
    q, tcp = sampler.configurations(500, torch.Generator().manual_seed(0))
    m = sampler.kin.metrics(q)
    assert bool(normal(m).all())
    assert bool((tcp[:, 2] >= 0.05).all())
    assert bool(((q >= sampler.kin.q_min) & (q <= sampler.kin.q_max)).all())
    assert torch.allclose(tcp, sampler.kin.forward(q)[:, :3, 3])
    # uniform within the limits: every joint uses most of its range
    span = (q.max(0).values - q.min(0).values) / (sampler.kin.q_max - sampler.kin.q_min)
    assert bool((span > 0.8).all())


@pytest.mark.parametrize("radius", [0.1, 0.2, None])
def test_targets_respect_the_curriculum_radius(sampler, radius):
    g = torch.Generator().manual_seed(1)
    q, tcp = sampler.configurations(300, g)
    target = sampler.targets(q, tcp, radius, g)
    d = (target - tcp).norm(dim=-1)
    assert bool((d >= 0.05).all())
    if radius is not None:
        assert bool((d <= radius).all())
    assert bool((target[:, 2] >= 0.05).all())


def test_xz_plane_keeps_start_and_target_at_y_zero():
    kin = load_kinematics("ur10", dtype=torch.float64)
    s = ReachSampler(kin, normal, 0.05, 0.05, plane="xz")
    g = torch.Generator().manual_seed(2)
    q, tcp = s.configurations(200, g)
    target = s.targets(q, tcp, 0.15, g)
    assert tcp[:, 1].abs().max() < 1e-9 and target[:, 1].abs().max() < 1e-9
    assert bool(normal(kin.metrics(q)).all())


def test_same_generator_seed_same_samples(sampler):
    a = sampler.configurations(50, torch.Generator().manual_seed(3))
    b = sampler.configurations(50, torch.Generator().manual_seed(3))
    assert torch.equal(a[0], b[0])


def test_radius_below_the_minimum_distance_is_rejected(sampler):
    q, tcp = sampler.configurations(4, torch.Generator().manual_seed(4))
    with pytest.raises(ValueError, match="radius"):
        sampler.targets(q, tcp, 0.04, torch.Generator())


def test_pairs_redraw_a_start_that_has_no_target(sampler, monkeypatch):
    # the first start gets no target (as if boxed in by singular or colliding neighbours): pairs()
    # must replace that start, and every pair it returns must still be valid
    real = sampler.targets
    calls = []

    def first_fails(q, tcp, radius, generator, rounds=200, strict=True):
        target, found = real(q, tcp, radius, generator, rounds=rounds, strict=False)
        if not calls:
            found[0] = False
        calls.append(q.clone())
        return target, found

    monkeypatch.setattr(sampler, "targets", first_fails)
    q, target = sampler.pairs(8, 0.1, torch.Generator().manual_seed(5))
    assert len(calls) == 2 and calls[1].shape == (1, 6)  # one start redrawn
    assert not torch.equal(q[0], calls[0][0])
    d = (target - sampler.kin.forward(q)[:, :3, 3]).norm(dim=-1)
    assert bool(((d >= 0.05) & (d <= 0.1)).all())
