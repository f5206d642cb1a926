"""The stand-in's network side: RTDE (30004), dashboard (29999) and script (30003) servers on one asyncio
loop, with the controller ticking at its rate in the same loop.

RTDE answers each request with exactly one reply, in order, and never sends text messages (ur_rtde
reads one packet per setup request). After ``S`` it streams the output recipe at the requested rate.
Inputs can be set up by one connection at a time (``IN_USE`` for the others, until it closes).

Events (connections, programs, dashboard commands, faults) go to ``events`` as JSON lines with a
``time`` (``time.monotonic()``, comparable with a client on the same machine) and the controller time.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ur10rl.standin.controller import Controller
from ur10rl.standin.dashboard import WELCOME, dashboard_reply
from ur10rl.standin.protocol import (
    CONTROLLERS,
    HEADER,
    VECTOR_SIZES,
    PacketType,
    input_type,
    output_type,
    pack_packet,
    struct_for,
)
from ur10rl.standin.script import ProgramReader

__all__ = ["PORTS", "StandIn", "StandInConfig"]

PORTS = {"rtde": 30004, "dashboard": 29999, "script": 30003}
FREEZE_S = 5.0  # how long the 'freeze' fault keeps the server silent before it exits
MAX_BACKLOG = 1 << 20  # bytes queued for a client that stopped reading: drop it


@dataclass
class StandInConfig:
    """Settings of one stand-in (the ``ur10rl-ursim`` flags)."""

    host: str = "127.0.0.1"
    model: str = "ur10"
    controller: str = "cb3"
    version: str | None = None  # "major.minor.bugfix[.build]" within the generation
    lifetime: float | None = None  # s; None runs until SIGTERM / SIGINT
    powered: bool = False  # start RUNNING instead of POWER_OFF
    ports: dict[str, int] = field(default_factory=lambda: dict(PORTS))
    serial: str = "20235500001"
    fault: str | None = None
    fault_after: float = 1.0
    events: str | None = None  # JSON-lines path
    save_programs: str | None = None  # folder: every program received on the script port, as a file
    q0: tuple[float, ...] | None = None  # initial joint positions, rad; None: the model's ready pose


def _flatten(types: list[str], values: list[Any]) -> list[Any]:
    flat: list[Any] = []
    for kind, value in zip(types, values, strict=True):
        if kind in VECTOR_SIZES:
            flat.extend(value)
        else:
            flat.append(value)
    return flat


def _unflatten(types: list[str], flat: tuple[Any, ...]) -> list[Any]:
    out, i = [], 0
    for kind in types:
        n = VECTOR_SIZES.get(kind)
        if n:
            out.append(list(flat[i : i + n]))
            i += n
        else:
            out.append(flat[i])
            i += 1
    return out


class _RTDEConnection:
    """Per-connection RTDE state: protocol version, output recipe, input recipes, streaming."""

    def __init__(self, server: StandIn, writer: asyncio.StreamWriter, cid: int) -> None:
        self.server, self.writer, self.cid = server, writer, cid
        self.protocol = 1
        self.outputs: tuple[list[str], list[str], struct.Struct] | None = None
        self.every = 1  # stream one package every this many cycles
        self.inputs: dict[int, tuple[list[str], list[str], struct.Struct]] = {}
        self.streaming = False

    def handle(self, kind: int, payload: bytes) -> bytes | None:
        srv, ctl = self.server, self.server.ctl
        if kind == PacketType.REQUEST_PROTOCOL_VERSION:
            (version,) = struct.unpack(">H", payload[:2])
            ok = version in (1, 2)
            if ok:
                self.protocol = version
            return pack_packet(kind, struct.pack(">B", ok))
        if kind == PacketType.GET_URCONTROL_VERSION:
            return pack_packet(kind, struct.pack(">4I", *ctl.spec.version))
        if kind == PacketType.SETUP_OUTPUTS:
            if self.protocol == 2:
                (frequency,) = struct.unpack(">d", payload[:8])
                payload = payload[8:]
            else:
                frequency = ctl.spec.rate_hz
            names = [n for n in payload.decode().split(",") if n]
            types = [output_type(n, ctl.spec) for n in names]
            ok = "NOT_FOUND" not in types and 0.0 < frequency <= ctl.spec.rate_hz
            if ok:
                self.outputs = (names, types, struct_for(types))
                self.every = max(1, round(ctl.spec.rate_hz / frequency))
            srv.emit(
                "rtde_outputs",
                conn=self.cid,
                count=len(names),
                frequency=frequency,
                not_found=[n for n, t in zip(names, types, strict=True) if t == "NOT_FOUND"],
            )
            head = struct.pack(">B", 1 if ok else 0) if self.protocol == 2 else b""
            return pack_packet(kind, head + ",".join(types).encode())
        if kind == PacketType.SETUP_INPUTS:
            names = [n for n in payload.decode().split(",") if n]
            types = [input_type(n) for n in names]
            owners = srv.input_owners
            types = [
                "IN_USE" if owners.get(n, self.cid) != self.cid else t
                for n, t in zip(names, types, strict=True)
            ]
            ok = all(t not in ("NOT_FOUND", "IN_USE") for t in types)
            rid = 0
            if ok:
                rid = len(self.inputs) + 1
                self.inputs[rid] = (names, types, struct_for(types))
                for n in names:
                    owners[n] = self.cid
            else:
                srv.emit("rtde_inputs_refused", conn=self.cid, types=types)
            return pack_packet(kind, struct.pack(">B", rid) + ",".join(types).encode())
        if kind == PacketType.START:
            self.streaming = self.outputs is not None
            srv.emit("rtde_start", conn=self.cid, ok=self.streaming)
            return pack_packet(kind, struct.pack(">B", self.streaming))
        if kind == PacketType.PAUSE:
            self.streaming = False
            return pack_packet(kind, struct.pack(">B", 1))
        if kind == PacketType.DATA_PACKAGE and payload:
            recipe = self.inputs.get(payload[0])
            if recipe is not None:
                names, types, fmt = recipe
                if len(payload) - 1 == fmt.size:
                    ctl.write_inputs(names, _unflatten(types, fmt.unpack(payload[1:])))
        return None

    def package(self) -> bytes:
        names, types, fmt = self.outputs
        ctl = self.server.ctl
        values = _flatten(types, [ctl.value(n) for n in names])
        return pack_packet(PacketType.DATA_PACKAGE, b"\x01" + fmt.pack(*values))

    def close(self) -> None:
        owners = self.server.input_owners
        for name in [n for n, cid in owners.items() if cid == self.cid]:
            del owners[name]


class StandIn:
    """A loopback URSim stand-in for ur_rtde: ``asyncio.run(StandIn(cfg).serve())``."""

    def __init__(self, cfg: StandInConfig, out: IO[str] = sys.stdout) -> None:
        spec = CONTROLLERS[cfg.controller]
        if cfg.version is not None:
            spec = spec.with_version(cfg.version)
        self.cfg = cfg
        self.out = out
        self._events = open(cfg.events, "a", buffering=1) if cfg.events else None
        self.ctl = Controller(cfg.model, spec, self.emit, cfg.powered, cfg.fault, cfg.fault_after, cfg.q0)
        self.input_owners: dict[str, int] = {}
        self.rtde: list[_RTDEConnection] = []
        self.writers: set[asyncio.StreamWriter] = set()
        self._next_id = 0
        self._stop: asyncio.Event | None = None
        self.frozen = False
        self._saved = 0

    def emit(self, event: str, **fields: Any) -> None:
        if self._events is None:
            return
        record = {
            "time": time.monotonic(),
            "controller_time": round(self.ctl.time, 6) if hasattr(self, "ctl") else 0.0,
            "event": event,
            **fields,
        }
        self._events.write(json.dumps(record) + "\n")

    # -- connections ---------------------------------------------------------------------------------
    def _track(self, writer: asyncio.StreamWriter) -> int:
        self.writers.add(writer)
        self._next_id += 1
        return self._next_id

    async def _rtde(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        conn = _RTDEConnection(self, writer, self._track(writer))
        self.rtde.append(conn)
        self.emit("rtde_connect", conn=conn.cid)
        try:
            while True:
                size, kind = HEADER.unpack(await reader.readexactly(HEADER.size))
                payload = await reader.readexactly(max(0, size - HEADER.size))
                while self.frozen:
                    await asyncio.sleep(1.0)
                reply = conn.handle(kind, payload)
                if reply is not None:
                    writer.write(reply)
        except (asyncio.IncompleteReadError, ConnectionError):
            pass
        finally:
            conn.close()
            self.rtde.remove(conn)
            self.emit("rtde_disconnect", conn=conn.cid)
            self._close(writer)

    async def _dashboard(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        cid = self._track(writer)
        writer.write((WELCOME + "\n").encode())
        try:
            while True:
                line = await reader.readline()
                if not line:
                    break
                while self.frozen:
                    await asyncio.sleep(1.0)
                command = line.decode(errors="replace").strip()
                reply = dashboard_reply(self.ctl, command, self.cfg.serial)
                self.emit("dashboard", conn=cid, command=command, reply=reply)
                writer.write((reply + "\n").encode())
                if command == "quit":
                    break
                if command == "shutdown":
                    self._stop.set()
        except ConnectionError:
            pass
        finally:
            self._close(writer)

    async def _script(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        cid = self._track(writer)
        programs = ProgramReader()
        self.emit("script_connect", conn=cid)
        try:
            while True:
                data = await reader.read(65536)
                if not data:
                    break
                while self.frozen:
                    await asyncio.sleep(1.0)
                for program in programs.feed(data):
                    self._save(program)
                    if program.startswith(("def ", "sec ")):
                        self.ctl.load_program(program)
                    else:
                        self.emit("script_line_ignored", line=program[:80])
        except ConnectionError:
            pass
        finally:
            self._close(writer)

    def _save(self, program: str) -> None:
        if self.cfg.save_programs is None:
            return
        folder = Path(self.cfg.save_programs)
        folder.mkdir(parents=True, exist_ok=True)
        self._saved += 1
        (folder / f"{self._saved:03d}.script").write_text(program)

    def _close(self, writer: asyncio.StreamWriter) -> None:
        self.writers.discard(writer)
        with contextlib.suppress(Exception):
            writer.close()

    # -- the cycle -----------------------------------------------------------------------------------
    def _publish(self) -> None:
        for conn in list(self.rtde):
            if not conn.streaming or self.ctl.ticks % conn.every:
                continue
            transport = conn.writer.transport
            if transport.is_closing():
                continue
            if transport.get_write_buffer_size() > MAX_BACKLOG:
                self.emit("rtde_client_not_reading", conn=conn.cid)
                transport.abort()
                continue
            conn.writer.write(conn.package())

    async def _cycle(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.ctl.period
        next_t = loop.time()
        while not self._stop.is_set():
            now = loop.time()
            if now - next_t > 0.25:  # starved of CPU: resume from now instead of replaying the gap
                self.emit("overrun", behind_s=round(now - next_t, 3))
                next_t = now
            ticked = False
            while next_t <= now:
                self.ctl.tick()
                next_t += period
                ticked = True
                if self.ctl.fault_active and self.ctl.fault in ("freeze", "die"):
                    await self._fault()
            if ticked:
                self._publish()
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    async def _fault(self) -> None:
        if self.ctl.fault == "die":
            if self._events is not None:
                self._events.flush()
            os._exit(3)
        self.frozen = True
        await asyncio.sleep(FREEZE_S)
        self._stop.set()
        await asyncio.Event().wait()

    async def serve(self) -> None:
        """Bind the three ports, print one JSON 'ready' line, run until lifetime, SIGTERM or SIGINT."""
        self._stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self._stop.set)
        cfg = self.cfg
        handlers = {"rtde": self._rtde, "dashboard": self._dashboard, "script": self._script}
        servers = [await asyncio.start_server(handlers[k], cfg.host, cfg.ports[k]) for k in handlers]
        ready = {
            "ready": True,
            "host": cfg.host,
            **cfg.ports,
            "model": cfg.model,
            "controller": self.ctl.spec.name,
            "version": ".".join(map(str, self.ctl.spec.version)),
            "rate_hz": self.ctl.spec.rate_hz,
            "pid": os.getpid(),
        }
        print(json.dumps(ready), file=self.out, flush=True)
        self.emit("ready", **{k: v for k, v in ready.items() if k != "ready"})
        cycle = asyncio.create_task(self._cycle())
        try:
            await asyncio.wait_for(self._stop.wait(), timeout=cfg.lifetime)
        except TimeoutError:
            self.emit("lifetime_reached", lifetime=cfg.lifetime)
        self._stop.set()
        cycle.cancel()
        for server in servers:
            server.close()
        for writer in list(self.writers):
            self._close(writer)
        self.emit("exit")
        if self._events is not None:
            self._events.close()
