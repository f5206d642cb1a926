"""``SafetyFilter``: the command every policy's joint velocities pass before any robot moves.

``qd_safe, info = safety_filter(q, qd_cmd)`` maps the joint state q (*B, 6) (rad) and a commanded
joint velocity (*B, 6) (rad/s) to the velocity the robot may execute, in this order:

1. NaN or inf anywhere in a row of q or qd_cmd: emergency stop (zero velocity, latched).
2. Velocity limits: the command is scaled down as a whole (direction kept) until every joint is
   within ``qd_max``; position limits one control period ``dt`` ahead: a joint whose next position
   would pass a limit is slowed to stop on it (a joint beyond it may only move back).
3. Singularity barrier (optional): with g = d mu / dq (closed form), enforce
   g . qd >= -rate * max(mu - floor, 0) by removing the smallest part of qd along g (floor:
   ``barrier_floor``, Algorithm 5's mu_critical by default in ``conf/safety/default.yaml``). Motion
   that raises mu always passes, so an arm that starts near a singularity can leave it.
4. Algorithm 5 on the predicted next configuration q + qd dt of the command the barrier let
   through (judged before the barrier, an arm at the floor was stopped for a command the barrier
   would have turned along the floor): its scale (1, 0.5, 0.1) or a stop; an emergency stop
   latches until ``reset``. With the speed governor (ours, ``speed_governor``), a command that would
   land in Algorithm 5's critical band faster than ``qd_stop`` is first slowed to just under
   ``qd_stop`` (direction kept): Algorithm 5 would stop the arm for its speed alone, and slowing
   down is what that branch asks for. Stops by mu < mu_stop or kappa > kappa_stop stay.
5. The fuzzy class of the predicted state (hard mode) scales the command (``class_scale``; the
   fuzzy layer is evaluated only when a class scale is configured).

A final clamp to the velocity and position boxes removes rounding. Steps 3 to 5 only shrink the
command or move it inside the boxes, so the output never exceeds a limit and is never NaN.

The latch is a (B,) bool buffer (``latched``), created on the first call; ``reset(mask)`` clears it
(all rows, or those where mask is True). A caller that keeps state elsewhere passes ``latched``
explicitly and reads the new latch from ``info["emergency_stop"]``; the buffer is then untouched.

No ``from __future__ import annotations`` here: TorchScript cannot resolve the NamedTuple types from
postponed (string) annotations.
"""

import torch
from torch import Tensor, nn

from ur10rl.kinematics import Kinematics, load_kinematics
from ur10rl.safety.emergency import EmergencyThresholds, Response, emergency_response
from ur10rl.safety.fuzzy import FuzzySafety
from ur10rl.safety.rules import CLASSES

__all__ = ["SafetyFilter"]


@torch.jit.unused
def _tracing() -> bool:
    """True while torch.export / dynamo traces the module (no data-dependent branches there)."""
    return torch.compiler.is_compiling()


class SafetyFilter(nn.Module):
    """Limits, Algorithm 5, singularity barrier and fuzzy scaling on batched joint-velocity commands.

    Args:
        kinematics: the arm (limits, closed-form kinematics); its ``module`` is scripted with the filter.
        fuzzy: the fuzzy layer, evaluated in hard mode on the predicted state.
        thresholds: Algorithm 5's numbers (``safety.emergency``).
        dt: control period in s (how far ahead position limits and Algorithm 5 look).
        barrier: enable step 3.
        barrier_rate: the barrier's rate in 1/s.
        barrier_floor: the manipulability the barrier keeps the arm above; None: ``mu_warning``.
        speed_governor: slow critical-band commands to ``qd_stop`` before Algorithm 5 (step 4).
        class_scale: velocity scale per fuzzy class (``CLASSES`` order), or None to skip step 5.
    """

    thresholds: EmergencyThresholds
    dt: float
    barrier: bool
    barrier_rate: float
    barrier_floor: float
    speed_governor: bool
    use_class_scale: bool

    def __init__(
        self,
        kinematics: Kinematics,
        fuzzy: FuzzySafety,
        thresholds: EmergencyThresholds,
        dt: float,
        barrier: bool,
        barrier_rate: float,
        class_scale: list[float] | None = None,
        barrier_floor: float | None = None,
        speed_governor: bool = False,
    ) -> None:
        super().__init__()
        if not dt > 0.0 or not barrier_rate > 0.0:
            raise ValueError(f"dt and barrier_rate must be > 0, got dt={dt}, barrier_rate={barrier_rate}")
        self.kinematics = kinematics.module
        self.fuzzy = fuzzy
        self.thresholds = thresholds
        self.dt = float(dt)
        self.barrier = bool(barrier)
        self.barrier_rate = float(barrier_rate)
        self.barrier_floor = float(thresholds.mu_warning if barrier_floor is None else barrier_floor)
        if not 0.0 <= self.barrier_floor <= thresholds.mu_warning:
            raise ValueError(f"barrier_floor must be in [0, mu_warning], got {self.barrier_floor}")
        self.speed_governor = bool(speed_governor)
        self.use_class_scale = class_scale is not None
        scales = class_scale if class_scale is not None else [1.0] * len(CLASSES)
        if len(scales) != len(CLASSES) or any(not 0.0 <= s <= 1.0 for s in scales):
            raise ValueError(f"class_scale needs {len(CLASSES)} values in [0, 1], got {scales}")
        for name in ("q_min", "q_max", "qd_max"):  # limits in float64; cast to the input's dtype per call
            self.register_buffer(name, getattr(kinematics, name).detach().to(torch.float64).cpu())
        self.register_buffer("class_scale", torch.tensor(scales, dtype=torch.float64))
        self.register_buffer("latched", torch.zeros(0, dtype=torch.bool), persistent=False)

    @classmethod
    def from_config(cls, cfg, robot: str = "ur10", dt: float | None = None) -> "SafetyFilter":
        """Build from a safety config (``SafetyConfig``, a mapping or the Hydra ``safety`` node).

        Args:
            cfg: the whole safety config (emergency, filter, fuzzy).
            robot: robot name or YAML path for ``load_kinematics``.
            dt: control period in s; None uses ``filter.dt`` of the config.
        """
        from ur10rl.safety.config import SafetyConfig, as_config

        c = as_config(cfg, SafetyConfig)
        scale = None if c.filter.class_scale is None else [float(c.filter.class_scale[k]) for k in CLASSES]
        return cls(
            load_kinematics(robot, dtype=torch.float64),
            FuzzySafety.from_config(c.fuzzy),
            EmergencyThresholds.from_config(c.emergency),
            dt=c.filter.dt if dt is None else dt,
            barrier=c.filter.barrier.enabled,
            barrier_rate=c.filter.barrier.rate,
            class_scale=scale,
            barrier_floor=c.filter.barrier.floor,
            speed_governor=c.filter.speed_governor,
        )

    @classmethod
    def default(cls, robot: str = "ur10", dt: float | None = None) -> "SafetyFilter":
        """The filter of ``conf/safety/default.yaml`` for ``robot``; ``dt`` overrides the control period."""
        from ur10rl.safety.config import load_safety_config

        return cls.from_config(load_safety_config(), robot=robot, dt=dt)

    @torch.jit.export
    def reset(self, mask: Tensor | None = None) -> None:
        """Release latched emergency stops: every row, or the rows where ``mask`` (B,) is True."""
        if mask is None or self.latched.numel() == 0:
            self.latched = torch.zeros_like(self.latched)
        else:
            self.latched = self.latched & ~mask.reshape(self.latched.shape).to(
                self.latched.device, torch.bool
            )

    def _boxes(self, q: Tensor) -> tuple[Tensor, Tensor]:
        """Per-joint velocity bounds (lo, hi) (N, 6): speed limits intersected with the position limits."""
        vmax = self.qd_max.to(q.dtype)
        hi = torch.minimum(torch.clamp((self.q_max.to(q.dtype) - q) / self.dt, min=0.0), vmax)
        lo = torch.maximum(torch.clamp((self.q_min.to(q.dtype) - q) / self.dt, max=0.0), -vmax)
        return lo, hi

    def forward(
        self, q: Tensor, qd_cmd: Tensor, latched: Tensor | None = None
    ) -> tuple[Tensor, dict[str, Tensor]]:
        """Filter a batch of commands.

        Args:
            q: (*B, 6) joint positions, rad.
            qd_cmd: (*B, 6) commanded joint velocities, rad/s.
            latched: (*B,) bool emergency-stop latch to use instead of the module's buffer.

        Returns:
            qd_safe (*B, 6) in rad/s (dtype of the inputs), and reasons (*B,) each: ``emergency_stop``
            (latched after this step), ``nonfinite``, ``velocity_limited``, ``position_limited``,
            ``response`` (Algorithm 5, int64), ``response_scale``, ``rate_hz``, ``barrier_active``,
            ``manipulability`` and ``condition_number`` (of the predicted configuration); with a
            ``class_scale`` also ``fuzzy_class`` (int64), ``fuzzy_score`` and ``class_scale``.
        """
        batch = list(qd_cmd.shape[:-1])
        dtype = torch.promote_types(q.dtype, qd_cmd.dtype)
        q = q.reshape(-1, 6).to(dtype)
        cmd = qd_cmd.reshape(-1, 6).to(dtype)
        n = cmd.shape[0]
        if latched is None:
            if self.latched.shape[0] != n:
                if bool(self.latched.any()):
                    raise RuntimeError(
                        f"SafetyFilter holds latched emergency stops for {self.latched.shape[0]} rows; "
                        f"call reset() before filtering a batch of {n}"
                    )
                self.latched = torch.zeros(n, dtype=torch.bool, device=cmd.device)
            was_latched = self.latched
        else:
            was_latched = latched.reshape(n).to(torch.bool)

        # 1. non-finite rows stop; the rest of the pipeline sees zeros there, never a NaN
        inf = float("inf")
        finite = (q.abs() < inf).all(-1) & (cmd.abs() < inf).all(-1)  # False for NaN and +-inf
        q = torch.where(finite.unsqueeze(-1), q, torch.zeros_like(q))
        cmd = torch.where(finite.unsqueeze(-1), cmd, torch.zeros_like(cmd))

        # 2. speed limits (whole vector scaled, direction kept), then position limits dt ahead
        vmax = self.qd_max.to(dtype)
        ratio = (cmd.abs() / vmax).amax(-1)
        qd = cmd / torch.clamp(ratio, min=1.0).unsqueeze(-1)
        lo, hi = self._boxes(q)
        qd_box = torch.minimum(torch.maximum(qd, lo), hi)
        velocity_limited = ratio > 1.0
        position_limited = (qd_box != qd).any(-1)
        qd = qd_box

        # 3. singularity barrier: g . qd >= b with b = -rate * max(mu - floor, 0) <= 0
        barrier_active = torch.zeros_like(finite)
        if self.barrier:
            mu, grad = self.kinematics.manipulability_and_grad(q)
            bound = -self.barrier_rate * torch.clamp(mu - self.barrier_floor, min=0.0)
            rate = (grad * qd).sum(-1)
            barrier_active = rate < bound
            step = torch.where(
                barrier_active, (bound - rate) / ((grad * grad).sum(-1) + 1e-30), torch.zeros_like(rate)
            )
            qd = torch.minimum(torch.maximum(qd + step.unsqueeze(-1) * grad, lo), hi)
            # the box may have undone part of the correction: shrink toward 0 (inside both sets).
            # Only for a real violation: after an exact projection the rate equals the bound up to
            # rounding, and with a bound of 0 (mu at the floor) a rounding-size negative rate would
            # give shrink = 0 and stop the whole command, motion along the level set included.
            rate = (grad * qd).sum(-1)
            eps = (
                2.220446049250313e-16 if dtype == torch.float64 else 1.1920928955078125e-07
            )  # no finfo in TS
            tol = 64.0 * eps * torch.sqrt((grad * grad).sum(-1) * (qd * qd).sum(-1))
            violated = rate < bound - tol
            shrink = torch.where(
                violated, bound / torch.where(violated, rate, -torch.ones_like(rate)), torch.ones_like(rate)
            )
            qd = qd * torch.clamp(shrink, 0.0, 1.0).unsqueeze(-1)

        # 4. Algorithm 5 on the configuration the (barrier-corrected) command leads to
        q_next = q + qd * self.dt
        mu_next, kappa_next, _ = self.kinematics.metrics(q_next)
        if self.speed_governor:
            th = self.thresholds
            speed = qd.abs().amax(-1)
            critical = (mu_next < th.mu_critical) | (kappa_next > th.kappa_critical)
            cap = critical & (speed > th.qd_stop)
            factor = (th.qd_stop * (1.0 - 1e-6)) / torch.clamp(speed, min=1e-12)
            if torch.jit.is_scripting() or not _tracing():
                if bool(cap.any()):  # metrics again for the slowed rows only
                    rows = cap.nonzero().squeeze(-1)
                    slow = qd[rows] * factor[rows].unsqueeze(-1)
                    qd = qd.index_copy(0, rows, slow)
                    mu_c, kappa_c, _ = self.kinematics.metrics(q[rows] + slow * self.dt)
                    mu_next = mu_next.index_copy(0, rows, mu_c)
                    kappa_next = kappa_next.index_copy(0, rows, kappa_c)
            else:  # torch.export / ONNX: no data-dependent branch, every row recomputed
                qd = torch.where(cap.unsqueeze(-1), qd * factor.unsqueeze(-1), qd)
                mu_c, kappa_c, _ = self.kinematics.metrics(q + qd * self.dt)
                mu_next = torch.where(cap, mu_c, mu_next)
                kappa_next = torch.where(cap, kappa_c, kappa_next)
        alg5 = emergency_response(mu_next, kappa_next, qd, self.thresholds)
        stop = (alg5.response == Response.EMERGENCY_STOP.value) | ~finite
        now_latched = was_latched | stop
        qd = qd * alg5.scale.to(dtype).unsqueeze(-1)

        # 5. fuzzy class of the predicted state (evaluated only when it scales the command)
        fuzzy_info: dict[str, Tensor] = {}
        if self.use_class_scale:
            fz = self.fuzzy(mu_next, kappa_next, qd.abs().mean(-1), True, None)
            class_scale = self.class_scale.to(dtype)[fz.label]
            qd = qd * class_scale.unsqueeze(-1)
            fuzzy_info = {
                "fuzzy_class": fz.label,
                "fuzzy_score": fz.score.to(dtype),
                "class_scale": class_scale,
            }

        # final: exact limits (rounding), stops
        qd = torch.minimum(torch.maximum(qd, lo), hi)
        qd = torch.where(now_latched.unsqueeze(-1), torch.zeros_like(qd), qd)
        if latched is None:
            self.latched = now_latched
        info: dict[str, Tensor] = {
            "emergency_stop": now_latched.reshape(batch),
            "nonfinite": (~finite).reshape(batch),
            "velocity_limited": velocity_limited.reshape(batch),
            "position_limited": position_limited.reshape(batch),
            "response": alg5.response.reshape(batch),
            "response_scale": alg5.scale.to(dtype).reshape(batch),
            "rate_hz": alg5.rate_hz.to(dtype).reshape(batch),
            "barrier_active": barrier_active.reshape(batch),
            "manipulability": mu_next.reshape(batch),
            "condition_number": kappa_next.reshape(batch),
        }
        for key, value in fuzzy_info.items():
            info[key] = value.reshape(batch)
        out_shape = list(batch)
        out_shape.append(6)
        return qd.reshape(out_shape), info
