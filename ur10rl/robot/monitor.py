"""The real-time safety monitor: the paper's Algorithm 4 in a thread of its own, acting through Algorithm 5.

    with SafetyMonitor(robot, events="monitor.jsonl", notify=page_operator) as monitor:
        monitor.target = target                      # for the live view's distance
        run_episode(robot, policy, target, dt, monitor=monitor)

Each cycle (10 Hz; 20 Hz while Algorithm 5 says WARNING or worse, ``conf/safety/default.yaml``): read
the state, FK and the metrics (mu, kappa, sigma_min), Algorithm 5 on the measured configuration and
velocity, then act on the robot itself, whatever the policy loop is doing:

* NORMAL / WARNING / CRITICAL_WARNING: the robot's speed scale 1 / 0.5 / 0.1 on every command;
* EMERGENCY_STOP: ``robot.halt`` (stopJ and a latch that drops further commands);
* joint data that is NaN, infinite or outside the joint limits: ``robot.halt(protective=True)``;
* a lost or stale link: ``robot.halt`` (best effort; the episode aborts).

Algorithm 4 runs Algorithm 5 only below the critical thresholds; running it every cycle is the same
decision plus Algorithm 5's own warning band (which sets the 20 Hz). Its velocity warning (max |qd|
above ``velocity_warning``, by default Algorithm 5's ``qd_stop``) is logged as an action.

Every cycle writes one JSON line (time, q, qd, tcp, fk_tcp, mu, kappa, sigma_min, response, action). The
operator hook (``notify``, a callable taking the event dict; plus a log warning) fires on an emergency
stop, a protective stop, a lost link and on entering CRITICAL_WARNING.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.robot.base import Robot, RobotState
from ur10rl.safety import EmergencyThresholds, Response, emergency_response

__all__ = ["MonitorReading", "SafetyMonitor", "validate_state"]

log = logging.getLogger("ur10rl.robot.monitor")
NOTIFY = {"emergency_stop", "protective_stop", "link_lost", "critical_warning"}


def validate_state(state: RobotState, q_min: np.ndarray, q_max: np.ndarray) -> str | None:
    """Why a joint reading cannot be trusted (NaN, infinite, outside the limits), or None."""
    for name, v in (("q", state.q), ("qd", state.qd)):
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            return f"non-finite joint data from the robot: {name}={np.asarray(v).tolist()}"
    outside = (state.q < q_min) | (state.q > q_max)
    if np.any(outside):
        j = int(np.argmax(outside))
        bounds = f"[{q_min[j]:.4f}, {q_max[j]:.4f}]"
        return f"joint {j + 1} reading {state.q[j]:.4f} rad is outside its limits {bounds}"
    return None


class MonitorReading(dict):
    """One cycle's event: time, q, qd, tcp, distance, mu, kappa, sigma_min, response, scale, rate_hz,
    action (and reason, notify when set)."""


class SafetyMonitor:
    """Algorithm 4 on a robot, in a daemon thread.

    Args:
        robot: the backend to read and act on.
        thresholds: Algorithm 5's numbers; None loads ``conf/safety/default.yaml``.
        events: JSON-lines file (path or open text stream) for every cycle; None keeps them in memory only.
        notify: operator hook, called with the event dict on an emergency stop, protective stop, lost link
            or a new critical warning (from the monitor thread; keep it short).
        velocity_warning: Algorithm 4's v_threshold in rad/s; None uses Algorithm 5's ``qd_stop``.
        console: a live view (``console.LiveView``), or None for none.
        keep: how many recent events ``events_log`` keeps in memory.

    ``context`` (a dict, settable at any time) is added to every event, e.g. the method and episode of
    an evaluation sharing one events file.
    """

    def __init__(
        self,
        robot: Robot,
        thresholds: EmergencyThresholds | None = None,
        events: str | Path | IO[str] | None = None,
        notify: Callable[[dict[str, Any]], None] | None = None,
        velocity_warning: float | None = None,
        console: Any | None = None,
        keep: int = 10000,
    ) -> None:
        self.robot = robot
        self.thresholds = thresholds or EmergencyThresholds.default()
        self.velocity_warning = (
            self.thresholds.qd_stop if velocity_warning is None else float(velocity_warning)
        )
        self.kin = load_kinematics(robot.model, dtype=torch.float64)
        self._q_min, self._q_max = self.kin.q_min.numpy(), self.kin.q_max.numpy()
        self._events_arg = events
        self._stream: IO[str] | None = None
        self._own_stream = False
        self.notify = notify
        self.console = console
        self.keep = keep
        self.events_log: list[dict[str, Any]] = []
        self.context: dict[str, Any] = {}
        self.target: np.ndarray | None = None
        self.status = "monitoring"
        self.last: MonitorReading | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._previous = Response.NORMAL
        self._link_reported = False
        self._protective_reported = False
        self.error: BaseException | None = None

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> SafetyMonitor:
        if self._thread is not None:
            return self
        self._open_events()
        if self.console is not None:
            self.console.start()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="ur10rl-safety-monitor", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self.console is not None:
            self.console.update(self.last or {}, status=self.status, target=self.target)
            self.console.stop()
        if self._own_stream and self._stream is not None:
            self._stream.close()
        self._stream = None

    def _open_events(self) -> None:
        if self._stream is not None or self._events_arg is None:
            return
        if isinstance(self._events_arg, (str, Path)):
            self._stream = open(self._events_arg, "a", buffering=1)
            self._own_stream = True
        else:
            self._stream = self._events_arg

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def __enter__(self) -> SafetyMonitor:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def events_since(self, index: int) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.events_log[index:])

    # -- the loop -----------------------------------------------------------------------------------
    def _run(self) -> None:
        rate = self.thresholds.rate_normal_hz
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                reading = self.check()
                rate = reading["rate_hz"]
            except Exception as err:  # the monitor must outlive a bad cycle; the robot is halted
                self.error = err
                log.exception("safety monitor cycle failed; halting the robot")
                self.robot.halt(f"safety monitor failed: {err}")
                rate = self.thresholds.rate_warning_hz
            self._stop.wait(max(0.0, 1.0 / rate - (time.monotonic() - started)))

    def check(self) -> MonitorReading:
        """One Algorithm 4 cycle: read, assess, act, log. Returns the event."""
        th = self.thresholds
        s = self.robot.state()
        event = MonitorReading(
            time=time.monotonic(),
            controller_time=s.timestamp,
            q=s.q.tolist(),
            qd=s.qd.tolist(),
            tcp=s.tcp_pose.tolist(),
            distance=None,
            mu=None,
            kappa=None,
            sigma_min=None,
            response=None,
            scale=None,
            rate_hz=th.rate_warning_hz,
            action="none",
        )
        bad = validate_state(s, self._q_min, self._q_max)
        if s.link_error is not None:
            event.update(response="LINK_LOST", action="halt", reason=s.link_error)
            self.robot.halt(s.link_error)
            kind = "link_lost" if not self._link_reported else None
            self._link_reported = True
        elif bad is not None:
            event.update(
                response=Response.EMERGENCY_STOP.name, scale=0.0, action="protective_stop", reason=bad
            )
            self.robot.halt(f"monitor: {bad}", protective=True)
            kind = None if self._protective_reported else "protective_stop"
            self._protective_reported = True
        else:
            kind = self._assess(s, event)
        if s.protective_stop:
            event["protective_stop"] = True
            if not self._protective_reported:
                self._protective_reported = True
                kind = kind or "protective_stop"
        if self.target is not None and np.all(np.isfinite(s.tcp_pose[:3])):
            event["distance"] = float(np.linalg.norm(s.tcp_pose[:3] - self.target))
        self._log(event, kind)
        return event

    def _assess(self, s: RobotState, event: MonitorReading) -> str | None:
        th = self.thresholds
        k = self.kin.evaluate(torch.from_numpy(s.q))
        mu, kappa, smin = (
            float(x) for x in (k.metrics.manipulability, k.metrics.condition_number, k.metrics.sigma_min)
        )
        r = emergency_response(
            k.metrics.manipulability, k.metrics.condition_number, torch.from_numpy(s.qd), th
        )
        response = Response(int(r.response))
        scale, rate = float(r.scale), float(r.rate_hz)
        event.update(mu=mu, kappa=kappa, sigma_min=smin, response=response.name, scale=scale, rate_hz=rate)
        # Algorithm 4's FK: the model's tool0 next to the robot's own TCP reading (a mismatch shows here)
        event["fk_tcp"] = k.pose[:3, 3].tolist()
        kind = None
        if response == Response.EMERGENCY_STOP:
            self.robot.halt(
                f"monitor: Algorithm 5 EMERGENCY_STOP at mu={mu:.4g}, kappa={kappa:.4g}, "
                f"max|qd|={float(np.max(np.abs(s.qd))):.3f} rad/s"
            )
            event["action"] = "stopj"
            kind = "emergency_stop" if self._previous != Response.EMERGENCY_STOP else None
        else:
            if scale != getattr(self.robot, "speed_scale", None):
                event["action"] = f"scale {scale:g}"
            self.robot.set_speed_scale(scale)
            if response == Response.CRITICAL_WARNING and self._previous < Response.CRITICAL_WARNING:
                kind = "critical_warning"
        if np.max(np.abs(s.qd)) > self.velocity_warning:
            event["action"] = (
                "" if event["action"] == "none" else event["action"] + "; "
            ) + "velocity_warning"
        event["rate_hz"] = rate
        self._previous = response
        return kind

    def _log(self, event: MonitorReading, kind: str | None) -> None:
        if kind is not None:
            event["notify"] = kind
        for key, value in self.context.items():
            event.setdefault(key, value)
        self.last = event
        with self._lock:
            self.events_log.append(event)
            if len(self.events_log) > self.keep:
                del self.events_log[: len(self.events_log) - self.keep]
        if self._stream is None and self._events_arg is not None:
            self._open_events()
        if self._stream is not None:
            self._stream.write(json.dumps(event) + "\n")
        if kind is not None:
            log.warning("safety monitor: %s (%s)", kind, event.get("reason") or event["response"])
            if self.notify is not None:
                try:
                    self.notify(dict(event))
                except Exception:
                    log.exception("operator notification hook failed")
        if self.console is not None:
            self.console.update(event, status=self.status, target=self.target)
