"""ur_rtde's control script, emulated: one iteration of its main loop per controller cycle.

The program itself is not interpreted; ``script.parse_control_script`` has checked that the uploaded one
has the handshake followed here, and supplies its register offsets and real-time command list.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ur10rl.standin.arm import Mode
from ur10rl.standin.script import Command, ControlScript

if TYPE_CHECKING:
    from ur10rl.standin.controller import Controller

__all__ = ["ControlScriptEmulator"]


class ControlScriptEmulator:
    """ur_rtde's ``rtde_control`` program, one main-loop iteration per ``cycle()``.

    The shape follows the uploaded script (``script.parse_control_script``): real-time commands are
    processed every cycle and answered with ready; any other command runs once (``executing_cmd``),
    answers done (2) when finished, and waits for the client to clear the command register (0) to
    answer ready (1) again; 255 ends the program.
    """

    def __init__(self, ctl: Controller, script: ControlScript) -> None:
        self.ctl = ctl
        self.script = script
        self.executing = False
        self.waiting: Callable[[], bool] | None = None  # a blocking command (movej, stopj) in progress
        self.keep_running = True
        self.thread: str | None = None  # "speed" or "servo" while that script thread runs
        self._async_move = False
        self._unsupported: set[int] = set()
        self._async_count = self._async_op = 0  # the async progress register's counters
        self._write_async_progress(-1)
        self._signal(1)

    def _in_int(self, i: int) -> int:
        return int(self.ctl.inputs.get(f"input_int_register_{i + self.script.reg_offset_int}", 0))

    def _in_float(self, i: int) -> float:
        return float(self.ctl.inputs.get(f"input_double_register_{i + self.script.reg_offset_float}", 0.0))

    def _q(self, first: int) -> np.ndarray:
        return np.array([self._in_float(first + k) for k in range(6)])

    def _signal(self, value: int) -> None:
        self.ctl.outputs[f"output_int_register_{self.script.reg_offset_int}"] = value

    def _write_async_progress(self, value: int) -> None:
        # the script's async progress register: op id in bits 24-30, running bit 15, progress below
        self._async_count = (self._async_count + 1) % 128
        if value == 0:
            self._async_op = (self._async_op + 1) % 128
        reg = self._async_count * 65536 + self._async_op * 16777216
        if value >= 0:
            reg += min(value, 32767) + 32768
        self.ctl.outputs[f"output_int_register_{2 + self.script.reg_offset_int}"] = reg

    def cycle(self) -> None:
        if self._async_move and self.ctl.arm.command.mode != Mode.MOVE:
            self._async_move = False
            self._write_async_progress(-1)  # the move thread's signal_async_operation_finished()
        if self.waiting is not None:
            if not self.waiting():
                return
            self.waiting = None
            self._signal(2)
            return
        cmd = self._in_int(0)
        if cmd in self.script.realtime:
            self.keep_running = self._process(cmd)
            self._signal(1)
        elif cmd == Command.NO_CMD:
            self.executing = False
            self._signal(1)
        elif not self.executing:
            self.keep_running = self._process(cmd)
            self.executing = True

    def _process(self, cmd: int) -> bool:
        """One ``process_cmd(cmd)``; False ends the program. Blocking commands set ``waiting``.

        The script runs speedj and servoj in threads of their own (``speed_thread``, ``servo_thread``)
        that only speed_stop / servo_stop kill. A motion started by another thread while one of them
        controls the arm (stopj, movej, or the other kind) is a runtime error on a real controller
        ("another thread is controlling the robot's motion"), which ends the program; so here.
        """
        arm, ctl = self.ctl.arm, self.ctl
        motion_ok = ctl.motion_allowed
        if cmd == Command.MOVEJ:
            q, v, a, asynchronous = self._q(0), self._in_float(6), self._in_float(7), self._in_int(1)
            if self._conflict(cmd, None):
                return False
            if motion_ok:
                arm.move(q, v, a)
            if asynchronous == 1:
                self._write_async_progress(0)
                self._async_move = motion_ok
            else:
                self.waiting = lambda: arm.command.mode != Mode.MOVE
        elif cmd == Command.SPEEDJ:
            if self._conflict(cmd, "speed"):
                return False
            self.thread = "speed"
            if motion_ok:
                arm.speed(self._q(0), self._in_float(6))
        elif cmd == Command.SERVOJ:
            if self._conflict(cmd, "servo"):
                return False
            self.thread = "servo"
            if motion_ok:
                arm.servo(self._q(0), self._in_float(8), self._in_float(9))
        elif cmd in (Command.SPEED_STOP, Command.SERVO_STOP):
            if self.thread == ("speed" if cmd == Command.SPEED_STOP else "servo"):
                self.thread = None
            if self._conflict(cmd, None):
                return False
            arm.stop(self._in_float(0))
            self.waiting = lambda: not arm.moving
        elif cmd in (Command.STOPJ, Command.STOPL):
            if self._conflict(cmd, None):
                return False
            arm.stop(self._in_float(0))
            if self._in_int(1) != 1:
                self.waiting = lambda: not arm.moving
        elif cmd == Command.PROTECTIVE_STOP:
            ctl.protective_stop("protective stop requested by the program")
        elif cmd == Command.SET_WATCHDOG:
            ctl.set_watchdog(f"input_int_register_{self.script.reg_offset_int}", self._in_float(0))
        elif cmd == Command.STOP_SCRIPT:
            ctl.emit("stop_script_command")
            return False
        elif cmd not in self._unsupported:
            self._unsupported.add(cmd)
            ctl.emit("command_not_emulated", command=cmd)
        if self.waiting is None and cmd != Command.STOP_SCRIPT:
            self._signal(2)
        return True

    def _conflict(self, cmd: int, thread: str | None) -> bool:
        """True (and the program ends with an error) if ``cmd`` moves the arm from another thread."""
        if self.thread is None or self.thread == thread:
            return False
        self.ctl.emit(
            "program_error",
            command=cmd,
            reason=f"another thread ({self.thread}) is controlling the "
            "robot's motion; call speedStop/servoStop first",
        )
        return True
