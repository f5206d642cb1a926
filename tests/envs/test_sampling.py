"""Start and target sampling: the distribution evaluation reports on."""

from __future__ import annotations

import math

import pytest
import torch

from ur10rl.envs.sampling import ReachSampler
from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.cells import SingularityCells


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


@pytest.fixture
def cell_sampler():
    kin = load_kinematics("ur10", dtype=torch.float64)
    return ReachSampler(kin, normal, 0.05, 0.05, cells=SingularityCells(kin.model))


@pytest.mark.parametrize("radius", [0.15, None])
def test_target_configurations_lie_in_the_start_cell(cell_sampler, radius):
    s, g = cell_sampler, torch.Generator().manual_seed(6)
    q, tcp = s.configurations(400, g)
    q_t, target, found = s.target_configurations(q, tcp, radius, g)
    assert bool(found.all())
    assert bool(s.cells.same(q, q_t).all())
    assert torch.allclose(target, s.kin.position(q_t))
    assert bool(normal(s.kin.metrics(q_t)).all())
    assert bool(((q_t >= s.kin.q_min) & (q_t <= s.kin.q_max)).all() & (target[:, 2] >= 0.05).all())
    d = (target - tcp).norm(dim=-1)
    assert bool((d >= 0.05).all()) and (radius is None or bool((d <= radius).all()))


def test_whole_workspace_targets_cover_the_start_cell(cell_sampler):
    # one start, many targets: q3 and q5 fill their half-turns, q1, q4, q6 their limits
    s, g = cell_sampler, torch.Generator().manual_seed(7)
    q, tcp = s.configurations(1, g)
    q_t, _, found = s.target_configurations(q.repeat(600, 1), tcp.repeat(600, 1), None, g)
    assert bool(found.all())
    span = q_t.max(0).values - q_t.min(0).values
    assert bool((span[[0, 3, 5]] > 0.8 * (s.kin.q_max - s.kin.q_min)[[0, 3, 5]]).all())
    assert bool((span[[2, 4]] > 0.6 * torch.pi).all())


def test_without_cells_some_targets_lie_in_another_cell(sampler):
    # why the envs pass cells: without them most target configurations belong to another cell, and
    # some of their TCPs no configuration of the start's cell reaches (4.5 % of the first held-out
    # set): no motion gets there without an Algorithm 5 stop (ur10rl/kinematics/cells.py)
    g = torch.Generator().manual_seed(8)
    q, tcp = sampler.configurations(300, g)
    q_t, _, _ = sampler.target_configurations(q, tcp, None, g)
    assert float((~SingularityCells(sampler.kin.model).same(q, q_t)).float().mean()) > 0.5


@pytest.mark.parametrize("robot", ["ur10", "ur10e"])
def test_the_folded_elbow_where_cells_could_join_always_collides(robot):
    # ur10rl/kinematics/cells.py: the shoulder band count is only undefined with the elbow folded
    # past cos q3 = (d5^2 - a2^2 - a3^2) / (2 a2 a3) (~170 deg); the arm touches itself there: there
    # the wrist axis passes d5 from the shoulder's, closer than the shoulder housing and forearm radii
    # (0.12 m: by 4.3 mm on the UR10, 0.15 mm on the UR10e), not just the mounting surface
    from ur10rl.envs.collision import SelfCollisionChecker
    from ur10rl.kinematics.collision import CapsuleCollision

    kin = load_kinematics(robot, dtype=torch.float64)
    (a2, a3), d5 = kin.model.a[1:3], kin.model.d[4]
    fold = math.acos((d5**2 - a2**2 - a3**2) / (2 * a2 * a3))
    g = torch.Generator().manual_seed(9)
    q = kin.q_min + torch.rand(400, 6, generator=g, dtype=kin.dtype) * (kin.q_max - kin.q_min)
    q[:, 2] = torch.where(q[:, 2] > 0, 1.0, -1.0) * (
        fold + torch.rand(400, generator=g, dtype=kin.dtype) * (math.pi - fold)
    )
    assert not bool(SelfCollisionChecker(kin.model.urdf, kin.model.joints)(q).any())
    assert bool((CapsuleCollision(kin.model).pair_distances(q).amin(-1) < 0).all())


def _by_position(share: float) -> ReachSampler:
    from ur10rl.envs.sampling import WorkspaceTargets
    from ur10rl.kinematics.collision import CapsuleCollision

    kin = load_kinematics("ur10", dtype=torch.float64)
    capsules = CapsuleCollision(kin.model).to(torch.float64)
    return ReachSampler(
        kin,
        normal,
        0.05,
        0.05,
        collision_free=lambda q: ~capsules.collides(q, 0.0),
        cells=SingularityCells(kin.model),
        workspace=WorkspaceTargets(share, 0.05, 50.0, 0.0),
    )


@pytest.mark.parametrize("radius", [0.2, None])
def test_targets_drawn_by_position_are_reached_by_an_admissible_configuration_of_the_start_cell(radius):
    from ur10rl.kinematics.collision import CapsuleCollision

    s = _by_position(1.0)
    g = torch.Generator().manual_seed(4)
    q0, tcp = s.configurations(200, g)
    q_t, target, found = s.target_configurations(q0, tcp, radius, g)
    assert bool(found.all())
    torch.testing.assert_close(s.kin.position(q_t), target)  # the configuration found reaches it
    assert bool(s.cells.same(q_t, q0).all()) and bool(normal(s.kin.metrics(q_t)).all())
    assert not bool(CapsuleCollision(s.kin.model).to(torch.float64).collides(q_t, 0.0).any())
    d = (target - tcp).norm(dim=-1)
    assert bool((d >= 0.05).all()) and bool((target[:, 2] >= 0.05).all())
    if radius is not None:
        assert bool((d <= radius).all())
    mixed = _by_position(0.5).target_configurations(q0, tcp, radius, torch.Generator().manual_seed(4))
    assert bool(mixed[2].all()) and bool(s.cells.same(mixed[0], q0).all())


def test_workspace_positions_are_uniform_in_space_and_in_the_shell():
    """Uniform in volume: within a band of height fully inside the shell, twice the annulus area holds
    twice the targets (r in [0.7, 0.9] m against [0.3, 0.5] m, z in [0.4, 0.8] m); the cell sampler's
    targets (by configuration) are not uniform there."""
    from ur10rl.kinematics.cells import reachable

    s = _by_position(0.0)
    g = torch.Generator().manual_seed(5)
    _, tcp = s.configurations(1200, g)
    target = s.workspace_positions(tcp, g)
    assert bool(((target - tcp).norm(dim=-1) >= 0.05).all()) and bool((target[:, 2] >= 0.05).all())
    free = reachable(
        s.kin, None, target, min_mu=0.0, max_kappa=float("inf"), clearance=0.0, grid=s.workspace.grid
    )
    assert bool(free.ok.all())  # a configuration free of contact, of some cell, puts tool0 there
    again = s.workspace_positions(tcp[:64], torch.Generator().manual_seed(6))
    same = s.workspace_positions(tcp[:64], torch.Generator().manual_seed(6))
    assert torch.equal(again, same)  # the same pairs for the same seed (the evaluation's held-out set)

    def ratio(p):
        r, z = p[:, :2].norm(dim=-1), p[:, 2]
        band = (z >= 0.4) & (z <= 0.8)
        return float((band & (r >= 0.7) & (r <= 0.9)).sum()) / max(
            1.0, float((band & (r >= 0.3) & (r <= 0.5)).sum())
        )

    assert 1.4 < ratio(target) < 2.8, ratio(target)
