"""`import ur10rl` stays light: no simulator, robot client or tracker behind it."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("pybullet", "rtde_control", "rtde_receive", "wandb", "pytorch_kinematics", "hydra", "matplotlib")


def test_import_does_not_pull_in_heavy_dependencies():
    code = f"import sys, ur10rl, ur10rl.kinematics; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported eagerly: {out.stdout.strip()}"


def test_version_is_exposed():
    import ur10rl

    assert ur10rl.__version__.count(".") == 2
