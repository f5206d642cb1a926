"""SafetyFilter: limits never exceeded, NaN never passes, Algorithm 5's scale, latch, barrier, scripting."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ur10rl.kinematics import load_kinematics
from ur10rl.safety import (
    CLASSES,
    EmergencyThresholds,
    FuzzySafety,
    Response,
    SafetyFilter,
    emergency_response,
    load_safety_config,
)

DT = 0.05
KIN = load_kinematics("ur10", dtype=torch.float64)
TH = EmergencyThresholds.from_config(load_safety_config().emergency)
READY = torch.tensor(KIN.model.poses["ready"], dtype=torch.float64)


RATE = load_safety_config().filter.barrier.rate


def make(barrier=True, class_scale=None, dt=DT):
    return SafetyFilter(
        KIN, FuzzySafety.default(), TH, dt=dt, barrier=barrier, barrier_rate=RATE, class_scale=class_scale
    )


@pytest.fixture(scope="module")
def filters():
    return {
        "default": make(),
        "plain": make(barrier=False),
        "scaled": make(class_scale=[0.0, 0.1, 0.5, 1.0, 1.0, 1.0]),
        "governed": SafetyFilter(
            KIN, FuzzySafety.default(), TH, dt=DT, barrier=True, barrier_rate=RATE, speed_governor=True
        ),
        "configured": SafetyFilter.default("ur10", dt=DT),  # conf/safety/default.yaml
    }


finite = st.floats(-1e6, 1e6, allow_nan=False, width=64)
angles = st.floats(-8.0, 8.0, allow_nan=False)  # beyond the +-2 pi limits too


@st.composite
def batches(draw, values=finite):
    b = draw(st.integers(1, 6))
    q = draw(arrays(np.float64, (b, 6), elements=angles))
    qd = draw(arrays(np.float64, (b, 6), elements=values))
    return torch.from_numpy(q), torch.from_numpy(qd)


def assert_within_limits(q, qd, dt):
    assert torch.isfinite(qd).all()
    assert bool((qd.abs() <= KIN.qd_max).all()), "speed limit exceeded"
    nxt = q + qd * dt
    tol = 1e-9
    inside_hi, inside_lo = q <= KIN.q_max, q >= KIN.q_min
    assert bool((nxt[inside_hi] <= KIN.q_max.expand_as(q)[inside_hi] + tol).all()), "passes q_max within dt"
    assert bool((nxt[inside_lo] >= KIN.q_min.expand_as(q)[inside_lo] - tol).all()), "passes q_min within dt"
    assert bool((qd[~inside_hi] <= 0).all()) and bool((qd[~inside_lo] >= 0).all()), "moves further out"


@settings(max_examples=150, deadline=None)
@given(batch=batches(), which=st.sampled_from(["default", "plain", "scaled"]))
def test_output_never_exceeds_a_limit(filters, batch, which):
    f = filters[which]
    f.reset()
    q, qd_cmd = batch
    qd, info = f(q, qd_cmd)
    assert qd.shape == qd_cmd.shape and qd.dtype == torch.float64
    assert_within_limits(q, qd, DT)
    assert info["emergency_stop"].dtype == torch.bool


nasty = st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf]))


@settings(max_examples=150, deadline=None)
@given(batch=batches(values=nasty), q_nan=st.booleans())
def test_nan_never_passes(filters, batch, q_nan):
    f = filters["default"]
    f.reset()
    q, qd_cmd = batch
    if q_nan:
        q = q.clone()
        q[0, 2] = math.nan
    qd, info = f(q, qd_cmd)
    bad = ~(torch.isfinite(q).all(-1) & torch.isfinite(qd_cmd).all(-1))
    assert torch.isfinite(qd).all()
    assert bool((qd[bad] == 0).all())
    assert torch.equal(info["nonfinite"], bad)
    assert bool(info["emergency_stop"][bad].all())
    q_ok = torch.where(torch.isfinite(q), q, torch.zeros_like(q))
    assert_within_limits(q_ok, qd, DT)


def reference_limits(q, qd_cmd, dt):
    """Step 2 written out: scale the vector into the speed box, then stop joints at their limits."""
    s = torch.clamp((qd_cmd.abs() / KIN.qd_max).amax(-1, keepdim=True), min=1.0)
    qd = qd_cmd / s
    hi = torch.clamp((KIN.q_max - q) / dt, min=0.0)
    lo = torch.clamp((KIN.q_min - q) / dt, max=0.0)
    return torch.minimum(torch.maximum(qd, lo), hi)


@settings(max_examples=120, deadline=None)
@given(
    q=arrays(np.float64, (5, 6), elements=st.floats(-3.0, 3.0)),
    qd=arrays(np.float64, (5, 6), elements=st.floats(-4.0, 4.0)),
)
def test_scale_matches_the_response(filters, q, qd):
    f = filters["plain"]
    f.reset()
    q, qd_cmd = torch.from_numpy(q), torch.from_numpy(qd)
    out, info = f(q, qd_cmd)
    limited = reference_limits(q, qd_cmd, DT)
    m = KIN.metrics(q + limited * DT)
    expected = emergency_response(m.manipulability, m.condition_number, limited, TH)
    assert torch.equal(info["response"], expected.response)
    stop = expected.response == int(Response.EMERGENCY_STOP)
    want = torch.where(stop.unsqueeze(-1), torch.zeros_like(limited), limited * expected.scale.unsqueeze(-1))
    assert torch.allclose(out, want, atol=1e-12)
    assert torch.equal(info["emergency_stop"], stop)


def test_class_scale_follows_the_fuzzy_label(filters):
    f = filters["scaled"]
    f.reset()
    torch.manual_seed(0)
    q = READY + 0.3 * torch.randn(64, 6, dtype=torch.float64)
    qd_cmd = 0.3 * torch.randn(64, 6, dtype=torch.float64)
    out, info = f(q, qd_cmd)
    plain_out, _ = make(class_scale=None)(q, qd_cmd)
    scale = torch.tensor([0.0, 0.1, 0.5, 1.0, 1.0, 1.0], dtype=torch.float64)[info["fuzzy_class"]]
    assert torch.allclose(out, plain_out * scale.unsqueeze(-1), atol=1e-12)
    assert set(info["fuzzy_class"].tolist()) <= set(range(len(CLASSES)))


def test_emergency_stop_latches_until_reset():
    f = make()
    home = torch.tensor(KIN.model.poses["home"], dtype=torch.float64)  # doubly singular
    q = torch.stack([READY, home, READY])
    small = torch.full((3, 6), 0.01, dtype=torch.float64)
    out, info = f(q, small)
    assert info["emergency_stop"].tolist() == [False, True, False]
    q2 = torch.stack([READY, READY, READY])  # row 1 is back in a regular pose
    out, info = f(q2, small)
    assert info["emergency_stop"].tolist() == [False, True, False]
    assert bool((out[1] == 0).all()) and bool((out[0] != 0).any())
    f.reset(torch.tensor([False, True, False]))
    out, info = f(q2, small)
    assert info["emergency_stop"].tolist() == [False, False, False] and bool((out[1] != 0).any())
    f(q, small)
    f.reset()
    assert not bool(f.latched.any())


def test_explicit_latch_leaves_the_buffer_alone():
    f = make()
    q = torch.stack([READY, READY])
    latch = torch.tensor([True, False])
    out, info = f(q, torch.full((2, 6), 0.01, dtype=torch.float64), latched=latch)
    assert info["emergency_stop"].tolist() == [True, False]
    assert bool((out[0] == 0).all()) and f.latched.numel() == 0


def test_batch_size_change_needs_a_reset():
    f = make()
    home = torch.tensor(KIN.model.poses["home"], dtype=torch.float64)
    f(home.expand(2, 6), torch.zeros(2, 6, dtype=torch.float64))
    with pytest.raises(RuntimeError, match="reset"):
        f(READY.expand(3, 6), torch.zeros(3, 6, dtype=torch.float64))
    f.reset()
    out, _ = f(READY.expand(3, 6), torch.zeros(3, 6, dtype=torch.float64))
    assert out.shape == (3, 6)


def grad_mu(q):
    q = q.clone().requires_grad_()
    mu = KIN.metrics(q).manipulability
    (g,) = torch.autograd.grad(mu.sum(), q)
    return mu.detach(), g


def near_warning_pose(target):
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
    f = make()
    mu_w = TH.mu_warning
    for target in (1.3 * mu_w, 0.7 * mu_w):  # above the warning threshold and inside the warning band
        q = near_warning_pose(target).unsqueeze(0)
        mu, g = grad_mu(q)
        toward = -0.3 * g / g.norm()
        away = 0.3 * g / g.norm()
        f.reset()
        out, info = f(q, toward)
        bound = -f.barrier_rate * torch.clamp(mu - mu_w, min=0.0)
        assert bool(info["barrier_active"].item())
        assert (g * out).sum().item() >= bound.item() - 1e-12
        f.reset()
        out, info = f(q, away)
        assert not bool(info["barrier_active"].item())
        scale = info["response_scale"]
        assert torch.allclose(out, away * scale, atol=1e-12) and (g * out).sum().item() > 0


def test_barrier_floor_lets_the_arm_into_the_warning_band_but_holds_it_above_the_floor():
    floor = TH.mu_critical
    f = SafetyFilter(
        KIN, FuzzySafety.default(), TH, dt=DT, barrier=True, barrier_rate=RATE, barrier_floor=floor
    )
    q = near_warning_pose(0.7 * TH.mu_warning).unsqueeze(0)  # inside the warning band, above the floor
    mu, g = grad_mu(q)
    toward = -0.3 * g / g.norm()
    out, _ = f(q, toward)
    bound = -f.barrier_rate * (mu - floor)
    assert (g * out).sum().item() < 0.0  # still moves toward lower mu, at a bounded rate
    assert (g * out).sum().item() >= bound.item() - 1e-12
    assert SafetyFilter.default(dt=DT).barrier_floor == load_safety_config().emergency.mu_critical
    with pytest.raises(ValueError, match="barrier_floor"):
        SafetyFilter(
            KIN, FuzzySafety.default(), TH, dt=DT, barrier=True, barrier_rate=RATE, barrier_floor=1.0
        )


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_barrier_at_the_floor_keeps_motion_along_the_level_set(dtype):
    # regression: with mu at the floor the bound is 0, and a rounding-size negative rate once made the
    # final shrink 0, stopping every command there (arms stalled against the floor)
    floor = TH.mu_warning
    f = SafetyFilter(
        KIN, FuzzySafety.default(), TH, dt=DT, barrier=True, barrier_rate=RATE, barrier_floor=floor
    )
    q = near_warning_pose(floor * 0.999).unsqueeze(0)
    _, g = grad_mu(q)
    torch.manual_seed(1)
    stopped = 0
    for _ in range(50):
        v = torch.randn(1, 6, dtype=torch.float64)
        v = 0.2 * (v - (v * g).sum() / (g * g).sum() * g)  # tangent to the level set of mu
        out, _ = f(q.to(dtype), v.to(dtype))
        stopped += int(out.abs().max() == 0)
        f.reset()
    assert stopped == 0


@settings(max_examples=80, deadline=None)
@given(batch=batches(values=st.floats(-5.0, 5.0)))
def test_the_speed_governor_stops_only_where_mu_or_kappa_alone_would(filters, batch):
    # with the governor an emergency stop needs mu < mu_stop or kappa > kappa_stop (or NaN) at the
    # predicted configuration, never speed alone; a row changes only where the ungoverned filter stopped
    # it for its speed (same barrier), and no row ever exceeds a limit
    ungoverned, governed = filters["default"], filters["governed"]
    q, qd_cmd = batch
    for f in (ungoverned, governed):
        f.reset()
    out_u, info_u = ungoverned(q, qd_cmd)
    out_g, info_g = governed(q, qd_cmd)
    th = governed.thresholds
    by_metrics = (info_g["manipulability"] < th.mu_stop) | (info_g["condition_number"] > th.kappa_stop)
    assert bool((~info_g["emergency_stop"] | by_metrics).all())
    same = torch.isclose(out_g, out_u, atol=1e-12).all(-1)
    assert bool((same | info_u["emergency_stop"]).all())
    assert bool((out_g.abs() <= governed.qd_max + 1e-12).all())


def test_the_speed_governor_turns_a_fast_critical_command_into_a_slow_one():
    g = SafetyFilter(
        KIN, FuzzySafety.default(), TH, dt=DT, barrier=False, barrier_rate=RATE, speed_governor=True
    )
    p = make(barrier=False)
    q = near_warning_pose(0.7 * TH.mu_critical).unsqueeze(0)  # critical band by mu, above mu_stop
    cmd = torch.full((1, 6), 0.3, dtype=torch.float64)
    cmd[0, 0] = 1.5  # base turn: mu unchanged, max |qd| 1.5 > qd_stop
    _, info = p(q, cmd)
    assert bool(info["emergency_stop"].item())  # Algorithm 5 alone: stopped for its speed
    out, info = g(q, cmd)
    assert not bool(info["emergency_stop"].item())
    assert info["response"].item() == Response.CRITICAL_WARNING.value
    assert out.abs().max().item() <= TH.qd_stop * TH.scale_critical + 1e-9
    assert torch.allclose(out / out.norm(), cmd / cmd.norm(), atol=1e-9)  # direction kept


@settings(max_examples=60, deadline=None)
@given(batch=batches(values=st.floats(-5.0, 5.0)))
def test_barrier_constraint_holds_after_the_limits(filters, batch):
    f = filters["default"]
    f.reset()
    q, qd_cmd = batch
    out, _ = f(q, qd_cmd)
    mu, g = KIN.module.manipulability_and_grad(q)
    bound = -f.barrier_rate * torch.clamp(mu - TH.mu_warning, min=0.0)
    assert bool(((g * out).sum(-1) >= bound - 1e-9).all())


def test_scripted_filter_equals_eager():
    eager, scripted = make(), torch.jit.script(make())
    torch.manual_seed(1)
    q = READY + torch.randn(32, 6, dtype=torch.float64)
    qd = 2.0 * torch.randn(32, 6, dtype=torch.float64)
    qd[3, 1] = math.nan
    a, ia = eager(q, qd)
    b, ib = scripted(q, qd)
    assert torch.allclose(a, b, atol=1e-12)
    assert ia.keys() == ib.keys()
    for k in ia:  # flags and responses exactly; the float diagnostics (mu, kappa, scale, rate) to the
        # command's 1e-12: TorchScript runs its own graph of the arithmetic, not bitwise the eager one
        if ia[k].is_floating_point():
            torch.testing.assert_close(ia[k], ib[k], rtol=1e-12, atol=1e-12, msg=k)
        else:
            assert torch.equal(ia[k], ib[k]), k
    scripted.reset()
    assert not bool(scripted.latched.any())


def test_dtypes_shapes_and_gradients():
    f = make()
    q = (READY + 0.2 * torch.randn(4, 5, 6, dtype=torch.float64)).float()
    qd = torch.randn(4, 5, 6, requires_grad=True)
    out, info = f(q, qd)
    assert out.dtype == torch.float32 and out.shape == (4, 5, 6)
    assert all(v.shape == (4, 5) for v in info.values())
    out.sum().backward()
    assert torch.isfinite(qd.grad).all()


def test_default_builds_the_configured_filter():
    f = SafetyFilter.default("ur10", dt=0.05)
    assert f.dt == 0.05 and f.barrier and not f.use_class_scale
    assert SafetyFilter.default("ur10e").dt == load_safety_config().filter.dt


def test_an_arm_at_the_floor_is_not_stopped_for_a_command_the_barrier_turns(filters):
    # regression (a held-out episode of make train): mu just above the barrier's floor and a command
    # of up to 0.97 rad/s into the singularity. Judged before the barrier, Algorithm 5 saw mu 0.0050
    # even after the governor slowed it, and stopped the arm; judged after it, the arm slides along
    # the floor
    f = filters["configured"]
    f.reset()
    q = torch.tensor([[-3.162647008895874, -2.5985898971557617, 1.986013412475586, 3.9672138690948486,
                       1.5188013315200806, 3.8904337882995605]])  # fmt: skip
    action = torch.tensor([[0.14318688, 0.18355583, 0.15023568, 0.30899763, 0.10671801, 0.30885649]])
    assert abs(float(KIN.metrics(q.double()).manipulability) - 0.0100078) < 1e-5
    out, info = f(q, action * f.qd_max)
    assert not bool(info["emergency_stop"])
    assert float(out.abs().max()) > 0.1 and bool(info["barrier_active"])
    assert float(info["manipulability"]) > 0.99 * TH.mu_critical


@settings(max_examples=100, deadline=None)
@given(
    above=st.floats(0.0, 0.5),
    cmd=arrays(np.float64, (6,), elements=st.floats(-math.pi, math.pi)),
)
def test_from_the_floor_no_command_reaches_mu_stop(filters, above, cmd):
    # the default filter (barrier floor mu_critical, speed governor): from at or above the floor, the
    # configuration Algorithm 5 judges stays above mu_stop, so no command there ends in a stop by mu
    f = filters["configured"]
    f.reset()
    q = near_warning_pose(TH.mu_critical * (1.0 + above)).unsqueeze(0)
    out, info = f(q, torch.from_numpy(cmd).unsqueeze(0))
    assert float(info["manipulability"]) >= TH.mu_stop
    assert not bool(info["emergency_stop"]) or float(info["condition_number"]) > TH.kappa_stop
    assert float(KIN.metrics(q + out * DT).manipulability) >= TH.mu_stop
