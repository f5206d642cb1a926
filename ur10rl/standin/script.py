"""The URScript side of ur_rtde: programs arriving on the script port and the control script's handshake.

ur_rtde (1.6.5) uploads one program, ``def rtde_control(): ... end``, and then talks to it through RTDE
registers: ``input_int_register_0`` carries a command id, ``input_double_register_0..`` its arguments,
and the script answers on ``output_int_register_0`` (1 ready, 2 done). The stand-in does not run
URScript; it emulates that program (``emulator.ControlScriptEmulator``). ``parse_control_script``
checks that an uploaded program still has the handshake the emulation follows and reads the two
register offsets and the set of real-time commands out of it, so a changed script fails loudly
(the stand-in refuses it, and ``tests/robot`` has a canary on the script ur_rtde sends).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = [
    "Command",
    "ControlScript",
    "ProgramReader",
    "ScriptMismatchError",
    "parse_control_script",
]


class Command:
    """Command ids of ur_rtde's control script (``input_int_register_0``) that the stand-in emulates."""

    NO_CMD = 0
    MOVEJ = 1
    SPEEDJ = 9
    SPEEDL = 10
    SERVOJ = 11
    SPEED_STOP = 15
    SERVO_STOP = 16
    PROTECTIVE_STOP = 31
    STOPL = 33
    STOPJ = 34
    SET_WATCHDOG = 35
    STOP_SCRIPT = 255


# Registers each emulated command reads (ur_rtde's argument layout); the canary checks them in the script.
ARGUMENTS: dict[int, tuple[str, ...]] = {
    Command.MOVEJ: (
        "q_from_input_float_registers(0)",
        "read_input_float_reg(6)",
        "read_input_float_reg(7)",
        "read_input_integer_reg(1)",
    ),
    Command.SPEEDJ: ("q_from_input_float_registers(0)", "read_input_float_reg(6)", "read_input_float_reg(7)"),
    Command.SERVOJ: (
        "q_from_input_float_registers(0)",
        "read_input_float_reg(8)",
        "read_input_float_reg(9)",
        "read_input_float_reg(10)",
    ),
    Command.SPEED_STOP: ("read_input_float_reg(0)",),
    Command.SERVO_STOP: ("read_input_float_reg(0)",),
    Command.PROTECTIVE_STOP: ("protective_stop()",),
    Command.STOPL: ("exec_stopl_stopj(",),
    Command.STOPJ: ("exec_stopl_stopj(",),
    Command.SET_WATCHDOG: ("read_input_float_reg(0)",),
    Command.STOP_SCRIPT: (),
}
REALTIME_REQUIRED = (Command.SPEEDJ, Command.SERVOJ)
WAITED_REQUIRED = (Command.MOVEJ, Command.SPEED_STOP, Command.SERVO_STOP, Command.STOPJ, Command.STOP_SCRIPT)

_OPENERS = ("def ", "thread ", "if ", "while ", "for ", "sec ")


class ProgramReader:
    """Splits the byte stream of a script-port connection into complete programs.

    A program starts at a top-level ``def``/``sec`` line and is complete when its block closes (``end``
    at depth 0, counting block openers and ``end`` lines). Loose lines between programs (primary
    commands such as ``stopj(2)``) come back as one-line programs.
    """

    def __init__(self) -> None:
        self._buffer = ""
        self._lines: list[str] = []
        self._depth = 0

    def feed(self, data: bytes) -> list[str]:
        """Add received bytes; return the programs completed by them."""
        self._buffer += data.decode("utf-8", errors="replace")
        done: list[str] = []
        while "\n" in self._buffer:
            line, self._buffer = self._buffer.split("\n", 1)
            stripped = line.strip()
            if not self._lines and not stripped.startswith(("def ", "sec ")):
                if stripped and not stripped.startswith("#"):
                    done.append(stripped)
                continue
            self._lines.append(line)
            if stripped.startswith(_OPENERS):
                self._depth += 1
            elif stripped == "end" or stripped.startswith("end "):
                self._depth -= 1
            if self._depth == 0:
                done.append("\n".join(self._lines) + "\n")
                self._lines = []
        return done


@dataclass(frozen=True)
class ControlScript:
    """What the emulation takes from an uploaded ur_rtde control script.

    Attributes:
        reg_offset_int: offset added to every integer register index (0, or 24 for the upper range).
        reg_offset_float: the same for the double registers.
        realtime: commands the script's main loop processes every cycle without a done handshake.
        commands: every command id the script's ``process_cmd`` handles.
    """

    reg_offset_int: int
    reg_offset_float: int
    realtime: frozenset[int]
    commands: frozenset[int]


class ScriptMismatchError(ValueError):
    """The uploaded program lacks part of the handshake the stand-in emulates."""


def _has(text: str, pattern: str) -> bool:
    return re.search(pattern, text, flags=re.MULTILINE) is not None


def _function(text: str, name: str) -> str:
    """The body of ``def name(...):`` up to the next top-level-of-header ``def``/``thread``, or ''."""
    m = re.search(
        rf"^[ \t]*def {re.escape(name)}\(.*?\):\n(.*?)(?=^[ \t]*(?:def|thread) |\Z)", text, re.S | re.M
    )
    return m.group(1) if m else ""


def _command_blocks(body: str) -> dict[int, str]:
    """``process_cmd``'s branches: command id -> text of its ``if/elif cmd == N:`` block."""
    heads = list(re.finditer(r"^[ \t]*(?:el)?if cmd == (\d+):", body, flags=re.M))
    blocks: dict[int, str] = {}
    for i, m in enumerate(heads):
        end = heads[i + 1].start() if i + 1 < len(heads) else len(body)
        blocks[int(m.group(1))] = body[m.end() : end]
    return blocks


def parse_control_script(text: str) -> ControlScript:
    """Check an uploaded program against the handshake the stand-in emulates and read its parameters.

    Raises:
        ScriptMismatchError: listing every missing piece (an ur_rtde upgrade changed the script).
    """
    missing: list[str] = []

    def need(ok: bool, what: str) -> None:
        if not ok:
            missing.append(what)

    need(_has(text, r"^def rtde_control\(\):"), "program 'def rtde_control():'")
    offsets = {}
    for kind in ("int", "float"):
        # ur_rtde injects the value after the line's comment, so it starts the next line
        m = re.search(rf"global reg_offset_{kind} =[ \t]*(?:#[^\n]*\n)?\s*(\d+)", text)
        need(m is not None, f"'global reg_offset_{kind} = N'")
        offsets[kind] = int(m.group(1)) if m else 0
    need(
        "read_input_float_register(register_index + reg_offset_float)"
        in _function(text, "read_input_float_reg"),
        "read_input_float_reg -> read_input_float_register(index + reg_offset_float)",
    )
    need(
        "read_input_integer_register(register_index + reg_offset_int)"
        in _function(text, "read_input_integer_reg"),
        "read_input_integer_reg -> read_input_integer_register(index + reg_offset_int)",
    )
    need(
        "write_output_integer_register(register_index + reg_offset_int"
        in _function(text, "write_output_integer_reg"),
        "write_output_integer_reg -> write_output_integer_register(index + reg_offset_int, value)",
    )
    need(
        "write_output_integer_reg(0, 1)" in _function(text, "signal_ready"),
        "signal_ready writes 1 to out int 0",
    )
    need(
        "write_output_integer_reg(0, 2)" in _function(text, "signal_done_with_cmd"),
        "signal_done_with_cmd writes 2 to out int 0",
    )
    need("read_input_integer_reg(0)" in _function(text, "rtde_cmd"), "rtde_cmd reads in int 0")
    q_regs = _function(text, "q_from_input_float_registers")
    need(
        all(f"read_input_float_reg(register_index + {i})" in q_regs for i in range(6)),
        "q_from_input_float_registers reads 6 consecutive double registers",
    )
    stop = _function(text, "exec_stopl_stopj")
    need(
        "read_input_float_reg(0)" in stop and "read_input_integer_reg(1)" in stop,
        "exec_stopl_stopj reads deceleration (double 0) and async (int 1)",
    )

    body = _function(text, "process_cmd")
    blocks = _command_blocks(body)
    for cmd, args in ARGUMENTS.items():
        if cmd not in blocks:
            missing.append(f"process_cmd branch 'cmd == {cmd}'")
            continue
        for arg in args:
            need(arg in blocks[cmd], f"command {cmd} reads {arg}")
    need(
        _has(body, r"^[ \t]*if cmd != 255:\s*\n[ \t]*signal_done_with_cmd\(\)"),
        "process_cmd signals done for every command but 255",
    )
    need(_has(body, r"return cmd != 255"), "process_cmd returns False on 255 (stop script)")

    loop = text[text.find("# NODE_CONTROL_LOOP_BEGINS") :] if "# NODE_CONTROL_LOOP_BEGINS" in text else ""
    need(bool(loop), "'# NODE_CONTROL_LOOP_BEGINS' main loop")
    rt = re.search(r"^[ \t]*if (cmd == \d+(?: or cmd == \d+)*):", loop, flags=re.M)
    realtime = frozenset(int(n) for n in re.findall(r"\d+", rt.group(1))) if rt else frozenset()
    need(rt is not None, "main loop's list of real-time commands")
    for cmd in REALTIME_REQUIRED:
        need(cmd in realtime, f"command {cmd} is real-time")
    for cmd in WAITED_REQUIRED:
        need(cmd not in realtime, f"command {cmd} waits for done")
    need(_has(loop, r"cmd = rtde_cmd\(\)"), "main loop reads cmd = rtde_cmd()")
    need(
        _has(loop, r"if cmd == 0:\s*\n[ \t]*executing_cmd = False\s*\n[ \t]*signal_ready\(\)"),
        "main loop: cmd 0 -> executing_cmd = False, signal_ready()",
    )
    need(
        _has(loop, r"if not executing_cmd:\s*\n[ \t]*keep_running = process_cmd\(cmd\)"),
        "main loop: a new command runs once (executing_cmd)",
    )
    if missing:
        raise ScriptMismatchError("control script lacks: " + "; ".join(missing))
    return ControlScript(offsets["int"], offsets["float"], realtime, frozenset(blocks))
