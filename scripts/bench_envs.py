"""Env throughput with random actions: env-steps/s (each arm's step counts once), resets included.

kinematic env at N in {1, 256, 4096}; PyBullet at (workers x arms per world) in
{(1,1), (2,1), (2,16), (2,64)}. The naive baseline is one arm per worker process; each ratio is
against the baseline measured in the same run. Everything runs the full task: safety filter,
metrics, observation and reward.

Usage: python scripts/bench_envs.py [--seconds 3] [--skip-pybullet]
"""

from __future__ import annotations

import argparse
import time

import torch
from benchmachine import machine

from ur10rl.envs import make_env

KINEMATIC = (1, 256, 4096)
PYBULLET = ((1, 1), (2, 1), (2, 16), (2, 64))


def steps_per_second(env, seconds: float) -> float:
    td = env.reset()
    shape = env.action_spec.shape
    n = env.batch_size.numel()
    for _ in range(3):  # warm-up
        _, td = env.step_and_maybe_reset(td.set("action", torch.rand(shape) * 2 - 1))
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, td = env.step_and_maybe_reset(td.set("action", torch.rand(shape) * 2 - 1))
        steps += 1
    return n * steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--skip-pybullet", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(2)
    print(f"machine: {machine()}")
    print(f"{'env':10} {'config':>14} | {'env-steps/s':>12} | {'x baseline':>10}")
    base = None
    for n in KINEMATIC:
        env = make_env("kinematic", num_envs=n)
        rate = steps_per_second(env, args.seconds)
        base = base or rate
        print(f"{'kinematic':10} {f'N={n}':>14} | {rate:>12,.0f} | {rate / base:>10.1f}", flush=True)
        env.close()
    if args.skip_pybullet:
        return
    base = None
    for workers, arms in PYBULLET:
        env = make_env("pybullet", num_workers=workers, arms_per_world=arms)
        try:
            rate = steps_per_second(env, args.seconds)
        finally:
            env.close()
        base = base or rate
        print(
            f"{'pybullet':10} {f'{workers}x{arms}':>14} | {rate:>12,.0f} | {rate / base:>10.1f}", flush=True
        )
    print("x baseline: kinematic vs N=1; PyBullet vs one arm in one worker (1x1)")


if __name__ == "__main__":
    main()
