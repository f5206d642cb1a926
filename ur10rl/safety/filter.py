"""``SafetyFilter``: the command every policy's joint velocities pass before any robot moves.

``qd_safe, info = safety_filter(q, qd, qd_cmd)`` maps the measured joint state, q (*B, 6) rad and
qd (*B, 6) rad/s, and a commanded joint velocity (*B, 6) rad/s to the velocity the robot may be sent,
for one policy period ``dt``, in named steps:

1. ``_prepare`` / ``_sanitize``: NaN or inf anywhere in a row of q, qd or qd_cmd: emergency stop (latched).
2. ``_current_state``: Algorithm 5 on the measured (q, qd): its EMERGENCY_STOP (mu < mu_stop,
   kappa > kappa_stop, or the critical band faster than qd_stop) stops and latches, as the paper's
   Algorithm 5 says; there is no recovery path.
3. ``_speed_limits``: the command is scaled down as a whole (direction kept) until every joint is
   within ``qd_max``; ``_position_box``: each joint's command is bounded so that, followed for the
   period and braked, that joint stops about ``limit_margin`` short of its limits (a joint pushing
   into its limit is held alone; step 7 checks the exact motion).
4. ``_barrier`` (optional): with g = d mu / dq (closed form), enforce g . qd >= -rate * max(mu - floor,
   0) by removing the smallest part of qd along g (floor: Algorithm 5's mu_critical by default).
5. ``_algorithm5``: Algorithm 5 on the state the arm is predicted to reach at the end of the period
   (the acceleration model below): its scale (1, 0.5, 0.1); with the speed governor (ours) a command
   that would land in the critical band faster than ``qd_stop`` is first slowed to just under it.
6. ``_fuzzy_class`` (optional): the fuzzy class of that predicted state scales the command.
7. ``_braking`` (``_check``, ``_ladder``): the braking-aware check. The arm follows a speedJ command
   at a bounded acceleration (``ur10rl.motion``): it keeps its measured velocity for ``latency``
   cycles, ramps toward the command for the period, and can then do no better than brake
   (speedJ(0, a)) along a straight line. A command passes only if that whole predicted motion stays
   (a) inside the joint limits with ``limit_margin`` (checked at every cycle and at the stopping
   position), (b) at mu >= ``mu_margin`` x mu_stop everywhere and, wherever the arm would be faster
   than ``speed_margin`` x qd_stop, out of the critical band (mu >= ``critical_margin`` x mu_critical,
   kappa <= kappa_critical / ``critical_margin``; kappa from the end of the period on, at the braking
   samples and where braking has slowed the arm to qd_stop, ``_path``), (c) in the current
   singularity-free cell (no sign change of sin q3, sin q5 or the shoulder factor: det J never
   crosses 0), and (d) at least ``clearance`` m from self-collision and the mounting surface
   (``_capsule_contact``: capsule model, at four states of each motion, for the (row, pair)
   combinations whose separation could fall that far within the motion; float32, good to ~1e-6 m).
   A sample that starts worse than a margin need only not get worse (an arm near a limit may leave
   it; a separation, by no more than 2e-6 m). The command steps 3-6 made is checked with every
   reason; failing that, the largest of the ``scales`` x command that passes (a rung asks only
   whether it passes); failing all, where the command failed on (d), the slide (``slide``, ours):
   the command less its part that closes the capsule gaps nearest to contact (``_slide``), if it
   passes the same check; else 0: braking, the motion the previous period's check verified.

A final clamp to ``qd_max`` (``_output``) removes rounding. The output is never NaN and never exceeds
``qd_max``. Only step 2 stops; steps 3 to 7 shape the command (a predicted violation is avoided, not
stopped for).

Timing: ``timing.cycles`` controller cycles of ``timing.cycle_s`` s per period (``CommandFollowing``:
``simulated`` in an env, ``deployed`` in front of a robot), ``latency`` cycles, and the speedJ
acceleration ``acceleration`` rad/s^2, which a caller may give per row (an env that draws it per arm);
each joint's bound is min(a, qdd_max).

The latch is a (B,) bool buffer (``latched``), created on the first call; ``reset(mask)`` clears it
(all rows, or those where mask is True). A caller that keeps state elsewhere passes ``latched``
explicitly and reads the new latch from ``info["emergency_stop"]``; the buffer is then untouched.

No ``from __future__ import annotations`` here: TorchScript cannot resolve the NamedTuple types from
postponed (string) annotations.
"""

from typing import NamedTuple

import torch
from torch import Tensor, nn

from ur10rl.kinematics import Kinematics, load_kinematics
from ur10rl.kinematics.tracing import tracing
from ur10rl.motion import PeriodTiming, braking_distance, speedj_at, speedj_follow
from ur10rl.safety.emergency import EmergencyResult, EmergencyThresholds, Response, emergency_response
from ur10rl.safety.fuzzy import FuzzySafety
from ur10rl.safety.rules import CLASSES

__all__ = ["BrakingMargins", "SafetyFilter"]


# m: float32 capsule distances (the probe's, twice as fast) are good to ~1e-6 m at the UR10's scale;
# a separation that starts below the clearance and does not change is not taken for one that shrinks
_FLOAT32_SLACK = 2.0e-6
# The slide (step 7's last candidate, ours): the smallest separations it keeps from closing, the gap
# (m) above the clearance it keeps them to (a separation within it is pushed back out, so that the
# curvature of a tangent motion does not take it under the clearance), the rate (1/s) at which a
# larger gap may shrink, and the forward-difference steps (rad) of ds/dq per dtype.
_SLIDE_PAIRS = 3
_SLIDE_GAP_M = 0.005
_SLIDE_RATE = 2.0
_SLIDE_STEP_F64 = 1e-6
_SLIDE_STEP_F32 = 1e-3


class BrakingMargins(NamedTuple):
    """The braking-aware check's margins (``safety.filter.braking`` in ``conf/safety/default.yaml``)."""

    limit_margin: float  # rad from every joint limit
    mu_margin: float  # x mu_stop: the least mu on the predicted motion
    critical_margin: float  # on mu_critical (x) and kappa_critical (/) where the arm is fast
    speed_margin: float  # x qd_stop: "fast"
    clearance: float  # m: capsule clearance (self-collision, mounting surface)


class _Motion(NamedTuple):
    """What every candidate of one step is checked from, per row: the measured state (q, qd) (N, 6),
    the state after the latency (start, qd_start) (N, 6), the per-joint acceleration bound (N, 6) and
    the capsule separations of q (N, S)."""

    q: Tensor
    qd: Tensor
    start: Tensor
    qd_start: Tensor
    accel: Tensor
    clear: Tensor


def _raise_along(v: Tensor, g: Tensor, bound: Tensor, min_gg: float) -> tuple[Tensor, Tensor]:
    """(v', active): v (N, 6) moved the least distance along g (N, 6) so that g . v' >= bound (N,),
    where g . v < bound and |g|^2 > ``min_gg``; active (N,) bool, where it moved."""
    gg = (g * g).sum(-1)
    rate = (g * v).sum(-1)
    active = (rate < bound) & (gg > min_gg)
    step = torch.where(active, (bound - rate) / (gg + 1e-30), torch.zeros_like(rate))
    return v + step.unsqueeze(-1) * g, active


def _motion_rows(m: _Motion, idx: Tensor) -> _Motion:
    """The rows ``idx`` of every field."""
    return _Motion(m.q[idx], m.qd[idx], m.start[idx], m.qd_start[idx], m.accel[idx], m.clear[idx])


def _motion_repeat(m: _Motion, c: int) -> _Motion:
    """Every field stacked ``c`` times along the rows (one block per candidate)."""
    return _Motion(
        m.q.repeat(c, 1), m.qd.repeat(c, 1), m.start.repeat(c, 1), m.qd_start.repeat(c, 1),
        m.accel.repeat(c, 1), m.clear.repeat(c, 1),
    )  # fmt: skip


class _Inputs(NamedTuple):
    """A call's rows after step 1: q, qd, cmd (N, 6) (non-finite rows zeroed), the latch before the
    call and the finite rows (N,) bool, the per-joint acceleration bound (N, 6) and the command in
    effect (N, 6)."""

    q: Tensor
    qd: Tensor
    cmd: Tensor
    latched: Tensor
    finite: Tensor
    accel: Tensor
    prev: Tensor


class _Box(NamedTuple):
    """After steps 2-4: the command (N, 6), why it changed (N,) bool each (over the speed limits, a
    joint held by the position box, the barrier active) and the state after the latency (N, 6)."""

    qd: Tensor
    velocity_limited: Tensor
    held: Tensor
    barrier_active: Tensor
    start: Tensor
    qd_start: Tensor


class _Checked(NamedTuple):
    """What ``_check`` found for a candidate command, each (N,) bool (True: the reason applies)."""

    ok: Tensor
    limit: Tensor
    singular: Tensor
    cell: Tensor
    collision: Tensor


def _capsules(kin: Kinematics) -> nn.Module:
    from ur10rl.kinematics.collision import CapsuleCollision

    return CapsuleCollision(kin.model).to(torch.float64)


class SafetyFilter(nn.Module):
    """Limits, Algorithm 5, singularity barrier, fuzzy scaling and the braking-aware check.

    Args:
        kinematics: the arm (limits, closed-form kinematics); its ``module`` is scripted with the filter.
        fuzzy: the fuzzy layer, evaluated in hard mode on the predicted state.
        thresholds: Algorithm 5's numbers (``safety.emergency``).
        dt: policy period in s: how long a command is held.
        timing: the period's controller cycles (``CommandFollowing.simulated`` or ``.deployed`` of dt).
        acceleration: speedJ's a in rad/s^2 the filter assumes unless a call gives one.
        latency: controller cycles before a command acts.
        barrier: enable step 4; barrier_rate: its rate in 1/s; barrier_floor: the manipulability it
            keeps the arm above (None: ``mu_warning``).
        speed_governor: slow critical-band commands to ``qd_stop`` in step 5.
        class_scale: velocity scale per fuzzy class (``CLASSES`` order), or None to skip step 6.
        braking: the margins of step 7, or None to skip it (an ideal arm that follows at once).
        scales: step 7's candidate scales, descending, the last 0.
        brake_samples: states sampled on the braking line.
        collision: a ``CapsuleCollision`` of the arm for step 7 (d), or None to skip (d).
        slide: step 7's last candidate where the command fails on (d): the command with its part
            toward the nearest capsule contacts removed, instead of braking the whole arm.
    """

    thresholds: EmergencyThresholds
    margins: BrakingMargins
    dt: float
    cycles: int
    cycle_s: float
    latency: int
    acceleration: float
    barrier: bool
    barrier_rate: float
    barrier_floor: float
    speed_governor: bool
    use_class_scale: bool
    use_braking: bool
    use_slide: bool
    slide_pairs: int
    slide_gap: float
    slide_rate: float
    slide_steps: tuple[float, float]
    scales: list[float]
    follow_samples: list[int]
    small_batch: int
    float32_slack: float
    a2a3: float

    def __init__(
        self,
        kinematics: Kinematics,
        fuzzy: FuzzySafety,
        thresholds: EmergencyThresholds,
        dt: float,
        timing: PeriodTiming,
        acceleration: float,
        latency: int,
        barrier: bool,
        barrier_rate: float,
        class_scale: list[float] | None = None,
        barrier_floor: float | None = None,
        speed_governor: bool = False,
        braking: BrakingMargins | None = None,
        scales: tuple[float, ...] = (1.0, 0.5, 0.25, 0.0),
        brake_samples: int = 6,
        collision: nn.Module | None = None,
        slide: bool = False,
    ) -> None:
        super().__init__()
        if not dt > 0.0 or not barrier_rate > 0.0 or not acceleration > 0.0:
            raise ValueError(
                f"dt, barrier_rate and acceleration must be > 0, got dt={dt}, barrier_rate={barrier_rate}, "
                f"acceleration={acceleration}"
            )
        if timing.cycles < 1 or not timing.cycle_s > 0.0 or latency < 0:
            raise ValueError(f"timing needs >= 1 cycle of > 0 s and latency >= 0, got {timing}, {latency}")
        if list(scales) != sorted(scales, reverse=True) or scales[0] != 1.0 or scales[-1] != 0.0:
            raise ValueError(f"scales must descend from 1.0 to 0.0, got {list(scales)}")
        if brake_samples < 1:
            raise ValueError(f"brake_samples must be >= 1, got {brake_samples}")
        self.kinematics = kinematics.module
        self.fuzzy = fuzzy
        self.collision = collision
        self.thresholds = thresholds
        self.dt = float(dt)
        self.cycles, self.cycle_s = int(timing.cycles), float(timing.cycle_s)
        self.latency, self.acceleration = int(latency), float(acceleration)
        self.barrier = bool(barrier)
        self.barrier_rate = float(barrier_rate)
        self.barrier_floor = float(thresholds.mu_warning if barrier_floor is None else barrier_floor)
        if not 0.0 <= self.barrier_floor <= thresholds.mu_warning:
            raise ValueError(f"barrier_floor must be in [0, mu_warning], got {self.barrier_floor}")
        self.speed_governor = bool(speed_governor)
        self.use_braking = braking is not None
        self.margins = braking if braking is not None else BrakingMargins(0.0, 1.0, 1.0, 1.0, 0.0)
        self.scales = [float(s) for s in scales]
        self.use_slide = bool(slide) and self.use_braking and collision is not None
        self.slide_pairs, self.slide_gap, self.slide_rate = _SLIDE_PAIRS, _SLIDE_GAP_M, _SLIDE_RATE
        self.slide_steps = (_SLIDE_STEP_F64, _SLIDE_STEP_F32)
        self.small_batch = 16  # up to this many rows, every candidate is checked at once
        self.float32_slack = _FLOAT32_SLACK
        k = self.cycles  # the period's cycles sampled: a third, two thirds, the end
        self.follow_samples = sorted({max(1, -(-k // 3)), max(1, -(-2 * k // 3)), k})
        self.use_class_scale = class_scale is not None
        class_scales = class_scale if class_scale is not None else [1.0] * len(CLASSES)
        if len(class_scales) != len(CLASSES) or any(not 0.0 <= s <= 1.0 for s in class_scales):
            raise ValueError(f"class_scale needs {len(CLASSES)} values in [0, 1], got {class_scales}")
        self.a2a3 = float(kinematics.model.a[1] * kinematics.model.a[2])
        self._register_buffers(kinematics, class_scales, brake_samples)

    def _register_buffers(
        self, kinematics: Kinematics, class_scales: list[float], brake_samples: int
    ) -> None:
        """The limits (float64; cast to the input's dtype per call), the class scales, the braking
        samples' shares of distance and speed, and the (empty) latch."""
        for name in ("q_min", "q_max", "qd_max", "qdd_max"):
            self.register_buffer(name, getattr(kinematics, name).detach().to(torch.float64).cpu())
        self.register_buffer("class_scale", torch.tensor(class_scales, dtype=torch.float64))
        tau = (torch.arange(brake_samples, dtype=torch.float64) + 1.0) / (brake_samples + 1.0)
        self.register_buffer("brake_share", 2.0 * tau - tau * tau)  # distance share at time share tau
        self.register_buffer("brake_speed", 1.0 - tau)  # speed share there
        self.register_buffer("latched", torch.zeros(0, dtype=torch.bool), persistent=False)

    @classmethod
    def from_config(
        cls, cfg, robot: str = "ur10", dt: float | None = None, timing: str = "deployed"
    ) -> "SafetyFilter":
        """Build from a safety config (``SafetyConfig``, a mapping or the Hydra ``safety`` node).

        Args:
            cfg: the whole safety config (emergency, filter, fuzzy).
            robot: robot name or YAML path for ``load_kinematics`` (its ``motion`` gives a, latency).
            dt: policy period in s; None uses ``filter.dt`` of the config.
            timing: "deployed" (whole controller cycles, in front of a robot) or "simulated" (an env's).
        """
        from ur10rl.safety.config import SafetyConfig, as_config

        c = as_config(cfg, SafetyConfig)
        kin = load_kinematics(robot, dtype=torch.float64)
        period = c.filter.dt if dt is None else dt
        motion = kin.model.motion
        if timing not in ("deployed", "simulated"):
            raise ValueError(f"timing must be 'deployed' or 'simulated', got {timing!r}")
        split = motion.deployed(period) if timing == "deployed" else motion.simulated(period)
        scale = None if c.filter.class_scale is None else [float(c.filter.class_scale[k]) for k in CLASSES]
        b = c.filter.braking
        margins = BrakingMargins(b.limit_margin, b.mu_margin, b.critical_margin, b.speed_margin, b.clearance)
        return cls(
            kin,
            FuzzySafety.from_config(c.fuzzy),
            EmergencyThresholds.from_config(c.emergency),
            dt=period,
            timing=split,
            acceleration=motion.acceleration,
            latency=motion.latency_cycles,
            barrier=c.filter.barrier.enabled,
            barrier_rate=c.filter.barrier.rate,
            class_scale=scale,
            barrier_floor=c.filter.barrier.floor,
            speed_governor=c.filter.speed_governor,
            braking=margins if b.enabled else None,
            scales=tuple(b.scales),
            brake_samples=b.brake_samples,
            collision=_capsules(kin) if b.enabled and b.collision else None,
            slide=b.slide,
        )

    @classmethod
    def default(
        cls, robot: str = "ur10", dt: float | None = None, timing: str = "deployed"
    ) -> "SafetyFilter":
        """The filter of ``conf/safety/default.yaml`` for ``robot``; ``dt`` overrides the period."""
        from ur10rl.safety.config import load_safety_config

        return cls.from_config(load_safety_config(), robot=robot, dt=dt, timing=timing)

    @torch.jit.export
    def reset(self, mask: Tensor | None = None) -> None:
        """Release latched emergency stops: every row, or the rows where ``mask`` (B,) is True."""
        if mask is None or self.latched.numel() == 0:
            self.latched = torch.zeros_like(self.latched)
        else:
            self.latched = self.latched & ~mask.reshape(self.latched.shape).to(
                self.latched.device, torch.bool
            )

    # ----------------------------------------------------------------------------------- the steps
    def _latch_in(self, latched: Tensor | None, n: int, device: torch.device) -> Tensor:
        if latched is not None:
            return latched.reshape(n).to(torch.bool)
        if self.latched.shape[0] != n:
            if bool(self.latched.any()):
                raise RuntimeError(
                    f"SafetyFilter holds latched emergency stops for {self.latched.shape[0]} rows; "
                    f"call reset() before filtering a batch of {n}"
                )
            self.latched = torch.zeros(n, dtype=torch.bool, device=device)
        return self.latched

    def _sanitize(self, q: Tensor, qd: Tensor, cmd: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(finite (N,), q, qd, cmd with non-finite rows zeroed): the pipeline never sees a NaN."""
        inf = float("inf")
        finite = (q.abs() < inf).all(-1) & (qd.abs() < inf).all(-1) & (cmd.abs() < inf).all(-1)
        keep = finite.unsqueeze(-1)
        zero = torch.zeros_like(q)
        return finite, torch.where(keep, q, zero), torch.where(keep, qd, zero), torch.where(keep, cmd, zero)

    def _current_state(self, q: Tensor, qd: Tensor, current: tuple[Tensor, Tensor] | None) -> Tensor:
        """Algorithm 5 on the measured state (response (N,) int64); ``current``: its (mu, kappa) if the
        caller has them (the policy evaluated them for its observation)."""
        if current is None:
            mu, kappa, _ = self.kinematics.metrics(q)
        else:
            mu, kappa = current[0].reshape(-1).to(q.dtype), current[1].reshape(-1).to(q.dtype)
        return emergency_response(mu, kappa, qd, self.thresholds).response

    def _speed_limits(self, cmd: Tensor) -> tuple[Tensor, Tensor]:
        ratio = (cmd.abs() / self.qd_max.to(cmd.dtype)).amax(-1)
        return cmd / torch.clamp(ratio, min=1.0).unsqueeze(-1), ratio > 1.0

    def _position_box(self, start: Tensor, cmd: Tensor, accel: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Per-joint bounds (lo, hi) (N, 6) on the command so that each joint, from its state after the
        latency, followed by the period and the braking at the bound, stops about ``limit_margin`` short
        of its limits: (room) / (period + T / 2), T the braking time of the command (set by the joint
        with the farthest to go). A joint pushing into its limit is held there alone, the others keep
        moving (step 7 then checks the exact motion). Also returns whether a joint was held (N,)."""
        m = self.margins.limit_margin
        t_brake = (cmd.abs() / accel).amax(-1, keepdim=True)
        horizon = self.cycles * self.cycle_s + 0.5 * t_brake  # s of motion per rad/s of command
        hi = torch.clamp((self.q_max.to(cmd.dtype) - m - start) / horizon, min=0.0)
        lo = torch.clamp((self.q_min.to(cmd.dtype) + m - start) / horizon, max=0.0)
        vmax = self.qd_max.to(cmd.dtype)
        hi, lo = torch.minimum(hi, vmax), torch.maximum(lo, -vmax)
        held = ((cmd > hi) | (cmd < lo)).any(-1)
        return lo, hi, held

    def _barrier(self, q: Tensor, qd: Tensor, lo: Tensor, hi: Tensor) -> tuple[Tensor, Tensor]:
        """g . qd >= b with b = -rate * max(mu - floor, 0) <= 0, by the least change along g, within the
        box [lo, hi] (0 lies in both sets)."""
        mu, grad = self.kinematics.manipulability_and_grad(q)
        bound = -self.barrier_rate * torch.clamp(mu - self.barrier_floor, min=0.0)
        qd, active = _raise_along(qd, grad, bound, 0.0)  # |grad| = 0: g . qd = 0 >= bound already
        # the box may undo part of the correction: shrink toward 0 (inside both sets)
        qd = torch.minimum(torch.maximum(qd, lo), hi)
        rate = (grad * qd).sum(-1)
        eps = 2.220446049250313e-16 if qd.dtype == torch.float64 else 1.1920928955078125e-07  # no finfo in TS
        tol = 64.0 * eps * torch.sqrt((grad * grad).sum(-1) * (qd * qd).sum(-1))
        violated = rate < bound - tol
        shrink = torch.where(
            violated, bound / torch.where(violated, rate, -torch.ones_like(rate)), torch.ones_like(rate)
        )
        return qd * torch.clamp(shrink, 0.0, 1.0).unsqueeze(-1), active

    def _latency(self, q: Tensor, qd: Tensor, prev: Tensor, accel: Tensor) -> tuple[Tensor, Tensor]:
        """(q, qd) (N, 6) after the ``latency`` cycles in which the command in effect still acts."""
        if self.latency == 0:
            return q, qd
        q_l, qd_l = speedj_follow(q, qd, prev, accel, self.cycle_s, self.latency)
        return q_l[:, -1], qd_l[:, -1]

    def _algorithm5(self, cmd: Tensor, mu: Tensor, kappa: Tensor) -> tuple[Tensor, Tensor]:
        """Algorithm 5's scale on the predicted end of the period (mu, kappa there): (command, response).

        A predicted stop is left to step 7 (which avoids it); the scales apply to the warnings."""
        if self.speed_governor:
            th = self.thresholds
            speed = cmd.abs().amax(-1)
            cap = ((mu < th.mu_critical) | (kappa > th.kappa_critical)) & (speed > th.qd_stop)
            factor = (th.qd_stop * (1.0 - 1e-6)) / torch.clamp(speed, min=1e-12)
            cmd = torch.where(cap.unsqueeze(-1), cmd * factor.unsqueeze(-1), cmd)
        alg5 = emergency_response(mu, kappa, cmd, self.thresholds)
        stop = alg5.response == Response.EMERGENCY_STOP.value
        scale = torch.where(stop, torch.ones_like(alg5.scale), alg5.scale)
        return cmd * scale.to(cmd.dtype).unsqueeze(-1), alg5.response

    def _kappa(self, points: Tensor, need: Tensor) -> Tensor:
        """kappa (N, S) at points (N, S, 6) where ``need`` (N, S) (elsewhere 0): one metrics call on
        those points alone, none when there are none (every point while tracing)."""
        n, s = need.shape[0], need.shape[1]
        if torch.jit.is_scripting() or not tracing():
            idx = need.reshape(-1).nonzero().squeeze(-1)
            flat = torch.zeros(n * s, dtype=points.dtype, device=points.device)
            if idx.numel() > 0:
                _, kappa, _ = self.kinematics.metrics(points.reshape(-1, 6).index_select(0, idx))
                flat = flat.index_copy(0, idx, kappa)
            return flat.reshape(n, s)
        _, kappa, _ = self.kinematics.metrics(points.reshape(-1, 6))
        kappa = kappa.reshape(n, s)
        return torch.where(need, kappa, torch.zeros_like(kappa))

    def _path(self, start: Tensor, qd_start: Tensor, cmd: Tensor, accel: Tensor) -> tuple[Tensor, Tensor]:
        """The predicted motion from (start, qd_start) under ``cmd`` for the period, then braking: states
        (N, F + S + 3, 6) (start, F cycles of the period (``follow_samples``, the last its end), S
        braking samples, the stop, and the state where braking slows the arm to qd_stop) and their
        speeds (N, F + S + 3), max |qd| over the joints.

        The last is the braking line's last state that Algorithm 5 judges fast (at qd_stop; the end of
        the period if the arm is no faster there): the critical band is a stop up to there and not
        after, and kappa rises toward a singularity, so it is checked where it matters most. The S
        fixed samples alone can miss it: braking from 1.6 rad/s at 4 rad/s^2 toward the stretched
        elbow, kappa passed 100 at 0.66 rad/s, between the samples at 0.8 and 0.4 rad/s."""
        q_k, qd_k = speedj_at(start, qd_start, cmd, accel, self.cycle_s, self.follow_samples)  # (N, F, 6)
        q1, qd1 = q_k[:, -1], qd_k[:, -1]
        stop = braking_distance(qd1, accel, self.cycle_s)
        share = self.brake_share.to(start.dtype)
        q_b = q1.unsqueeze(1) + share.view(1, -1, 1) * stop.unsqueeze(1)  # on the braking line
        v1 = qd1.abs().amax(-1, keepdim=True)
        slow = torch.clamp(self.thresholds.qd_stop / torch.clamp(v1, min=1e-12), max=1.0)  # its speed share
        q_slow = q1 + (1.0 - slow * slow) * stop  # distance share 1 - s^2 at speed share s
        path = torch.cat([start.unsqueeze(1), q_k, q_b, (q1 + stop).unsqueeze(1), q_slow.unsqueeze(1)], 1)
        speed = torch.cat(
            [
                qd_start.abs().amax(-1, keepdim=True),
                qd_k.abs().amax(-1),
                v1 * self.brake_speed.to(start.dtype),
                0.0 * v1,
                v1 * slow,
            ],
            1,
        )
        return path, speed

    def _check(self, motion: _Motion, cmd: Tensor, reasons: bool = True) -> _Checked:
        """Step 7's verdict on one candidate command per row (see the module docstring). ``motion.clear``
        (N, S) holds the capsule separations of q (``CapsuleCollision.separations``, m; (N, 1) of inf
        without a capsule model). ``reasons``: every reason that applies, on every row; else only
        ``ok`` is meant (a rung of the ladder): kappa and the capsules skip rows already failing.

        The arm may act on the command at once or ``latency`` cycles late ((start, qd_start) is the
        state after them), and the shorter delay is not the safer one (it ramps toward the new command
        earlier): limits, cells, mu and the capsules are checked on both motions, kappa on the late one.
        """
        q, qd, start, qd_start = motion.q, motion.qd, motion.start, motion.qd_start
        accel = motion.accel
        m, th = self.margins, self.thresholds
        late, late_speed = self._path(start, qd_start, cmd, accel)  # (N, P, 6)
        if self.latency > 0:
            now, now_speed = self._path(q, qd, cmd, accel)
            paths, speeds = torch.cat([late, now], 1), torch.cat([late_speed, now_speed], 1)
        else:
            now, paths, speeds = late, late, late_speed
        # (a) joint limits: every cycle and the stopping position (each joint brakes monotonically)
        lo = torch.minimum(self.q_min.to(q.dtype) + m.limit_margin, q).unsqueeze(1)
        hi = torch.maximum(self.q_max.to(q.dtype) - m.limit_margin, q).unsqueeze(1)
        limit = ((paths < lo) | (paths > hi)).any(-1).any(-1)
        # (c) the cell: no factor of det J changes sign
        s3, s5, g = self.kinematics.det_factors(paths)
        n3, n5, ng = self.kinematics.det_factors(q)
        flips = (s3 * n3.unsqueeze(1) <= 0.0) | (s5 * n5.unsqueeze(1) <= 0.0) | (g * ng.unsqueeze(1) <= 0.0)
        cell = flips.any(-1)
        # (b) Algorithm 5's stop thresholds with margin: mu everywhere (closed form); where fast, the
        # critical band on mu, and on kappa from the end of the period on (kappa > kappa_critical
        # needs mu < ~0.04: computed only below mu_warning)
        mu = self.a2a3 * (s3 * s5 * g).abs()
        mu_now = self.a2a3 * (n3 * n5 * ng).abs()
        fast = speeds > th.qd_stop * m.speed_margin
        floor = torch.minimum(torch.full_like(mu_now, th.mu_stop * m.mu_margin), mu_now).unsqueeze(1)
        singular = ((mu < floor) | (fast & (mu < th.mu_critical * m.critical_margin))).any(-1)
        k1, width = len(self.follow_samples), late.shape[1]  # path index of q1, states per motion
        need = fast & (mu < th.mu_warning)
        need_late = need[:, k1:width]
        if self.latency > 0:
            need_late = need_late | need[:, width + k1 :]
        alive = torch.ones_like(limit) if reasons else ~(limit | cell | singular)
        kappa = self._kappa(late[:, k1:], need_late & alive.unsqueeze(-1))
        singular = singular | (kappa > th.kappa_critical / m.critical_margin).any(-1)
        if not reasons:
            alive = alive & ~singular
        collision = self._capsule_contact(motion, paths, late, now, k1, alive)
        ok = ~(limit | cell | singular | collision)
        return _Checked(ok, limit, singular, cell, collision)

    def _capsule_contact(
        self, motion: _Motion, paths: Tensor, late: Tensor, now: Tensor, k1: int, alive: Tensor
    ) -> Tensor:
        """Step 7 (d): (N,) bool, some capsule separation falls below the clearance margin (or below
        where it starts, if less) at four states of each motion (a third into the period, its end, half
        way through braking, the stop). Computed only on the rows where ``alive`` (N,) and there on the
        (row, separation) pairs that could come that close: none changes by more than
        separation_reach . travel."""
        collision = torch.zeros_like(paths[:, 0, 0], dtype=torch.bool)
        if self.collision is None:
            return collision
        q, clear, width = motion.q, motion.clear, late.shape[1]
        now_clear = clear.amin(-1)
        need_clear = torch.minimum(torch.full_like(now_clear, self.margins.clearance), now_clear)
        travel = (paths - q.unsqueeze(1)).abs().amax(1)  # (N, 6) rad, the farthest each joint goes
        bound = travel @ self.collision.separation_reach.to(q.dtype).t()  # (N, S) m
        close = (clear - bound) < need_clear.unsqueeze(-1)  # (N, S): the separations that could
        near = close.any(-1) & alive
        s_b = width - k1 - 3  # braking samples (then the stop, then the state at qd_stop)
        at = [k1 // 2, k1, k1 + 1 + s_b // 2, width - 2]
        probe = torch.cat([late[:, at], now[:, at]], 1) if self.latency > 0 else late[:, at]
        if torch.jit.is_scripting() or not tracing():  # only those (row, separation) pairs
            idx = near.nonzero().squeeze(-1)
            if idx.numel() > 0:
                least = self.collision.least_separation(probe[idx].float(), close[idx]).to(q.dtype)
                low = least < need_clear[idx] - self.float32_slack
                collision = collision.index_copy(0, idx, low)
            return collision
        return near & (self.collision.clearance(probe).amin(-1) < need_clear)

    def _ladder(self, motion: _Motion, cmd: Tensor, first: _Checked) -> tuple[Tensor, Tensor, Tensor]:
        """Step 7's (command (N, 6), scale (N,), slid (N,) bool): scale 1 where ``cmd`` passed, else the
        largest of ``scales`` that passes, each smaller candidate checked on the rows still without
        one; else, where ``cmd`` failed on (d) and the slide passes, the slide (scale 0, slid); else 0."""
        scale = torch.where(first.ok, torch.ones_like(cmd[:, 0]), torch.zeros_like(cmd[:, 0]))
        ok = first.ok
        for s in self.scales[1:-1]:
            if bool(ok.all()):
                break
            idx = (~ok).nonzero().squeeze(-1)
            v = self._check(_motion_rows(motion, idx), cmd[idx] * s, False)
            chosen = torch.where(v.ok, torch.full_like(scale[idx], s), torch.zeros_like(scale[idx]))
            scale = scale.index_copy(0, idx, chosen)
            ok = ok.index_copy(0, idx, v.ok)
        out = cmd * scale.unsqueeze(-1)
        slid = torch.zeros_like(ok)
        if self.use_slide:
            idx = (~ok & first.collision).nonzero().squeeze(-1)
            if idx.numel() > 0:
                rows = _motion_rows(motion, idx)
                moved = self._slide(rows, cmd[idx])
                passed = self._check(rows, moved, False).ok
                out = out.index_copy(0, idx, torch.where(passed.unsqueeze(-1), moved, out[idx]))
                slid = slid.index_copy(0, idx, passed)
        return out, scale, slid

    def _every_candidate(self, motion: _Motion, cmd: Tensor) -> tuple[Tensor, Tensor, Tensor, _Checked]:
        """``_ladder`` without a data-dependent branch, for torch.export and ONNX: every candidate of
        every row (the slide too) in one check. Returns ``_ladder``'s three and the verdict on ``cmd``."""
        c, n = len(self.scales) - 1, cmd.shape[0]
        cands = [cmd * s for s in self.scales[:-1]]
        if self.use_slide:
            cands.append(self._slide(motion, cmd))
        v = self._check(_motion_repeat(motion, len(cands)), torch.cat(cands, 0))
        ok = v.ok.reshape(len(cands), n)
        scale = torch.zeros_like(cmd[:, 0])
        for i in range(c - 1, -1, -1):
            scale = torch.where(ok[i], torch.full_like(scale, self.scales[i]), scale)
        out = cmd * scale.unsqueeze(-1)
        first = _Checked(v.ok[:n], v.limit[:n], v.singular[:n], v.cell[:n], v.collision[:n])
        slid = torch.zeros_like(first.ok)
        if self.use_slide:
            slid = ok[c] & ~ok[:c].any(0) & first.collision
            out = torch.where(slid.unsqueeze(-1), cands[c], out)
        return out, scale, slid, first

    def _slide(self, motion: _Motion, cmd: Tensor) -> Tensor:
        """Step 7's slide candidate (ours), (N, 6) rad/s: ``cmd`` less its part that closes the capsule
        gaps nearest to contact. For each of the ``_SLIDE_PAIRS`` smallest separations s (m) of q, with
        its gradient g = ds/dq (forward differences), g . qd >= -rate (s - (clearance + gap)) by the
        least change along g (two passes over them, as the barrier does for mu), then scaled as a whole
        into qd_max. Only a candidate: step 7 checks it like any other."""
        collision = self.collision
        if collision is None:
            return cmd
        q = motion.q
        n = q.shape[0]
        h = self.slide_steps[0] if q.dtype == torch.float64 else self.slide_steps[1]
        steps = torch.eye(6, dtype=q.dtype, device=q.device) * h
        states = torch.cat([q.unsqueeze(1), q.unsqueeze(1) + steps.unsqueeze(0)], 1).reshape(-1, 6)
        sep = collision.separations(states).to(q.dtype).reshape(n, 7, -1)
        k = min(self.slide_pairs, sep.shape[-1])
        s, which = torch.topk(sep[:, 0], k, dim=-1, largest=False)
        grad = (sep[:, 1:].gather(2, which.unsqueeze(1).expand(n, 6, k)) - s.unsqueeze(1)) / h  # (N, 6, k)
        v = cmd
        target = self.margins.clearance + self.slide_gap
        for _ in range(2):
            for i in range(k):
                v, _ = _raise_along(v, grad[:, :, i], -self.slide_rate * (s[:, i] - target), 1e-12)
        return self._speed_limits(v)[0]

    # ----------------------------------------------------------------------------------- forward
    def forward(
        self,
        q: Tensor,
        qd: Tensor,
        qd_cmd: Tensor,
        latched: Tensor | None = None,
        acceleration: Tensor | None = None,
        qd_prev: Tensor | None = None,
        current: tuple[Tensor, Tensor] | None = None,
        separation: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Filter a batch of commands.

        Args:
            q: (*B, 6) measured joint positions, rad.
            qd: (*B, 6) measured joint velocities, rad/s.
            qd_cmd: (*B, 6) commanded joint velocities, rad/s.
            latched: (*B,) bool emergency-stop latch to use instead of the module's buffer.
            acceleration: (*B,) speedJ acceleration per row, rad/s^2; None: the filter's own.
            qd_prev: (*B, 6) the command in effect (the last one sent), rad/s: the arm still follows it
                during the latency. None: the measured qd (an arm that has caught up with it).
            current: (mu, kappa) (*B,) of q when the caller has computed them (saves a metrics pass).
            separation: (*B, S) m, ``CapsuleCollision.separations`` of q when the caller has them (saves
                a pass).

        Returns:
            qd_safe (*B, 6) in rad/s (dtype of the inputs), and per row (*B,): ``emergency_stop``
            (latched after this step), ``nonfinite``, ``current_response`` (Algorithm 5 on the measured
            state, int64), ``velocity_limited``, ``barrier_active``, ``response`` (Algorithm 5 on the
            predicted end of the period, int64), ``response_scale``, ``rate_hz``, ``manipulability`` and
            ``condition_number`` (there), ``admissible_scale`` (step 7's; 0 where slid), ``braking``
            (no candidate passed: the arm brakes), ``slid`` (the slide was sent), and why the command
            was cut: ``position_limited``,
            ``singularity_limited``, ``cell_limited``, ``collision_limited``; with a ``class_scale``
            also ``fuzzy_class`` (int64), ``fuzzy_score`` and ``class_scale``.
        """
        batch = list(qd_cmd.shape[:-1])
        x = self._prepare(q, qd, qd_cmd, latched, acceleration, qd_prev)
        now = self._current_state(x.q, x.qd, current)
        box = self._limits_and_barrier(x)
        motion = _Motion(x.q, x.qd, box.start, box.qd_start, x.accel, self._clearance(x, separation))
        # traced (torch.export) or a few rows (a robot's B = 1): every candidate in one check, which
        # costs what one check costs there; many rows: the ladder, only on the rows that need it
        traced = (not torch.jit.is_scripting() and tracing()) or x.cmd.shape[0] <= self.small_batch
        mu_next, kappa_next = self._predict(motion, box.qd)
        qd_a, response = self._algorithm5(box.qd, mu_next, kappa_next)
        alg5 = emergency_response(mu_next, kappa_next, qd_a, self.thresholds)
        qd_a, fuzzy_info = self._fuzzy_class(qd_a, mu_next, kappa_next)
        qd_b, scale, slid, verdict = self._braking(motion, qd_a, traced)
        stop = x.latched | (now == Response.EMERGENCY_STOP.value) | ~x.finite
        out = self._output(qd_b, stop, latched is None)
        info = self._info(x, now, box, response, alg5, (mu_next, kappa_next), scale, slid, verdict, stop)
        for key, value in fuzzy_info.items():
            info[key] = value
        for key in list(info.keys()):
            info[key] = info[key].reshape(batch)
        out_shape = list(batch)
        out_shape.append(6)
        return out.reshape(out_shape), info

    # ------------------------------------------------------- forward's steps, in the docstring's order
    def _info(
        self,
        x: _Inputs,
        now: Tensor,
        box: _Box,
        response: Tensor,
        alg5: EmergencyResult,
        predicted: tuple[Tensor, Tensor],
        scale: Tensor,
        slid: Tensor,
        verdict: _Checked,
        stop: Tensor,
    ) -> dict[str, Tensor]:
        """The per-row flags and values ``forward`` returns (see its docstring), (N,) each."""
        cut = scale < 1.0
        return {
            "emergency_stop": stop,
            "nonfinite": ~x.finite,
            "current_response": now,
            "velocity_limited": box.velocity_limited,
            "barrier_active": box.barrier_active,
            "response": response,
            "response_scale": alg5.scale.to(x.cmd.dtype),
            "rate_hz": alg5.rate_hz.to(x.cmd.dtype),
            "manipulability": predicted[0],
            "condition_number": predicted[1],
            "admissible_scale": scale,
            "braking": (scale <= 0.0) & ~slid,
            "slid": slid,
            "position_limited": box.held | (cut & verdict.limit),
            "singularity_limited": cut & verdict.singular,
            "cell_limited": cut & verdict.cell,
            "collision_limited": cut & verdict.collision,
        }

    def _prepare(
        self,
        q: Tensor,
        qd: Tensor,
        qd_cmd: Tensor,
        latched: Tensor | None,
        acceleration: Tensor | None,
        qd_prev: Tensor | None,
    ) -> _Inputs:
        """Step 1: rows (N, 6) in one dtype, the latch before this call, non-finite rows zeroed (the
        pipeline never sees a NaN), the per-joint acceleration bound and the command in effect."""
        dtype = torch.promote_types(torch.promote_types(q.dtype, qd.dtype), qd_cmd.dtype)
        q, qd, cmd = q.reshape(-1, 6).to(dtype), qd.reshape(-1, 6).to(dtype), qd_cmd.reshape(-1, 6).to(dtype)
        n = cmd.shape[0]
        was_latched = self._latch_in(latched, n, cmd.device)
        finite, q, qd, cmd = self._sanitize(q, qd, cmd)
        if acceleration is None:
            a = torch.full((n, 1), self.acceleration, dtype=dtype, device=cmd.device)
        else:
            a = acceleration.reshape(-1, 1).to(dtype).expand(n, 1)
        accel = torch.minimum(a, self.qdd_max.to(dtype).unsqueeze(0))  # (N, 6) per-joint bound
        prev = qd if qd_prev is None else qd_prev.reshape(-1, 6).to(dtype)
        prev = torch.where(finite.unsqueeze(-1) & (prev.abs() < float("inf")), prev, torch.zeros_like(prev))
        return _Inputs(q, qd, cmd, was_latched, finite, accel, prev)

    def _limits_and_barrier(self, x: _Inputs) -> _Box:
        """Steps 3-4: the joint speed limits, the state after the latency, the per-joint position box
        and the singularity barrier."""
        qd_v, velocity_limited = self._speed_limits(x.cmd)
        start, qd_start = self._latency(x.q, x.qd, x.prev, x.accel)
        lo, hi, held = self._position_box(start, qd_v, x.accel)
        qd_v = torch.minimum(torch.maximum(qd_v, lo), hi)
        barrier_active = torch.zeros_like(x.finite)
        if self.barrier:
            qd_v, barrier_active = self._barrier(x.q, qd_v, lo, hi)
        return _Box(qd_v, velocity_limited, held, barrier_active, start, qd_start)

    def _clearance(self, x: _Inputs, separation: Tensor | None) -> Tensor:
        """The capsule separations of q (N, S) m for step 7 (d): the caller's, or computed; (N, 1) of
        inf without a capsule model or without step 7."""
        if not self.use_braking or self.collision is None:
            return torch.full_like(x.q[:, :1], float("inf"))
        if separation is None:
            return self.collision.separations(x.q)
        clear = separation.reshape(x.q.shape[0], -1).to(x.q.dtype)
        return torch.where(x.finite.unsqueeze(-1), clear, torch.full_like(clear, float("inf")))

    def _predict(self, motion: _Motion, cmd: Tensor) -> tuple[Tensor, Tensor]:
        """mu and kappa (N,) at the predicted end of the period under ``cmd``, for steps 5-6."""
        q1, _ = speedj_at(motion.start, motion.qd_start, cmd, motion.accel, self.cycle_s, [self.cycles])
        mu_next, kappa_next, _ = self.kinematics.metrics(q1[:, -1])
        return mu_next, kappa_next

    def _fuzzy_class(self, cmd: Tensor, mu: Tensor, kappa: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """Step 6: the fuzzy class's velocity scale on the predicted state (hard mode), with its info."""
        if not self.use_class_scale:
            return cmd, {}
        fz = self.fuzzy(mu, kappa, cmd.abs().mean(-1), True, None)
        class_scale = self.class_scale.to(cmd.dtype)[fz.label]
        info = {"fuzzy_class": fz.label, "fuzzy_score": fz.score.to(cmd.dtype), "class_scale": class_scale}
        return cmd * class_scale.unsqueeze(-1), info

    def _braking(self, motion: _Motion, cmd: Tensor, traced: bool) -> tuple[Tensor, Tensor, Tensor, _Checked]:
        """Step 7: the admissible command (N, 6), its scale of ``cmd`` (N,) (1 without step 7; 0 where
        slid), whether it is the slide (N,) bool, and the verdict on ``cmd`` itself."""
        if not self.use_braking:
            no = torch.zeros_like(cmd[:, 0], dtype=torch.bool)
            return cmd, torch.ones_like(cmd[:, 0]), no, _Checked(~no, no, no, no, no)
        if traced:
            return self._every_candidate(motion, cmd)
        verdict = self._check(motion, cmd)
        out, scale, slid = self._ladder(motion, cmd, verdict)
        return out, scale, slid, verdict

    def _output(self, cmd: Tensor, stop: Tensor, keep_latch: bool) -> Tensor:
        """The final clamp: within the speed limits, zeros where stopped; the module's latch takes ``stop``
        unless the caller passed its own."""
        vmax = self.qd_max.to(cmd.dtype)
        out = torch.minimum(torch.maximum(cmd, -vmax), vmax)
        if keep_latch:
            self.latched = stop
        return torch.where(stop.unsqueeze(-1), torch.zeros_like(out), out)
