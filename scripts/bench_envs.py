"""Env throughput: env-steps/s (each arm's step counts once), resets included, against the env before the
acceleration-limited arm (``baseline.BEFORE_REAL_ARM``) measured in the same run.

Kinematic env at N in {1, 256, 4096}: the arms follow speedJ at a drawn acceleration and latency, the
filter runs its braking-aware check with the capsule model, the env judges every controller cycle. Two
action processes: ``uniform`` (independent uniform actions in [-1, 1] each step: full-speed reversals,
the filter's worst case) and ``smooth`` (an Ornstein-Uhlenbeck process, std 0.3, correlation time
0.5 s: closer to what a policy sends). Baseline and new runs alternate (``--rounds``), medians reported;
the ratio is new / baseline. PyBullet at (workers x arms per world) in {(1,1), (2,16)}, against one arm
in one worker. Everything runs the full task: safety filter, metrics, observation and reward.

Usage: python scripts/bench_envs.py [--seconds 3] [--rounds 3] [--skip-pybullet] [--baseline REV]
"""

from __future__ import annotations

import argparse
import json
import statistics

from baseline import BEFORE_REAL_ARM, run_in, worktree
from benchmachine import machine

KINEMATIC = (1, 256, 4096)
PYBULLET = ((1, 1), (2, 16))

# One measurement, run by this tree and by the baseline's (both have make_env and step_and_maybe_reset).
MEASURE = r"""
import json, math, sys, time, torch
from ur10rl.envs import make_env
torch.set_num_threads(2)
n, seconds, mode, name = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4]
pb = {"num_workers": int(sys.argv[5]), "arms_per_world": int(sys.argv[6])}
kwargs = pb if name == "pybullet" else {"num_envs": n}
env = make_env(name, **kwargs)
g = torch.Generator().manual_seed(0)
shape = env.action_spec.shape
state = torch.zeros(shape)
keep = math.exp(-0.05 / 0.5)
def action():
    global state
    if mode == "uniform":
        return torch.rand(shape, generator=g) * 2 - 1
    state = keep * state + math.sqrt(1 - keep * keep) * 0.3 * torch.randn(shape, generator=g)
    return state.clamp(-1, 1)
td = env.reset()
for _ in range(3):
    _, td = env.step_and_maybe_reset(td.set("action", action()))
steps, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    _, td = env.step_and_maybe_reset(td.set("action", action()))
    steps += 1
rate = env.batch_size.numel() * steps / (time.perf_counter() - t0)
env.close()
print(json.dumps(rate))
"""


def measure(tree, n: int, seconds: float, mode: str, name: str = "kinematic", workers=0, arms=0) -> float:
    code = f"import sys; sys.argv = ['m', '{n}', '{seconds}', '{mode}', '{name}', '{workers}', '{arms}']\n"
    return float(json.loads(run_in(tree, code + MEASURE).strip().splitlines()[-1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rounds", type=int, default=3, help="baseline/new alternations per row")
    parser.add_argument("--skip-pybullet", action="store_true")
    parser.add_argument("--baseline", default=BEFORE_REAL_ARM, help="git revision of the baseline env")
    args = parser.parse_args()
    from pathlib import Path

    here, before = Path(__file__).resolve().parents[1], worktree(args.baseline)
    print(f"machine: {machine()}; baseline: {args.baseline}")
    print(
        f"{'env':10} {'config':>16} | {'baseline steps/s':>16} | {'new steps/s':>12} | {'new/baseline':>12}"
    )
    for mode in ("uniform", "smooth"):
        for n in KINEMATIC:
            base, new = [], []
            for _ in range(args.rounds):
                base.append(measure(before, n, args.seconds, mode))
                new.append(measure(here, n, args.seconds, mode))
            b, m = statistics.median(base), statistics.median(new)
            print(
                f"{'kinematic':10} {f'N={n} {mode}':>16} | {b:>16,.0f} | {m:>12,.0f} | {m / b:>11.2f}x",
                flush=True,
            )
    if args.skip_pybullet:
        return
    first = None
    for workers, arms in PYBULLET:
        rate = statistics.median(
            measure(here, 0, args.seconds, "uniform", "pybullet", workers, arms) for _ in range(args.rounds)
        )
        first = first or rate
        print(
            f"{'pybullet':10} {f'{workers}x{arms}':>16} | {'':>16} | {rate:>12,.0f} | {rate / first:>10.1f}x*"
        )
    print("*PyBullet rows: against one arm in one worker (1x1) of the new env")


if __name__ == "__main__":
    main()
