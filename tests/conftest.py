from __future__ import annotations

import sys
from pathlib import Path

# tests share small reference helpers (tests/kinematics/dh_reference.py) without being a package
sys.path.insert(0, str(Path(__file__).parent / "kinematics"))
sys.path.insert(0, str(Path(__file__).parent / "envs"))
