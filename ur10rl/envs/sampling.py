"""Start configurations and targets of the reach task (also the distribution evaluation reports on).

Starts are uniform within the joint limits, kept only where Algorithm 5 says NORMAL, the TCP is
at z >= ``min_tcp_height`` and (with a checker) the arm touches neither itself nor the surface it
is mounted on. Targets are the TCP of another such configuration, at least ``min_target_distance``
from the start TCP and, with a curriculum radius r, within r of it (found by perturbing the start in
joint space, so small radii cost no more than large ones). With a ``cells`` map (the default of the
envs), the target configuration also lies in the start's singularity-free cell
(``ur10rl.kinematics.cells``): a target only reachable through a singularity would end every safe
episode in an Algorithm 5 stop or a timeout. With ``plane="xz"`` both are turned about the base
axis so their TCP lies at y = 0 (the paper's setting; turning q1 changes no singularity metric).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ur10rl.kinematics import Kinematics, Metrics
from ur10rl.kinematics.cells import SingularityCells

__all__ = ["ReachSampler"]

_MAX_ROUNDS = 200
_TRIES = 16  # joint-space candidates per start and round when a curriculum radius is set
_CELL_TRIES = 16  # candidates per start and round drawn inside its cell (whole workspace)
_SHOULDER_MARGIN = 0.6  # rad beyond a quarter turn on each side of a shoulder band's centre


class ReachSampler:
    """Draws start configurations (N, 6) rad and targets (N, 3) m in the Base frame.

    Args:
        kin: kinematics of the arm (its limits bound the samples).
        is_normal: Metrics -> (N,) bool, True where Algorithm 5 answers NORMAL at rest.
        min_tcp_height, min_target_distance: m.
        plane: None or "xz".
        collision_free: q (N, 6) -> (N,) bool, True where the arm touches neither itself nor the
            mounting surface (``SelfCollisionChecker``); None: no check.
        cells: singularity-free cells of the arm; target configurations are drawn from the start's
            cell. None: from anywhere in the joint limits (targets a safe motion may not reach).
    """

    def __init__(
        self,
        kin: Kinematics,
        is_normal: Callable[[Metrics], Tensor],
        min_tcp_height: float,
        min_target_distance: float,
        plane: str | None = None,
        collision_free: Callable[[Tensor], Tensor] | None = None,
        cells: SingularityCells | None = None,
    ) -> None:
        if plane not in (None, "xz"):
            raise ValueError(f"plane must be None or 'xz', got {plane!r}")
        self.kin, self.is_normal, self.plane = kin, is_normal, plane
        self.collision_free, self.cells = collision_free, cells
        self.min_tcp_height, self.min_target_distance = min_tcp_height, min_target_distance

    def _first_valid(
        self, cand: Tensor, tcp: Tensor, owner: Tensor, k: int, ok: Tensor, need: Tensor
    ) -> Tensor:
        """Indices into ``cand`` of the first ``need[o]`` valid candidates of each owner o < k.

        ``tcp`` (M, 3) is the candidates' TCP position (the caller has it already). Returns (k, max
        need) int64, -1 where an owner has fewer. ``ok`` (M,) pre-filters. The tests
        run cheapest first on what is left (limits and TCP height from FK, then Algorithm 5 at rest,
        then self-collision only on candidates that would be taken), so a batch of many candidates
        costs a few FK passes, not a collision check each. Which candidates are taken does not
        depend on this order: always the first valid ones.
        """
        kin = self.kin
        ok = ok & ((cand >= kin.q_min) & (cand <= kin.q_max)).all(-1) & (tcp[..., 2] >= self.min_tcp_height)
        idx = ok.nonzero().squeeze(-1)
        if idx.numel():
            ok[idx] = self.is_normal(kin.metrics(cand[idx]))
        checked = torch.zeros_like(ok)
        while True:
            taken = self._take(ok, owner, k, need)
            if self.collision_free is None:
                return taken
            new = taken[taken >= 0]
            new = new[~checked[new]]
            if new.numel() == 0:
                return taken
            checked[new] = True
            ok[new] = self.collision_free(cand[new])

    @staticmethod
    def _take(ok: Tensor, owner: Tensor, k: int, need: Tensor) -> Tensor:
        """(k, max need): the first need[o] indices i with ok[i] and owner[i] == o, in index order."""
        width = max(int(need.max()) if need.numel() else 0, 1)
        out = torch.full((k, width), -1, dtype=torch.long, device=ok.device)
        hits = ok.nonzero().squeeze(-1)
        if hits.numel() == 0:
            return out
        who = owner[hits]  # candidates are grouped by owner in index order (repeat_interleave / arange)
        order = torch.argsort(who, stable=True)
        hits, who = hits[order], who[order]
        start = torch.searchsorted(who, torch.arange(k, device=ok.device))
        rank = torch.arange(hits.numel(), device=ok.device) - start[who]
        keep = rank < need[who]
        out[who[keep], rank[keep]] = hits[keep]
        return out

    def _to_plane(self, q: Tensor, generator: torch.Generator) -> Tensor:
        """Turn q1 so the TCP lies at y = 0 (on either side of the base, at random)."""
        if self.plane is None:
            return q
        tcp = self.kin.forward(q)[..., :3, 3]
        azimuth = torch.atan2(tcp[..., 1], tcp[..., 0])
        side = torch.randint(0, 2, azimuth.shape, generator=generator, device=q.device).to(q.dtype) * torch.pi
        q1 = torch.remainder(q[..., 0] - azimuth + side + torch.pi, 2 * torch.pi) - torch.pi
        return torch.cat([q1.unsqueeze(-1), q[..., 1:]], -1)

    def _in_cells(self, cell: Tensor, generator: torch.Generator) -> Tensor:
        """One configuration (M, 6) per cell index (M, 3), uniform over the cell near its centre
        (``SingularityCells.draw``); a draw outside its cell or the limits is the caller's to reject."""
        kin = self.kin
        u = torch.rand(cell.shape[0], 6, generator=generator, dtype=kin.dtype, device=kin.device)
        return self.cells.draw(cell, u, kin.q_min, kin.q_max, _SHOULDER_MARGIN)

    def configurations(self, n: int, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """n valid configurations (n, 6) and their TCP positions (n, 3)."""
        kin = self.kin
        q = torch.empty(n, 6, dtype=kin.dtype, device=kin.device)
        tcp = torch.empty(n, 3, dtype=kin.dtype, device=kin.device)
        todo = torch.arange(n, device=kin.device)
        for _ in range(_MAX_ROUNDS):
            m = max(2 * todo.numel(), 64)
            u = torch.rand(m, 6, generator=generator, dtype=kin.dtype, device=kin.device)
            cand = self._to_plane(kin.q_min + u * (kin.q_max - kin.q_min), generator)
            owner = torch.zeros(m, dtype=torch.long, device=kin.device)
            need = torch.tensor([todo.numel()], device=kin.device)
            cand_tcp = kin.position(cand)
            every = torch.ones(m, dtype=torch.bool, device=kin.device)
            good = self._first_valid(cand, cand_tcp, owner, 1, every, need)[0]
            good = good[good >= 0]
            take = todo[: good.numel()]
            q[take], tcp[take] = cand[good], cand_tcp[good]
            todo = todo[good.numel() :]
            if todo.numel() == 0:
                return q, tcp
        raise RuntimeError(f"could not sample {n} valid start configurations in {_MAX_ROUNDS} rounds")

    def pairs(self, n: int, radius: float | None, generator: torch.Generator) -> tuple[Tensor, Tensor]:
        """n (start configuration (n, 6), target (n, 3)) pairs; a start without a target is redrawn."""
        q, tcp = self.configurations(n, generator)
        target, found = self.targets(q, tcp, radius, generator, rounds=20, strict=False)
        for _ in range(_MAX_ROUNDS):
            if bool(found.all()):
                return q, target
            idx = (~found).nonzero().squeeze(-1)
            q[idx], tcp[idx] = self.configurations(idx.numel(), generator)
            target[idx], found[idx] = self.targets(
                q[idx], tcp[idx], radius, generator, rounds=20, strict=False
            )
        raise RuntimeError(f"could not sample {n} start/target pairs within {radius} m")

    def targets(
        self,
        q_start: Tensor,
        tcp_start: Tensor,
        radius: float | None,
        generator: torch.Generator,
        rounds: int = _MAX_ROUNDS,
        strict: bool = True,
    ):
        """One target (n, 3) per start: the TCP of a valid configuration, within ``radius`` if set.

        With ``strict=False`` returns (target, found (n,) bool) instead of raising for starts that
        got no target in ``rounds`` rounds (a start boxed in by singular or colliding neighbours).
        """
        _, target, found = self.target_configurations(q_start, tcp_start, radius, generator, rounds)
        if strict and not bool(found.all()):
            missing = int((~found).sum())
            raise RuntimeError(f"could not sample targets within {radius} m for {missing} starts")
        return target if strict else (target, found)

    def target_configurations(
        self, q_start: Tensor, tcp_start: Tensor, radius: float | None, generator: torch.Generator,
        rounds: int = _MAX_ROUNDS,
    ) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
        """(target configuration (n, 6), its TCP (n, 3), found (n,) bool), one per start.

        With ``cells`` set, the configuration lies in its start's cell; with ``radius``, its TCP
        within ``radius`` of the start's. Rows not found in ``rounds`` rounds hold garbage.
        """
        n, dev = q_start.shape[0], q_start.device
        if radius is not None and radius <= self.min_target_distance:
            raise ValueError(
                f"curriculum radius {radius} m must exceed min_target_distance {self.min_target_distance} m"
            )
        q_target, target = torch.empty_like(q_start), torch.empty_like(tcp_start)
        todo = torch.arange(n, device=dev)
        for _ in range(rounds):
            k = todo.numel()
            if self.cells is not None:
                start_cell = self.cells.index(q_start[todo])
            if radius is None and self.cells is None:  # any valid configuration
                cand, cand_tcp = self.configurations(k, generator)
                found = (cand_tcp - tcp_start[todo]).norm(dim=-1) >= self.min_target_distance
                q_target[todo[found]], target[todo[found]] = cand[found], cand_tcp[found]
                todo = todo[~found]
                if todo.numel() == 0:
                    break
                continue
            if radius is None:  # anywhere in the start's cell
                owner = torch.arange(k, device=dev).repeat_interleave(_CELL_TRIES)
                cand = self._to_plane(self._in_cells(start_cell[owner], generator), generator)
            else:  # _TRIES joint steps of up to ~radius rad: they move the TCP by ~radius m
                owner = torch.arange(k, device=dev).repeat_interleave(_TRIES)
                shape = (k * _TRIES, 6)
                step = torch.rand(shape, generator=generator, dtype=q_start.dtype, device=dev) * 2 - 1
                scale = torch.rand(shape[0], 1, generator=generator, dtype=q_start.dtype, device=dev)
                cand = self._to_plane(q_start[todo][owner] + step * scale * radius, generator)
            cand_tcp = self.kin.position(cand)
            dist = (cand_tcp - tcp_start[todo][owner]).norm(dim=-1)
            near = dist >= self.min_target_distance
            if radius is not None:
                near &= dist <= radius
            if self.cells is not None:
                near &= (self.cells.index(cand) == start_cell[owner]).all(-1)
            ones = torch.ones(k, dtype=torch.long, device=dev)
            first = self._first_valid(cand, cand_tcp, owner, k, near, ones)[:, 0]  # any valid one will do
            found = first >= 0
            q_target[todo[found]], target[todo[found]] = cand[first[found]], cand_tcp[first[found]]
            todo = todo[~found]
            if todo.numel() == 0:
                break
        found = torch.ones(n, dtype=torch.bool, device=dev)
        found[todo] = False
        return q_target, target, found
