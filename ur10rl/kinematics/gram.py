"""The Gram matrix J^T J of a plane-frame UR Jacobian on (N,) rows, its power sums and ||adj J||^2.

These feed the large-batch metric solver (``metrics.charpoly_metrics``). Working on contiguous
(N,) rows and skipping the Jacobian's structural zeros is what makes them cheap on a CPU, where a
batched GEMM of 6x6 matrices costs more than the arithmetic.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["adjugate_norm_sq", "gram_rows", "power_sums"]


def gram_rows(e: list[Tensor]) -> list[list[Tensor]]:
    """M = J^T J (6 x 6 of (N,) rows) from the 36 row-major entries of a plane-frame Jacobian.

    Structurally zero entries (columns 2-4 have no vy, wx, wz; column 6 has no v; column 1 no vz,
    wx, wy) are skipped.
    """
    nonzero = [[0, 1, 5], [0, 2, 4], [0, 2, 4], [0, 2, 4], [0, 1, 2, 3, 5], [3, 4, 5]]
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


def power_sums(m: list[list[Tensor]]) -> list[Tensor]:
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
        [
            x[1][1] * x[2][2] - x[1][2] * x[2][1],
            x[0][2] * x[2][1] - x[0][1] * x[2][2],
            x[0][1] * x[1][2] - x[0][2] * x[1][1],
        ],
        [
            x[1][2] * x[2][0] - x[1][0] * x[2][2],
            x[0][0] * x[2][2] - x[0][2] * x[2][0],
            x[0][2] * x[1][0] - x[0][0] * x[1][2],
        ],
        [
            x[1][0] * x[2][1] - x[1][1] * x[2][0],
            x[0][1] * x[2][0] - x[0][0] * x[2][1],
            x[0][0] * x[1][1] - x[0][1] * x[1][0],
        ],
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


def adjugate_norm_sq(e: list[Tensor]) -> Tensor:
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
