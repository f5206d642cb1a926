"""The dashboard server's replies (port 29999): one line per command, in PolyScope's wording.

What ur_rtde 1.6.5 sends (welcome line, ``PolyscopeVersion``, ``get serial number``, ``is in remote
control``, ``stop``) and what a user needs to bring the arm up (``power on``, ``brake release``,
``robotmode``, ``unlock protective stop``); anything else is "could not understand", as on a
controller for an unknown command.
"""

from __future__ import annotations

from ur10rl.standin.controller import ROBOT_MODE_NAMES, SAFETY_MODE_NAMES, Controller, RuntimeState

__all__ = ["WELCOME", "dashboard_reply"]

WELCOME = "Connected: Universal Robots Dashboard Server"


def dashboard_reply(ctl: Controller, command: str, serial: str) -> str:
    """The reply line to one dashboard command (PolyScope's wording), acting on the controller."""
    e_series = ctl.spec.version[0] >= 5
    lower = command.lower()
    running = ctl.runtime_state == RuntimeState.PLAYING
    if lower == "polyscopeversion":
        return ctl.spec.polyscope
    if lower == "get robot model":
        return "UR10"  # an e-Series controller says UR10 for a UR10e too
    if lower == "get serial number" and e_series:
        return serial
    if lower == "is in remote control" and e_series:
        return "true"
    if lower == "power on":
        ctl.power_on()
        return "Powering on"
    if lower == "power off":
        ctl.power_off()
        return "Powering off"
    if lower == "brake release":
        ctl.brake_release()
        return "Brake releasing"
    if lower == "stop":
        ctl.stop_program("dashboard stop")
        return "Stopped"
    if lower == "pause":
        if not running:
            return "Failed to execute: pause"
        ctl.runtime_state = RuntimeState.PAUSED
        ctl.arm.stop()
        return "Pausing program"
    if lower == "play":
        if ctl.runtime_state != RuntimeState.PAUSED or ctl.script is None:
            return "Failed to execute: play"
        ctl.runtime_state = RuntimeState.PLAYING
        return "Starting program"
    if lower == "robotmode":
        return f"Robotmode: {ROBOT_MODE_NAMES.get(ctl.robot_mode, 'UNKNOWN')}"
    if lower in ("safetymode", "safetystatus"):
        return f"{command[:6].capitalize()}{command[6:]}: {SAFETY_MODE_NAMES[ctl.safety_mode]}"
    if lower == "running":
        return f"Program running: {'true' if running else 'false'}"
    if lower == "programstate":
        state = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}.get(
            ctl.runtime_state, "STOPPED"
        )
        return f"{state} {ctl.program_name or '<unnamed>'}"
    if lower == "get loaded program":
        return "No program loaded"
    if lower == "unlock protective stop":
        ok = ctl.unlock_protective_stop()
        return (
            "Protective stop releasing" if ok else "Cannot unlock protective stop until 5s after occurrence."
        )
    if lower == "close safety popup":
        return "closing safety popup"
    if lower == "close popup":
        return "closing popup"
    if lower == "quit":
        return "Disconnected"
    if lower == "shutdown":
        return "Shutting down"
    return f"could not understand: '{command}'"
