"""Fixtures: the URSim stand-in (``standin.py``) as a subprocess on a 127.0.0.x address of its own."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from standin import Addresses, ursim_fixture

ursim = ursim_fixture(Addresses(40, 250))  # tests/evaluation uses 127.0.0.20 to 39
