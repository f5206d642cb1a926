"""Start configurations and targets of the reach task (also the distribution evaluation reports on).

Starts are uniform within the joint limits, kept only where Algorithm 5 says NORMAL, the TCP is
at z >= ``min_tcp_height`` and (with a checker) the arm is free of self-collision. Targets are the
TCP of another such configuration, at least ``min_target_distance`` from the start TCP and, with a
curriculum radius r, within r of it (found by perturbing the start in joint space, so small radii
cost no more than large ones). With
``plane="xz"`` both are turned about the base axis so their TCP lies at y = 0 (the paper's setting;
turning q1 changes no singularity metric).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

from ur10rl.kinematics import Kinematics, Metrics

__all__ = ["ReachSampler"]

_MAX_ROUNDS = 200
_TRIES = 16  # joint-space candidates per start and round when a curriculum radius is set


class ReachSampler:
    """Draws start configurations (N, 6) rad and targets (N, 3) m in the Base frame.

    Args:
        kin: kinematics of the arm (its limits bound the samples).
        is_normal: Metrics -> (N,) bool, True where Algorithm 5 answers NORMAL at rest.
        min_tcp_height, min_target_distance: m.
        plane: None or "xz".
        collision_free: q (N, 6) -> (N,) bool, True where the arm does not touch itself; None: no check.
    """

    def __init__(
        self,
        kin: Kinematics,
        is_normal: Callable[[Metrics], Tensor],
        min_tcp_height: float,
        min_target_distance: float,
        plane: str | None = None,
        collision_free: Callable[[Tensor], Tensor] | None = None,
    ) -> None:
        if plane not in (None, "xz"):
            raise ValueError(f"plane must be None or 'xz', got {plane!r}")
        self.kin, self.is_normal, self.plane = kin, is_normal, plane
        self.collision_free = collision_free
        self.min_tcp_height, self.min_target_distance = min_tcp_height, min_target_distance

    def _valid(self, q: Tensor) -> tuple[Tensor, Tensor]:
        state = self.kin.evaluate(q)
        tcp = state.pose[..., :3, 3]
        inside = ((q >= self.kin.q_min) & (q <= self.kin.q_max)).all(-1)
        ok = inside & (tcp[..., 2] >= self.min_tcp_height) & self.is_normal(state.metrics)
        if self.collision_free is not None and bool(ok.any()):
            idx = ok.nonzero().squeeze(-1)
            ok[idx] = self.collision_free(q[idx])  # checked last: the costliest test
        return ok, tcp

    def _to_plane(self, q: Tensor, generator: torch.Generator) -> Tensor:
        """Turn q1 so the TCP lies at y = 0 (on either side of the base, at random)."""
        if self.plane is None:
            return q
        tcp = self.kin.forward(q)[..., :3, 3]
        azimuth = torch.atan2(tcp[..., 1], tcp[..., 0])
        side = torch.randint(0, 2, azimuth.shape, generator=generator, device=q.device).to(q.dtype) * torch.pi
        q1 = torch.remainder(q[..., 0] - azimuth + side + torch.pi, 2 * torch.pi) - torch.pi
        return torch.cat([q1.unsqueeze(-1), q[..., 1:]], -1)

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
            ok, cand_tcp = self._valid(cand)
            good = ok.nonzero().squeeze(-1)[: todo.numel()]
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
        n = q_start.shape[0]
        if radius is not None and radius <= self.min_target_distance:
            raise ValueError(
                f"curriculum radius {radius} m must exceed min_target_distance {self.min_target_distance} m"
            )
        target = torch.empty_like(tcp_start)
        todo = torch.arange(n, device=q_start.device)
        for _ in range(rounds):
            k = todo.numel()
            if radius is None:
                cand, cand_tcp = self.configurations(k, generator)
                owner = torch.arange(k, device=q_start.device)
                ok = torch.ones(k, dtype=torch.bool, device=q_start.device)
            else:
                # _TRIES candidates per start; joint steps of up to ~radius rad move the TCP by ~radius m
                owner = torch.arange(k, device=q_start.device).repeat_interleave(_TRIES)
                shape = (k * _TRIES, 6)
                step = (
                    torch.rand(shape, generator=generator, dtype=q_start.dtype, device=q_start.device) * 2 - 1
                )
                scale = torch.rand(
                    shape[0], 1, generator=generator, dtype=q_start.dtype, device=q_start.device
                )
                cand = self._to_plane(q_start[todo][owner] + step * scale * radius, generator)
                ok, cand_tcp = self._valid(cand)
            dist = (cand_tcp - tcp_start[todo][owner]).norm(dim=-1)
            ok = ok & (dist >= self.min_target_distance)
            if radius is not None:
                ok = ok & (dist <= radius)
            # one accepted candidate per start (any will do: all are valid)
            first = torch.full((k,), -1, dtype=torch.long, device=q_start.device)
            hits = ok.nonzero().squeeze(-1).flip(0)
            first[owner[hits]] = hits
            found = first >= 0
            target[todo[found]] = cand_tcp[first[found]]
            todo = todo[~found]
            if todo.numel() == 0:
                break
        if strict and todo.numel():
            raise RuntimeError(f"could not sample targets within {radius} m for {todo.numel()} starts")
        if strict:
            return target
        missing = torch.zeros(n, dtype=torch.bool, device=q_start.device)
        missing[todo] = True
        return target, ~missing
