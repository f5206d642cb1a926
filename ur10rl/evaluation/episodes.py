"""Held-out start/target pairs: read from CSV files and checked row by row, or sampled like the env does.

    starts.csv            targets.csv
    q1,q2,q3,q4,q5,q6     x,y,z
    0.0,-1.2,1.5,...      0.55,0.2,0.4       # rad; m in the Base frame; one episode per row

A bad file fails with a ``HeldOutError`` naming the file, its line and the column: wrong header, wrong
number of values, not a number, NaN or infinite, a start outside the joint limits, an unreachable target.
"""

from __future__ import annotations

import csv
from pathlib import Path

import torch
from torch import Tensor

from ur10rl.kinematics import Kinematics

__all__ = ["START_COLUMNS", "TARGET_COLUMNS", "HeldOutError", "read_pairs", "sample_pairs"]

START_COLUMNS = ("q1", "q2", "q3", "q4", "q5", "q6")
TARGET_COLUMNS = ("x", "y", "z")


class HeldOutError(ValueError):
    """A held-out file that cannot be used; the message names the file and line."""


def _read_csv(path: Path, columns: tuple[str, ...]) -> tuple[Tensor, list[int]]:
    """(rows, len(columns)) float64 and the file line of each row; HeldOutError on any bad cell."""
    if not path.is_file():
        raise HeldOutError(f"{path}: no such file")
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        names = tuple(h.strip() for h in header) if header else ()
        if names != columns:
            raise HeldOutError(f"{path} line 1: header must be {','.join(columns)}, got {','.join(names)!r}")
        rows, lines = [], []
        for row in reader:
            line = reader.line_num
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != len(columns):
                raise HeldOutError(f"{path} line {line}: expected {len(columns)} values, got {len(row)}")
            values = []
            for name, cell in zip(columns, row, strict=True):
                try:
                    value = float(cell)
                except ValueError:
                    raise HeldOutError(
                        f"{path} line {line}: {name} = {cell.strip()!r} is not a number"
                    ) from None
                if value != value or value in (float("inf"), float("-inf")):
                    raise HeldOutError(f"{path} line {line}: {name} is {cell.strip()}; values must be finite")
                values.append(value)
            rows.append(values)
            lines.append(line)
    if not rows:
        raise HeldOutError(f"{path}: no data rows after the header")
    return torch.tensor(rows, dtype=torch.float64), lines


def read_pairs(kin: Kinematics, starts_file: str | Path, targets_file: str | Path) -> tuple[Tensor, Tensor]:
    """Starts (M, 6) rad and targets (M, 3) m (float64) from the two files, checked against ``kin``.

    Raises:
        HeldOutError: a bad file (see the module docstring), or row counts that differ.
    """
    from ur10rl.kinematics.ik import IKReason, ik_problem, load_ik_config

    starts_path, targets_path = Path(starts_file), Path(targets_file)
    starts, start_lines = _read_csv(starts_path, START_COLUMNS)
    targets, target_lines = _read_csv(targets_path, TARGET_COLUMNS)
    lo, hi = kin.q_min.double().cpu(), kin.q_max.double().cpu()
    outside = (starts < lo) | (starts > hi)
    if bool(outside.any()):
        row, col = (int(i) for i in outside.nonzero()[0])
        where = f"{starts_path} line {start_lines[row]}: {START_COLUMNS[col]}"
        raise HeldOutError(
            f"{where} = {float(starts[row, col]):.4f} rad is outside the joint limits "
            f"[{float(lo[col]):.4f}, {float(hi[col]):.4f}]"
        )
    if starts.shape[0] != targets.shape[0]:
        raise HeldOutError(
            f"{starts_path} has {starts.shape[0]} rows and {targets_path} {targets.shape[0]}: "
            "one target per start"
        )
    tol = load_ik_config().tolerance
    reason = ik_problem(kin, targets.to(kin.device, kin.dtype), None, None, None, tol).precheck.cpu()
    unreachable = reason != int(IKReason.OK)
    if bool(unreachable.any()):
        row = int(unreachable.nonzero()[0])
        xyz = ", ".join(f"{float(v):.3f}" for v in targets[row])
        why = IKReason(int(reason[row])).name.lower().replace("_", " ")
        raise HeldOutError(
            f"{targets_path} line {target_lines[row]}: target ({xyz}) m is unreachable ({why})"
        )
    return starts, targets


def sample_pairs(env, n: int) -> tuple[Tensor, Tensor]:
    """n pairs from the env's own sampler (the training distribution, whole workspace), float64.

    ``env`` is an in-process ``ReachEnv`` with ``n`` arms and no curriculum radius; its reset draws them.
    """
    env.reset()
    return env.q.detach().double().cpu().clone(), env.target.detach().double().cpu().clone()
