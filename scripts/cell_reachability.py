"""How many of the first sampler's held-out targets no configuration of the start's cell reaches.

The first sampler (``task.targets_in_start_cell=false``) drew each target as the TCP of a random valid
configuration of any cell. A target that only another cell reaches lies beyond det J = 0, where
Algorithm 5 stops the arm: no safe controller reaches it. This script draws the held-out set the way
``ur10rl-eval`` does (kinematic env sampler, eval seed 12345, whole workspace) and asks
``ur10rl.kinematics.cells.reachable`` for each pair, twice:

* geometric: some configuration of the start's cell within the joint limits puts tool0 there;
* admissible: and it is Algorithm 5 NORMAL or WARNING at rest (mu >= mu_critical, kappa <=
  kappa_critical, ``conf/safety/default.yaml``) and free of self-collision and of the mounting surface
  (capsule model, clearance 0).

Method and tolerance: the free angles q5 and phi = q2 + q3 + q4 on a grid of ``--grid`` x ``--grid``
points per turn, each giving ``ik_position``'s closed-form configurations (FK error < 1e-9 m), moved
into the start's cell by whole turns; the grid is refined once (``--fine``) and the disagreement
printed. As a check of the method, the default sampler's own pairs (targets drawn from the start's
cell) must all come out reachable.

With ``--reference``, the admissible verdicts are compared with an exhaustive sampled reference
(``nearest_reachable(..., reference=True)``: 2^20 seeded admissible configurations of each start cell,
then local search; reachable where it comes within 1 mm), and the nearest reachable point of each
unreachable pair is found and timed.

Usage: python scripts/cell_reachability.py [--pairs 1000] [--grid 24] [--fine 48] [--robot ur10] [--reference]
"""

from __future__ import annotations

import argparse
import time

import torch

from ur10rl.envs import make_env
from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.cells import nearest_reachable, reachable
from ur10rl.safety.config import load_safety_config


def held_out(robot: str, n: int, seed: int, in_cell: bool) -> tuple[torch.Tensor, torch.Tensor]:
    env = make_env(
        "kinematic", robot=robot, num_envs=n, seed=seed, task_overrides={"targets_in_start_cell": in_cell}
    )
    env.reset()
    return env.q.double().clone(), env.target.double().clone()


def compare_with_reference(kin, q0, target, ok, grid: int, admissible: dict) -> None:
    """``reachable``'s admissible verdicts against the exhaustive sampled reference, and the
    nearest reachable point of the unreachable pairs."""
    t = time.perf_counter()
    ref = nearest_reachable(kin, q0, target, reference=True, samples=1 << 20, **admissible)
    took = time.perf_counter() - t
    d_yes, d_no = ref.distance[ok], ref.distance[~ok]
    print(
        f"  reference: 2^20 seeded admissible configurations per start cell, then local search ({took:.0f} s)"
    )
    print(f"    {int(ok.sum())} pairs reachable calls reachable (each with an FK-verified admissible "
          f"configuration): the reference comes within {1000 * float(d_yes.max()):.1f} mm of every "
          f"target, within 1 mm of {int((d_yes <= 1e-3).sum())}")  # fmt: skip
    print(f"    {int((~ok).sum())} pairs it calls unreachable: the reference's nearest admissible "
          f"configuration is {1000 * float(d_no.min()):.1f} mm away at the least "
          f"(median {1000 * float(d_no.median()):.1f} mm)")  # fmt: skip
    cut = float(d_yes.max())
    print(f"    verdicts that disagree with the reference cut at {1000 * cut:.1f} mm: "
          f"{int((ok != (ref.distance <= cut)).sum())}")  # fmt: skip
    bad = (~ok).nonzero().flatten()
    t = time.perf_counter()
    near = nearest_reachable(kin, q0[bad], target[bad], grid=grid, **admissible)
    per = (time.perf_counter() - t) / max(1, bad.numel())
    d = near.distance
    worse = 1000 * float((d - ref.distance[bad]).max())
    print(f"  nearest reachable point of the {bad.numel()} unreachable pairs ({1000 * per:.0f} ms per "
          f"pair): distance median {1000 * float(d.median()):.1f} mm, max {1000 * float(d.max()):.1f} mm; "
          f"at most {worse:.1f} mm farther than the reference's")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=1000)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--grid", type=int, default=24)
    p.add_argument("--fine", type=int, default=48)
    p.add_argument("--robot", default="ur10")
    p.add_argument("--reference", action="store_true", help="compare with the sampled reference (minutes)")
    args = p.parse_args()
    kin = load_kinematics(args.robot, dtype=torch.float64)
    em = load_safety_config().emergency
    admissible = {"min_mu": em.mu_critical, "max_kappa": em.kappa_critical, "clearance": 0.0}
    geometric = {"min_mu": 0.0, "max_kappa": float("inf"), "clearance": float("-inf")}
    q0, target = held_out(args.robot, args.pairs, args.seed, in_cell=False)
    print(f"{args.robot}: the first sampler's held-out set, {args.pairs} pairs, seed {args.seed}")
    for name, crit in (("geometric", geometric), ("admissible", admissible)):
        verdicts = []
        for grid in (args.grid, args.fine):
            t = time.perf_counter()
            ok = reachable(kin, q0, target, grid=grid, **crit).ok
            verdicts.append(ok)
            share = float((~ok).float().mean())
            print(f"  {name:10s} grid {grid:3d}: {int((~ok).sum()):4d} unreachable from the start's cell "
                  f"({100 * share:.1f} %), {time.perf_counter() - t:.1f} s")  # fmt: skip
        changed = int((verdicts[0] != verdicts[1]).sum())
        print(f"  {name:10s} verdicts that change with the finer grid: {changed}")
    if args.reference:
        compare_with_reference(kin, q0, target, verdicts[0], args.grid, admissible)
    q0, target = held_out(args.robot, args.pairs, args.seed, in_cell=True)
    ok = reachable(kin, q0, target, grid=args.grid, **admissible).ok
    print(f"check: the default (in-cell) sampler's {args.pairs} pairs, admissible, grid {args.grid}: "
          f"{int(ok.sum())} reachable (all must be)")  # fmt: skip


if __name__ == "__main__":
    main()
