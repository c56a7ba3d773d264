# lfd_teleop: teleoperate the simulated person's hand with twists from any ROS device.
# Every parameter of node "teleop" with its default and description, generated from the
# schema (lfd_ros.nodes.teleop.PARAMS): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
teleop:
  ros__parameters:
    # rate of the hand's intent stream [Hz]
    rate: 100.0
    # frame of cmd_vel twists and of TwistStamped with an empty frame_id
    twist_frame: base
    # frame_id naming the base frame (besides "base")
    base_frame: base
    # frame_id naming the TCP frame (besides "tcp")
    tcp_frame: tcp
    # TCP speed limit: faster twists are scaled down to it [m/s]
    max_linear: 0.25
    # angular speed limit [rad/s]
    max_angular: 1.0
    # a twist faster than this is refused [m/s]
    reject_linear: 2.0
    # refused above [rad/s]
    reject_angular: 5.0
    # a twist moves the target this long after it arrived [s]
    twist_hold: 0.1
    # no twist for this long and the hand lets go [s]
    deadman: 0.2
    # the target leads the measured TCP by at most [m]
    max_lead: 0.05
    # and by at most [rad]
    max_lead_rot: 0.3
    # joy: axes (indices into Joy.axes) of vx, vy, vz; -1 = none
    joy_linear_axes: [1, 0, 4]
    # joy: axes of wx, wy, wz; -1 = none
    joy_angular_axes: [-1, -1, 3]
    # joy: speed at full deflection [m/s] (negative flips the axes)
    joy_scale_linear: 0.1
    # joy: angular speed at full deflection [rad/s]
    joy_scale_angular: 0.5
    # joy: the button that must be held for the stick to move the hand (the deadman);
    # -1 = none
    joy_enable_button: 0
    # the intent is stamped at most this far ahead of the newest franka/ee_pose [s,
    # simulated time]
    lead: 0.02
