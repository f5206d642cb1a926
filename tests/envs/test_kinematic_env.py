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
    assert torch.allclose(straight["reward_distance"], straight["distance"])
    assert bool((path["reward_distance"] >= straight["distance"] - 1e-6).all())
    assert bool((path["reward_distance"] > straight["distance"] + 1e-3).any())


def test_arms_follow_speedj_at_their_acceleration_and_latency():
    # REFERENCE §6: from rest, a full command reaches a * t after t s, the leading joint at a, the others
    # in proportion; with a latency of 2 cycles the first two cycles still follow the previous command
    env = make_env("kinematic", num_envs=3, task_overrides={"horizon_s": 1.0})
    env.set_motion((4.0, 4.0), (0, 0))
    starts, targets, _ = pairs_with_solution(env.kin, 3)
    env.set_evaluation_set(starts, targets)
    td = env.reset()
    env.safety_filter.use_braking = False  # the plant alone: the filter's check would cut nothing here anyway
    action = torch.tensor([[0.5, -0.25, 0.1, 0.0, 0.2, -0.3]]).expand(3, 6)
    td = env.step(td.set("action", action))["next"]
    lead = env.qd.abs().amax(-1)
    assert torch.allclose(lead, torch.full((3,), 4.0 * env.task.dt), atol=1e-5)
    share = env.qd / (action * env.kin.qd_max)
    assert torch.allclose(share[:, [0, 1, 2, 4, 5]], share[:, :1].expand(3, 5), atol=1e-5)
    env.set_motion((4.0, 4.0), (2, 2))
    td = env.reset()
    before = env.q.clone()
    td = env.step(td.set("action", action))["next"]
    # two cycles of the previous (zero) command: 4 of the 6 cycles ramp, so the arm moved less
    assert float(env.qd.abs().amax(-1).max()) == pytest.approx(4.0 * env.task.dt * 4 / 6, abs=1e-5)
    assert bool((env.q - before).abs().amax(-1).gt(0).all())


def test_set_motion_checks_its_ranges():
    env = make_env("kinematic", num_envs=2)
    with pytest.raises(ValueError, match="acceleration"):
        env.set_motion((5.0, 2.0))
    with pytest.raises(ValueError, match="latency"):
        env.set_motion((2.0, 5.0), (3, 1))
    env.set_motion((2.0, 10.0), (0, 2))
    env.reset()
    assert bool(((env.acceleration >= 2.0) & (env.acceleration <= 10.0)).all())
    assert bool(((env.latency >= 0) & (env.latency <= 2)).all())


def test_the_floor_ends_an_episode_as_a_collision():
    # the ready pose, the shoulder driven down (no filter: the plant and the capsule model alone)
    env = make_env("kinematic", num_envs=1, task_overrides={"horizon_s": 5.0})
    env.set_safety_filter(False)
    env.set_motion((40.0, 40.0), (0, 0))
    q = torch.tensor([env.kin.model.poses["ready"]])
    env.set_evaluation_set(q, env.kin.forward(q)[:, :3, 3] + 0.3)
    td = env.reset()
    down = torch.zeros(1, 6)
    down[0, 1] = 1.0  # shoulder lift forward and down
    for _ in range(100):
        td = env.step(td.set("action", down))["next"]
        if bool(td["done"].all()):
            break
    info = td["info"]
    assert bool(info["collision"]) and bool(td["terminated"].all()) and not bool(info["success"])


def test_info_reports_what_the_arm_went_through():
    env = make_env("kinematic", num_envs=16)
    out = env.rollout(10, break_when_any_done=False)
    info = out["next", "info"]
    assert bool((info["mu_min"] <= info["manipulability"] + 1e-6).all())
    assert bool((info["limit_gap"] > 0).all()) and bool((info["critical_cycles"] >= 0).all())
    assert set(info["executed_response"].unique().tolist()) <= {0, 1, 2, 3}
