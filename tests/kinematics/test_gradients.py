"""Autograd through FK, the Jacobian and the metrics: correct on regular poses, finite at singular ones."""

from __future__ import annotations

import math

import pytest
import torch
from test_metrics import SINGULAR

from ur10rl.kinematics import load_kinematics


@pytest.fixture(params=["eigh", "poly"])
def kin(request):
    kin = load_kinematics("ur10", dtype=torch.float64)
    kin.module.poly_min_batch = 1 if request.param == "poly" else 10**9
    return kin


def regular_q(n: int = 4) -> torch.Tensor:
    g = torch.Generator().manual_seed(21)
    q = torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1
    q[:, 2] = q[:, 2].sign() * (0.6 + q[:, 2].abs())  # away from the elbow locus
    q[:, 4] = 1.2 + 0.3 * q[:, 4]  # away from the wrist locus
    return q


def test_gradcheck_metrics(kin):
    q = regular_q().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: tuple(kin.metrics(x)), (q,), eps=1e-6, atol=1e-5)


def test_gradcheck_forward_and_jacobian(kin):
    q = regular_q().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: kin.forward_and_jacobian(x), (q,), eps=1e-6, atol=1e-6)


def test_closed_form_manipulability_gradient_matches_autograd():
    kin = load_kinematics("ur10", dtype=torch.float64)
    q = (torch.rand(64, 6, dtype=torch.float64) * 2 - 1) * math.pi
    q.requires_grad_(True)
    mu, grad = kin.module.manipulability_and_grad(q)
    (auto,) = torch.autograd.grad(kin.metrics(q).manipulability.sum(), q)
    assert torch.allclose(grad, auto, atol=1e-12)
    assert torch.allclose(mu, kin.metrics(q).manipulability)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("name", sorted(SINGULAR))
def test_gradients_are_finite_at_singular_configurations(kin, dtype, name):
    kin = load_kinematics("ur10", dtype=dtype) if dtype == torch.float32 else kin
    q = torch.tensor(SINGULAR[name], dtype=dtype).repeat(2, 1).requires_grad_(True)
    m = kin.metrics(q)
    pose, jac = kin.forward_and_jacobian(q)
    loss = (
        m.manipulability.sum() + m.condition_number.log().sum() + m.sigma_min.sum() + jac.sum() + pose.sum()
    )
    (grad,) = torch.autograd.grad(loss, q)
    assert torch.all(torch.isfinite(grad))


def test_gradient_is_finite_with_repeated_singular_values(kin):
    # the ready pose turned about the base: the same singular values over a whole batch and,
    # at q2 = q3 = 0 with q5 = pi/2, a doubly degenerate spectrum in the wrist
    q = torch.tensor([[0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0]], dtype=torch.float64).repeat(3, 1)
    q[:, 0] = torch.tensor([0.0, 1.0, 2.0])
    q.requires_grad_(True)
    m = kin.metrics(q)
    (grad,) = torch.autograd.grad(sum(x.sum() for x in m), q)
    assert torch.all(torch.isfinite(grad))
