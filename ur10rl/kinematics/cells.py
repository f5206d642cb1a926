"""Singularity-free cells of UR joint space: which configurations a motion without a stop connects.

For the UR geometry det J = a2 a3 s3 s5 g with g = a2 c2 + a3 c23 + d5 s234 (REFERENCE §2), and
Algorithm 5 stops the arm wherever mu = |det J| < mu_stop (0.005). A continuous motion on which it
never stops therefore keeps every factor away from zero, and so keeps

- the half-turn of the elbow: ``floor(q3 / pi)`` (s3 = 0 at q3 = k pi),
- the half-turn of wrist 2: ``floor(q5 / pi)`` (s5 = 0 at q5 = k pi),
- the half-turn of the shoulder band: g vanishes twice per turn of q2. With
  a2 c2 + a3 c23 = -R cos(q2 + psi(q3)), R > 0 and psi in (-pi/2, pi/2) continuous in q3, the band
  of g < 0 is centred at theta = q2 + psi = 2k pi and the band of g > 0 at (2k + 1) pi; the index
  ``j`` counts these half-turns, so its parity is the sign of g. Where R > d5, j changes only
  where g crosses zero. R <= d5 only with the elbow folded past ~170 degrees (169.6 for the UR10,
  170.5 for the UR10e), where mu < 2 d5 |a2 a3| s3 (0.015, 0.016: never a start or a target) and
  the arm's collision geometry (URDF) always touches itself. Cells could join only there.

These three integers are the configuration's *cell*; the base (q1) and wrist 3 (q6) do not enter
det J, and wrist 1 (q4) only through g. Configurations in different cells are joined by no motion
that Algorithm 5 lets run without a self-collision, so a reach target is only fair if some
configuration of the start's cell reaches it (``ur10rl.envs.sampling`` draws target configurations
from the start's cell). The converse (a cell is connected within mu >= mu_critical and the joint
limits) is not proven here; the held-out evaluation measures it.

``reachable(kin, q_start, target, ...)`` asks it of a target *position*: is tool0 there in some
admissible configuration of the start's cell (closed-form IK over the free angles, moved into the cell
by whole turns; ``scripts/cell_reachability.py``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import torch
from torch import Tensor

from ur10rl.kinematics.model import RobotModel

if TYPE_CHECKING:
    from ur10rl.kinematics.chain import Kinematics

__all__ = ["Reach", "SingularityCells", "reachable"]

_PI = math.pi


class SingularityCells:
    """Cell indices of UR configurations and the joint ranges a cell spans.

    Args:
        model: the arm (its DH lengths a2, a3, d5 and joint limits).
    """

    def __init__(self, model: RobotModel) -> None:
        self.a2, self.a3, self.d5 = model.a[1], model.a[2], model.d[4]

    def shoulder_factor(self, q: Tensor) -> Tensor:
        """g = a2 c2 + a3 c23 + d5 s234 (m), (...,): zero at a shoulder singularity."""
        q2, q23 = q[..., 1], q[..., 1] + q[..., 2]
        return self.a2 * torch.cos(q2) + self.a3 * torch.cos(q23) + self.d5 * torch.sin(q23 + q[..., 3])

    def band_phase(self, q3: Tensor) -> Tensor:
        """psi(q3) in (-pi/2, pi/2): a2 c2 + a3 c23 = -R cos(q2 + psi), R > 0 (rad)."""
        return torch.atan2(-self.a3 * torch.sin(q3), -(self.a2 + self.a3 * torch.cos(q3)))

    def index(self, q: Tensor) -> Tensor:
        """(..., 3) int64: elbow half-turn, wrist-2 half-turn and shoulder band j of each q (rad)."""
        positive = self.shoulder_factor(q) > 0
        theta = q[..., 1] + self.band_phase(q[..., 2])
        centre = torch.where(positive, _PI, 0.0)
        k = torch.round((theta - centre) / (2 * _PI))
        j = 2 * k + positive.to(k.dtype)
        return torch.stack([torch.floor(q[..., 2] / _PI), torch.floor(q[..., 4] / _PI), j], -1).long()

    def same(self, a: Tensor, b: Tensor) -> Tensor:
        """(...,) bool: configurations a and b (rad) lie in the same cell."""
        return (self.index(a) == self.index(b)).all(-1)

    def shoulder_centre(self, q3: Tensor, j: Tensor) -> Tensor:
        """q2 (rad) at the centre of shoulder band j for elbow angle q3 (theta = j pi)."""
        return j.to(q3.dtype) * _PI - self.band_phase(q3)


class Reach(NamedTuple):
    """``reachable``'s answer per pair: ``ok`` (B,) bool, ``q`` (B, 6) rad, the goal configuration in
    the start's cell with the largest mu (NaN where none was found), and ``cell`` (B, 3) int64, the
    start's cell (``SingularityCells.index``)."""

    ok: Tensor
    q: Tensor
    cell: Tensor


def _into_cell(cells: SingularityCells, q: Tensor, want: Tensor) -> Tensor:
    """The 2 pi representative of each configuration q (..., 6) in cell ``want`` (..., 3): q3, q5 and q2
    shifted by whole turns (a turn moves floor(q3 / pi), floor(q5 / pi) and the shoulder band j by
    2); NaN where the parities differ (no representative is in that cell)."""
    have = cells.index(q)
    d = want - have
    even = (d.remainder(2) == 0).all(-1, keepdim=True)
    shift = torch.zeros_like(q)
    shift[..., 1] = d[..., 2].to(q.dtype) * _PI  # j + 2 per turn of q2
    shift[..., 2] = d[..., 0].to(q.dtype) * _PI
    shift[..., 4] = d[..., 1].to(q.dtype) * _PI
    return torch.where(even, q + shift, torch.nan)


def reachable(
    kin: Kinematics,
    q_start: Tensor,
    target: Tensor,
    *,
    min_mu: float,
    max_kappa: float,
    clearance: float = 0.0,
    grid: int = 24,
    rows: int = 16,
) -> Reach:
    """Is tool0's position ``target`` reachable in the singularity-free cell of ``q_start``?

    Args:
        kin: the arm (float64 recommended).
        q_start: (B, 6) rad; target: (B, 3) m, controller Base frame.
        min_mu, max_kappa: what the goal configuration must satisfy at rest (Algorithm 5 NORMAL or
            WARNING: mu_critical and kappa_critical; the kinematics layer takes them as numbers).
        clearance: capsule clearance the goal keeps from self-collision and the mounting surface, m.
        grid: the free angles q5 and phi = q2 + q3 + q4 are sampled on grid x grid points of a turn;
            each gives the closed-form configurations of ``ik_position`` (4 branches), moved into the
            start's cell by whole turns where the parities allow, then checked for the joint limits,
            the metrics and the capsules. A sampled method: a position reachable only through a
            window narrower than a grid step can be missed (tests/kinematics/test_cells.py measures it).
        rows: pairs per batch (memory: rows x grid^2 x 4 configurations).

    Returns:
        ``Reach`` (ok, q): deterministic (no random draw).
    """
    from ur10rl.kinematics.collision import CapsuleCollision
    from ur10rl.kinematics.ik.analytic import ik_position

    if q_start.shape[-1:] != (6,) or target.shape[-1:] != (3,) or q_start.shape[0] != target.shape[0]:
        raise ValueError(
            f"reachable needs q_start (B, 6) and target (B, 3), got {q_start.shape}, {target.shape}"
        )
    bad = ~(torch.isfinite(q_start).all(-1) & torch.isfinite(target).all(-1))
    if bool(bad.any()):
        raise ValueError(
            f"reachable: non-finite start or target in rows {bad.nonzero().flatten().tolist()[:10]}"
        )
    cells, capsules = SingularityCells(kin.model), CapsuleCollision(kin.model).to(kin.dtype)
    step = 2 * _PI / grid
    a = torch.arange(grid, dtype=torch.float64) * step - _PI + step / 2
    q5, phi = (x.reshape(-1) for x in torch.meshgrid(a, a, indexing="ij"))
    lo, hi = kin.q_min.double(), kin.q_max.double()
    ok_all, q_all, cell_all = [], [], []
    for s in range(0, q_start.shape[0], rows):
        start, pos = q_start[s : s + rows].double(), target[s : s + rows].double()
        sol = ik_position(kin, pos, q5, phi)
        cell = cells.index(start)
        want = cell.unsqueeze(1).expand(*sol.q.shape[:-1], 3)
        q = _into_cell(cells, sol.q, want)
        good = sol.valid & torch.isfinite(q).all(-1) & ((q >= lo) & (q <= hi)).all(-1)
        score = torch.full(good.shape, -1.0, dtype=torch.float64)
        idx = good.nonzero(as_tuple=True)
        if idx[0].numel():
            cand = q[idx].to(kin.dtype)
            mu, kappa, _ = kin.module.metrics(cand)
            fine = (mu >= min_mu) & (kappa <= max_kappa)
            near = fine.nonzero().squeeze(-1)  # the capsules only where the metrics pass
            fine[near] = ~capsules.collides(cand[near], clearance)
            score[idx] = torch.where(fine, mu.double(), torch.full_like(mu.double(), -1.0))
        best = score.argmax(-1)
        pick = q[torch.arange(q.shape[0]), best]
        found = score.amax(-1) >= 0.0
        ok_all.append(found)
        cell_all.append(cell)
        q_all.append(torch.where(found.unsqueeze(-1), pick, torch.nan))
    return Reach(torch.cat(ok_all), torch.cat(q_all).to(kin.dtype), torch.cat(cell_all))
