"""The capsule geometry: which pairs are checked; each part keeps the extent of the primitive it replaced.

Golden values are the old URDF primitives' extents, worked out by hand from conf/robot/*.yaml.
"""

from __future__ import annotations

import dataclasses

import pytest

from ur10rl.kinematics import ROBOT_NAMES, load_robot_model
from ur10rl.kinematics.geometry import (
    GEOMETRY_LINKS,
    MOUNTING_SURFACE_LINKS,
    SELF_COLLISION_PAIRS,
    link_capsules,
)


def test_checked_pairs_are_all_but_parent_and_child():
    # 7 links with geometry: 21 pairs, less the 5 joints between two of them (the base-shoulder
    # joint passes through the frame-only ``base`` link, so that pair stays)
    assert len(SELF_COLLISION_PAIRS) == 16
    adjacent = {
        ("shoulder_link", "upper_arm_link"),
        ("upper_arm_link", "forearm_link"),
        ("forearm_link", "wrist_1_link"),
        ("wrist_1_link", "wrist_2_link"),
        ("wrist_2_link", "wrist_3_link"),
    }
    assert not adjacent & set(SELF_COLLISION_PAIRS)
    assert ("base_link", "shoulder_link") in SELF_COLLISION_PAIRS
    assert ("upper_arm_link", "wrist_1_link") in SELF_COLLISION_PAIRS
    assert all(a in GEOMETRY_LINKS and b in GEOMETRY_LINKS for a, b in SELF_COLLISION_PAIRS)


def test_mounting_surface_links_are_the_links_that_can_reach_it():
    assert set(MOUNTING_SURFACE_LINKS) == set(GEOMETRY_LINKS) - {"base_link", "shoulder_link"}


def _low(cap, axis: int) -> float:
    """The capsule's lowest coordinate along ``axis`` of its link frame (m)."""
    return min(cap.p0[axis], cap.p1[axis]) - cap.radius


def _high(cap, axis: int) -> float:
    return max(cap.p0[axis], cap.p1[axis]) + cap.radius


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_parts_keep_the_far_extent_of_the_old_primitives(robot):
    m = load_robot_model(robot)
    g = m.geometry
    d1, a2, a3, d4, d5, d6 = m.d[0], m.a[1], m.a[2], m.d[3], m.d[4], m.d[5]
    r_sh, r_ua, r_w = g["shoulder_radius"], g["upper_arm_radius"], g["wrist_radius"]
    z_ua, z_fa = g["upper_arm_offset"], g["forearm_offset"]
    caps = link_capsules(m)
    assert set(caps) == set(GEOMETRY_LINKS)
    (base,), (shoulder,) = caps["base_link"], caps["shoulder_link"]
    # the base column's top stays base_gap below the shoulder housing's bottom (d1 - r_sh)
    assert base.is_sphere and base.radius == pytest.approx(g["base_radius"])
    assert _high(base, 2) == pytest.approx(d1 - r_sh - g["base_gap"])
    assert _low(shoulder, 2) == pytest.approx(-r_sh)
    # the joint-2 housing (link -y) reaches the upper arm tube's inner face z_ua - r_ua; its cap
    # ends inside the tube, at full radius out to the forearm's layer (cells.py: the fold collides)
    assert z_ua - r_ua <= -_low(shoulder, 1) <= z_ua
    assert -min(shoulder.p0[1], shoulder.p1[1]) >= z_fa
    tube, elbow = caps["upper_arm_link"]
    assert (tube.p0, tube.p1, tube.radius) == ((0.0, 0.0, z_ua), (a2, 0.0, z_ua), r_ua)
    assert tube.length == pytest.approx(abs(a2)) and not tube.is_sphere
    assert _low(elbow, 2) == pytest.approx(z_fa) and _high(elbow, 2) == pytest.approx(z_ua + r_ua)
    forearm, housing = caps["forearm_link"]
    assert (forearm.p0, forearm.p1) == ((0.0, 0.0, z_fa), (a3, 0.0, z_fa))
    assert _high(housing, 2) == pytest.approx(d4 - r_w)  # where wrist 1's housing starts
    (w1,), (w2,), (w3,) = caps["wrist_1_link"], caps["wrist_2_link"], caps["wrist_3_link"]
    assert _low(w1, 1) == pytest.approx(-(d5 - r_w))
    assert _high(w2, 1) == pytest.approx(d6 - g["flange_thickness"])
    assert w3.is_sphere and _high(w3, 2) == pytest.approx(0.0, abs=1e-12)  # the flange face is tool0


def test_a_part_shorter_than_its_radius_is_refused():
    m = load_robot_model("ur10")
    squat = dict(m.geometry, wrist_radius=0.08)  # wrist 1: d5 - r_w = 0.036 m < r_w
    broken = dataclasses.replace(m, geometry=squat)
    with pytest.raises(ValueError, match="shorter"):
        link_capsules(broken)
