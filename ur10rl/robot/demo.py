"""The paper's URSim demonstration (§V.D) as a preset: its target, whether the arm can reach it, and the
comparison of a run with the paper's reported end (``conf/demo/paper.yaml``).

    report = paper_demo("ur10", result)   # result: an EpisodeResult on that target, or None
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics, solve_ik
from ur10rl.paths import conf_dir

__all__ = ["load_paper_demo", "paper_demo"]


def load_paper_demo() -> dict[str, Any]:
    """``conf/demo/paper.yaml``: target, reported_final_tcp (m, Base frame), reported_distance (m)."""
    import yaml

    with open(conf_dir() / "demo" / "paper.yaml") as f:
        return yaml.safe_load(f)


def paper_demo(model: str, result: Any | None = None) -> dict[str, Any]:
    """Reachability of the demo's target and of the paper's final TCP for ``model`` (Algorithm 1's IK),
    and, given an ``EpisodeResult`` on that target, its final TCP and error next to the paper's."""
    demo = load_paper_demo()
    kin = load_kinematics(model, dtype=torch.float64)
    points = torch.tensor([demo["target"], demo["reported_final_tcp"]], dtype=torch.float64)
    ik = solve_ik(kin, points)
    reasons = ik.reason_names()
    report = {
        "model": model,
        "target": demo["target"],
        "target_reachable": bool(ik.ok[0]) or reasons[0] == "BELOW_THRESHOLDS",
        "target_ik": reasons[0],
        "paper_final_tcp": demo["reported_final_tcp"],
        "paper_final_tcp_reachable": reasons[1] != "OUT_OF_REACH",
        "paper_final_tcp_ik": reasons[1],
        "paper_final_distance": demo["reported_distance"],
    }
    if result is not None:
        report["outcome"] = str(getattr(result.outcome, "value", result.outcome))
        report["final_tcp"] = result.final_tcp
        report["final_distance"] = result.final_distance
        if result.final_tcp is not None:
            gap = np.asarray(result.final_tcp[:3]) - np.asarray(demo["reported_final_tcp"])
            report["distance_to_paper_final_tcp"] = float(np.linalg.norm(gap))
    return report
