"""``CommandFollowing``: the numbers of ``motion:`` in ``conf/robot/<name>.yaml`` (REFERENCE §6).

A UR controller runs a cycle every 1 / ``control_hz`` s (8 ms on CB3, 2 ms on e-Series). Under
speedJ(qd, a) it moves the joint velocities toward qd every cycle along a straight line in velocity
space: the joint with the farthest to go changes at ``a`` rad/s^2, the others in proportion (they
arrive together), none faster than its ``qdd_max``. A new command replaces the old one mid-ramp,
``latency_cycles`` cycles after it was sent. Braking is speedJ(0, a) (speedStop / stopJ at a): a
straight line in joint space that ends at rest after max_j |qd_j| / a s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["CommandFollowing", "PeriodTiming"]


@dataclass(frozen=True)
class PeriodTiming:
    """How one policy period of ``dt`` s splits into controller cycles: ``cycles`` of ``cycle_s`` s."""

    cycles: int
    cycle_s: float

    @property
    def period_s(self) -> float:
        return self.cycles * self.cycle_s


@dataclass(frozen=True)
class CommandFollowing:
    """How the arm follows a speedJ command (units: Hz, rad/s^2, controller cycles).

    Attributes:
        control_hz: the controller's cycle rate.
        acceleration: speedJ's a, the leading joint's acceleration; what the robot backends send and
            what the safety filter assumes when nobody tells it otherwise.
        latency_cycles: cycles between sending a command and the controller acting on it.
    """

    control_hz: float
    acceleration: float
    latency_cycles: int

    @classmethod
    def from_dict(cls, raw: dict[str, Any], where: str = "motion") -> CommandFollowing:
        for key in ("control_hz", "acceleration", "latency_cycles"):
            if key not in raw:
                raise ValueError(f"{where}: missing '{key}'")
        out = cls(float(raw["control_hz"]), float(raw["acceleration"]), int(raw["latency_cycles"]))
        if not (math.isfinite(out.control_hz) and out.control_hz > 0):
            raise ValueError(f"{where}.control_hz must be > 0 Hz, got {raw['control_hz']!r}")
        if not (math.isfinite(out.acceleration) and out.acceleration > 0):
            raise ValueError(f"{where}.acceleration must be > 0 rad/s^2, got {raw['acceleration']!r}")
        if not 0 <= out.latency_cycles <= 10:
            raise ValueError(f"{where}.latency_cycles must be in [0, 10], got {raw['latency_cycles']!r}")
        return out

    @property
    def cycle_s(self) -> float:
        return 1.0 / self.control_hz

    def simulated(self, dt: float) -> PeriodTiming:
        """A simulator's split of a policy period dt: the nearest whole number of cycles, stretched to
        fill dt exactly (0.05 s on CB3: 6 cycles of 8.33 ms instead of 6.25 of 8 ms)."""
        cycles = max(1, round(dt * self.control_hz))
        return PeriodTiming(cycles, dt / cycles)

    def deployed(self, dt: float) -> PeriodTiming:
        """A real controller's: whole cycles of 1 / control_hz, as many as a period can take (a robot
        loop that steps the policy every dt of controller time holds a command 6 or 7 CB3 cycles)."""
        return PeriodTiming(max(1, math.ceil(dt * self.control_hz - 1e-9)), self.cycle_s)
