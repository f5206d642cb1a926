"""policy.json: what a deployer needs beside the weights (robot, units, frame, limits, provenance)."""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import torch

from ur10rl.export.load import TrainedPolicy
from ur10rl.machine import cpu_model

__all__ = ["SCHEMA", "policy_metadata"]

SCHEMA = "ur10rl-policy/1"
FRAME = "UR controller Base frame (= DH base frame; RTDE actual_TCP_pose, URScript 'base'), tool0"
LATCH = {
    "pt": (
        "inside the module, per row: after an emergency stop (Algorithm 5 on the measured state, or a "
        "non-finite input) every call returns zeros and forward_with_info()['emergency_stop'] stays True "
        "until reset() (reset(mask) for some rows); call reset() at each episode's start"
    ),
    "explicit": (
        "explicit input and output: pass latched (B,) bool all False and qd_prev (B, 6) zeros at an "
        "episode's start, then feed the returned latched_out and qd_cmd back as latched and qd_prev; "
        "a row with latched True gets zeros until the caller resets it (an operator's release)"
    ),
}


LOAD = {
    "pt": "torch.jit.load(path)",
    "pt2": "torch.export.load(path).module()",
    "onnx": "onnxruntime.InferenceSession(path)",
    "aoti": "ur10rl.export.CompiledPolicy.load(path), or torch._inductor.aoti_load_package(path) with "
    "AOTI_RUNTIME_CHECK_INPUTS=1 set (else a wrong shape is not caught)",
}


def _compiled_for() -> dict[str, Any]:
    """What policy_aoti.pt2 runs on: its code is scalar C++ without -march (``artifacts._write_aoti``),
    so any CPU of this architecture, linked against this torch (the CPU model is for the record)."""
    return {"machine": platform.machine(), "torch": torch.__version__, "built_on": cpu_model(), "cxx": _cxx()}


def _file_entry(fmt: str, name: str, limit: int | None) -> dict[str, Any]:
    entry = {
        "file": name,
        "load": LOAD[fmt],
        "batch": {"min": 1, "max": limit},
        "latch": LATCH["pt"] if fmt == "pt" else LATCH["explicit"],
        "signature": "qd_cmd = policy(q, qd, target)"
        if fmt == "pt"
        else "qd_cmd, latched_out, current_response = program(q, qd, target, latched, qd_prev)",
    }
    if fmt == "aoti":
        entry["compiled_for"] = _compiled_for()
    return entry


def _version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def cxx_name() -> str:
    """The C++ compiler AOTInductor calls: ``$CXX``, else g++."""
    return os.environ.get("CXX", "g++")


def _cxx() -> str | None:
    """The first line of ``cxx_name() --version``."""
    try:
        out = subprocess.run([cxx_name(), "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.splitlines()[0] if out.returncode == 0 and out.stdout else None


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def policy_metadata(
    trained: TrainedPolicy, with_filter: bool, files: dict[str, tuple[str, int | None]]
) -> dict[str, Any]:
    """The JSON document; ``files`` maps a format to (file name, largest batch or None for any)."""
    from ur10rl.envs.observations import OBSERVATION_LAYOUT, OBSERVATION_SIZE
    from ur10rl.kinematics import load_robot_model

    model = load_robot_model(trained.robot)
    split = model.motion.deployed(trained.dt)
    offset, layout = 0, []
    for name, size in OBSERVATION_LAYOUT:
        layout.append({"name": name, "offset": offset, "size": size})
        offset += size
    task = trained.task
    return {
        "schema": SCHEMA,
        "signature": "qd_cmd = policy(q, qd, target)",
        "inputs": {
            "q": {"shape": ["B", 6], "dtype": "float32", "unit": "rad"},
            "qd": {"shape": ["B", 6], "dtype": "float32", "unit": "rad/s"},
            "target": {"shape": ["B", 3], "dtype": "float32", "unit": "m", "frame": "Base"},
        },
        "output": {"qd_cmd": {"shape": ["B", 6], "dtype": "float32", "unit": "rad/s", "hold_s": trained.dt}},
        "deterministic": True,
        "safety_filter": {"included": with_filter, "latch": LATCH, "config": trained.safety_dict()},
        "motion": {  # what the filter assumes: the robot must be sent speedJ(qd_cmd, acceleration)
            "model": "speedJ: velocity ramps to the command at the acceleration bound (ur10rl.motion)",
            "acceleration_rad_s2": model.motion.acceleration,
            "set_acceleration": "policy.pt: set_acceleration(a) when the robot is sent another a",
            "joint_acceleration_limits_rad_s2": list(model.qdd_max),
            "control_hz": model.motion.control_hz,
            "latency_cycles": model.motion.latency_cycles,
            "period_cycles": split.cycles,
            "period_s": trained.dt,
        },
        "robot": {
            "name": model.name,
            "controller": model.controller,
            "joints": list(model.joints),
            "dh": {"d": list(model.d), "a": list(model.a), "alpha": list(model.alpha)},
        },
        "dt_s": trained.dt,
        "frame": FRAME,
        "joint_velocity_limits_rad_s": list(model.qd_max),
        "joint_position_limits_rad": {"min": list(model.q_min), "max": list(model.q_max)},
        "success_tolerance_m": task.get("success_tolerance"),
        "horizon_s": task.get("horizon_s"),
        "task": dict(task),  # the run's TaskConfig: ur10rl-eval policy= draws the same kind of pairs
        "observation": {"size": OBSERVATION_SIZE, "layout": layout},
        "files": {fmt: _file_entry(fmt, name, limit) for fmt, (name, limit) in files.items()},
        "versions": {
            "ur10rl": _version("ur10rl"),
            "torch": _version("torch"),
            "torchrl": _version("torchrl"),
            "tensordict": _version("tensordict"),
            "onnx": _version("onnx") if "onnx" in files else None,
            "python": platform.python_version(),
        },
        "source": {
            "run_dir": str(trained.checkpoint.parent.resolve()),
            "checkpoint": str(trained.checkpoint.resolve()),
            "checkpoint_sha256": _sha256(trained.checkpoint),
            "frames": trained.frames,
            "iteration": trained.iteration,
            "algo": trained.config.get("algo"),
            "seed": trained.config.get("seed"),
        },
    }
