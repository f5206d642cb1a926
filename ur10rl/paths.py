"""Where the project's data lives: ``conf/`` (Hydra configs) and ``assets/`` (URDFs).

Looked for, in order: ``UR10RL_HOME`` (a folder holding both, to use your own configs), the checkout
beside the package (``make install`` makes an editable install), then the copy a wheel ships inside
the package (``ur10rl/_data/``, written by ``setup.py``). Hydra's ``--config-dir`` adds a folder of
configs on top of whichever is found.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["asset_path", "conf_dir", "project_root"]


def project_root() -> Path:
    """The folder holding ``conf/`` and ``assets/``.

    Raises:
        FileNotFoundError: ``UR10RL_HOME`` is set to a folder without them, or neither the checkout
            nor the package has them.
    """
    env = os.environ.get("UR10RL_HOME")
    if env:
        root = Path(env)
        if (root / "conf").is_dir() and (root / "assets").is_dir():
            return root
        raise FileNotFoundError(f"UR10RL_HOME={env} has no conf/ and assets/ folders")
    package = Path(__file__).resolve().parent
    candidates = [package.parent, package / "_data"]
    for root in candidates:
        if (root / "conf").is_dir() and (root / "assets").is_dir():
            return root
    raise FileNotFoundError(
        f"ur10rl data folders conf/ and assets/ not found in {[str(c) for c in candidates]}; "
        "run from a checkout (make install), install the wheel, or set UR10RL_HOME to a folder with both"
    )


def conf_dir() -> Path:
    """The Hydra config folder ``conf/``."""
    return project_root() / "conf"


def asset_path(relative: str | os.PathLike[str]) -> Path:
    """Resolve a path relative to the project root (as written in configs), or keep an absolute one."""
    path = Path(relative)
    return path if path.is_absolute() else project_root() / path
