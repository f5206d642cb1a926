"""``evaluate``: the whole ``ur10rl-eval`` job: policy and baselines on one held-out set, one table.

from ur10rl.evaluation import evaluate, EvalConfig
result = evaluate(EvalConfig(checkpoint="outputs/train/<run>", episodes=100), out_dir)
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ur10rl.evaluation.config import EvalConfig
from ur10rl.evaluation.controllers import ClassicalPlanner, Controller, from_module, guarded
from ur10rl.evaluation.episodes import read_pairs, sample_pairs
from ur10rl.evaluation.metrics import derive, summarize
from ur10rl.evaluation.report import format_table, plot_methods, save_trajectories
from ur10rl.evaluation.runners import BACKENDS, Outcome

__all__ = ["Subject", "evaluate", "load_subject"]

SAMPLED_EPISODES = 200


@dataclass
class Subject:
    """The policy under test and the setting it was trained in.

    Attributes:
        module: a ``DeployedPolicy`` or a loaded policy.pt (both have ``forward_with_info``).
        robot, task (``TaskConfig``), safety (``SafetyConfig``), env (env settings, a mapping).
        source: provenance for eval.json.
    """

    module: Any
    robot: str
    task: Any
    safety: Any
    env: dict[str, Any]
    source: dict[str, Any]


def load_subject(cfg: EvalConfig) -> Subject:
    """From ``cfg.checkpoint`` (rebuilt from its config) or ``cfg.policy`` (policy.pt + policy.json)."""
    from omegaconf import OmegaConf

    from ur10rl.envs.config import TaskConfig
    from ur10rl.safety import SafetyConfig
    from ur10rl.safety.config import as_config

    if cfg.checkpoint is not None:
        from ur10rl.export import load_trained_policy

        trained = load_trained_policy(cfg.checkpoint)
        source = {"checkpoint": str(trained.checkpoint.resolve()), "frames": trained.frames,
                  "iteration": trained.iteration}  # fmt: skip
        return Subject(trained.deployed(True), trained.robot, trained.task_config(curriculum_radius=None),
                       trained.safety, dict(trained.config.get("env", {})), source)  # fmt: skip
    path = Path(cfg.policy)
    meta_path = path.with_name("policy.json")
    if not path.is_file():
        raise FileNotFoundError(f"no policy file at {path}")
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} is missing: ur10rl-export writes it beside policy.pt")
    meta = json.loads(meta_path.read_text())
    task = {
        "dt": meta["dt_s"],
        "horizon_s": meta["horizon_s"],
        "success_tolerance": meta["success_tolerance_m"],
    }
    task_cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TaskConfig), task)).validate()
    safety = as_config(meta["safety_filter"]["config"], SafetyConfig)
    module = torch.jit.load(str(path), map_location="cpu")
    source = {"policy": str(path.resolve()), **meta.get("source", {})}
    return Subject(module, meta["robot"]["name"], task_cfg, safety, {}, source)


def _controllers(
    cfg: EvalConfig, subject: Subject, kin64
) -> tuple[dict[str, Controller], ClassicalPlanner | None]:
    from ur10rl.safety import SafetyFilter

    safety_filter = SafetyFilter.from_config(subject.safety, robot=subject.robot, dt=subject.task.dt)
    module = subject.module
    if bool(module.with_filter):
        methods: dict[str, Controller] = {"policy": from_module(module)}
    else:  # a bare export: the evaluation supplies the run's filter
        methods = {"policy": guarded(module, safety_filter, enforce=True)}

    def bare(q, qd, target):
        return module.forward_with_info(q, qd, target)["qd_policy"]

    if "no_safety" in cfg.baselines:
        methods["no_safety"] = guarded(bare, safety_filter, enforce=False)
    planner = None
    if "classical" in cfg.baselines:
        planner = ClassicalPlanner(kin64, cfg.classical, subject.task.dt)
        methods["classical"] = guarded(planner, safety_filter, enforce=True)
    return methods, planner


def evaluate(cfg: EvalConfig, out: str | Path) -> dict[str, Any]:
    """Run every method on the same held-out pairs; write eval.json, npz datasets and plots into ``out``.

    Returns:
        The eval.json document (``methods`` maps a method to its summary; ``table`` is the printed text).

    Raises:
        FileNotFoundError, ValueError (``HeldOutError`` included): bad input, before anything is written.
    """
    from ur10rl.kinematics import load_kinematics
    from ur10rl.safety import FuzzySafety
    from ur10rl.safety.emergency import EmergencyThresholds

    cfg.validate()
    subject = load_subject(cfg)
    kin64 = load_kinematics(subject.robot, dtype=torch.float64)
    runner = BACKENDS[str(cfg.backend)](str(cfg.backend), subject.task, subject.robot, subject.safety,
                                        subject.env, cfg.seed)  # fmt: skip
    if cfg.eval.starts_file is not None:
        starts, targets = read_pairs(kin64, cfg.eval.starts_file, cfg.eval.targets_file)
        if cfg.episodes is not None:
            starts, targets = starts[: cfg.episodes], targets[: cfg.episodes]
    else:
        sampler = BACKENDS["kinematic"](
            "kinematic", subject.task, subject.robot, subject.safety, {}, cfg.seed
        )
        env = sampler.make_env(cfg.episodes or SAMPLED_EPISODES)
        try:
            starts, targets = sample_pairs(env, cfg.episodes or SAMPLED_EPISODES)
        finally:
            env.close()
    methods, planner = _controllers(cfg, subject, kin64)
    fuzzy = FuzzySafety.from_config(subject.safety.fuzzy, dtype=torch.float64)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, summaries, files = {}, {}, {}
    for name, controller in methods.items():
        rollout = runner.run(controller, starts, targets)
        if name == "classical" and planner is not None and planner.planned is not None:
            unplanned = ~planner.planned.cpu() & (rollout.outcome == int(Outcome.TIMEOUT))
            rollout.outcome = torch.where(unplanned, int(Outcome.NO_PLAN), rollout.outcome)
        derived = derive(rollout, kin64, fuzzy)
        results[name], summaries[name] = (rollout, derived), summarize(rollout, derived)
        if cfg.trajectories:
            files[f"trajectories_{name}"] = save_trajectories(
                out / f"trajectories_{name}.npz", rollout, derived
            ).name
    if cfg.plots:
        thresholds = EmergencyThresholds.from_config(subject.safety.emergency)
        for path in plot_methods(out, results, cfg.plot_episodes, thresholds):
            files[path.stem] = path.name
    table = format_table(summaries)
    doc = {
        "source": subject.source,
        "robot": subject.robot,
        "backend": str(cfg.backend),
        "episodes": int(starts.shape[0]),
        "held_out": {
            "starts_file": cfg.eval.starts_file,
            "targets_file": cfg.eval.targets_file,
            "seed": None if cfg.eval.starts_file else cfg.seed,
        },
        "dt_s": subject.task.dt,
        "horizon_s": subject.task.horizon_s,
        "success_tolerance_m": subject.task.success_tolerance,
        "methods": summaries,
        "files": files,
        "config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
        "table": table,
    }
    (out / "eval.json").write_text(json.dumps(doc, indent=2) + "\n")
    return doc
