"""Checkpoints written atomically: a crash or ``kill -9`` never leaves a half-written file."""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["find_checkpoint", "load_checkpoint", "rng_state", "save_checkpoint", "set_rng_state"]

NAME = "checkpoint.pt"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``path`` through a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".checkpoint-", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def find_checkpoint(where: str | Path) -> Path:
    """A checkpoint file, or the one inside a run directory."""
    p = Path(where)
    candidate = p / NAME if p.is_dir() else p
    if not candidate.is_file():
        raise FileNotFoundError(f"no checkpoint at {candidate}")
    return candidate


def load_checkpoint(where: str | Path) -> dict[str, Any]:
    return torch.load(find_checkpoint(where), map_location="cpu", weights_only=False)


def rng_state() -> dict[str, Any]:
    """The global generators a run draws from (NumPy's legacy global state included: libraries use it),
    and CUDA's per device once a run has used it (the actor samples its actions there on a GPU)."""
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}  # noqa: NPY002
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore ``rng_state()``'s generators; CUDA's where the checkpoint has them and this machine has
    as many devices (a run resumed on another machine draws CUDA numbers afresh)."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    random.setstate(state["python"])
    cuda = state.get("cuda")
    if cuda is not None and torch.cuda.is_available() and len(cuda) == torch.cuda.device_count():
        torch.cuda.set_rng_state_all(cuda)
