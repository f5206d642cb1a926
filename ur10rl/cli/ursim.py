"""``ur10rl-ursim``: a loopback URSim stand-in for ur_rtde (RTDE 30004, dashboard 29999, script 30003).

    ur10rl-ursim                                              # UR10, CB3 3.15 at 125 Hz, 127.0.0.1
    ur10rl-ursim --model ur10e --controller e-series          # UR10e, PolyScope 5.12 at 500 Hz
    ur10rl-ursim --host 127.0.0.2 --lifetime 60 --events ev.jsonl

The arm starts powered off like URSim: power it on and release the brakes on the dashboard (ur10rl's
ur_rtde backend does it), or pass ``--powered``. What it checks and what it does not: docs/ursim.md.
Plain flags (argparse), not Hydra: the command mirrors URSim's own settings.
"""

from __future__ import annotations

import argparse
import asyncio
import ipaddress

from ur10rl.kinematics.model import load_robot_model
from ur10rl.standin.controller import FAULTS
from ur10rl.standin.server import PORTS, StandIn, StandInConfig


def parse_args(argv: list[str] | None = None) -> StandInConfig:
    p = argparse.ArgumentParser(
        prog="ur10rl-ursim",
        description="A loopback URSim stand-in for ur_rtde (RTDE 30004, dashboard 29999, script 30003); "
        "see docs/ursim.md.",
    )
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--model", default="ur10", choices=("ur10", "ur10e"), help="arm (conf/robot)")
    p.add_argument(
        "--controller",
        default=None,
        choices=("cb3", "e-series"),
        help="controller generation (default: the model's, cb3 for ur10, e-series for ur10e)",
    )
    p.add_argument("--version", default=None, help="controller version within the generation, e.g. 5.9.4")
    p.add_argument("--lifetime", type=float, default=None, help="exit after this many seconds")
    p.add_argument("--powered", action="store_true", help="start powered on, brakes released")
    for name, port in PORTS.items():
        p.add_argument(f"--{name}-port", type=int, default=port, help=f"{name} port (default {port})")
    p.add_argument(
        "--q0", default=None, help="initial joints, --q0=q1,...,q6 in rad (default: the ready pose)"
    )
    p.add_argument("--events", default=None, help="append JSON-lines events to this file")
    p.add_argument(
        "--save-programs", default=None, help="write every program received on 30003 to this folder"
    )
    p.add_argument("--allow-remote", action="store_true", help="allow a non-loopback bind address")
    p.add_argument(
        "--fault",
        default=None,
        choices=FAULTS,
        help="test only: nan_q / out_of_range_q corrupt actual_q, freeze goes silent, die exits",
    )
    p.add_argument(
        "--fault-after",
        type=float,
        default=1.0,
        help="seconds after the control script starts playing (default 1.0)",
    )
    a = p.parse_args(argv)
    if not a.allow_remote and not ipaddress.ip_address(a.host).is_loopback:
        p.error(f"--host {a.host} is not a loopback address; pass --allow-remote to bind it anyway")
    if a.lifetime is not None and not a.lifetime > 0.0:
        p.error("--lifetime must be > 0 s")
    q0 = None
    if a.q0 is not None:
        try:
            q0 = tuple(float(v) for v in a.q0.split(","))
        except ValueError:
            q0 = ()
        if len(q0) != 6:
            p.error(f"--q0 needs 6 comma-separated numbers (rad), got {a.q0!r}")
    controller = a.controller or load_robot_model(a.model).controller
    ports = {name: getattr(a, f"{name}_port") for name in PORTS}
    return StandInConfig(
        host=a.host,
        model=a.model,
        controller=controller,
        version=a.version,
        lifetime=a.lifetime,
        powered=a.powered,
        ports=ports,
        fault=a.fault,
        fault_after=a.fault_after,
        events=a.events,
        save_programs=a.save_programs,
        q0=q0,
    )


def main(argv: list[str] | None = None) -> None:
    """Serve until the lifetime ends or SIGTERM / SIGINT."""
    asyncio.run(StandIn(parse_args(argv)).serve())


if __name__ == "__main__":
    main()
