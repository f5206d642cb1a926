"""The PyBullet reach env: specs, agreement with the kinematic env, self-collision, ParallelEnv."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from ik_drive import drive, pairs_with_solution
from torchrl.envs.utils import check_env_specs

from ur10rl.envs import compose_env_config
from ur10rl.envs.factory import build_env, make_env_from_config
from ur10rl.envs.pybullet_env import save_gif

pytest.importorskip("pybullet")


def single_world(n: int, **task):
    env_cfg, task_cfg, robot = compose_env_config("pybullet", arms_per_world=n, task_overrides=task or None)
    return build_env(env_cfg, task_cfg, robot, n, seed=0), env_cfg, task_cfg


@pytest.mark.parametrize("n", [1, 3])
def test_specs_of_one_world(n):
    env, *_ = single_world(n)
    try:
        check_env_specs(env)
    finally:
        env.close()


def test_pybullet_follows_the_kinematic_env_under_the_same_commands():
    pb, _, task_cfg = single_world(2)
    kin_cfg, _, robot = compose_env_config("kinematic", num_envs=2)
    kin = make_env_from_config(kin_cfg, task_cfg, robot)
    try:
        ready = torch.tensor(pb.kin.model.poses["ready"], dtype=torch.float32)
        starts = torch.stack([ready, ready + torch.tensor([0.3, 0.2, -0.3, 0.2, 0.3, 0.0])])
        targets = pb.kin.forward(starts)[:, :3, 3] + torch.tensor([0.3, 0.0, 0.0])
        for env in (pb, kin):  # both arms ramp at 4 rad/s^2 with the same latency
            env.set_evaluation_set(starts, targets)
            env.set_motion((4.0, 4.0), (1, 1))
        tp, tk = pb.reset(), kin.reset()
        t = torch.arange(20, dtype=torch.float32)[:, None, None] * task_cfg.dt
        actions = 0.25 * torch.sin(2 * math.pi * 0.5 * t + torch.arange(6) * 0.7).expand(20, 2, 6)
        for k in range(20):
            tp = pb.step(tp.set("action", actions[k]))["next"]
            tk = kin.step(tk.set("action", actions[k]))["next"]
        # after 1 s of motion, PyBullet's velocity motors (fed speedJ's ramp) stay within 0.01 rad of the
        # kinematic env's ramp
        assert (pb.q - kin.q).abs().max() < 0.01, (pb.q - kin.q).abs().max()
    finally:
        pb.close()
        kin.close()


def test_folding_the_arm_is_a_collision():
    env, *_ = single_world(1, horizon_s=2.0)
    try:
        # a regular configuration (mu > 0.06, kappa < 40 all the way) from which turning wrist 1
        # backwards folds the wrist onto the forearm
        starts = torch.tensor([[0.0, 1.863, 1.078, 2.698, 2.757, 0.0]])
        env.set_evaluation_set(starts, env.kin.forward(starts)[:, :3, 3] + 0.3)
        td = env.reset()
        assert not td["info", "collision"].any()
        collided = False
        for _ in range(20):
            td = env.step(td.set("action", torch.tensor([[0.0, 0.0, 0.0, -0.3, 0.0, 0.0]])))["next"]
            if td["info", "collision"].any():
                collided = True
                break
        assert collided and td["terminated"].all()
    finally:
        env.close()


def test_render_writes_an_image_and_a_gif(tmp_path):
    env, *_ = single_world(1)
    try:
        td = env.reset()
        frames = []
        for _ in range(3):
            td = env.step(td.set("action", torch.full((1, 6), 0.3)))["next"]
            frames.append(env.render_rgb(width=64, height=48))
        assert frames[0].shape == (48, 64, 3) and frames[0].dtype == np.uint8 and frames[0].std() > 0
        save_gif(frames, str(tmp_path / "reach.gif"))
        assert (tmp_path / "reach.gif").read_bytes()[:6] == b"GIF89a"
    finally:
        env.close()


def test_driving_to_an_ik_solution_reaches_the_target():
    env, *_ = single_world(4)
    try:
        starts, targets, goals = pairs_with_solution(env.kin, 4, seed=1)
        env.set_evaluation_set(starts, targets)
        td = env.reset()
        assert bool(drive(env, td, goals).all())
    finally:
        env.close()


def test_seeded_worlds_sample_the_same_episodes():
    a, *_ = single_world(3)
    b, *_ = single_world(3)
    try:
        assert torch.equal(a.reset()["observation"], b.reset()["observation"])
    finally:
        a.close()
        b.close()


@pytest.mark.slow
def test_parallel_env_of_two_worlds():
    env_cfg, task_cfg, robot = compose_env_config("pybullet", num_workers=2, arms_per_world=2)
    env = make_env_from_config(env_cfg, task_cfg, robot)
    try:
        assert env.batch_size == torch.Size([2, 2])
        check_env_specs(env)
        env.set_curriculum_radius(0.1)
        assert bool((env.reset()["info", "distance"] <= 0.1 + 1e-5).all())
    finally:
        env.close()
