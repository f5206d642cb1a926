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

__all__ = ["Nearest", "Reach", "SingularityCells", "nearest_reachable", "reachable"]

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

    def draw(
        self, cell: Tensor, u: Tensor, q_min: Tensor, q_max: Tensor, shoulder_margin: float = 0.6
    ) -> Tensor:
        """Configurations (M, 6) rad near cells ``cell`` (M, 3), from uniform draws ``u`` (M, 6) in [0, 1).

        q3 and q5 are uniform over their half-turns (within the limits ``q_min`` / ``q_max``), q2
        uniform over a window of pi + 2 ``shoulder_margin`` rad about the shoulder band's centre for
        that q3 (wide enough for the band of every configuration Algorithm 5 calls NORMAL), q1, q4, q6
        over their limits. A draw outside its cell or the limits is the caller's to reject.
        """
        q = q_min + u * (q_max - q_min)
        for col, half_turn in ((2, cell[:, 0]), (4, cell[:, 1])):
            lo = torch.clamp(half_turn.to(q.dtype) * _PI, min=q_min[col])
            hi = torch.clamp((half_turn + 1).to(q.dtype) * _PI, max=q_max[col])
            q[:, col] = lo + u[:, col] * (hi - lo)
        width = _PI + 2 * shoulder_margin
        q[:, 1] = self.shoulder_centre(q[:, 2], cell[:, 2]) + (u[:, 1] - 0.5) * width
        return q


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


def _check_pairs(q_start: Tensor, target: Tensor) -> None:
    if q_start.shape[-1:] != (6,) or target.shape[-1:] != (3,) or q_start.shape[0] != target.shape[0]:
        raise ValueError(
            f"reachable needs q_start (B, 6) and target (B, 3), got {q_start.shape}, {target.shape}"
        )
    bad = ~(torch.isfinite(q_start).all(-1) & torch.isfinite(target).all(-1))
    if bool(bad.any()):
        raise ValueError(
            f"reachable: non-finite start or target in rows {bad.nonzero().flatten().tolist()[:10]}"
        )


def _capsules(kin):
    from ur10rl.kinematics.collision import CapsuleCollision

    return CapsuleCollision(kin.model).to(device=kin.device, dtype=kin.dtype)


def _admissible(kin, capsules, q: Tensor, min_mu: float, max_kappa: float, clearance: float):
    """(fine, mu) for configurations q (M, 6): mu >= min_mu, kappa <= max_kappa and no capsule contact
    within ``clearance`` (checked only where the metrics pass)."""
    mu, kappa, _ = kin.module.metrics(q)
    fine = (mu >= min_mu) & (kappa <= max_kappa)
    near = fine.nonzero().squeeze(-1)
    if near.numel():
        fine[near] = ~capsules.collides(q[near], clearance)
    return fine, mu


def reachable(
    kin: Kinematics,
    q_start: Tensor | None,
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
        q_start: (B, 6) rad; target: (B, 3) m, controller Base frame. ``q_start=None`` asks of the
            whole workspace instead: some configuration of any cell (``Reach.cell`` is -1 there).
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
    from ur10rl.kinematics.ik.analytic import ik_position

    anywhere, dev = q_start is None, target.device
    if anywhere:  # every cell: the IK solutions as they come (wrapped into one turn, within the limits)
        q_start = torch.zeros(target.shape[0], 6, dtype=target.dtype, device=dev)
    _check_pairs(q_start, target)
    cells, capsules = SingularityCells(kin.model), _capsules(kin)
    step = 2 * _PI / grid
    a = torch.arange(grid, dtype=torch.float64, device=dev) * step - _PI + step / 2
    q5, phi = (x.reshape(-1) for x in torch.meshgrid(a, a, indexing="ij"))
    lo, hi = kin.q_min.double(), kin.q_max.double()
    ok_all, q_all, cell_all = [], [], []
    for s in range(0, q_start.shape[0], rows):
        start, pos = q_start[s : s + rows].double(), target[s : s + rows].double()
        sol = ik_position(kin, pos, q5, phi)
        if anywhere:
            cell, q = torch.full((pos.shape[0], 3), -1, dtype=torch.long, device=dev), sol.q
        else:
            cell = cells.index(start)
            q = _into_cell(cells, sol.q, cell.unsqueeze(1).expand(*sol.q.shape[:-1], 3))
        good = sol.valid & torch.isfinite(q).all(-1) & ((q >= lo) & (q <= hi)).all(-1)
        score = torch.full(good.shape, -1.0, dtype=torch.float64, device=dev)
        idx = good.nonzero(as_tuple=True)
        if idx[0].numel():
            fine, mu = _admissible(kin, capsules, q[idx].to(kin.dtype), min_mu, max_kappa, clearance)
            score[idx] = torch.where(fine, mu.double(), torch.full_like(mu.double(), -1.0))
        best = score.argmax(-1)
        pick = q[torch.arange(q.shape[0], device=dev), best]
        found = score.amax(-1) >= 0.0
        ok_all.append(found)
        cell_all.append(cell)
        q_all.append(torch.where(found.unsqueeze(-1), pick, torch.nan))
    return Reach(torch.cat(ok_all), torch.cat(q_all).to(kin.dtype), torch.cat(cell_all))


class Nearest(NamedTuple):
    """``nearest_reachable``'s answer per pair: ``point`` (B, 3) m, the target where it is reachable,
    else the nearest position found that some admissible configuration of the start's cell reaches;
    ``distance`` (B,) m from the target to it (0 where reachable); ``q`` (B, 6) rad, that
    configuration; ``reach``, ``reachable``'s verdict on the target itself; ``target`` (B, 3) m."""

    point: Tensor
    distance: Tensor
    q: Tensor
    reach: Reach
    target: Tensor

    def describe(self, i: int) -> str:
        """One line on pair ``i``: reachable, or why not and the nearest reachable point."""
        xyz = lambda v: "(" + ", ".join(f"{float(x):.3f}" for x in v) + ") m"  # noqa: E731
        if bool(self.reach.ok[i]):
            return f"target {xyz(self.target[i])} is reachable from the start's singularity-free cell"
        e, w, j = self.reach.cell[i].tolist()
        return (
            f"target {xyz(self.target[i])} is unreachable from the start's singularity-free cell (elbow "
            f"half-turn {e}, wrist-2 half-turn {w}, shoulder band {j}): reaching it means passing det J = 0, "
            f"where Algorithm 5 stops the arm; the nearest reachable point is {xyz(self.point[i])}, "
            f"{float(self.distance[i]):.3f} m away"
        )


_REFERENCE_TOL = 1.0e-3  # m: the sampled reference calls a target reachable within this
_SHRINK = (0.5, 0.2, 0.08, 0.03, 0.01)  # local search rounds: spread / the distance still to go


def _in(cells: SingularityCells, q: Tensor, cell: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """(M,) bool: configurations q (M, 6) in cell ``cell`` (3,) and within the limits lo / hi (rad)."""
    return (cells.index(q) == cell).all(-1) & ((q >= lo) & (q <= hi)).all(-1)


def _cloud(kin, capsules, cells: SingularityCells, cell: Tensor, samples: int, seed: int, admit: dict):
    """Admissible configurations (M, 6) of cell ``cell`` (3,) at q1 = 0 and their tool0 radius from
    the base axis and height (M, 2) m: ``samples`` seeded draws (``SingularityCells.draw``), kept
    where they lie in the cell and the limits and pass ``_admissible``."""
    gen = torch.Generator().manual_seed(seed)
    u = torch.rand(samples, 6, generator=gen, dtype=torch.float64)
    lo, hi = kin.q_min.double(), kin.q_max.double()
    q = cells.draw(cell.expand(samples, 3), u, lo, hi)
    q[:, 0] = 0.0
    q = q[_in(cells, q, cell, lo, hi)]
    fine, _ = _admissible(kin, capsules, q.to(kin.dtype), **admit)
    q = q[fine]
    return q, _rz(kin, q)


def _rz(kin, q: Tensor) -> Tensor:
    """tool0's distance from the base axis and height (..., 2) m for q (..., 6)."""
    p = kin.position(q.to(kin.dtype)).double()
    return torch.stack([p[..., :2].norm(dim=-1), p[..., 2]], -1)


def _refine(kin, capsules, cells, cell, q, t_rz, m: int, spread: Tensor, gen, admit: dict):
    """One round of local search about each row's configuration q (K, 6): ``m`` perturbations of
    q2..q5 with standard deviation ``spread`` (K,) rad, kept like ``_cloud``'s; per row the one
    nearest to ``t_rz`` (K, 2) in (radius, height), or q where none is nearer."""
    lo, hi = kin.q_min.double(), kin.q_max.double()
    noise = torch.randn(q.shape[0], m, 6, generator=gen, dtype=torch.float64)
    noise[..., 0] = noise[..., 5] = 0.0
    cand = (q.unsqueeze(1) + spread[:, None, None] * noise).reshape(-1, 6)
    keep = _in(cells, cand, cell, lo, hi)
    keep[keep.clone()], _ = _admissible(kin, capsules, cand[keep].to(kin.dtype), **admit)
    d = (_rz(kin, cand) - t_rz.repeat_interleave(m, 0)).norm(dim=-1)
    near, at = torch.where(keep, d, torch.inf).reshape(-1, m).min(-1)
    better = near < (_rz(kin, q) - t_rz).norm(dim=-1)
    return torch.where(better.unsqueeze(-1), cand.reshape(-1, m, 6)[torch.arange(q.shape[0]), at], q)


def _bisect(kin, q_start, t, point, q, rows, steps: int, grid: int, admit: dict) -> None:
    """Bisect each segment from target ``t`` (K, 3) (unreachable) to ``point[rows]`` (reachable, its
    configuration in ``q[rows]``) ``steps`` times with ``reachable``; ``point`` and ``q`` updated in place
    to the nearest end found reachable."""
    far = point[rows].clone()
    lo = torch.zeros(rows.numel(), dtype=torch.float64)
    hi = torch.ones(rows.numel(), dtype=torch.float64)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        r = reachable(kin, q_start, (t + mid.unsqueeze(-1) * (far - t)).to(kin.dtype), grid=grid, **admit)
        hi, lo = torch.where(r.ok, mid, hi), torch.where(r.ok, lo, mid)
        q[rows[r.ok]] = r.q[r.ok].double()
    point[rows] = t + hi.unsqueeze(-1) * (far - t)


def nearest_reachable(
    kin: Kinematics,
    q_start: Tensor,
    target: Tensor,
    *,
    min_mu: float,
    max_kappa: float,
    clearance: float = 0.0,
    grid: int = 24,
    samples: int = 65536,
    local: int = 2048,
    steps: int = 10,
    seed: int = 0,
    reference: bool = False,
) -> Nearest:
    """The nearest position to ``target`` that the singularity-free cell of ``q_start`` reaches.

    Where ``reachable`` says yes, the target itself. Elsewhere: turning q1 moves tool0 about the
    base axis and changes neither the cell nor the metrics nor the contacts, so the positions a cell
    reaches are a solid of revolution and the nearest one lies in the target's half-plane (its
    azimuth). A seeded cloud of ``samples`` admissible configurations of the cell (q1 = 0) gives the
    nearest (radius, height) point; rounds of local search about it (``local`` perturbations of
    q2..q5 each, the spread shrinking from half the distance to 1 % of it) move it closer. Every
    answer is an admissible configuration of the cell (limits, metrics, capsules), returned in ``q``
    with the point as its FK, turned to the target's azimuth; then ``steps`` bisection steps from
    the target toward it. A sampled method: the distance is an upper bound of the true one
    (``scripts/cell_reachability.py --reference`` compares a 16x denser cloud; the test checks that
    no independent draw of the cell comes nearer by more than 1 cm).

    Args:
        kin, q_start (B, 6) rad, target (B, 3) m (Base frame), min_mu, max_kappa, clearance, grid:
            as ``reachable``.
        samples: the cloud's draws per cell; local: draws per row and round; steps: bisection
            steps from the target to the point the search found (each a ``reachable`` call); seed:
            the draws' (deterministic for a seed).
        reference: the sampled search alone on every pair, with no ``reachable`` call: the
            exhaustive sampled reference ``reachable`` is compared with (``reach.ok``: the search
            came within 1 mm of the target).

    Raises:
        ValueError: a base joint that does not turn a full turn (the solid of revolution), or a cell
            where no admissible configuration was drawn.
    """
    if kin.q_max[0] - kin.q_min[0] < 2 * _PI:
        raise ValueError("nearest_reachable needs a base joint (q1) that turns a full turn")
    admit = {"min_mu": min_mu, "max_kappa": max_kappa, "clearance": clearance}
    cells, capsules = SingularityCells(kin.model), _capsules(kin)
    if reference:
        _check_pairs(q_start, target)
        n = q_start.shape[0]
        reach = Reach(torch.zeros(n, dtype=torch.bool), torch.full((n, 6), torch.nan), cells.index(q_start))
    else:
        reach = reachable(kin, q_start, target, grid=grid, **admit)
    target = target.double()
    point, q = target.clone(), reach.q.double().clone()
    rows = (~reach.ok).nonzero().flatten()
    if rows.numel() == 0:
        zero = torch.zeros_like(point[:, 0]).to(kin.dtype)
        return Nearest(point.to(kin.dtype), zero, reach.q, reach, target.to(kin.dtype))
    for cell in reach.cell[rows].unique(dim=0):
        mine = rows[(reach.cell[rows] == cell).all(-1)]
        cq, rz = _cloud(kin, capsules, cells, cell, samples, seed, admit)
        if cq.shape[0] == 0:
            raise ValueError(f"nearest_reachable: no admissible configuration found in cell {cell.tolist()}")
        t = target[mine]
        azimuth = torch.atan2(t[:, 1], t[:, 0])
        t_rz = torch.stack([t[:, :2].norm(dim=-1), t[:, 2]], -1)
        best = cq[torch.cdist(t_rz, rz).argmin(-1)]
        gen = torch.Generator().manual_seed(seed + 1)
        for shrink in _SHRINK:
            spread = ((_rz(kin, best) - t_rz).norm(dim=-1) * shrink).clamp_min(1e-4)
            best = _refine(kin, capsules, cells, cell, best, t_rz, local, spread, gen, admit)
        p0 = kin.position(best.to(kin.dtype)).double()  # q1 = 0: tool0 at the azimuth of p0
        best[:, 0] = torch.remainder(azimuth - torch.atan2(p0[:, 1], p0[:, 0]) + _PI, 2 * _PI) - _PI
        q[mine] = best
        point[mine] = kin.position(best.to(kin.dtype)).double()
    if not reference:
        _bisect(kin, q_start[rows], target[rows], point, q, rows, steps, grid, admit)
    distance = (point - target).norm(dim=-1)
    if reference:
        reach = Reach(distance <= _REFERENCE_TOL, q.to(kin.dtype), reach.cell)
    return Nearest(point.to(kin.dtype), distance.to(kin.dtype), q.to(kin.dtype), reach, target.to(kin.dtype))
