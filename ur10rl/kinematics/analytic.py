"""Closed-form UR kinematics in plain tensor ops: forward kinematics, geometric Jacobian, |det J|.

The UR arms share one structure (standard DH, alpha = (pi/2, 0, 0, pi/2, -pi/2, 0), joints 2-4
parallel), so the pose and the Jacobian are linear in 23 trigonometric monomials (``ur_forms``):
one small matrix product per call, which keeps both single configurations (few ops) and large
batches (one GEMM) cheap. Metrics use the plane-frame Jacobian, whose structural zeros the
large-batch solver exploits (``gram.py``). Everything is TorchScript-compatible and stateless apart
from constant buffers, so an exported policy can carry it.

Frames: outputs are in the UR controller Base frame (the DH base frame); the Jacobian's rows are
[v (m/s); omega (rad/s)] of tool0, its columns the six joints.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from ur10rl.kinematics.gram import adjugate_norm_sq, gram_rows, power_sums
from ur10rl.kinematics.metrics import KAPPA_MAX, POLY_MIN_BATCH, charpoly_metrics, gram_metrics_eigh
from ur10rl.kinematics.ur_forms import ANGLES, MONOMIALS, TRIG, base_matrix, matrix, plane_forms

__all__ = ["UR_ALPHA", "URAnalytic"]

UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
# rows of the stacked angles as sums of joint angles: q1, q2, q2+q3, q2+q3+q4, q5, q6, q3
_ANGLE_SUMS = [[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 1, 1, 0, 0, 0], [0, 1, 1, 1, 0, 0],
               [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1], [0, 0, 1, 0, 0, 0]]  # fmt: skip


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
        assert ANGLES == ("q1", "q2", "q23", "q234", "q5", "q6", "q3")
        self.d5 = float(d[4])
        self.a2, self.a3 = float(a[1]), float(a[2])
        self.poly_min_batch = POLY_MIN_BATCH  # from this batch size on, metrics() avoids LAPACK
        self.kappa_max = KAPPA_MAX
        forms = plane_forms(d, a)
        f64 = torch.float64
        self.register_buffer("angle_sums", torch.tensor(_ANGLE_SUMS, dtype=f64), persistent=False)
        index = [[TRIG.index(m[i]) if i < len(m) else 0 for m in MONOMIALS] for i in range(3)]
        self.register_buffer("monomial_index", torch.tensor(index), persistent=False)
        w_base = torch.tensor(base_matrix(d, a), dtype=f64).t().contiguous()  # (52, 3K)
        w_plane = torch.tensor(matrix(forms["jac"] + forms["shoulder"]), dtype=f64).t().contiguous()
        self.register_buffer("w_base", w_base, persistent=False)
        # the pose's translation column (entries 3, 7, 11 of the row-major 4x4): position-only FK
        self.register_buffer("w_position", w_base[[3, 7, 11]].contiguous(), persistent=False)
        self.register_buffer("w_plane", w_plane, persistent=False)  # (37, K): plane J | shoulder factor

    def _monomials(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Monomials m (K, N) and the trig rows (15, N) [1, cos(angles), sin(angles)] of q (*B, 6)."""
        qt = q.reshape(-1, 6).t()
        ang = self.angle_sums.to(q.dtype) @ qt
        trig = torch.cat([torch.ones_like(ang[:1]), torch.cos(ang), torch.sin(ang)], 0)
        idx = self.monomial_index
        mono = trig.index_select(0, idx[0]) * trig.index_select(0, idx[1]) * trig.index_select(0, idx[2])
        return mono, trig

    def _plane(self, mono: Tensor, trig: Tensor) -> tuple[Tensor, Tensor]:
        """Plane-frame Jacobian entries (36, N) row-major, and det J (N,)."""
        plane = self.w_plane.to(mono.dtype) @ mono
        s3, s5 = trig[14], trig[12]
        det = (self.a2 * self.a3) * s3 * s5 * plane[36]
        return plane[:36], det

    def _metrics(self, q: Tensor, jac_rows: Tensor, det: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(mu, kappa, sigma_min), each (*B,) in q's dtype, from plane-frame entries (36, N).

        Singular values do not change when the output frame turns, so the plane-frame Jacobian
        serves; |det J| is the factored closed form. Float64 inside. Small batches use LAPACK's
        eigvalsh, large ones the characteristic polynomial on (N,) rows (``metrics.py``).
        """
        jac_rows = jac_rows.double()
        mu = det.double().abs()
        if mu.shape[0] >= self.poly_min_batch:
            e = list(jac_rows.unbind(0))
            sums, e5 = power_sums(gram_rows(e)), adjugate_norm_sq(e)
            mu, kappa, smin = charpoly_metrics(sums, e5, mu, self.kappa_max)
        else:
            jac = jac_rows.t().reshape(-1, 6, 6)
            mu, kappa, smin = gram_metrics_eigh(jac.mT @ jac, mu, self.kappa_max)
        batch = q.shape[:-1]
        return (
            mu.to(q.dtype).reshape(batch),
            kappa.to(q.dtype).reshape(batch),
            smin.to(q.dtype).reshape(batch),
        )

    def _base(self, q: Tensor, mono: Tensor, trig: Tensor) -> tuple[Tensor, Tensor]:
        """Pose (*B, 4, 4) and Jacobian (*B, 6, 6) in the Base frame."""
        full = torch.cat([mono, trig[1:2] * mono, trig[8:9] * mono], 0)  # m, cos(q1) m, sin(q1) m
        out = (self.w_base.to(mono.dtype) @ full).t()
        batch = q.shape[:-1]
        return out[:, :16].reshape(batch + (4, 4)), out[:, 16:].reshape(batch + (6, 6))

    @torch.jit.export
    def fk_jacobian(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Pose of tool0 (*B, 4, 4) and geometric Jacobian (*B, 6, 6), both in the Base frame."""
        mono, trig = self._monomials(q)
        return self._base(q, mono, trig)

    @torch.jit.export
    def position(self, q: Tensor) -> Tensor:
        """Position of tool0 (*B, 3) in the Base frame, m: the pose's translation alone (3 of 52 rows)."""
        mono, trig = self._monomials(q)
        full = torch.cat([mono, trig[1:2] * mono, trig[8:9] * mono], 0)
        return (self.w_position.to(mono.dtype) @ full).t().reshape(q.shape[:-1] + (3,))

    @torch.jit.export
    def forward_kinematics(self, q: Tensor) -> Tensor:
        """Pose of tool0 (*B, 4, 4) in the Base frame."""
        return self.fk_jacobian(q)[0]

    @torch.jit.export
    def metrics(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(manipulability, condition number capped at ``kappa_max``, sigma_min), each (*B,), at tool0."""
        mono, trig = self._monomials(q)
        jac_rows, det = self._plane(mono, trig)
        return self._metrics(q, jac_rows, det)

    @torch.jit.export
    def evaluate(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
        """Pose, Jacobian, manipulability, condition number and sigma_min in one pass of the chain."""
        mono, trig = self._monomials(q)
        pose, jac = self._base(q, mono, trig)
        jac_rows, det = self._plane(mono, trig)
        mu, kappa, smin = self._metrics(q, jac_rows, det)
        return pose, jac, mu, kappa, smin

    @torch.jit.export
    def manipulability(self, q: Tensor) -> Tensor:
        """Yoshikawa's manipulability sqrt(det(J J^T)) = |det J|, (*B,)."""
        mono, trig = self._monomials(q)
        return self._plane(mono, trig)[1].abs().reshape(q.shape[:-1])

    @torch.jit.export
    def det_factors(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """sin q3, sin q5 and the shoulder factor g = a2 c2 + a3 c23 + d5 s234 (m), each (*B,).

        det J = a2 a3 s3 s5 g: five sines and cosines per configuration, no Jacobian, so cheap enough
        to judge every controller cycle and every predicted state; the signs name the cell.
        """
        q2, q23 = q[..., 1], q[..., 1] + q[..., 2]
        g = self.a2 * torch.cos(q2) + self.a3 * torch.cos(q23) + self.d5 * torch.sin(q23 + q[..., 3])
        return torch.sin(q[..., 2]), torch.sin(q[..., 4]), g

    @torch.jit.export
    def manipulability_and_grad(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """|det J| (*B,) and its gradient d|det J|/dq (*B, 6), in closed form (no autograd).

        det J = a2·a3·s3·s5·g with the shoulder factor g = a2·c2 + a3·c23 + d5·s234; at a singular
        locus the gradient is that of the vanishing factor, signed by the side q is on (0 on it).
        """
        q2, q3, q4, q5 = q[..., 1], q[..., 2], q[..., 3], q[..., 4]
        q23 = q2 + q3
        q234 = q23 + q4
        s2, s3, s5, s23, s234 = torch.sin(q2), torch.sin(q3), torch.sin(q5), torch.sin(q23), torch.sin(q234)
        c2, c3, c5, c23, c234 = torch.cos(q2), torch.cos(q3), torch.cos(q5), torch.cos(q23), torch.cos(q234)
        k = self.a2 * self.a3
        g = self.a2 * c2 + self.a3 * c23 + self.d5 * s234
        dg4 = self.d5 * c234
        dg3 = dg4 - self.a3 * s23
        dg2 = dg3 - self.a2 * s2
        det = k * s3 * s5 * g
        ks35 = k * s3 * s5
        zero = torch.zeros_like(det)
        dq3 = k * s5 * (c3 * g + s3 * dg3)
        grad = torch.stack([zero, ks35 * dg2, dq3, ks35 * dg4, k * s3 * c5 * g, zero], -1)
        return det.abs(), torch.sign(det).unsqueeze(-1) * grad

    def forward(self, q: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.metrics(q)
