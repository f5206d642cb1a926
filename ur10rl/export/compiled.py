"""``CompiledPolicy``: policy_aoti.pt2 (AOTInductor, one arm) with its latch kept here and its inputs checked.

    policy = CompiledPolicy.load("outputs/train/<run>/policy_aoti.pt2")   # policy.json beside it
    policy.reset()                                 # a new episode: no latch, no previous command
    out = policy.step(q, qd, target)               # (1, 6) rad, (1, 6) rad/s, (1, 3) m Base frame, float32
    out["qd_cmd"], out["emergency_stop"], out["current_response"]   # (1, 6) rad/s, (1,) bool, (1,) int64

The compiled program is ``ExplicitState`` (``module.py``): it holds no state, so this wrapper feeds the
latch and the command it returned back on every call, as policy.json tells any caller to; a stopped row
stays stopped (zeros, ``emergency_stop`` True) until ``reset()``. The program was compiled for one
acceleration (policy.json ``motion.acceleration_rad_s2``): ``set_acceleration`` refuses another.

Loading refuses a file compiled for another CPU architecture or another torch (policy.json
``compiled_for``: its code is scalar C++ linked against libtorch), and turns on AOTInductor's own
input checks (``AOTI_RUNTIME_CHECK_INPUTS=1``, unless the environment sets it): without them the
compiled code reads a (2, 6) input as (1, 6) and answers for the first row only. ``step`` checks
shapes and dtypes itself as well, and names what is wrong.
"""

from __future__ import annotations

import json
import math
import os
import platform
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

__all__ = ["CompiledPolicy"]

_SHAPES = {"q": (1, 6), "qd": (1, 6), "target": (1, 3)}


class CompiledPolicy:
    """A loaded policy_aoti.pt2 (see the module docstring); build it with ``CompiledPolicy.load``.

    Args:
        program: the loaded package, ``program(q, qd, target, latched, qd_prev)``.
        meta: the policy.json document of the export that wrote it.
    """

    def __init__(self, program: Any, meta: dict[str, Any]) -> None:
        self.program, self.meta = program, meta
        self.with_filter = bool(meta["safety_filter"]["included"])
        self.acceleration = float(meta["motion"]["acceleration_rad_s2"])
        self.dt = float(meta["dt_s"])
        self.reset()

    @classmethod
    def load(cls, path: str | Path, metadata: str | Path | None = None) -> CompiledPolicy:
        """Load ``path`` (policy_aoti.pt2) with its policy.json (``metadata``; default: beside it).

        Raises:
            FileNotFoundError: no such file, or no policy.json.
            ValueError: policy.json does not list this file as the aoti format, or it was compiled for
                another CPU architecture or torch version than this one's.
        """
        path = Path(path)
        meta_path = Path(metadata) if metadata is not None else path.with_name("policy.json")
        for p in (path, meta_path):
            if not p.is_file():
                raise FileNotFoundError(f"{p} does not exist")
        meta = json.loads(meta_path.read_text())
        entry = meta.get("files", {}).get("aoti")
        if entry is None or entry.get("file") != path.name:
            raise ValueError(f"{meta_path} lists no aoti file {path.name!r}: export it with formats=[aoti]")
        built = entry["compiled_for"]
        here = {"machine": platform.machine(), "torch": torch.__version__}
        for key, value in here.items():
            if built.get(key) != value:
                raise ValueError(
                    f"{path.name} was compiled for {key} {built.get(key)}, this is {value}: export it "
                    "here with ur10rl-export formats=[aoti]"
                )
        os.environ.setdefault("AOTI_RUNTIME_CHECK_INPUTS", "1")  # read once, at the first call
        return cls(torch._inductor.aoti_load_package(str(path)), meta)

    def reset(self) -> None:
        """A new episode: release the latch and forget the previous command."""
        self.latched = torch.zeros(1, dtype=torch.bool)
        self.qd_prev = torch.zeros(1, 6)

    def set_acceleration(self, acceleration: float) -> None:
        """Check that the robot is sent the acceleration the program was compiled for (rad/s^2)."""
        if not math.isclose(float(acceleration), self.acceleration, rel_tol=1e-9):
            raise ValueError(
                f"policy_aoti.pt2 was compiled for speedJ at {self.acceleration} rad/s^2, not "
                f"{acceleration}: use policy.pt (set_acceleration) or export at that acceleration"
            )

    @torch.no_grad()
    def step(self, q: Tensor, qd: Tensor, target: Tensor) -> dict[str, Tensor]:
        """One control step: ``qd_cmd`` (1, 6) rad/s, ``emergency_stop`` (1,) bool (the latch after
        it) and ``current_response`` (1,) int64 (Algorithm 5 on the measured state).

        Raises:
            ValueError: an input of another shape or dtype than (1, 6) / (1, 6) / (1, 3) float32.
        """
        for name, x in (("q", q), ("qd", qd), ("target", target)):
            if not isinstance(x, Tensor) or tuple(x.shape) != _SHAPES[name] or x.dtype != torch.float32:
                got = f"{tuple(x.shape)} {x.dtype}" if isinstance(x, Tensor) else type(x).__name__
                raise ValueError(f"{name} must be a {_SHAPES[name]} float32 tensor (one arm), got {got}")
        qd_cmd, latched, response = self.program(
            q.contiguous(), qd.contiguous(), target.contiguous(), self.latched, self.qd_prev
        )
        self.latched, self.qd_prev = latched.clone(), qd_cmd.clone()
        return {"qd_cmd": qd_cmd, "emergency_stop": latched, "current_response": response}

    def __call__(self, q: Tensor, qd: Tensor, target: Tensor) -> Tensor:
        """``step(q, qd, target)["qd_cmd"]``."""
        return self.step(q, qd, target)["qd_cmd"]
