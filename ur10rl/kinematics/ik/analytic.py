"""Closed-form inverse kinematics of the UR arms: the 8 solutions of a pose, the self-motion of a position.

The UR structure (joints 2-4 parallel, wrist offsets d4, d5, d6) decouples. Written in the *arm plane
frame* (the Base frame turned by q1 about z, as in ``analytic.py``), with phi = q2 + q3 + q4:

* the wrist-3 origin o5 = p - d6 z6 lies at plane y = -d4, which fixes q1 (two roots);
* the tool axis has plane y = -cos q5, which fixes q5 (two roots);
* the tool x/y axes have plane y = -s5 c6 and s5 s6, which fix q6; z6 (or x6 on the wrist singularity)
  fixes phi;
* the wrist point o4 = o5 - d5 (sin phi, 0, -cos phi) leaves a planar two-link arm (a2, a3) for q2 and
  q3 (two roots), and q4 = phi - q2 - q3.

A position target leaves q5 and phi free (q6 does not move tool0, which sits on axis 6): for each
(q5, phi) the plane y of p is -(d4 + d6 cos q5), which fixes q1, and the rest is the same two-link arm.
``ik_position`` maps that 2-D self-motion manifold (x 4 branches); the singularity metrics depend on
(q2..q5) only, so it gives the best achievable metrics of a target by sampling two angles.

Also here, as the IK's closed-form helpers: ``analytic_seeds`` (starts for ``solve_ik``),
``position_reachable`` and ``base_column`` (its prechecks), ``rotvec_to_matrix`` (UR's rx, ry, rz).
Everything is batched, float64, in the UR controller Base frame; angles come out in (-pi, pi].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from ur10rl.kinematics.chain import Kinematics

__all__ = [
    "AnalyticIK",
    "analytic_seeds",
    "base_column",
    "ik_pose",
    "ik_position",
    "position_reachable",
    "rotvec_to_matrix",
    "wrap_angle",
]

#: Slack on |cos q3| <= 1 and rho >= d4 that absorbs rounding on the boundary of the workspace.
_EDGE = 1.0e-9


class _DH(NamedTuple):
    d1: float
    d4: float
    d5: float
    d6: float
    a2: float
    a3: float


def _dh(kin: Kinematics) -> _DH:
    """The six non-zero DH parameters of the UR structure (m), from ``kin.model``."""
    d, a = kin.model.d, kin.model.a
    return _DH(d[0], d[3], d[4], d[5], a[1], a[2])


class AnalyticIK(NamedTuple):
    """Closed-form solutions.

    Attributes:
        q: (*B, S, 6) joint angles in rad, wrapped to (-pi, pi]; NaN where invalid.
        valid: (*B, S) bool, the branch exists (target inside its workspace).
    """

    q: Tensor
    valid: Tensor


def wrap_angle(x: Tensor) -> Tensor:
    """Angles wrapped to (-pi, pi], elementwise."""
    return x - 2.0 * math.pi * torch.ceil((x - math.pi) / (2.0 * math.pi))


def _two_link(kin: Kinematics, wx: Tensor, wz: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Planar arm (a2, a3) from the shoulder to the wrist point (wx, wz - d1) in the arm plane.

    Returns q2 (..., 2), q3 (..., 2) for elbow sign (+, -) and the validity (..., 2).
    """
    m = _dh(kin)
    z = wz - m.d1
    c3 = (wx * wx + z * z - m.a2 * m.a2 - m.a3 * m.a3) / (2.0 * m.a2 * m.a3)
    ok = c3.abs() <= 1.0 + _EDGE
    q3 = torch.acos(c3.clamp(-1.0, 1.0))
    q3 = torch.stack([q3, -q3], -1)
    s3, c3c = torch.sin(q3), torch.cos(q3)
    q2 = torch.atan2(z, wx).unsqueeze(-1) - torch.atan2(m.a3 * s3, m.a2 + m.a3 * c3c)
    return q2, q3, ok.unsqueeze(-1).expand_as(q3)


def ik_pose(kin: Kinematics, pose: Tensor) -> AnalyticIK:
    """All 8 solutions of a tool0 pose (shoulder x wrist x elbow branches).

    Args:
        kin: the arm.
        pose: (*B, 4, 4) homogeneous tool0 pose in the controller Base frame (m).

    Returns:
        q (*B, 8, 6) and valid (*B, 8). Joint limits are not applied (the caller picks a 2 pi
        representative inside them). On the wrist singularity (sin q5 = 0) q6 is set to 0.
    """
    m = _dh(kin)
    pose = pose.double()
    rot, p = pose[..., :3, :3], pose[..., :3, 3]
    x6, y6, z6 = rot[..., 0], rot[..., 1], rot[..., 2]
    o5 = p - m.d6 * z6
    rho = torch.linalg.vector_norm(o5[..., :2], dim=-1)
    ok1 = rho >= m.d4 - _EDGE
    asn = torch.asin((m.d4 / rho.clamp_min(m.d4)).clamp(-1.0, 1.0))
    psi = torch.atan2(o5[..., 1], o5[..., 0])
    q1 = torch.stack([psi + asn, psi + math.pi - asn], -1)  # (*B, 2)
    s1, c1 = torch.sin(q1), torch.cos(q1)

    def plane(v: Tensor) -> tuple[Tensor, Tensor, Tensor]:  # (*B, 3) -> plane-frame x, y, z, each (*B, 2)
        vx, vy, vz = v[..., 0:1], v[..., 1:2], v[..., 2:3]
        return c1 * vx + s1 * vy, c1 * vy - s1 * vx, vz.expand_as(c1)

    zx, zy, zz = plane(z6)
    q5a = torch.acos((-zy).clamp(-1.0, 1.0))
    q5 = torch.stack([q5a, -q5a], -1)  # (*B, 2 shoulder, 2 wrist)
    s5 = torch.sin(q5)
    regular = s5.abs() > 1.0e-9
    s5safe = torch.where(regular, s5, torch.ones_like(s5))
    _, x6y, _ = plane(x6)
    _, y6y, _ = plane(y6)
    q6 = torch.where(regular, torch.atan2(y6y.unsqueeze(-1) / s5safe, -x6y.unsqueeze(-1) / s5safe), 0.0)
    # phi from z5 = (-s5 c234, -c5, -s5 s234); on the wrist singularity from x6 = (c5 c234, ., c5 s234)
    x6x, _, x6z = plane(x6)
    c5 = torch.cos(q5)
    phi = torch.where(
        regular,
        torch.atan2(-zz.unsqueeze(-1) / s5safe, -zx.unsqueeze(-1) / s5safe),
        torch.atan2(x6z.unsqueeze(-1) * c5, x6x.unsqueeze(-1) * c5),
    )
    o5x, _, o5z = plane(o5)
    wx = o5x.unsqueeze(-1) - m.d5 * torch.sin(phi)
    wz = o5z.unsqueeze(-1) + m.d5 * torch.cos(phi)
    q2, q3, ok3 = _two_link(kin, wx, wz)  # (*B, 2, 2, 2)
    q4 = phi.unsqueeze(-1) - q2 - q3
    shape = q2.shape
    q = torch.stack(
        [
            q1[..., :, None, None].expand(shape),
            q2,
            q3,
            q4,
            q5.unsqueeze(-1).expand(shape),
            q6.unsqueeze(-1).expand(shape),
        ],
        -1,
    )
    valid = ok3 & ok1[..., None, None, None]
    batch = pose.shape[:-2]
    q = wrap_angle(q.reshape(*batch, 8, 6))
    valid = valid.reshape(*batch, 8) & torch.isfinite(q).all(-1)
    return AnalyticIK(torch.where(valid.unsqueeze(-1), q, torch.nan), valid)


def _self_motion(
    kin: Kinematics, pos: Tensor, q5: Tensor, phi: Tensor
) -> tuple[list[Tensor], Tensor, Tensor]:
    """Joint angles q1..q6 (each (*B, K, 2, 2), not wrapped), validity and |det J| of ``ik_position``."""
    m = _dh(kin)
    pos = pos.double()
    q5 = torch.broadcast_to(q5.double(), pos.shape[:-1] + q5.shape[-1:])
    phi = torch.broadcast_to(phi.double(), q5.shape)
    s5, c5 = torch.sin(q5), torch.cos(q5)
    h = m.d4 + m.d6 * c5  # tool0 sits at plane y = -h
    px, py, pz = pos[..., 0:1], pos[..., 1:2], pos[..., 2:3]
    rho = torch.sqrt(px * px + py * py)
    ok1 = rho >= h.abs() - _EDGE
    asn = torch.asin((h / torch.maximum(rho, h.abs()).clamp_min(1e-12)).clamp(-1.0, 1.0))
    theta = torch.atan2(py, px)
    q1 = torch.stack([theta + asn, theta + math.pi - asn], -1)  # (*B, K, 2)
    s1, c1 = torch.sin(q1), torch.cos(q1)
    big_x = c1 * px.unsqueeze(-1) + s1 * py.unsqueeze(-1)
    sphi, cphi = torch.sin(phi).unsqueeze(-1), torch.cos(phi).unsqueeze(-1)
    s5e = s5.unsqueeze(-1)
    wx = big_x - m.d5 * sphi + m.d6 * s5e * cphi
    wz = pz.unsqueeze(-1) + m.d5 * cphi + m.d6 * s5e * sphi
    q2, q3, ok3 = _two_link(kin, wx, wz)  # (*B, K, 2, 2)
    shape = q2.shape
    # det J = a2 a3 s3 s5 (a2 c2 + a3 c23 + d5 s234), and a2 c2 + a3 c23 = wx on the solution
    mu = (m.a2 * m.a3 * torch.sin(q3) * (s5e * (wx + m.d5 * sphi)).unsqueeze(-1)).abs()
    parts = [q1.unsqueeze(-1).expand(shape), q2, q3, phi[..., None, None] - q2 - q3]
    parts += [q5[..., None, None].expand(shape), torch.zeros_like(q2)]
    return parts, ok3 & ok1[..., None, None].expand(shape), mu


def ik_position(kin: Kinematics, pos: Tensor, q5: Tensor, phi: Tensor) -> AnalyticIK:
    """Configurations placing tool0 at a position, for given free angles q5 and phi = q2 + q3 + q4.

    Args:
        kin: the arm.
        pos: (*B, 3) tool0 position in the controller Base frame (m).
        q5: (*B, K) or (K,) wrist-2 angles (rad).
        phi: same shape as q5, the sum q2 + q3 + q4 (rad): the tilt of the wrist in the arm plane.

    Returns:
        q (*B, K * 4, 6) and valid (*B, K * 4): for each (q5, phi) the shoulder (2) x elbow (2)
        branches; q6 = 0 (it does not move tool0 and does not change the metrics).
    """
    parts, valid, _ = _self_motion(kin, pos, q5, phi)
    s = valid.shape[-3] * 4
    q = wrap_angle(torch.stack(parts, -1).reshape(*valid.shape[:-3], s, 6))
    valid = valid.reshape(*valid.shape[:-3], s) & torch.isfinite(q).all(-1)
    return AnalyticIK(torch.where(valid.unsqueeze(-1), q, torch.nan), valid)


def position_reachable(kin: Kinematics, pos: Tensor, slack: float = 1.0e-6, n: int = 257) -> Tensor:
    """Whether some configuration puts tool0 at ``pos`` (*B, 3) in the Base frame; (*B,) bool.

    For a wrist angle q5 tool0 lies at plane y = -(d4 + d6 cos q5) and at planar distance
    |a2| + |a3| + sqrt(d5^2 + (d6 sin q5)^2) at most from the shoulder (and at least the folded
    remainder), so the target is reachable iff some q5 satisfies both. cos q5 is sampled on ``n``
    points and the conditions get ``slack`` (m) plus twice the sampling error, so the test is
    conservative: it never rejects a reachable target; the solver settles the few it lets through
    on the boundary.
    Joint limits are not applied (the UR's span a full turn per joint).
    """
    m = _dh(kin)
    pos = pos.double()
    c5 = torch.linspace(-1.0, 1.0, n, dtype=torch.float64, device=pos.device)
    s5 = torch.sqrt((1.0 - c5 * c5).clamp_min(0.0))
    h = m.d4 + m.d6 * c5
    w = torch.sqrt(m.d5 * m.d5 + (m.d6 * s5) ** 2)
    reach_max = abs(m.a2) + abs(m.a3) + w
    reach_min = (abs(abs(m.a2) - abs(m.a3)) - w).clamp_min(0.0)
    # sampling error: h and the reach change by at most d6 * 2 / (n - 1) between samples of cos q5
    tol = slack + 4.0 * m.d6 / (n - 1)
    r2 = pos[..., 0:1] ** 2 + pos[..., 1:2] ** 2
    z = pos[..., 2:3] - m.d1
    planar2 = r2 - h * h
    planar = torch.sqrt(planar2.clamp_min(0.0)).hypot(z)
    ok = (planar2 >= -2.0 * tol * (h.abs() + tol)) & (planar <= reach_max + tol) & (planar >= reach_min - tol)
    return ok.any(-1)


def base_column(kin: Kinematics) -> tuple[float, float]:
    """The base column as (radius, top z) in m, Base frame: a vertical cylinder about axis 1.

    The base and shoulder housings of the ``conf/robot`` geometry, widened by the wrist radius (the
    wrist would hit them before tool0 gets inside).
    """
    g = kin.model.geometry
    wrist = g.get("wrist_radius", 0.0)
    radius = max(g.get("base_radius", 0.0), g.get("shoulder_radius", 0.0)) + wrist
    return radius, kin.model.d[0] + g.get("shoulder_radius", 0.0) + wrist


def rotvec_to_matrix(v: Tensor) -> Tensor:
    """Rotation vectors (*B, 3) (UR's rx, ry, rz; rad) to matrices (*B, 3, 3), Rodrigues' formula."""
    angle = torch.linalg.vector_norm(v, dim=-1, keepdim=True).unsqueeze(-1)
    zero = torch.zeros_like(v[..., 0])
    k = torch.stack(
        [zero, -v[..., 2], v[..., 1], v[..., 2], zero, -v[..., 0], -v[..., 1], v[..., 0], zero], -1
    )
    k = k.reshape(*v.shape[:-1], 3, 3)
    small = angle < 1e-8
    a = torch.where(small, 1.0, torch.sin(angle) / angle.clamp_min(1e-12))
    b = torch.where(small, 0.5, (1.0 - torch.cos(angle)) / angle.clamp_min(1e-12) ** 2)
    return torch.eye(3, dtype=v.dtype, device=v.device) + a * k + b * (k @ k)


def analytic_seeds(kin: Kinematics, pos: Tensor, rot: Tensor | None, num: int, samples: int) -> Tensor:
    """Closed-form solutions as IK starts, (N, S, 6) rad.

    Args:
        pos: (N, 3) tool0 positions, Base frame (m).
        rot: None for position targets: the ``num`` solutions with the largest mu among ``samples``
            points of the (q5, phi) self-motion x 4 branches; or (N, 3, 3) orientations: all 8
            solutions of the pose (``num`` is ignored; the thresholds may reject the best few).

    Where a target has fewer solutions the rest are the "ready" pose (``conf/robot``).
    """
    if rot is not None:
        pose = torch.zeros(pos.shape[0], 4, 4, dtype=pos.dtype, device=pos.device)
        pose[:, :3, :3], pose[:, :3, 3], pose[:, 3, 3] = rot, pos, 1.0
        sol = ik_pose(kin, pose)
        q = torch.nan_to_num(sol.q)
        rank = torch.where(sol.valid, kin.module.manipulability_and_grad(q)[0], -1.0)
        top = rank.topk(rank.shape[-1], dim=-1).indices
        q = q.gather(1, top.unsqueeze(-1).expand(-1, -1, 6))
    else:
        # a golden-ratio lattice on the (q5, phi) torus: an even, deterministic cover; rank by the
        # closed-form mu and assemble only the chosen rows
        k = torch.arange(samples, dtype=pos.dtype, device=pos.device)
        q5 = 2.0 * math.pi * (k + 0.5) / samples - math.pi
        phi = 2.0 * math.pi * torch.frac(k * (math.sqrt(5.0) - 1.0) / 2.0) - math.pi
        parts, valid, mu = _self_motion(kin, pos, q5, phi)
        rank = torch.where(valid, mu, -1.0).reshape(pos.shape[0], -1)
        top = rank.topk(min(num, rank.shape[-1]), dim=-1).indices
        q = wrap_angle(torch.stack([p.reshape(pos.shape[0], -1).gather(1, top) for p in parts], -1))
    ready = torch.tensor(kin.model.poses.get("ready", (0.0,) * 6), dtype=pos.dtype, device=pos.device)
    return torch.where((rank.gather(1, top) < 0).unsqueeze(-1), ready, q)
