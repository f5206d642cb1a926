"""Closed-form UR IK against the independent NumPy DH chain (tests/kinematics/dh_reference.py)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import torch
from dh_reference import DH, closed_form_det, dh_fk
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.ik.analytic import (
    analytic_seeds,
    base_column,
    ik_pose,
    ik_position,
    position_reachable,
    rotvec_to_matrix,
    wrap_angle,
)


@pytest.fixture(scope="module", params=["ur10", "ur10e"])
def kin(request):
    return load_kinematics(request.param, dtype=torch.float64)


def _random_q(n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    return (torch.rand(n, 6, generator=gen, dtype=torch.float64) * 2 - 1) * math.pi


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)


def test_pose_solutions_reproduce_the_pose_and_contain_the_source(kin):
    q = _random_q(200, 0)
    poses = np.stack([dh_fk(x, kin.model.name) for x in q.numpy()])
    sol = ik_pose(kin, torch.from_numpy(poses))
    assert sol.q.shape == (200, 8, 6) and sol.valid.shape == (200, 8)
    for i in range(200):
        for s in np.flatnonzero(sol.valid[i].numpy()):
            assert np.abs(dh_fk(sol.q[i, s].numpy(), kin.model.name) - poses[i]).max() < 1e-9
        found = _angle_diff(sol.q[i][sol.valid[i]].numpy(), q[i].numpy()).max(-1).min()
        assert found < 1e-7


def test_pose_on_the_wrist_singularity(kin):
    q = np.array([0.3, -1.2, 1.1, -0.7, 0.0, 0.4])  # q5 = 0: only q4 + q6 is determined
    pose = dh_fk(q, kin.model.name)
    sol = ik_pose(kin, torch.from_numpy(pose))
    assert bool(sol.valid.any())
    for s in np.flatnonzero(sol.valid.numpy()):
        assert np.abs(dh_fk(sol.q[s].numpy(), kin.model.name) - pose).max() < 1e-9


def test_unreachable_pose_has_no_solution(kin):
    pose = np.eye(4)
    pose[:3, 3] = [2.0, 0.0, 0.5]
    assert not bool(ik_pose(kin, torch.from_numpy(pose)).valid.any())


@settings(max_examples=40, deadline=None)
@given(
    q=st.lists(st.floats(-math.pi, math.pi), min_size=6, max_size=6),
    q5=st.floats(-math.pi, math.pi),
    phi=st.floats(-math.pi, math.pi),
)
def test_position_self_motion_reaches_the_target_with_the_free_angles(q, q5, phi):
    kin = load_kinematics("ur10", dtype=torch.float64)
    target = dh_fk(np.array(q))[:3, 3]
    sol = ik_position(
        kin,
        torch.from_numpy(target),
        torch.tensor([q5], dtype=torch.float64),
        torch.tensor([phi], dtype=torch.float64),
    )
    assert sol.q.shape == (4, 6)
    for s in np.flatnonzero(sol.valid.numpy()):
        qs = sol.q[s].numpy()
        assert np.linalg.norm(dh_fk(qs)[:3, 3] - target) < 1e-9
        assert _angle_diff(qs[4], q5) < 1e-9
        assert _angle_diff(qs[1] + qs[2] + qs[3], phi) < 1e-9


def test_position_self_motion_covers_the_source_configuration(kin):
    q = _random_q(50, 1)
    target = kin.forward(q)[:, :3, 3]
    sol = ik_position(kin, target, q[:, 4:5], (q[:, 1] + q[:, 2] + q[:, 3]).unsqueeze(-1))
    match = _angle_diff(sol.q[..., :5].numpy(), q[:, None, :5].numpy()).max(-1)
    assert (np.nan_to_num(match, nan=9.0).min(-1) < 1e-7).all()


def test_analytic_seeds_are_on_target_and_ranked_by_mu(kin):
    q = _random_q(20, 4)
    target = kin.forward(q)[:, :3, 3]
    seeds = analytic_seeds(kin, target, None, num=5, samples=32)
    assert seeds.shape == (20, 5, 6)
    name = kin.model.name
    for i in range(20):
        err = [np.linalg.norm(dh_fk(s, name)[:3, 3] - target[i].numpy()) for s in seeds[i].numpy()]
        mus = [abs(closed_form_det(s, name)) for s in seeds[i].numpy()]
        assert max(err) < 1e-9
        assert all(a >= b - 1e-12 for a, b in itertools.pairwise(mus))  # elbow twins tie
    poses = kin.forward(q)
    seeds = analytic_seeds(kin, poses[:, :3, 3], poses[:, :3, :3], num=5, samples=32)
    assert seeds.shape == (20, 8, 6)


def test_reachability_has_no_false_negatives_and_rejects_far_and_axis_points(kin):
    q = _random_q(20000, 2)
    pos = kin.forward(q)[:, :3, 3]
    assert bool(position_reachable(kin, pos).all())
    d = DH[kin.model.name]
    shoulder = np.array([0.0, 0.0, d["d"][0]])
    # the farthest tool0 point: stretched arm plus the wrist offsets; random samples stay inside it
    reach = np.linalg.norm(pos.numpy() - shoulder, axis=-1).max()
    far = torch.tensor(
        [[reach + 0.05, 0.0, d["d"][0]], [0.0, reach + 0.05, d["d"][0]], [0, 0, d["d"][0] + 1.5]]
    )
    axis = torch.tensor([[0.0, 0.0, 0.6], [0.01, -0.01, -0.3]])  # closer to axis 1 than d4 - d6
    assert not bool(position_reachable(kin, far.double()).any())
    assert not bool(position_reachable(kin, axis.double()).any())


def test_base_column_comes_from_the_robot_geometry(kin):
    g = kin.model.geometry
    radius, top = base_column(kin)
    assert radius == pytest.approx(max(g["base_radius"], g["shoulder_radius"]) + g["wrist_radius"])
    assert top == pytest.approx(DH[kin.model.name]["d"][0] + g["shoulder_radius"] + g["wrist_radius"])


def test_rotation_vectors_match_scipy():
    v = np.random.default_rng(3).normal(size=(100, 3)) * 1.5
    v[0] = 0.0
    ours = rotvec_to_matrix(torch.from_numpy(v)).numpy()
    assert np.abs(ours - Rotation.from_rotvec(v).as_matrix()).max() < 1e-12


def test_wrap_angle_range():
    x = torch.linspace(-20.0, 20.0, 1001, dtype=torch.float64)
    w = wrap_angle(x)
    assert bool(((w > -math.pi) & (w <= math.pi)).all())
    assert torch.allclose(torch.sin(w), torch.sin(x)) and torch.allclose(torch.cos(w), torch.cos(x))
