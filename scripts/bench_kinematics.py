"""Kinematics throughput: the project's path vs the naive pytorch-kinematics + SVD baseline.

For each batch size N, in one process on the same configurations:
  baseline: pytorch-kinematics ``jacobian`` + ``torch.linalg.svdvals`` (+ mu, kappa, sigma_min from them)
  ur10rl:   ``kin.evaluate`` (closed-form FK + Jacobian + mu, kappa, sigma_min), eager and TorchScript
Prints configurations/s (median of repeats), the per-call time and the ratio to the baseline.

Usage: python scripts/bench_kinematics.py [--dtype float32|float64|both] [--compile] [--threads 2]
  --compile also times ``torch.compile`` of the same module (compiles once per batch size: ~1 min each).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import torch
from benchmachine import machine

from ur10rl.kinematics import load_kinematics

SIZES = (1, 64, 1024, 16384)


def median_seconds(fn, budget_s: float = 0.4, min_reps: int = 5) -> float:
    fn()
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    reps = max(min_reps, min(2000, int(budget_s / once)))
    samples = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def baseline(chain):
    def run(q):
        jac = chain.jacobian(q)
        sv = torch.linalg.svdvals(jac)
        return sv.prod(-1), sv[:, 0] / sv[:, -1], sv[:, -1]

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dtype", choices=["float32", "float64", "both"], default="both")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dtypes = ["float32", "float64"] if args.dtype == "both" else [args.dtype]
    print(f"machine: {machine()}")
    header = f"{'dtype':8} {'N':>6} | {'baseline cfg/s':>15} | {'ur10rl cfg/s':>13} {'x':>6} | "
    header += f"{'script cfg/s':>13} {'x':>6} | {'one call':>9}"
    if args.compile:
        header += f" | {'compiled cfg/s':>14} {'x':>6}"
    print(header)
    for name in dtypes:
        dtype = getattr(torch, name)
        kin = load_kinematics("ur10", dtype=dtype)
        chain = load_kinematics("ur10", dtype=dtype, engine="pk").chain
        scripted = torch.jit.script(kin.module)
        base = baseline(chain)
        for n in SIZES:
            g = torch.Generator().manual_seed(n)
            q = (torch.rand(n, 6, generator=g, dtype=dtype) * 2 - 1) * 2 * math.pi
            t_base = median_seconds(lambda q=q, f=base: f(q))
            t_ours = median_seconds(lambda q=q, f=kin.evaluate: f(q))
            t_script = median_seconds(lambda q=q, f=scripted.evaluate: f(q))
            row = f"{name:8} {n:>6} | {n / t_base:>15,.0f} | {n / t_ours:>13,.0f} {t_base / t_ours:>6.1f} | "
            row += f"{n / t_script:>13,.0f} {t_base / t_script:>6.1f} | {t_ours * 1e6:>7.0f}us"
            if args.compile:
                compiled = torch.compile(kin.module.evaluate, dynamic=False)
                compiled(q)
                t_comp = median_seconds(lambda q=q, c=compiled: c(q))
                row += f" | {n / t_comp:>14,.0f} {t_base / t_comp:>6.1f}"
            print(row, flush=True)
    print("x = speed-up over the baseline measured in the same run (higher is better)")


if __name__ == "__main__":
    main()
