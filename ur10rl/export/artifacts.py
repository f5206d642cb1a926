"""``export_run``: checkpoint -> policy.pt (TorchScript), policy.pt2 (torch.export), policy.onnx, policy.json.

Every file holds the same ``DeployedPolicy`` (``module.py``): ``qd_cmd = policy(q, qd, target)``.
Files are written into a temporary folder beside the destination and moved into place only once all
of them are written, so a failure leaves nothing half-written.

Batch sizes. TorchScript keeps the kinematics' solver switch (LAPACK ``eigvalsh`` below
``POLY_MIN_BATCH`` rows, the characteristic polynomial from there on), so it takes any batch and
matches the eager policy row for row. torch.export cannot keep a branch on the batch size: policy.pt2
is traced on the ``eigvalsh`` path for 1 <= B < POLY_MIN_BATCH. ONNX has no eigenvalue operator:
policy.onnx uses the characteristic-polynomial solver for 1 <= B <= the fuzzy layer's chunk.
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

__all__ = ["FORMATS", "export_policy", "export_run", "onnx_available"]

FORMATS = ("pt", "pt2", "onnx")
FILES = {"pt": "policy.pt", "pt2": "policy.pt2", "onnx": "policy.onnx", "json": "policy.json"}


def onnx_available() -> bool:
    """Whether torch's ONNX exporter can run here (the ``onnx`` extra: onnx and onnxscript)."""
    import importlib.util

    return all(importlib.util.find_spec(name) is not None for name in ("onnx", "onnxscript"))


def _example(batch: int = 2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Tracing inputs: a regular configuration at rest, a target ahead (B > 1: no size-1 specialization)."""
    q = torch.tensor([[0.0, -1.0, 1.5, -2.0, -1.5, 0.0]]).expand(batch, 6).contiguous()
    return q, torch.zeros(batch, 6), torch.tensor([[0.5, 0.3, 0.4]]).expand(batch, 3).contiguous()


def _write_torchscript(module: torch.nn.Module, path: Path) -> None:
    scripted = torch.jit.script(module)
    torch.jit.save(scripted, str(path))


def _batch_dims(max_batch: int) -> tuple[dict[int, Any], ...]:
    batch = torch.export.Dim("batch", min=1, max=max_batch)
    return ({0: batch}, {0: batch}, {0: batch})


def _write_torch_export(module: torch.nn.Module, path: Path, max_batch: int) -> None:
    program = torch.export.export(module, _example(), dynamic_shapes=_batch_dims(max_batch))
    torch.export.save(program, str(path))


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


def _write_onnx(module: torch.nn.Module, path: Path, max_batch: int) -> None:
    poly = _polynomial_solver(module)
    program = torch.export.export(poly, _example(), dynamic_shapes=_batch_dims(max_batch))
    # optimize=False: onnxruntime optimizes the graph itself when it loads it, and the export is 2x faster
    torch.onnx.export(
        program, _example(), str(path), input_names=["q", "qd", "target"], output_names=["qd_cmd"],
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
    from ur10rl.kinematics.metrics import POLY_MIN_BATCH

    wanted = tuple(formats) if formats is not None else FORMATS
    unknown = sorted(set(wanted) - set(FORMATS))
    if unknown:
        raise ValueError(f"unknown export format(s) {unknown}; expected some of {list(FORMATS)}")
    if "onnx" in wanted and not onnx_available():
        if formats is not None:
            raise ValueError("format onnx needs the onnx extra: pip install 'ur10rl[onnx]'")
        wanted = tuple(f for f in wanted if f != "onnx")
    module = trained.deployed(with_filter)
    limits = {"pt": None, "pt2": POLY_MIN_BATCH - 1, "onnx": int(module.fuzzy.chunk)}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=out))
    try:
        for fmt in wanted:
            path = staging / FILES[fmt]
            if fmt == "pt":
                _write_torchscript(module, path)
            elif fmt == "pt2":
                _write_torch_export(module, path, limits["pt2"])
            else:
                _write_onnx(module, path, limits["onnx"])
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
