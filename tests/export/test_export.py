"""ur10rl.export: files and metadata, parity with the env and the eager actor, plain-torch loading, ONNX."""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from ur10rl.envs.observations import OBSERVATION_LAYOUT, OBSERVATION_SIZE

TOL = 1e-5
READY = [0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0]


def env_of(trained, n: int, seed: int, acceleration: float = 4.0):
    """The run's kinematic env, every arm following speedJ at ``acceleration``."""
    from ur10rl.envs import make_env_from_config
    from ur10rl.envs.config import EnvConfig, MotionRanges

    cfg = EnvConfig(
        name="kinematic", num_envs=n, seed=seed, motion=MotionRanges([acceleration, acceleration])
    )
    return make_env_from_config(
        cfg, trained.task_config(curriculum_radius=None), trained.robot, trained.safety
    )


def env_starts(trained, n: int, seed: int = 9) -> tuple[torch.Tensor, torch.Tensor]:
    """(q (n, 6), target (n, 3)) of the run's env after a reset: NORMAL states (Algorithm 5 at rest)
    away from the filter's thresholds, as the env starts them."""
    env = env_of(trained, n, seed=seed)
    try:
        env.reset()
        return env.q.clone(), env.target.clone()
    finally:
        env.close()


def test_export_writes_the_files_and_the_metadata(tiny_run, exported):
    from ur10rl.kinematics import load_robot_model

    assert set(exported) == {"pt", "pt2", "json"}
    assert all(p.is_file() and p.parent == tiny_run for p in exported.values())
    meta = json.loads(exported["json"].read_text())
    model = load_robot_model("ur10")
    assert meta["signature"] == "qd_cmd = policy(q, qd, target)"
    assert meta["robot"]["name"] == "ur10" and meta["dt_s"] == 0.05
    assert meta["joint_velocity_limits_rad_s"] == list(model.qd_max)
    assert meta["success_tolerance_m"] == 0.02 and "Base" in meta["frame"]
    assert meta["task"]["name"] == "reach3d" and meta["task"]["targets_in_start_cell"] is True
    layout = meta["observation"]["layout"]
    assert [(e["name"], e["size"]) for e in layout] == list(OBSERVATION_LAYOUT)
    assert layout[-1]["offset"] + layout[-1]["size"] == OBSERVATION_SIZE == meta["observation"]["size"]
    assert meta["safety_filter"]["included"] is True
    motion = meta["motion"]  # what the filter assumes, from conf/robot/ur10.yaml
    assert motion["acceleration_rad_s2"] == model.motion.acceleration and motion["control_hz"] == 125.0
    assert (motion["latency_cycles"], motion["period_cycles"]) == (model.motion.latency_cycles, 7)
    files = meta["files"]
    assert files["pt2"]["batch"]["max"] == 255 and files["pt"]["batch"]["max"] is None
    assert "reset()" in files["pt"]["latch"] and "latched_out" in files["pt2"]["latch"]
    assert files["pt2"]["signature"].startswith("qd_cmd, latched_out")
    assert meta["versions"]["torch"] == importlib.metadata.version("torch")
    assert (
        meta["source"]["run_dir"] == str(tiny_run.resolve())
        and len(meta["source"]["checkpoint_sha256"]) == 64
    )
    assert not list(tiny_run.glob(".export-*"))  # the staging folder is gone


def test_the_exported_policy_replays_the_env_step_for_step(tiny_run, exported):
    """policy.pt, fed the env's measured states and command in effect, asks what the env's actor asked;
    its own step filters that as an eager filter in front of a robot does (deployed timing: whole CB3
    cycles, its own latch and the command it sent last)."""
    from ur10rl.export import load_trained_policy

    trained = load_trained_policy(tiny_run)
    scripted = torch.jit.load(str(exported["pt"]))
    scripted.reset()
    reference = trained.safety_filter().double()
    env = env_of(trained, 24, seed=5)
    td = env.reset()
    done = torch.zeros(24, dtype=torch.bool)
    latched, prev = torch.zeros(24, dtype=torch.bool), torch.zeros(24, 6, dtype=torch.float64)
    env_cmd = torch.zeros(24, 6)  # the command in effect in the env (what its observation holds)
    checked = 0
    try:
        for _ in range(40):
            q, qd, target = env.q.clone(), env.qd.clone(), env.target.clone()
            with set_interaction_type(InteractionType.DETERMINISTIC), torch.no_grad():
                td = trained.actor(td)
            asked = td["action"] * env.kin.qd_max
            nxt = env.step(td)["next"]
            with torch.no_grad():
                info = scripted.forward_with_info(q, qd, target)
                mine = scripted.step(q, qd, target, torch.zeros(24, dtype=torch.bool), env_cmd)  # the env's
                accel = torch.full((24,), 4.0, dtype=torch.float64)
                want, f = reference(q.double(), qd.double(), info["qd_policy"].double(), latched, accel, prev)
            latched, prev, env_cmd = f["emergency_stop"], want, env.qd_cmd.clone()
            alive = ~done
            assert (mine["qd_policy"] - asked)[alive].abs().max() <= TOL  # same observation, same command
            assert (info["qd_cmd"].double() - want)[alive].abs().max() <= TOL
            checked += int(alive.sum())
            done |= nxt["done"].reshape(-1)
            td = nxt
    finally:
        env.close()
    assert checked > 24 * 10


def test_torch_export_matches_the_eager_policy(tiny_run, exported):
    from ur10rl.export import load_trained_policy
    from ur10rl.export.artifacts import _polynomial_solver

    eager = _polynomial_solver(load_trained_policy(tiny_run).deployed(True))  # the solver the program uses
    program = torch.export.load(str(exported["pt2"])).module()
    torch.manual_seed(0)
    for n in (1, 16):
        q = torch.tensor([READY]) + 0.3 * torch.randn(n, 6)
        qd, target = 0.2 * torch.randn(n, 6), torch.tensor([[0.6, 0.2, 0.4]]) + 0.1 * torch.randn(n, 3)
        latched, prev = torch.zeros(n, dtype=torch.bool), 0.1 * torch.randn(n, 6)
        with torch.no_grad():
            qd_cmd, latched_out, _ = program(q, qd, target, latched, prev)
            ref = eager.step(q, qd, target, latched, prev)
        assert (qd_cmd - ref["qd_cmd"]).abs().max() <= TOL
        assert torch.equal(latched_out, ref["emergency_stop"])


def test_the_deterministic_action_is_torchrls_even_when_tanh_saturates(tiny_run):
    from tensordict import TensorDict

    from ur10rl.export import actor_network, load_trained_policy

    trained = load_trained_policy(tiny_run)
    net = actor_network(trained.actor)
    with torch.no_grad():
        net[1][-1].weight.mul_(200.0)  # shared with the actor: its loc now saturates tanh
        obs = 3.0 * torch.randn(64, OBSERVATION_SIZE)
        with set_interaction_type(InteractionType.DETERMINISTIC):
            expected = trained.actor(TensorDict({"observation": obs}, [64]))["action"]
        limit = 1.0 - torch.finfo(torch.float32).resolution
        mine = torch.tanh(net(obs)[0]).clamp(-limit, limit)
    assert bool((expected.abs() >= limit).any())
    assert torch.equal(mine, expected)


def test_an_emergency_stop_stays_until_reset(exported):
    """Driven into an emergency stop (Algorithm 5 on the measured state), policy.pt returns zeros on
    every later call, at any state, and says so, until reset(); the explicit-state program likewise
    until its caller clears the latch it fed back."""
    policy = torch.jit.load(str(exported["pt"]))
    program = torch.export.load(str(exported["pt2"])).module()
    home = torch.tensor([[0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]])  # doubly singular
    ready = torch.tensor([READY])
    target, qd = torch.tensor([[0.6, 0.2, 0.4]]), torch.zeros(1, 6)
    policy.reset()
    with torch.no_grad():
        stop = policy.forward_with_info(home, qd, target)
        later = [policy.forward_with_info(ready + 0.1 * k, qd, target) for k in range(5)]
        plain = policy(ready, qd, target)
        policy.reset()
        again = policy.forward_with_info(ready, qd, target)
        cmd, latched, response = program(
            home, qd, target, torch.zeros(1, dtype=torch.bool), torch.zeros(1, 6)
        )
        held, still, _ = program(ready, qd, target, latched, cmd)
    assert bool(stop["emergency_stop"]) and int(stop["current_response"]) == 3
    assert torch.equal(stop["qd_cmd"], torch.zeros(1, 6))
    assert all(bool(x["emergency_stop"]) and torch.equal(x["qd_cmd"], torch.zeros(1, 6)) for x in later)
    assert torch.equal(plain, torch.zeros(1, 6))
    assert not bool(again["emergency_stop"]) and float(again["qd_cmd"].abs().max()) > 0.0
    assert bool(latched) and int(response) == 3 and bool(still) and torch.equal(held, torch.zeros(1, 6))


def test_the_latch_refuses_a_batch_change_and_resets_per_row(exported):
    policy = torch.jit.load(str(exported["pt"]))
    home = torch.tensor([[0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]])
    q = torch.cat([home, torch.tensor([READY])])
    target, qd = torch.tensor([[0.6, 0.2, 0.4]]).expand(2, 3), torch.zeros(2, 6)
    policy.reset()
    with torch.no_grad():
        assert policy.forward_with_info(q, qd, target)["emergency_stop"].tolist() == [True, False]
        with pytest.raises(Exception, match="reset"):  # TorchScript raises it as torch.jit.Error
            policy(q[:1], qd[:1], target[:1])
        policy.reset(torch.tensor([True, False]))
        assert not bool(policy.forward_with_info(q[[1, 1]], qd, target)["emergency_stop"].any())


def test_policy_pt_loads_and_runs_in_a_process_without_ur10rl(tmp_path, exported):
    """-I -S: no site hooks (so no editable install), no cwd on the path; only torch's folder is added."""
    from ur10rl.export import load_trained_policy

    site = str(Path(torch.__file__).resolve().parents[1])
    code = f"""
import json, sys
sys.path.append({site!r})
try:
    import ur10rl
    raise SystemExit("ur10rl is importable here")
except ImportError:
    pass
import torch
policy = torch.jit.load({str(exported["pt"])!r})
q = torch.tensor({[READY, [0.3, -1.2, 1.4, -1.8, -1.4, 0.2]]!r})
with torch.no_grad():
    out = policy(q, torch.zeros(2, 6), torch.tensor([[0.6, 0.2, 0.4], [0.4, -0.3, 0.5]]))
assert out.dtype == torch.float32 and out.shape == (2, 6)
print(json.dumps(out.tolist()))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    argv = [sys.executable, "-I", "-S", "-c", code]
    proc = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = torch.tensor(json.loads(proc.stdout.strip().splitlines()[-1]))
    eager = load_trained_policy(exported["pt"].parent).deployed(True)
    q = torch.tensor([READY, [0.3, -1.2, 1.4, -1.8, -1.4, 0.2]])
    with torch.no_grad():
        ref = eager(q, torch.zeros(2, 6), torch.tensor([[0.6, 0.2, 0.4], [0.4, -0.3, 0.5]]))
    assert (got - ref).abs().max() <= TOL


def test_export_without_the_filter_returns_the_bare_command(tiny_run, tmp_path):
    from ur10rl.export import export_run, load_trained_policy

    paths = export_run(tiny_run, tmp_path / "bare", with_filter=False, formats=("pt",))
    bare = torch.jit.load(str(paths["pt"]))
    assert json.loads(paths["json"].read_text())["safety_filter"]["included"] is False
    eager = load_trained_policy(tiny_run).deployed(with_filter=False)
    q = torch.tensor([[0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]])  # singular: a filter would stop
    args = (q, torch.zeros(1, 6), torch.tensor([[0.6, 0.2, 0.4]]))
    with torch.no_grad():
        bare.reset()
        assert (bare(*args) - eager.policy_command(*args, torch.zeros(1, 6))).abs().max() <= TOL
        assert float(bare(*args).abs().max()) > 0.0
        assert not bool(bare.with_filter)


def test_adding_a_format_keeps_the_others_in_policy_json(tiny_run, tmp_path):
    """A second export into the same folder (formats=[pt2] after [pt]) lists both files; one of the
    other kind (with the filter, after the bare policy) lists only its own, and a file gone is dropped."""
    from ur10rl.export import export_run

    out = tmp_path / "deploy"
    files = lambda: json.loads((out / "policy.json").read_text())["files"]  # noqa: E731
    export_run(tiny_run, out, with_filter=False, formats=("pt",))
    export_run(tiny_run, out, with_filter=False, formats=("pt2",))
    assert set(files()) == {"pt", "pt2"} and files()["pt"]["file"] == "policy.pt"
    (out / "policy.pt2").unlink()
    export_run(tiny_run, out, with_filter=False, formats=("pt",))
    assert set(files()) == {"pt"}
    export_run(tiny_run, out, with_filter=False, formats=("pt2",))
    export_run(tiny_run, out, with_filter=True, formats=("pt",))  # another policy: pt2 is not its
    assert set(files()) == {"pt"}


@pytest.mark.slow
def test_policy_onnx_runs_in_onnxruntime(tiny_run, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    from ur10rl.export import export_run, load_trained_policy, onnx_available
    from ur10rl.export.artifacts import _polynomial_solver

    if not onnx_available():
        pytest.skip("the onnx extra (onnx, onnxscript) is not installed")
    trained = load_trained_policy(tiny_run)
    paths = export_run(tiny_run, tmp_path / "onnx", formats=("onnx",))
    session = ort.InferenceSession(str(paths["onnx"]), providers=["CPUExecutionProvider"])
    q, target = env_starts(trained, 32)
    qd = 0.05 * torch.randn(32, 6)
    eager = _polynomial_solver(trained.deployed(True))  # the solver the ONNX graph uses
    for rows in (slice(0, 1), slice(0, 32)):
        n = q[rows].shape[0]
        latched, prev = torch.zeros(n, dtype=torch.bool), torch.zeros(n, 6)
        feed = {"q": q[rows].numpy(), "qd": qd[rows].numpy(), "target": target[rows].numpy(),
                "latched": latched.numpy(), "qd_prev": prev.numpy()}  # fmt: skip
        out, latched_out, _ = session.run(None, feed)
        with torch.no_grad():
            ref = eager.step(q[rows], qd[rows], target[rows], latched, prev)
        assert (
            out.shape == tuple(ref["qd_cmd"].shape)
            and (torch.from_numpy(out) - ref["qd_cmd"]).abs().max() <= 1e-4
        )
        assert latched_out.tolist() == ref["emergency_stop"].tolist()


def test_policy_aoti_matches_the_program_and_keeps_its_stop(tiny_run, tmp_path):
    """policy_aoti.pt2 (AOTInductor, B = 1): the eager step's command on NORMAL and random states, an
    emergency stop (singular state, then a NaN) that stays through CompiledPolicy until reset(), inputs
    of another shape or dtype refused, and the CPU it was compiled for recorded and checked."""
    from ur10rl.export import CompiledPolicy, export_run, load_trained_policy
    from ur10rl.export.artifacts import _polynomial_solver, cxx_compiler

    if cxx_compiler() is None:
        pytest.skip("format aoti needs a C++ compiler")
    trained = load_trained_policy(tiny_run)
    paths = export_run(tiny_run, tmp_path / "aoti", formats=("aoti",))
    assert set(paths) == {"aoti", "json"} and paths["aoti"].name == "policy_aoti.pt2"
    entry = json.loads(paths["json"].read_text())["files"]["aoti"]
    assert entry["batch"] == {"min": 1, "max": 1} and "CompiledPolicy.load" in entry["load"]
    assert entry["compiled_for"]["machine"] == platform.machine()
    assert entry["compiled_for"]["torch"] == torch.__version__
    policy = CompiledPolicy.load(paths["aoti"])
    q_env, target_env = env_starts(trained, 8)
    torch.manual_seed(0)
    q = torch.cat([q_env, torch.tensor([READY]) + 0.3 * torch.randn(8, 6)])
    target = torch.cat([target_env, torch.tensor([[0.6, 0.2, 0.4]]) + 0.1 * torch.randn(8, 3)])
    qd, prev = 0.2 * torch.randn(16, 6), 0.1 * torch.randn(16, 6)
    eager = _polynomial_solver(trained.deployed(True))  # the solver the program uses
    no = torch.zeros(1, dtype=torch.bool)
    moved = 0
    for i in range(16):
        row = slice(i, i + 1)
        with torch.no_grad():
            cmd, latched, response = policy.program(q[row], qd[row], target[row], no, prev[row])
            ref = eager.step(q[row], qd[row], target[row], no, prev[row])
        assert (cmd - ref["qd_cmd"]).abs().max() <= TOL
        assert torch.equal(latched, ref["emergency_stop"]) and torch.equal(response, ref["current_response"])
        moved += int(cmd.abs().max() > 0.0)
    assert moved >= 8
    home = torch.tensor([[0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]])  # doubly singular
    ready, zero = torch.tensor([READY]), torch.zeros(1, 6)
    goal = torch.tensor([[0.6, 0.2, 0.4]])
    policy.reset()
    assert float(policy(ready, zero, goal).abs().max()) > 0.0
    stop = policy.step(home, zero, goal)
    later = [policy.step(ready + 0.1 * k, zero, goal) for k in range(3)]
    assert bool(stop["emergency_stop"]) and int(stop["current_response"]) == 3
    assert all(bool(x["emergency_stop"]) and torch.equal(x["qd_cmd"], zero) for x in [stop, *later])
    policy.reset()
    assert float(policy(ready, zero, goal).abs().max()) > 0.0
    bad = ready.clone()
    bad[0, 2] = float("nan")
    assert torch.equal(policy(bad, zero, goal), zero) and bool(policy.latched)
    assert torch.equal(policy(ready, zero, goal), zero)  # still latched
    policy.reset()
    with pytest.raises(ValueError, match=r"q must be a \(1, 6\) float32"):
        policy(ready.expand(2, 6), zero.expand(2, 6), goal.expand(2, 3))
    with pytest.raises(ValueError, match="target must be"):
        policy(ready, zero, goal.double())
    with pytest.raises(ValueError, match="compiled for speedJ"):
        policy.set_acceleration(2.0 * policy.acceleration)
    meta = json.loads(paths["json"].read_text())
    meta["files"]["aoti"]["compiled_for"]["machine"] = "riscv64"
    other = tmp_path / "other.json"
    other.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="compiled for machine riscv64"):
        CompiledPolicy.load(paths["aoti"], other)


def run_cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ur10rl.cli.export", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def test_cli_exports_and_bad_input_fails_in_one_line_writing_nothing(tiny_run, tmp_path):
    out = run_cli([f"checkpoint={tiny_run}", f"out_dir={tmp_path / 'ok'}", "formats=[pt]"], tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    assert sorted(p.name for p in (tmp_path / "ok").iterdir()) == ["policy.json", "policy.pt"]
    not_a_checkpoint = tmp_path / "notes.pt"
    not_a_checkpoint.write_text("hello")
    for bad in ([], [f"checkpoint={not_a_checkpoint}"]):
        dest = tmp_path / "bad"
        res = run_cli([*bad, f"out_dir={dest}"], tmp_path)
        lines = [line for line in res.stderr.splitlines() if line.strip()]
        assert res.returncode != 0 and len(lines) == 1 and lines[0].startswith("ur10rl-export:"), res.stderr
        assert not dest.exists() or not any(dest.iterdir())
    assert not (tmp_path / "outputs").exists()


@pytest.mark.parametrize(
    ("where", "formats", "message"),
    [
        ("missing", None, "no checkpoint"),
        ("run", ("pt", "tflite"), "unknown export format"),
        ("run", ("pt", "aoti"), "format aoti needs a C[+][+] compiler: /nonexistent/g[+][+]"),
    ],
)
def test_export_run_rejects_bad_input_before_writing(
    tiny_run, tmp_path, monkeypatch, where, formats, message
):
    from ur10rl.export import export_run

    monkeypatch.setenv("CXX", "/nonexistent/g++")  # only the aoti format asks for a compiler
    source = tiny_run if where == "run" else tmp_path / "missing"
    with pytest.raises((FileNotFoundError, ValueError), match=message):
        export_run(source, tmp_path / "dest", formats=formats)
    assert not (tmp_path / "dest").exists() or not any((tmp_path / "dest").iterdir())


def test_the_export_config_composes_into_its_schema():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from ur10rl.cli.export import ExportConfig
    from ur10rl.paths import conf_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("export", overrides=["checkpoint=x", "formats=[pt]"]))
    assert isinstance(cfg, ExportConfig) and cfg.formats == ["pt"] and cfg.with_filter is True
