"""The paper's reference path for Algorithm 1: ``scipy.optimize``, one target and one guess at a time.

The paper solves its IK "using scipy.optimize" from several initial configurations (section IV.A).
This does the same: for each target and each fixed guess (``IKConfig.guesses_deg``, always, whatever
``seeding`` says), ``scipy.optimize.minimize`` (L-BFGS-B, the joint limits as bounds) on the squared
position error (plus an orientation term for a pose target), with the analytic gradient from the
kinematics API, one configuration per call. There is no null-space refinement.

Checking the inputs, verifying the solutions and choosing among them are shared with the batched
solver (``ik_problem``, ``verify_candidates``, ``select_best``), so the two paths differ only in how
they solve. This is the baseline of ``scripts/bench_ik.py`` and a cross-check in the tests.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import minimize
from torch import Tensor

from ur10rl.kinematics.chain import Kinematics, load_kinematics
from ur10rl.kinematics.ik import (
    IKConfig,
    IKReason,
    IKResult,
    IKSeeding,
    ik_problem,
    ik_settings,
    initial_guesses,
    select_best,
    verify_candidates,
)

__all__ = ["solve_ik_scipy"]

#: Function evaluations allowed per (target, guess); L-BFGS-B needs ~20 on a reachable target.
MAX_NFEV = 200


def _solve_one(
    kin: Kinematics, q0: np.ndarray, pos: Tensor, rot: Tensor | None, bounds: list[tuple[float, float]]
) -> np.ndarray:
    """One bounded L-BFGS-B solve from q0 (6,) rad towards pos (3,) m (and rot (3, 3)).

    Objective |p - p*|^2 (m^2), plus 3 - tr(R*^T R) (~ angle^2, rad^2) for a pose, whose gradient
    is exact: 2 J_v^T (p - p*) - 2 J_w^T e with e = 0.5 sum_i r_i x r*_i.
    """

    def objective(q: np.ndarray) -> tuple[float, np.ndarray]:
        pose, jac = kin.forward_and_jacobian(torch.from_numpy(q))
        err = pose[:3, 3] - pos
        value, grad = err @ err, 2.0 * jac[:3].mT @ err
        if rot is not None:
            value = value + 3.0 - (pose[:3, :3] * rot).sum()
            grad = grad - jac[3:].mT @ torch.linalg.cross(pose[:3, :3], rot, dim=-2).sum(-1)
        return float(value), grad.numpy()

    opts = {"ftol": 1e-15, "gtol": 1e-12, "maxfun": MAX_NFEV}
    return minimize(objective, q0, jac=True, method="L-BFGS-B", bounds=bounds, options=opts).x


def solve_ik_scipy(
    kin: Kinematics,
    target_pos: Tensor,
    plane: str | None = None,
    orientation: Tensor | None = None,
    q_seed: Tensor | None = None,
    *,
    config: IKConfig | None = None,
    **thresholds: object,
) -> IKResult:
    """Algorithm 1 with ``scipy.optimize`` per target and guess; arguments and result as ``solve_ik``.

    Slow by design (one Python-level solve per target and guess): for comparison and tests.
    """
    cfg = ik_settings(config, **(thresholds | {"seeding": IKSeeding.guesses}))
    dtype = kin.dtype
    if kin.dtype != torch.float64 or kin.device.type != "cpu":
        kin = load_kinematics(kin.model, dtype=torch.float64, device="cpu")
    prob = ik_problem(kin, target_pos, plane, orientation, q_seed, cfg.tolerance)
    q = initial_guesses(kin, prob, cfg).clone()
    bounds = list(zip(kin.q_min.tolist(), kin.q_max.tolist(), strict=True))
    for i in torch.nonzero(prob.precheck == IKReason.OK).flatten().tolist():
        rot = None if prob.rot is None else prob.rot[i]
        for g in range(q.shape[1]):
            q[i, g] = torch.from_numpy(_solve_one(kin, q[i, g].numpy(), prob.pos[i], rot, bounds))
    return select_best(verify_candidates(kin, q, prob, cfg), prob.batch, dtype)
