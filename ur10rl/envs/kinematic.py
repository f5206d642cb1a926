"""Batched, differentiable kinematic reach env: arms that follow speedJ the way a UR controller does.

Each policy period runs ``timing.cycles`` controller cycles of ``ur10rl.motion.speedj_cycle``: the
joint velocities ramp toward the command at each arm's acceleration bound (speedJ's a, the others in
proportion, each within qdd_max), after each arm's latency in which the previous command still acts;
positions integrate by the trapezoid. Self-collision and the mounting surface come from the capsule
model (``ur10rl.kinematics.collision``) at the end of the period, as PyBullet checks contacts after
its substeps. A step is a few tensor ops, so N = 16384 arms step together on CPU or CUDA, and it is
differentiable: a gradient flows from the reward to the action through the filter, the ramp (its
saturation is piecewise linear, like a clamp) and the kinematics.
"""

from __future__ import annotations

from torch import Tensor

from ur10rl.envs.base import ReachEnv, SimStep
from ur10rl.kinematics.collision import CONTACT_M
from ur10rl.motion import speedj_period

__all__ = ["KinematicReachEnv"]


class KinematicReachEnv(ReachEnv):
    """The reach task on the kinematic model with the speedJ ramp and the capsule collision model."""

    def _sim_reset(self, idx: Tensor, q: Tensor) -> None:
        """Nothing to do: the env's own ``q`` is the simulator state."""

    def _sim_step(self, qd_cmd: Tensor) -> SimStep:
        q, qd = speedj_period(
            self.q, self.qd, qd_cmd, self.qd_cmd, self.joint_accel_bound(), self.latency,
            self.timing.cycle_s, self.timing.cycles,
        )  # fmt: skip
        separation = self.capsules.separations(q[:, -1])
        return SimStep(q, qd, separation.amin(-1) < CONTACT_M, separation)
