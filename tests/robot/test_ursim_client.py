"""The real ur_rtde 1.6.5 client against the stand-in: connection, commands, the control script, reupload."""

from __future__ import annotations

import importlib.metadata
import time

import numpy as np
import pytest
import torch

from ur10rl.kinematics import load_kinematics
from ur10rl.robot.pose import pose_from_matrix
from ur10rl.standin import URRTDE_VERSION
from ur10rl.standin.script import Command, ScriptMismatchError, parse_control_script

rtde_receive = pytest.importorskip("rtde_receive")
rtde_control = pytest.importorskip("rtde_control")


def _wait(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


@pytest.mark.parametrize(("model", "controller", "count"), [("ur10", "cb3", 57), ("ur10e", "e-series", 58)])
def test_receive_and_control_connect_and_the_control_script_canary(ursim, model, controller, count):
    server = ursim("--model", model, "--controller", controller, "--powered")
    receive = rtde_receive.RTDEReceiveInterface(server.host)  # every default variable of this version
    control = rtde_control.RTDEControlInterface(server.host)
    try:
        assert receive.isConnected()
        assert control.isConnected()
        assert control.isProgramRunning()
        outputs = server.events("rtde_outputs")
        assert outputs[0]["count"] == count
        assert outputs[0]["not_found"] == []
        rate = 500.0 if controller == "e-series" else 125.0
        assert outputs[0]["frequency"] == rate
        q = np.array(receive.getActualQ())
        fk = pose_from_matrix(load_kinematics(model, dtype=torch.float64).forward(torch.tensor(q)).numpy())
        np.testing.assert_allclose(receive.getActualTCPPose(), fk, atol=1e-9)
        t0 = receive.getTimestamp()
        assert _wait(lambda: receive.getTimestamp() > t0 + 0.1)
    finally:
        control.stopScript()
        control.disconnect()
        receive.disconnect()
    [uploaded] = sorted(server.programs.glob("*.script"))
    _canary(uploaded.read_text())


def test_speedj_moves_joints_as_commanded_and_stops(ursim):
    server = ursim("--powered")
    receive = rtde_receive.RTDEReceiveInterface(server.host)
    control = rtde_control.RTDEControlInterface(server.host)
    try:
        q0 = np.array(receive.getActualQ())
        qd = np.array([0.3, -0.2, 0.0, 0.0, 0.25, 0.0])
        start = receive.getTimestamp()
        assert control.speedJ(qd.tolist(), 2.0, 0.008)
        assert _wait(lambda: receive.getTimestamp() > start + 0.6)
        np.testing.assert_allclose(receive.getActualQd(), qd, atol=1e-9)  # at speed after the 0.15 s ramp
        assert control.speedStop(2.0)
        elapsed = receive.getTimestamp() - start
        moved = np.array(receive.getActualQ()) - q0
        assert np.all(np.sign(moved[qd != 0]) == np.sign(qd[qd != 0]))
        assert np.all(np.abs(moved) <= np.abs(qd) * elapsed + 1e-9)  # never faster than commanded
        np.testing.assert_allclose(receive.getActualQd(), 0.0, atol=1e-12)
        control.stopJ(2.0)
        held = np.array(receive.getActualQ())
        time.sleep(0.2)
        np.testing.assert_allclose(receive.getActualQ(), held, atol=1e-12)  # stopped stays stopped
        target = (held + np.array([0.1, 0.0, -0.1, 0.0, 0.0, 0.2])).tolist()
        for _ in range(150):  # servoJ at 125 Hz for 1.2 s
            t = control.initPeriod()
            control.servoJ(target, 0.5, 0.5, 0.008, 0.1, 300)
            control.waitPeriod(t)
        control.servoStop(2.0)
        np.testing.assert_allclose(receive.getActualQ(), target, atol=2e-3)
        assert control.moveJ(q0.tolist(), 1.0, 2.0)
        np.testing.assert_allclose(receive.getActualQ(), q0, atol=1e-9)
        assert server.events("program_error") == []
    finally:
        control.stopScript()
        control.disconnect()
        receive.disconnect()


def test_ur_rtde_is_the_release_the_stand_in_follows():
    installed = importlib.metadata.version("ur_rtde")
    assert installed == URRTDE_VERSION, (
        f"ur_rtde {installed} is installed; the stand-in follows {URRTDE_VERSION}: re-read its control "
        "script and rtde_control_interface.cpp, update ur10rl/standin, then URRTDE_VERSION"
    )


def _canary(text: str) -> None:
    """The control script ur_rtde uploaded has the handshake the stand-in emulates (an upgrade fails here)."""
    script = parse_control_script(text)  # raises, listing what is missing
    assert (script.reg_offset_int, script.reg_offset_float) == (0, 0)
    assert {Command.SPEEDJ, Command.SERVOJ} <= script.realtime
    assert not {Command.MOVEJ, Command.STOPJ, Command.SPEED_STOP, Command.STOP_SCRIPT} & script.realtime
    # the check does bite: a script whose done signal or speedj arguments moved is refused
    changes = [
        ("write_output_integer_reg(0, 2)", "write_output_integer_reg(0, 3)"),
        ("speed_acceleration = read_input_float_reg(6)", "speed_acceleration = read_input_float_reg(9)"),
    ]
    for old, new in changes:
        assert old in text
        with pytest.raises(ScriptMismatchError):
            parse_control_script(text.replace(old, new))


def test_second_client_stops_and_reuploads_the_script(ursim):
    server = ursim("--powered")
    receive = rtde_receive.RTDEReceiveInterface(server.host)
    first = rtde_control.RTDEControlInterface(server.host)
    first.disconnect()  # ur_rtde leaves its control script running on the controller
    assert receive.getRuntimeState() == 2  # PLAYING
    second = rtde_control.RTDEControlInterface(server.host)
    try:
        assert second.isProgramRunning()
        assert len(server.events("stop_script_command")) == 1
        assert [e["reply"] for e in server.events("dashboard") if e["command"] == "stop"] == ["Stopped"]
        assert len(server.events("program_started")) == 2
        # a third client while the second holds the input registers: ur_rtde refuses, as on a controller
        with pytest.raises(RuntimeError, match="in use"):
            rtde_control.RTDEControlInterface(server.host)
        q0 = receive.getActualQ()[0]
        second.speedJ([0.2, 0, 0, 0, 0, 0], 2.0, 0.008)
        assert _wait(lambda: receive.getActualQ()[0] > q0 + 0.02)
        second.speedStop(2.0)
    finally:
        second.stopScript()
        second.disconnect()
        receive.disconnect()
