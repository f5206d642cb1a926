"""SafetyFilter: limits, NaN, Algorithm 5 on the measured state, the latch, the barrier, the braking-aware
check's pieces, scripting. The whole filter on an arm that follows speedJ: test_braking_properties.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.collision import CapsuleCollision
from ur10rl.motion import braking_distance, speedj_cycle, speedj_period
from ur10rl.safety import EmergencyThresholds, Response, SafetyFilter, emergency_response, load_safety_config

DT = 0.05
KIN = load_kinematics("ur10", dtype=torch.float64)
TH = EmergencyThresholds.from_config(load_safety_config().emergency)
READY = torch.tensor(KIN.model.poses["ready"], dtype=torch.float64)
HOME = torch.tensor(KIN.model.poses["home"], dtype=torch.float64)  # doubly singular
CAPSULES = CapsuleCollision(KIN.model).double()


def make(**changes) -> SafetyFilter:
    """The configured filter (conf/safety/default.yaml) with ``filter`` fields changed."""
    cfg = load_safety_config()
    for key, value in changes.items():
        node = cfg.filter
        *path, last = key.split(".")
        for p in path:
            node = getattr(node, p)
        setattr(node, last, value)
    return SafetyFilter.from_config(cfg, "ur10", dt=DT)


@pytest.fixture(scope="module")
def configured():
    return make()


finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
angles = st.floats(-8.0, 8.0, allow_nan=False)  # beyond the +-2 pi limits too


@st.composite
def batches(draw, values=finite):
    b = draw(st.integers(1, 6))
    q = draw(arrays(np.float64, (b, 6), elements=angles))
    qd = draw(arrays(np.float64, (b, 6), elements=st.floats(-4.0, 4.0)))
    cmd = draw(arrays(np.float64, (b, 6), elements=values))
    return torch.from_numpy(q), torch.from_numpy(qd), torch.from_numpy(cmd)


@settings(max_examples=100, deadline=None)
@given(batch=batches())
def test_output_never_exceeds_the_speed_limits(configured, batch):
    q, qd, cmd = batch
    configured.reset()
    out, info = configured(q, qd, cmd)
    assert out.shape == cmd.shape and out.dtype == torch.float64 and torch.isfinite(out).all()
    assert bool((out.abs() <= KIN.qd_max).all())
    assert info["emergency_stop"].dtype == torch.bool
    assert bool(((info["admissible_scale"] >= 0) & (info["admissible_scale"] <= 1)).all())


nasty = st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf]))


@settings(max_examples=100, deadline=None)
@given(batch=batches(values=nasty), where=st.sampled_from(["cmd", "q", "qd"]))
def test_nan_never_passes(configured, batch, where):
    q, qd, cmd = (x.clone() for x in batch)
    {"cmd": cmd, "q": q, "qd": qd}[where][0, 2] = math.nan
    configured.reset()
    out, info = configured(q, qd, cmd)
    bad = ~(torch.isfinite(q).all(-1) & torch.isfinite(qd).all(-1) & torch.isfinite(cmd).all(-1))
    assert bool(bad[0]) and torch.isfinite(out).all()
    assert bool((out[bad] == 0).all())
    assert torch.equal(info["nonfinite"], bad) and bool(info["emergency_stop"][bad].all())


def test_the_measured_state_stops_and_latches():
    # Algorithm 5 on the current state (the paper's): every sampled state in its stop region gets a zero
    # command and stays stopped until reset, whatever it is commanded
    f = make()
    torch.manual_seed(0)
    q = (torch.rand(20000, 6, dtype=torch.float64) * 2 - 1) * KIN.q_max
    qd = 0.8 * (torch.rand(20000, 6, dtype=torch.float64) * 2 - 1) * KIN.qd_max
    m = KIN.metrics(q)
    now = emergency_response(m.manipulability, m.condition_number, qd, TH).response
    stop = now == int(Response.EMERGENCY_STOP)
    assert int(stop.sum()) > 1000
    cmd = torch.randn(20000, 6, dtype=torch.float64)
    out, info = f(q, qd, cmd)
    assert bool((out[stop] == 0).all()) and torch.equal(info["emergency_stop"], stop)
    assert torch.equal(info["current_response"], now)
    again, info = f(READY.expand(20000, 6), torch.zeros(20000, 6, dtype=torch.float64), cmd)
    assert bool((again[stop] == 0).all()) and torch.equal(info["emergency_stop"], stop)
    f.reset(stop)
    _, info = f(READY.expand(20000, 6), torch.zeros(20000, 6, dtype=torch.float64), 0.1 * cmd)
    assert not bool(info["emergency_stop"].any())


def test_explicit_latch_leaves_the_buffer_alone():
    f = make()
    q, qd = READY.expand(2, 6), torch.zeros(2, 6, dtype=torch.float64)
    out, info = f(q, qd, torch.full((2, 6), 0.01, dtype=torch.float64), latched=torch.tensor([True, False]))
    assert info["emergency_stop"].tolist() == [True, False]
    assert bool((out[0] == 0).all()) and bool((out[1] != 0).any()) and f.latched.numel() == 0


def test_batch_size_change_needs_a_reset():
    f = make()
    f(HOME.expand(2, 6), torch.zeros(2, 6, dtype=torch.float64), torch.zeros(2, 6, dtype=torch.float64))
    with pytest.raises(RuntimeError, match="reset"):
        f(READY.expand(3, 6), torch.zeros(3, 6, dtype=torch.float64), torch.zeros(3, 6, dtype=torch.float64))
    f.reset()
    out, _ = f(
        READY.expand(3, 6), torch.zeros(3, 6, dtype=torch.float64), torch.zeros(3, 6, dtype=torch.float64)
    )
    assert out.shape == (3, 6)


def test_a_command_into_a_limit_is_cut_to_what_braking_allows():
    # joint 1 at 0.3 rad from +2 pi, already at 2 rad/s outward: braking at 4 rad/s^2 takes 0.5 rad, so
    # the filter cuts the command; following what it keeps, then braking, stops short of the limit
    f = make()
    q = READY.clone().unsqueeze(0)
    q[0, 0] = KIN.q_max[0] - 0.6
    qd = torch.zeros(1, 6, dtype=torch.float64)
    qd[0, 0] = 2.0
    out, info = f(q, qd, qd, qd_prev=qd)
    assert bool(info["position_limited"]) and float(out[0, 0]) < 2.0
    bound = torch.full((1, 6), 4.0, dtype=torch.float64)
    late = torch.full((1,), f.latency)
    q_k, qd_k = speedj_period(q, qd, out, qd, bound, late, f.cycle_s, f.cycles + f.latency)
    stop = q_k[:, -1] + braking_distance(qd_k[:, -1], bound, f.cycle_s)
    assert float(stop[0, 0]) <= float(KIN.q_max[0]) - 0.02 + 1e-9
    away, info = f(q, torch.zeros_like(qd), -qd)
    assert torch.allclose(away, -qd) and not bool(info["position_limited"])


def test_the_predicted_motion_is_what_the_cycles_do():
    # step 7's states (``_path``, in closed form) against speedJ iterated cycle by cycle: the period's
    # samples, the stop, the braking line between, and where it is at qd_stop
    f = make()
    g = torch.Generator().manual_seed(5)
    n = 300
    start = KIN.q_min + (KIN.q_max - KIN.q_min) * torch.rand(n, 6, generator=g, dtype=torch.float64)
    qd = 3.0 * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    cmd = 3.0 * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    accel = torch.exp(
        torch.empty(n, 1, dtype=torch.float64).uniform_(math.log(1.0), math.log(40.0), generator=g)
    )
    accel = torch.minimum(accel, KIN.qdd_max)
    path, speed = f._path(start, qd, cmd, accel)
    x, v, states, speeds = start, qd, {}, {}
    for k in range(1, f.follow_samples[-1] + 1):
        x, v = speedj_cycle(x, v, cmd, accel, f.cycle_s)
        states[k], speeds[k] = x, v.abs().amax(-1)
    q1, v1 = x, v
    for _ in range(int(40 * 3.0 / f.cycle_s)):  # to rest from 3 rad/s at >= 1 rad/s^2, with room
        x, v = speedj_cycle(x, v, torch.zeros_like(v), accel, f.cycle_s)
    assert bool((v == 0).all())
    k1, s_b = len(f.follow_samples), f.brake_share.shape[0]
    assert path.shape == (n, k1 + s_b + 3, 6) and speed.shape == (n, k1 + s_b + 3)
    assert torch.equal(path[:, 0], start) and torch.allclose(speed[:, 0], qd.abs().amax(-1))
    for i, k in enumerate(f.follow_samples):
        assert torch.allclose(path[:, 1 + i], states[k], rtol=0, atol=1e-9)
        assert torch.allclose(speed[:, 1 + i], speeds[k], rtol=0, atol=1e-9)
    assert torch.allclose(path[:, k1 + s_b + 1], x, rtol=0, atol=1e-9)  # the stop
    line = q1.unsqueeze(1) + f.brake_share.view(1, -1, 1) * (x - q1).unsqueeze(1)
    assert torch.allclose(path[:, k1 + 1 : k1 + 1 + s_b], line, rtol=0, atol=1e-9)
    fast = v1.abs().amax(-1)
    slow = torch.clamp(f.thresholds.qd_stop / fast, max=1.0)
    at_qd_stop = q1 + (1.0 - slow * slow).unsqueeze(-1) * (x - q1)
    assert torch.allclose(path[:, -1], at_qd_stop, rtol=0, atol=1e-9)
    assert torch.allclose(speed[:, -1], fast * slow) and bool((speed[:, k1 + s_b + 1] == 0).all())


def test_a_joint_pushing_its_limit_is_held_alone():
    # wrist 3 (which moves no TCP position) pressed into +2 pi: it is held, the other joints keep going
    f = make()
    q = READY.clone().unsqueeze(0)
    q[0, 5] = KIN.q_max[5] - 0.025
    cmd = torch.tensor([[0.3, -0.2, 0.2, 0.1, 0.1, 3.0]], dtype=torch.float64)
    out, info = f(q, torch.zeros_like(q), cmd)
    assert bool(info["position_limited"]) and float(out[0, 5]) < 0.05
    assert torch.allclose(out[0, :5], cmd[0, :5] * info["response_scale"], atol=1e-9)


def test_a_cell_change_is_never_commanded():
    # wrist 2 at 0.3 rad from q5 = 0 (s5 = 0), commanded across it at full speed for 3 s: the arm slows
    # and stays on its side; commanded back, it leaves
    f = make(**{"barrier.enabled": False})
    q = READY.clone().unsqueeze(0)
    q[0, 4] = 0.3
    qd = torch.zeros(1, 6, dtype=torch.float64)
    cmd = torch.zeros(1, 6, dtype=torch.float64)
    cmd[0, 4] = -3.0
    bound, late = torch.full((1, 6), 4.0, dtype=torch.float64), torch.full((1,), f.latency)
    prev = torch.zeros_like(qd)
    for _ in range(60):
        out, info = f(q, qd, cmd, qd_prev=prev)
        q_k, qd_k = speedj_period(q, qd, out, prev, bound, late, f.cycle_s, f.cycles)
        assert bool((q_k[..., 4] > 0).all()) and not bool(info["emergency_stop"])
        q, qd, prev = q_k[:, -1], qd_k[:, -1], out
    assert float(q[0, 4]) < 0.3  # it did move toward the locus
    back, _ = f(q, qd, -cmd, qd_prev=prev)
    assert float(back[0, 4]) > 0.0


def test_a_faster_arm_gets_less():
    # the same command from the same configuration: the faster the arm already moves toward the limit,
    # the less it may be commanded toward it (never more)
    f = make()
    q = READY.clone().unsqueeze(0).expand(5, 6).clone()
    q[:, 0] = KIN.q_max[0] - 0.6
    qd = torch.zeros(5, 6, dtype=torch.float64)
    qd[:, 0] = torch.tensor([0.0, 0.5, 1.0, 1.5, 2.0], dtype=torch.float64)
    cmd = torch.zeros(5, 6, dtype=torch.float64)
    cmd[:, 0] = 2.0
    out, _ = f(q, qd, cmd, qd_prev=qd)
    kept = out[:, 0]  # what joint 1 may still be commanded toward its limit
    assert bool((kept[1:] <= kept[:-1] + 1e-12).all()) and float(kept[-1]) < float(kept[0])


@pytest.mark.parametrize("timing", ["simulated", "deployed"])
def test_braking_into_the_stretched_elbow_leaves_the_critical_band_slow(timing):
    # a state the time-optimal classical baseline reached on a user-like target (eval seed 12345,
    # episode 322): 1.7 rad/s toward q3 = 0. The filter once passed this command; braking from the end
    # of its period, kappa passed 100 at 0.66 rad/s (an emergency stop by Algorithm 5's critical band),
    # between the braking samples at 0.8 and 0.4 rad/s. Whatever it passes now, followed for a period
    # with any latency and then braked, every controller cycle faster than qd_stop has kappa <= 100.
    f = SafetyFilter.from_config(load_safety_config(), "ur10", dt=DT, timing=timing)
    q = torch.tensor([[-0.716964, -1.032241, 0.468124, -1.876807, -1.717493, -3.463817]], dtype=torch.float64)
    qd = torch.tensor([[-0.879364, 0.743251, -1.719529, -1.7451, 0.489561, 0.0]], dtype=torch.float64)
    prev = torch.tensor([[-0.745464, 0.756545, -1.289747, -1.59828, 0.460223, 0.0]], dtype=torch.float64)
    cmd = torch.tensor([[-0.680164, 0.544051, -1.520329, -1.5459, 0.417325, 0.0]], dtype=torch.float64)
    out, info = f(q, qd, cmd, qd_prev=prev)
    assert not bool(info["emergency_stop"])
    bound = torch.minimum(torch.tensor(f.acceleration, dtype=torch.float64), KIN.qdd_max).unsqueeze(0)
    for latency in range(3):
        lat = torch.full((1,), latency)
        q_k, qd_k = speedj_period(q, qd, out, prev, bound, lat, f.cycle_s, f.cycles + latency)
        q_b, qd_b = speedj_period(q_k[:, -1], qd_k[:, -1], torch.zeros_like(out), out, bound,
                                  torch.zeros_like(lat), f.cycle_s, 100)  # fmt: skip
        states, speed = torch.cat([q_k, q_b], 1)[0], torch.cat([qd_k, qd_b], 1)[0].abs().amax(-1)
        kappa = KIN.metrics(states).condition_number
        assert float(speed[-1]) == 0.0
        worst = float(kappa[speed > TH.qd_stop].max())
        assert worst <= TH.kappa_critical, f"latency {latency}: kappa {worst:.1f} faster than qd_stop"


def grad_mu(q):
    mu, g = KIN.module.manipulability_and_grad(q)
    return mu, g


def near_pose(target):
    """A pose of the ready family whose manipulability is ``target``, found by bisection on the elbow."""
    lo, hi = 0.05, float(READY[2])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        q = READY.clone()
        q[2] = mid
        lo, hi = (lo, mid) if KIN.metrics(q).manipulability > target else (mid, hi)
    q = READY.clone()
    q[2] = hi
    return q


def test_barrier_limits_the_approach_and_lets_the_arm_leave():
    f = make(**{"braking.enabled": False})
    floor = f.barrier_floor
    q = near_pose(0.03).unsqueeze(0)
    mu, g = grad_mu(q)
    zero = torch.zeros(1, 6, dtype=torch.float64)
    out, info = f(q, zero, -0.3 * g / g.norm())
    assert (
        bool(info["barrier_active"])
        and (g * out).sum().item() >= -f.barrier_rate * (mu - floor).item() - 1e-12
    )
    out, info = f(q, zero, 0.3 * g / g.norm())
    assert not bool(info["barrier_active"]) and (g * out).sum().item() > 0


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_barrier_at_the_floor_keeps_motion_along_the_level_set(dtype):
    # regression: with mu at the floor the bound is 0, and a rounding-size negative rate once made the
    # final shrink 0, stopping every command there (arms stalled against the floor)
    f = make(**{"barrier.floor": TH.mu_warning, "braking.enabled": False})
    q = near_pose(TH.mu_warning * 0.999).unsqueeze(0)
    _, g = grad_mu(q)
    torch.manual_seed(1)
    stopped = 0
    for _ in range(50):
        v = torch.randn(1, 6, dtype=torch.float64)
        v = 0.2 * (v - (v * g).sum() / (g * g).sum() * g)  # tangent to the level set of mu
        out, _ = f(q.to(dtype), torch.zeros_like(q).to(dtype), v.to(dtype))
        stopped += int(out.abs().max() == 0)
    assert stopped == 0


def test_the_speed_governor_turns_a_fast_critical_command_into_a_slow_one():
    f = make(**{"barrier.enabled": False, "braking.enabled": False})
    q = near_pose(0.7 * TH.mu_critical).unsqueeze(0)  # critical band by mu, above mu_stop
    cmd = torch.full((1, 6), 0.3, dtype=torch.float64)
    cmd[0, 0] = 1.5  # base turn: mu unchanged, max |qd| 1.5 > qd_stop
    out, info = f(q, torch.zeros_like(q), cmd)
    assert not bool(info["emergency_stop"]) and info["response"].item() == Response.CRITICAL_WARNING.value
    assert out.abs().max().item() <= TH.qd_stop * TH.scale_critical + 1e-9
    assert torch.allclose(out / out.norm(), cmd / cmd.norm(), atol=1e-9)  # direction kept


def test_the_ladder_finds_what_checking_every_candidate_finds(configured):
    # Many rows take the ladder: the command is checked once with every reason, then each smaller
    # rung only on the rows still without a scale, and only whether it passes (kappa and the
    # capsules skip rows already failing). Up to small_batch rows, every candidate of every row is
    # checked at once with every reason. Both must find the same scale and the same reasons.
    g = torch.Generator().manual_seed(7)
    n, k = 640, configured.small_batch
    q = KIN.q_min + (KIN.q_max - KIN.q_min) * torch.rand(n, 6, generator=g, dtype=torch.float64)
    qd = 1.5 * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    cmd = KIN.qd_max * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    # and arms at rest at the capsule clearance, commanded into the contact: the slide's rows
    q_c, cmd_c = into_contact(160, g)
    q, qd, cmd = torch.cat([q, q_c]), torch.cat([qd, torch.zeros_like(q_c)]), torch.cat([cmd, cmd_c])
    n = q.shape[0]
    free = torch.zeros(n, dtype=torch.bool)
    out, ladder = configured(q, qd, cmd, free)
    parts = [configured(q[i : i + k], qd[i : i + k], cmd[i : i + k], free[i : i + k]) for i in range(0, n, k)]
    keys = ("admissible_scale", "position_limited", "singularity_limited", "cell_limited")
    keys += ("collision_limited", "slid", "braking")
    for key in keys:
        assert torch.equal(ladder[key], torch.cat([info[key] for _, info in parts])), key
    assert torch.allclose(out, torch.cat([o for o, _ in parts]), rtol=0.0, atol=1e-12)
    # the draw reaches every rung and every reason, and the slide, so the comparison means something
    assert set(ladder["admissible_scale"].unique().tolist()) == set(configured.scales)
    for key in keys[1:]:
        assert bool(ladder[key].any()), key


def into_contact(n: int, g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """(q, cmd) (n, 6): configurations within 0.1-2 mm above the capsule clearance (mu >= mu_critical,
    kappa < kappa_critical), and commands half random, plus 1.5 rad/s against the gradient of the
    clearance (into the contact)."""
    clearance = load_safety_config().filter.braking.clearance
    q = KIN.q_min + (KIN.q_max - KIN.q_min) * torch.rand(600 * n, 6, generator=g, dtype=torch.float64)
    gap = CAPSULES.clearance(q)
    m = KIN.metrics(q)  # and outside Algorithm 5's stop region and critical band, where it stops
    ok = (m.manipulability >= TH.mu_critical) & (m.condition_number < TH.kappa_critical)
    q = q[ok & (gap > clearance + 1e-4) & (gap < clearance + 2e-3)][:n]
    assert q.shape[0] == n
    x = q.clone().requires_grad_(True)
    (grad,) = torch.autograd.grad(CAPSULES.clearance(x).sum(), x)
    into = -grad / grad.norm(dim=-1, keepdim=True)
    rand = KIN.qd_max * (2.0 * torch.rand(q.shape, generator=g, dtype=torch.float64) - 1.0)
    return q, 0.5 * rand + 1.5 * into


def test_a_command_into_a_contact_slides_along_it_instead_of_braking():
    # An arm at the capsule clearance, commanded partly into the contact: every scale of the command
    # fails on (d). Without the slide the whole arm brakes; with it, the command less its part toward
    # the nearest contacts passes where it can. What it sends keeps the followed and braked motion at
    # the clearance (the property tests check the same on random and adversarial commands).
    clearance = load_safety_config().filter.braking.clearance
    q, cmd = into_contact(400, torch.Generator().manual_seed(11))
    rest = torch.zeros_like(q)
    f = make()
    braked, off = make(**{"braking.slide": False})(q, rest, cmd)
    slid_out, on = f(q, rest, cmd)
    stuck = off["braking"] & off["collision_limited"]
    assert int(stuck.sum()) >= 50  # the draw makes the case it is about
    assert not bool(off["slid"].any()) and bool((braked[stuck] == 0).all())
    assert torch.equal(slid_out[~stuck], braked[~stuck])  # the slide only replaces braking
    moved = on["slid"] & stuck
    assert int(moved.sum()) >= 0.5 * int(stuck.sum())
    assert bool((slid_out[moved].abs().amax(-1) > 0.05).all())
    assert not bool(on["braking"][moved].any())
    # followed for the period at 4 rad/s^2 without latency, then braked: the clearance holds
    bound = torch.minimum(torch.full_like(q, 4.0), KIN.qdd_max)
    lat = torch.zeros(q.shape[0], dtype=torch.long)
    q_k, qd_k = speedj_period(q, rest, slid_out, rest, bound, lat, f.cycle_s, f.cycles)
    seen = [q_k.reshape(-1, 6)]
    qk, qdk = q_k[:, -1], qd_k[:, -1]
    for _ in range(40):  # 40 cycles of braking (speedJ 0): at rest from <= 3.1 rad/s at 4 rad/s^2
        qk, qdk = speedj_cycle(qk, qdk, torch.zeros_like(qk), bound, f.cycle_s)
        seen.append(qk)
    worst = torch.stack([CAPSULES.clearance(s).reshape(q.shape[0], -1).amin(-1) for s in seen], -1).amin(-1)
    assert bool((worst[moved] >= clearance - 2e-6).all()), float(worst[moved].min())


def test_the_capsule_check_finds_what_probing_both_motions_finds(configured):
    # With a latency the arm may follow the command at once or that many cycles late; step 7 (d)
    # probes both motions, in float32 and only on the (row, separation) pairs that could come that
    # close. Against every separation at the probes of both motions in float64: a row that the
    # reference finds below the clearance (by more than float32 rounding) is found, and none that it
    # finds above.
    from ur10rl.safety.filter import _Motion

    f = configured
    g = torch.Generator().manual_seed(3)
    q = KIN.q_min + (KIN.q_max - KIN.q_min) * torch.rand(40000, 6, generator=g, dtype=torch.float64)
    clear = f.collision.clearance(q)
    q = q[(clear > 0.002) & (clear < 0.05)][:1500]  # close to a contact, or to the mounting surface
    n = q.shape[0]
    qd = 1.5 * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    prev = KIN.qd_max * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    cmd = KIN.qd_max * (2.0 * torch.rand(n, 6, generator=g, dtype=torch.float64) - 1.0)
    x = f._prepare(q, qd, cmd, torch.zeros(n, dtype=torch.bool), None, prev)
    start, qd_start = f._latency(x.q, x.qd, x.prev, x.accel)
    motion = _Motion(x.q, x.qd, start, qd_start, x.accel, f._clearance(x, None))
    late, _ = f._path(start, qd_start, x.cmd, x.accel)
    now, _ = f._path(x.q, x.qd, x.cmd, x.accel)
    k1, width = len(f.follow_samples), late.shape[1]
    alive = torch.ones(n, dtype=torch.bool)
    got = f._capsule_contact(motion, torch.cat([late, now], 1), late, now, k1, alive)
    at = [k1 // 2, k1, k1 + 1 + (width - k1 - 3) // 2, width - 2]
    need = torch.clamp(motion.clear.amin(-1), max=f.margins.clearance)
    least_late = f.collision.clearance(late[:, at]).amin(-1)
    least = torch.minimum(least_late, f.collision.clearance(now[:, at]).amin(-1))
    tol = 1e-5
    assert bool(got[least < need - tol].all()) and not bool(got[least >= need + tol].any())
    # the draw has contacts that only the motion acting at once makes, and some on the late one
    assert bool((got & (least_late >= need + tol)).any()) and bool((got & (least_late < need - tol)).any())
    assert 0 < int(got.sum()) < n


def test_scripted_filter_equals_eager():
    eager, scripted = make(), torch.jit.script(make())
    torch.manual_seed(1)
    q = READY + 0.5 * torch.randn(64, 6, dtype=torch.float64)
    qd = 0.5 * torch.randn(64, 6, dtype=torch.float64)
    cmd = 2.0 * torch.randn(64, 6, dtype=torch.float64)
    cmd[3, 1] = math.nan
    a, ia = eager(q, qd, cmd)
    b, ib = scripted(q, qd, cmd)
    torch.testing.assert_close(a, b, rtol=0, atol=1e-12)
    assert ia.keys() == ib.keys()
    for (
        k
    ) in ia:  # flags exactly; float diagnostics to 1e-12 (TorchScript runs its own graph of the arithmetic)
        if ia[k].is_floating_point():
            torch.testing.assert_close(ia[k], ib[k], rtol=1e-12, atol=1e-12, msg=k)
        else:
            assert torch.equal(ia[k], ib[k]), k


def test_dtypes_and_shapes():
    f = make()
    q = (READY + 0.2 * torch.randn(4, 5, 6, dtype=torch.float64)).float()
    out, info = f(q, torch.zeros_like(q), torch.randn(4, 5, 6), acceleration=torch.full((4, 5), 2.0))
    assert out.dtype == torch.float32 and out.shape == (4, 5, 6)
    assert all(v.shape == (4, 5) for v in info.values())


def test_default_builds_the_configured_filter():
    f = SafetyFilter.default("ur10", dt=0.05)
    motion = KIN.model.motion
    assert (f.dt, f.cycles, f.cycle_s, f.latency) == (0.05, 7, pytest.approx(0.008), motion.latency_cycles)
    assert f.acceleration == motion.acceleration and f.use_braking and f.collision is not None
    sim = SafetyFilter.default("ur10", dt=0.05, timing="simulated")
    assert (sim.cycles, sim.cycle_s) == (6, pytest.approx(0.05 / 6))
    with pytest.raises(ValueError, match="timing"):
        SafetyFilter.default("ur10", dt=0.05, timing="ideal")
