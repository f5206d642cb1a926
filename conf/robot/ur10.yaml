# Universal Robots UR10 (CB3). Units: m, rad, s, kg, N·m. Frames: the controller Base frame (RTDE
# actual_TCP_pose, URScript "base") is the DH base frame; the URDF keeps ROS's base_link, rotated by pi
# about z from it (REP-103).
#
# Sources:
#   DH: Universal Robots' published DH parameters (also ros-industrial universal_robot ur_kin.cpp);
#       standard DH, A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta offsets 0.
#   Limits: UR10 CB3 user manual and ur_description joint_limits.yaml (elbow cut to +-pi there,
#       kept: it avoids self-collision of the folded arm). Acceleration limits are not published;
#       qdd_max is the UR controller's default joint acceleration ceiling used by our stand-ins.
#   Masses and centres of mass: ROS2 ur_description config/ur10/physical_parameters.yaml (link frames
#       of our URDF coincide with ur_description's).
name: ur10
controller: cb3            # cb3: 125 Hz RTDE, PolyScope 3.x; e-series: 500 Hz, PolyScope 5.x
urdf: assets/urdf/ur10.urdf
dh:
  d: [0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922]
  a: [0.0, -0.612, -0.5723, 0.0, 0.0, 0.0]
  alpha: [1.5707963267948966, 0.0, 0.0, 1.5707963267948966, -1.5707963267948966, 0.0]
joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
limits:
  q_min: [-6.283185307179586, -6.283185307179586, -3.141592653589793, -6.283185307179586, -6.283185307179586, -6.283185307179586]
  q_max: [6.283185307179586, 6.283185307179586, 3.141592653589793, 6.283185307179586, 6.283185307179586, 6.283185307179586]
  qd_max: [2.0943951023931953, 2.0943951023931953, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]  # 120, 120, 180, 180, 180, 180 deg/s
  qdd_max: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
  effort: [330.0, 330.0, 150.0, 56.0, 56.0, 56.0]
# How the controller follows a speedJ command (REFERENCE §4, §6): every cycle the joint velocities move
# toward the command on a straight line in velocity space, the joint with the farthest to go at
# `acceleration` (speedJ's a), the others in proportion, none faster than qdd_max; a new command acts
# `latency_cycles` cycles after it was sent. Every simulator, the safety filter (which assumes it),
# the exported policy (policy.json) and the robot backends (the a they send) read it here.
motion:
  control_hz: 125.0         # CB3 controller cycle (UR: 125 Hz CB3, 500 Hz e-Series)
  acceleration: 4.0         # rad/s^2 (ours: 1/10 of qdd_max; ur_rtde's default 0.5, MATLAB's UR examples 1.2)
  latency_cycles: 2         # at most this many cycles until a command acts (0-2 seen): the filter allows for
                            # all of them, simulators draw from 0..this
inertial:
  base: {mass: 4.0, com: [0.0, 0.0, 0.0]}
  shoulder: {mass: 7.1, com: [0.021, -0.027, 0.0]}
  upper_arm: {mass: 12.7, com: [-0.232, 0.0, 0.158]}
  forearm: {mass: 4.27, com: [-0.3323, 0.0, 0.068]}
  wrist_1: {mass: 2.0, com: [0.0, -0.018, 0.007]}
  wrist_2: {mass: 2.0, com: [0.0, 0.018, -0.007]}
  wrist_3: {mass: 0.365, com: [0.0, 0.0, -0.026]}
# Collision/visual geometry: capsules sized to the arm. ur10rl/kinematics/geometry.py derives their
# segment end points from the DH values above and these radii, offsets and gaps (m); the URDF, PyBullet
# and the torch collision model all read them from there.
geometry:
  base_radius: 0.075
  shoulder_radius: 0.075
  upper_arm_radius: 0.06
  forearm_radius: 0.045
  wrist_radius: 0.045
  upper_arm_offset: 0.176   # tube offset along the joint-2 axis from the shoulder-pan axis
  forearm_offset: 0.049
  base_gap: 0.01            # base column top to shoulder housing bottom: the pan joint turns between them
  flange_thickness: 0.02    # the wrist-3 flange disc behind tool0; wrist 2's housing ends at its back
poses:
  ready: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]  # (0,-90,90,-90,-90,0) deg, regular
  home: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]  # UR "home": upright, doubly singular (q3 = q5 = 0)
