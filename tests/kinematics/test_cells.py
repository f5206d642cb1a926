"""Singularity-free cells: an index that only changes where det J passes through zero."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.cells import SingularityCells


@pytest.fixture(scope="module", params=["ur10", "ur10e"])
def arm(request):
    kin = load_kinematics(request.param, dtype=torch.float64)
    return kin, SingularityCells(kin.model)


def _uniform(kin, n, seed):
    g = torch.Generator().manual_seed(seed)
    return kin.q_min + torch.rand(n, 6, generator=g, dtype=kin.dtype) * (kin.q_max - kin.q_min)


def test_det_j_factors_into_the_cell_quantities(arm):
    kin, cells = arm
    q = _uniform(kin, 2000, 0)
    a2, a3 = kin.model.a[1], kin.model.a[2]
    det = a2 * a3 * torch.sin(q[:, 2]) * torch.sin(q[:, 4]) * cells.shoulder_factor(q)
    assert torch.allclose(det.abs(), kin.metrics(q).manipulability, atol=1e-9)


def test_the_index_changes_only_where_a_factor_of_det_j_crosses_zero(arm):
    # small random steps everywhere in the limits: wherever the cell index differs across a step,
    # s3, s5 or g changed sign on it (with the elbow nearly folded the shoulder term's amplitude is
    # below d5 and the band count is not defined: there mu stays under Algorithm 5's mu_warning)
    kin, cells = arm
    a = _uniform(kin, 200_000, 1)
    b = a + (torch.rand(a.shape, generator=torch.Generator().manual_seed(2), dtype=a.dtype) - 0.5) * 0.05
    changed = ~cells.same(a, b)
    crossed = (
        (torch.floor(a[:, 2] / math.pi) != torch.floor(b[:, 2] / math.pi))
        | (torch.floor(a[:, 4] / math.pi) != torch.floor(b[:, 4] / math.pi))
        | (cells.shoulder_factor(a) * cells.shoulder_factor(b) <= 0)
    )
    a2, a3 = kin.model.a[1], kin.model.a[2]
    amplitude = torch.hypot(a2 + a3 * torch.cos(a[:, 2]), a3 * torch.sin(a[:, 2]))
    defined = amplitude > kin.model.d[4]
    assert int(changed.sum()) > 1000  # the steps do cross cells
    assert bool((crossed | ~changed | ~defined).all())
    assert kin.metrics(a[~defined]).manipulability.max() < 0.05


@settings(max_examples=50, deadline=None)
@given(turn=st.floats(-2 * math.pi, 2 * math.pi), wrist3=st.floats(-2 * math.pi, 2 * math.pi))
def test_base_and_wrist_3_never_change_the_cell(turn, wrist3):
    kin = load_kinematics("ur10", dtype=torch.float64)
    cells = SingularityCells(kin.model)
    q = _uniform(kin, 500, 3)
    moved = q.clone()
    moved[:, 0], moved[:, 5] = turn, wrist3
    assert bool(cells.same(q, moved).all())


def test_a_full_turn_of_the_shoulder_crosses_two_bands(arm):
    # g vanishes twice per turn of q2: the band index moves by two, its parity is the sign of g
    kin, cells = arm
    q = torch.tensor([[0.3, 0.0, 1.2, -0.7, 1.4, 0.0]], dtype=kin.dtype).repeat(721, 1)
    q[:, 1] = torch.linspace(-math.pi, math.pi, 721, dtype=kin.dtype)
    j = cells.index(q)[:, 2]
    assert int(j[-1] - j[0]) == 2
    assert bool(((j % 2 == 1) == (cells.shoulder_factor(q) > 0)).all())
    centre = cells.shoulder_centre(q[:, 2], j)
    at_centre = q.clone()
    at_centre[:, 1] = centre
    assert torch.equal(cells.index(at_centre), cells.index(q))


def _pairs(robot: str, n: int, in_cell: bool):
    from ur10rl.envs import make_env

    env = make_env(
        "kinematic", robot=robot, num_envs=n, seed=12345, task_overrides={"targets_in_start_cell": in_cell}
    )
    env.reset()
    return env.q.double().clone(), env.target.double().clone()


@pytest.mark.parametrize("robot", ["ur10", "ur10e"])
def test_reachable_finds_every_target_the_sampler_drew_from_the_start_cell(robot):
    """Ground truth: the in-cell sampler drew each target from a configuration of the start's cell that
    is NORMAL at rest and free of contact, so every one of them is reachable."""
    from ur10rl.kinematics.cells import reachable

    kin = load_kinematics(robot, dtype=torch.float64)
    q0, target = _pairs(robot, 128, in_cell=True)
    r = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, grid=24)
    assert bool(r.ok.all()), int((~r.ok).sum())


def test_every_goal_reachable_returns_is_in_the_cell_at_the_target_and_admissible():
    from ur10rl.kinematics.cells import reachable
    from ur10rl.kinematics.collision import CapsuleCollision

    kin = load_kinematics("ur10", dtype=torch.float64)
    cells = SingularityCells(kin.model)
    q0, target = _pairs("ur10", 256, in_cell=False)  # the first sampler: some targets of other cells
    far = torch.tensor([[3.0, 0.0, 0.5]], dtype=torch.float64)  # beyond reach
    q0, target = torch.cat([q0, q0[:1]]), torch.cat([target, far])
    r = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, clearance=0.005, grid=24)
    assert not bool(r.ok[-1]) and bool(torch.isnan(r.q[-1]).all())
    assert 0 < int((~r.ok).sum()) - 1 < 64 and bool(torch.isnan(r.q[~r.ok]).all())
    q, start = r.q[r.ok], q0[r.ok]
    assert torch.equal(r.cell, cells.index(q0))  # the start cell it reports
    assert bool(cells.same(q, start).all())
    fk = kin.forward(q)[..., :3, 3]
    assert float((fk - target[r.ok]).norm(dim=-1).max()) < 1e-9
    assert bool(((q >= kin.q_min) & (q <= kin.q_max)).all())
    mu, kappa, _ = kin.metrics(q)
    assert bool((mu >= 0.01).all()) and bool((kappa <= 100.0).all())
    assert bool((CapsuleCollision(kin.model).to(torch.float64).clearance(q) >= 0.005).all())
    again = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, clearance=0.005, grid=24)
    assert torch.equal(again.ok, r.ok)  # no random draw


def test_a_finer_grid_changes_almost_no_verdict():
    from ur10rl.kinematics.cells import reachable

    kin = load_kinematics("ur10", dtype=torch.float64)
    q0, target = _pairs("ur10", 256, in_cell=False)
    coarse = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, grid=24).ok
    fine = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, grid=48).ok
    assert int((coarse != fine).sum()) <= 3  # the two grids share no point


def test_reachable_names_bad_input():
    from ur10rl.kinematics.cells import reachable

    kin = load_kinematics("ur10", dtype=torch.float64)
    q0 = torch.zeros(2, 6, dtype=torch.float64)
    target = torch.tensor([[0.5, 0.2, 0.5], [float("nan"), 0.0, 0.5]], dtype=torch.float64)
    with pytest.raises(ValueError, match=r"non-finite start or target in rows \[1\]"):
        reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0)
    with pytest.raises(ValueError, match="q_start"):
        reachable(kin, q0[:, :5], target, min_mu=0.01, max_kappa=100.0)


@pytest.fixture(scope="module")
def nearest_case():
    """Pairs of the first sampler that ``reachable`` says no to, a few it says yes to, and their answers."""
    from ur10rl.kinematics.cells import nearest_reachable, reachable

    kin = load_kinematics("ur10", dtype=torch.float64)
    q0, target = _pairs("ur10", 256, in_cell=False)
    ok = reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0).ok
    pick = torch.cat([(~ok).nonzero().flatten()[:8], ok.nonzero().flatten()[:4]])
    q0, target = q0[pick], target[pick]
    near = nearest_reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, clearance=0.005)
    return kin, q0, target, near


def test_the_nearest_reachable_point_is_admissible_in_the_start_cell_and_the_target_where_reachable(
    nearest_case,
):
    from ur10rl.kinematics.cells import nearest_reachable
    from ur10rl.kinematics.collision import CapsuleCollision

    kin, q0, target, near = nearest_case
    no, yes = ~near.reach.ok, near.reach.ok
    assert int(no.sum()) == 8 and int(yes.sum()) == 4
    assert torch.equal(near.point[yes], target[yes]) and bool((near.distance[yes] == 0).all())
    assert bool((near.distance[no] > 0.0).all())
    q = near.q
    assert bool(SingularityCells(kin.model).same(q, q0).all())
    assert float((kin.position(q) - near.point).norm(dim=-1).max()) < 1e-9  # the point is q's FK
    assert bool(((q >= kin.q_min) & (q <= kin.q_max)).all())
    mu, kappa, _ = kin.metrics(q)
    assert bool((mu >= 0.01).all()) and bool((kappa <= 100.0).all())
    assert bool((CapsuleCollision(kin.model).to(torch.float64).clearance(q) >= 0.005).all())
    torch.testing.assert_close((near.point - target).norm(dim=-1), near.distance)
    again = nearest_reachable(kin, q0, target, min_mu=0.01, max_kappa=100.0, clearance=0.005)
    assert torch.equal(again.point, near.point)  # deterministic for a seed
    line = near.describe(int(no.nonzero()[0]))
    assert "unreachable from the start's singularity-free cell" in line and "nearest reachable point" in line


def test_no_admissible_configuration_of_the_cell_is_nearer_than_the_point_found(nearest_case):
    """The claim itself, against an independent draw: 2^17 configurations of each start's cell with
    other seeds, kept where admissible; none may be nearer the target than the answer (1 cm slack:
    the answer is sampled too, ``nearest_reachable``'s docstring)."""
    from ur10rl.kinematics.cells import nearest_reachable

    kin, q0, target, near = nearest_case
    no = ~near.reach.ok
    other = nearest_reachable(
        kin, q0[no], target[no], min_mu=0.01, max_kappa=100.0, clearance=0.005, samples=1 << 17,
        local=1, seed=7, reference=True,
    )  # fmt: skip
    assert bool((near.distance[no] <= other.distance + 0.01).all()), near.distance[no] - other.distance


def test_nearest_reachable_names_bad_input():
    from ur10rl.kinematics.cells import nearest_reachable

    kin = load_kinematics("ur10", dtype=torch.float64)
    with pytest.raises(ValueError, match="q_start"):
        nearest_reachable(
            kin, torch.zeros(1, 5), torch.zeros(1, 3), min_mu=0.01, max_kappa=100.0, reference=True
        )
