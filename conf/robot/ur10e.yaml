# Universal Robots UR10e (e-Series). Units: m, rad, s, kg, N·m. Frames as in ur10.yaml.
#
# Sources:
#   DH: Universal Robots' published DH parameters for the UR10e.
#   Limits: UR10e user manual (same position and velocity limits as the UR10; elbow cut to +-pi as in
#       ur_description). qdd_max: see ur10.yaml.
#   Masses: ROS2 ur_description config/ur10e/physical_parameters.yaml. Centres of mass: the UR10's
#       (ur10.yaml); that file gives the UR10e's in older mesh frames only.
name: ur10e
controller: e-series
urdf: assets/urdf/ur10e.urdf
dh:
  d: [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655]
  a: [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0]
  alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
limits:
  q_min: [-6.283185307179586, -6.283185307179586, -3.141592653589793, -6.283185307179586, -6.283185307179586, -6.283185307179586]
  q_max: [6.283185307179586, 6.283185307179586, 3.141592653589793, 6.283185307179586, 6.283185307179586, 6.283185307179586]
  qd_max: [2.0943951023931953, 2.0943951023931953, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
  qdd_max: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
  effort: [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]
# How the controller follows a speedJ command (REFERENCE §4, §6): every cycle the joint velocities move
# toward the command on a straight line in velocity space, the joint with the farthest to go at
# `acceleration` (speedJ's a), the others in proportion, none faster than qdd_max; a new command acts
# `latency_cycles` cycles after it was sent. Every simulator, the safety filter (which assumes it),
# the exported policy (policy.json) and the robot backends (the a they send) read it here.
motion:
  control_hz: 500.0         # e-Series controller cycle (UR: 125 Hz CB3, 500 Hz e-Series)
  acceleration: 4.0         # rad/s^2 (ours: 1/10 of qdd_max; ur_rtde's default 0.5, MATLAB's UR examples 1.2)
  latency_cycles: 2         # at most this many cycles until a command acts (0-2 seen): the filter allows for
                            # all of them, simulators draw from 0..this
inertial:
  base: {mass: 4.0, com: [0.0, 0.0, 0.0]}
  shoulder: {mass: 7.369, com: [0.021, -0.027, 0.0]}
  upper_arm: {mass: 13.051, com: [-0.232, 0.0, 0.158]}
  forearm: {mass: 3.989, com: [-0.3323, 0.0, 0.068]}
  wrist_1: {mass: 2.1, com: [0.0, -0.018, 0.007]}
  wrist_2: {mass: 1.98, com: [0.0, 0.018, -0.007]}
  wrist_3: {mass: 0.615, com: [0.0, 0.0, -0.026]}
geometry:
  base_radius: 0.075
  shoulder_radius: 0.075
  upper_arm_radius: 0.06
  forearm_radius: 0.045
  wrist_radius: 0.045
  upper_arm_offset: 0.176   # ur_description: shoulder_offset 0.1762
  forearm_offset: 0.049
  base_gap: 0.01            # base column top to shoulder housing bottom: the pan joint turns between them
  flange_thickness: 0.02    # the wrist-3 flange disc behind tool0; wrist 2's housing ends at its back
poses:
  ready: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
  home: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]
