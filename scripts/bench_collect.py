"""Collection throughput on Ray (``collector=ray``) against the single-process collector, same run.

Frames/s of whole batches the trainer's collector hands the learner (an untrained actor with the
sizes of ``conf/algo/ppo.yaml``; the full task: safety filter, metrics, observation, reward), for:

  kinematic: 4096 arms; the baseline is one TorchRL ``Collector`` in this process (what
             ``collector=local`` runs); Ray with 1, 2 and 4 remote collectors splitting the arms.
  pybullet:  the baseline is ``collector=local``'s ParallelEnv of 2 worlds x 16 arms; Ray with 1, 2
             and 4 remote collectors of one 16-arm world each.

and the learner's PPO update on a batch of the kinematic size (frames/s), which bounds a cluster's
rate however many collectors it has (``docs/scaling.md``). Each row: the median of ``--batches``
batches after one warm-up batch, and its ratio to the baseline. On this 2-core machine more
collectors than cores share the cores: the Ray rows measure the overhead, not a cluster.

Usage: python scripts/bench_collect.py [--batches 3] [--skip-pybullet] [--skip-ray]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from bench_train import update
from benchmachine import machine

ARMS = 4096
FRAMES = 65536  # conf/algo/ppo.yaml's frames_per_batch: 16 steps of 4096 arms
PB_WORLD, PB_WORLDS = 16, 2
PB_FRAMES = 2048  # per batch: 64 steps of 2 worlds x 16 arms


def _actor():
    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.rl.models import make_actor_critic
    from ur10rl.rl.ppo import PPOConfig

    cfg = PPOConfig()
    actor, _, _ = make_actor_critic(OBSERVATION_SIZE, 6, list(cfg.hidden), cfg.init_std)
    return actor


def _rate(collector, frames: int, batches: int) -> float:
    it = iter(collector)
    next(it)  # warm-up: workers start, first resets
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        batch = next(it)
        times.append(time.perf_counter() - t0)
        assert batch.numel() == frames, batch.shape
    return frames / statistics.median(times)


def local(name: str, frames: int, batches: int) -> float:
    from torchrl.collectors import Collector

    from ur10rl.envs.factory import compose_env_config, make_env_from_config

    kw = {"num_envs": ARMS} if name == "kinematic" else {"num_workers": PB_WORLDS, "arms_per_world": PB_WORLD}
    env_cfg, task_cfg, robot = compose_env_config(name, **kw)
    env = make_env_from_config(env_cfg, task_cfg, robot)
    collector = Collector(env, _actor(), frames_per_batch=frames, total_frames=-1)
    try:
        return _rate(collector, frames, batches)
    finally:
        collector.shutdown()  # closes a ParallelEnv too
        if not env.is_closed:
            env.close()


def on_ray(name: str, workers: int, frames: int, batches: int) -> float:
    from ur10rl.envs.factory import compose_env_config
    from ur10rl.rl.distributed import CollectorConfig, RayEnvs

    kw = {"num_envs": ARMS} if name == "kinematic" else {"arms_per_world": PB_WORLD}
    env_cfg, task_cfg, robot = compose_env_config(name, **kw)
    cpus = float(ray_cpus())  # more collectors than CPUs share them (Ray would not place the rest)
    cfg = CollectorConfig(backend="ray", workers=workers, cpus_per_worker=min(1.0, cpus / workers))
    envs = RayEnvs(cfg, env_cfg, task_cfg, robot)
    try:
        return _rate(envs.make_collector(_actor(), frames), frames, batches)
    finally:
        envs.close()


def ray_cpus() -> float:
    import ray

    return ray.cluster_resources()["CPU"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, default=3)
    parser.add_argument("--skip-pybullet", action="store_true")
    parser.add_argument("--skip-ray", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(2)
    print(machine())
    cases = [("kinematic", FRAMES)] + ([] if args.skip_pybullet else [("pybullet", PB_FRAMES)])
    ray = None
    if not args.skip_ray:
        import ray

        ray.init(include_dashboard=False, log_to_driver=False)  # one local Ray for every row
    try:
        print(f"{'collection':44s} {'frames/s':>10s} {'vs baseline':>12s}")
        for name, frames in cases:
            base = local(name, frames, args.batches)
            what = f"{ARMS} arms" if name == "kinematic" else f"{PB_WORLDS} worlds x {PB_WORLD} arms"
            print(f"{name + ', one process (' + what + ')':44s} {base:10.0f} {1.0:11.2f}x")
            for workers in () if ray is None else (1, 2, 4):
                rate = on_ray(name, workers, frames, args.batches)
                each = f"{ARMS // workers} arms" if name == "kinematic" else f"a {PB_WORLD}-arm world"
                label = f"{name}, Ray, {workers} collector(s) of {each}"
                print(f"{label:44s} {rate:10.0f} {rate / base:11.2f}x")
    finally:
        if ray is not None:
            ray.shutdown()
    up = update("cpu", args.batches)  # bench_train.py's measurement of the learner
    print(f"{'learner: PPO update of a ' + str(FRAMES) + '-frame batch':44s} {up:10.0f}")


if __name__ == "__main__":
    main()
