"""B = 1 inference latency of the exported policy against the eager pipeline measured in the same run.

  baseline: the eager ``DeployedPolicy`` (kinematics, fuzzy score, observation, actor, action scaling,
            safety filter as plain PyTorch modules: what ``ur10rl-eval`` runs for a checkpoint)
  policy.pt:   TorchScript (``torch.jit.load``), with the filter and without it
  policy.pt2:  torch.export (``torch.export.load(...).module()``)
  policy.onnx: onnxruntime, CPU (when the onnx extra is installed)
  policy_aoti.pt2: AOTInductor's compiled C++ (``CompiledPolicy``, B = 1; ``--skip-aoti`` leaves it out:
               its compile takes a minute or two here, printed)

Each is one call at B = 1 (policy.pt: ``qd_cmd = policy(q, qd, target)`` with its latch inside;
policy.pt2 and policy.onnx: ``program(q, qd, target, latched, qd_prev)``); prints the median and 99th
percentile of the per-call time and the ratio of the baseline's median to it. The last row is policy.pt
of the revision before the braking-aware filter (``baseline.BEFORE_REAL_ARM``, or ``--before REV``),
exported and timed in the same run (``--skip-before`` leaves it out). A 500 Hz loop has 2 ms per step.

The policy is an untrained actor with the network sizes of ``conf/algo/ppo.yaml`` (weights do not change
the cost), or the one in ``--checkpoint``.

Usage: python scripts/bench_export.py [--threads 1] [--budget 1.0] [--checkpoint outputs/train/<run>]
       [--skip-before | --before REV] [--skip-aoti]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import torch
from baseline import BEFORE_REAL_ARM, run_in, worktree
from benchmachine import machine

# policy.pt of an earlier revision, untrained, timed at B = 1 in its own process (that tree's ur10rl)
BEFORE = r"""
import json, statistics, sys, tempfile, time, warnings
from pathlib import Path
import torch
warnings.filterwarnings("ignore")
torch.set_num_threads(int(sys.argv[1]))
sys.path.insert(0, "scripts")
from bench_export import timed, untrained_run
from ur10rl.export import export_run
with tempfile.TemporaryDirectory() as tmp:
    paths = export_run(untrained_run(Path(tmp)), Path(tmp) / "out", formats=("pt",))
    policy = torch.jit.load(str(paths["pt"]))
    q = torch.tensor([[0.3, -1.2, 1.4, -1.8, -1.4, 0.2]])
    qd, target = torch.full((1, 6), 0.05), torch.tensor([[0.6, 0.2, 0.4]])
    with torch.no_grad():
        samples = sorted(timed(lambda: policy(q, qd, target), float(sys.argv[2])))
print(json.dumps([statistics.median(samples), samples[int(0.99 * (len(samples) - 1))]]))
"""


def timed(fn, budget_s: float, min_reps: int = 50) -> list[float]:
    """Per-call seconds of repeated calls after warm-up, within about ``budget_s``."""
    for _ in range(10):
        fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    samples = []
    for _ in range(max(min_reps, min(20000, int(budget_s / once)))):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return samples


def untrained_run(folder: Path) -> Path:
    """A checkpoint in the trainer's layout with the default config and untrained weights."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.paths import conf_dir
    from ur10rl.rl.checkpoint import save_checkpoint
    from ur10rl.rl.config import TrainConfig, register_schemas
    from ur10rl.rl.models import make_actor_critic

    register_schemas()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(TrainConfig), compose("train")))
    actor, critic, _ = make_actor_critic(OBSERVATION_SIZE, 6, list(cfg.algo.hidden), cfg.algo.init_std)
    state = {
        "trainer": {"actor": actor.state_dict(), "critic": critic.state_dict(), "frames": 0, "iteration": 0},
        "config": OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True),
    }
    save_checkpoint(folder / "checkpoint.pt", state)
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1: fair on a shared machine)")
    parser.add_argument("--budget", type=float, default=1.0, help="seconds of timing per variant")
    parser.add_argument(
        "--checkpoint", default=None, help="a checkpoint or run directory (default: untrained)"
    )
    parser.add_argument("--skip-before", action="store_true", help="leave out the earlier revision's row")
    parser.add_argument("--before", default=BEFORE_REAL_ARM, help="git revision of the last row")
    parser.add_argument("--skip-aoti", action="store_true", help="leave out policy_aoti.pt2 (its compile)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore")
    print(f"# {machine()}")

    from ur10rl.export import CompiledPolicy, export_run, load_trained_policy, onnx_available

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        source = args.checkpoint or untrained_run(folder)
        trained = load_trained_policy(source)
        print(
            f"# policy: hidden {trained.config['algo']['hidden']}, robot {trained.robot}, dt {trained.dt} s"
        )
        paths = export_run(source, folder / "with_filter")
        bare = export_run(source, folder / "bare", with_filter=False, formats=("pt",))
        q = torch.tensor([[0.3, -1.2, 1.4, -1.8, -1.4, 0.2]])
        qd, target = torch.full((1, 6), 0.05), torch.tensor([[0.6, 0.2, 0.4]])
        variants = {"eager pipeline (baseline)": trained.deployed(True)}
        variants["policy.pt (TorchScript)"] = torch.jit.load(str(paths["pt"]))
        variants["policy.pt, no filter"] = torch.jit.load(str(bare["pt"]))
        calls = {name: (lambda m=m: m(q, qd, target)) for name, m in variants.items()}
        program = torch.export.load(str(paths["pt2"])).module()
        latched, prev = torch.zeros(1, dtype=torch.bool), torch.zeros(1, 6)
        calls["policy.pt2 (torch.export)"] = lambda: program(q, qd, target, latched, prev)
        if onnx_available() and "onnx" in paths:
            import onnxruntime as ort

            opts = ort.SessionOptions()
            opts.intra_op_num_threads = args.threads
            session = ort.InferenceSession(str(paths["onnx"]), opts, providers=["CPUExecutionProvider"])
            feed = {"q": q.numpy(), "qd": qd.numpy(), "target": target.numpy(), "latched": latched.numpy(),
                    "qd_prev": prev.numpy()}  # fmt: skip
            calls["policy.onnx (onnxruntime)"] = lambda: session.run(None, feed)
        if not args.skip_aoti:
            t0 = time.perf_counter()
            compiled = export_run(source, folder / "aoti", formats=("aoti",))
            print(f"# policy_aoti.pt2 compiled in {time.perf_counter() - t0:.0f} s")
            aoti = CompiledPolicy.load(compiled["aoti"])
            calls["policy_aoti.pt2 (AOTInductor)"] = lambda: aoti(q, qd, target)
        print(f"{'B = 1':<30}{'median':>10}{'p99':>10}{'vs baseline':>13}")
        base = None
        with torch.no_grad():
            for name, fn in calls.items():
                samples = sorted(timed(fn, args.budget))
                med, p99 = statistics.median(samples), samples[int(0.99 * (len(samples) - 1))]
                base = med if base is None else base
                print(f"{name:<30}{med * 1e3:>8.3f}ms{p99 * 1e3:>8.3f}ms{base / med:>12.2f}x")
    if not args.skip_before:
        out = run_in(
            worktree(args.before),
            f"import sys; sys.argv = ['b', '{args.threads}', '{args.budget}']\n" + BEFORE,
        )
        med, p99 = json.loads(out.strip().splitlines()[-1])
        label = f"policy.pt before ({args.before})"
        print(f"{label:<30}{med * 1e3:>8.3f}ms{p99 * 1e3:>8.3f}ms{base / med:>12.2f}x")
    print("a 500 Hz control loop has 2 ms per step; a 125 Hz one (CB3) 8 ms")


if __name__ == "__main__":
    main()
