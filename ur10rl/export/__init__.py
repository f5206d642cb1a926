"""Deployable policies: a checkpoint -> policy.pt / policy.pt2 / policy.onnx / policy_aoti.pt2 / policy.json.

    from ur10rl.export import export_run
    paths = export_run("outputs/train/<run>")        # files beside the checkpoint
    policy = torch.jit.load(paths["pt"])              # plain torch, no ur10rl needed
    qd_cmd = policy(q, qd, target)                    # (B, 6) rad, (B, 6) rad/s, (B, 3) m -> (B, 6) rad/s

Design and the emergency-stop latch: ``module.py``; formats and batch sizes: ``artifacts.py``; the
compiled one-arm file (``CompiledPolicy.load("policy_aoti.pt2")``, ``formats=("aoti",)``): ``compiled.py``.
"""

from __future__ import annotations

from ur10rl.export.artifacts import DEFAULT_FORMATS, FORMATS, export_policy, export_run, onnx_available
from ur10rl.export.compiled import CompiledPolicy
from ur10rl.export.load import TrainedPolicy, load_trained_policy
from ur10rl.export.module import DeployedPolicy, actor_network

__all__ = [
    "DEFAULT_FORMATS",
    "FORMATS",
    "CompiledPolicy",
    "DeployedPolicy",
    "TrainedPolicy",
    "actor_network",
    "export_policy",
    "export_run",
    "load_trained_policy",
    "onnx_available",
]
