"""Benchmark: batched singularity-aware IK vs the scipy reference path, on the same random targets.

Targets: tool0 positions (FK) of configurations drawn uniformly within the joint limits that pass the
IK thresholds of conf/ik/default.yaml (so each target has a valid answer), outside the base column.
Success: ok=True and position error <= 1 mm, re-measured here with FK. scipy runs on the first
``--scipy`` targets only; its rate is per target and scaled, as printed. "mu / dense optimum" compares
the returned mu with the best of a 72 x 72 closed-form sampling of each target's self-motion.

    .venv/bin/python scripts/bench_ik.py [--targets 1000] [--scipy 50] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from ur10rl.kinematics import load_ik_config, load_kinematics, solve_ik
from ur10rl.kinematics.ik.analytic import base_column, ik_position
from ur10rl.kinematics.ik.reference import solve_ik_scipy


def targets(kin, cfg, n: int, seed: int) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    q = kin.q_min + torch.rand(20 * n, 6, generator=gen, dtype=torch.float64) * (kin.q_max - kin.q_min)
    m = kin.metrics(q)
    pos = kin.forward(q)[:, :3, 3]
    radius, top = base_column(kin)
    keep = (
        (m.manipulability >= cfg.mu_th) & (m.condition_number <= cfg.kappa_th) & (m.sigma_min >= cfg.sigma_th)
    )
    keep &= (pos[:, :2].norm(dim=-1) > radius) | (pos[:, 2] > top)
    return pos[keep][:n]


def dense_best_mu(kin, pos: torch.Tensor, n: int = 72) -> torch.Tensor:
    """The largest mu over an n x n grid of each target's (q5, q2+q3+q4) self-motion x 4 branches."""
    a = torch.linspace(-math.pi, math.pi, n + 1, dtype=torch.float64)[:-1]
    q5, phi = (x.reshape(-1) for x in torch.meshgrid(a, a, indexing="ij"))
    out = []
    for chunk in pos.split(50):
        sol = ik_position(kin, chunk, q5, phi)
        mu = kin.module.manipulability_and_grad(torch.nan_to_num(sol.q))[0]
        out.append(torch.where(sol.valid, mu, 0.0).amax(-1))
    return torch.cat(out)


def success(kin, res, pos) -> float:
    err = (kin.forward(torch.nan_to_num(res.q))[..., :3, 3] - pos).norm(dim=-1)
    return float((res.ok & (err <= 1e-3)).double().mean())


def timed(fn, repeats: int) -> tuple[object, float]:
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=1000)
    parser.add_argument("--scipy", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    kin = load_kinematics("ur10", dtype=torch.float64)
    cfg = load_ik_config()
    pos = targets(kin, cfg, args.targets, args.seed)
    n = len(pos)
    print(
        f"UR10, {n} targets (seed {args.seed}), torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    th = f"mu>={cfg.mu_th:g} kappa<={cfg.kappa_th:g} sigma_min>={cfg.sigma_th:g}"
    print(f"thresholds {th}, tolerance {cfg.tolerance:g} m")
    solve_ik(kin, pos[:16])  # warm-up
    rows = {}
    for seeding in ("analytic", "guesses"):
        res, dt = timed(lambda s=seeding: solve_ik(kin, pos, seeding=s), repeats=3)
        rows[f"batched ({seeding})"] = (success(kin, res, pos), n / dt, res, n)
    sub = pos[: args.scipy]
    res, dt = timed(lambda: solve_ik_scipy(kin, sub), repeats=3)
    rows["scipy L-BFGS-B (per target)"] = (success(kin, res, sub), len(sub) / dt, res, len(sub))
    dense = dense_best_mu(kin, pos)
    head = f"{'path':<30} {'targets':>7} {'success@1mm':>12} {'targets/s':>11} {'mean mu':>8}"
    print(f"{head}  mu / dense optimum")
    for name, (rate, speed, r, m) in rows.items():
        mu = float(r.manipulability[r.ok].mean())
        ratio = (r.manipulability / dense[:m])[r.ok]
        share = 100 * float((ratio >= 0.95).double().mean())
        rel = f"mean {float(ratio.mean()):.3f} worst {float(ratio.min()):.3f} >=0.95 {share:.1f}%"
        print(f"{name:<30} {m:>7} {100 * rate:>11.2f}% {speed:>11.0f} {mu:>8.4f}  {rel}")
    scipy_speed = rows["scipy L-BFGS-B (per target)"][1]
    print(f"scipy ran on the first {len(sub)} targets only; targets/s is per target; each path best of 3.")
    for name in ("batched (analytic)", "batched (guesses)"):
        print(f"speed-up {name} / scipy: {rows[name][1] / scipy_speed:.0f}x")
    both = rows["batched (analytic)"][2]
    ratio = both.manipulability[: len(sub)] / rows["scipy L-BFGS-B (per target)"][2].manipulability
    print(f"mu batched / mu scipy on the shared targets: median {float(ratio.nanmedian()):.3f}")


if __name__ == "__main__":
    main()
