"""ur10rl-eval: well-formed eval.json, datasets and plots; baselines; exported files; bad held-out files."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from ur10rl.evaluation import EvalConfig, HeldOutError, evaluate, read_pairs
from ur10rl.safety import CLASSES

READY = [0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0]
METHODS = ("policy", "no_safety", "classical")


@pytest.fixture(scope="module")
def checkpoint_eval(short_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("ckpt_eval")
    return evaluate(EvalConfig(checkpoint=str(short_run), episodes=12, plot_episodes=3), out), out


def test_eval_of_a_checkpoint_writes_well_formed_json_datasets_and_plots(checkpoint_eval):
    doc, out = checkpoint_eval
    on_disk = json.loads((out / "eval.json").read_text())
    assert on_disk["methods"] == doc["methods"] and set(doc["methods"]) == set(METHODS)
    assert doc["episodes"] == 12 and doc["backend"] == "kinematic" and doc["dt_s"] == 0.05
    for name, s in doc["methods"].items():
        assert s["episodes"] == 12 and 0.0 <= s["success_rate"] <= 1.0
        lo, hi = s["success_ci95"]
        assert 0.0 <= lo <= s["success_rate"] <= hi <= 1.0
        assert sum(s["outcomes"].values()) == 12
        assert math.isclose(sum(s["fuzzy_class_share"].values()), 1.0, abs_tol=1e-9)
        assert s["final_distance_m"]["mean"] > 0.0 and s["min_mu"]["worst"] <= s["min_mu"]["mean"]
        assert s["max_kappa"]["worst"] >= s["max_kappa"]["mean"] >= 1.0
        data = np.load(out / f"trajectories_{name}.npz")
        rows = int(data["step"].shape[0])
        assert data["q"].shape == (rows, 6) and data["tcp"].shape == (rows, 3) and data["mu"].shape == (rows,)
        assert set(np.unique(data["episode"])) == set(range(12))
        last = np.r_[data["episode"][1:] != data["episode"][:-1], True]  # final state of each episode
        assert np.isnan(data["qd_cmd"][last]).all() and np.isfinite(data["qd_cmd"][~last]).all()
        assert list(data["class_names"]) == list(CLASSES) and data["fuzzy_class"].max() < len(CLASSES)
    for png in ("tcp_paths.png", "mu_distance.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in METHODS:
        assert name in doc["table"]


def test_an_exported_policy_pt_evaluates_like_its_checkpoint(short_run, checkpoint_eval, tmp_path):
    from ur10rl.export import export_run

    paths = export_run(short_run, tmp_path / "export", formats=("pt",))
    doc = evaluate(
        EvalConfig(policy=str(paths["pt"]), episodes=12, plots=False, trajectories=False), tmp_path / "ev"
    )
    ref = checkpoint_eval[0]["methods"]
    for name in METHODS:
        got, want = doc["methods"][name], ref[name]
        assert got["outcomes"] == want["outcomes"], name
        assert math.isclose(got["final_distance_m"]["mean"], want["final_distance_m"]["mean"], rel_tol=1e-5)


def test_the_classical_planner_through_the_filter_and_without_it(short_run):
    """Algorithm 1's goal plus a straight joint-space line at 0.5 rad/s: unfiltered, the arm goes where
    the line goes, and the env judges what it went through (Algorithm 5 on the executed states, the
    capsules); through the filter, on the same pairs, no episode ends in a stop or a collision."""
    from ur10rl.evaluation.config import ClassicalConfig
    from ur10rl.evaluation.controllers import ClassicalPlanner, guarded
    from ur10rl.evaluation.episodes import sample_pairs
    from ur10rl.evaluation.runners import EnvRunner, Outcome
    from ur10rl.export import load_trained_policy
    from ur10rl.kinematics import load_kinematics

    trained = load_trained_policy(short_run)
    task = trained.task_config(curriculum_radius=None, horizon_s=10.0)
    runner = EnvRunner("kinematic", task, trained.robot, trained.safety, seed=4)
    env = runner.make_env(16)
    starts, targets = sample_pairs(env, 16)
    env.close()
    kin = load_kinematics(trained.robot, dtype=torch.float64)
    bad = (int(Outcome.EMERGENCY_STOP), int(Outcome.COLLISION), int(Outcome.PROTECTIVE_STOP))
    planner = ClassicalPlanner(kin, ClassicalConfig(), task.dt)
    off = runner.run(guarded(planner, trained.safety_filter(), enforce=False), starts, targets)
    assert bool(planner.planned.all()) and not bool(off.emergency_stop.any())  # the filter only reported
    assert float(off.qd_cmd.abs().amax()) <= 0.5 + 1e-6  # its speed cap (rad/s)
    assert torch.equal(off.qd_cmd, off.qd_policy)  # off: nothing filtered
    assert any(int(o) in bad for o in off.outcome)  # straight lines cross low-mu regions and the arm itself
    planner = ClassicalPlanner(kin, ClassicalConfig(), task.dt)
    on = runner.run(guarded(planner, trained.safety_filter(), enforce=True), starts, targets)
    assert not any(int(o) in bad for o in on.outcome), on.outcome.tolist()


def test_the_env_passes_commands_through_when_its_filter_is_off(short_run):
    from tensordict import TensorDict

    from ur10rl.evaluation.runners import EnvRunner
    from ur10rl.export import load_trained_policy
    from ur10rl.motion import speedj_period

    trained = load_trained_policy(short_run)
    runner = EnvRunner("kinematic", trained.task_config(), trained.robot, trained.safety, latency_cycles=0)
    env = runner.make_env(2)
    start = torch.tensor([READY, READY])
    start[1, 0] = env.kin.q_max[0] - 0.1  # 0.1 rad from the base's limit: a filter would cut this
    env.set_evaluation_set(start, torch.tensor([[0.6, 0.2, 0.4], [0.6, 0.2, 0.4]]))
    env.set_safety_filter(False)
    env.reset()
    action = torch.full((2, 6), 1.0)
    nxt = env.step(TensorDict({"action": action}, batch_size=[2]))["next"]
    env.close()
    cmd = action * env.kin.qd_max
    bound = torch.minimum(torch.full((2, 1), runner.acceleration), env.kin.qdd_max)
    late = torch.zeros(2, dtype=torch.long)
    zero = torch.zeros(2, 6)
    q_k, _ = speedj_period(start, zero, cmd, zero, bound, late, env.timing.cycle_s, env.timing.cycles)
    assert torch.allclose(env.q, q_k[:, -1], atol=1e-6)  # the command ran as it was: nothing was cut
    assert not bool(nxt["info", "emergency_stop"].any())


@pytest.mark.slow
def test_pybullet_backend_runs(short_run, tmp_path):
    pytest.importorskip("pybullet")
    cfg = EvalConfig(checkpoint=str(short_run), backend="pybullet", episodes=3, baselines=["classical"],
                     plots=False)  # fmt: skip
    doc = evaluate(cfg, tmp_path)
    assert set(doc["methods"]) == {"policy", "classical"} and doc["backend"] == "pybullet"
    assert sum(doc["methods"]["policy"]["outcomes"].values()) == 3


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


GOOD_STARTS = "q1,q2,q3,q4,q5,q6\n0,-1.5708,1.5708,-1.5708,-1.5708,0\n0.3,-1.2,1.4,-1.8,-1.4,0.2\n"
GOOD_TARGETS = "x,y,z\n0.6,0.2,0.4\n0.4,-0.3,0.5\n"


S, T = GOOD_STARTS, GOOD_TARGETS
BAD_FILES = {
    "start-header": (
        "q1,q2,q3,q4,q5\n0,0,0,0,0\n",
        T,
        r"starts\.csv line 1: header must be q1,q2,q3,q4,q5,q6",
    ),
    "target-header": (S, "x,y\n0.6,0.2\n", r"targets\.csv line 1: header must be x,y,z"),
    "value-count": (S + "0,0,0\n", T, r"starts\.csv line 4: expected 6 values, got 3"),
    "nan": (S.replace("0.3,", "nan,"), T, r"starts\.csv line 3: q1 is nan"),
    "not-a-number": (S, T.replace("0.5\n", "abc\n"), r"targets\.csv line 3: z = 'abc' is not a number"),
    "joint-limit": (S.replace("1.4,", "4.0,"), T, r"starts\.csv line 3: q3 = 4\.0000 rad is outside"),
    "out-of-reach": (S, T.replace("0.4,-0.3", "2.5,-0.3"), r"targets\.csv line 3: .* unreachable"),
    "base-column": (S, T.replace("0.6,0.2,0.4", "0.0,0.0,0.3"), r"targets\.csv line 2: .* unreachable"),
    "row-count": (S, T + "0.5,0.1,0.3\n", r"has 2 rows and .*targets\.csv 3"),
}


@pytest.mark.parametrize(("starts", "targets", "message"), list(BAD_FILES.values()), ids=list(BAD_FILES))
def test_a_bad_held_out_file_names_its_row(tmp_path, starts, targets, message):
    from ur10rl.kinematics import load_kinematics

    kin = load_kinematics("ur10", dtype=torch.float64)
    with pytest.raises(HeldOutError, match=message):
        read_pairs(kin, write(tmp_path / "starts.csv", starts), write(tmp_path / "targets.csv", targets))


def test_good_held_out_files_are_read_and_the_cli_rejects_a_bad_one_in_one_line(short_run, tmp_path):
    from ur10rl.kinematics import load_kinematics

    kin = load_kinematics("ur10", dtype=torch.float64)
    starts, targets = read_pairs(
        kin, write(tmp_path / "s.csv", GOOD_STARTS), write(tmp_path / "t.csv", GOOD_TARGETS)
    )
    assert starts.shape == (2, 6) and targets.shape == (2, 3) and float(targets[1, 1]) == -0.3
    bad = write(tmp_path / "bad.csv", GOOD_STARTS.replace("-1.2", "inf"))
    run = tmp_path / "evalrun"
    proc = subprocess.run(
        [sys.executable, "-m", "ur10rl.cli.evaluate", f"checkpoint={short_run}", f"eval.starts_file={bad}",
         f"eval.targets_file={tmp_path / 't.csv'}", f"hydra.run.dir={run}"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr[-2000:]
    assert "bad.csv line 3: q2 is inf" in lines[0] and not run.exists()


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"), [(0, 32, 0.0, 0.10718), (5, 10, 0.23659, 0.76341), (10, 10, 0.72246, 1.0)]
)
def test_wilson_interval_matches_the_closed_form(k, n, lo, hi):
    from ur10rl.evaluation.metrics import wilson_interval

    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=2e-5)


def test_the_eval_config_composes_into_its_schema_and_validates():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ur10rl.evaluation.config import register_schema
    from ur10rl.paths import conf_dir

    register_schema()
    with initialize_config_dir(config_dir=str(conf_dir() / "evaluation"), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("eval", overrides=["checkpoint=x", "backend=pybullet"]))
    assert isinstance(cfg, EvalConfig) and cfg.validate().backend == "pybullet"
    assert set(cfg.baselines) == {"classical", "no_safety"} and cfg.eval.starts_file is None
    with pytest.raises(ValueError, match="exactly one of"):
        EvalConfig().validate()
    assert cfg.device == "cpu"
    with pytest.raises(ValueError, match="device=cuda:9 is not available"):  # no machine has 10 GPUs here
        EvalConfig(checkpoint="x", device="cuda:9").validate()
    with pytest.raises(ValueError, match="device=cuda needs backend=kinematic"):
        EvalConfig(checkpoint="x", backend="pybullet", device="cuda").validate()


def test_policy_json_carries_the_runs_task_to_the_evaluation(short_run, tmp_path):
    # policy= builds its held-out pairs from the task in policy.json (an xz-plane run gets xz pairs);
    # a policy.json from before the task was stored falls back to its timing and tolerance
    from ur10rl.evaluation.run import load_subject
    from ur10rl.export import export_run

    paths = export_run(short_run, tmp_path / "export", formats=("pt",))
    meta_path = paths["pt"].with_name("policy.json")
    meta = json.loads(meta_path.read_text())
    meta["task"]["plane"], meta["task"]["curriculum_radius"] = "xz", 0.1
    meta["task"]["workspace_targets"] = 0.0  # as an xz-plane run has it (conf/task/paper_xz.yaml)
    meta_path.write_text(json.dumps(meta))
    task = load_subject(EvalConfig(policy=str(paths["pt"]))).task
    assert task.plane == "xz" and task.curriculum_radius is None
    del meta["task"]
    meta_path.write_text(json.dumps(meta))
    task = load_subject(EvalConfig(policy=str(paths["pt"]))).task
    assert task.plane is None and task.dt == meta["dt_s"] and task.horizon_s == meta["horizon_s"]


def test_targets_unreachable_from_the_start_cell_are_reported_and_not_run(short_run, tmp_path):
    from ur10rl.envs import make_env
    from ur10rl.kinematics import load_kinematics
    from ur10rl.kinematics.cells import SingularityCells, reachable

    kin = load_kinematics("ur10", dtype=torch.float64)
    env = make_env("kinematic", num_envs=256, seed=12345, task_overrides={"targets_in_start_cell": False})
    env.reset()
    q0, tgt = env.q.double(), env.target.double()
    ok = reachable(kin, q0, tgt, min_mu=0.01, max_kappa=100.0).ok
    bad = int((~ok).nonzero()[0])  # the first sampler drew some targets of other cells
    rows = [*(ok.nonzero().flatten()[:3].tolist()), bad]
    s = "q1,q2,q3,q4,q5,q6\n" + "".join(",".join(f"{v:.17g}" for v in q0[i].tolist()) + "\n" for i in rows)
    t = "x,y,z\n" + "".join(",".join(f"{v:.17g}" for v in tgt[i].tolist()) + "\n" for i in rows)
    cfg = EvalConfig(checkpoint=str(short_run), baselines=[], plots=False, trajectories=False)
    cfg.eval.starts_file, cfg.eval.targets_file = (
        str(write(tmp_path / "s.csv", s)),
        str(write(tmp_path / "t.csv", t)),
    )
    doc = evaluate(cfg, tmp_path / "ev")
    flagged = doc["held_out"]["unreachable_from_start_cell"]
    assert (flagged["pairs"], flagged["count"], doc["episodes"]) == (4, 1, 3)
    assert flagged["rows"][0]["row"] == 3 and flagged["rows"][0]["target"] == pytest.approx(tgt[bad].tolist())
    assert flagged["rows"][0]["start_cell"] == SingularityCells(kin.model).index(q0[bad]).tolist()
    near = torch.tensor(flagged["rows"][0]["nearest_reachable"], dtype=torch.float64)
    assert flagged["rows"][0]["distance_m"] == pytest.approx(float((near - tgt[bad]).norm()))
    assert bool(reachable(kin, q0[bad : bad + 1], near[None], min_mu=0.01, max_kappa=100.0).ok[0])
    assert doc["methods"]["policy"]["episodes"] == 3 and "1 of 4 pairs not run" in doc["table"]
    cfg.eval.starts_file = str(write(tmp_path / "s1.csv", "q1,q2,q3,q4,q5,q6\n" + s.splitlines()[-1] + "\n"))
    cfg.eval.targets_file = str(write(tmp_path / "t1.csv", "x,y,z\n" + t.splitlines()[-1] + "\n"))
    with pytest.raises(HeldOutError, match="none of the 1 targets is reachable"):
        evaluate(cfg, tmp_path / "ev1")
    assert not (tmp_path / "ev1").exists()


def test_workspace_targets_are_drawn_by_position_and_the_unreachable_ones_reported(short_run, tmp_path):
    from ur10rl.evaluation.config import HeldOutConfig

    cfg = EvalConfig(checkpoint=str(short_run), episodes=48, baselines=[], plots=False, trajectories=False,
                     eval=HeldOutConfig(targets="workspace"))  # fmt: skip
    doc = evaluate(cfg, tmp_path / "ws")
    flagged = doc["held_out"]["unreachable_from_start_cell"]
    assert doc["held_out"]["targets"] == "workspace" and flagged["pairs"] == 48
    assert doc["methods"]["policy"]["episodes"] == 48 - flagged["count"] > 0
    assert all(r["distance_m"] > 0 and len(r["nearest_reachable"]) == 3 for r in flagged["rows"])
    cfg.eval = HeldOutConfig()
    cell = evaluate(cfg, tmp_path / "cell")["held_out"]
    assert cell["targets"] == "cell" and cell["unreachable_from_start_cell"]["count"] == 0
