"""The paper's URSim demonstration (§V.D) as a preset: its target, whether the arm can reach it, and the
comparison of a run with the paper's reported end (``conf/demo/paper.yaml``).

    report = paper_demo("ur10", result)   # result: an EpisodeResult on that target, or None
    start, target = demo_episode("ur10")  # (6,) rad, (3,) m: the preset ur10rl-eval runs

``ur10rl-eval preset=paper_demo`` (backend=ursim or any other) runs this episode and reports it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics, load_robot_model, solve_ik
from ur10rl.paths import conf_dir

__all__ = ["demo_episode", "load_paper_demo", "paper_demo"]


def load_paper_demo() -> dict[str, Any]:
    """``conf/demo/paper.yaml``: target, reported_final_tcp (m, Base frame), reported_distance (m),
    start_pose (a pose name of ``conf/robot/<model>.yaml``)."""
    import yaml

    with open(conf_dir() / "demo" / "paper.yaml") as f:
        return yaml.safe_load(f)


def demo_episode(model: str) -> tuple[list[float], list[float]]:
    """The demo's start (rad, the named pose of ``model``) and target (m, Base frame)."""
    demo = load_paper_demo()
    return list(load_robot_model(model).poses[demo["start_pose"]]), list(demo["target"])


def _field(result: Any, name: str) -> Any:
    return result.get(name) if isinstance(result, dict) else getattr(result, name, None)


def paper_demo(model: str, result: Any | None = None) -> dict[str, Any]:
    """Reachability of the demo's target and of the paper's final TCP for ``model`` (Algorithm 1's IK),
    and, given a run on that target (an ``EpisodeResult``, or a dict with outcome, final_tcp and
    final_distance), its final TCP and error next to the paper's."""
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
        outcome, final_tcp = _field(result, "outcome"), _field(result, "final_tcp")
        report["outcome"] = str(getattr(outcome, "label", outcome))  # an Outcome, or already its label
        report["final_tcp"] = final_tcp
        report["final_distance"] = _field(result, "final_distance")
        if final_tcp is not None:
            gap = np.asarray(final_tcp[:3]) - np.asarray(demo["reported_final_tcp"])
            report["distance_to_paper_final_tcp"] = float(np.linalg.norm(gap))
    return report
