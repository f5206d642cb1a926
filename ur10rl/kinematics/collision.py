"""Batched capsule collision model of the arm: self-collision and mounting-surface clearance in torch.

The same capsules as the URDF (``ur10rl.kinematics.geometry``), so that the fast kinematic env and
the safety filter judge collisions as PyBullet does, at about a microsecond per configuration instead
of a PyBullet call each. TorchScript-compatible: it is scripted into exported policies.

    coll = CapsuleCollision(load_robot_model("ur10"))
    d = coll.pair_distances(q)      # (*B, P) m, surface distance per checked capsule pair
    h = coll.ground_clearance(q)    # (*B, G) m, height above z = 0 less the radius
    hit = coll.collides(q, CONTACT_M)  # (*B,) bool: a contact, as PyBullet judges it

Frames: link frames by the DH chain in the controller Base frame; the mounting surface is its z = 0.
Layout inside: coordinates first, batch last ((3, rows, N)), so that a dot product is three
contiguous multiply-adds and a gather copies whole rows. On the CPU the batch runs in chunks that
stay in cache: whole batches of big temporaries cost more in page faults than in arithmetic.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from ur10rl.kinematics.geometry import (
    GEOMETRY_LINKS,
    MOUNTING_SURFACE_LINKS,
    SELF_COLLISION_PAIRS,
    Capsule,
    link_capsules,
)
from ur10rl.kinematics.model import RobotModel
from ur10rl.kinematics.tracing import tracing

__all__ = ["CONTACT_M", "CapsuleCollision", "segment_distance"]

#: The clearance (m) below which PyBullet's contact query reports a contact between these capsules: it
#: reports shapes that are about to touch too (self-contacts up to 3.3 mm apart, none at 0.16 mm;
#: tests/kinematics/test_collision.py measures the agreement). ``collides(q, CONTACT_M)`` judges as it
#: does; the kinematic env ends an episode there, as the PyBullet env does on a contact.
CONTACT_M = 0.003

# Relative size of a e - b^2 = a e sin^2(angle) below which two segments count as parallel: float32
# loses it to cancellation there, and any closest point of the overlap is as good.
_PARALLEL = 1e-6
# Squared distance (m^2) below which the distance's gradient is cut: sqrt has none at 0.
_TINY2 = 1e-18
# Pairs whose distance varies less than this (m) over the probe configurations are static.
_STATIC_M = 1e-9


def _reach(model: RobotModel, by_link: dict[str, tuple[Capsule, ...]]) -> list[float]:
    """For each joint j, a bound (m) on how fast any clearance can change as it turns: |d clearance| <=
    reach_j |dq_j|. Turning joint j moves the capsules of the links it carries rigidly, so a pair of
    two carried capsules keeps its distance, and a pair with one carried capsule (or the mounting
    surface) changes by at most the carried segment's displacement: its end points' distance from the
    axis, bounded by the chain of joint-origin offsets sqrt(a^2 + d^2) out to the link plus the end
    point's own offset. Joint 1 turns about the vertical axis of the base column, whose capsule lies
    on that axis, and the mounting surface is perpendicular to it: no clearance depends on it (0)."""
    moving = GEOMETRY_LINKS[1:]  # shoulder .. wrist 3: link j turns with joint j and every one before
    base_on_axis = all(abs(p[0]) + abs(p[1]) == 0.0 for c in by_link[GEOMETRY_LINKS[0]] for p in (c.p0, c.p1))
    if not base_on_axis:
        raise ValueError("geometry: the base column's capsule must lie on the joint-1 axis")
    a, d = model.a, model.d
    extent = [
        max(max(math.dist(c.p0, (0, 0, 0)), math.dist(c.p1, (0, 0, 0))) for c in by_link[k]) for k in moving
    ]
    out = [0.0]
    for j in range(1, 6):
        best, chain = 0.0, 0.0
        for k in range(j, 6):
            if k > j:
                chain += math.hypot(a[k - 1], d[k])
            best = max(best, chain + extent[k])
        out.append(best)
    return out


def _pair_reach(model: RobotModel, by_link: dict[str, tuple[Capsule, ...]], i: int, k: int) -> list[float]:
    """How fast (m per rad of each joint) the distance between a capsule of link i and one of link
    k > i (``GEOMETRY_LINKS`` indices; i = -1: the mounting surface) can change: only the joints
    between them move one relative to the other (joint j turns links j and beyond), each by at most
    the chain of joint-origin offsets from joint j out to link k plus link k's farthest end point.
    Joint 1 moves nothing relative to the base column (on its axis) or the mounting surface (its
    axis is the surface's normal)."""
    a, d = model.a, model.d
    extent = max(
        max(math.dist(c.p0, (0, 0, 0)), math.dist(c.p1, (0, 0, 0))) for c in by_link[GEOMETRY_LINKS[k]]
    )
    out = [0.0] * 6
    for j in range(max(i + 1, 2), k + 1):  # joints j = 1..6 turn links j..6; joint 1 changes nothing here
        chain = sum(math.hypot(a[m - 1], d[m]) for m in range(j, k))
        out[j - 1] = chain + extent
    return out


def _segment_distance(
    a0: Tensor,
    a1: Tensor,
    b0: Tensor,
    b1: Tensor,
    a: Tensor,
    e: Tensor,
    inv_a: Tensor,
    inv_e: Tensor,
    parallel_tol: float,
    tiny2: float,
) -> Tensor:
    """Distance between segments a0-a1 and b0-b1, coordinates first: (3, ...) -> (...).

    Ericson, Real-Time Collision Detection (2005), 5.1.9, without branches: ``a``, ``e`` are the
    squared lengths |a1 - a0|^2, |b1 - b0|^2 and ``inv_a``, ``inv_e`` their inverses, 0 for a
    zero-length segment (a point), so that its parameter stays 0. Parallel segments (a e - b^2 below
    ``parallel_tol`` a e) take the point of segment a closest to b0: any point of the overlap is a
    closest one, and the general formula would divide by ~0 there. The square root is cut below
    ``tiny2`` (m^2) so that the gradient stays finite where the segments cross.
    """
    d1, d2, r = a1 - a0, b1 - b0, a0 - b0
    b, c, f = (d1 * d2).sum(0), (d1 * r).sum(0), (d2 * r).sum(0)
    denom = a * e - b * b
    parallel = denom <= parallel_tol * a * e
    s_b0 = (-c * inv_a).clamp(0.0, 1.0)  # the point of segment a closest to b0
    s = torch.where(parallel, s_b0, ((b * f - c * e) / torch.where(parallel, 1.0, denom)).clamp(0.0, 1.0))
    t = (b * s + f) * inv_e
    s = torch.where(t < 0.0, s_b0, torch.where(t > 1.0, ((b - c) * inv_a).clamp(0.0, 1.0), s))
    t = t.clamp(0.0, 1.0)
    gap = r + d1 * s - d2 * t
    return torch.sqrt((gap * gap).sum(0).clamp_min(tiny2))


def _point_distance(p: Tensor, b0: Tensor, b1: Tensor, inv_e: Tensor, tiny2: float) -> Tensor:
    """Distance between points p and segments b0-b1 (1/|b1 - b0|^2 = ``inv_e``), (3, ...) -> (...)."""
    d2, r = b1 - b0, p - b0
    t = ((d2 * r).sum(0) * inv_e).clamp(0.0, 1.0)
    gap = r - d2 * t
    return torch.sqrt((gap * gap).sum(0).clamp_min(tiny2))


def _inverse(x: Tensor) -> Tensor:
    return torch.where(x > 0.0, 1.0 / torch.where(x > 0.0, x, 1.0), 0.0)


def segment_distance(p0: Tensor, p1: Tensor, q0: Tensor, q1: Tensor) -> Tensor:
    """Distance (*B,) between segments p0-p1 and q0-q1 given by end points (*B, 3) (p0 == p1: a point).

    The closed form ``CapsuleCollision`` uses; a capsule pair's surface distance is this less the two
    radii. Differentiable almost everywhere, finite for parallel and zero-length segments.
    """
    a0, a1, b0, b1 = (torch.movedim(x, -1, 0) for x in torch.broadcast_tensors(p0, p1, q0, q1))
    a, e = ((a1 - a0) ** 2).sum(0), ((b1 - b0) ** 2).sum(0)
    return _segment_distance(a0, a1, b0, b1, a, e, _inverse(a), _inverse(e), _PARALLEL, _TINY2)


def _take(flat: Tensor, at: Tensor, cols: Tensor, width: int) -> Tensor:
    """``flat`` viewed as (rows, width): entries [at (A, C) rows, cols (C, K) columns] -> (A, C, K), by
    one 1-D gather (about 4x faster than the 2-D index on the CPU)."""
    index = (at.unsqueeze(-1) * width + cols.unsqueeze(0)).reshape(-1)
    return flat.index_select(0, index).reshape(at.shape[0], cols.shape[0], cols.shape[1])


def _probe(model: RobotModel, n: int = 256) -> Tensor:
    """Fixed configurations uniform within the joint limits, (n, 6) float64: for telling static pairs."""
    g = torch.Generator().manual_seed(0)
    lo, hi = torch.tensor(model.q_min, dtype=torch.float64), torch.tensor(model.q_max, dtype=torch.float64)
    return lo + torch.rand(n, 6, generator=g, dtype=torch.float64) * (hi - lo)


def _snap(x: float) -> float:
    """cos or sin of a DH alpha with rounding noise removed (cos(pi/2) = 6e-17 -> 0), so that the
    chain can skip terms that vanish."""
    for exact in (0.0, 1.0, -1.0):
        if abs(x - exact) < 1e-12:
            return exact
    return x


def _f64(values: list[float]) -> Tensor:
    return torch.tensor(values, dtype=torch.float64).reshape(-1, 1)


class CapsuleCollision(nn.Module):
    """Signed distances between the arm's capsules and of the capsules above the mounting surface.

    Pairs: the capsule pairs of ``SELF_COLLISION_PAIRS`` (PyBullet's EXCLUDE_PARENT set). Pairs
    whose distance is the same at every configuration (the base column vs the shoulder housing, both
    on axis 1; wrist 1 vs the flange sphere, which turns about wrist 1's own segment) are left out
    unless ``include_static_pairs``: they would cap every clearance at their fixed gap (1 cm), so that
    ``collides(q, margin)`` with a margin above it would hold everywhere. They are checked apart once
    here, and listed in ``static_pairs`` with their distances.

    Args:
        model: the arm (DH chain and ``geometry:`` of ``conf/robot``).
        include_static_pairs: keep the static pairs in ``pair_distances`` (for comparisons with
            PyBullet, which checks them).
        chunk_size: configurations per pass on the CPU (other devices take the batch at once).

    Attributes:
        capsule_links: the link of each capsule (K,), in the order of ``end_points``.
        pair_links: (link a, link b) of each capsule pair, in the order of ``pair_distances``.
        ground_links: the link of each capsule in ``ground_clearance``.
        static_pairs: (link a, link b, distance in m) of the static capsule pairs.

    Raises:
        ValueError: a static pair overlaps (the arm would touch itself at every configuration), or
            ``chunk_size`` < 1.
    """

    # TorchScript reads the labels' types from their values; these two are for Python only
    __jit_ignored_attributes__ = ["static_pairs", "_pair_index"]  # noqa: RUF012

    def __init__(self, model: RobotModel, include_static_pairs: bool = False, chunk_size: int = 2048) -> None:
        super().__init__()
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
        self.parallel, self.tiny2, self.chunk_size = _PARALLEL, _TINY2, int(chunk_size)
        self.d = [float(v) for v in model.d]
        self.a = [float(v) for v in model.a]
        self.cos_alpha = [_snap(math.cos(v)) for v in model.alpha]
        self.sin_alpha = [_snap(math.sin(v)) for v in model.alpha]
        by_link = link_capsules(model)
        capsules = [(link, cap) for link in GEOMETRY_LINKS for cap in by_link[link]]
        self.capsule_links = [link for link, _ in capsules]
        # two end-point rows per capsule (a sphere's twice), link by link, in the link's frame
        local = [p for _, cap in capsules for p in (cap.p0, cap.p1)]
        self.register_buffer("end_local", torch.tensor(local, dtype=torch.float64).t().contiguous())
        count = [2 * self.capsule_links.count(name) for name in GEOMETRY_LINKS]
        self.link_rows = [sum(count[:i]) for i in range(len(count) + 1)]  # link i: rows [i] to [i + 1]
        # which local coordinates a link's points use (most lie on one axis: skip the zero terms)
        self.link_axes = [
            [any(p[c] != 0.0 for p in local[self.link_rows[i] : self.link_rows[i + 1]]) for c in range(3)]
            for i in range(len(GEOMETRY_LINKS))
        ]
        self.register_buffer("reach", _f64(_reach(model, by_link)))
        ground = [k for k, (link, _) in enumerate(capsules) if link in MOUNTING_SURFACE_LINKS]
        self.ground_links = [capsules[k][0] for k in ground]
        self.register_buffer(
            "ground_rows", torch.tensor([[2 * k for k in ground], [2 * k + 1 for k in ground]])
        )
        self.register_buffer("ground_radius", _f64([capsules[k][1].radius for k in ground]))
        pairs = [
            (i, j)
            for i, (link_i, _) in enumerate(capsules)
            for j, (link_j, _) in enumerate(capsules)
            if (link_i, link_j) in SELF_COLLISION_PAIRS
        ]
        self._set_pairs(capsules, pairs)
        self.static_pairs = []
        if not include_static_pairs:
            dist = self.pair_distances(_probe(model))
            static = (dist.amax(0) - dist.amin(0) < _STATIC_M).tolist()
            self.static_pairs = [(*self.pair_links[p], float(dist[0, p])) for p, s in enumerate(static) if s]
            if any(d <= 0.0 for *_, d in self.static_pairs):
                raise ValueError(f"geometry: capsules overlap at every configuration: {self.static_pairs}")
            self._set_pairs(
                capsules, [pair for pair, s in zip(self._pair_index, static, strict=True) if not s]
            )
        links = list(GEOMETRY_LINKS)
        rows = [_pair_reach(model, by_link, links.index(a), links.index(b)) for a, b in self.pair_links]
        rows += [_pair_reach(model, by_link, -1, links.index(g)) for g in self.ground_links]
        self.register_buffer("separation_reach", torch.tensor(rows, dtype=torch.float64))  # (P + G, 6)

    def _set_pairs(self, capsules: list[tuple[str, Capsule]], pairs: list[tuple[int, int]]) -> None:
        """Index tensors and per-pair constants (segment lengths are rigid) of the checked pairs.

        Two groups: segment-segment pairs, then pairs with a sphere (taken as side a), which need
        only the point-segment distance. ``pair_links`` follows that order.
        """
        sphere = [cap.is_sphere for _, cap in capsules]
        self._pair_index = [(i, j) for i, j in pairs if not (sphere[i] or sphere[j])]
        self._pair_index += [(i, j) for i, j in pairs if sphere[i] or sphere[j]]
        self.pair_links = [(capsules[i][0], capsules[j][0]) for i, j in self._pair_index]
        segs = [(i, j) for i, j in self._pair_index if not (sphere[i] or sphere[j])]
        points = [(i, j) if sphere[i] else (j, i) for i, j in self._pair_index if sphere[i] or sphere[j]]
        m = 2 * len(capsules)

        def rows(sides: list[list[int]]) -> Tensor:
            # rows of the (3 M, N) end points: side, coordinate, pair
            return torch.tensor([[c * m + k for k in side] for side in sides for c in range(3)]).reshape(-1)

        a0, a1 = [2 * i for i, _ in segs], [2 * i + 1 for i, _ in segs]
        b0, b1 = [2 * j for _, j in segs], [2 * j + 1 for _, j in segs]
        self.register_buffer("seg_rows", rows([a0, a1, b0, b1]))
        centre, p0, p1 = (
            [2 * i for i, _ in points],
            [2 * j for _, j in points],
            [2 * j + 1 for _, j in points],
        )
        self.register_buffer("point_rows", rows([centre, p0, p1]))
        seg_a, seg_e = (
            _f64([capsules[i][1].length ** 2 for i, _ in segs]),
            _f64([capsules[j][1].length ** 2 for _, j in segs]),
        )
        self.register_buffer("seg_a", seg_a)
        self.register_buffer("seg_e", seg_e)
        self.register_buffer("seg_inv_a", _inverse(seg_a))
        self.register_buffer("seg_inv_e", _inverse(seg_e))
        self.register_buffer("point_inv_e", _inverse(_f64([capsules[j][1].length ** 2 for _, j in points])))
        radius = [capsules[i][1].radius + capsules[j][1].radius for i, j in segs + points]
        self.register_buffer("radius_sum", _f64(radius))

    def _end_points(self, q: Tensor) -> Tensor:
        """Capsule end points in the Base frame, (3, M, N) m, for q (N, 6) rad.

        Link i's frame is the previous DH frame turned by q_i about z and moved d_i along it; the
        next DH frame adds Tx(a_i) Rx(alpha_i). Frames are carried as axis columns (3, N): a rotation
        about a frame's own axis mixes two columns, no 3x3 product is needed.
        """
        qt = q.t().contiguous()
        cq, sq = torch.cos(qt), torch.sin(qt)
        n = q.shape[0]
        eye = torch.eye(3, dtype=q.dtype, device=q.device)
        fx, fy, fz = eye[:, 0:1], eye[:, 1:2], eye[:, 2:3]
        fo = torch.zeros(3, 1, dtype=q.dtype, device=q.device)
        origins, xs, ys, zs = [fo], [-fx], [-fy], [fz]  # base_link: Rz(pi) from the Base frame
        for i in range(6):
            c, s = cq[i], sq[i]
            o = fo + self.d[i] * fz if self.d[i] != 0.0 else fo
            x = c * fx + s * fy
            y = c * fy - s * fx
            origins.append(o)
            xs.append(x)
            ys.append(y)
            zs.append(fz)
            fo = o + self.a[i] * x if self.a[i] != 0.0 else o
            fx = x
            ca, sa = self.cos_alpha[i], self.sin_alpha[i]
            # Rx(alpha): the UR's alphas (0, +-pi/2) only swap columns and signs
            if sa == 0.0:
                fy, fz = ca * y, ca * fz
            elif ca == 0.0:
                fy, fz = sa * fz, -sa * y
            else:
                fy, fz = ca * y + sa * fz, ca * fz - sa * y
        local = self.end_local.to(q.dtype).unsqueeze(-1)
        blocks: list[Tensor] = []
        for i in range(len(self.link_rows) - 1):
            lo, hi = self.link_rows[i], self.link_rows[i + 1]
            if hi > lo:
                p, axes = local[:, lo:hi], self.link_axes[i]
                e = origins[i][:, None]
                if axes[0]:
                    e = e + xs[i][:, None] * p[0]
                if axes[1]:
                    e = e + ys[i][:, None] * p[1]
                if axes[2]:
                    e = e + zs[i][:, None] * p[2]
                blocks.append(e.expand(3, hi - lo, n))
        return torch.cat(blocks, 1)

    def _pairs(self, ends: Tensor) -> Tensor:
        """Surface distance (P, N) m of each checked pair: closest points of two segments, less the radii."""
        dtype, n = ends.dtype, ends.shape[-1]
        flat = ends.reshape(-1, n)
        s = flat.index_select(0, self.seg_rows).reshape(4, 3, -1, n)
        p = flat.index_select(0, self.point_rows).reshape(3, 3, -1, n)
        seg = _segment_distance(
            s[0], s[1], s[2], s[3], self.seg_a.to(dtype), self.seg_e.to(dtype), self.seg_inv_a.to(dtype),
            self.seg_inv_e.to(dtype), self.parallel, self.tiny2,
        )  # fmt: skip
        point = _point_distance(p[0], p[1], p[2], self.point_inv_e.to(dtype), self.tiny2)
        return torch.cat([seg, point], 0) - self.radius_sum.to(dtype)

    def _ground(self, ends: Tensor) -> Tensor:
        """Height (G, N) m of each mounting-surface capsule's lowest point above z = 0, less its radius."""
        z = ends[2]
        lowest = torch.minimum(z.index_select(0, self.ground_rows[0]), z.index_select(0, self.ground_rows[1]))
        return lowest - self.ground_radius.to(ends.dtype)

    def _chunks(self, q: Tensor) -> list[Tensor]:
        flat = q.reshape(-1, 6)
        if not torch.jit.is_scripting() and tracing():  # torch.export: no branch on the batch size
            return [flat]
        if flat.device.type != "cpu" or flat.shape[0] <= self.chunk_size:
            return [flat]
        return list(flat.split(self.chunk_size))

    @torch.jit.export
    def end_points(self, q: Tensor) -> Tensor:
        """End points (*B, K, 2, 3) of every capsule (``capsule_links`` order) in the Base frame, m."""
        out = self._end_points(q.reshape(-1, 6)).permute(2, 1, 0)
        out = out.reshape(out.shape[0], -1, 2, 3)
        return out.reshape(q.shape[:-1] + out.shape[1:])

    @torch.jit.export
    def pair_distances(self, q: Tensor) -> Tensor:
        """Signed surface distances (*B, P) m per checked capsule pair, q (*B, 6) rad.

        Negative where two capsules overlap: by how much, while their segments do not cross.
        """
        out = torch.cat([self._pairs(self._end_points(x)) for x in self._chunks(q)], 1).t()
        return out.reshape(q.shape[:-1] + out.shape[-1:])

    @torch.jit.export
    def ground_clearance(self, q: Tensor) -> Tensor:
        """Height of each mounting-surface capsule above z = 0, less its radius: (*B, G) m, q (*B, 6) rad."""
        out = torch.cat([self._ground(self._end_points(x)) for x in self._chunks(q)], 1).t()
        return out.reshape(q.shape[:-1] + out.shape[-1:])

    @torch.jit.export
    def separations(self, q: Tensor) -> Tensor:
        """Every pair distance, then every ground clearance: (*B, P + G) m, q (*B, 6) rad. Row r
        changes by at most ``separation_reach[r] . |dq|`` (m) under a move dq."""
        parts: list[Tensor] = []
        for x in self._chunks(q):
            ends = self._end_points(x)
            parts.append(torch.cat([self._pairs(ends), self._ground(ends)], 0))
        out = torch.cat(parts, 1).t()
        return out.reshape(q.shape[:-1] + out.shape[-1:])

    @torch.jit.export
    def clearance(self, q: Tensor) -> Tensor:
        """The smallest of all pair distances and ground clearances, (*B,) m, for q (*B, 6) rad."""
        parts: list[Tensor] = []
        for x in self._chunks(q):
            ends = self._end_points(x)
            parts.append(torch.minimum(self._pairs(ends).amin(0), self._ground(ends).amin(0)))
        return torch.cat(parts).reshape(q.shape[:-1])

    @torch.jit.export
    def least_separation(self, q: Tensor, which: Tensor) -> Tensor:
        """The least of the separations ``which`` selects, over K states per row: (N,) m.

        q (N, K, 6) rad; which (N, P + G) bool, in ``separations`` order. Only the selected (row,
        separation) pairs are computed, so a row that needs one or two pairs of the 29 costs that much;
        inf where a row selects none. Equal to ``separations(q).amin(1)`` masked by ``which``, then the
        row's least.
        """
        n, k = q.shape[0], q.shape[1]
        out = torch.full((n,), float("inf"), dtype=q.dtype, device=q.device)
        if n == 0:
            return out
        ends = self._end_points(q.reshape(-1, 6))  # (3, M, N K); column r K + j: row r, state j
        flat = ends.reshape(-1)  # entry (row of the (3 M, N K) view) N K + column
        steps = torch.arange(k, device=q.device)
        n_seg, n_point = self.seg_a.shape[0], self.point_inv_e.shape[0]
        dtype = q.dtype
        r, s = which.nonzero().unbind(1)
        col = (r * k).unsqueeze(-1) + steps  # (C, K)
        seg = s < n_seg
        point = (s >= n_seg) & (s < n_seg + n_point)
        ground = s >= n_seg + n_point
        parts: list[Tensor] = []
        rows: list[Tensor] = []
        if bool(seg.any()):
            p, c = s[seg], col[seg]
            e = _take(flat, self.seg_rows.reshape(12, -1).index_select(1, p), c, n * k).reshape(
                4, 3, p.shape[0], k
            )
            dist = _segment_distance(
                e[0], e[1], e[2], e[3], self.seg_a.to(dtype).index_select(0, p),
                self.seg_e.to(dtype).index_select(0, p), self.seg_inv_a.to(dtype).index_select(0, p),
                self.seg_inv_e.to(dtype).index_select(0, p), self.parallel, self.tiny2,
            )  # fmt: skip
            parts.append(dist.amin(-1) - self.radius_sum.to(dtype).index_select(0, p)[:, 0])
            rows.append(r[seg])
        if bool(point.any()):
            p, c = s[point] - n_seg, col[point]
            e = _take(flat, self.point_rows.reshape(9, -1).index_select(1, p), c, n * k).reshape(
                3, 3, p.shape[0], k
            )
            inv_e = self.point_inv_e.to(dtype).index_select(0, p)
            dist = _point_distance(e[0], e[1], e[2], inv_e, self.tiny2)
            parts.append(dist.amin(-1) - self.radius_sum.to(dtype).index_select(0, p + n_seg)[:, 0])
            rows.append(r[point])
        if bool(ground.any()):
            g, c = s[ground] - n_seg - n_point, col[ground]
            z_rows = self.ground_rows.index_select(1, g) + 2 * ends.shape[1]  # (2, C): z after x and y
            z = _take(flat, z_rows, c, n * k)
            low = torch.minimum(z[0], z[1]).amin(-1)
            parts.append(low - self.ground_radius.to(dtype).index_select(0, g)[:, 0])
            rows.append(r[ground])
        if len(parts) == 0:
            return out
        return out.scatter_reduce(0, torch.cat(rows), torch.cat(parts), "amin")

    @torch.jit.export
    def collides(self, q: Tensor, margin: float = 0.0) -> Tensor:
        """(*B,) bool: some capsule pair or the mounting surface is closer than ``margin`` m at q (rad).

        NaN in q never passes as free: a NaN clearance is not >= margin.
        """
        return ~(self.clearance(q) >= margin)

    def forward(self, q: Tensor) -> Tensor:
        """``clearance(q)``, (*B,) m."""
        return self.clearance(q)
