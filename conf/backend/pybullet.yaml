# The PyBullet backend (ur10rl.robot.PyBulletRobot): the project's URDF in real time, for demos.
# Schema: ur10rl/robot/config.py (BackendConfig).
name: pybullet
model: null              # ur10 | ur10e; null: the robot config's name
control_hz: 125.0        # the simulated controller's rate (CB3's)
substeps: 4              # physics steps per control period (500 Hz physics)
gui: false               # the PyBullet window (needs a display)
mode: speed
acceleration: 4.0        # rad/s^2, as for ursim
deceleration: 4.0
servo_lookahead: 0.1
servo_gain: 300.0
stale_timeout_s: 0.25    # the stepping thread runs on this machine's wall clock
