"""The safety filter in front of an arm that follows speedJ the way a UR controller does (REFERENCE §6).

Each hypothesis example drives a batch of arms (``ARMS``) from random safe configurations at rest for
``PERIODS`` policy periods: first random commands (so the arms move at random velocities), then an
adversarial mix per arm: full speed into the singularity (against the gradient of mu), into the
nearest joint limit, into self-collision (against the gradient of the capsule clearance), bang-bang
reversals, the elbow or the wrist straight at its singularity (sin q3 or sin q5 = 0), and random
commands. Every command goes through the filter; the plant follows it with a
drawn acceleration (2-10 rad/s^2) and latency (0-2 cycles), integrated every controller cycle, and
every cycle's state is judged:

- never past a joint limit;
- never below mu = 0.005 (Algorithm 5's emergency stop), never in its critical band faster than
  qd_stop (mu and kappa), never above kappa = 500;
- never a cell change (no factor of det J changes sign);
- never a collision with itself or the mounting surface (capsule clearance >= ``CONTACT_M``, where
  PyBullet would report a contact).

``EXAMPLES`` x ``ARMS`` arm-episodes per property in total (>= 10^5, all four checked on every one).
"""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from ur10rl.kinematics import load_kinematics
from ur10rl.kinematics.collision import CONTACT_M, CapsuleCollision
from ur10rl.motion import speedj_period
from ur10rl.safety import EmergencyThresholds, SafetyFilter, load_safety_config

ARMS = 4096
EXAMPLES = 25
PERIODS = 16
WARMUP = 4
DT = 0.05
KIN = load_kinematics("ur10", dtype=torch.float64)
TH = EmergencyThresholds.from_config(load_safety_config().emergency)
A2A3 = abs(KIN.model.a[1] * KIN.model.a[2])


@pytest.fixture(scope="module")
def rig():
    torch.set_num_threads(2)
    f = SafetyFilter.default("ur10", dt=DT, timing="simulated")
    return f, CapsuleCollision(KIN.model).double()


def safe_starts(n: int, g: torch.Generator, capsules) -> torch.Tensor:
    """n configurations at rest, within the limits, mu >= mu_critical, clear of collision; a quarter with
    one joint within 0.3 rad of a limit."""
    out = []
    while sum(x.shape[0] for x in out) < n:
        q = KIN.q_min + (KIN.q_max - KIN.q_min) * torch.rand(2 * n, 6, generator=g, dtype=torch.float64)
        near = torch.rand(2 * n, generator=g) < 0.25
        joint = torch.randint(0, 6, (2 * n,), generator=g)
        side = torch.where(
            torch.rand(2 * n, generator=g) < 0.5, KIN.q_min[joint] + 0.05, KIN.q_max[joint] - 0.05
        )
        edge = (
            side
            + (torch.rand(2 * n, generator=g, dtype=torch.float64) * 0.25)
            * torch.where(side > 0, -1.0, 1.0).double()
        )
        q[near, joint[near]] = edge[near]
        s3, s5, gf = KIN.module.det_factors(q)
        ok = (A2A3 * (s3 * s5 * gf).abs() >= TH.mu_critical) & (capsules.clearance(q) > 0.01)
        ok &= KIN.metrics(q).condition_number < TH.kappa_critical
        out.append(q[ok])
    return torch.cat(out)[:n]


def adversarial(mode: torch.Tensor, q: torch.Tensor, t: int, g: torch.Generator, capsules) -> torch.Tensor:
    """(N, 6) rad/s commands, each arm by its mode (0 random, 1 singularity, 2 limit, 3 collision, 4
    bang-bang, 5 elbow, 6 wrist), at or beyond the speed limits (the filter scales them)."""
    n = q.shape[0]
    vmax = KIN.qd_max
    rand = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * vmax * 1.5
    _, grad_mu = KIN.module.manipulability_and_grad(q)
    into_singular = -grad_mu / grad_mu.norm(dim=-1, keepdim=True).clamp_min(1e-12) * 4.0
    gap_hi, gap_lo = KIN.q_max - q, q - KIN.q_min
    toward = torch.where(gap_hi < gap_lo, vmax, -vmax)
    into_limit = toward * 1.2
    x = q.clone().requires_grad_(True)
    (grad_c,) = torch.autograd.grad(capsules.clearance(x).sum(), x)
    into_collision = -grad_c / grad_c.norm(dim=-1, keepdim=True).clamp_min(1e-12) * 4.0
    bang = vmax * (1.0 if t % 2 else -1.0) * torch.sign(rand)
    # the elbow or the wrist straight at sin q = 0 at full speed, the other joints random: kappa rises
    # steeply on the way, and the arm may have to brake from full speed into it
    toward_zero = -torch.sign(torch.sin(2.0 * q)) * vmax * 1.2  # d sin^2 q / dq = sin 2q
    into_elbow, into_wrist = rand.clone(), rand.clone()
    into_elbow[:, 2], into_wrist[:, 4] = toward_zero[:, 2], toward_zero[:, 4]
    choices = torch.stack([rand, into_singular, into_limit, into_collision, bang, into_elbow, into_wrist], 1)
    return choices[torch.arange(n), mode]


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**31 - 1),
    accel=st.sampled_from(["random", 2.0, 4.0, 10.0]),
    latency=st.sampled_from(["random", 0, 2]),
)
def test_the_filter_keeps_a_lagging_arm_safe(rig, seed, accel, latency):
    f, capsules = rig
    g = torch.Generator().manual_seed(seed)
    n = ARMS
    q = safe_starts(n, g, capsules)
    qd = torch.zeros_like(q)
    prev = torch.zeros_like(q)
    if accel == "random":
        a = torch.exp(math.log(2.0) + torch.rand(n, generator=g, dtype=torch.float64) * math.log(5.0))
    else:
        a = torch.full((n,), float(accel), dtype=torch.float64)
    lat = torch.randint(0, 3, (n,), generator=g) if latency == "random" else torch.full((n,), int(latency))
    bound = torch.minimum(a.unsqueeze(-1), KIN.qdd_max)
    mode = torch.randint(0, 7, (n,), generator=g)
    s3, s5, gf = KIN.module.det_factors(q)
    signs = torch.stack([torch.sign(s3), torch.sign(s5), torch.sign(gf)], -1)
    f.reset()
    worst = {"limit": 0, "mu": 0, "critical_fast": 0, "kappa": 0, "cell": 0, "collision": 0}
    for t in range(PERIODS):
        if t < WARMUP:
            cmd = (torch.rand(n, 6, generator=g, dtype=torch.float64) * 2 - 1) * KIN.qd_max
        else:
            cmd = adversarial(mode, q, t, g, capsules)
        safe, info = f(q, qd, cmd, None, a, prev)
        q_k, qd_k = speedj_period(q, qd, safe, prev, bound, lat, f.cycle_s, f.cycles)
        states = q_k.reshape(-1, 6)
        worst["limit"] += int(((q_k < KIN.q_min) | (q_k > KIN.q_max)).any(-1).any(-1).sum())
        c3, c5, cg = KIN.module.det_factors(q_k)
        mu = A2A3 * (c3 * c5 * cg).abs()
        speed = qd_k.abs().amax(-1)
        worst["mu"] += int((mu < TH.mu_stop).any(-1).sum())
        worst["critical_fast"] += int(((mu < TH.mu_critical) & (speed > TH.qd_stop)).any(-1).sum())
        now = torch.stack([torch.sign(c3), torch.sign(c5), torch.sign(cg)], -1)
        worst["cell"] += int((now != signs.unsqueeze(1)).any(-1).any(-1).sum())
        worst["collision"] += int((capsules.clearance(states).reshape(n, -1) < CONTACT_M).any(-1).sum())
        kappa = KIN.metrics(states).condition_number.reshape(n, -1)
        bad_kappa = (kappa > TH.kappa_stop) | ((speed > TH.qd_stop) & (kappa > TH.kappa_critical))
        worst["kappa"] += int(bad_kappa.any(-1).sum())
        assert not bool(info["emergency_stop"].any()), (
            "the filter stopped an arm: a state it let in was unsafe"
        )
        q, qd, prev = q_k[:, -1], qd_k[:, -1], safe
    assert worst == dict.fromkeys(worst, 0), f"arm-periods with a violation: {worst}"
