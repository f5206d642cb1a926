"""collector=ray: TorchRL's RayCollector on a local Ray of 2 CPUs, 2 remote collectors.

One Ray for the module (started here, so the collectors' runtime lease leaves it up between tests):
the remote envs get the learner's weights (the observation normalizer included) and the curriculum
radius; a collector actor killed mid-run stops a smoke training with a message that names it and a
checkpoint, from which the run resumes and finishes (held-out evaluation, export). After the module
no Ray process is left.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
import torch

ray = pytest.importorskip("ray")

from test_train import TINY, composed  # noqa: E402

from ur10rl.rl.distributed import CollectorConfig, CollectorLost, RayEnvs  # noqa: E402

RAY = [
    "collector=ray",
    "collector.workers=2",
    "eval_targets=[cell]",
    "eval_episodes=4",
    "export_formats=[pt]",
]


def _ray_processes() -> list[int]:
    """PIDs of Ray's daemons and workers started from this process's session."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        if b"raylet" in cmd or b"gcs_server" in cmd or cmd.startswith(b"ray::"):
            found.append(int(pid))
    return found


@pytest.fixture(scope="module")
def local_ray():
    if ray.is_initialized() or _ray_processes():
        pytest.skip("a Ray runtime is already running here")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()
    deadline = time.monotonic() + 20.0
    while _ray_processes() and time.monotonic() < deadline:
        time.sleep(0.5)
    left = _ray_processes()
    for pid in left:  # do not leave them to the rest of the suite, then fail
        os.kill(pid, signal.SIGKILL)
    assert not left, f"Ray processes left after ray.shutdown(): {left}"


@pytest.fixture
def captured(monkeypatch):
    """The RayCollectors the trainer makes, in order."""
    made = []
    make = RayEnvs.make_collector

    def capture(self, *args, **kwargs):
        made.append(make(self, *args, **kwargs))
        return made[-1]

    monkeypatch.setattr(RayEnvs, "make_collector", capture)
    return made


def test_remote_envs_get_the_weights_the_statistics_and_the_radius(local_ray):
    from ur10rl.envs.factory import compose_env_config
    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.rl.models import make_actor_critic

    env_cfg, task_cfg, robot = compose_env_config("kinematic", num_envs=64)
    envs = RayEnvs(CollectorConfig(backend="ray", workers=2), env_cfg, task_cfg, robot)
    actor, _, norm = make_actor_critic(OBSERVATION_SIZE, 6, [32, 32], 0.25)
    envs.set_curriculum_radius(0.4)  # before the actors exist: applied when they start
    try:
        collector = envs.make_collector(actor, 64 * 4)
        batch = next(iter(collector))
        assert batch.shape == (64, 4) and bool(torch.isfinite(batch["observation"]).all())
        assert collector.get_distant_attr("env.curriculum_radius") == [0.4, 0.4]
        envs.set_curriculum_radius(0.7)
        assert collector.get_distant_attr("env.curriculum_radius") == [0.7, 0.7]
        norm.update(batch["observation"])
        collector.update_policy_weights_()
        for remote in collector.get_distant_attr("policy"):
            state = dict(remote.state_dict())
            for key, value in actor.state_dict().items():
                assert torch.equal(state[key], value), key
        first = batch["observation"][:, 0]  # each actor draws its own episodes (its own seed)
        assert not torch.equal(first[:32], first[32:])
    finally:
        envs.close()


def test_more_cpus_than_the_cluster_has_fail_before_any_actor_waits(local_ray):
    from ur10rl.envs.factory import compose_env_config
    from ur10rl.envs.observations import OBSERVATION_SIZE
    from ur10rl.rl.models import make_actor_critic

    env_cfg, task_cfg, robot = compose_env_config("kinematic", num_envs=64)
    envs = RayEnvs(CollectorConfig(backend="ray", workers=4), env_cfg, task_cfg, robot)
    actor, _, _ = make_actor_critic(OBSERVATION_SIZE, 6, [32, 32], 0.25)
    with pytest.raises(ValueError, match=r"4 CPUs, but the Ray cluster has 2"):
        envs.make_collector(actor, 64 * 4)
    assert ray.is_initialized()  # the module's Ray: not this collector's to stop


def test_a_bad_split_fails_naming_it():
    from ur10rl.envs.factory import compose_env_config

    env_cfg, task_cfg, robot = compose_env_config("kinematic", num_envs=63)
    with pytest.raises(ValueError, match=r"multiple of collector\.workers"):
        RayEnvs(CollectorConfig(backend="ray", workers=2), env_cfg, task_cfg, robot)
    with pytest.raises(ValueError, match=r"collector\.backend"):
        CollectorConfig(backend="dask").validate()
    env_cfg.num_envs, env_cfg.device = 64, "cuda"
    with pytest.raises(ValueError, match=r"env\.device='cuda' is not supported"):
        RayEnvs(CollectorConfig(backend="ray", workers=2), env_cfg, task_cfg, robot)


def test_training_on_two_collectors_survives_a_killed_one_through_its_checkpoint(
    local_ray, tmp_path, captured
):
    # a collector actor killed mid-run: the run stops naming it, with the checkpoint of its last update;
    # resumed, the run trains to the end on two new actors, evaluates and exports
    from ur10rl.cli.train import train
    from ur10rl.rl.checkpoint import load_checkpoint

    run = tmp_path / "run"
    run.mkdir()

    def kill_after_two(stats):
        if stats["frames"] == 4096:  # after the second iteration, while the next batch is due
            ray.kill(captured[0].remote_collectors[1])

    with pytest.raises(CollectorLost, match=r"remote collector 1 of 2 died"):
        train(composed([*TINY, *RAY]), run, on_iteration=kill_after_two)
    assert not captured[0].remote_collectors  # the other actor was stopped too
    state = load_checkpoint(run)  # written on the way out, after the last completed update
    assert state["trainer"]["frames"] == 4096 and len(state["rows"]) == 2
    assert state["config"]["collector"]["backend"] == "ray"
    resumed = train(composed([*TINY, *RAY, f"resume={run}"]), run)
    state = load_checkpoint(run)
    assert state["trainer"]["frames"] == 6144 and len(state["rows"]) == 3
    assert len(captured) == 2 and captured[1].num_workers == 2 and not captured[1].remote_collectors
    for name in ("eval.json", "policy.pt", "policy.json"):
        assert (run / name).is_file(), name
    assert 0.0 <= resumed["success_rate"] <= 1.0
