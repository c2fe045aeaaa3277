# Test robot for joint-space paths: the free arm (bound_free_arm.urdf: the SCARA's kinematics,
# light links, efforts of 1e5 N m, so torque never binds) under joint speed and acceleration
# limits only, on a spline through five configurations. toppra's own problem, to compare with.
urdf: bound_free_arm.urdf
tool_frame: pen_tip
joints:
  shoulder:
    velocity_limit: 1.5       # rad/s
    acceleration_limit: 3.0   # rad/s^2
  elbow:
    velocity_limit: 2.0       # rad/s
    acceleration_limit: 4.0   # rad/s^2
path:
  type: joint
  points:                     # rad: [shoulder, elbow]
    - [0.5, 0.5]
    - [1.4, 1.3]
    - [2.3, 0.9]
    - [3.2, 1.9]
    - [3.9, 1.2]
