"""FK and Jacobian of both engines against the DH formula, finite differences and each other."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from dh_reference import dh_fk

from ur10rl.kinematics import load_kinematics

ROBOTS = ("ur10", "ur10e")


def random_q(n: int, seed: int = 0, dtype=torch.float64) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(n, 6, generator=g, dtype=dtype) * 2 - 1) * 2 * math.pi


@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("engine", ["analytic", "pk"])
def test_fk_matches_dh_formula(robot, engine):
    kin = load_kinematics(robot, dtype=torch.float64, engine=engine)
    q = random_q(200, seed=1)
    pose = kin.forward(q).numpy()
    ref = np.stack([dh_fk(qi, robot) for qi in q.numpy()])
    assert np.abs(pose[:, :3, 3] - ref[:, :3, 3]).max() <= 1e-6  # m
    assert np.abs(pose[:, :3, :3] - ref[:, :3, :3]).max() <= 1e-6
    assert np.array_equal(pose[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (200, 1)))


@pytest.mark.parametrize("engine", ["analytic", "pk"])
def test_position_is_the_pose_translation(engine):
    kin = load_kinematics("ur10", dtype=torch.float64, engine=engine)
    q = (torch.rand(3, 7, 6, dtype=torch.float64) * 2 - 1) * kin.q_max
    assert kin.position(q).shape == (3, 7, 3)
    assert torch.allclose(kin.position(q), kin.forward(q)[..., :3, 3], atol=1e-12)
    if engine == "analytic":
        scripted = torch.jit.script(kin.module)
        assert torch.allclose(scripted.position(q), kin.position(q), atol=1e-12)


def test_tool0_at_zero_matches_reference():
    kin = load_kinematics("ur10", dtype=torch.float64)
    p = kin.forward(torch.zeros(6))[:3, 3]
    # REFERENCE §1: (a2 + a3, -(d4 + d6), d1 - d5) in the Base frame
    assert torch.allclose(p, torch.tensor([-1.1843, -0.256141, 0.0116], dtype=torch.float64), atol=1e-9)


@pytest.mark.parametrize("robot", ROBOTS)
def test_jacobian_matches_finite_differences(robot):
    kin = load_kinematics(robot, dtype=torch.float64)
    q = random_q(20, seed=2)
    jac = kin.jacobian(q)
    h = 1e-6
    for j in range(6):
        dq = torch.zeros(6, dtype=torch.float64)
        dq[j] = h
        tp, tm = kin.forward(q + dq), kin.forward(q - dq)
        v = (tp[:, :3, 3] - tm[:, :3, 3]) / (2 * h)
        rdot = (tp[:, :3, :3] - tm[:, :3, :3]) / (2 * h)
        skew = rdot @ kin.forward(q)[:, :3, :3].mT  # [omega]_x = dR/dq R^T
        omega = torch.stack([skew[:, 2, 1], skew[:, 0, 2], skew[:, 1, 0]], -1)
        assert torch.allclose(jac[:, :3, j], v, atol=1e-7), f"linear column {j}"
        assert torch.allclose(jac[:, 3:, j], omega, atol=1e-7), f"angular column {j}"


@pytest.mark.parametrize("robot", ROBOTS)
def test_analytic_jacobian_matches_pytorch_kinematics(robot):
    q = random_q(300, seed=3)
    a = load_kinematics(robot, dtype=torch.float64).forward_and_jacobian(q)
    p = load_kinematics(robot, dtype=torch.float64, engine="pk").forward_and_jacobian(q)
    # pytorch-kinematics rounds URDF origins to float32 (REFERENCE §3): ~1e-7 m
    assert (a[0] - p[0]).abs().max() < 1e-6
    assert (a[1] - p[1]).abs().max() < 1e-6


def test_evaluate_is_forward_jacobian_and_metrics_in_one_pass():
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = random_q(40, seed=4)
    state = kin.evaluate(q)
    assert torch.equal(state.pose, kin.forward(q))
    assert torch.equal(state.jacobian, kin.jacobian(q))
    for got, want in zip(state.metrics, kin.metrics(q), strict=True):
        assert torch.equal(got, want)


def test_leading_batch_dims_and_single_configuration():
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = random_q(6, seed=5).reshape(2, 3, 6)
    assert kin.forward(q).shape == (2, 3, 4, 4)
    assert kin.jacobian(q).shape == (2, 3, 6, 6)
    m = kin.metrics(q)
    assert m.manipulability.shape == m.condition_number.shape == m.sigma_min.shape == (2, 3)
    assert kin.forward(q[0, 0]).shape == (4, 4)
    assert torch.allclose(kin.forward(q)[1, 2], kin.forward(q[1, 2]), atol=1e-12)


@pytest.mark.parametrize("bad", [torch.zeros(5), torch.zeros(3, 7), [0.0] * 6])
def test_bad_shapes_are_rejected_with_a_clear_error(bad):
    kin = load_kinematics("ur10")
    with pytest.raises((ValueError, TypeError), match=r"q must"):
        kin.forward(bad)


def test_float32_and_float64_agree():
    q = random_q(100, seed=6)
    k64 = load_kinematics("ur10", dtype=torch.float64)
    k32 = load_kinematics("ur10", dtype=torch.float32)
    assert k32.forward(q).dtype == torch.float32
    assert (k32.forward(q).double() - k64.forward(q)).abs().max() < 1e-5
    assert (k32.jacobian(q).double() - k64.jacobian(q)).abs().max() < 1e-5


def test_unknown_robot_and_engine_are_named_in_the_error():
    with pytest.raises(ValueError, match="ur5"):
        load_kinematics("ur5")
    with pytest.raises(ValueError, match="mujoco"):
        load_kinematics("ur10", engine="mujoco")


def test_torchscript_module_matches_eager():
    kin = load_kinematics("ur10", dtype=torch.float64)
    scripted = torch.jit.script(kin.module)
    for n in (3, 400):  # both metric solvers
        q = random_q(n, seed=7)
        for got, want in zip(scripted.evaluate(q), kin.module.evaluate(q), strict=True):
            assert torch.allclose(got, want, rtol=1e-12, atol=1e-12)
