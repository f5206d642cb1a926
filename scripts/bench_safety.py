"""Fuzzy safety throughput and filter latency against a scikit-fuzzy baseline measured in the same run.

  baseline: a scikit-fuzzy ``ControlSystem`` built from the same 45 rules and terms (fmin AND, rule
            weights, fmax accumulation; centroid defuzzification, its only choice close to Algorithm
            2's weighted average), evaluated one input at a time and on array inputs
  ur10rl:   ``FuzzySafety`` hard and soft, eager and TorchScript, at N = 1 and N = 65536
  filter:   one ``SafetyFilter`` call at B = 1 (Algorithm 5 on the measured state, speed limits,
            barrier, Algorithm 5 on the predicted end of the period, the braking-aware check with the
            capsule model; with a class scale also a hard fuzzy evaluation; without braking: the
            steps before it), eager and scripted, float64 as inside the exported policy

Prints evaluations/s (median of repeats), per-call times and the ratio to the baseline.

Usage: python scripts/bench_safety.py [--threads 1] [--budget 0.5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
import warnings

import numpy as np
import torch
import yaml
from benchmachine import machine
from omegaconf import OmegaConf

from ur10rl.paths import conf_dir
from ur10rl.safety import CLASSES, FuzzySafety, SafetyFilter, load_safety_config
from ur10rl.safety.reference import skfuzzy_control_system

BATCH = 65536


def timed(fn, budget_s: float, min_reps: int = 3) -> list[float]:
    """Per-call seconds of repeated calls after two warm-ups, within about ``budget_s``."""
    fn()
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    samples = []
    for _ in range(max(min_reps, min(5000, int(budget_s / once)))):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return samples


def inputs(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return 10 ** rng.uniform(-3.0, -0.5, n), 10 ** rng.uniform(0.7, 3.0, n), rng.uniform(0.0, 1.0, n)


def skfuzzy_system(spec: dict):
    """The 45 rules as a scikit-fuzzy ControlSystem, and the input variables of the rule file.

    Default cache: the benchmark feeds fresh inputs to every compute(), so it never answers from it.
    """
    return skfuzzy_control_system(spec)[0], spec["variables"]


def scaled(variables: dict, mu, kappa, speed):
    out = {}
    for (var, v), x in zip(variables.items(), (mu, kappa, speed), strict=True):
        z = np.log10(x) if v["scale"] == "log10" else np.asarray(x, dtype=float)
        out[var] = np.clip(z, *v["range"])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: fair on a shared machine)")
    parser.add_argument("--budget", type=float, default=0.5, help="seconds of timing per measurement")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    print(f"# {machine()}")

    with open(conf_dir() / "safety" / "fuzzy45.yaml") as f:
        spec = yaml.safe_load(f)
    sim, variables = skfuzzy_system(spec)

    singles = scaled(variables, *inputs(4096, seed=1))
    cursor = iter(range(10**9))

    def sk_one():
        i = next(cursor) % 4096
        for var, value in singles.items():
            sim.input[var] = float(value[i])
        sim.compute()

    arrays = [scaled(variables, *inputs(64, seed=100 + i)) for i in range(64)]
    batches = iter(range(10**9))

    def sk_array():
        arr = arrays[next(batches) % len(arrays)]
        for var, value in arr.items():
            sim.input[var] = value
        sim.compute()

    sk1 = statistics.median(timed(sk_one, args.budget))
    sk_arr = statistics.median(timed(sk_array, args.budget, min_reps=2)) / 64
    base_rate = {1: 1.0 / sk1, BATCH: 1.0 / sk_arr}
    print(
        f"scikit-fuzzy ControlSystem, one input per compute(): {1 / sk1:12,.0f} evals/s ({sk1 * 1e3:.1f} ms)"
    )
    print(f"scikit-fuzzy ControlSystem, 64-element array input:  {1 / sk_arr:12,.0f} evals/s")
    print("baseline for N = 1: one input per compute(); for N = 65536: array input (its cost is per element)")
    print()

    eager = FuzzySafety.default()
    scripted = torch.jit.script(FuzzySafety.default())
    print(f"{'FuzzySafety':<26}{'N':>7}{'evals/s':>14}{'per call':>12}{'vs baseline':>14}")
    for n in (1, BATCH):
        mu, kappa, speed = (torch.tensor(x, dtype=torch.float32) for x in inputs(n, seed=3))
        x = (mu, kappa, speed)
        for name, module in (("eager", eager), ("TorchScript", scripted)):
            for hard in (True, False):
                with torch.no_grad():
                    t = statistics.median(timed(lambda m=module, h=hard, x=x: m(*x, h), args.budget))
                label = f"{'hard' if hard else 'soft'} {name}"
                rate = n / t
                print(f"{label:<26}{n:>7}{rate:>14,.0f}{t * 1e6:>10.1f}us{rate / base_rate[n]:>13,.0f}x")
    print()

    f64 = torch.float64
    q = torch.tensor([[0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0]], dtype=f64)  # ready
    qd = torch.tensor([[0.1, -0.1, 0.1, 0.05, 0.0, 0.0]], dtype=f64)
    cmd = torch.tensor([[0.3, -0.2, 0.2, 0.1, 0.1, 0.0]], dtype=f64)
    cfg = load_safety_config()
    with_fuzzy = OmegaConf.merge(
        OmegaConf.structured(cfg), {"filter": {"class_scale": dict.fromkeys(CLASSES, 1.0)}}
    )
    no_braking = OmegaConf.merge(OmegaConf.structured(cfg), {"filter": {"braking": {"enabled": False}}})
    variants = (
        ("default", "everything of conf/safety/default.yaml", lambda: SafetyFilter.default("ur10")),
        ("class_scale", "the same + a hard fuzzy evaluation", lambda: SafetyFilter.from_config(with_fuzzy)),
        (
            "no_braking",
            "the steps before the braking-aware check",
            lambda: SafetyFilter.from_config(no_braking),
        ),
    )
    for tag, what, build in variants:
        for name, filt in (("eager", build()), ("TorchScript", torch.jit.script(build()))):
            with torch.no_grad():
                samples = timed(lambda f=filt: f(q, qd, cmd, None, None, qd), args.budget)
            med, p90 = statistics.median(samples), float(np.percentile(samples, 90))
            times = f"median {med * 1e6:.0f} us, p90 {p90 * 1e6:.0f} us"
            print(f"SafetyFilter B=1 {tag:<12}{name:<12} ({what}): {times}")
    kin = SafetyFilter.default("ur10").kinematics
    with torch.no_grad():
        t_kin = statistics.median(timed(lambda: kin.metrics(q), args.budget))  # float64 as above
        t_grad = statistics.median(timed(lambda: kin.manipulability_and_grad(q), args.budget))
    print(f"  of which kinematics (eager): metrics {t_kin * 1e6:.0f} us, d mu / dq {t_grad * 1e6:.0f} us")


if __name__ == "__main__":
    main()
