"""Singularity metrics (paper eqs. 1-3) against SVD, the closed-form det J and REFERENCE §2's poses."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from dh_reference import closed_form_det, shoulder_singular_q
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.kinematics import KAPPA_MAX, load_kinematics, singularity_metrics
from ur10rl.kinematics.metrics import POLY_MIN_BATCH, capped_condition_number

DEG = math.pi / 180
SINGULAR = {
    "zero": [0.0] * 6,
    "ur_home": [0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0],
    "wrist_q5_0": [0.4, -1.0, 1.2, -0.7, 0.0, 0.3],
    "wrist_q5_pi": [0.4, -1.0, 1.2, -0.7, math.pi, 0.3],
    "elbow_q3_0": [0.4, -1.0, 0.0, -0.7, 1.3, 0.3],
    "shoulder": shoulder_singular_q().tolist(),
}


def random_q(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * 2 * math.pi


def near_singular_q(n: int, seed: int) -> torch.Tensor:
    """Random configurations pushed close to each kind of singular locus."""
    g = torch.Generator().manual_seed(seed)
    q = random_q(n, seed)
    k = n // 3
    q[:k, 2] = torch.randn(k, generator=g, dtype=torch.float64) * 1e-3  # elbow
    q[k : 2 * k, 4] = math.pi + torch.randn(k, generator=g, dtype=torch.float64) * 1e-3  # wrist
    return q


def svd_reference(jac: torch.Tensor):
    sv = np.linalg.svd(jac.numpy(), compute_uv=False)
    return sv.prod(-1), np.minimum(sv[:, 0] / sv[:, -1], KAPPA_MAX), sv[:, -1]


@pytest.mark.parametrize("robot", ["ur10", "ur10e"])
@pytest.mark.parametrize("n", [50, POLY_MIN_BATCH + 44])  # eigvalsh and characteristic-polynomial solvers
@pytest.mark.parametrize("sampler", [random_q, near_singular_q])
def test_metrics_match_numpy_svd(robot, n, sampler):
    kin = load_kinematics(robot, dtype=torch.float64)
    q = sampler(n, seed=11)
    m = kin.metrics(q)
    mu, kappa, smin = svd_reference(kin.jacobian(q))
    assert np.allclose(m.manipulability.numpy(), mu, rtol=1e-8, atol=1e-14)
    assert np.allclose(m.condition_number.numpy(), kappa, rtol=1e-5)
    # sigma_min is resolved down to ~1e-12 of sigma_max by both solvers
    assert np.allclose(m.sigma_min.numpy(), smin, rtol=1e-5, atol=1e-11)


@pytest.mark.parametrize("robot", ["ur10", "ur10e"])
def test_manipulability_is_the_closed_form_det(robot):
    q = near_singular_q(300, seed=12)
    want = np.abs([closed_form_det(qi, robot) for qi in q.numpy()])
    assert np.allclose(
        load_kinematics(robot, dtype=torch.float64).metrics(q).manipulability, want, atol=1e-15
    )
    # the generic path, on the pytorch-kinematics Jacobian, agrees too
    generic = singularity_metrics(load_kinematics(robot, dtype=torch.float64, engine="pk").jacobian(q))
    assert np.allclose(generic.manipulability.numpy(), want, rtol=1e-5, atol=1e-7)


def test_reference_regular_poses():
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = torch.tensor([[0, -90, 90, -90, -90, 0], [0, -60, 100, -130, -90, 0]], dtype=torch.float64) * DEG
    m = kin.metrics(q)
    # REFERENCE §2: w = 0.241, sigma_min = 0.319, cond 6.14; w = 0.297, sigma_min = 0.344, cond 5.76
    assert torch.allclose(m.manipulability, torch.tensor([0.241, 0.297], dtype=torch.float64), atol=5e-4)
    assert torch.allclose(m.sigma_min, torch.tensor([0.319, 0.344], dtype=torch.float64), atol=5e-4)
    assert torch.allclose(m.condition_number, torch.tensor([6.14, 5.76], dtype=torch.float64), atol=5e-3)


def test_maximum_manipulability_matches_reference():
    # REFERENCE §2: the UR10's largest manipulability is 0.3578 at |q3| ~ 72 deg, |s5| = 1
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = torch.zeros(181, 181, 6, dtype=torch.float64)
    q[..., 1] = torch.linspace(-math.pi, 0, 181).unsqueeze(-1)
    q[..., 2] = torch.linspace(0, math.pi, 181).unsqueeze(0)
    q[..., 3] = -math.pi / 2 - q[..., 1] - q[..., 2]  # keeps the s234 term at its extreme
    q[..., 4] = math.pi / 2
    mu = kin.metrics(q).manipulability
    assert abs(mu.max().item() - 0.3578) < 2e-3


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", sorted(SINGULAR))
@pytest.mark.parametrize("n", [1, POLY_MIN_BATCH])
def test_singular_fixtures_hit_the_ceiling(dtype, name, n):
    kin = load_kinematics("ur10", dtype=dtype)
    q = torch.tensor(SINGULAR[name], dtype=dtype).expand(n, 6)
    m = kin.metrics(q)
    assert torch.all(m.manipulability < 1e-6)
    assert torch.all(m.condition_number == KAPPA_MAX)
    assert torch.all(torch.isfinite(m.sigma_min)) and torch.all(m.sigma_min < 1e-5)


@pytest.mark.parametrize("n", [1, POLY_MIN_BATCH])
def test_scripted_kinematics_hit_the_ceiling_exactly(n):
    """The TorchScript module (what every export carries) keeps the exact cap on both solvers."""
    kin = load_kinematics("ur10", dtype=torch.float64)
    scripted = torch.jit.script(kin.module)
    q = torch.tensor([SINGULAR[k] for k in sorted(SINGULAR)], dtype=torch.float64).repeat(n, 1)
    assert torch.all(scripted.metrics(q)[1] == KAPPA_MAX)


@settings(max_examples=200, deadline=None)
@given(
    sigma_max=st.floats(1e-3, 1e3),
    ratio=st.floats(0.5, 2.0),
    dtype=st.sampled_from([torch.float32, torch.float64]),
)
def test_cap_is_exact_and_never_exceeded(sigma_max, ratio, dtype):
    """Where sigma_min * KAPPA_MAX <= sigma_max the result is KAPPA_MAX itself (a selection, not a
    rounded division); elsewhere it is the ratio, below the cap, with a finite gradient."""
    smax = torch.tensor([sigma_max], dtype=dtype)
    smin = (smax / (KAPPA_MAX * ratio)).requires_grad_(True)
    kappa = capped_condition_number(smax, smin, KAPPA_MAX)
    kappa.sum().backward()
    assert torch.isfinite(smin.grad).all()
    if bool(smin * KAPPA_MAX <= smax):
        assert kappa.item() == KAPPA_MAX
    else:
        assert kappa.item() <= KAPPA_MAX
        torch.testing.assert_close(
            kappa.detach(), smax / smin.detach(), rtol=4 * torch.finfo(dtype).eps, atol=0
        )
    assert capped_condition_number(smax, torch.zeros_like(smax), KAPPA_MAX).item() == KAPPA_MAX


def test_batched_equals_looped():
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = near_singular_q(POLY_MIN_BATCH + 10, seed=13)  # batched: polynomial solver; looped: eigvalsh
    batched = kin.metrics(q)
    looped = [kin.metrics(qi) for qi in q]
    for k in range(3):
        one_by_one = torch.stack([m[k] for m in looped])
        assert torch.allclose(batched[k], one_by_one, rtol=1e-7, atol=1e-12)


def test_float32_metrics_track_float64():
    q = random_q(POLY_MIN_BATCH + 50, seed=14)
    m64 = load_kinematics("ur10", dtype=torch.float64).metrics(q)
    m32 = load_kinematics("ur10", dtype=torch.float32).metrics(q.float())
    assert m32.condition_number.dtype == torch.float32
    regular = m64.condition_number < 1e3
    for k in range(3):
        assert torch.allclose(m32[k].double()[regular], m64[k][regular], rtol=1e-4, atol=1e-6)


def test_generic_metrics_reject_non_square():
    with pytest.raises(ValueError, match="square"):
        singularity_metrics(torch.zeros(2, 6, 7))
