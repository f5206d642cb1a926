"""RTDE wire format and the facts a stand-in controller advertises (REFERENCE §4, UR's RTDE guide).

Every packet is a big-endian header ``>HB`` (total size including the 3 header bytes, type) and a
payload. The variable tables below give the RTDE type of every name the stand-in knows; a client
asking for any other name gets ``NOT_FOUND``, as from a real controller. Names whose availability
depends on the controller version are gated the way ur_rtde 1.6.5 gates its default subscription.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

__all__ = [
    "CONTROLLERS",
    "HEADER",
    "INPUT_TYPES",
    "OUTPUT_TYPES",
    "ControllerSpec",
    "PacketType",
    "input_type",
    "output_type",
    "pack_packet",
    "struct_for",
]

HEADER = struct.Struct(">HB")


class PacketType:
    """RTDE package types (ASCII letters)."""

    REQUEST_PROTOCOL_VERSION = ord("V")
    GET_URCONTROL_VERSION = ord("v")
    TEXT_MESSAGE = ord("M")
    DATA_PACKAGE = ord("U")
    SETUP_OUTPUTS = ord("O")
    SETUP_INPUTS = ord("I")
    START = ord("S")
    PAUSE = ord("P")


# struct format of each RTDE type (big-endian, no padding)
_FORMATS = {
    "BOOL": "?",
    "UINT8": "B",
    "UINT32": "I",
    "UINT64": "Q",
    "INT32": "i",
    "DOUBLE": "d",
    "VECTOR3D": "3d",
    "VECTOR6D": "6d",
    "VECTOR6INT32": "6i",
    "VECTOR6UINT32": "6I",
}
VECTOR_SIZES = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}


def _outputs() -> dict[str, str]:
    v6 = "VECTOR6D"
    names = {
        "timestamp": "DOUBLE",
        **dict.fromkeys(
            ("target_q", "target_qd", "target_qdd", "target_current", "target_moment", "actual_q"), v6
        ),
        **dict.fromkeys(("actual_qd", "actual_current", "joint_control_output", "actual_TCP_pose"), v6),
        **dict.fromkeys(("actual_TCP_speed", "actual_TCP_force", "target_TCP_pose", "target_TCP_speed"), v6),
        **dict.fromkeys(("actual_current_window", "actual_current_as_torque", "tcp_offset"), v6),
        "actual_digital_input_bits": "UINT64",
        "actual_configurable_digital_input_bits": "UINT64",
        "joint_temperatures": v6,
        "actual_execution_time": "DOUBLE",
        "target_execution_time": "DOUBLE",
        "robot_mode": "INT32",
        "joint_mode": "VECTOR6INT32",
        "safety_mode": "INT32",
        "safety_status": "INT32",
        "actual_tool_accelerometer": "VECTOR3D",
        "speed_scaling": "DOUBLE",
        "target_speed_fraction": "DOUBLE",
        "actual_momentum": "DOUBLE",
        "actual_main_voltage": "DOUBLE",
        "actual_robot_voltage": "DOUBLE",
        "actual_robot_current": "DOUBLE",
        "actual_joint_voltage": v6,
        "actual_digital_output_bits": "UINT64",
        "actual_configurable_digital_output_bits": "UINT64",
        "runtime_state": "UINT32",
        "elbow_position": "VECTOR3D",
        "elbow_velocity": "VECTOR3D",
        "robot_status_bits": "UINT32",
        "safety_status_bits": "UINT32",
        "analog_io_types": "UINT32",
        "standard_analog_input0": "DOUBLE",
        "standard_analog_input1": "DOUBLE",
        "standard_analog_output0": "DOUBLE",
        "standard_analog_output1": "DOUBLE",
        "io_current": "DOUBLE",
        "output_bit_registers0_to_31": "UINT32",
        "output_bit_registers32_to_63": "UINT32",
        "tool_mode": "UINT32",
        "tool_analog_input_types": "UINT32",
        "tool_analog_input0": "DOUBLE",
        "tool_analog_input1": "DOUBLE",
        "tool_output_voltage": "INT32",
        "tool_output_current": "DOUBLE",
        "tool_temperature": "DOUBLE",
        "tcp_force_scalar": "DOUBLE",
        "ft_raw_wrench": v6,
        "payload": "DOUBLE",
        "payload_cog": "VECTOR3D",
        "payload_inertia": v6,
    }
    return names


OUTPUT_TYPES: dict[str, str] = _outputs()

INPUT_TYPES: dict[str, str] = {
    "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D",
    "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
}

_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")
_REGISTER_TYPES = {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}


def _register_type(name: str, direction: str) -> str | None:
    m = _REGISTER.match(name)
    if m is None or m.group(1) != direction:
        return None
    index = int(m.group(3))
    kind = m.group(2)
    ok = 64 <= index <= 127 if kind == "bit" else 0 <= index <= 47
    return _REGISTER_TYPES[kind] if ok else None


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller generation advertises.

    Attributes:
        name: ``cb3`` or ``e-series`` (as ``controller`` in ``conf/robot/*.yaml``).
        version: RTDE ``v`` answer (major, minor, bugfix, build).
        rate_hz: controller (and RTDE) rate.
        build_date: as the dashboard's ``PolyscopeVersion`` prints it.
    """

    name: str
    version: tuple[int, int, int, int]
    rate_hz: float
    build_date: str

    @property
    def polyscope(self) -> str:
        """The dashboard's ``PolyscopeVersion`` line."""
        return f"URSoftware {'.'.join(str(v) for v in self.version)} ({self.build_date})"

    def at_least(self, cb3: tuple[int, int] | None, e_series: tuple[int, int, int] | None) -> bool:
        """Whether this version reaches the minimum ``cb3`` (3, minor) or ``e_series`` (5, minor, bugfix)."""
        major, minor, bugfix, _ = self.version
        if major == 3:
            return cb3 is not None and (major, minor) >= cb3
        return e_series is not None and (major, minor, bugfix) >= e_series

    def with_version(self, text: str) -> ControllerSpec:
        """This spec with a version "major.minor.bugfix[.build]" that keeps the generation's major."""
        parts = [int(p) for p in text.split(".")]
        if not 3 <= len(parts) <= 4:
            raise ValueError(f"controller version must be major.minor.bugfix[.build], got {text!r}")
        parts += [self.version[3]] * (4 - len(parts))
        if parts[0] != self.version[0]:
            raise ValueError(f"{self.name} controllers are version {self.version[0]}.x, got {text!r}")
        return ControllerSpec(
            self.name, (parts[0], parts[1], parts[2], parts[3]), self.rate_hz, self.build_date
        )


CONTROLLERS = {
    "cb3": ControllerSpec("cb3", (3, 15, 7, 106331), 125.0, "Mar 29 2022"),
    "e-series": ControllerSpec("e-series", (5, 12, 2, 1101534), 500.0, "Mar 13 2022"),
}

# Outputs that exist from a controller version on (minimum (minor) on CB3, (major, minor, bugfix) on
# e-Series); ur_rtde 1.6.5 asks for them only from these versions, and so must a client of ours.
_GATED = {
    "ft_raw_wrench": (None, (5, 9, 0)),
    "payload": ((3, 11), (5, 5, 1)),
    "payload_cog": ((3, 11), (5, 5, 1)),
    "payload_inertia": ((3, 15), (5, 11, 0)),
}


def output_type(name: str, spec: ControllerSpec) -> str:
    """The RTDE type of output ``name`` on this controller, or ``NOT_FOUND``."""
    kind = OUTPUT_TYPES.get(name) or _register_type(name, "output")
    if kind is None:
        return "NOT_FOUND"
    gate = _GATED.get(name)
    if gate is not None and not spec.at_least(*gate):
        return "NOT_FOUND"
    return kind


def input_type(name: str) -> str:
    """The RTDE type of input ``name``, or ``NOT_FOUND``."""
    return INPUT_TYPES.get(name) or _register_type(name, "input") or "NOT_FOUND"


def struct_for(types: list[str]) -> struct.Struct:
    """The big-endian struct packing one data package of these types."""
    return struct.Struct(">" + "".join(_FORMATS[t] for t in types))


def pack_packet(kind: int, payload: bytes = b"") -> bytes:
    """One RTDE packet: header + payload."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload
