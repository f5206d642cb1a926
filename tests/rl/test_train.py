"""ur10rl-train: config composition, bad configs, an end-to-end smoke run, resume, the divergence guard."""

from __future__ import annotations

import json
import sys

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict

from ur10rl.paths import conf_dir
from ur10rl.rl.config import register_schemas

register_schemas()
GROUPS = {
    "robot": ["ur10", "ur10e"],
    "env": ["kinematic", "pybullet"],
    "task": ["reach3d", "paper_xz"],
    "safety": ["default"],
    "curriculum": ["paper", "none"],
    "logger": ["csv", "tensorboard", "wandb", "mlflow"],
    "experiment": ["smoke", "long"],
}
TINY = ["experiment=smoke", "env.num_envs=64", "algo.frames_per_batch=2048", "total_frames=6144",
        "eval_episodes=16", "checkpoint_every=1"]  # fmt: skip


def composed(overrides: list[str]):
    from ur10rl.cli.train import _config

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return _config(compose("train", overrides=overrides))


@pytest.mark.parametrize(("group", "option"), [(g, o) for g, opts in GROUPS.items() for o in opts])
def test_every_config_option_composes_and_validates(group, option):
    cfg = composed([f"{group}={option}"])
    assert cfg.robot["name"] in ("ur10", "ur10e") and cfg.env.name in ("kinematic", "pybullet")


@pytest.mark.parametrize(
    ("bad", "named"),
    [("algo.lrr=1e-3", "lrr"), ("algo.minibatches=7", "minibatches"), ("algo.lr=fast", "lr"),
     ("export_formats=[zip]", "export_formats"), ("safety.emergency.mu_stop=-1", "mu_stop"),
     ("collector=ray collector.workers=3", "collector.workers"), ("env.device=tpu", "env.device"),
     ("env.device=cuda:9", "env.device"), ("env=pybullet env.device=cuda", "env.device")],
)  # fmt: skip
def test_a_bad_override_fails_in_one_line_and_writes_nothing(tmp_path, monkeypatch, capsys, bad, named):
    # the CLI's main in this process (a subprocess per case would import torch five times)
    from ur10rl.cli.train import main

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["ur10rl-train", *bad.split(), f"hydra.run.dir={tmp_path}/run"])
    with pytest.raises(SystemExit) as exit_:
        main()
    err = capsys.readouterr().err
    assert exit_.value.code not in (0, None)
    assert named in err, err
    assert not (tmp_path / "run").exists()


def test_smoke_run_end_to_end_and_resume(tmp_path):
    from ur10rl.cli.train import train
    from ur10rl.rl.checkpoint import load_checkpoint

    run = tmp_path / "run"
    run.mkdir()
    result = train(composed(TINY), run)
    for name in ("checkpoint.pt", "eval.json", "training.png", "policy.pt", "policy.pt2", "policy.json"):
        assert (run / name).is_file(), name
    assert (run / "metrics" / "scalars" / "success_rate.csv").is_file()
    assert (run / "metrics" / "scalars" / "held_out" / "success_rate.csv").is_file()
    doc = json.loads((run / "eval.json").read_text())  # ur10rl-eval's document and the curriculum
    assert doc["methods"]["policy"]["episodes"] == 16 and isinstance(doc["curriculum"], list)
    other = json.loads((run / "held_out_workspace" / "eval.json").read_text())["held_out"]
    assert other["targets"] == "workspace" and doc["other_target_sets"]["workspace"]["pairs"] == 16
    assert set(result["target_sets"]) == {"cell", "workspace"}
    assert (run / "metrics" / "scalars" / "held_out" / "workspace" / "success_rate.csv").is_file()
    hp = (run / "metrics" / "texts" / "hparams0.txt").read_text()  # the resolved config, once
    assert "algo.frames_per_batch: 2048" in hp and "task.weights.stop: -50.0" in hp
    assert 0.0 <= result["success_rate"] <= 1.0 and result["episodes"] == 16
    state = load_checkpoint(run)
    assert state["trainer"]["frames"] == 6144 and state["trainer"]["iteration"] == 3
    # resume: counters and curriculum continue from the checkpoint
    resumed = train(composed([*TINY, "total_frames=10240", f"resume={run}", "eval_targets=[cell]",
                              "export_formats=[pt]"]), run)  # fmt: skip
    state2 = load_checkpoint(run)
    assert not (run / "metrics" / "texts" / "hparams1.txt").exists()  # a resumed run logs no new hparams
    assert state2["trainer"]["frames"] == 10240 and state2["trainer"]["iteration"] == 5
    assert state2["trainer"]["curriculum"]["stage"] >= state["trainer"]["curriculum"]["stage"]
    assert len(state2["rows"]) == 5 and 0.0 <= resumed["success_rate"] <= 1.0


def test_updates_fit_the_critic_to_a_fixed_batch():
    from ur10rl.envs import make_env
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    torch.manual_seed(0)
    env = make_env("kinematic", num_envs=128, seed=0)
    trainer = PPOTrainer(
        env,
        PPOConfig(frames_per_batch=4096, epochs=2, minibatches=2),
        Curriculum(CurriculumConfig()),
    )
    fixed = trainer.collect()
    with torch.no_grad():
        trainer.gae(fixed)
        target = fixed["value_target"].clone()

        def critic_error() -> float:
            return float((trainer.critic(fixed.clone())["state_value"] - target).square().mean())

        before = critic_error()
    for _ in range(6):  # PPO updates on the same data: the critic must fit its value targets
        trainer.update(fixed.exclude("advantage", "value_target", "state_value", ("next", "state_value")))
    with torch.no_grad():
        after = critic_error()
    assert after < 0.9 * before, (before, after)


def test_gae_in_two_plain_critic_calls_gives_the_vmapped_advantages():
    # the trainer's GAE calls the critic on the batch and its next states without functorch's vmap
    # (faster on the CPU); TorchRL's default, vmapped over the two, must give the same targets
    from torchrl.objectives.value import GAE

    from ur10rl.envs import make_env
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    torch.manual_seed(0)
    env = make_env("kinematic", num_envs=64, seed=0)
    trainer = PPOTrainer(env, PPOConfig(frames_per_batch=1024), Curriculum(CurriculumConfig()))
    batch = trainer.collect()
    cfg = trainer.cfg
    vmapped = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=trainer.critic, average_gae=False)
    # episode ends inside the batch (an untrained arm seldom ends one in 16 steps): truncated rows
    # bootstrap from their next state, terminated ones do not
    for key, step in (("truncated", 5), ("terminated", 9)):
        batch["next", key][::2, step] = True
        batch["next", "done"][::2, step] = True
    with torch.no_grad():
        ours, theirs = trainer.gae(batch.clone()), vmapped(batch.clone())
    for key in ("advantage", "value_target", "state_value", ("next", "state_value")):
        torch.testing.assert_close(ours[key], theirs[key], rtol=1e-6, atol=1e-6)


def test_divergence_guard_skips_a_non_finite_update_and_restores_the_weights():
    from ur10rl.envs import make_env
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    env = make_env("kinematic", num_envs=32, seed=0)
    trainer = PPOTrainer(
        env,
        PPOConfig(frames_per_batch=512, epochs=1, minibatches=1),
        Curriculum(CurriculumConfig()),
    )
    batch = trainer.collect()
    batch["next", "reward"][0, 0] = float("nan")
    before = {k: v.clone() for k, v in trainer.loss.state_dict().items()}
    stats = trainer.update(batch)
    assert stats.get("diverged") == 1.0 and trainer.skipped_updates == 1
    after = trainer.loss.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)


@pytest.fixture
def offline_wandb(monkeypatch):
    """The wandb logger's config, offline, with no account."""
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    return composed(["logger=wandb"])


def test_wandb_offline_writes_its_run_files(tmp_path, offline_wandb):
    from ur10rl.cli.train import _logger

    tracker = _logger(offline_wandb, tmp_path)
    tracker.log_scalar("success_rate", 0.5, step=1)
    tracker.experiment.finish()
    assert list(tmp_path.rglob("*.wandb")), list(tmp_path.rglob("*"))


@pytest.mark.parametrize(
    ("logger", "pattern"), [("tensorboard", "events.out.tfevents.*"), ("mlflow", "success_rate")]
)
def test_tensorboard_and_mlflow_write_into_the_run_directory(tmp_path, monkeypatch, logger, pattern):
    from ur10rl.cli.train import _logger

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    tracker = _logger(composed([f"logger={logger}"]), tmp_path)
    tracker.log_scalar("success_rate", 0.5, step=1)
    tracker.log_scalar("success_rate", 0.75, step=2)
    if logger == "mlflow":
        import mlflow

        mlflow.end_run()
    else:
        tracker.experiment.flush()
    files = [p for p in tmp_path.rglob(pattern) if p.is_file()]
    assert files, sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    if logger == "mlflow":  # the metric file holds both values
        values = [line.split()[1] for line in files[0].read_text().splitlines()]
        assert values == ["0.5", "0.75"]


def test_hparams_are_the_resolved_config_flat():
    from omegaconf import OmegaConf

    from ur10rl.cli.train import hparams

    cfg = composed([])
    flat = hparams(OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True))
    assert flat["algo.lr"] == cfg.algo.lr and flat["seed"] == cfg.seed
    assert flat["task.weights.stop"] == cfg.task.weights["stop"]
    assert flat["export_formats"] == str(cfg.export_formats)  # lists as text
    assert all(isinstance(v, bool | int | float | str) for v in flat.values())


def test_a_resumed_run_continues_the_same_mlflow_run(tmp_path, monkeypatch):
    from ur10rl.cli.train import _logger, hparams, tracking_ids

    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    cfg = composed(["logger=mlflow"])
    first = _logger(cfg, tmp_path)
    first.log_hparams(hparams({"algo": {"lr": 5e-4}, "seed": 0}))
    first.log_metrics({"success_rate": 0.5, "stage": 1}, step=1)
    ids = tracking_ids(first)
    first.close()
    again = _logger(cfg, tmp_path, ids)  # what train() builds from a checkpoint's "tracking"
    again.log_metrics({"success_rate": 0.75}, step=2)
    assert tracking_ids(again) == ids
    again.close()
    runs = [p.parent.parent for p in tmp_path.rglob("metrics/success_rate")]
    assert len(runs) == 1, runs  # one run, not one per start
    values = [line.split()[1] for line in (runs[0] / "metrics" / "success_rate").read_text().splitlines()]
    assert values == ["0.5", "0.75"]
    assert (runs[0] / "params" / "algo.lr").read_text() == "0.0005"
    fresh = _logger(cfg, tmp_path)  # without ids: a new run
    assert tracking_ids(fresh) != ids
    fresh.close()


def test_a_resumed_run_continues_the_same_wandb_run(tmp_path, offline_wandb):
    from ur10rl.cli.train import _logger, tracking_ids

    cfg = offline_wandb
    first = _logger(cfg, tmp_path)
    first.log_metrics({"success_rate": 0.5}, step=1)
    ids = tracking_ids(first)
    first.close()
    again = _logger(cfg, tmp_path, ids)
    again.log_metrics({"success_rate": 0.75}, step=2)
    again.close()
    runs = sorted((tmp_path / "wandb").glob("offline-run-*"))  # one directory per process start
    assert len(runs) == 2 and all((r / f"run-{ids['wandb']}.wandb").is_file() for r in runs), [
        sorted(p.name for p in r.iterdir()) for r in runs
    ]


def test_curriculum_events_are_in_finishing_order():
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig, Stage

    c = Curriculum(CurriculumConfig(window=2, stages=[Stage(0.1, 1.0), Stage(None, 1.0)]))
    # (time, env) layout as in a batch: env 0 succeeds at t=1, env 1 fails at t=0 -> order: fail, success
    done = torch.tensor([[False, True], [True, False]])  # (env, time)
    success = torch.tensor([[False, True], [False, False]])
    c.record(success.transpose(0, 1)[done.transpose(0, 1)])
    assert list(c.window) == [False, True]
    assert TensorDict({}, []).is_empty()


def test_training_runs_on_the_pybullet_env(tmp_path):
    from ur10rl.cli.train import train

    cfg = composed(["env=pybullet", "env.num_workers=2", "env.arms_per_world=2", *TINY[:1],
                    "algo.frames_per_batch=512", "total_frames=1024", "eval_episodes=8"])  # fmt: skip
    result = train(cfg, tmp_path)
    assert (tmp_path / "checkpoint.pt").is_file() and result["episodes"] == 8


def test_a_short_run_learns_against_the_untrained_policy():
    """A few PPO iterations on nearby targets: on the same fixed episodes, the deterministic policy
    brings the TCP closer to the target in 1 s than the untrained one (which barely moves). 16
    iterations: at 12 this seed sits at the onset of learning (9 mm with the filter's slide, 17 mm
    without it); at 16 it gained 28-45 mm with seeds 0, 1, 2 (2026-12-24)."""
    from tensordict.nn import InteractionType, set_interaction_type

    from ur10rl.envs import make_env
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig, Stage
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    @torch.no_grad()
    def progress(actor) -> float:  # mean distance gained over 20 steps, m
        env = make_env("kinematic", num_envs=64, seed=777, task_overrides={"curriculum_radius": 0.2})
        td = env.reset()
        start = td["info", "distance"].clone()
        with set_interaction_type(InteractionType.DETERMINISTIC):
            for _ in range(20):
                td = env.step(actor(td))["next"]
        env.close()
        return float((start - td["info", "distance"]).mean())

    torch.manual_seed(0)
    env = make_env("kinematic", num_envs=256, seed=0)
    cfg = PPOConfig(frames_per_batch=8192)
    trainer = PPOTrainer(env, cfg, Curriculum(CurriculumConfig(stages=[Stage(0.2, 1.0)])))
    untrained = progress(trainer.actor)
    for _ in range(16):
        trainer.iteration_step()
    trained = progress(trainer.actor)
    env.close()
    assert trained > untrained + 0.01, (untrained, trained)
