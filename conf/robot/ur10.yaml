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
inertial:
  base: {mass: 4.0, com: [0.0, 0.0, 0.0]}
  shoulder: {mass: 7.1, com: [0.021, -0.027, 0.0]}
  upper_arm: {mass: 12.7, com: [-0.232, 0.0, 0.158]}
  forearm: {mass: 4.27, com: [-0.3323, 0.0, 0.068]}
  wrist_1: {mass: 2.0, com: [0.0, -0.018, 0.007]}
  wrist_2: {mass: 2.0, com: [0.0, 0.018, -0.007]}
  wrist_3: {mass: 0.365, com: [0.0, 0.0, -0.026]}
# Primitive collision/visual geometry (capsules and cylinders), sized to the arm; make_urdf derives the
# segment end points from the DH values above and these radii and lateral offsets (m).
geometry:
  base_radius: 0.075
  shoulder_radius: 0.075
  upper_arm_radius: 0.06
  forearm_radius: 0.045
  wrist_radius: 0.045
  upper_arm_offset: 0.176   # tube offset along the joint-2 axis from the shoulder-pan axis
  forearm_offset: 0.049
poses:
  ready: [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]  # (0,-90,90,-90,-90,0) deg, regular
  home: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]  # UR "home": upright, doubly singular (q3 = q5 = 0)
