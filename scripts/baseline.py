"""Run a measurement on an earlier revision of ur10rl, for a baseline in the same run as the new code.

    tree = worktree("a99d595")                     # a detached git worktree of that revision (cached)
    out = run_in(tree, "print(42)")                # python -c in a process that imports that tree's ur10rl

The worktree lives under the system temp folder and is reused; the code runs with the same interpreter
and packages as the caller, only ``ur10rl`` comes from the old tree.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["BEFORE_REAL_ARM", "run_in", "worktree"]

ROOT = Path(__file__).resolve().parents[1]
#: The last revision before the acceleration-limited arm, the braking-aware filter and the capsule model.
BEFORE_REAL_ARM = "a99d595"


def worktree(rev: str) -> Path:
    """A checkout of ``rev`` (a detached worktree of this repository), created once."""
    full = subprocess.run(["git", "rev-parse", rev], cwd=ROOT, capture_output=True, text=True, check=True)
    sha = full.stdout.strip()
    path = Path(tempfile.gettempdir()) / f"ur10rl-baseline-{sha[:12]}"
    if not (path / "ur10rl").is_dir():
        subprocess.run(["git", "worktree", "prune"], cwd=ROOT, check=True)
        subprocess.run(
            ["git", "worktree", "add", "--detach", "--force", str(path), sha], cwd=ROOT, check=True,
            capture_output=True,
        )  # fmt: skip
    return path


def run_in(tree: Path, code: str, timeout: float = 600.0) -> str:
    """stdout of ``python -c code`` with ``tree``'s ur10rl first on the path (stderr passes through)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode != 0:
        raise RuntimeError(f"baseline run in {tree} failed:\n{proc.stderr[-3000:]}")
    return proc.stdout
