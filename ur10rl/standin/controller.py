"""The stand-in controller: robot and safety modes, RTDE registers, and the emulated ur_rtde control script.

One ``tick()`` is one controller cycle (8 ms on CB3, 2 ms on e-Series): delayed mode changes (power on,
brake release, program start) come due, the control script emulation takes one step of its main loop
(``sync()`` in URScript), then the arm moves. Time is the controller's own clock (``timestamp``), the
cycle count times the period, like a real controller's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ur10rl.standin.arm import Mode, SimArm
from ur10rl.standin.emulator import ControlScriptEmulator
from ur10rl.standin.protocol import OUTPUT_TYPES, VECTOR_SIZES, ControllerSpec, output_type
from ur10rl.standin.script import ScriptMismatchError, parse_control_script

__all__ = [
    "FAULTS",
    "ROBOT_MODE_NAMES",
    "SAFETY_MODE_NAMES",
    "Controller",
    "RobotMode",
    "RuntimeState",
    "SafetyMode",
]

FAULTS = ("nan_q", "out_of_range_q", "freeze", "die")


class RobotMode:
    BOOTING = 2
    POWER_OFF = 3
    POWER_ON = 4
    IDLE = 5
    RUNNING = 7


ROBOT_MODE_NAMES = {2: "BOOTING", 3: "POWER_OFF", 4: "POWER_ON", 5: "IDLE", 7: "RUNNING"}


class SafetyMode:
    NORMAL = 1
    PROTECTIVE_STOP = 3


SAFETY_MODE_NAMES = {1: "NORMAL", 3: "PROTECTIVE_STOP"}


class RuntimeState:
    STOPPING = 0
    STOPPED = 1
    PLAYING = 2
    PAUSING = 3
    PAUSED = 4


JOINT_RUNNING, JOINT_POWER_OFF, JOINT_IDLE = 253, 239, 255
MODE_CHANGE_S = 0.1  # s for power on / brake release / program start (a real controller takes longer)

Emit = Callable[..., None]


class Controller:
    """State of the stand-in controller; the server calls ``tick()`` once per cycle.

    Args:
        model: "ur10" or "ur10e".
        spec: the controller generation (version, rate).
        emit: event sink ``emit(name, **fields)`` (the server writes JSON lines).
        powered: start powered on with brakes released (RUNNING) instead of POWER_OFF like URSim.
        fault: a test-only fault (``FAULTS``) that starts ``fault_after`` s after the control script
            first plays: ``nan_q`` / ``out_of_range_q`` corrupt ``actual_q``; ``freeze`` and ``die`` are
            the server's (it reads ``fault_active``).
        q0: initial joint positions (6,) rad; None uses the model's ``ready`` pose.
    """

    def __init__(
        self,
        model: str,
        spec: ControllerSpec,
        emit: Emit,
        powered: bool = False,
        fault: str | None = None,
        fault_after: float = 0.0,
        q0: tuple[float, ...] | None = None,
    ) -> None:
        if fault is not None and fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; expected one of {FAULTS}")
        self.model = model
        self.spec = spec
        self.period = 1.0 / spec.rate_hz
        self.emit = emit
        self.arm = SimArm(model, None if q0 is None else np.asarray(q0, dtype=np.float64))
        self.ticks = 0
        self.robot_mode = RobotMode.RUNNING if powered else RobotMode.POWER_OFF
        self.safety_mode = SafetyMode.NORMAL
        self.runtime_state = RuntimeState.STOPPED
        self.inputs: dict[str, Any] = {}
        self.outputs: dict[str, Any] = {}
        self.script: ControlScriptEmulator | None = None
        self.program_name: str | None = None
        self.fault, self.fault_after = fault, fault_after
        self._fault_at: float | None = None
        self.fault_active = False
        self._pending: list[tuple[float, str, Callable[[], None]]] = []
        self._watchdog: tuple[str, float] | None = None
        self._last_write: dict[str, float] = {}

    @property
    def time(self) -> float:
        """Controller time in s (RTDE ``timestamp``)."""
        return self.ticks * self.period

    @property
    def motion_allowed(self) -> bool:
        return self.robot_mode == RobotMode.RUNNING and self.safety_mode == SafetyMode.NORMAL

    def _later(self, what: str, action: Callable[[], None]) -> None:
        self._pending = [p for p in self._pending if p[1] != what]
        self._pending.append((self.time + MODE_CHANGE_S, what, action))

    # -- dashboard actions -------------------------------------------------------------------------
    def power_on(self) -> None:
        if self.robot_mode == RobotMode.POWER_OFF:
            self.robot_mode = RobotMode.BOOTING
            self._later("power", lambda: self._set_mode(RobotMode.IDLE))

    def power_off(self) -> None:
        self.stop_program("power off")
        self.arm.stop()
        self._set_mode(RobotMode.POWER_OFF)

    def brake_release(self) -> None:
        if self.robot_mode in (RobotMode.IDLE, RobotMode.BOOTING):
            self._later("brakes", lambda: self._set_mode(RobotMode.RUNNING))

    def _set_mode(self, mode: int) -> None:
        if mode == RobotMode.RUNNING and self.robot_mode not in (RobotMode.IDLE, RobotMode.RUNNING):
            return
        self.robot_mode = mode
        self.emit("robot_mode", mode=ROBOT_MODE_NAMES[mode])

    def protective_stop(self, reason: str) -> None:
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP:
            self.safety_mode = SafetyMode.PROTECTIVE_STOP
            self.arm.stop()
            self.emit("protective_stop", reason=reason)

    def unlock_protective_stop(self) -> bool:
        if self.safety_mode != SafetyMode.PROTECTIVE_STOP or self.arm.moving:
            return False
        self.safety_mode = SafetyMode.NORMAL
        self.emit("protective_stop_released")
        return True

    # -- programs ------------------------------------------------------------------------------------
    def load_program(self, text: str) -> None:
        """A program arrived on the script port: it replaces the running one, if any."""
        name = text.split("(", 1)[0].replace("def ", "").replace("sec ", "").strip()
        if self.script is not None:
            self.stop_program("replaced by a new program")
        if self.robot_mode != RobotMode.RUNNING:
            self.emit("program_refused", name=name, reason="robot not running (power on, brake release)")
            return
        try:
            script = parse_control_script(text)
        except ScriptMismatchError as err:
            self.emit("program_refused", name=name, reason=str(err))
            return
        self.emit("program_received", name=name, bytes=len(text))

        def start() -> None:
            self.script = ControlScriptEmulator(self, script)
            self.program_name = name
            self.runtime_state = RuntimeState.PLAYING
            if self.fault is not None and self._fault_at is None:
                self._fault_at = self.time + self.fault_after
            self.emit("program_started", name=name)

        self._later("program", start)

    def stop_program(self, reason: str) -> None:
        self._pending = [p for p in self._pending if p[1] != "program"]
        if self.script is not None:
            self.script = None
            self.arm.stop()
            self.emit("program_stopped", name=self.program_name, reason=reason)
        self.runtime_state = RuntimeState.STOPPED
        self._watchdog = None

    def set_watchdog(self, register: str, min_frequency: float) -> None:
        if min_frequency > 0.0:
            self._watchdog = (register, 1.0 / min_frequency)
            self._last_write[register] = self.time

    def write_inputs(self, names: list[str], values: list[Any]) -> None:
        """Values of one input data package (already unpacked, vectors as lists)."""
        now = self.time
        for name, value in zip(names, values, strict=True):
            self.inputs[name] = value
            self._last_write[name] = now

    # -- the cycle -----------------------------------------------------------------------------------
    def tick(self) -> None:
        self.ticks += 1
        now = self.time
        due = [p for p in self._pending if p[0] <= now]
        self._pending = [p for p in self._pending if p[0] > now]
        for _, _, action in due:
            action()
        if self._watchdog is not None:
            register, limit = self._watchdog
            if now - self._last_write.get(register, now) > limit:
                self.emit("watchdog_expired", register=register)
                self.stop_program("RTDE input watchdog")
        if self.script is not None and self.runtime_state == RuntimeState.PLAYING:
            self.script.cycle()
            if not self.script.keep_running:
                self.stop_program("program finished")
        if not self.motion_allowed and self.arm.command.mode not in (Mode.IDLE, Mode.STOP):
            self.arm.stop()
        self.arm.step(self.period)
        if self.arm.limit_violation is not None:
            self.protective_stop(self.arm.limit_violation)
            self.arm.limit_violation = None
        if self._fault_at is not None and not self.fault_active and now >= self._fault_at:
            self.fault_active = True
            self.emit("fault", fault=self.fault)

    # -- RTDE outputs --------------------------------------------------------------------------------
    def _actual_q(self) -> np.ndarray:
        q = self.arm.q.copy()
        if self.fault_active and self.fault == "nan_q":
            q[2] = math.nan
        elif self.fault_active and self.fault == "out_of_range_q":
            q[2] = 4.0  # rad, beyond the elbow's +-pi
        return q

    def value(self, name: str) -> Any:
        """The current value of RTDE output ``name`` (scalars, or lists for vectors)."""
        arm = self.arm
        powered = self.robot_mode in (RobotMode.IDLE, RobotMode.RUNNING, RobotMode.BOOTING)
        if name == "timestamp":
            return self.time
        if name in ("actual_q", "target_q"):
            return self._actual_q().tolist() if name == "actual_q" else arm.q.tolist()
        if name in ("actual_qd", "target_qd"):
            return arm.qd.tolist()
        if name == "target_qdd":
            return arm.qdd.tolist()
        if name in ("actual_TCP_pose", "target_TCP_pose"):
            pose = arm.tcp_pose.tolist()
            return [math.nan] * 6 if self.fault_active and self.fault == "nan_q" else pose
        if name in ("actual_TCP_speed", "target_TCP_speed"):
            return arm.tcp_speed.tolist()
        if name == "robot_mode":
            return self.robot_mode
        if name in ("safety_mode", "safety_status"):
            return self.safety_mode
        if name == "runtime_state":
            return self.runtime_state
        if name == "robot_status_bits":  # bit 0 power on, bit 1 program running
            return int(powered) | (2 if self.runtime_state == RuntimeState.PLAYING else 0)
        if name == "safety_status_bits":  # bit 0 normal mode, bit 2 protective stopped
            return 1 if self.safety_mode == SafetyMode.NORMAL else 4
        if name == "joint_mode":
            mode = JOINT_RUNNING if self.robot_mode == RobotMode.RUNNING else JOINT_IDLE
            return [mode if powered else JOINT_POWER_OFF] * 6
        if name in ("speed_scaling", "target_speed_fraction"):
            return 1.0
        if name in ("actual_main_voltage", "actual_robot_voltage"):
            return 48.0 if powered else 0.0
        if name == "joint_temperatures":
            return [30.0] * 6
        if name == "actual_tool_accelerometer":
            return [0.0, 0.0, 9.81]
        if name.startswith("output_"):
            default = 0.0 if "double" in name else 0
            return self.outputs.get(name, default)
        kind = OUTPUT_TYPES.get(name) or output_type(name, self.spec)
        size = VECTOR_SIZES.get(kind)
        zero = 0.0 if "D" in kind or kind == "DOUBLE" else 0
        return [zero] * size if size else zero
