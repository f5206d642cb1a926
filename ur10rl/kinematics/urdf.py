"""Write a UR URDF from the robot config: one source for the kinematic chain and its geometry.

Joint origins come from the standard DH parameters regrouped as
``Rz(q_i) · [Tx(a_i) Rx(alpha_i) Tz(d_{i+1})] · Rz(q_{i+1})`` (Rz and Tz commute), so every
joint turns about its own z axis and the link frames are ur_description's. ``base`` (the controller
Base frame) is the root of the chain, a child of ``base_link`` turned by pi about z; ``tool0`` is the
flange. Geometry is primitive (capsules and cylinders), inertias are those of solid cylinders.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from ur10rl.kinematics.model import RobotModel

__all__ = ["LINKS", "make_urdf"]

LINKS = ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
# Frame-only links get a negligible inertial: PyBullet gives links without one a mass of 1 kg.
_FRAME_INERTIAL = (
    '<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="1e-06"/>'
    '<inertia ixx="1e-12" ixy="0.0" ixz="0.0" iyy="1e-12" iyz="0.0" izz="1e-12"/></inertial>'
)
_INERTIAL_KEYS = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")


def _num(x: float) -> str:
    x = 0.0 if abs(x) < 1e-12 else x
    return repr(float(x))


def _vec(v: tuple[float, ...] | list[float]) -> str:
    return " ".join(_num(x) for x in v)


def _segment(
    p0: tuple[float, float, float], p1: tuple[float, float, float]
) -> tuple[list[float], list[float], float]:
    """Origin (midpoint), rpy turning z onto p1 - p0, and the length of a segment."""
    d = [b - a for a, b in zip(p0, p1, strict=True)]
    length = math.sqrt(sum(c * c for c in d))
    mid = [(a + b) / 2 for a, b in zip(p0, p1, strict=True)]
    if length < 1e-12:
        return mid, [0.0, 0.0, 0.0], 0.0
    ux, uy, uz = (c / length for c in d)
    # z -> u: pitch about y, then yaw about z (URDF rpy = fixed-axis roll, pitch, yaw)
    pitch = math.atan2(math.hypot(ux, uy), uz)
    yaw = math.atan2(uy, ux) if math.hypot(ux, uy) > 1e-12 else 0.0
    return mid, [0.0, pitch, yaw], length


def _shapes(shapes: list[tuple[str, tuple, tuple, float]]) -> str:
    out = []
    for kind, p0, p1, radius in shapes:
        mid, rpy, length = _segment(p0, p1)
        if kind == "capsule":
            geom = f'<capsule radius="{_num(radius)}" length="{_num(length)}"/>'
        else:
            geom = f'<cylinder radius="{_num(radius)}" length="{_num(length)}"/>'
        origin = f'<origin xyz="{_vec(mid)}" rpy="{_vec(rpy)}"/>'
        out.append(f'    <visual>{origin}<geometry>{geom}</geometry><material name="ur_grey"/></visual>')
        out.append(f"    <collision>{origin}<geometry>{geom}</geometry></collision>")
    return "\n".join(out)


def _inertial(mass: float, com: list[float], radius: float, length: float, axis: int) -> str:
    """Solid-cylinder inertia about the centre of mass, cylinder axis along link axis ``axis``."""
    along = mass * radius**2 / 2
    across = mass * (3 * radius**2 + length**2) / 12
    diag = [across, across, across]
    diag[axis] = along
    return (
        f'    <inertial><origin xyz="{_vec(com)}" rpy="0 0 0"/><mass value="{_num(mass)}"/>'
        f'<inertia ixx="{_num(diag[0])}" ixy="0.0" ixz="0.0" '
        f'iyy="{_num(diag[1])}" iyz="0.0" izz="{_num(diag[2])}"/>'
        "</inertial>"
    )


def _link_geometry(m: RobotModel) -> list[list[tuple[str, tuple, tuple, float]]]:
    """Collision/visual primitives of the base and the six moving links, in their link frames."""
    g = m.geometry
    d1, a2, a3, d4, d5, d6 = m.d[0], m.a[1], m.a[2], m.d[3], m.d[4], m.d[5]
    r_sh, r_ua, r_fa, r_w = (
        g["shoulder_radius"],
        g["upper_arm_radius"],
        g["forearm_radius"],
        g["wrist_radius"],
    )
    z_ua, z_fa = g["upper_arm_offset"], g["forearm_offset"]
    return [
        # base column up to 1 cm below the shoulder housing (the pan joint turns between them)
        [("cylinder", (0, 0, 0), (0, 0, d1 - r_sh - 0.01), g["base_radius"])],
        # shoulder: the pan housing about z; the joint-2 axis is the link's -y
        [
            ("cylinder", (0, 0, -r_sh), (0, 0, r_sh), r_sh),
            ("cylinder", (0, 0, 0), (0, -(z_ua - r_ua), 0), r_sh),
        ],
        # upper arm: tube along x to the elbow, offset along the joint axis (z)
        [("capsule", (0, 0, z_ua), (a2, 0, z_ua), r_ua), ("cylinder", (a2, 0, z_fa), (a2, 0, z_ua), r_ua)],
        # forearm: tube to wrist 1, then the housing out to the wrist-1 axis offset d4
        [("capsule", (0, 0, z_fa), (a3, 0, z_fa), r_fa), ("cylinder", (a3, 0, z_fa), (a3, 0, d4 - r_w), r_w)],
        # wrist 1 and 2: housings from the joint out along the link to the next joint's axis
        [("cylinder", (0, 0, 0), (0, -(d5 - r_w), 0), r_w)],
        [("cylinder", (0, 0, 0), (0, d6 - 0.02, 0), r_w)],
        # wrist 3: the flange disc behind tool0
        [("cylinder", (0, 0, -0.02), (0, 0, 0), r_w)],
    ]


def make_urdf(m: RobotModel) -> str:
    """The URDF text of a UR arm (deterministic: the committed assets must equal this output)."""
    geom = _link_geometry(m)
    # joint origins: Tx(a_{i-1}) Rx(alpha_{i-1}) Tz(d_i), with a_0 = alpha_0 = 0
    origins = []
    for i in range(6):
        a_prev = m.a[i - 1] if i else 0.0
        al_prev = m.alpha[i - 1] if i else 0.0
        xyz = [a_prev, -m.d[i] * math.sin(al_prev), m.d[i] * math.cos(al_prev)]
        origins.append((xyz, [al_prev, 0.0, 0.0]))
    tool_xyz = [m.a[5], -0.0, 0.0]  # a6 = 0, alpha6 = 0: tool0 is the wrist-3 frame
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by scripts/make_urdf.py from conf/robot/{m.name}.yaml; do not edit. -->",
        f"<robot name={quoteattr(m.name)}>",
        '  <material name="ur_grey"><color rgba="0.7 0.7 0.72 1.0"/></material>',
        '  <link name="base_link">',
        _inertial(
            m.inertial["base"]["mass"], m.inertial["base"]["com"], m.geometry["base_radius"], m.d[0], 2
        ),
        _shapes(geom[0]),
        "  </link>",
        f'  <link name="base">{_FRAME_INERTIAL}</link>',
        '  <joint name="base_link-base_fixed_joint" type="fixed">',
        f'    <parent link="base_link"/><child link="base"/><origin xyz="0 0 0" rpy="0 0 {_num(math.pi)}"/>',
        "  </joint>",
    ]
    lengths = [0.2, abs(m.a[1]), abs(m.a[2]), 0.12, 0.12, 0.04]
    axes = [2, 0, 0, 2, 2, 2]
    parent = "base"
    for i, link in enumerate(LINKS):
        inert = m.inertial[_INERTIAL_KEYS[i]]
        radius = geom[i + 1][0][3]
        lines += [
            f'  <link name="{link}">',
            _inertial(inert["mass"], inert["com"], radius, lengths[i], axes[i]),
            _shapes(geom[i + 1]),
            "  </link>",
            f'  <joint name="{m.joints[i]}" type="revolute">',
            f'    <parent link="{parent}"/><child link="{link}"/>',
            f'    <origin xyz="{_vec(origins[i][0])}" rpy="{_vec(origins[i][1])}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(m.q_min[i])}" upper="{_num(m.q_max[i])}" '
            f'effort="{_num(m.effort[i])}" velocity="{_num(m.qd_max[i])}"/>',
            '    <dynamics damping="0.0" friction="0.0"/>',
            "  </joint>",
        ]
        parent = link
    lines += [
        f'  <link name="tool0">{_FRAME_INERTIAL}</link>',
        '  <joint name="wrist_3-tool0_fixed_joint" type="fixed">',
        f'    <parent link="wrist_3_link"/><child link="tool0"/><origin xyz="{_vec(tool_xyz)}" rpy="0 0 0"/>',
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(lines)
