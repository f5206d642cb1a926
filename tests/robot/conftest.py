"""Fixtures: the URSim stand-in (``standin.py``) as a subprocess on a 127.0.0.x address of its own."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from standin import Addresses, StandInProcess

_hosts = Addresses(40, 250)  # tests/eval uses 127.0.0.20 to 39


@pytest.fixture
def ursim(tmp_path: Path) -> Iterator:
    """``ursim(*flags, host=None)`` starts a stand-in (on a fresh address unless ``host`` is given)."""
    started: list[StandInProcess] = []

    def start(*args: str, host: str | None = None) -> StandInProcess:
        server = StandInProcess(host or _hosts.take(), tmp_path, list(args)).start()
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()
