"""Robot backends, the real-time safety monitor (Algorithm 4) and the episode runner.

    from ur10rl.robot import make_robot, SafetyMonitor, run_episode
    robot = make_robot("ursim", host="127.0.0.1", model="ur10")   # or "pybullet"
    with robot, SafetyMonitor(robot, events="monitor.jsonl") as monitor:
        result = run_episode(robot, policy, target, dt=0.05, monitor=monitor)

Backends implement ``base.Robot``: ``rtde_backend.RTDERobot`` (ur_rtde: URSim, a real arm or
``ur10rl-ursim``) and ``pybullet_backend.PyBulletRobot`` (real-time simulation). Names load lazily:
``import ur10rl.robot`` pulls in neither ur_rtde, PyBullet nor rich.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "GuardedRobot": "base",
    "ModelMismatchError": "base",
    "MoveResult": "base",
    "Robot": "base",
    "RobotConnectionError": "base",
    "RobotError": "base",
    "RobotState": "base",
    "BackendConfig": "config",
    "MonitorConfig": "config",
    "load_backend_config": "config",
    "load_monitor_config": "config",
    "make_monitor": "config",
    "make_robot": "config",
    "LiveView": "console",
    "load_paper_demo": "demo",
    "paper_demo": "demo",
    "EpisodeInterrupted": "episode",
    "EpisodeResult": "episode",
    "EpisodeSettings": "episode",
    "Outcome": "episode",
    "StepRecord": "episode",
    "move_to_start": "episode",
    "run_episode": "episode",
    "warm_up": "episode",
    "SafetyMonitor": "monitor",
    "validate_state": "monitor",
    "PyBulletRobot": "pybullet_backend",
    "RTDERobot": "rtde_backend",
    "check_controller": "rtde_backend",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'ur10rl.robot' has no attribute {name!r}")
    return getattr(importlib.import_module(f"ur10rl.robot.{_EXPORTS[name]}"), name)
