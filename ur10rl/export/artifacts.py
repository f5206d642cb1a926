"""``export_run``: checkpoint -> policy.pt (TorchScript), policy.pt2 (torch.export), policy.onnx,
policy_aoti.pt2 (AOTInductor), policy.json.

Every file holds the same ``DeployedPolicy`` (``module.py``). policy.pt (TorchScript) keeps the
emergency-stop latch and the previous command inside (``qd_cmd = policy(q, qd, target)``,
``reset()``); policy.pt2, policy.onnx and policy_aoti.pt2 hold no state, so they are ``ExplicitState``:
``qd_cmd, latched, current_response = program(q, qd, target, latched, qd_prev)`` (policy.json says how).

policy_aoti.pt2 is the torch.export program compiled ahead of time to C++ by AOTInductor
(``torch._inductor.aoti_compile_and_package``; load it with ``CompiledPolicy.load``, ``compiled.py``):
the one format whose B = 1 call is not dominated by dispatching ~2,800 small ops (docs/export_eval.md).
It is built for one arm (B = 1 exactly: a third of the compile time of a dynamic batch) as scalar
C++ without ``-march`` (it runs on any CPU of the architecture it was built on, with the same torch;
policy.json records both), needs a C++ compiler and takes a minute or two to compile, so it is
written only when asked for (``formats=[aoti]``), never by default.
Files are written into a temporary folder beside the destination and moved into place only once all
of them are written, so a failure leaves nothing half-written.

Batch sizes. TorchScript keeps the kinematics' solver switch (LAPACK ``eigvalsh`` below
``POLY_MIN_BATCH`` rows, the characteristic polynomial from there on), so it takes any batch and
matches the eager policy row for row. torch.export cannot keep a branch on the batch size (and the
safety filter evaluates several predicted states per row), and ONNX has no eigenvalue operator: both
use the characteristic-polynomial solver everywhere, for 1 <= B <= ``EXPLICIT_MAX_BATCH``;
policy_aoti.pt2 likewise, for B = 1.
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
from ur10rl.export.metadata import cxx_name, policy_metadata
from ur10rl.export.module import ExplicitState

__all__ = ["DEFAULT_FORMATS", "FORMATS", "cxx_compiler", "export_policy", "export_run", "onnx_available"]

FORMATS = ("pt", "pt2", "onnx", "aoti")
DEFAULT_FORMATS = ("pt", "pt2", "onnx")  # formats=None: aoti compiles C++ for minutes, only when asked
INPUT_NAMES = ("q", "qd", "target", "latched", "qd_prev")  # policy.pt2 / policy.onnx
OUTPUT_NAMES = ("qd_cmd", "latched_out", "current_response")
#: The largest batch of policy.pt2 and policy.onnx: tracing fixes the filter's batched passes (several
#: predicted states per row, chunked capsule and fuzzy passes) for batches up to this.
EXPLICIT_MAX_BATCH = 255
FILES = {
    "pt": "policy.pt", "pt2": "policy.pt2", "onnx": "policy.onnx", "aoti": "policy_aoti.pt2",
    "json": "policy.json",
}  # fmt: skip
LIMITS = {"pt": None, "pt2": EXPLICIT_MAX_BATCH, "onnx": EXPLICIT_MAX_BATCH, "aoti": 1}  # largest batch


def onnx_available() -> bool:
    """Whether torch's ONNX exporter can run here (the ``onnx`` extra: onnx and onnxscript)."""
    import importlib.util

    return all(importlib.util.find_spec(name) is not None for name in ("onnx", "onnxscript"))


def cxx_compiler() -> str | None:
    """The path of the C++ compiler AOTInductor would call (``$CXX``, else g++), if it is on the PATH."""
    return shutil.which(cxx_name())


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


def _write_aoti(module: torch.nn.Module, path: Path) -> None:
    """policy_aoti.pt2: ``ExplicitState`` traced at B = 1 (static shapes) and compiled by AOTInductor."""
    program = torch.export.export(ExplicitState(_polynomial_solver(module)), _example(1))
    # scalar C++ without -march: at B = 1 no loop is long enough to vectorize (the compile is 1.5x
    # faster, the call 0.04 ms slower), and the file runs on any CPU of this architecture
    with torch._inductor.config.patch({"cpp.vec_isa_ok": False, "cpp.march": ""}):
        torch._inductor.aoti_compile_and_package(program, package_path=str(path))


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
        formats: any of ``FORMATS``; None: ``DEFAULT_FORMATS`` (ONNX only where ``onnx_available()``).

    Raises:
        ValueError: an unknown format, "onnx" asked for without the ``onnx`` extra, or "aoti" without
            a C++ compiler.
    """
    wanted = tuple(formats) if formats is not None else DEFAULT_FORMATS
    unknown = sorted(set(wanted) - set(FORMATS))
    if unknown:
        raise ValueError(f"unknown export format(s) {unknown}; expected some of {list(FORMATS)}")
    if "onnx" in wanted and not onnx_available():
        if formats is not None:
            raise ValueError("format onnx needs the onnx extra: pip install 'ur10rl[onnx]'")
        wanted = tuple(f for f in wanted if f != "onnx")
    if "aoti" in wanted and cxx_compiler() is None:
        raise ValueError(
            f"format aoti needs a C++ compiler: {cxx_name()} is not on the PATH (set CXX, or apt install g++)"
        )
    module = trained.deployed(with_filter)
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
            elif fmt == "aoti":
                _write_aoti(module, path)
            else:
                _write_onnx(program, path)
        meta = policy_metadata(trained, with_filter, {f: (FILES[f], LIMITS[f]) for f in wanted})
        meta["files"] = {**_kept_files(out, meta, wanted), **meta["files"]}
        (staging / FILES["json"]).write_text(json.dumps(meta, indent=2) + "\n")
        written = {}
        for key in (*wanted, "json"):
            target = out / FILES[key]
            (staging / FILES[key]).replace(target)
            written[key] = target
        return written
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _kept_files(out: Path, meta: dict[str, Any], wanted: tuple[str, ...]) -> dict[str, Any]:
    """The entries of ``out``'s policy.json for files this export does not rewrite, where that file
    is still there and came from the same checkpoint, with or without the filter as this one: adding
    a format (``formats=[aoti]`` after ``make train``'s pt and pt2) keeps the others documented."""
    try:
        old = json.loads((out / FILES["json"]).read_text())
        same = (
            old["source"]["checkpoint_sha256"] == meta["source"]["checkpoint_sha256"]
            and old["safety_filter"]["included"] == meta["safety_filter"]["included"]
        )
        files = old["files"] if same else {}
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    kept = {fmt: e for fmt, e in files.items() if fmt in FORMATS and fmt not in wanted}
    return {fmt: e for fmt, e in kept.items() if e.get("file") == FILES[fmt] and (out / FILES[fmt]).is_file()}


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
        {"pt": .../policy.pt, "pt2": .../policy.pt2, "onnx": .../policy.onnx,
        "aoti": .../policy_aoti.pt2, "json": .../policy.json} (only the formats written).
    """
    trained = load_trained_policy(checkpoint)
    return export_policy(
        trained, trained.checkpoint.parent if out_dir is None else out_dir, with_filter, formats
    )
