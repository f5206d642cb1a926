"""ur10rl-tune: hyperparameter search with Optuna over ``ur10rl-train`` runs, pruned on the curriculum.

    ur10rl-tune --trials 20 [--space conf/tune/ppo.yaml] [--out DIR] [--storage URL] -- <train overrides>

Optuna is called directly (as RL Baselines3 Zoo does): Hydra's Optuna sweeper plugin pins optuna < 3,
which our pins do not admit. Each trial composes the train config (``conf/train.yaml``, the overrides
after ``--``, then the trial's values for the keys of the search space), trains in-process into
``DIR/trial_<n>/`` (a whole run directory: checkpoint, metrics, eval.json, policy) and returns the
held-out success rate on the first ``eval_targets`` set. Every iteration it reports ``stage +
success_rate`` (a curriculum stage passed counts one: the curve the median pruner compares trials
on), and a pruned trial stops at once, its last checkpoint written. The study is kept in
``DIR/study.db`` (SQLite) or ``--storage``: run the same command again to add trials, or start
several workers on one storage to search in parallel (one per machine of a cluster).
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import sys
from pathlib import Path
from typing import Any

import yaml

from ur10rl.paths import conf_dir

log = logging.getLogger("ur10rl.tune")

__all__ = ["main", "objective", "suggest"]

_TYPES = ("float", "int", "categorical")


def load_space(path: Path) -> dict[str, dict[str, Any]]:
    """The search space (``conf/tune/ppo.yaml``'s format), checked: every entry names a known type
    with its bounds or choices."""
    space = yaml.safe_load(path.read_text()) or {}
    bad = []
    for key, spec in space.items():
        kind = spec.get("type") if isinstance(spec, dict) else None
        if kind not in _TYPES:
            bad.append(f"{key}: type must be one of {_TYPES}, got {kind!r}")
        elif kind == "categorical" and not spec.get("choices"):
            bad.append(f"{key}: categorical needs choices")
        elif kind != "categorical" and not ("low" in spec and "high" in spec and spec["low"] < spec["high"]):
            bad.append(f"{key}: needs low < high, got {spec}")
    if bad or not space:
        raise ValueError(f"search space {path}: " + ("; ".join(bad) if bad else "empty"))
    return space


def suggest(trial, space: dict[str, dict[str, Any]]) -> list[str]:
    """Hydra overrides ``key=value`` for the trial's draw from ``space``."""
    out = []
    for key, spec in space.items():
        kind = spec["type"]
        if kind == "float":
            value = trial.suggest_float(key, spec["low"], spec["high"], log=bool(spec.get("log")))
        elif kind == "int":
            value = trial.suggest_int(key, spec["low"], spec["high"], log=bool(spec.get("log")))
        else:
            value = trial.suggest_categorical(key, spec["choices"])
        out.append(f"{key}={value}")
    return out


def objective(trial, space: dict, overrides: list[str], out: Path) -> float:
    """One trial: compose, train with a pruning report per iteration, return the held-out success."""
    import optuna
    from hydra import compose, initialize_config_dir

    from ur10rl.cli.train import _config, train

    drawn = suggest(trial, space)
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = _config(compose("train", overrides=[*overrides, *drawn]))
    run = out / f"trial_{trial.number}"
    run.mkdir(parents=True, exist_ok=True)
    (run / "overrides.json").write_text(json.dumps([*overrides, *drawn], indent=2) + "\n")

    done = [0]

    def report(stats: dict[str, float]) -> None:
        done[0] += 1
        step = done[0]  # iterations of this trial
        trial.report(float(stats["stage"]) + float(stats.get("success_rate", 0.0)), step)
        if trial.should_prune():
            raise optuna.TrialPruned(f"pruned at iteration {step} (stage {int(stats['stage'])})")

    result = train(cfg, run, on_iteration=report)
    trial.set_user_attr("run_dir", str(run))
    trial.set_user_attr("target_sets", result["target_sets"])
    return float(result["success_rate"])


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    argv = list(sys.argv[1:] if argv is None else argv)
    overrides: list[str] = []
    if "--" in argv:
        at = argv.index("--")
        argv, overrides = argv[:at], argv[at + 1 :]
    p = argparse.ArgumentParser(prog="ur10rl-tune", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=20, help="trials this worker runs")
    p.add_argument("--space", type=Path, default=None, help="search space YAML (conf/tune/ppo.yaml)")
    p.add_argument("--out", type=Path, default=None, help="study folder (outputs/tune/<time>)")
    p.add_argument("--storage", default=None, help="Optuna storage URL (sqlite:///DIR/study.db)")
    p.add_argument("--study", default="ur10rl", help="study name in the storage")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (TPE)")
    p.add_argument("--pruner", choices=("median", "none"), default="median")
    p.add_argument("--startup-trials", type=int, default=4, help="trials the median pruner never prunes")
    p.add_argument(
        "--warmup-iterations", type=int, default=10, help="iterations before a trial can be pruned"
    )
    args = p.parse_args(argv)
    if args.trials < 1:
        p.error("--trials must be >= 1")
    return args, overrides


def main(argv: list[str] | None = None) -> None:
    import optuna

    args, overrides = parse_args(argv)
    try:
        space = load_space(args.space or conf_dir() / "tune" / "ppo.yaml")
    except (OSError, ValueError) as err:
        print(f"ur10rl-tune: {err}", file=sys.stderr)
        sys.exit(2)
    out = args.out or Path("outputs/tune") / datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"sqlite:///{(out / 'study.db').resolve()}"
    pruner = (
        optuna.pruners.MedianPruner(args.startup_trials, args.warmup_iterations)
        if args.pruner == "median"
        else optuna.pruners.NopPruner()
    )
    study = optuna.create_study(
        study_name=args.study, storage=storage, load_if_exists=True, direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=args.seed), pruner=pruner,
    )  # fmt: skip
    study.optimize(lambda t: objective(t, space, overrides, out), n_trials=args.trials)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    summary = {
        "storage": storage,
        "trials": len(study.trials),
        "complete": len(done),
        "pruned": sum(t.state == optuna.trial.TrialState.PRUNED for t in study.trials),
        "best": None
        if not done
        else {
            "value": study.best_value,
            "params": study.best_params,
            "run_dir": study.best_trial.user_attrs.get("run_dir"),
        },
    }
    (out / "study.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
