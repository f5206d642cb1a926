"""Training throughput: collection (env steps/s) at N = 4096 / 16384 / 65536 arms on the kinematic env,
and the learner's PPO update (frames/s), on the CPU and, where one is present, on CUDA.

Collection is what the trainer runs (TorchRL's ``Collector`` with the untrained actor of
``conf/algo/ppo.yaml``'s sizes on ``env.device``: the full task with the safety filter, metrics,
observation and reward), median over ``--batches`` batches of 4 steps each after one warm-up batch.
The update is ``PPOTrainer.update`` (GAE, then the configured epochs and minibatches) on one
65,536-frame batch, median over ``--batches``. Baselines, measured in the same run: the first
collection row (the CPU at N = 4096 by default) for the collection rows, the CPU's update for the
update rows; each row prints its ratio to its baseline.

Usage: python scripts/bench_train.py [--batches 3] [--sizes 4096 16384 65536] [--devices cpu cuda]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from benchmachine import machine

STEPS = 4  # per collection batch
UPDATE_FRAMES = 65536  # conf/algo/ppo.yaml's frames_per_batch


def _trainer(n: int, device: str, frames: int):
    from ur10rl.envs.factory import compose_env_config, make_env_from_config
    from ur10rl.rl.curriculum import Curriculum, CurriculumConfig
    from ur10rl.rl.ppo import PPOConfig, PPOTrainer

    env_cfg, task_cfg, robot = compose_env_config("kinematic", num_envs=n, device=device)
    env = make_env_from_config(env_cfg, task_cfg, robot)
    cfg = PPOConfig(frames_per_batch=frames)
    return env, PPOTrainer(env, cfg, Curriculum(CurriculumConfig(), n), device=device)


def _sync(device: str) -> None:
    if device == "cuda":
        torch.cuda.synchronize()


def _median_s(device: str, batches: int, fn) -> float:
    """Median seconds of ``batches`` calls of ``fn`` (the device synchronized around each)."""
    times = []
    for _ in range(batches):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _measured(n: int, device: str, frames: int, batches: int, fn) -> float:
    """Median seconds of ``fn(trainer, batch)`` on a trainer of ``n`` arms after one collection (the
    warm-up: first resets, lazy buffers, and the batch the update works on); then everything is shut."""
    env, trainer = _trainer(n, device, frames)
    try:
        batch = trainer.collect()
        return _median_s(device, batches, lambda: fn(trainer, batch))
    finally:
        trainer.collector.shutdown()
        env.close()


def collection(n: int, device: str, batches: int) -> float:
    """Env steps/s (each arm's step counts once) of whole collector batches."""
    return n * STEPS / _measured(n, device, n * STEPS, batches, lambda trainer, _: trainer.collect())


def update(device: str, batches: int) -> float:
    """Frames/s of ``PPOTrainer.update`` on one batch of ``UPDATE_FRAMES``."""
    seconds = _measured(4096, device, UPDATE_FRAMES, batches, lambda trainer, b: trainer.update(b.clone()))
    return UPDATE_FRAMES / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4096, 16384, 65536])
    parser.add_argument("--devices", nargs="+", default=["cpu", "cuda"])
    args = parser.parse_args()
    torch.set_num_threads(2)
    devices = [d for d in args.devices if d != "cuda" or torch.cuda.is_available()]
    print(machine() + ("" if "cuda" in devices else "; no CUDA device: CPU rows only"))
    if "cuda" in devices:
        print(f"CUDA: {torch.cuda.get_device_name(0)}")
    base: dict[str, float] = {}
    print(f"{'what':40s} {'per s':>12s} {'vs baseline':>12s}")
    for device in devices:
        for n in args.sizes:
            rate = collection(n, device, args.batches)
            base.setdefault("collection", rate)
            label = f"collection, {device}, N = {n} (env steps)"
            print(f"{label:40s} {rate:12.0f} {rate / base['collection']:11.2f}x")
        up = update(device, args.batches)
        base.setdefault("update", up)
        print(f"{f'update, {device}, {UPDATE_FRAMES} frames':40s} {up:12.0f} {up / base['update']:11.2f}x")


if __name__ == "__main__":
    main()
