"""The speedJ model against a per-joint numpy loop written from REFERENCE §6, and its closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ur10rl.kinematics import load_robot_model
from ur10rl.motion import (
    CommandFollowing,
    braking_distance,
    braking_time,
    speedj_cycle,
    speedj_follow,
    speedj_period,
)

H = 0.008  # s, a CB3 cycle


def ur_cycle(q, qd, cmd, a, qdd_max, h):
    """One cycle as UR describes speedJ: the joint with the largest change accelerates at a, every other
    joint at a times its share of that change (synchronous), none beyond its qdd_max; trapezoid."""
    dv = cmd - qd
    lead = np.max(np.abs(dv))
    if lead == 0.0:
        return q + h * qd, qd.copy()
    accel = a * np.abs(dv) / lead
    over = np.max(accel / qdd_max)  # a joint past its own bound slows every joint alike
    if over > 1.0:
        accel = accel / over
    qd_new = qd + np.clip(dv, -accel * h, accel * h)
    return q + 0.5 * h * (qd + qd_new), qd_new


vec = arrays(np.float64, 6, elements=st.floats(-3.0, 3.0))


@settings(max_examples=200, deadline=None)
@given(q=vec, qd=vec, cmd=vec, a=st.floats(0.3, 40.0), cycles=st.integers(1, 40))
def test_cycles_follow_the_ur_rule_and_the_closed_form(q, qd, cmd, a, cycles):
    qdd_max = np.array([40.0, 40.0, 30.0, 40.0, 40.0, 40.0])
    bound = torch.from_numpy(np.minimum(a, qdd_max))
    x, v = q.copy(), qd.copy()
    xt, vt = torch.from_numpy(q), torch.from_numpy(qd)
    q_k, qd_k = speedj_follow(xt, vt, torch.from_numpy(cmd), bound, H, cycles)
    for k in range(cycles):
        x, v = ur_cycle(x, v, cmd, a, qdd_max, H)
        xt, vt = speedj_cycle(xt, vt, torch.from_numpy(cmd), bound, H)
        np.testing.assert_allclose(vt.numpy(), v, rtol=0, atol=1e-9)
        np.testing.assert_allclose(xt.numpy(), x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(qd_k[k].numpy(), v, rtol=0, atol=1e-9)
        np.testing.assert_allclose(q_k[k].numpy(), x, rtol=0, atol=1e-9)


def test_the_ramp_is_synchronous_and_bounded():
    qd, cmd = torch.zeros(6, dtype=torch.float64), torch.tensor([3.0, -1.5, 0.3, 0.0, 2.0, -3.0]).double()
    bound = torch.full((6,), 4.0, dtype=torch.float64)
    _, qd_k = speedj_follow(torch.zeros(6).double(), qd, cmd, bound, H, 100)
    share = qd_k / cmd.where(cmd != 0, torch.ones_like(cmd))  # every moving joint the same share
    moving = cmd != 0
    assert torch.allclose(share[:, moving], share[:, moving][:, :1].expand(-1, int(moving.sum())), atol=1e-12)
    step = (torch.diff(torch.cat([qd.unsqueeze(0), qd_k]), dim=0).abs() / H).amax(-1)
    assert bool((step <= 4.0 + 1e-9).all())  # the leading joint at a, never faster
    assert torch.allclose(qd_k[-1], cmd)  # 3 rad/s at 4 rad/s^2: there after 0.75 s < 0.8 s


@settings(max_examples=100, deadline=None)
@given(qd=vec, a=st.floats(0.5, 40.0))
def test_braking_lands_where_the_cycles_stop(qd, a):
    q, v = torch.zeros(6, dtype=torch.float64), torch.from_numpy(qd)
    bound = torch.full((6,), a, dtype=torch.float64)
    stop = braking_distance(v, bound, H)
    cycles = int(np.ceil(float(braking_time(v, bound)) / H)) + 2
    for _ in range(cycles):
        q, v = speedj_cycle(q, v, torch.zeros(6, dtype=torch.float64), bound, H)
    assert torch.allclose(v, torch.zeros(6, dtype=torch.float64), atol=1e-12)
    assert torch.allclose(q, stop, atol=1e-9)
    # REFERENCE §6: from pi rad/s at 4 rad/s^2, pi / a = 0.79 s and pi^2 / 2a = 1.23 rad (continuous)
    far = braking_distance(torch.tensor([np.pi]), torch.tensor([4.0]), H)
    assert float(far) == pytest.approx(np.pi**2 / 8.0, abs=np.pi * H)


def test_latency_keeps_the_previous_command():
    n = 3
    q, qd = torch.zeros(n, 6, dtype=torch.float64), torch.zeros(n, 6, dtype=torch.float64)
    prev, cmd = torch.full((n, 6), 1.0).double(), torch.full((n, 6), -1.0).double()
    bound = torch.full((n, 6), 4.0).double()
    latency = torch.tensor([0, 1, 2])
    _, qd_k = speedj_period(q, qd, cmd, prev, bound, latency, H, 6)
    first = qd_k[:, 0, 0]  # after one cycle: toward cmd (latency 0), toward prev (1 and 2)
    assert float(first[0]) < 0.0 < float(first[1]) and float(first[2]) > 0.0
    assert float(qd_k[2, 1, 0]) > float(qd_k[1, 1, 0])  # latency 2 still toward prev in cycle 2


def test_gradients_and_scripting():
    q = torch.zeros(4, 6, dtype=torch.float64)
    qd = torch.randn(4, 6, dtype=torch.float64)
    cmd = torch.randn(4, 6, dtype=torch.float64, requires_grad=True)
    bound = torch.full((4, 1), 4.0, dtype=torch.float64)
    q_k, _ = speedj_follow(q, qd, cmd, bound, H, 7)
    q_k.sum().backward()
    assert torch.isfinite(cmd.grad).all() and cmd.grad.abs().sum() > 0
    scripted = torch.jit.script(speedj_follow)
    torch.testing.assert_close(scripted(q, qd, cmd.detach(), bound, H, 7)[0], q_k.detach())


def test_robot_configs_carry_the_model():
    for name, hz in (("ur10", 125.0), ("ur10e", 500.0)):  # REFERENCE §4: CB3 125 Hz, e-Series 500 Hz
        motion = load_robot_model(name).motion
        assert (motion.control_hz, motion.latency_cycles) == (hz, 2)
        assert motion.acceleration > 0.0
    cb3 = load_robot_model("ur10").motion
    assert (cb3.simulated(0.05).cycles, cb3.deployed(0.05).cycles) == (6, 7)
    assert cb3.deployed(0.05).cycle_s == pytest.approx(0.008)
    with pytest.raises(ValueError, match="control_hz"):
        CommandFollowing.from_dict({"control_hz": 0, "acceleration": 4.0, "latency_cycles": 1})
