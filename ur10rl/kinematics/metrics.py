"""Singularity metrics of a Jacobian: the paper's equations (1)-(3), finite everywhere.

    mu    = sqrt(det(J J^T))  (= |det J| for the square 6x6 Jacobian)       (1)
    kappa = sigma_max / sigma_min, capped at KAPPA_MAX                         (2)
    sigma_min = the smallest singular value                                    (3)

All of it works on the Gram matrix M = J^T J (eigenvalues sigma_i^2) in float64, whatever the
input dtype, so float32 callers still resolve condition numbers in the thousands. Two solvers:

* ``eigh``: LAPACK ``eigvalsh`` of M. Cheapest for small batches (one call, ~10 us).
* ``poly``: the extreme roots of M's characteristic polynomial by Newton's method, in elementwise
  tensor ops. LAPACK costs ~1.5 us per 6x6 matrix on a CPU; this costs a fraction of that on large
  batches. Its coefficients e1..e4 come from the power sums tr(M^k), e5 = ||adj J||_F^2 and
  e6 = det(J)^2 from the caller (exact at singular loci). Newton from below the smallest root and
  from above the largest converges monotonically (the polynomial has only real, non-negative roots).

In both, sigma_min is refined as mu / (sigma_2 ... sigma_6) when that is more accurate than
sqrt(lambda_min) (lambda_min's absolute error is eps * lambda_max), and gradients are finite at
singular and repeated-eigenvalue configurations: eigvalsh's gradient needs no eigenvalue gaps,
square roots are floored, and the condition number is capped.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

__all__ = [
    "KAPPA_MAX",
    "Metrics",
    "capped_condition_number",
    "charpoly_metrics",
    "gram_metrics_eigh",
    "singularity_metrics",
]

#: Ceiling of the condition number. Beyond it the smallest singular value is below float32 noise
#: (sigma_max ~ 2, so sigma_min < 2e-6); the paper's emergency threshold is 500.
KAPPA_MAX = 1.0e6
#: Batch size from which ``gram_metrics(method="auto")`` switches from ``eigh`` to ``poly``.
POLY_MIN_BATCH = 256


class Metrics(NamedTuple):
    """Singularity metrics, each (*B,) in the Jacobian's dtype (unscaled J: m and rad)."""

    manipulability: Tensor
    condition_number: Tensor
    sigma_min: Tensor


def capped_condition_number(sigma_max: Tensor, sigma_min: Tensor, kappa_max: float) -> Tensor:
    """kappa = sigma_max / sigma_min (*B,), exactly ``kappa_max`` wherever sigma_min * kappa_max <= sigma_max.

    The cap is a selection, not the result of a division: sigma_max / (sigma_max / kappa_max)
    rounds to one ulp either side of kappa_max depending on the CPU's LAPACK, so ``kappa ==
    KAPPA_MAX`` holds at every singular configuration on every machine. The denominator is the
    cap's where capped, so the gradient stays finite (zero there) at sigma_min = 0.
    """
    capped = sigma_min * kappa_max <= sigma_max
    denominator = torch.where(capped, sigma_max / kappa_max, sigma_min)
    ratio = (sigma_max / denominator).clamp(max=kappa_max)
    return torch.where(capped, torch.full_like(ratio, kappa_max), ratio)


def gram_metrics_eigh(gram: Tensor, mu: Tensor, kappa_max: float) -> tuple[Tensor, Tensor, Tensor]:
    """(mu, kappa, sigma_min) from M = J^T J (*B, 6, 6) and |det J| (*B,), via eigvalsh."""
    lam = torch.linalg.eigvalsh(gram).clamp_min(0.0)
    sigma = torch.sqrt(lam.clamp_min(1.0e-30))
    sigma_max = sigma[..., -1]
    # mu / (sigma_2..sigma_6) keeps relative accuracy when lambda_min drowns in rounding noise
    # (absolute error eps * lambda_max); capped by sigma_2, and used only where lambda_min is small.
    from_det = mu / torch.prod(sigma[..., 1:], -1).clamp_min(1.0e-30)
    sigma_min = torch.minimum(from_det, sigma[..., 1])
    sigma_min = torch.where(lam[..., 0] > 1e-6 * lam[..., -1], sigma[..., 0], sigma_min)
    kappa = capped_condition_number(sigma_max, sigma_min, kappa_max)
    return mu, kappa, sigma_min


def _charpoly_step(x: Tensor, e: list[Tensor]) -> Tensor:
    """One Newton step on p(x) = x^6 - e1 x^5 + e2 x^4 - e3 x^3 + e4 x^2 - e5 x + e6 (Horner)."""
    p = x - e[0]
    dp = torch.ones_like(x)
    for k in range(1, 6):
        coeff = e[k] if k % 2 == 1 else -e[k]
        dp = torch.addcmul(p, dp, x)
        p = torch.addcmul(coeff, p, x)
    safe = dp.abs() > 1.0e-30
    return torch.where(safe, x - p / torch.where(safe, dp, torch.ones_like(dp)), x)


def charpoly_metrics(
    power_sums: list[Tensor], e5: Tensor, mu: Tensor, kappa_max: float
) -> tuple[Tensor, Tensor, Tensor]:
    """(mu, kappa, sigma_min), each (N,), from tr(M^k) for k = 1..4, e5 = ||adj J||_F^2 and |det J|.

    M = J^T J; its characteristic polynomial is x^6 - e1 x^5 + ... - e5 x + e6. e1..e4 follow
    from the power sums by Newton's identities; e6 = det(J)^2. The extreme roots are found by Newton's
    method from the harmonic lower bound e6 / e5 and the upper bound tr(M^4)^(1/4); one last
    differentiable step gives the implicit-function gradient. All (N,) rows, float64.
    """
    p1, p2, p3, p4 = power_sums[0], power_sums[1], power_sums[2], power_sums[3]
    e1 = p1
    e2 = (e1 * p1 - p2) / 2.0
    e3 = (e2 * p1 - e1 * p2 + p3) / 3.0
    e4 = (e3 * p1 - e2 * p2 + e1 * p3 - p4) / 4.0
    e6 = mu * mu
    coeffs = [e1, e2, e3, e4, e5, e6]
    frozen = [c.detach() for c in coeffs]
    lo = e6 / e5.clamp_min(1.0e-30)
    hi = p4.clamp_min(0.0) ** 0.25
    x = torch.stack([lo, hi], 0).detach()
    for _ in range(14):  # quadratic convergence; 14 steps also take a double root to ~1e-4
        x = _charpoly_step(x, frozen)
    x = _charpoly_step(x, coeffs)
    # e5 and e6 are exact, so the smallest root keeps its relative accuracy near singularities
    lam_min = x[0].clamp_min(0.0)
    sigma_max = torch.sqrt(x[1].clamp_min(1.0e-30))
    sigma_min = torch.sqrt(lam_min.clamp_min(1.0e-30))
    sigma_min = torch.where(lam_min > 0.0, sigma_min, torch.zeros_like(sigma_min))
    kappa = capped_condition_number(sigma_max, sigma_min, kappa_max)
    return mu, kappa, sigma_min


def singularity_metrics(jacobian: Tensor) -> Metrics:
    """Metrics of any square Jacobian (*B, n, n), e.g. one from pytorch-kinematics.

    mu is |det J| (LU); kappa and sigma_min come from ``eigvalsh`` of J^T J in float64.
    """
    if jacobian.shape[-1] != jacobian.shape[-2]:
        raise ValueError(f"singularity_metrics needs a square Jacobian, got shape {tuple(jacobian.shape)}")
    jac = jacobian.double()
    mu = torch.linalg.det(jac).abs()
    mu, kappa, smin = gram_metrics_eigh(jac.mT @ jac, mu, KAPPA_MAX)
    dtype = jacobian.dtype
    return Metrics(mu.to(dtype), kappa.to(dtype), smin.to(dtype))
