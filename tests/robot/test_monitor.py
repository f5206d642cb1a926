"""Algorithm 4's monitor on an in-process robot: each Algorithm 5 response becomes its action."""

from __future__ import annotations

import io
import json
import math
import time

import numpy as np
import pytest
import torch
from fakes import FakeRobot

from ur10rl.kinematics import load_kinematics
from ur10rl.robot import LiveView, SafetyMonitor
from ur10rl.safety import EmergencyThresholds, Response, emergency_response, load_safety_config

KIN = load_kinematics("ur10", dtype=torch.float64)
READY = np.array(KIN.model.poses["ready"])
THRESHOLDS = EmergencyThresholds.from_config(load_safety_config().emergency)


def _wrist(q5: float) -> np.ndarray:
    q = READY.copy()
    q[4] = q5
    return q


def _q_with(response: Response) -> np.ndarray:
    """A configuration (wrist 2 between ready and singular) where Algorithm 5 answers ``response`` at rest."""
    q = np.stack([_wrist(q5) for q5 in np.linspace(-math.pi / 2, 0.0, 2001)])
    m = KIN.metrics(torch.from_numpy(q))
    r = emergency_response(m.manipulability, m.condition_number, torch.zeros(len(q), 6), THRESHOLDS)
    hits = np.flatnonzero(r.response.numpy() == response)
    assert len(hits), f"no wrist angle gives {response.name}"
    return q[hits[len(hits) // 2]]


@pytest.mark.parametrize(
    ("response", "scale", "rate"),
    [(Response.NORMAL, 1.0, 10.0), (Response.WARNING, 0.5, 20.0), (Response.CRITICAL_WARNING, 0.1, 20.0)],
)
def test_scales_the_robot_and_sets_the_rate(response, scale, rate):
    robot, out, notes = FakeRobot(q0=_q_with(response)), io.StringIO(), []
    event = SafetyMonitor(robot, events=out, notify=notes.append).check()
    assert event["response"] == response.name
    assert (event["scale"], event["rate_hz"], robot.speed_scale) == (scale, rate, scale)
    assert robot.halted is None
    row = json.loads(out.getvalue().splitlines()[-1])
    assert {"time", "q", "mu", "kappa", "sigma_min", "response", "action"} <= set(row)
    assert [n["notify"] for n in notes] == (
        ["critical_warning"] if response == Response.CRITICAL_WARNING else []
    )


def test_emergency_stop_halts_and_notifies_once():
    robot, notes = FakeRobot(q0=_wrist(0.0)), []
    monitor = SafetyMonitor(robot, notify=notes.append)
    event = monitor.check()
    monitor.check()
    assert (event["response"], event["action"]) == ("EMERGENCY_STOP", "stopj")
    assert "EMERGENCY_STOP" in robot.halted
    assert [n["notify"] for n in notes] == ["emergency_stop"]
    assert [kind for kind, _ in robot.sent] == ["stop"]  # one stop per latch
    assert not robot.speed_j(np.full(6, 0.1), 1.0)


def test_fast_motion_in_the_critical_band_is_an_emergency_stop():
    robot = FakeRobot(q0=_q_with(Response.CRITICAL_WARNING))
    robot.qd = np.array([0.0, 0.0, 0.0, 0.0, 0.6, 0.0])  # above qd_stop = 0.5 rad/s
    event = SafetyMonitor(robot).check()
    assert event["response"] == "EMERGENCY_STOP"
    assert "velocity_warning" in event["action"]
    assert robot.halted is not None


@pytest.mark.parametrize("bad", [float("nan"), -7.0])
def test_untrusted_joint_data_is_a_protective_stop(bad):
    robot, notes = FakeRobot(), []
    robot.corrupt = READY.copy()
    robot.corrupt[0] = bad
    event = SafetyMonitor(robot, notify=notes.append).check()
    assert event["action"] == "protective_stop"
    assert robot.protective and robot.halted is not None
    assert notes[0]["notify"] == "protective_stop"


def test_lost_link_halts_and_notifies_once():
    robot, notes = FakeRobot(), []
    robot.link_error = "stale RTDE data"
    monitor = SafetyMonitor(robot, notify=notes.append)
    monitor.check()
    event = monitor.check()
    assert (event["response"], event["reason"]) == ("LINK_LOST", "stale RTDE data")
    assert robot.halted == "stale RTDE data"
    assert [n["notify"] for n in notes] == ["link_lost"]


def test_runs_in_its_own_thread_and_draws_the_live_view():
    from rich.console import Console

    robot = FakeRobot()
    screen = io.StringIO()
    monitor = SafetyMonitor(robot, console=LiveView("ur10 test", console=Console(file=screen, width=100)))
    monitor.target = np.array([0.5, 0.2, 0.4])
    with monitor:
        deadline = time.monotonic() + 10.0
        while len(monitor.events_log) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(monitor.events_log) >= 2
    assert monitor.events_log[-1]["distance"] is not None
    text = screen.getvalue()
    assert "ur10 test" in text and "NORMAL" in text and "distance" in text
