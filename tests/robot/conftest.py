"""Fixtures: the URSim stand-in as a subprocess on a 127.0.0.x address of its own, with a bounded lifetime.

ur_rtde's constructors hold the GIL, so the server must be another process. ur_rtde's ports are fixed
(30004, 29999, 30003); each server gets its own loopback address instead.
"""

from __future__ import annotations

import json
import select
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

LIFETIME_S = 90.0  # every server exits by itself after this, whatever happens to the test
_next_host = [40]


def _free_host() -> str:
    """The next 127.0.0.x whose RTDE port is free (a leftover server of an earlier run keeps its own)."""
    while _next_host[0] < 250:
        host = f"127.0.0.{_next_host[0]}"
        _next_host[0] += 1
        with socket.socket() as s:
            try:
                s.bind((host, 30004))
                return host
            except OSError:
                continue
    raise RuntimeError("no free 127.0.0.x address for the stand-in")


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


@pytest.fixture
def ursim(tmp_path: Path) -> Iterator:
    """``ursim(*flags, host=None)`` starts a stand-in (on a fresh address unless ``host`` is given)."""
    started: list[StandInProcess] = []

    def start(*args: str, host: str | None = None) -> StandInProcess:
        server = StandInProcess(host or _free_host(), tmp_path, list(args)).start()
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()
