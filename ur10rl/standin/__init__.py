"""A loopback URSim stand-in for ur_rtde 1.6.5: RTDE, dashboard and script servers over a kinematic UR arm.

    ur10rl-ursim --host 127.0.0.2 --model ur10 --controller cb3 --lifetime 60

``server.StandIn`` (asyncio; run it as its own process: ur_rtde's constructors hold the GIL, so a
server in a thread of the client's process deadlocks), ``controller.Controller`` (modes, registers),
``emulator`` (the control script), ``dashboard``, ``arm.SimArm`` (the joints), ``script`` (the control
script's handshake), ``protocol`` (RTDE packets and variable types).
What it checks and what it does not: docs/ursim.md.
"""

from __future__ import annotations

__all__ = ["URRTDE_VERSION"]

URRTDE_VERSION = "1.6.5"  # the ur_rtde release whose protocol and control script this stand-in follows
