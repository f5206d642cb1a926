# The paper's URSim demonstration (Chen & Wu, §V.D): one target, and where its run ended.
# Its final TCP is out of reach for a UR10 (CB3) yet reachable for a UR10e, the arm an e-Series URSim
# with ROBOT_MODEL=UR10 simulates (issue 8, §3): the paper's kinematics and simulator likely disagreed.
target: [0.200, -0.200, 1.200]            # m, Base frame
reported_final_tcp: [0.101, -0.278, 1.481]  # m, the paper's last TCP reading
reported_distance: 0.308                  # m, |reported_final_tcp - target|
# Ours: the paper gives no start configuration; the episode starts at this pose of conf/robot/<model>.yaml
# (regular; its TCP is about 1.05 m from the target).
start_pose: ready
