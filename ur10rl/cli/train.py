"""``ur10rl-train``: PPO on the reach task, optionally with curriculum stages (what ``make train`` runs).

    ur10rl-train                                   # conf/train.yaml (targets anywhere from the start)
    ur10rl-train curriculum=paper                  # the paper's four stages (Algorithm 3)
    ur10rl-train experiment=smoke                  # a small end-to-end run
    ur10rl-train env=pybullet algo.lr=3e-4 logger=wandb seed=3
    ur10rl-train -m seed=0,1,2                     # one self-contained directory per run
    ur10rl-train resume=outputs/train/<run>        # continue from its checkpoint

Every run directory holds the resolved config, metrics, checkpoint.pt, training.png, eval.json and
the exported policy (policy.pt, policy.pt2, policy.onnx, policy.json); the last lines printed are the
held-out success rates, one per target set (``eval_targets``).
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from ur10rl.paths import conf_dir
from ur10rl.rl.config import TrainConfig, register_schemas
from ur10rl.rl.distributed import CollectorLost

log = logging.getLogger("ur10rl.train")
register_schemas()


def _config(cfg: DictConfig) -> TrainConfig:
    from ur10rl.export import FORMATS

    out = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig), cfg)).validate()
    unknown = sorted(set(out.export_formats) - set(FORMATS))
    if unknown:
        raise ValueError(f"export_formats: unknown {unknown}; choose from {list(FORMATS)}")
    return out


def _logger(cfg: TrainConfig, out: Path, ids: dict[str, str] | None = None):
    """TorchRL's logger for ``cfg.logger``; every one writes into the run directory by default. ``ids``:
    the tracking run ids a checkpoint recorded (``tracking_ids``): a resumed run continues the same
    wandb / MLflow run instead of starting another."""
    from torchrl.record import loggers

    name, ids = cfg.logger.name, ids or {}
    if name == "wandb":
        import uuid

        run_id = ids.get("wandb") or uuid.uuid4().hex[:12]
        return loggers.WandbLogger(exp_name=out.name, offline=not cfg.logger.online, save_dir=str(out),
                                   project=cfg.logger.project, id=run_id)  # fmt: skip
    if name == "tensorboard":
        return loggers.TensorboardLogger(exp_name="tensorboard", log_dir=str(out))
    if name == "mlflow":
        uri = cfg.logger.tracking_uri
        if uri is None:  # MLflow keeps its local file store only on request
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
            uri = (out / "mlruns").resolve().as_uri()
        return _mlflow_logger(cfg.logger.project, uri, ids.get("mlflow"))
    return loggers.CSVLogger(exp_name="metrics", log_dir=str(out))


def _mlflow_logger(experiment: str, uri: str, run_id: str | None):
    """TorchRL's ``MLFlowLogger``, continuing MLflow run ``run_id`` when given (TorchRL's always starts
    a new one) and ending its run on ``close()`` (TorchRL's leaves it active)."""
    from torchrl.record.loggers import MLFlowLogger

    class _Resumable(MLFlowLogger):
        def _create_experiment(self):
            import mlflow

            if run_id is None:
                return super()._create_experiment()
            run = mlflow.start_run(run_id=run_id)
            self.id = run.info.experiment_id
            return run

        def shutdown(self, timeout: float | None = None) -> None:
            import mlflow

            ended = self._service_shutdown
            super().shutdown(timeout)
            active = mlflow.active_run()
            if not ended and active is not None and active.info.run_id == self.experiment.info.run_id:
                mlflow.end_run()

    return _Resumable(exp_name=experiment, tracking_uri=uri)


def tracking_ids(tracker) -> dict[str, str]:
    """The ids that let a resumed run continue the same tracking run (wandb, MLflow), else {}."""
    from torchrl.record.loggers import MLFlowLogger, WandbLogger

    if isinstance(tracker, WandbLogger):
        return {"wandb": str(tracker.experiment.id)}
    if isinstance(tracker, MLFlowLogger):
        return {"mlflow": str(tracker.experiment.info.run_id)}
    return {}


def hparams(resolved: dict) -> dict[str, Any]:
    """The resolved config as flat ``a.b.c`` keys with plain values (what every tracker's hparams take:
    lists and None as text)."""
    out: dict[str, Any] = {}
    for key, value in resolved.items():
        if isinstance(value, dict):
            out.update({f"{key}.{k}": v for k, v in hparams(value).items()})
        else:
            out[key] = value if isinstance(value, bool | int | float | str) else str(value)
    return out


def _setup(cfg: TrainConfig):
    """(env, trainer, rows, ids): the training env, the PPO trainer with its curriculum, the log rows so
    far and the tracking run ids (restored with the trainer, the RNGs and the env's sampler from
    ``cfg.resume``)."""
    from ur10rl.envs import make_env_from_config
    from ur10rl.rl.checkpoint import load_checkpoint, set_rng_state
    from ur10rl.rl.curriculum import Curriculum
    from ur10rl.rl.ppo import PPOTrainer

    torch.manual_seed(cfg.seed)
    robot = str(cfg.robot.get("name", "ur10"))
    if cfg.collector.backend == "ray":
        from ur10rl.rl.distributed import RayEnvs

        env = RayEnvs(cfg.collector, cfg.env, cfg.task, robot, cfg.safety)
    else:
        env = make_env_from_config(cfg.env, cfg.task, robot, cfg.safety)
    settle = cfg.task.horizon_steps * env.batch_size.numel()  # one horizon of every env (curriculum.py)
    trainer = PPOTrainer(env, cfg.algo, Curriculum(cfg.curriculum, settle), device=cfg.env.device)
    rows: list[dict[str, float]] = []
    ids: dict[str, str] = {}
    if cfg.resume is not None:
        state = load_checkpoint(cfg.resume)
        trainer.load_state_dict(state["trainer"])
        set_rng_state(state["rng"])
        if state.get("env_rng") is not None and hasattr(env, "_rng"):
            try:
                env._rng.set_state(state["env_rng"])
            except RuntimeError:  # the run was on another device: its generator's state does not fit
                log.warning("the env's sampler starts afresh: the checkpoint's generator is another device's")
        rows, ids = state["rows"], dict(state.get("tracking") or {})
        log.info("resumed from %s at %d frames", cfg.resume, trainer.frames)
    return env, trainer, rows, ids


def train(cfg: TrainConfig, out: Path, on_iteration: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """The whole job: envs, PPO iterations with checkpoints, plots, held-out evaluation, export. The
    tracker gets the resolved config as hparams (a new run), one dict of metrics per iteration and the
    held-out figures, and is closed on every way out. ``on_iteration(stats)`` is called after each
    iteration (``ur10rl-tune``'s pruning report); an exception it raises ends the run after the
    checkpoint is written, and propagates."""
    from ur10rl.rl.checkpoint import rng_state, save_checkpoint
    from ur10rl.rl.report import plot_training

    env, trainer, rows, ids = _setup(cfg)
    tracker = _logger(cfg, out, ids)
    resolved = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    ckpt = out / "checkpoint.pt"

    def checkpoint() -> None:
        env_rng = env._rng.get_state() if hasattr(env, "_rng") else None  # ParallelEnv workers keep their own
        state = {"trainer": trainer.state_dict(), "rng": rng_state(), "env_rng": env_rng, "rows": rows}
        save_checkpoint(ckpt, state | {"config": resolved, "tracking": tracking_ids(tracker)})

    try:
        if cfg.resume is None:
            tracker.log_hparams(hparams(resolved))
        try:
            signum = _iterate(cfg, trainer, rows, tracker, checkpoint, on_iteration)
        finally:
            env.close()  # the workers or remote collectors, on every way out of the iterations
        if signum is not None:
            log.warning("stopped by signal %d; checkpoint at %s", signum, ckpt)
            sys.exit(128 + signum)
        plot_training(rows, [e["step"] for e in trainer.curriculum.events], out)
        held_out = _held_out(cfg, out, trainer.curriculum.events)
        figures = {k: held_out[k] for k in ("success_rate", "emergency_stops", "capsule_contact_episodes")}
        for name, fig in held_out["target_sets"].items():
            figures |= {f"{name}/success_rate": fig["success_rate"], f"{name}/stops": fig["stops"]}
            figures[f"{name}/unreachable_share"] = fig["unreachable_from_start_cell"] / max(1, fig["pairs"])
        tracker.log_metrics({f"held_out/{k}": v for k, v in figures.items()}, step=trainer.frames)
        if cfg.export_formats:  # every run directory holds a deployable policy
            _export(cfg, ckpt, out)
        return held_out
    finally:
        tracker.close()  # flushes and ends the tracking run (an error, a signal, the end)


def _iterate(cfg: TrainConfig, trainer, rows: list, tracker, checkpoint, on_iteration=None) -> int | None:
    """PPO iterations until ``total_frames``, the time budget or SIGINT/SIGTERM (returned, else None),
    a checkpoint every ``checkpoint_every`` iterations and on the way out."""
    from tqdm import tqdm

    stop = {"signal": None}

    def _on_signal(signum, _frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    started = time.perf_counter()
    bar = tqdm(
        total=cfg.total_frames, initial=trainer.frames, unit="frame", unit_scale=True, dynamic_ncols=True
    )
    try:
        while trainer.frames < cfg.total_frames and stop["signal"] is None:
            if cfg.time_budget_s is not None and time.perf_counter() - started > cfg.time_budget_s:
                break
            stats = trainer.iteration_step()
            rows.append(stats)
            tracker.log_metrics(stats, step=int(stats["frames"]))
            bar.update(int(stats["frames"]) - bar.n)
            bar.set_postfix(success=f"{stats.get('success_rate', 0):.2f}", stage=int(stats["stage"]),
                            fps=f"{stats['fps']:.0f}")  # fmt: skip
            if trainer.iteration % cfg.checkpoint_every == 0:
                checkpoint()
            if on_iteration is not None:
                on_iteration(stats)
    finally:
        bar.close()
        checkpoint()
        for s, handler in old.items():
            signal.signal(s, handler)
    return stop["signal"]


def _export(cfg: TrainConfig, ckpt: Path, out: Path) -> None:
    from ur10rl.export import export_run, onnx_available

    formats = tuple(f for f in cfg.export_formats if f != "onnx" or onnx_available())
    paths = export_run(ckpt, out, formats=formats)
    log.info("exported %s", ", ".join(str(p.name) for p in paths.values()))


def _held_out(cfg: TrainConfig, out: Path, curriculum: list[dict]) -> dict[str, Any]:
    """``ur10rl-eval checkpoint=<run>``'s evaluation of the checkpoint just written (one evaluator):
    ``eval_episodes`` pairs from the whole workspace on ``eval_seed`` (no training seed uses it) per
    target set of ``eval_targets``, the kinematic simulator, the arms following speedJ at the robot's
    own acceleration (motion.acceleration, what a deployment sends) with the latency drawn per episode,
    the policy's filter inside, every outcome judged from the executed states; on the training env's
    device (the pairs are drawn on the CPU, the same on every device). The first set writes
    eval.json (ur10rl-eval's document, the curriculum's stage changes and the other sets' figures),
    each other set ``held_out_<set>/eval.json``; returns the first set's policy summary, with
    ``target_sets`` (each set's figures)."""
    from ur10rl.evaluation import EvalConfig, evaluate
    from ur10rl.evaluation.config import HeldOutConfig

    def run(targets, where: Path, extra: dict | None = None) -> dict:
        job = EvalConfig(
            checkpoint=str(out / "checkpoint.pt"), episodes=cfg.eval_episodes, seed=cfg.eval_seed,
            eval=HeldOutConfig(targets=targets), baselines=[], plots=False, trajectories=False,
            device=cfg.env.device,
        )  # fmt: skip
        doc = evaluate(job, where, extra=extra)
        log.info("held-out evaluation, %s targets (ur10rl-eval checkpoint=%s eval.targets=%s):\n%s",
                 targets, out, targets, doc["table"])  # fmt: skip
        return doc

    sets = {}
    first, *others = cfg.eval_targets
    for targets in others:
        sets[str(targets)] = _set_figures(run(targets, out / f"held_out_{targets}"))
    doc = run(first, out, {"curriculum": curriculum, "other_target_sets": sets})
    sets = {str(first): _set_figures(doc), **sets}
    return doc["methods"]["policy"] | {"target_sets": sets}


def _set_figures(doc: dict) -> dict[str, Any]:
    """One held-out set's headline: pairs drawn, those not run (unreachable from the start's cell),
    the policy's success rate on the rest and its stops."""
    policy, flagged = doc["methods"]["policy"], doc["held_out"].get("unreachable_from_start_cell") or {}
    ends = policy["outcomes"]
    return {
        "pairs": flagged.get("pairs", policy["episodes"]),
        "unreachable_from_start_cell": flagged.get("count", 0),
        "episodes": policy["episodes"],
        "success_rate": policy["success_rate"],
        "stops": ends["emergency_stop"] + ends["protective_stop"] + ends["collision"],
    }


@hydra.main(config_path=str(conf_dir()), config_name="train", version_base="1.3")
def main(raw: DictConfig) -> None:
    out = Path(HydraConfig.get().runtime.output_dir)
    try:
        cfg = _config(raw)
    except Exception as err:  # a bad value: one line, nonzero exit, nothing left behind
        shutil.rmtree(out, ignore_errors=True)
        print(f"ur10rl-train: invalid config: {err}", file=sys.stderr)
        sys.exit(2)
    if cfg.resume is not None:
        from ur10rl.rl.checkpoint import find_checkpoint

        out = find_checkpoint(cfg.resume).parent
    try:
        result = train(cfg, out)
    except CollectorLost as err:  # the last checkpoint is intact: say how to go on
        print(f"ur10rl-train: {err}; the checkpoint {out / 'checkpoint.pt'} is intact, resume with "
              f"resume={out}", file=sys.stderr)  # fmt: skip
        sys.exit(1)
    print(f"run dir {out}")
    for name, fig in result["target_sets"].items():
        skipped = fig["unreachable_from_start_cell"]
        print(f"held-out success rate ({name} targets): {fig['success_rate']:.3f} over {fig['episodes']} "
              f"episodes ({fig['stops']} stops)" + (f"; {skipped} of {fig['pairs']} pairs unreachable from "
              "the start's cell, not run" if skipped else ""))  # fmt: skip


if __name__ == "__main__":
    main()
