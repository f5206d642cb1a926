"""Closed-form UR kinematics in plain tensor ops: forward kinematics, geometric Jacobian, |det J|.

The UR arms share one structure (standard DH, alpha = (pi/2, 0, 0, pi/2, -pi/2, 0), joints 2-4
parallel), so FK and the Jacobian reduce to a few dozen elementwise expressions in the *arm plane
frame* (the Base frame turned by q1 about z). Everything here is TorchScript-compatible and
stateless apart from the DH constants, so an exported policy can carry it. Work is done on
contiguous (N,) rows, which is what makes large batches cheap on a CPU.

Frames: outputs are in the UR controller Base frame (the DH base frame); the Jacobian's rows are
[v (m/s); omega (rad/s)] of tool0, its columns the six joints.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from ur10rl.kinematics.metrics import KAPPA_MAX, POLY_MIN_BATCH, charpoly_metrics, gram_metrics_eigh

__all__ = ["UR_ALPHA", "URAnalytic"]

UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
# Rows (0 vx, 1 vy, 2 vz, 3 wx, 4 wy, 5 wz) that can be non-zero in each column of the plane-frame Jacobian.
_NONZERO = [[0, 1, 5], [0, 2, 4], [0, 2, 4], [0, 2, 4], [0, 1, 2, 3, 5], [3, 4, 5]]


class URAnalytic(nn.Module):
    """Closed-form kinematics of a UR arm from its DH parameters (m, rad).

    Args:
        d: DH offsets d1..d6; d2 = d3 = 0 for the UR structure.
        a: DH lengths a1..a6; only a2 and a3 are non-zero.
        alpha: DH twists; must be the UR's.
    """

    def __init__(self, d: tuple[float, ...], a: tuple[float, ...], alpha: tuple[float, ...]) -> None:
        super().__init__()
        if any(abs(x - y) > 1e-9 for x, y in zip(alpha, UR_ALPHA, strict=True)):
            raise ValueError(f"DH alpha {alpha} is not the UR structure {UR_ALPHA}")
        if any(abs(a[i]) > 0 for i in (0, 3, 4, 5)) or abs(d[1]) > 0 or abs(d[2]) > 0:
            raise ValueError(f"DH d={d}, a={a} is not the UR structure (a1=a4=a5=a6=0, d2=d3=0)")
        self.d1, self.d4, self.d5, self.d6 = float(d[0]), float(d[3]), float(d[4]), float(d[5])
        self.a2, self.a3 = float(a[1]), float(a[2])
        self.poly_min_batch: int = POLY_MIN_BATCH
        self.kappa_max: float = KAPPA_MAX
        self.nonzero: list[list[int]] = [list(rows) for rows in _NONZERO]

    def _terms(self, q: Tensor) -> tuple[list[Tensor], list[Tensor]]:
        """Plane-frame Jacobian entries (36, row-major) and helper rows, each a contiguous (N,).

        Helpers: [px, py, pz, s1, c1, s5, c5, s6, c6, s234, c234, det J].
        """
        qt = q.reshape(-1, 6).t().contiguous()
        q1, q2, q3, q4, q5, q6 = qt.unbind(0)
        q23 = q2 + q3
        ang = torch.stack([q1, q2, q23, q23 + q4, q5, q6, q3], 0)
        s1, s2, s23, s234, s5, s6, s3 = torch.sin(ang).unbind(0)
        c1, c2, c23, c234, c5, c6, c3 = torch.cos(ang).unbind(0)
        # joint origins in the plane (y = 0 apart from the wrist offset d4): elbow e, wrist 1 w
        ex = self.a2 * c2
        ez = self.a2 * s2 + self.d1
        wx = self.a3 * c23 + ex
        wz = self.a3 * s23 + ez
        # tool axis z5, p - (wrist 2 origin) = r, tool position p
        z5x = -s5 * c234
        z5y = -c5
        z5z = -s5 * s234
        rx = self.d5 * s234 + self.d6 * z5x
        ry = self.d6 * z5y
        rz = self.d6 * z5z - self.d5 * c234
        px = wx + rx
        py = ry - self.d4
        pz = wz + rz
        zero = torch.zeros_like(px)
        one = torch.ones_like(px)
        # v_i = z_{i-1} x (p - o_{i-1}); joints 2-4 turn about the plane frame's -y
        entries = [
            -py, self.d1 - pz, ez - pz, wz - pz, c234 * ry, zero,  # vx
            px, zero, zero, zero, -(c234 * rx + s234 * rz), zero,  # vy
            zero, px, px - ex, px - wx, s234 * ry, zero,  # vz
            zero, zero, zero, zero, s234, z5x,  # wx
            zero, -one, -one, -one, zero, z5y,  # wy
            one, zero, zero, zero, -c234, z5z,  # wz
        ]  # fmt: skip
        # det J = a2·a3·s3·s5·(a2·c2 + a3·c23 + d5·s234): one factor per kind of singularity, exact zeros
        det = (self.a2 * self.a3) * s3 * s5 * (ex + self.a3 * c23 + self.d5 * s234)
        return entries, [px, py, pz, s1, c1, s5, c5, s6, c6, s234, c234, det]

    @torch.jit.export
    def manipulability(self, q: Tensor) -> Tensor:
        """Yoshikawa's manipulability sqrt(det(J J^T)) = |det J|, (*B,)."""
        _, h = self._terms(q)
        return h[11].abs().reshape(q.shape[:-1])

    @torch.jit.export
    def manipulability_and_grad(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """|det J| (*B,) and its gradient d|det J|/dq (*B, 6), in closed form (no autograd).

        The safety filter's barrier uses it; at a singular locus the gradient is that of the
        factor that vanishes, signed by the side the configuration is on (zero exactly on it).
        """
        q2, q3, q4, q5 = q[..., 1], q[..., 2], q[..., 3], q[..., 4]
        q23 = q2 + q3
        q234 = q23 + q4
        s2, s3, s5, s23, s234 = torch.sin(q2), torch.sin(q3), torch.sin(q5), torch.sin(q23), torch.sin(q234)
        c2, c3, c5, c23, c234 = torch.cos(q2), torch.cos(q3), torch.cos(q5), torch.cos(q23), torch.cos(q234)
        k = self.a2 * self.a3
        g = self.a2 * c2 + self.a3 * c23 + self.d5 * s234  # shoulder factor
        dg4 = self.d5 * c234
        dg3 = dg4 - self.a3 * s23
        dg2 = dg3 - self.a2 * s2
        det = k * s3 * s5 * g
        ks35 = k * s3 * s5
        zero = torch.zeros_like(det)
        grad = torch.stack([zero, ks35 * dg2, k * s5 * (c3 * g + s3 * dg3), ks35 * dg4, k * s3 * c5 * g, zero], -1)
        return det.abs(), torch.sign(det).unsqueeze(-1) * grad

    @torch.jit.export
    def fk_jacobian(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Pose of tool0 (*B, 4, 4) and geometric Jacobian (*B, 6, 6), both in the Base frame."""
        e, h = self._terms(q)
        px, py, pz, s1, c1, s5, c5, s6, c6, s234, c234 = h[:11]
        # tool orientation in the plane frame: x6 = c6 x5 + s6 y5, y6 = c6 y5 - s6 x5, z6 = z5
        x5x, x5y, x5z = c5 * c234, -s5, c5 * s234
        rot = [
            c6 * x5x - s6 * s234, c6 * x5y, c6 * x5z + s6 * c234,  # x6
            -c6 * s234 - s6 * x5x, -s6 * x5y, c6 * c234 - s6 * x5z,  # y6
            e[23], e[29], e[35],  # z6 = z5
        ]  # fmt: skip
        # everything with an x and a y component turns with q1: R columns, p, v rows, omega rows
        xs = torch.stack([rot[0], rot[3], rot[6], px] + e[0:6] + e[18:24], 0)
        ys = torch.stack([rot[1], rot[4], rot[7], py] + e[6:12] + e[24:30], 0)
        bx = c1 * xs - s1 * ys
        by = s1 * xs + c1 * ys
        zs = torch.stack([rot[2], rot[5], rot[8], pz] + e[12:18] + e[30:36], 0)
        zero = torch.zeros_like(px)
        pose = torch.stack([bx[0:4], by[0:4], zs[0:4], torch.stack([zero, zero, zero, torch.ones_like(px)], 0)], 0)
        jac = torch.stack([bx[4:10], by[4:10], zs[4:10], bx[10:16], by[10:16], zs[10:16]], 0)
        batch = q.shape[:-1]
        return pose.permute(2, 0, 1).reshape(batch + (4, 4)), jac.permute(2, 0, 1).reshape(batch + (6, 6))

    @torch.jit.export
    def forward_kinematics(self, q: Tensor) -> Tensor:
        """Pose of tool0 (*B, 4, 4) in the Base frame."""
        return self.fk_jacobian(q)[0]

    @torch.jit.export
    def metrics(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(manipulability, condition number, sigma_min), each (*B,), at tool0.

        Singular values do not change when the output frame turns, so they come from the
        plane-frame Jacobian; |det J| from the factored closed form. Float64 inside. Small batches
        use LAPACK's eigvalsh, large ones the characteristic polynomial on (N,) rows.
        """
        e, h = self._terms(q.double())
        mu = h[11].abs()
        if mu.shape[0] >= self.poly_min_batch:
            gram = _gram(e, self.nonzero)
            mu, kappa, smin = charpoly_metrics(_power_sums(gram), _adjugate_norm_sq(e), mu, self.kappa_max)
        else:
            jac = torch.stack(e, -1).reshape(-1, 6, 6)
            mu, kappa, smin = gram_metrics_eigh(jac.mT @ jac, mu, self.kappa_max)
        batch = q.shape[:-1]
        return (
            mu.to(q.dtype).reshape(batch),
            kappa.to(q.dtype).reshape(batch),
            smin.to(q.dtype).reshape(batch),
        )

    def forward(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.metrics(q)


def _gram(e: list[Tensor], nonzero: list[list[int]]) -> list[list[Tensor]]:
    """M = J^T J from the 36 row-major entries of a plane-frame Jacobian, skipping structural zeros."""
    m: list[list[Tensor]] = [[e[0]] * 6 for _ in range(6)]
    for i in range(6):
        for j in range(i, 6):
            acc = torch.zeros_like(e[0])
            for k in nonzero[i]:
                if k in nonzero[j]:
                    acc = torch.addcmul(acc, e[6 * k + i], e[6 * k + j])
            m[i][j] = acc
            m[j][i] = acc
    return m


def _power_sums(m: list[list[Tensor]]) -> list[Tensor]:
    """tr(M), tr(M^2), tr(M^3), tr(M^4) of a symmetric 6x6 M given as rows of (N,) tensors."""
    m2: list[list[Tensor]] = [[m[0][0]] * 6 for _ in range(6)]
    for i in range(6):
        for j in range(i, 6):
            acc = m[i][0] * m[0][j]
            for k in range(1, 6):
                acc = torch.addcmul(acc, m[i][k], m[k][j])
            m2[i][j] = acc
            m2[j][i] = acc
    p1 = m[0][0]
    p2 = m[0][0] * m[0][0]
    p3 = m[0][0] * m2[0][0]
    p4 = m2[0][0] * m2[0][0]
    for i in range(6):
        for j in range(i, 6):
            if i == 0 and j == 0:
                continue
            w = 1.0 if i == j else 2.0
            if i == j:
                p1 = p1 + m[i][i]
            p2 = torch.addcmul(p2, m[i][j], m[i][j], value=w)
            p3 = torch.addcmul(p3, m[i][j], m2[i][j], value=w)
            p4 = torch.addcmul(p4, m2[i][j], m2[i][j], value=w)
    return [p1, p2, p3, p4]


def _adj3(x: list[list[Tensor]]) -> tuple[list[list[Tensor]], Tensor]:
    """Adjugate and determinant of a 3x3 matrix of (N,) rows."""
    adj = [
        [x[1][1] * x[2][2] - x[1][2] * x[2][1], x[0][2] * x[2][1] - x[0][1] * x[2][2], x[0][1] * x[1][2] - x[0][2] * x[1][1]],
        [x[1][2] * x[2][0] - x[1][0] * x[2][2], x[0][0] * x[2][2] - x[0][2] * x[2][0], x[0][2] * x[1][0] - x[0][0] * x[1][2]],
        [x[1][0] * x[2][1] - x[1][1] * x[2][0], x[0][1] * x[2][0] - x[0][0] * x[2][1], x[0][0] * x[1][1] - x[0][1] * x[1][0]],
    ]  # fmt: skip
    det = x[0][0] * adj[0][0] + x[0][1] * adj[1][0] + x[0][2] * adj[2][0]
    return adj, det


def _mm3(x: list[list[Tensor]], y: list[list[Tensor]]) -> list[list[Tensor]]:
    out: list[list[Tensor]] = []
    for i in range(3):
        row: list[Tensor] = []
        for j in range(3):
            row.append(torch.addcmul(torch.addcmul(x[i][0] * y[0][j], x[i][1], y[1][j]), x[i][2], y[2][j]))
        out.append(row)
    return out


def _sq_norm3(x: list[list[Tensor]]) -> Tensor:
    acc = x[0][0] * x[0][0]
    for i in range(3):
        for j in range(3):
            if i + j > 0:
                acc = torch.addcmul(acc, x[i][j], x[i][j])
    return acc


def _adjugate_norm_sq(e: list[Tensor]) -> Tensor:
    """||adj J||_F^2 (N,) of a plane-frame UR Jacobian (36 row-major entries), exact at singularities.

    Rows (vy, wx, wz) vanish for joints 2-4 (they turn about the plane frame's y axis), so after
    permuting rows and columns J = [[A, B], [0, D]] with 3x3 blocks and
    adj J = [[det D adj A, -adj A B adj D], [0, det A adj D]]. Permutations keep the Frobenius norm.
    """
    top, bottom, left, right = (0, 2, 4), (1, 3, 5), (1, 2, 3), (0, 4, 5)
    a = [[e[6 * r + c] for c in left] for r in top]
    b = [[e[6 * r + c] for c in right] for r in top]
    d = [[e[6 * r + c] for c in right] for r in bottom]
    adj_a, det_a = _adj3(a)
    adj_d, det_d = _adj3(d)
    off = _mm3(_mm3(adj_a, b), adj_d)
    return det_d * det_d * _sq_norm3(adj_a) + det_a * det_a * _sq_norm3(adj_d) + _sq_norm3(off)
