# Reach a target position with tool0 anywhere in the UR10's workspace (Base frame, m, s).
# The reward is the paper's eq. (4): R = R_distance + R_success + R_progress - P_singularity - P_velocity,
# each term a pure function in ur10rl/envs/rewards.py, weighted here.
name: reach3d
dt: 0.05                  # s, control period of the policy (20 Hz); the command is held for dt
horizon_s: 10.0           # s of robot time before truncation
success_tolerance: 0.02   # m, TCP-to-target distance that counts as reached
plane: null               # null: 3D targets; "xz": start and target TCP in the plane y = 0 (the paper's setting)
min_target_distance: 0.05 # m, targets at least this far from the start TCP
min_tcp_height: 0.05      # m, start and target TCP at z >= this
curriculum_radius: null   # m, targets within this distance of the start TCP; null = whole workspace
collision_free_samples: true  # no start or target configuration in self-collision (URDF geometry, PyBullet)
# The target configuration lies in the start's singularity-free cell (ur10rl/kinematics/cells.py):
# reaching a target of another cell crosses det J = 0, where Algorithm 5 stops the arm. false: the
# first sampler (5.7 % of its held-out target positions no admissible configuration of the start's
# cell reaches: scripts/cell_reachability.py).
targets_in_start_cell: true
# The share of targets drawn by position instead: uniform in Cartesian space (within the curriculum
# radius of the start TCP, else over the workspace), kept where a configuration of the start's cell
# that is NORMAL at rest and free of contact reaches them, as a user gives targets (needs plane: null;
# with targets_in_start_cell: false, the first sampler, every target is by configuration).
# 0.5 against 0.0 (make train, one seed each): 79.9 % against 74.3 % on user-like held-out targets,
# 89.3 % against 86.8 % on the cell set (docs/training.md).
workspace_targets: 0.5
# Distance the distance and progress terms shape with: path (along the way the base can turn
# without passing its limit, ours) or euclidean (the paper). Success is always the straight distance.
shaping_distance: path
# One signed weight per term of the reward table (ur10rl/envs/rewards.py: REWARD_TERMS), gain > 0,
# cost < 0; reward = sum of weight * term. Termination must never pay: an episode that stops
# (emergency/protective stop, collision) ends its per-step costs, so the stop penalty exceeds what the
# costs can add up to (distance + singularity + limit <= ~0.35 per step at a straight distance of
# 1.5 m, discounted by gamma = 0.99: ~10 typically; the path distance is longer: over 10 s the costs
# of an arm that never moves pass the stop penalty only from 3.7 m on, 2.5 % of the held-out starts,
# docs/training.md).
weights:
  distance: -0.1          # the TCP-to-target distance, m (per step, shaping_distance)
  success: 10.0           # 1 on the step the target is reached
  progress: 10.0          # previous distance - distance, m: potential-based
  singularity: -0.1       # 1 - soft fuzzy safety score
  velocity: -0.01         # mean((qd_cmd / qd_max)^2)
  limit: -0.1             # 1 on a step the filter holds the arm at a joint limit or an obstacle (ours)
  stop: -50.0             # 1 on an emergency stop, protective stop or collision (terminal)
