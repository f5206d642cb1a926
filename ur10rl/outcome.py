"""``Outcome``: how an episode ended, one type for every runner (the simulators, a robot, ``ur10rl-eval``).

Its JSON form is ``outcome.label`` (the lower-case name: ``"success"``, ``"protective_stop"``, ...).
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["Outcome"]


class Outcome(IntEnum):
    """How an episode ended (the first that applies)."""

    SUCCESS = 0  # the TCP within the task's tolerance of the target
    EMERGENCY_STOP = 1  # Algorithm 5 (on a measured or executed state), the safety monitor, bad data
    PROTECTIVE_STOP = 2  # a joint past its limit (the simulators) or the controller's protective stop
    COLLISION = 3  # self-collision or the mounting surface
    TIMEOUT = 4
    NO_PLAN = 5  # the classical planner found no IK goal
    ABORTED = 6  # a robot backend lost the controller (link lost or stale, control program gone, Ctrl-C)
    LIMIT_PINNED = 7  # timed out with a joint held at its position limit (``metrics.PIN_BAND_RAD``)
    UNREACHABLE = (
        8  # refused before any motion: no admissible configuration of the start's cell reaches the target
    )

    @property
    def label(self) -> str:
        return self.name.lower()
