"""The arm's collision geometry: capsules per URDF link, the one source for the URDF, PyBullet and torch.

Every shape is a capsule (the points within ``radius`` of the segment p0-p1; p0 == p1 is a sphere),
because capsule-capsule distance has a closed form that a batched torch model evaluates in every env
step (``ur10rl.kinematics.collision``), while the URDF writes each capsule as a standard cylinder
plus two spheres (``ur10rl.kinematics.urdf``), which PyBullet, urdfdom and Pinocchio all read.

The capsules are derived from ``conf/robot/<name>.yaml``: its ``geometry:`` radii and offsets and the
DH lengths. Each part keeps the far extent of the flat-faced cylinder it replaces: a cylinder's axis
segment is shortened by its radius at a free end, so that the rounded cap reaches where the flat face
was; a part as squat as it is wide becomes a sphere (the base column, the flange). One exception:
the shoulder's joint-2 housing keeps its full radius out to the forearm's layer, so that the folded
forearm always meets it (``ur10rl.kinematics.cells`` relies on that), and its cap ends 8 mm past the
old face, inside the upper arm tube. Which pairs are checked follows PyBullet's
``URDF_USE_SELF_COLLISION_EXCLUDE_PARENT`` (see ``SELF_COLLISION_PAIRS``).

Frames: each capsule lies in its link's frame (ur_description's link frames, see ``urdf.py``), m.
``base_link`` is turned by pi about z from the controller Base frame; the base column is symmetric
about z, so it reads the same in both.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from ur10rl.kinematics.model import RobotModel

__all__ = [
    "GEOMETRY_LINKS",
    "MOUNTING_SURFACE_LINKS",
    "MOVING_LINKS",
    "SELF_COLLISION_PAIRS",
    "URDF_CHAIN",
    "Capsule",
    "link_capsules",
]

Point = tuple[float, float, float]

# The six links the joints move, in chain order (joint i moves MOVING_LINKS[i]).
MOVING_LINKS = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
# The URDF's serial chain from the root, frame-only links included (``base`` is the controller Base
# frame between base_link and the shoulder; tool0, the flange frame, follows wrist_3_link).
URDF_CHAIN = ("base_link", "base", *MOVING_LINKS)
# Links that carry geometry, in chain order.
GEOMETRY_LINKS = ("base_link", *MOVING_LINKS)


def _checked_pairs() -> tuple[tuple[str, str], ...]:
    adjacent = set(itertools.pairwise(URDF_CHAIN))
    return tuple(p for p in itertools.combinations(GEOMETRY_LINKS, 2) if p not in adjacent)


SELF_COLLISION_PAIRS: tuple[tuple[str, str], ...] = _checked_pairs()
"""Link pairs PyBullet checks for self-collision with ``URDF_USE_SELF_COLLISION_EXCLUDE_PARENT``.

Every pair of links with geometry except a direct parent and child: a joint's two sides touch at the
joint by construction. The frame-only ``base`` link sits between base_link and shoulder_link, so that
pair is checked (the 1 cm gap of ``geometry.base_gap`` keeps it apart at every configuration).
16 pairs for the 7 links with geometry.
"""

MOUNTING_SURFACE_LINKS = ("upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
"""Links checked against the mounting surface, the plane z = 0 of the Base frame.

Every moving link that can reach it. base_link stands on the plane (its column is the mount) and is
not checked. shoulder_link turns only about the vertical axis 1, so its lowest point stays at
``d1 - shoulder_radius`` (5 cm on the UR10) at every configuration: checking it could only cost time.
"""


@dataclass(frozen=True)
class Capsule:
    """The points within ``radius`` of the segment p0-p1 (link frame, m); p0 == p1 is a sphere."""

    p0: Point
    p1: Point
    radius: float

    @property
    def length(self) -> float:
        """Length of the axis segment (m); 0 for a sphere."""
        return math.dist(self.p0, self.p1)

    @property
    def is_sphere(self) -> bool:
        return self.p0 == self.p1


def _sphere(centre: Point, radius: float) -> Capsule:
    return Capsule(centre, centre, radius)


def _rounded(start: Point, face: Point, radius: float, what: str) -> Capsule:
    """The capsule for a cylinder from ``start`` to a flat ``face``: its cap reaches where the face was.

    The start end is left where it is: it lies inside another part of the same link or on a joint
    axis, where the round cap stands for the joint housing about that axis.
    """
    length = math.dist(start, face)
    if length < radius:
        raise ValueError(f"geometry: {what} is shorter ({length:.4f} m) than its radius ({radius} m)")
    k = (length - radius) / length
    end = tuple(s + k * (f - s) for s, f in zip(start, face, strict=True))
    return Capsule(start, (end[0], end[1], end[2]), radius)


def link_capsules(model: RobotModel) -> dict[str, tuple[Capsule, ...]]:
    """The capsules of each link in ``GEOMETRY_LINKS`` (link frames, m), from the robot config.

    Raises:
        KeyError: a ``geometry:`` key is missing from the robot config.
        ValueError: the numbers give a part shorter than its radius (it would need to be a sphere).
    """
    g = model.geometry
    d1, a2, a3, d4, d5, d6 = model.d[0], model.a[1], model.a[2], model.d[3], model.d[4], model.d[5]
    r_base, r_sh, r_ua = g["base_radius"], g["shoulder_radius"], g["upper_arm_radius"]
    r_fa, r_w = g["forearm_radius"], g["wrist_radius"]
    z_ua, z_fa = g["upper_arm_offset"], g["forearm_offset"]
    base_top = d1 - r_sh - g["base_gap"]  # the shoulder housing's bottom is at d1 - r_sh
    return {
        # base column (a squat disc, 4 cm by 15 cm): a sphere whose top is the column's top
        "base_link": (_sphere((0.0, 0.0, base_top - r_base), r_base),),
        # pan housing about z (as tall as wide: the sphere at the joint) joined with the joint-2
        # housing along the link's -y out to the upper arm tube; at full radius at least out to the
        # forearm's layer, where the folded forearm meets it (its cap then ends inside the tube)
        "shoulder_link": (Capsule((0.0, 0.0, 0.0), (0.0, -max(z_ua - r_ua - r_sh, z_fa), 0.0), r_sh),),
        # upper arm: the tube along x (already a capsule), offset along the joint axis z; the elbow
        # housing from the tube down the elbow axis to the forearm's layer
        "upper_arm_link": (
            Capsule((0.0, 0.0, z_ua), (a2, 0.0, z_ua), r_ua),
            _rounded((a2, 0.0, z_ua), (a2, 0.0, z_fa), r_ua, "elbow housing"),
        ),
        # forearm: the tube to the wrist; the housing up the wrist-1 axis to the wrist-1 link
        "forearm_link": (
            Capsule((0.0, 0.0, z_fa), (a3, 0.0, z_fa), r_fa),
            _rounded((a3, 0.0, z_fa), (a3, 0.0, d4 - r_w), r_w, "wrist-1 housing"),
        ),
        # wrists 1 and 2: from the joint axis out along the link to the next joint's housing
        "wrist_1_link": (_rounded((0.0, 0.0, 0.0), (0.0, -(d5 - r_w), 0.0), r_w, "wrist-2 housing"),),
        "wrist_2_link": (
            _rounded((0.0, 0.0, 0.0), (0.0, d6 - g["flange_thickness"], 0.0), r_w, "wrist-3 housing"),
        ),
        # wrist 3: the flange disc behind tool0 (2 cm by 9 cm): a sphere whose front is the flange
        "wrist_3_link": (_sphere((0.0, 0.0, -r_w), r_w),),
    }
