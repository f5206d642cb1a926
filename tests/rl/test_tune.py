"""ur10rl-tune (Optuna, pruned on the curriculum) and the Hydra launcher presets of conf/hydra/launcher/."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")

TINY = ["experiment=smoke", "env.num_envs=64", "algo.frames_per_batch=2048", "total_frames=4096",
        "eval_episodes=8", "eval_targets=[cell]", "checkpoint_every=1", "export_formats=[]"]  # fmt: skip


def test_trials_train_report_and_add_to_one_study(tmp_path):
    from ur10rl.cli.tune import main

    main(["--trials", "1", "--out", str(tmp_path), "--pruner", "none", "--", *TINY])
    main(["--trials", "1", "--out", str(tmp_path), "--pruner", "none", "--", *TINY])  # adds to the study
    summary = json.loads((tmp_path / "study.json").read_text())
    assert summary["complete"] == summary["trials"] == 2 and summary["best"]["run_dir"].startswith(
        str(tmp_path)
    )
    study = optuna.load_study(study_name="ur10rl", storage=summary["storage"])
    for t in study.trials:
        run = Path(t.user_attrs["run_dir"])
        assert (run / "checkpoint.pt").is_file() and (run / "eval.json").is_file()
        assert 0.0 <= t.value <= 1.0 and len(t.intermediate_values) == 2  # one report per iteration
        drawn = json.loads((run / "overrides.json").read_text())
        assert any(d.startswith("algo.lr=") for d in drawn)
        assert t.params["algo.lr"] == pytest.approx(float(next(d for d in drawn if "algo.lr=" in d)[8:]))


def test_a_pruned_trial_stops_with_its_checkpoint_written(tmp_path, monkeypatch):
    from ur10rl.cli import tune
    from ur10rl.rl.checkpoint import load_checkpoint

    monkeypatch.setattr(optuna.trial.Trial, "should_prune", lambda self: True)
    tune.main(["--trials", "1", "--out", str(tmp_path), "--", *TINY])
    study = optuna.load_study(study_name="ur10rl", storage=f"sqlite:///{tmp_path / 'study.db'}")
    (trial,) = study.trials
    assert trial.state == optuna.trial.TrialState.PRUNED and list(trial.intermediate_values) == [1]
    state = load_checkpoint(tmp_path / "trial_0")
    assert state["trainer"]["iteration"] == 1 and not (tmp_path / "trial_0" / "eval.json").exists()


def test_a_bad_search_space_is_named(tmp_path):
    bad = tmp_path / "space.yaml"
    bad.write_text("algo.lr: {type: float, low: 1.0, high: 0.1}\nalgo.epochs: {type: integer}\n")
    cmd = [sys.executable, "-m", "ur10rl.cli.tune", "--space", str(bad), "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "algo.lr: needs low < high" in out.stderr and "algo.epochs" in out.stderr


def test_the_local_launcher_runs_two_seeds_in_parallel(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    args = [*TINY, "seed=0,1", f"hydra.sweep.dir={tmp_path}/multi", "hydra/launcher=local"]
    out = subprocess.run([sys.executable, "-m", "ur10rl.cli.train", "-m", *args], cwd=tmp_path,
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "Joblib" in out.stdout + out.stderr
    for job in ("0_seed0", "1_seed1"):  # conf/train.yaml's sweep subdir
        assert (tmp_path / "multi" / job / "checkpoint.pt").is_file(), job


def test_the_slurm_preset_composes_with_the_submitit_launcher():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    from hydra import compose, initialize_config_dir

    from ur10rl.paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("train", overrides=["hydra/launcher=slurm"], return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert "SlurmLauncher" in launcher._target_ and launcher.timeout_min == 30 and launcher.gpus_per_node == 1
