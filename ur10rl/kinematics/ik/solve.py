"""Singularity-aware inverse kinematics: the paper's Algorithm 1, batched over targets x guesses.

    res = solve_ik(kin, pos)                       # pos (*B, 3) m, controller Base frame
    res = solve_ik(kin, xz, plane="xz")            # the paper's setting: xz (*B, 2), y = 0
    res = solve_ik(kin, pos, orientation=rot)      # full pose: rot (*B, 3, 3) or rotation vector (*B, 3)
    res.q[res.ok]; res.reason_names()

Algorithm 1 solves from several initial guesses, keeps the solutions inside the joint limits that pass
mu >= mu_th, kappa <= kappa_th and sigma_min >= sigma_th, and returns the one with the largest mu, or
nothing. Here every target x guess is one row of a batch:

1. prechecks per target (NaN, off the plane, beyond reach, in the base column) give a reason at once;
2. the starts: ``guesses_deg`` (q1 relative to the target's azimuth) or, with ``seeding=analytic``,
   the best closed-form solutions (``analytic``), plus ``q_seed`` if given;
3. Levenberg-Marquardt on the kinematics API, dq = J^T (J J^T + lambda I)^-1 e, with Sugihara's
   damping lambda = |e|^2 + damping (no line search; robust far from the target and at singularities);
4. position targets leave three DoF free: steps along the gradient of log mu projected into the null
   space of the position Jacobian, the position correction in the same step, then a plain LM polish;
5. every candidate is re-verified from scratch (2 pi representative nearest ``q_seed`` or 0, joint
   limits, FK error, thresholds): only a candidate passing all of it is returned, so ok=True is
   never a wrong answer.

Solving is float64 whatever the kinematics dtype; results come back in the kinematics dtype.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from ur10rl.kinematics.chain import Kinematics, load_kinematics
from ur10rl.kinematics.ik.analytic import (
    analytic_seeds,
    base_column,
    position_reachable,
    rotvec_to_matrix,
    wrap_angle,
)
from ur10rl.kinematics.ik.config import IKConfig, IKReason, IKSeeding, ik_settings, load_ik_config

__all__ = ["IKCandidates", "IKConfig", "IKProblem", "IKReason", "IKResult", "IKSeeding", "ik_candidates"]
__all__ += ["ik_problem", "ik_settings", "initial_guesses", "load_ik_config", "select_best", "solve_ik"]
__all__ += ["verify_candidates"]

GROW, SHRINK = 1.2, 0.5  # bold-driver factors of the refinement gain


class IKResult(NamedTuple):
    """Per-target result of ``solve_ik``; (*B,) fields unless noted, in the kinematics dtype.

    Where ok is False, q is NaN; the metrics describe the best candidate inside the limits that
    failed the thresholds (BELOW_THRESHOLDS) and are NaN otherwise; position_error is the smallest
    error any candidate reached (NaN where a precheck failed).
    """

    q: Tensor  # (*B, 6) rad
    ok: Tensor  # bool
    reason: Tensor  # int64 IKReason codes
    manipulability: Tensor
    condition_number: Tensor
    sigma_min: Tensor
    position_error: Tensor  # m
    orientation_error: Tensor  # rad; 0 for position targets

    def reason_names(self) -> list[str]:
        """The reasons as names, flattened in row-major order."""
        return [IKReason(int(r)).name for r in self.reason.reshape(-1)]


class IKCandidates(NamedTuple):
    """Every verified start of a batch: (N, G, ...) over N flattened targets and G guesses.

    ``valid`` = converged and inside the limits and passing the thresholds and precheck OK.
    """

    q: Tensor
    position_error: Tensor
    orientation_error: Tensor
    manipulability: Tensor
    condition_number: Tensor
    sigma_min: Tensor
    converged: Tensor
    in_limits: Tensor
    valid: Tensor
    precheck: Tensor  # (N,) IKReason codes from the prechecks


class IKProblem(NamedTuple):
    """Checked targets flattened to N rows, float64, on the kinematics device.

    Rows that failed a precheck carry a stand-in target (the "ready" pose) so batches stay finite.
    """

    pos: Tensor  # (N, 3) m, Base frame
    rot: Tensor | None  # (N, 3, 3) or None for position targets
    seed: Tensor | None  # (N, 6) rad or None
    ref: Tensor  # (N, 6) rad: the 2 pi representatives are taken nearest to it (seed, else 0)
    precheck: Tensor  # (N,) IKReason codes
    batch: tuple[int, ...]


def _as_batch(name: str, x: object, tail: tuple[int, ...]) -> Tensor:
    """``x`` as float64 with shape (*B, *tail), or ValueError naming the argument."""
    want = f"(*B, {', '.join(map(str, tail))})"
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor of shape {want}, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if x.dim() < len(tail) or tuple(x.shape[x.dim() - len(tail) :]) != tail:
        raise ValueError(f"{name} must have shape {want}, got {tuple(x.shape)}")
    return x.to(torch.float64)


def ik_problem(
    kin: Kinematics,
    target_pos: Tensor,
    plane: str | None,
    orientation: Tensor | None,
    q_seed: Tensor | None,
    tol: float,
) -> IKProblem:
    """Check the arguments (ValueError for the whole call) and the targets (reason codes per row)."""
    if plane not in (None, "xz"):
        raise ValueError(f"plane must be None or 'xz', got {plane!r}")
    xz = plane == "xz" and isinstance(target_pos, Tensor) and target_pos.shape[-1:] == (2,)
    pos = _as_batch("target_pos", target_pos, (2,) if xz else (3,)).to(kin.device)
    if xz:
        pos = torch.stack([pos[..., 0], torch.zeros_like(pos[..., 0]), pos[..., 1]], -1)
    batch, dev = tuple(pos.shape[:-1]), kin.device
    pos = pos.reshape(-1, 3)
    n = pos.shape[0]
    bad = ~torch.isfinite(pos).all(-1)
    rot = seed = None
    if orientation is not None:
        shape = tuple(orientation.shape) if isinstance(orientation, Tensor) else ()
        tail = shape[len(batch) :]
        if tail not in ((3,), (3, 3)) or shape[: len(batch)] != batch:
            got = shape or type(orientation).__name__
            raise ValueError(f"orientation must be (*B, 3, 3) or (*B, 3) with *B = {batch}, got {got}")
        rot = _as_batch("orientation", orientation, tail).to(dev).reshape(n, *tail)
        rot = rotvec_to_matrix(rot) if tail == (3,) else rot
        bad |= ~torch.isfinite(rot).flatten(1).all(-1)
    if q_seed is not None:
        seed = _as_batch("q_seed", q_seed, (6,)).to(dev)
        if seed.dim() > 1 and tuple(seed.shape[:-1]) != batch:
            raise ValueError(f"q_seed must be (6,) or (*B, 6) with *B = {batch}, got {tuple(seed.shape)}")
        seed = seed.expand(*batch, 6).reshape(n, 6)
        bad |= ~torch.isfinite(seed).all(-1)
    safe = torch.where(bad.unsqueeze(-1), 0.5, pos)
    radius, top = base_column(kin)
    column = (torch.linalg.vector_norm(safe[:, :2], dim=-1) < radius) & (safe[:, 2] < top)
    reason = torch.zeros(n, dtype=torch.int64, device=dev)
    reason = torch.where(column, int(IKReason.IN_BASE_COLUMN), reason)
    reason = torch.where(~position_reachable(kin, safe), int(IKReason.OUT_OF_REACH), reason)
    if plane == "xz":
        reason = torch.where(pos[:, 1].abs() > tol, int(IKReason.OFF_PLANE), reason)
    reason = torch.where(bad, int(IKReason.INVALID_INPUT), reason)
    skip = reason != IKReason.OK
    ready = torch.tensor(kin.model.poses.get("ready", (0.0,) * 6), dtype=torch.float64, device=dev)
    ready_pose = kin.forward(ready)
    pos = torch.where(skip.unsqueeze(-1), ready_pose[:3, 3], pos)
    rot = None if rot is None else torch.where(skip[:, None, None], ready_pose[:3, :3], rot)
    seed = None if seed is None else torch.where(skip.unsqueeze(-1), ready, seed)
    ref = torch.zeros(n, 6, dtype=torch.float64, device=dev) if seed is None else seed
    return IKProblem(pos, rot, seed, ref, reason, batch)


def initial_guesses(kin: Kinematics, prob: IKProblem, cfg: IKConfig) -> Tensor:
    """Starting configurations (N, G, 6) in rad: fixed postures or closed-form seeds, then ``q_seed``."""
    if cfg.seeding is IKSeeding.analytic:
        q = analytic_seeds(kin, prob.pos, prob.rot, cfg.num_guesses, cfg.analytic_samples)
    else:
        rows = torch.tensor(cfg.guesses_deg[: cfg.num_guesses], dtype=torch.float64, device=kin.device)
        q = rows.deg2rad().unsqueeze(0).repeat(prob.pos.shape[0], 1, 1)
        q[..., 0] += torch.atan2(prob.pos[:, 1], prob.pos[:, 0]).unsqueeze(-1)
        q = wrap_angle(q)
    return q if prob.seed is None else torch.cat([q, prob.seed.unsqueeze(1)], 1)


def _rot_error(rot: Tensor, target: Tensor) -> Tensor:
    """Orientation error vector (*B, 3) (rad, Base frame) turning ``rot`` towards ``target``."""
    return 0.5 * torch.linalg.cross(rot, target, dim=-2).sum(-1)


def _into_limits(q: Tensor, ref: Tensor, q_min: Tensor, q_max: Tensor) -> Tensor:
    """The 2 pi representative of q nearest ``ref``, moved inside [q_min, q_max] where one exists."""
    q = ref + wrap_angle(q - ref)
    q = torch.where(q > q_max, q - 2.0 * math.pi, q)
    return torch.where(q < q_min, q + 2.0 * math.pi, q)


def _lm_step(jac: Tensor, err: Tensor, damping: float, bias: Tensor | None) -> Tensor:
    """dq (M, 6) = b + J^T (J J^T + lambda I)^-1 (e - J b), lambda = |e|^2 + damping (Sugihara)."""
    lam = (err * err).sum(-1) + damping
    rhs = err if bias is None else err - (jac @ bias.unsqueeze(-1)).squeeze(-1)
    a = jac @ jac.mT + lam[:, None, None] * torch.eye(jac.shape[-2], dtype=jac.dtype, device=jac.device)
    dq = (jac.mT @ torch.linalg.solve(a, rhs.unsqueeze(-1))).squeeze(-1)
    return dq if bias is None else dq + bias


def _clip(dq: Tensor, max_step: float) -> Tensor:
    return dq * (max_step / dq.abs().amax(-1, keepdim=True).clamp_min(max_step))


def _iterate(kin: Kinematics, q: Tensor, pos: Tensor, rot: Tensor | None, cfg: IKConfig) -> Tensor:
    """LM, null-space ascent of log mu (position targets), LM polish: q (M, 6) towards targets (M, 3)."""
    lo, hi = kin.q_min.double(), kin.q_max.double()
    mid = (lo + hi) / 2.0
    refine = cfg.refine_iterations if rot is None and cfg.refine_gain > 0 else 0
    gain = torch.full((q.shape[0], 1), cfg.refine_gain, dtype=q.dtype, device=q.device)
    last = torch.zeros_like(gain)
    for phase, count in (("lm", cfg.iterations), ("refine", refine), ("polish", cfg.polish_iterations)):
        for _ in range(count):
            pose, jac = kin.forward_and_jacobian(q)
            err = pos - pose[:, :3, 3]
            if rot is None:
                jac = jac[:, :3]
            else:
                err = torch.cat([err, _rot_error(pose[:, :3, :3], rot)], -1)
            if phase != "refine" and float(err.abs().amax()) < 1e-3 * cfg.tolerance:
                break  # every row is on its target (closed-form seeds start there)
            bias = None
            if phase == "refine":
                mu, grad = kin.module.manipulability_and_grad(q)
                mu = mu.unsqueeze(-1)
                # bold driver: a row whose mu rose takes longer steps, one whose mu fell shorter ones
                gain = torch.where(mu > last, gain * GROW, gain * SHRINK)
                last = mu
                bias = _clip(gain * grad / mu.clamp_min(1e-9), cfg.max_step)
            q = _into_limits(q + _clip(_lm_step(jac, err, cfg.damping, bias), cfg.max_step), mid, lo, hi)
    return q


def _rot_angle(rot: Tensor, target: Tensor) -> Tensor:
    """Angle (*B,) in rad between two rotation matrices."""
    cos = ((rot * target).sum((-1, -2)) - 1.0) / 2.0
    return torch.atan2(torch.linalg.vector_norm(_rot_error(rot, target), dim=-1), cos)


def verify_candidates(kin: Kinematics, q: Tensor, prob: IKProblem, cfg: IKConfig) -> IKCandidates:
    """Re-check solutions q (N, G, 6) from scratch: representative, limits, FK error, thresholds."""
    n, g = q.shape[:2]
    rep = lambda x: x.repeat_interleave(g, 0)  # noqa: E731
    lo, hi = kin.q_min.double(), kin.q_max.double()
    q = _into_limits(q.reshape(-1, 6).double(), rep(prob.ref), lo, hi)
    pose = kin.forward(q)
    pos_err = torch.linalg.vector_norm(pose[:, :3, 3] - rep(prob.pos), dim=-1)
    rot_err = torch.zeros_like(pos_err) if prob.rot is None else _rot_angle(pose[:, :3, :3], rep(prob.rot))
    mu, kappa, smin = kin.metrics(q)
    converged = (pos_err <= cfg.tolerance) & (rot_err <= cfg.rot_tolerance)
    in_limits = ((q >= lo) & (q <= hi)).all(-1)
    passes = (mu >= cfg.mu_th) & (kappa <= cfg.kappa_th) & (smin >= cfg.sigma_th)
    valid = converged & in_limits & passes & torch.isfinite(q).all(-1) & rep(prob.precheck == IKReason.OK)
    cols = (q, pos_err, rot_err, mu, kappa, smin, converged, in_limits, valid)
    return IKCandidates(*(x.reshape(n, g, *x.shape[1:]) for x in cols), prob.precheck)


def ik_candidates(
    kin: Kinematics, target_pos: Tensor, plane: str | None = None, orientation: Tensor | None = None,
    q_seed: Tensor | None = None, *, config: IKConfig | None = None, **overrides: object,
) -> tuple[IKCandidates, tuple[int, ...]]:  # fmt: skip
    """``solve_ik`` without the final choice: every verified start (N, G, ...) and the batch shape."""
    cfg = ik_settings(config, **overrides)
    if kin.dtype != torch.float64:
        kin = load_kinematics(kin.model, dtype=torch.float64, device=kin.device)
    prob = ik_problem(kin, target_pos, plane, orientation, q_seed, cfg.tolerance)
    q0 = initial_guesses(kin, prob, cfg)
    n, g = q0.shape[:2]
    rep = lambda x: None if x is None else x.repeat_interleave(g, 0)  # noqa: E731
    q = _iterate(kin, q0.reshape(-1, 6), rep(prob.pos), rep(prob.rot), cfg)
    return verify_candidates(kin, q.reshape(n, g, 6), prob, cfg), prob.batch


def select_best(cand: IKCandidates, batch: tuple[int, ...], dtype: torch.dtype) -> IKResult:
    """Algorithm 1, lines 14-18: the valid candidate with the largest mu per target, or a reason."""
    n = cand.q.shape[0]
    rows = torch.arange(n, device=cand.q.device)
    best = torch.where(cand.valid, cand.manipulability, -math.inf).argmax(-1)
    usable = cand.converged & cand.in_limits
    fallback = torch.where(usable, cand.manipulability, -math.inf).argmax(-1)
    ok = cand.valid.any(-1)
    reason = torch.full((n,), int(IKReason.BELOW_THRESHOLDS), dtype=torch.int64, device=cand.q.device)
    reason = torch.where(cand.converged.any(-1) & ~usable.any(-1), int(IKReason.JOINT_LIMITS), reason)
    reason = torch.where(~cand.converged.any(-1), int(IKReason.NOT_CONVERGED), reason)
    reason = torch.where(cand.precheck != IKReason.OK, cand.precheck, reason)
    reason = torch.where(ok, int(IKReason.OK), reason)
    pick = torch.where(ok, best, fallback)
    nan = torch.tensor(math.nan, dtype=torch.float64, device=cand.q.device)
    diag = ok | (reason == IKReason.BELOW_THRESHOLDS)
    out = [torch.where(ok.unsqueeze(-1), cand.q[rows, pick], nan)]
    out += [
        torch.where(diag, x[rows, pick], nan)
        for x in (cand.manipulability, cand.condition_number, cand.sigma_min)
    ]
    skip = cand.precheck != IKReason.OK
    pos_err = torch.where(ok, cand.position_error[rows, pick], cand.position_error.amin(-1))
    rot_err = torch.where(ok, cand.orientation_error[rows, pick], cand.orientation_error.amin(-1))
    out += [torch.where(skip, nan, pos_err), torch.where(skip, nan, rot_err)]
    q, mu, kappa, smin, pos_err, rot_err = (x.to(dtype).reshape((*batch, *x.shape[1:])) for x in out)
    return IKResult(q, ok.reshape(batch), reason.reshape(batch), mu, kappa, smin, pos_err, rot_err)


def solve_ik(
    kin: Kinematics,
    target_pos: Tensor,
    plane: str | None = None,
    orientation: Tensor | None = None,
    q_seed: Tensor | None = None,
    *,
    config: IKConfig | None = None,
    **thresholds: object,
) -> IKResult:
    """Singularity-aware IK (Algorithm 1) for a batch of targets.

    Args:
        kin: the arm (``load_kinematics``); its joint limits apply.
        target_pos: (*B, 3) tool0 positions in the controller Base frame (m); with ``plane="xz"``
            also (*B, 2) as (x, z).
        plane: None (3-D) or ``"xz"``: the paper's setting, targets on y = 0 (|y| > tolerance gives
            OFF_PLANE).
        orientation: None (position target) or the tool0 orientation in the Base frame, (*B, 3, 3)
            rotation matrices or (*B, 3) rotation vectors (rad, UR's rx ry rz).
        q_seed: None, (6,) or (*B, 6) current joints (rad): one more start, and the reference for the
            2 pi representative of each joint.
        config: an IKConfig; default ``conf/ik/default.yaml``.
        **thresholds: IKConfig fields to override (mu_th=..., kappa_th=..., num_guesses=...).

    Returns:
        IKResult with (*B,) fields. Per-target problems give ok=False and a reason, never an exception.

    Raises:
        ValueError: a wrong type or shape of an argument, or an unknown or bad setting.
    """
    cand, batch = ik_candidates(kin, target_pos, plane, orientation, q_seed, config=config, **thresholds)
    return select_best(cand, batch, kin.dtype)
