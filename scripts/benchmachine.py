"""The machine line every benchmark prints (CPU model, torch threads, torch version)."""

from __future__ import annotations

import torch

from ur10rl.machine import cpu_model


def machine() -> str:
    return f"{cpu_model()}, {torch.get_num_threads()} torch thread(s), torch {torch.__version__}"
