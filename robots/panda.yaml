# Franka Emika Panda (7 joints) from example-robot-data: its hand's TCP follows a straight line
# while the tool turns about the vertical (issue 7). Units: SI throughout (m, rad, rad/s, N m).
#
# Limits: all from the URDF (panda.urdf, <limit>): position ranges, e.g. panda_joint4 in
# [-3.0718, -0.0698] rad and panda_joint6 in [-0.0175, 3.7525] rad; speeds 2.175 rad/s
# (joints 1-4) and 2.61 rad/s (joints 5-7); efforts 87 N m (joints 1-4) and 12 N m
# (joints 5-7). No velocity_limit is given here, so the URDF's speeds apply.
# Acceleration and jerk limits (not in the URDF) are Franka's published joint-space limits:
# Franka Control Interface documentation, "Robot and interface specifications", limits for
# Panda (frankaemika.github.io/docs/control_parameters.html; the same values are libfranka's
# kMaxJointAcceleration and kMaxJointJerk in rate_limiting.h):
#   q_ddot max = 15, 7.5, 10, 12.5, 15, 20, 20 rad/s^2 (joints 1-7)
#   q_dddot max = 7500, 3750, 5000, 6250, 7500, 10000, 10000 rad/s^3 (joints 1-7)
# (Franka's torque-rate limit, 1000 N m/s, is not modelled: it applies to the commanded torque
# of its torque interface.)
# Drives: none. Franka publishes no motor/gear data (R, L, K_m, K_b, N), so each joint is
# limited by its URDF effort (|T_c| <= effort, N m) and speed only, with no rotor inertia
# (armature 0 kg m^2). Friction: none (not in the URDF); no tool contact.
urdf: package:example-robot-data/robots/panda_description/urdf/panda.urdf
tool_frame: panda_hand_tcp    # the hand's tool centre point, 0.1034 m beyond the flange

joints:
  panda_joint1: {acceleration_limit: 15.0, jerk_limit: 7500.0}    # rad/s^2, rad/s^3
  panda_joint2: {acceleration_limit: 7.5, jerk_limit: 3750.0}     # rad/s^2, rad/s^3
  panda_joint3: {acceleration_limit: 10.0, jerk_limit: 5000.0}    # rad/s^2, rad/s^3
  panda_joint4: {acceleration_limit: 12.5, jerk_limit: 6250.0}    # rad/s^2, rad/s^3
  panda_joint5: {acceleration_limit: 15.0, jerk_limit: 7500.0}    # rad/s^2, rad/s^3
  panda_joint6: {acceleration_limit: 20.0, jerk_limit: 10000.0}   # rad/s^2, rad/s^3
  panda_joint7: {acceleration_limit: 20.0, jerk_limit: 10000.0}   # rad/s^2, rad/s^3

# The gripper's two prismatic finger joints are removed from the model, held closed.
locked_joints:
  panda_finger_joint1: 0.0    # m (closed; range [0, 0.04] m)
  panda_finger_joint2: 0.0    # m (closed; the URDF mimics joint 1)

# 6 task rows (position + orientation) on 7 joints: one redundant degree of freedom.
# Redundancy resolution (planner.kinematics): the extended Jacobian. At the start, the unit row
# C (1 x 7) spanning the null space of the 6 x 7 task Jacobian J(q0) (the start's self-motion
# direction, the instantaneous elbow swivel) is computed once, and at every gamma the IK solves
# the square system  task(q) = r(gamma),  C q = C q0.  What it holds fixed: the component C q
# of the joint vector along that start direction, along the whole path (for this q0,
# C = +-(0.717, 0.027, -0.605, -0.006, -0.265, 0.026, 0.221): mostly joints 1, 3, 5, 7).
# Why it is smooth: q(gamma) is defined implicitly by a smooth square system whose Jacobian,
# the extended Jacobian [J; C], is non-singular, so by the implicit function theorem q(gamma)
# is as smooth as the path; q', q'', q''' exist and follow exactly from
# [J; C] q^(k) = [r^(k) - drift_k; 0], with no gains or tuning. As for a non-redundant arm, q
# is a function of the tool pose on the branch, so a closed tool path returns to the same q
# (integrating a pseudo-inverse would drift). It fails only where [J; C] is singular (an
# "algorithmic" singularity), reported with its smallest singular value like any other
# singularity. Along this path sigma_min([J; C]) >= 0.115 (mixed m/rad units).
task: pose

# q at gamma = 0, rad: elbow (joint 4) bent at -2.2 rad, far from stretched (-0.0698); joint 6
# at 1.9 rad, so that joints 5 and 7 are far from aligned (they are at joint 6 = 0 or pi) and
# the hand points down; joint 2 at -0.4 rad (joints 1 and 3 align at joint 2 = 0, which the
# line crosses: with 7 joints that costs no task rank, and sigma_min stays >= 0.115).
# Every joint stays at least 0.87 rad inside its range along the path.
initial_configuration: [0.1, -0.4, 0.1, -2.2, 0.1, 1.9, 0.8]   # rad

# A straight line of 0.316 m from FK(q0) (to 1e-16 m) up and sideways by (0, 0.3, 0.1) m, the
# orientation slerped from the start orientation (the first quaternion: the TCP's at
# initial_configuration, z axis pointing down) to the same turned by +0.5 rad about world z.
# Along it: joint1 [0.100, 0.322], joint2 [-0.400, 0.116], joint3 [0.100, 0.444],
# joint4 [-2.200, -1.394], joint5 [-0.001, 0.117], joint6 [1.602, 1.900], joint7 [0.800, 0.894]
# rad.
path:
  type: line
  start: [0.4421232280799594, 0.10794310869386607, 0.4479809732600709]   # m, FK(q0)
  end: [0.4421232280799594, 0.4079431086938661, 0.5479809732600709]      # m
  orientation:                 # quaternions [x, y, z, w], -
    - [-0.995500751609307, -0.07569688354906887, -0.046064368862138765, 0.03356053169418452]
    - [-0.9458253353632724, -0.319634478144473, -0.03632933077295914, 0.04391372327476307]
