"""``tracing()``: whether torch.export / dynamo is tracing the caller, for modules that also script.

Modules exported with torch.export (policy.pt2, policy.onnx) take a branch-free path while traced and
their data-dependent fast path otherwise (eager, TorchScript). Use it as
``if not torch.jit.is_scripting() and tracing(): ...``: TorchScript compiles the call to this
``@torch.jit.unused`` function into a stub it never reaches.

No ``from __future__ import annotations`` here: TorchScript reads this function's return annotation.
"""

import torch

__all__ = ["tracing"]


@torch.jit.unused
def tracing() -> bool:
    """True while torch.export / dynamo traces the module (no data-dependent branches there)."""
    return torch.compiler.is_compiling()
