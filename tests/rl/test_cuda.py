"""The CUDA path end to end: the env, the learner (networks, loss, GAE, normalizer), the held-out
evaluation and the export on a GPU. Skipped where torch sees no CUDA device (CI has none); on a GPU
machine `pytest tests/rl/test_cuda.py` runs it."""

from __future__ import annotations

import json

import pytest
import torch
from test_train import TINY, composed

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")


def test_one_iteration_runs_on_the_device():
    from ur10rl.envs import make_env
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    env = make_env("kinematic", num_envs=256, seed=0, device="cuda")
    trainer = PPOTrainer(env, PPOConfig(frames_per_batch=4096), Curriculum(CurriculumConfig()), "cuda")
    for net in (trainer.actor, trainer.critic):
        assert {p.device.type for p in net.parameters()} == {"cuda"}
    assert {b.device.type for b in trainer.norm.buffers()} == {"cuda"}
    batch = trainer.collect()
    assert batch.device.type == "cuda" and batch["observation"].is_cuda
    count = float(trainer.norm.count)
    stats = trainer.update(batch)
    assert "diverged" not in stats and all(v == v for v in stats.values())  # no NaN
    assert float(trainer.norm.count) == count + batch.numel()
    env.close()


def test_smoke_training_on_cuda_checkpoints_evaluates_and_exports(tmp_path):
    from ur10rl.cli.train import train
    from ur10rl.export import load_trained_policy

    result = train(composed([*TINY, "env.device=cuda"]), tmp_path)
    assert 0.0 <= result["success_rate"] <= 1.0 and result["episodes"] == 16
    doc = json.loads((tmp_path / "eval.json").read_text())
    assert doc["methods"]["policy"]["episodes"] == 16
    trained = load_trained_policy(tmp_path)  # the checkpoint loads on the CPU
    assert {p.device.type for p in trained.actor.parameters()} == {"cpu"}
    policy = torch.jit.load(str(tmp_path / "policy.pt"), map_location="cpu")
    q = torch.tensor([[0.3, -1.2, 1.4, -1.8, -1.4, 0.2]])
    out = policy(q, torch.zeros(1, 6), torch.tensor([[0.6, 0.2, 0.4]]))
    assert out.shape == (1, 6) and bool(torch.isfinite(out).all())


def test_held_out_evaluation_on_cuda_runs_the_cpu_pairs(tmp_path):
    """ur10rl-eval device=cuda draws the same pairs as on the CPU and judges them alike: the success
    rates agree to within float rounding of a few episodes; the classical planner (on the CPU) drives
    arms on the device."""
    from ur10rl.cli.train import train
    from ur10rl.evaluation import EvalConfig, evaluate

    run = tmp_path / "run"
    run.mkdir()
    train(composed([*TINY, "export_formats=[]", "eval_targets=[cell]"]), run)
    docs = {}
    for device in ("cpu", "cuda"):
        job = EvalConfig(checkpoint=str(run), episodes=32, baselines=["classical"], plots=False,
                         trajectories=False, device=device)  # fmt: skip
        docs[device] = evaluate(job, tmp_path / device)
    for method in ("policy", "classical"):
        cpu, cuda = (docs[d]["methods"][method] for d in ("cpu", "cuda"))
        assert cpu["episodes"] == cuda["episodes"] == 32
        assert abs(cpu["success_rate"] - cuda["success_rate"]) <= 3 / 32, method
