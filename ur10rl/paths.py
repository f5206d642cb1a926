"""Where the project's data lives: ``conf/`` (Hydra configs) and ``assets/`` (URDFs).

ur10rl runs from a checkout (``make install`` makes an editable install), so both folders sit beside
the package. ``UR10RL_HOME`` points elsewhere when the package is installed on its own.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["asset_path", "conf_dir", "project_root"]


def project_root() -> Path:
    """The folder holding ``conf/`` and ``assets/``.

    Raises:
        FileNotFoundError: neither ``UR10RL_HOME`` nor the checkout beside the package has them.
    """
    env = os.environ.get("UR10RL_HOME")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parent.parent)
    for root in candidates:
        if (root / "conf").is_dir() and (root / "assets").is_dir():
            return root
    raise FileNotFoundError(
        f"ur10rl data folders conf/ and assets/ not found in {[str(c) for c in candidates]}; "
        "run from a checkout (make install) or set UR10RL_HOME to one"
    )


def conf_dir() -> Path:
    """The Hydra config folder ``conf/``."""
    return project_root() / "conf"


def asset_path(relative: str | os.PathLike[str]) -> Path:
    """Resolve a path relative to the project root (as written in configs), or keep an absolute one."""
    path = Path(relative)
    return path if path.is_absolute() else project_root() / path
