# Universal Robots UR5 from example-robot-data, following a full circle with its tool0 frame
# held at a fixed orientation (issue 7). Units: SI throughout (m, rad, rad/s, N m).
#
# Limits: all from the URDF (ur5_robot.urdf, <limit>): position ranges of +-2 pi rad
# (elbow +-pi rad), speeds 3.15 rad/s (shoulder_pan, shoulder_lift, elbow) and 3.2 rad/s
# (wrist_1..3), efforts 150 N m (first three) and 28 N m (wrist). No velocity_limit is given
# here, so the URDF's speeds apply.
# Acceleration and jerk (the URDF has none; Universal Robots publish none: "acceleration limits
# are not publicly available", ur_description config/ur5/joint_limits.yaml, which cites the UR5
# CB3 user manual):
# - acceleration_limit 5.0 rad/s^2 on every joint: the value of Universal Robots' ROS 2 driver
#   (Universal_Robots_ROS2_Driver, ur_moveit_config/config/joint_limits.yaml, max_acceleration:
#   5.0 for every joint, "chosen conservatively" for MoveIt's time parameterisation, since the
#   robot itself limits torques only).
# - jerk_limit 1250 rad/s^3 on every joint: none is published; this is MoveIt's convention
#   (moveit_resources panda_moveit_config joint_limits.yaml: max_jerk = (a_max - a_min) / dt, the
#   acceleration swinging across its range within one controller cycle) with dt = 8 ms, the
#   UR5 (CB3) controller's 125 Hz cycle: (5 - (-5)) / 0.008 = 1250 rad/s^3.
# Drives: none. Universal Robots publish no motor/gear data (R, L, K_m, K_b, N) for the UR5,
# and inventing them would make voltage and current limits fiction; without a drive section a
# joint is limited by its URDF effort (|T_c| <= effort, N m) and speed only, with no rotor
# inertia (armature 0 kg m^2). Friction: none (the URDF gives no damping or friction values),
# and no tool contact.
urdf: package:example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
tool_frame: tool0             # the flange frame at the end of wrist_3_link
task: pose                    # 6 task rows (position + orientation) on 6 joints: square
joints:
  shoulder_pan_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}    # rad/s^2, rad/s^3
  shoulder_lift_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}   # rad/s^2, rad/s^3
  elbow_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}           # rad/s^2, rad/s^3
  wrist_1_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}         # rad/s^2, rad/s^3
  wrist_2_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}         # rad/s^2, rad/s^3
  wrist_3_joint: {acceleration_limit: 5.0, jerk_limit: 1250.0}         # rad/s^2, rad/s^3

# q at gamma = 0, rad: shoulder_pan 0.3, shoulder_lift -1.2, elbow 1.5 (bent, far from the
# elbow-straight singularity at 0), wrist_1 -1.9, wrist_2 -1.57 (about -pi/2: wrist_1 and
# wrist_3 axes far from aligned, which happens at wrist_2 = 0 or pi), wrist_3 0.2. Along the
# circle the 6x6 Jacobian's smallest singular value stays above 0.216 (mixed m/rad units).
initial_configuration: [0.3, -1.2, 1.5, -1.9, -1.57, 0.2]   # rad

# A full circle (start_angle 0 to end_angle 2 pi) of radius 0.15 m in a plane tilted by
# 30.2 deg from the horizontal (normal [0.3, 0.5, 1.0], normalised). Angle 0 lies along world x
# projected on the plane, u = (0.9648, -0.0334, -0.2610), and the centre is FK(q0) - 0.15 u, so
# the circle starts exactly (to 1e-16 m) at the tool's position at initial_configuration:
# FK(q0) = (0.5655221537425084, 0.2892580410979284, 0.28985666381578423) m.
# orientation: fixed holds the start orientation of tool0 (taken from FK(q0)) all the way.
# Along it: shoulder_pan in [0.134, 0.706] rad, shoulder_lift [-1.848, -1.132] rad,
# elbow [1.484, 1.926] rad, wrist_1 [-1.999, -1.654] rad, wrist_2 about -1.57 rad,
# wrist_3 [0.034, 0.606] rad: all well inside their ranges.
path:
  type: arc
  center: [0.4206470145013354, 0.3066430578068692, 0.3246266972336658]   # m
  radius: 0.15                 # m
  start_angle: 0.0             # rad
  end_angle: 6.283185307179586 # rad (2 pi: a full circle, 0.942 m of arc length)
  normal: [0.3, 0.5, 1.0]      # -, plane normal (normalised by the loader)
  orientation: fixed
