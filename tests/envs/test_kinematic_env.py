"""The batched kinematic reach env: specs, resets, determinism, termination, gradients."""

from __future__ import annotations

import pytest
import torch
from ik_drive import drive, pairs_with_solution
from torchrl.envs.utils import check_env_specs

from ur10rl.envs import make_env
from ur10rl.envs.observations import OBSERVATION_SIZE


@pytest.mark.parametrize("n", [1, 7, 256])
def test_specs(n):
    env = make_env("kinematic", num_envs=n)
    check_env_specs(env)
    assert env.batch_size == torch.Size([n])
    assert env.observation_spec["observation"].shape == (n, OBSERVATION_SIZE)


def test_seeded_rollouts_are_identical():
    def rollout(seed):
        env = make_env("kinematic", num_envs=16, seed=seed)
        torch.manual_seed(0)
        return env.rollout(20, break_when_any_done=False)

    a, b = rollout(3), rollout(3)
    assert torch.equal(a["next", "observation"], b["next", "observation"])
    assert not torch.equal(a["observation"][:, 0], rollout(4)["observation"][:, 0])


def test_reset_draws_valid_starts_and_targets():
    env = make_env("kinematic", num_envs=64, task_overrides={"curriculum_radius": 0.15})
    td = env.reset()
    info = td["info"]
    assert bool((info["manipulability"] >= 0.05).all()) and bool((info["condition_number"] <= 50).all())
    assert bool((info["distance"] >= 0.05).all()) and bool((info["distance"] <= 0.15 + 1e-5).all())
    assert not td["done"].any()


def test_partial_reset_only_touches_masked_envs():
    env = make_env("kinematic", num_envs=8)
    td = env.reset()
    before = td["observation"].clone()
    mask = torch.zeros(8, 1, dtype=torch.bool)
    mask[[1, 5]] = True
    td2 = env.reset(td.clone().set("_reset", mask))
    changed = (td2["observation"] != before).any(-1)
    assert changed[[1, 5]].all() and not changed[[0, 2, 3, 4, 6, 7]].any()


def test_curriculum_radius_is_settable_live():
    env = make_env("kinematic", num_envs=128)
    env.set_curriculum_radius(0.1)
    d = env.reset()["info", "distance"]
    assert bool((d <= 0.1 + 1e-5).all())
    with pytest.raises(ValueError, match="radius"):
        env.set_curriculum_radius(0.01)


def test_holding_still_truncates_at_the_horizon():
    env = make_env("kinematic", num_envs=4, task_overrides={"horizon_s": 0.5})  # 10 steps of 0.05 s
    td = env.reset()
    for k in range(10):
        td = env.step(td.set("action", torch.zeros(4, 6)))["next"]
        assert bool(td["truncated"].all()) == (k == 9)
    assert not td["terminated"].any() and td["done"].all()


def test_driving_to_an_ik_solution_reaches_the_target():
    env = make_env("kinematic", num_envs=8)
    starts, targets, goals = pairs_with_solution(env.kin, 8)
    env.set_evaluation_set(starts, targets)
    td = env.reset()
    assert bool(drive(env, td, goals).all())


def test_termination_flags_are_separate():
    env = make_env("kinematic", num_envs=32)
    out = env.rollout(50, break_when_any_done=False)
    done, term, trunc = (out["next", k] for k in ("done", "terminated", "truncated"))
    assert torch.equal(done, term | trunc)
    assert not (term & trunc).any()


def test_step_is_differentiable_from_reward_to_action():
    env = make_env("kinematic", num_envs=8)
    td = env.reset()
    action = torch.zeros(8, 6, requires_grad=True)
    out = env.step(td.set("action", action * 0.5 + 0.1))
    (grad,) = torch.autograd.grad(out["next", "reward"].sum(), action)
    assert torch.isfinite(grad).all() and grad.abs().sum() > 0


def test_evaluation_mode_uses_the_given_pairs():
    env = make_env("kinematic", num_envs=2)
    starts = torch.tensor([[0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]] * 2)
    pos = env.kin.forward(starts)[:, :3, 3]
    targets = pos + torch.tensor([[0.1, 0.0, 0.0], [0.0, 0.0, 0.1]])
    env.set_evaluation_set(starts, targets)
    td = env.reset()
    assert torch.allclose(td["info", "distance"], torch.tensor([0.1, 0.1]), atol=1e-5)


def test_paper_xz_task_keeps_tcps_in_the_xz_plane():
    env = make_env("kinematic", num_envs=32, task="paper_xz", task_overrides={"curriculum_radius": 0.2})
    td = env.reset()
    tcp = env.kin.forward(env.q)[:, :3, 3]
    assert tcp[:, 1].abs().max() < 1e-4 and env.target[:, 1].abs().max() < 1e-4
    assert env.task.name == "paper_xz" and bool((td["info", "distance"] <= 0.2 + 1e-5).all())


def test_bad_overrides_name_the_key():
    with pytest.raises(Exception, match="num_envz"):
        make_env("kinematic", num_envz=3)
    with pytest.raises(ValueError, match="unknown env"):
        make_env("mujoco")


def test_shaping_distance_is_checked_and_success_stays_straight():
    with pytest.raises(Exception, match="shaping_distance"):
        make_env("kinematic", num_envs=2, task_overrides={"shaping_distance": "manhattan"})
    # both shapings see the same episode; only the distance and progress terms differ
    envs = [
        make_env("kinematic", num_envs=64, seed=5, task_overrides={"shaping_distance": s})
        for s in ("euclidean", "path")
    ]
    action = torch.linspace(-0.5, 0.5, 6).expand(64, 6)
    tds = [env.rollout(5, lambda td: td.set("action", action), break_when_any_done=False) for env in envs]
    straight, path = (td["next", "info"] for td in tds)
    assert torch.equal(straight["distance"], path["distance"])
    assert torch.allclose(straight["r_distance"], -straight["distance"])
    assert bool((-path["r_distance"] >= straight["distance"] - 1e-6).all())
    assert bool((-path["r_distance"] > straight["distance"] + 1e-3).any())
