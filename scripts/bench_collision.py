"""Collision-check throughput: the torch capsule model vs PyBullet's contact query on the same URDF.

For each batch size N, in one process on the same configurations:
  baseline: ``SelfCollisionChecker`` (PyBullet DIRECT: reset the joints, collide, read the contacts),
            timed on min(N, 500) configurations and scaled to N
  ur10rl:   ``CapsuleCollision.collides`` (every checked capsule pair and the mounting surface), eager
            and TorchScript; also the analytic FK + Jacobian + metrics pass (``kin.evaluate``) for scale
Prints configurations/s (median of repeats), the per-call time and the ratio to the baseline.

Usage: python scripts/bench_collision.py [--dtype float32|float64] [--threads 2]
"""

from __future__ import annotations

import argparse

import torch
from bench_kinematics import median_seconds
from benchmachine import machine

from ur10rl.envs.collision import SelfCollisionChecker
from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.collision import CapsuleCollision

SIZES = (1, 64, 4096, 16384)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dtype", choices=["float32", "float64"], default="float32")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    kin = load_kinematics("ur10", dtype=dtype)
    model = CapsuleCollision(kin.model).to(dtype)
    scripted = torch.jit.script(model)
    checker = SelfCollisionChecker(kin.model.urdf, kin.model.joints)
    print(f"machine: {machine()}, {args.dtype}")
    print(
        f"{'N':>6} | {'pybullet cfg/s':>14} | {'torch cfg/s':>12} {'x':>6} | {'script cfg/s':>12} {'x':>6} | "
        f"{'one call':>9} | {'FK+J+metrics':>12}"
    )
    try:
        for n in SIZES:
            g = torch.Generator().manual_seed(n)
            q = kin.q_min + torch.rand(n, 6, generator=g, dtype=dtype) * (kin.q_max - kin.q_min)
            few = q[: min(n, 500)]
            t_base = median_seconds(lambda few=few: checker(few), min_reps=3) * n / few.shape[0]
            t_ours = median_seconds(lambda q=q: model.collides(q))
            t_script = median_seconds(lambda q=q: scripted.collides(q))
            t_kin = median_seconds(lambda q=q: kin.evaluate(q))
            print(
                f"{n:>6} | {n / t_base:>14,.0f} | {n / t_ours:>12,.0f} {t_base / t_ours:>6.0f} | "
                f"{n / t_script:>12,.0f} {t_base / t_script:>6.0f} | {t_script * 1e3:>7.2f}ms | "
                f"{t_kin * 1e3:>10.2f}ms",
                flush=True,
            )
    finally:
        checker.close()
    print("x = speed-up over PyBullet measured in the same run; one call = TorchScript collides(q)")


if __name__ == "__main__":
    main()
