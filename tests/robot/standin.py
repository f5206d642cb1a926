"""The URSim stand-in as a subprocess on a 127.0.0.x address of its own, with a bounded lifetime.

Shared by tests/robot (addresses from 127.0.0.40) and tests/evaluation (127.0.0.20 to 39). ur_rtde's
constructors hold the GIL, so the server must be another process; ur_rtde's ports are fixed (30004,
29999, 30003), so each server gets its own loopback address instead.
"""

from __future__ import annotations

import json
import select
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest

LIFETIME_S = 90.0  # every server exits by itself after this, whatever happens to the test


class Addresses:
    """127.0.0.first, first + 1, ... up to last, skipping any whose RTDE port is taken (a leftover
    server of an earlier run keeps its own)."""

    def __init__(self, first: int, last: int) -> None:
        self.next, self.last = first, last

    def take(self) -> str:
        while self.next <= self.last:
            host = f"127.0.0.{self.next}"
            self.next += 1
            with socket.socket() as s:
                try:
                    s.bind((host, 30004))
                    return host
                except OSError:
                    continue
        raise RuntimeError(f"no free 127.0.0.x address for the stand-in up to 127.0.0.{self.last}")


class StandInProcess:
    """One ``ur10rl-ursim`` subprocess; ``events()`` reads its JSON-lines log."""

    def __init__(self, host: str, tmp: Path, args: list[str]) -> None:
        self.host, self.tmp, self.args = host, tmp, args
        self.events_path = tmp / f"events_{host}.jsonl"
        self.programs = tmp / f"programs_{host}"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 60.0) -> StandInProcess:
        cmd = [sys.executable, "-m", "ur10rl.cli.ursim", "--host", self.host, "--lifetime", str(LIFETIME_S)]
        cmd += ["--events", str(self.events_path), "--save-programs", str(self.programs), *self.args]
        self.stderr = self.tmp / f"stderr_{self.host}.txt"
        with open(self.stderr, "w") as err:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        # the 'ready' line comes once all three ports are bound
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if ready else ""
        if not line.startswith("{") or not json.loads(line).get("ready"):
            self.stop()
            raise RuntimeError(f"stand-in did not start: {line!r} {self.stderr.read_text()[-2000:]}")
        return self

    def events(self, name: str | None = None) -> list[dict]:
        if not self.events_path.exists():
            return []
        rows = [json.loads(line) for line in self.events_path.read_text().splitlines() if line.strip()]
        return [r for r in rows if name is None or r["event"] == name]

    def wait_exit(self, timeout: float = 30.0) -> int:
        return self.proc.wait(timeout=timeout)

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10.0)


def ursim_fixture(addresses: Addresses):
    """A pytest fixture ``ursim(*flags, host=None)``: starts stand-ins (a fresh address from
    ``addresses`` unless ``host`` is given) with bounded lifetimes, all stopped at teardown."""

    @pytest.fixture
    def ursim(tmp_path: Path):
        started: list[StandInProcess] = []

        def start(*args: str, host: str | None = None) -> StandInProcess:
            server = StandInProcess(host or addresses.take(), tmp_path, list(args)).start()
            started.append(server)
            return server

        yield start
        for server in started:
            server.stop()

    return ursim
