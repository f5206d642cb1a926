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

Drawing target *configurations* uniformly weights positions by how many configurations of the cell
reach them. ``WorkspaceTargets.share`` of the targets are drawn by *position* instead, uniform in
Cartesian space (within the curriculum radius, else over the workspace), kept where a NORMAL,
contact-free configuration of the start's cell reaches them (``cells.reachable``).
``workspace_positions`` draws held-out targets the way a user gives them: uniform over the workspace
shell, whichever cell reaches them (``eval.targets=workspace``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from ur10rl.kinematics import Kinematics, Metrics
from ur10rl.kinematics.cells import SingularityCells, reachable

__all__ = ["ReachSampler", "WorkspaceTargets"]

_MAX_ROUNDS = 200
_TRIES = 16  # joint-space candidates per start and round when a curriculum radius is set
_CELL_TRIES = 16  # candidates per start and round drawn inside its cell (whole workspace)
_SHOULDER_MARGIN = 0.6  # rad beyond a quarter turn on each side of a shoulder band's centre
_POSITION_TRIES = 4  # Cartesian candidates per start and round (about half land where the cell reaches)


@dataclass(frozen=True)
class WorkspaceTargets:
    """Targets drawn by position (``task.workspace_targets``): ``share`` of them, uniform in Cartesian
    space, kept where a configuration of the start's cell with mu >= ``min_mu``, kappa <= ``max_kappa``
    (Algorithm 5 NORMAL at rest) and ``clearance`` m from contact reaches them, on a ``grid`` x
    ``grid`` sampling of the free angles (coarse: a position reached only through a narrow window is
    rejected, never a wrong one kept)."""

    share: float = 0.0
    min_mu: float = 0.05
    max_kappa: float = 50.0
    clearance: float = 0.0
    grid: int = 12

    @staticmethod
    def reach(model) -> float:
        """m, a bound on tool0's distance from the base axis (and above the shoulder): the DH lengths."""
        return abs(model.a[1]) + abs(model.a[2]) + sum(abs(d) for d in model.d[3:])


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
        workspace: the share of targets drawn uniform in Cartesian space (``WorkspaceTargets``).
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
        workspace: WorkspaceTargets | None = None,
    ) -> None:
        if plane not in (None, "xz"):
            raise ValueError(f"plane must be None or 'xz', got {plane!r}")
        if workspace is not None and workspace.share > 0 and (plane is not None or cells is None):
            raise ValueError("targets by position need the start's cells and no plane (task.plane: null)")
        self.kin, self.is_normal, self.plane = kin, is_normal, plane
        self.collision_free, self.cells = collision_free, cells
        self.workspace = workspace or WorkspaceTargets()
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
        within ``radius`` of the start's. A ``workspace.share`` of the rows is drawn by position
        (``_positions_in_cell``), the rest, and those it finds nothing for, as configurations. Rows
        not found in ``rounds`` rounds hold garbage.
        """
        if radius is not None and radius <= self.min_target_distance:
            raise ValueError(
                f"curriculum radius {radius} m must exceed min_target_distance {self.min_target_distance} m"
            )
        share = self.workspace.share
        if share <= 0.0:
            return self._configurations_in_cell(q_start, tcp_start, radius, generator, rounds)
        n = q_start.shape[0]
        by_position = torch.rand(n, generator=generator, device=q_start.device) < share
        q_target, target = torch.empty_like(q_start), torch.empty_like(tcp_start)
        found = torch.zeros(n, dtype=torch.bool, device=q_start.device)
        if bool(by_position.any()):
            rows = by_position
            q_target[rows], target[rows], found[rows] = self._positions_in_cell(
                q_start[rows], tcp_start[rows], radius, generator, rounds
            )
        rows = ~found  # the others, and the starts the coarse grid found no position for
        if bool(rows.any()):
            q_target[rows], target[rows], found[rows] = self._configurations_in_cell(
                q_start[rows], tcp_start[rows], radius, generator, rounds
            )
        return q_target, target, found

    def _box(self, centre: Tensor | None, radius: float | None, m: int, generator: torch.Generator) -> Tensor:
        """m positions (m, 3) m: uniform in the cube of half-side ``radius`` about each centre (m, 3),
        or (radius None) in the cylinder about the base axis that holds the workspace, from
        ``min_tcp_height`` up (``WorkspaceTargets.reach``); the caller keeps the ones it wants."""
        kin = self.kin
        u = torch.rand(m, 3, generator=generator, dtype=kin.dtype, device=kin.device)
        if radius is not None:
            return centre + (2 * u - 1) * radius
        reach = self.workspace.reach(kin.model)
        r, turn = reach * u[:, 0].sqrt(), 2 * torch.pi * u[:, 1]
        top = kin.model.d[0] + reach
        z = self.min_tcp_height + u[:, 2] * (top - self.min_tcp_height)
        return torch.stack([r * torch.cos(turn), r * torch.sin(turn), z], -1)

    def _by_position(
        self, tcp_start: Tensor, radius: float | None, generator: torch.Generator, rounds: int, accept,
    ) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
        """The draw of targets by position: per start and round ``_POSITION_TRIES`` candidates
        (``_box``) at least ``min_target_distance`` from its TCP (and within ``radius`` if set) go to
        ``accept(rows, cand)`` -> (ok (M,) bool, configuration (M, 6)), ``rows`` the starts they are
        for; each start takes its first accepted one. Returns (target (n, 3), its configuration
        (n, 6), found (n,) bool), garbage where not found in ``rounds`` rounds."""
        n, dev = tcp_start.shape[0], tcp_start.device
        target = torch.empty_like(tcp_start)
        goal = torch.empty(n, 6, dtype=tcp_start.dtype, device=dev)
        todo = torch.arange(n, device=dev)
        for _ in range(rounds):
            k = todo.numel()
            owner = todo.repeat_interleave(_POSITION_TRIES)
            centre = tcp_start[owner]
            cand = self._box(centre, radius, owner.numel(), generator)
            dist = (cand - centre).norm(dim=-1)
            keep = (dist >= self.min_target_distance) & (cand[:, 2] >= self.min_tcp_height)
            if radius is not None:
                keep &= dist <= radius
            idx = keep.nonzero().squeeze(-1)
            ok = torch.zeros(owner.numel(), dtype=torch.bool, device=dev)
            cand_goal = torch.empty(owner.numel(), 6, dtype=tcp_start.dtype, device=dev)
            if idx.numel():
                ok[idx], cand_goal[idx] = accept(owner[idx], cand[idx])
            hit = ok.reshape(k, _POSITION_TRIES)
            has = hit.any(-1)
            pick = torch.arange(k, device=dev) * _POSITION_TRIES + hit.to(torch.uint8).argmax(-1)
            target[todo[has]], goal[todo[has]] = cand[pick[has]], cand_goal[pick[has]]
            todo = todo[~has]
            if todo.numel() == 0:
                break
        found = torch.ones(n, dtype=torch.bool, device=dev)
        found[todo] = False
        return target, goal, found

    def _positions_in_cell(
        self, q_start: Tensor, tcp_start: Tensor, radius: float | None, generator: torch.Generator,
        rounds: int,
    ) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
        """Like ``_configurations_in_cell``, but the target position is uniform in Cartesian space
        (within ``radius`` of the start TCP, else over the workspace), kept where some configuration of
        the start's cell that is NORMAL at rest and free of contact reaches it (``cells.reachable``
        on a coarse grid, ``WorkspaceTargets.grid``); that configuration is the target's."""
        w = self.workspace

        def in_cell(rows: Tensor, cand: Tensor) -> tuple[Tensor, Tensor]:
            r = reachable(self.kin, q_start[rows], cand, min_mu=w.min_mu, max_kappa=w.max_kappa,
                          clearance=w.clearance, grid=w.grid, rows=64)  # fmt: skip
            return r.ok, r.q.to(q_start.dtype)

        target, q_target, found = self._by_position(tcp_start, radius, generator, rounds, in_cell)
        return q_target, target, found

    def workspace_positions(self, tcp_start: Tensor, generator: torch.Generator) -> Tensor:
        """One target (n, 3) m per start TCP (n, 3), the way a user gives them: uniform in Cartesian
        space over the workspace shell (z >= ``min_tcp_height``, some configuration of any cell within
        the limits and free of self-collision reaches it: ``cells.reachable`` with no start, on the
        coarse ``WorkspaceTargets.grid``), at least ``min_target_distance`` from the start TCP.
        Whether the start's cell reaches it is not asked: that is what an evaluation on them measures."""

        def in_shell(rows: Tensor, cand: Tensor) -> tuple[Tensor, Tensor]:
            r = reachable(self.kin, None, cand, min_mu=0.0, max_kappa=float("inf"), clearance=0.0,
                          grid=self.workspace.grid, rows=64)  # fmt: skip
            return r.ok, r.q.to(tcp_start.dtype)

        target, _, found = self._by_position(tcp_start, None, generator, _MAX_ROUNDS, in_shell)
        if not bool(found.all()):
            raise RuntimeError(
                f"could not sample {tcp_start.shape[0]} workspace targets in {_MAX_ROUNDS} rounds"
            )
        return target

    def _configurations_in_cell(
        self, q_start: Tensor, tcp_start: Tensor, radius: float | None, generator: torch.Generator,
        rounds: int,
    ) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
        """``target_configurations`` by configuration: the TCP of a valid configuration (of the
        start's cell with ``cells``), within ``radius`` of the start TCP if set."""
        n, dev = q_start.shape[0], q_start.device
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
