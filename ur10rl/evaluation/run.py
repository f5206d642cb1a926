"""``evaluate``: the whole ``ur10rl-eval`` job: policy and baselines on one held-out set, one table.

from ur10rl.evaluation import evaluate, EvalConfig
result = evaluate(EvalConfig(checkpoint="outputs/train/<run>", episodes=100), out_dir)
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ur10rl.evaluation.config import Backend, ClassicalMode, EvalConfig, Preset, TargetSet
from ur10rl.evaluation.controllers import ClassicalPlanner, Controller, from_module, guarded
from ur10rl.evaluation.episodes import read_pairs, sample_pairs
from ur10rl.evaluation.metrics import derive, judge_executed, summarize
from ur10rl.evaluation.report import format_table, plot_methods, save_trajectories
from ur10rl.evaluation.robot_runner import EpisodesAborted
from ur10rl.evaluation.rollout import Outcome, Rollout
from ur10rl.evaluation.runners import BACKENDS, EnvRunner
from ur10rl.kinematics.collision import CapsuleCollision

__all__ = ["EvaluationAborted", "Subject", "evaluate", "load_subject"]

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
    from ur10rl.paths import conf_dir
    from ur10rl.safety import SafetyConfig
    from ur10rl.safety.config import as_config

    if cfg.checkpoint is not None:
        from ur10rl.export import load_trained_policy

        trained = load_trained_policy(cfg.checkpoint)
        source = {
            "checkpoint": str(trained.checkpoint.resolve()),
            "frames": trained.frames,
            "iteration": trained.iteration,
        }
        return Subject(
            trained.deployed(True),
            trained.robot,
            trained.task_config(curriculum_radius=None),
            trained.safety,
            dict(trained.config.get("env", {})),
            source,
        )
    path = Path(cfg.policy)
    meta_path = path.with_name("policy.json")
    if not path.is_file():
        raise FileNotFoundError(f"no policy file at {path}")
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} is missing: ur10rl-export writes it beside policy.pt")
    meta = json.loads(meta_path.read_text())
    # the run's whole task (plane, target sampling, ...); a policy.json from before it was stored
    # has only the timing and the tolerance: the rest is the default task's (conf/task/reach3d.yaml)
    task = meta.get("task") or {
        "dt": meta["dt_s"],
        "horizon_s": meta["horizon_s"],
        "success_tolerance": meta["success_tolerance_m"],
    }
    base = OmegaConf.structured(TaskConfig)
    if "task" not in meta:
        base = OmegaConf.merge(base, OmegaConf.load(conf_dir() / "task" / "reach3d.yaml"))
    node = OmegaConf.merge(base, task, {"curriculum_radius": None})
    task_cfg = OmegaConf.to_object(node).validate()
    safety = as_config(meta["safety_filter"]["config"], SafetyConfig)
    module = torch.jit.load(str(path), map_location="cpu")
    source = {"policy": str(path.resolve()), **meta.get("source", {})}
    return Subject(module, meta["robot"]["name"], task_cfg, safety, {}, source)


def _controllers(
    cfg: EvalConfig, subject: Subject, kin64
) -> tuple[dict[str, Controller], ClassicalPlanner | None]:
    from ur10rl.safety import SafetyFilter

    device = torch.device(cfg.device)  # where the arms run (backend=kinematic), and so the controllers
    safety_filter = SafetyFilter.from_config(subject.safety, robot=subject.robot, dt=subject.task.dt)
    safety_filter = safety_filter.to(device)
    accel = cfg.speedj_acceleration(subject.robot)
    module = subject.module.to(device)
    module.set_acceleration(accel)  # what the arms are sent: the observation and the built-in filter
    if bool(module.with_filter):
        methods: dict[str, Controller] = {"policy": from_module(module)}
    else:  # a bare export: the evaluation supplies the run's filter
        methods = {"policy": guarded(module.policy_command, safety_filter, True, accel)}

    if "no_safety" in cfg.baselines:  # the policy's own command: its built-in filter is not run
        methods["no_safety"] = guarded(module.policy_command, safety_filter, False, accel)
    planner = None
    if "classical" in cfg.baselines:
        if cfg.classical.mode == ClassicalMode.time_optimal:
            from ur10rl.evaluation.trajectory import TimeOptimalPlanner

            speed = math.inf if cfg.classical.speed_limit is None else cfg.classical.speed_limit
            planner = TimeOptimalPlanner(kin64, safety_filter.thresholds, subject.task.dt, speed, accel,
                                         safety_filter.margins.clearance)  # fmt: skip
        else:
            planner = ClassicalPlanner(kin64, cfg.classical, subject.task.dt)
        command = planner if device.type == "cpu" else _on_cpu(planner)
        methods["classical"] = guarded(command, safety_filter, True, accel)
    return methods, planner


def _on_cpu(command):
    """A planner that computes on the CPU (float64 kinematics, ruckig), fed and answering on the
    device of its inputs."""

    def on_cpu(q, qd, target, previous):
        return command(q.cpu(), qd.cpu(), target.cpu(), previous.cpu()).to(q.device)

    return on_cpu


def _reachable_pairs(cfg: EvalConfig, subject: Subject, kin64, starts, targets):
    """The pairs whose target position some admissible configuration of the start's cell reaches
    (``cells.reachable``: within the limits, Algorithm 5 NORMAL or WARNING at rest, free of contact),
    and the report of the others (row, target, the start's cell, the nearest reachable point and its
    distance: ``safety.targets.check_targets``), which are not run: no safe controller reaches them.
    The paper's demo preset is run as it is (it reports its reachability itself).

    Raises:
        HeldOutError: no pair is reachable (nothing would be evaluated).
    """
    from ur10rl.evaluation.episodes import HeldOutError
    from ur10rl.safety import EmergencyThresholds
    from ur10rl.safety.targets import check_targets

    if cfg.preset is not None:
        return starts, targets, None
    th, clearance = (
        EmergencyThresholds.from_config(subject.safety.emergency),
        subject.safety.filter.braking.clearance,
    )
    near = check_targets(kin64, starts, targets, th, clearance)
    ok, cells = near.reach.ok, near.reach.cell
    rows = [
        {
            "row": i,
            "target": targets[i].tolist(),
            "start_cell": cells[i].tolist(),
            "nearest_reachable": near.point[i].tolist(),
            "distance_m": float(near.distance[i]),
        }
        for i in (~ok).nonzero().flatten().tolist()
    ]
    report = {
        "pairs": int(ok.numel()),
        "count": len(rows),
        "share": len(rows) / max(1, ok.numel()),
        "rows": rows,
    }
    if not bool(ok.any()):
        raise HeldOutError(
            f"none of the {ok.numel()} targets is reachable from its start's singularity-free cell "
            f"(first: row 0, target {targets[0].tolist()} m, start cell {cells[0].tolist()})"
        )
    return starts[ok], targets[ok], report


class EvaluationAborted(RuntimeError):
    """A robot backend could not finish; eval.json was written with what ran. ``doc`` is its content."""

    def __init__(self, message: str, doc: dict[str, Any]) -> None:
        super().__init__(message)
        self.doc = doc


def _pairs(cfg: EvalConfig, subject: Subject, kin64) -> tuple[torch.Tensor, torch.Tensor]:
    """Starts (M, 6) rad and targets (M, 3) m: the preset's, the files' or sampled (float64)."""
    if cfg.preset == Preset.paper_demo:
        from ur10rl.robot.demo import demo_episode

        start, target = demo_episode(subject.robot)
        return torch.tensor([start], dtype=torch.float64), torch.tensor([target], dtype=torch.float64)
    if cfg.eval.starts_file is not None:
        starts, targets = read_pairs(kin64, cfg.eval.starts_file, cfg.eval.targets_file)
        if cfg.episodes is not None:
            starts, targets = starts[: cfg.episodes], targets[: cfg.episodes]
        return starts, targets
    # the cell set is by configuration whatever share of the run's training targets was drawn by position
    task = dataclasses.replace(subject.task, workspace_targets=0.0)
    sampler = EnvRunner("kinematic", task, subject.robot, subject.safety, {}, cfg.seed)  # draws only
    env = sampler.make_env(cfg.episodes or SAMPLED_EPISODES)
    try:
        starts, targets = sample_pairs(env, cfg.episodes or SAMPLED_EPISODES)
        if cfg.eval.targets == TargetSet.workspace:
            generator = torch.Generator(device=env.device).manual_seed(cfg.seed)
            tcp = env.kin.position(starts.to(env.kin.dtype))
            targets = env.sampler.workspace_positions(tcp, generator).double().cpu()
        return starts, targets
    finally:
        env.close()


def _demo_report(subject: Subject, results: dict[str, tuple[Rollout, Any]]) -> dict[str, Any]:
    """``paper_demo`` for the policy's episode (the paper's run): reachability and final TCP error."""
    from ur10rl.robot.demo import paper_demo

    if "policy" not in results:
        return paper_demo(subject.robot)
    rollout, d = results["policy"]
    n = int(rollout.length[0])
    tcp = d.tcp[0, n]
    final = {
        "outcome": Outcome(int(rollout.outcome[0])).name.lower(),
        "final_tcp": tcp.tolist() if bool(torch.isfinite(tcp).all()) else None,
        "final_distance": float(d.distance[0, n]) if bool(torch.isfinite(d.distance[0, n])) else None,
    }
    return paper_demo(subject.robot, final)


def _demo_line(r: dict[str, Any]) -> str:
    target = ", ".join(f"{v:.3f}" for v in r["target"])
    paper = ", ".join(f"{v:.3f}" for v in r["paper_final_tcp"])
    line = (
        f"paper demo ({r['model']}): target [{target}] m is "
        f"{'reachable' if r['target_reachable'] else 'NOT reachable'} (IK {r['target_ik']}); "
    )
    if r.get("final_distance") is not None:
        line += f"policy: {r['outcome']}, final TCP error {r['final_distance']:.3f} m; "
    reach = "within" if r["paper_final_tcp_reachable"] else "out of"
    return line + (
        f"the paper's run ended {r['paper_final_distance']:.3f} m away, at [{paper}], {reach} "
        f"reach of a {r['model']}"
    )


def evaluate(cfg: EvalConfig, out: str | Path, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run every method on the same held-out pairs; write eval.json, npz datasets and plots into ``out``.
    ``extra``: more top-level keys for eval.json (``make train`` adds its curriculum's stage changes).

    Returns:
        The eval.json document (``methods`` maps a method to its summary; ``table`` is the printed text).

    Raises:
        FileNotFoundError, ValueError (``HeldOutError`` included), ``ur10rl.robot.RobotError`` (a
        controller that refuses or does not answer): before anything is written.
        EvaluationAborted: a robot backend lost its robot mid-run, after eval.json was written.
    """
    from ur10rl.kinematics import load_kinematics

    cfg.validate()
    subject = load_subject(cfg)
    kin64 = load_kinematics(subject.robot, dtype=torch.float64)
    starts, targets = _pairs(cfg, subject, kin64)
    starts, targets, unreachable = _reachable_pairs(cfg, subject, kin64, starts, targets)
    methods, planner = _controllers(cfg, subject, kin64)
    out = Path(out)
    runner = BACKENDS[str(cfg.backend)].from_eval(cfg, subject, out)  # a robot connects (and is checked) here
    try:
        out.mkdir(parents=True, exist_ok=True)
        runs = _run_methods(cfg, subject, runner, methods, planner, kin64, (starts, targets), out)
    finally:
        runner.close()
    if cfg.plots:
        from ur10rl.safety.emergency import EmergencyThresholds

        thresholds = EmergencyThresholds.from_config(subject.safety.emergency)
        for path in plot_methods(out, runs.results, cfg.plot_episodes, thresholds):
            runs.files[path.stem] = path.name
    doc = _document(cfg, subject, runner, methods, runs, int(starts.shape[0]))
    if unreachable is not None:
        doc["held_out"]["unreachable_from_start_cell"] = unreachable
        if unreachable["count"]:
            doc["table"] += (
                f"\nnote: {unreachable['count']} of {unreachable['pairs']} pairs not run: the target is "
                "unreachable from the start's cell (eval.json: held_out.unreachable_from_start_cell)"
            )
    doc |= extra or {}
    (out / "eval.json").write_text(json.dumps(doc, indent=2) + "\n")
    if runs.aborted is not None:
        raise EvaluationAborted(f"evaluation aborted: {runs.aborted['reason']}", doc)
    return doc


@dataclass
class _Runs:
    """What the methods did: (rollout, derived) and the summary per method, the files written, a robot
    backend's per-episode details, and where a robot backend aborted (None: every method ran)."""

    results: dict[str, tuple[Rollout, Any]]
    summaries: dict[str, dict[str, Any]]
    files: dict[str, str]
    details: dict[str, Any]
    aborted: dict[str, Any] | None


def _run_methods(cfg, subject, runner, methods, planner, kin64, pairs, out: Path) -> _Runs:
    """Each method on the pairs in turn, judged from the states the arm went through."""
    from ur10rl.safety import FuzzySafety

    fuzzy = FuzzySafety.from_config(subject.safety.fuzzy, dtype=torch.float64)
    capsules = CapsuleCollision(kin64.model).to(torch.float64)
    runs = _Runs({}, {}, {}, {}, None)
    for name, controller in methods.items():
        try:
            rollout = runner.run(controller, *pairs, name=name)
        except EpisodesAborted as err:
            rollout = err.rollout
            runs.aborted = {
                "method": name,
                "episode": err.episode,
                "reason": str(err),
                "methods_not_run": list(methods)[list(methods).index(name) + 1 :],
            }
        if name == "classical" and planner is not None and planner.planned is not None:
            unplanned = ~planner.planned_for(rollout.targets) & (rollout.outcome == int(Outcome.TIMEOUT))
            rollout.outcome = torch.where(unplanned, int(Outcome.NO_PLAN), rollout.outcome)
        derived = derive(rollout, kin64, fuzzy, capsules)
        rollout.outcome = judge_executed(
            rollout, derived, contacts=not getattr(runner, "checks_contacts", True)
        )
        runs.results[name], runs.summaries[name] = (rollout, derived), summarize(rollout, derived)
        if rollout.details is not None:
            runs.details[name] = rollout.details
        if cfg.trajectories:
            path = save_trajectories(out / f"trajectories_{name}.npz", rollout, derived)
            runs.files[f"trajectories_{name}"] = path.name
        if runs.aborted is not None:
            break
    return runs


def _notes(cfg: EvalConfig, runner, methods) -> list[str]:
    if cfg.backend != Backend.ursim:
        return []
    notes = []
    if runner.monitor_cfg is not None and "no_safety" in methods:
        notes.append(
            "the safety monitor (Algorithm 4) watches every method, no_safety included: that "
            "ablation removes the filter in front of the policy, not the monitor"
        )
    notes.append(
        "TCP, distances and success come from the robot's actual_TCP_pose; the moveJ to each "
        "start is outside the episode"
    )
    return notes


def _document(
    cfg: EvalConfig, subject: Subject, runner, methods, runs: _Runs, episodes: int
) -> dict[str, Any]:
    """The eval.json document."""
    notes = _notes(cfg, runner, methods)
    table = format_table(runs.summaries)
    doc: dict[str, Any] = {
        "status": "complete" if runs.aborted is None else "aborted",
        "source": subject.source,
        "robot": subject.robot,
        "backend": str(cfg.backend),
        "episodes": episodes,
        "held_out": {
            "preset": None if cfg.preset is None else str(cfg.preset),
            "starts_file": cfg.eval.starts_file,
            "targets_file": cfg.eval.targets_file,
            "seed": None if cfg.eval.starts_file or cfg.preset else cfg.seed,
            "targets": None if cfg.eval.starts_file or cfg.preset else str(cfg.eval.targets),
        },
        "dt_s": subject.task.dt,
        "horizon_s": subject.task.horizon_s,
        "success_tolerance_m": subject.task.success_tolerance,
        "methods": runs.summaries,
        "files": runs.files,
        "config": json.loads(json.dumps(dataclasses.asdict(cfg), default=str)),
        "table": table,
    }
    if cfg.backend == Backend.ursim:
        doc["robot_backend"] = runner.describe()
        if runner.monitor_cfg is not None and runner.monitor_cfg.events is not None:
            runs.files["monitor_events"] = runner.monitor_cfg.events
        doc["episode_results"] = runs.details
    if notes:
        doc["notes"] = notes
    if runs.aborted is not None:
        doc["aborted"] = runs.aborted
    if cfg.preset == Preset.paper_demo:
        doc["paper_demo"] = _demo_report(subject, runs.results)
        doc["table"] = table = table + "\n" + _demo_line(doc["paper_demo"])
    if notes:
        doc["table"] = table + "".join(f"\nnote: {n}" for n in notes)
    return doc
