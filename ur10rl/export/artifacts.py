"""``export_run``: checkpoint -> policy.pt (TorchScript), policy.pt2 (torch.export), policy.onnx, policy.json.

Every file holds the same ``DeployedPolicy`` (``module.py``). policy.pt (TorchScript) keeps the
emergency-stop latch and the previous command inside (``qd_cmd = policy(q, qd, target)``,
``reset()``); policy.pt2 and policy.onnx hold no state, so they are ``ExplicitState``:
``qd_cmd, latched, current_response = program(q, qd, target, latched, qd_prev)`` (policy.json says how).
Files are written into a temporary folder beside the destination and moved into place only once all
of them are written, so a failure leaves nothing half-written.

Batch sizes. TorchScript keeps the kinematics' solver switch (LAPACK ``eigvalsh`` below
``POLY_MIN_BATCH`` rows, the characteristic polynomial from there on), so it takes any batch and
matches the eager policy row for row. torch.export cannot keep a branch on the batch size (and the
safety filter evaluates several predicted states per row), and ONNX has no eigenvalue operator: both
use the characteristic-polynomial solver everywhere, for 1 <= B <= ``EXPLICIT_MAX_BATCH``.
"""

from __future__ import annotations

import copy
import json
import shutil
import tempfile
from pathlib import Path
from typing import Any

import torch

from ur10rl.export.load import TrainedPolicy, load_trained_policy
from ur10rl.export.metadata import policy_metadata
from ur10rl.export.module import ExplicitState

__all__ = ["FORMATS", "export_policy", "export_run", "onnx_available"]

FORMATS = ("pt", "pt2", "onnx")
INPUT_NAMES = ("q", "qd", "target", "latched", "qd_prev")  # policy.pt2 / policy.onnx
OUTPUT_NAMES = ("qd_cmd", "latched_out", "current_response")
#: The largest batch of policy.pt2 and policy.onnx: tracing fixes the filter's batched passes (several
#: predicted states per row, chunked capsule and fuzzy passes) for batches up to this.
EXPLICIT_MAX_BATCH = 255
FILES = {"pt": "policy.pt", "pt2": "policy.pt2", "onnx": "policy.onnx", "json": "policy.json"}


def onnx_available() -> bool:
    """Whether torch's ONNX exporter can run here (the ``onnx`` extra: onnx and onnxscript)."""
    import importlib.util

    return all(importlib.util.find_spec(name) is not None for name in ("onnx", "onnxscript"))


def _example(batch: int = 2) -> tuple[torch.Tensor, ...]:
    """Tracing inputs of ``ExplicitState``: a regular configuration at rest, a target ahead, no latch,
    no previous command (B > 1: no size-1 specialization)."""
    q = torch.tensor([[0.0, -1.0, 1.5, -2.0, -1.5, 0.0]]).expand(batch, 6).contiguous()
    target = torch.tensor([[0.5, 0.3, 0.4]]).expand(batch, 3).contiguous()
    return q, torch.zeros(batch, 6), target, torch.zeros(batch, dtype=torch.bool), torch.zeros(batch, 6)


def _write_torchscript(module: torch.nn.Module, path: Path) -> None:
    scripted = torch.jit.script(module)
    torch.jit.save(scripted, str(path))


def _batch_dims(max_batch: int) -> tuple[dict[int, Any], ...]:
    batch = torch.export.Dim("batch", min=1, max=max_batch)
    return tuple({0: batch} for _ in range(5))


def _program(module: torch.nn.Module, max_batch: int) -> torch.export.ExportedProgram:
    """The ``ExplicitState`` program of policy.pt2 and policy.onnx (traced once for both)."""
    poly = ExplicitState(_polynomial_solver(module))
    return torch.export.export(poly, _example(), dynamic_shapes=_batch_dims(max_batch))


def _onnx_cummax(x, dim: int):
    """ONNX for ``torch.cummax(x, 1)`` of the fuzzy layer's (T, 3) term parameters (ONNX has no cummax).

    The (a, b, c) columns become (a, max(a, b), max(a, b, c)), indices as torch gives them (the last
    maximum wins ties). Only this use exists in the exported graph; another would fail the parity test.
    """
    from onnxscript import opset18 as op

    if dim not in (1, -1):
        raise ValueError(f"the ONNX cummax translation handles the last of 2 dimensions, got dim={dim}")
    a = op.Slice(x, [0], [1], [1])
    b = op.Slice(x, [1], [2], [1])
    c = op.Slice(x, [2], [3], [1])
    ab = op.Max(a, b)
    values = op.Concat(a, ab, op.Max(ab, c), axis=1)
    zero, one, two = (op.Constant(value_int=k) for k in (0, 1, 2))
    first = op.Expand(zero, op.Shape(a))
    second = op.Where(op.GreaterOrEqual(b, a), one, zero)
    third = op.Where(op.GreaterOrEqual(c, ab), two, second)
    return values, op.Concat(first, second, third, axis=1)


def _polynomial_solver(module: torch.nn.Module) -> torch.nn.Module:
    """A copy whose kinematics never call LAPACK (``poly_min_batch = 0`` everywhere)."""
    module = copy.deepcopy(module)
    for sub in module.modules():
        if hasattr(sub, "poly_min_batch"):
            sub.poly_min_batch = 0
    return module


def _write_onnx(program: torch.export.ExportedProgram, path: Path) -> None:
    # optimize=False: onnxruntime optimizes the graph itself when it loads it, and the export is 2x faster
    torch.onnx.export(
        program, _example(), str(path), input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES),
        dynamo=True, external_data=False, optimize=False, verbose=False,
        custom_translation_table={torch.ops.aten.cummax.default: _onnx_cummax},
    )  # fmt: skip


def export_policy(
    trained: TrainedPolicy,
    out_dir: str | Path,
    with_filter: bool = True,
    formats: tuple[str, ...] | None = None,
) -> dict[str, Path]:
    """Write the policy files of ``trained`` into ``out_dir``; returns {format or "json": path}.

    Args:
        trained: a loaded checkpoint (``load_trained_policy``).
        out_dir: destination folder (created).
        with_filter: include the safety filter (default) or export the bare policy.
        formats: any of ``FORMATS``; None: all, ONNX only where ``onnx_available()``.

    Raises:
        ValueError: an unknown format, or "onnx" asked for without the ``onnx`` extra.
    """
    wanted = tuple(formats) if formats is not None else FORMATS
    unknown = sorted(set(wanted) - set(FORMATS))
    if unknown:
        raise ValueError(f"unknown export format(s) {unknown}; expected some of {list(FORMATS)}")
    if "onnx" in wanted and not onnx_available():
        if formats is not None:
            raise ValueError("format onnx needs the onnx extra: pip install 'ur10rl[onnx]'")
        wanted = tuple(f for f in wanted if f != "onnx")
    module = trained.deployed(with_filter)
    limits = {"pt": None, "pt2": EXPLICIT_MAX_BATCH, "onnx": EXPLICIT_MAX_BATCH}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=out))
    try:
        program = _program(module, EXPLICIT_MAX_BATCH) if {"pt2", "onnx"} & set(wanted) else None
        for fmt in wanted:
            path = staging / FILES[fmt]
            if fmt == "pt":
                _write_torchscript(module, path)
            elif fmt == "pt2":
                torch.export.save(program, str(path))
            else:
                _write_onnx(program, path)
        meta = policy_metadata(trained, with_filter, {f: (FILES[f], limits[f]) for f in wanted})
        (staging / FILES["json"]).write_text(json.dumps(meta, indent=2) + "\n")
        written = {}
        for key in (*wanted, "json"):
            target = out / FILES[key]
            (staging / FILES[key]).replace(target)
            written[key] = target
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def export_run(
    checkpoint: str | Path,
    out_dir: str | Path | None = None,
    with_filter: bool = True,
    formats: tuple[str, ...] | None = None,
) -> dict[str, Path]:
    """Export the policy of a checkpoint file or run directory; what training calls at its end.

    Args:
        checkpoint: ``checkpoint.pt`` or the run directory holding it.
        out_dir: where the files go; None: beside the checkpoint (the run directory).
        with_filter: include the safety filter (default True).
        formats: see ``export_policy``.

    Returns:
        {"pt": .../policy.pt, "pt2": .../policy.pt2, "onnx": .../policy.onnx, "json": .../policy.json}
        (only the formats written).
    """
    trained = load_trained_policy(checkpoint)
    return export_policy(
        trained, trained.checkpoint.parent if out_dir is None else out_dir, with_filter, formats
    )
