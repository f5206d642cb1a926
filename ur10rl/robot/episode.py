"""One reaching episode of a policy on a robot backend, with the safety layers around it.

    result = run_episode(robot, policy, target=[0.2, -0.2, 1.2], dt=0.05, monitor=monitor)
    result.outcome, result.reason, result.final_distance, result.to_dict()["steps"][0]

The loop runs at the controller rate on ``robot.init_period()`` / ``robot.wait_period()`` and sends the
held command every cycle (speedJ at ``acceleration``); the policy runs every ``dt`` of controller time,
its command passes the ``SafetyFilter`` (Algorithm 5 on the measured state, limits, the barrier, the
braking-aware check, told the acceleration sent and the previous command) and is held until the
next step. A policy is one of:

* an exported policy with its filter inside (``torch.jit.load("policy.pt")``, a ``DeployedPolicy``):
  its ``forward_with_info`` is called and its ``emergency_stop`` flag ends the episode; it is
  ``reset()`` at the start and told ``set_acceleration(acceleration)``; no second filter is added.
  A policy that says it filters (``with_filter``) but has no ``forward_with_info`` is refused: its
  stop would look like "hold still";
* any callable ``qd_cmd = policy(q, qd, target)`` on float32 tensors q (1, 6) rad, qd (1, 6) rad/s,
  target (1, 3) m in the Base frame, returning (1, 6) rad/s (a bare export, a plain function): the
  ``safety_filter`` (default: ``SafetyFilter.default``) filters it;
* an evaluation controller that filters itself, returning an object with ``qd_cmd`` (executed as is),
  ``qd_policy`` and ``emergency_stop`` (pass ``safety_filter=None`` then).

Outcomes: ``reached`` (TCP, from the robot's own ``actual_TCP_pose``, within ``tolerance`` of the
target), ``timeout``, ``emergency_stop`` (the monitor, the filter, bad joint data, a non-finite command,
a protective stop) and ``aborted`` (link lost or stale, control program gone, Ctrl-C). The robot is
stopped on every exit path. Ctrl-C raises ``EpisodeInterrupted`` (a KeyboardInterrupt carrying the
partial result) after the stop.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.robot.base import Robot, RobotConnectionError
from ur10rl.robot.monitor import SafetyMonitor, validate_state
from ur10rl.safety import EmergencyThresholds, Response, SafetyFilter, emergency_response

__all__ = ["EpisodeInterrupted", "EpisodeResult", "Outcome", "StepRecord", "run_episode"]

Policy = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], Any]
PROTECTIVE_STOP_REASON = "the controller is in a protective stop"  # the reason when the controller stopped


class Outcome(enum.StrEnum):
    REACHED = "reached"
    TIMEOUT = "timeout"
    EMERGENCY_STOP = "emergency_stop"
    ABORTED = "aborted"


@dataclass
class StepRecord:
    """One policy step (lists so that it serializes as JSON).

    Attributes:
        t: s since the episode started (this machine's clock); controller_time: the robot's, s.
        q, qd: (6,) measured rad, rad/s; tcp: (6,) the robot's TCP pose (m, rotation vector rad).
        distance: |TCP - target| in m.
        policy_command: (6,) the policy's output; command: (6,) after the safety filter, held until the
            next step (the robot applies its speed scale on top: ``speed_scale``).
        mu, kappa, sigma_min: metrics of the measured q; response: Algorithm 5 on (q, qd).
        cycle_mu_min, cycle_limit_gap: over every controller cycle since the previous step (this one
            included): the least mu (closed-form |det J|) and the least distance of a joint to its
            limit (rad).
    """

    t: float
    controller_time: float
    q: list[float]
    qd: list[float]
    tcp: list[float]
    distance: float
    policy_command: list[float]
    command: list[float]
    speed_scale: float
    mu: float
    kappa: float
    sigma_min: float
    response: str
    cycle_mu_min: float = float("nan")
    cycle_limit_gap: float = float("nan")


class _CycleJudge:
    """Algorithm 5 on every controller cycle's measured state (mu in closed form and speed; kappa is
    judged at the policy steps), and the least mu and limit gap since the last ``take``."""

    def __init__(self, kin, thresholds: EmergencyThresholds) -> None:
        self.kin, self.th = kin, thresholds
        self.a2a3 = abs(kin.model.a[1] * kin.model.a[2])
        self.q_min, self.q_max = kin.q_min.numpy(), kin.q_max.numpy()
        self.mu_min, self.gap = float("inf"), float("inf")

    def see(self, q: np.ndarray, qd: np.ndarray) -> str | None:
        """Record one cycle; the reason for an emergency stop, or None."""
        s3, s5, g = self.kin.module.det_factors(torch.from_numpy(q))
        mu = self.a2a3 * abs(float(s3 * s5 * g))
        speed = float(np.max(np.abs(qd)))
        self.mu_min = min(self.mu_min, mu)
        self.gap = min(self.gap, float(np.min(np.minimum(q - self.q_min, self.q_max - q))))
        th = self.th
        if mu < th.mu_stop or (mu < th.mu_critical and speed > th.qd_stop):
            return f"Algorithm 5 on the measured state: mu {mu:.4f} at max |qd| {speed:.2f} rad/s"
        return None

    def take(self) -> tuple[float, float]:
        out = (self.mu_min, self.gap)
        self.mu_min, self.gap = float("inf"), float("inf")
        return out


@dataclass
class EpisodeResult:
    """How an episode ended, and its steps."""

    outcome: Outcome
    reason: str | None
    target: list[float]
    dt: float
    period: float
    duration_s: float
    steps: list[StepRecord] = field(default_factory=list)
    final_tcp: list[float] | None = None
    final_distance: float | None = None
    final_q: list[float] | None = None  # the reading after the stop (None: link down or data not finite)
    final_qd: list[float] | None = None
    monitor_events: list[dict[str, Any]] = field(default_factory=list)
    ended_at: float | None = None  # time.monotonic() when the outcome was decided

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.REACHED

    def arrays(self) -> dict[str, np.ndarray]:
        """The steps as arrays over T steps: q, qd, tcp, policy_command, command (T, 6); t, controller_time,
        distance, mu, kappa, sigma_min, speed_scale (T,); response (T,) int64 ``Response`` values."""
        names = [f.name for f in fields(StepRecord) if f.name != "response"]
        out = {n: np.array([getattr(s, n) for s in self.steps], dtype=np.float64) for n in names}
        for n in ("q", "qd", "tcp", "policy_command", "command"):
            out[n] = out[n].reshape(len(self.steps), 6)
        out["response"] = np.array([Response[s.response].value for s in self.steps], dtype=np.int64)
        return out

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["outcome"] = self.outcome.value
        return d


class EpisodeInterrupted(KeyboardInterrupt):
    """Ctrl-C during an episode; the robot has been stopped. ``result`` holds the steps so far."""

    def __init__(self, result: EpisodeResult) -> None:
        super().__init__("episode interrupted (Ctrl-C); the robot was stopped")
        self.result = result


def _as_command(out: Any) -> np.ndarray:
    if isinstance(out, torch.Tensor):
        out = out.detach().to("cpu", torch.float64).numpy()
    return np.asarray(out, dtype=np.float64).reshape(-1)


def _check_policy(policy: Policy) -> bool:
    """True where the policy filters itself and reports its stops (``forward_with_info``).

    Raises:
        ValueError: a policy that says it filters but whose stop the runner cannot see.
    """
    sees = hasattr(policy, "forward_with_info")
    if bool(getattr(policy, "with_filter", False)) and not sees:
        raise ValueError(
            "the policy filters its own commands (with_filter) but has no forward_with_info(): its "
            "emergency stop would look like 'hold still'; export it with ur10rl-export (policy.pt)"
        )
    return sees and bool(getattr(policy, "with_filter", False))


def _decide(
    policy: Policy,
    self_filtered: bool,
    filt: SafetyFilter | None,
    q: np.ndarray,
    qd: np.ndarray,
    goal: torch.Tensor,
    previous: np.ndarray,
    acceleration: float,
) -> tuple[np.ndarray, np.ndarray, str | None]:
    """One policy step: (policy command, command to hold, emergency-stop reason or None), (6,) rad/s."""
    args = (
        torch.as_tensor(q, dtype=torch.float32).reshape(1, 6),
        torch.as_tensor(qd, dtype=torch.float32).reshape(1, 6),
        goal,
    )
    zero = np.zeros(6)
    if self_filtered:  # an exported policy: its own filter and latch
        info = policy.forward_with_info(*args)
        raw, command = _as_command(info["qd_policy"]), _as_command(info["qd_cmd"])
        if bool(torch.as_tensor(info["emergency_stop"]).any()):
            return raw, zero, "the policy's safety filter: Algorithm 5 emergency stop (latched until reset)"
    else:
        out = policy(*args)
        if hasattr(out, "qd_cmd"):  # an evaluation controller's StepCommand: filtered already, its own latch
            raw = _as_command(getattr(out, "qd_policy", out.qd_cmd))
            command = _as_command(out.qd_cmd)
            if bool(torch.as_tensor(getattr(out, "emergency_stop", False)).any()):
                return raw, zero, "the controller's safety filter stopped the arm"
        else:
            raw = command = _as_command(out)
    for name, v in (("policy", raw), ("filtered", command)):
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            recorded = raw if raw.shape == (6,) else zero
            return recorded, zero, f"{name} command is non-finite or malformed: {v.tolist()}"
    if filt is not None:
        t = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float64)).reshape(1, 6)  # noqa: E731
        safe, info = filt(
            t(q), t(qd), t(command), None, torch.tensor([acceleration], dtype=torch.float64), t(previous)
        )
        command = safe.reshape(6).numpy()
        if bool(info["emergency_stop"].reshape(-1)[0]):
            return raw, zero, "safety filter: Algorithm 5 emergency stop on the measured state"
    return raw, command, None


def run_episode(
    robot: Robot,
    policy: Policy,
    target: Sequence[float],
    dt: float,
    tolerance: float = 0.02,
    timeout_s: float = 10.0,
    monitor: SafetyMonitor | None = None,
    safety_filter: SafetyFilter | str | None = "default",
    acceleration: float | None = None,
    mode: str = "speed",
    servo_lookahead: float = 0.1,
    servo_gain: float = 300.0,
    thresholds: EmergencyThresholds | None = None,
    start: Sequence[float] | None = None,
    move_speed: float = 1.05,
    move_acceleration: float = 1.4,
) -> EpisodeResult:
    """Run ``policy`` on ``robot`` until the TCP reaches ``target`` or the episode ends otherwise.

    Args:
        robot: a connected backend.
        policy: ``qd_cmd = policy(q, qd, target)`` (see the module docstring).
        target: (3,) m in the Base frame.
        dt: the policy's control period, s (the command is held for it).
        tolerance: success radius, m.
        timeout_s: wall-clock limit, s.
        monitor: a ``SafetyMonitor`` on the same robot; started here (and stopped at the end) unless
            already running. None runs without one (the filter and the runner's own checks remain).
        safety_filter: "default" for ``SafetyFilter.default(robot.model, dt)`` (none for a policy that
            filters itself), a filter, or None.
        acceleration: speedJ acceleration, rad/s^2 (the filters assume it); None: the robot's
            ``motion.acceleration`` (conf/robot).
        mode: "speed" (speedJ the held velocity each cycle) or "servo" (servoJ to the integrated target).
        thresholds: Algorithm 5's numbers for the per-step records; None loads the default config.
        start: (6,) rad; the arm first moves there (moveJ at ``move_speed`` rad/s, ``move_acceleration``
            rad/s^2), outside the episode's time. None starts where the arm is.

    Returns:
        ``EpisodeResult``. Raises ``EpisodeInterrupted`` on Ctrl-C (after stopping the robot); other
        exceptions of the policy propagate, after the stop.

    Raises:
        ValueError: bad settings, or a filtered policy whose stops cannot be seen (before any motion).
    """
    if mode not in ("speed", "servo"):
        raise ValueError(f"mode must be 'speed' or 'servo', got {mode!r}")
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    goal = np.asarray(target, dtype=np.float64).reshape(3)
    th = thresholds or EmergencyThresholds.default()
    kin = load_kinematics(robot.model, dtype=torch.float64)
    q_min, q_max = kin.q_min.numpy(), kin.q_max.numpy()
    accel = kin.model.motion.acceleration if acceleration is None else float(acceleration)
    self_filtered = _check_policy(policy)
    if safety_filter == "default":
        filt = None if self_filtered else SafetyFilter.default(robot.model, dt=dt)
    else:
        filt = safety_filter
    if filt is not None:
        filt.reset()
    if hasattr(policy, "reset"):
        policy.reset()
    if hasattr(policy, "set_acceleration"):
        policy.set_acceleration(accel)
    judge = _CycleJudge(kin, th)
    goal_t = torch.as_tensor(goal, dtype=torch.float32).reshape(1, 3)
    result = EpisodeResult(Outcome.ABORTED, None, goal.tolist(), float(dt), float(robot.period), 0.0)
    started_monitor = monitor is not None and not monitor.running
    first_event = 0
    if monitor is not None:
        monitor.target, monitor.status = goal, "running"
        first_event = len(monitor.events_log)
        if started_monitor:
            monitor.start()
    t0 = time.monotonic()
    command = np.zeros(6)
    q_servo: np.ndarray | None = None
    next_step: float | None = None

    def end(outcome: Outcome, reason: str | None, halt: bool = False, protective: bool = False) -> None:
        result.outcome, result.reason, result.ended_at = outcome, reason, time.monotonic()
        if halt:
            robot.halt(reason or outcome.value, protective=protective)

    interrupted = False
    try:
        if robot.halted is not None:
            end(Outcome.EMERGENCY_STOP, f"robot halted before the episode: {robot.halted} (robot.release())")
            return result
        if start is not None and not robot.move_j(
            np.asarray(start, dtype=np.float64), move_speed, move_acceleration
        ):
            s = robot.state()
            why = robot.halted or s.link_error or ("protective stop" if s.protective_stop else "timeout")
            kind = Outcome.ABORTED if robot.halted is None else Outcome.EMERGENCY_STOP
            end(kind, f"could not move to the start configuration: {why}")
            return result
        t0 = time.monotonic()
        with torch.no_grad():
            while True:
                cycle = robot.init_period()
                s = robot.state()
                if s.link_error is not None:
                    end(Outcome.ABORTED, s.link_error, halt=True)
                    break
                if robot.halted is not None:
                    end(Outcome.EMERGENCY_STOP, robot.halted)
                    break
                bad = validate_state(s, q_min, q_max)
                if bad is not None:
                    end(Outcome.EMERGENCY_STOP, bad, halt=True, protective=True)
                    break
                if s.protective_stop:
                    end(Outcome.EMERGENCY_STOP, PROTECTIVE_STOP_REASON, halt=True)
                    break
                if not s.program_running:
                    end(Outcome.ABORTED, "the controller program that takes commands stopped", halt=True)
                    break
                executed_stop = judge.see(s.q, s.qd)
                if executed_stop is not None:
                    end(Outcome.EMERGENCY_STOP, executed_stop, halt=True)
                if (
                    executed_stop is not None
                    or next_step is None
                    or s.timestamp >= next_step - 0.5 * robot.period
                ):
                    next_step = (s.timestamp if next_step is None else next_step) + dt
                    distance = float(np.linalg.norm(s.tcp_pose[:3] - goal))
                    m = kin.metrics(torch.from_numpy(s.q))
                    mu, kappa, smin = (float(x) for x in m)
                    r = emergency_response(m.manipulability, m.condition_number, torch.from_numpy(s.qd), th)
                    reached = distance <= tolerance and executed_stop is None
                    late = time.monotonic() - t0 > timeout_s
                    held = command  # in effect until this step's command acts (the latency)
                    raw, command, stop = np.zeros(6), np.zeros(6), None
                    cycle_mu, cycle_gap = judge.take()
                    if not reached and not late and executed_stop is None:
                        raw, command, stop = _decide(
                            policy, self_filtered, filt, s.q, s.qd, goal_t, held, accel
                        )
                        if stop is not None:
                            end(Outcome.EMERGENCY_STOP, stop, halt=True)
                    result.steps.append(
                        StepRecord(
                            t=time.monotonic() - t0,
                            controller_time=s.timestamp,
                            q=s.q.tolist(),
                            qd=s.qd.tolist(),
                            tcp=s.tcp_pose.tolist(),
                            distance=distance,
                            policy_command=raw.tolist(),
                            command=command.tolist(),
                            speed_scale=float(getattr(robot, "speed_scale", 1.0)),
                            mu=mu,
                            kappa=kappa,
                            sigma_min=smin,
                            response=Response(int(r.response)).name,
                            cycle_mu_min=cycle_mu,
                            cycle_limit_gap=cycle_gap,
                        )
                    )
                    if result.reason is not None:
                        break
                    if reached:
                        end(Outcome.REACHED, None)
                        break
                    if late:
                        end(
                            Outcome.TIMEOUT,
                            f"target not reached within {timeout_s} s (distance {distance:.3f} m)",
                        )
                        break
                if mode == "speed":
                    robot.speed_j(command, accel, robot.period)
                else:
                    scale = float(getattr(robot, "speed_scale", 1.0))  # the monitor's, as speed_j applies it
                    q_servo = (s.q if q_servo is None else q_servo) + command * scale * robot.period
                    robot.servo_j(q_servo, robot.period, servo_lookahead, servo_gain)
                robot.wait_period(cycle)
    except KeyboardInterrupt:
        interrupted = True
        end(Outcome.ABORTED, "interrupted by the operator (Ctrl-C)")
    except RobotConnectionError as err:
        end(Outcome.ABORTED, str(err))
    finally:
        robot.stop()
        result.duration_s = time.monotonic() - t0
        try:
            s = robot.state()
            if s.link_error is None and np.all(np.isfinite(s.tcp_pose)):
                result.final_tcp = s.tcp_pose.tolist()
                result.final_distance = float(np.linalg.norm(s.tcp_pose[:3] - goal))
                if validate_state(s, q_min, q_max) is None:
                    result.final_q, result.final_qd = s.q.tolist(), s.qd.tolist()
        except Exception:  # a dead link may fail to read; the outcome already says so
            pass
        if result.final_tcp is None and result.steps:
            result.final_tcp, result.final_distance = result.steps[-1].tcp, result.steps[-1].distance
        if monitor is not None:
            monitor.status = f"{result.outcome.value}" + (f": {result.reason}" if result.reason else "")
            if started_monitor:
                monitor.stop()
            result.monitor_events = monitor.events_since(first_event)
    if interrupted:
        raise EpisodeInterrupted(result)
    return result
