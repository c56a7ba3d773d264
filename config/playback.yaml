# lfd_playback: reproduce a learned model online as setpoints for the controller.
# Every parameter of node "playback" with its default and description, generated from the
# schema (lfd_ros.nodes.playback.PARAMS): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
playback:
  ros__parameters:
    # model file written by lfd_learner / lfd-learn (~ is expanded); re-read at every
    # start
    model_path: ~/lfd_models/watering.npz
    # setpoints per second on the node clock [Hz]; the DMP steps exactly 1/rate per
    # setpoint
    rate: 100.0
    # goal pose x, y, z [m], qx, qy, qz, qw in frame_id; [] = the learned goal
    goal: []
    # duration tau of the reproduction [s]; 0 = the learned one
    duration: 0.0
    # lfd/live_markers (desired pose, stiffness ellipsoid, force) per second of the
    # node clock [Hz]; 0 = none
    markers_rate: 10.0
    # stiffness over time: K_var from sigma by (27); K_min, K_max, K_const: a constant
    # level (the Table 1 comparison)
    stiffness_profile: K_var
    # deprecated name of stiffness_profile: if set, used instead of it, with a
    # warning; empty = not set
    stiffness_mode: ''
    # start at the latest franka/ee_pose (false: at the learned start pose)
    start_from_current: true
    # largest age [s, wall time] of franka/ee_pose at start with start_from_current
    pose_timeout: 0.5
    # refuse to start while fewer subscriptions than this are matched to
    # lfd/desired_pose (0 = no check; an orchestrator that has just started the
    # controller sets how many it expects)
    min_subscribers: 0
    # with min_subscribers: the count must have held for this long [s, wall time]
    # before a start (this side sees a reader before that reader has matched this
    # writer, and a volatile reader loses what comes in between)
    match_settle: 0.5
    # time [s] after tau during which the DMP keeps converging to the goal and
    # setpoints keep coming; then state "done"
    hold_after: 2.0
    # time constant [s] of the goal filter for goals arriving on lfd/goal_pose
    goal_time_constant: 0.1
    # largest internal RK4 step of the DMP stepper [s]; 0 = min(2 ms, tau / (4 (N -
    # 1))), a quarter kernel spacing
    max_substep: 0.0
    phase_stop:
      # phase stopping (Ijspeert et al. 2013): the DMP's time runs at 1 / (1 +
      # alpha_err e^2) of the clock, e the tracking error of franka/ee_pose to the
      # setpoint due now [1/m^2]; 0 = off
      alpha_err: 0.0
      # phase stopping: weight of the orientation error in e, e^2 = |dp|^2 +
      # (rot_weight angle)^2 [m/rad]
      rot_weight: 0.1
      # phase stopping: error deadband [m], the steady tracking error of normal
      # reproduction: e is replaced by max(0, e - deadband)
      deadband: 0.005
      # phase stopping: state "held" while the DMP's time rate is below this [-]
      held_below: 0.5
    # frame of the setpoints and of accepted goals (the base frame)
    frame_id: base
    # setpoints are stamped this far ahead of their publication [s]: lfd_controller
    # renders them at their stamps, so this covers the transport delay and stalls of
    # this node shorter than it; goal changes on lfd/goal_pose act this much later
    # (output lfd only)
    lookahead: 0.15
    surface:
      # pose of the surface now, x, y, z [m], qx, qy, qz, qw in frame_id; [] = as
      # demonstrated (no mapping); a message on surface_pose overrides it
      pose: []
      # pose of the surface during the demonstrations, same convention; [] = the
      # model's identified constraint frame at the contact centroid
      demonstrated_pose: []
    # axes the controller applies S in, published on lfd/constraint_frame: surface
    # (the surface map's rotation), identified (the learned frame per sample, mapped),
    # base (none published: base axes, the thesis)
    constraint_frame: surface
    # lfd: lfd/desired_pose, lfd/desired_wrench, lfd/stiffness for lfd_controller,
    # stamped ahead; crisp: crisp_controllers' target_pose, target_wrench,
    # target_stiffness, published when meant (read at start-up)
    output: lfd
    crisp:
      # topic of the crisp target pose (PoseStamped; e.g.
      # /<controller_name>/target_pose where the controller is set up so)
      target_pose_topic: target_pose
      # topic of the crisp target wrench (WrenchStamped)
      target_wrench_topic: target_wrench
      # topic of the crisp target stiffness (Float64MultiArray; crisp's
      # variable_stiffness.topic)
      target_stiffness_topic: target_stiffness
      # axes of target_wrench and target_stiffness: base (crisp's use_local_jacobian
      # false) or end_effector (true: the axes of the desired pose)
      frame: base
      # values per target_stiffness: 6 (diagonal), 36 (row-major 6x6), 0 = 6 in base
      # axes, 36 in end_effector axes
      stiffness_values: 0
      # clamp of the translational stiffness [N/m] (crisp's
      # variable_max_stiffness.translational)
      max_translational_stiffness: 900.0
      # clamp of the rotational stiffness [Nm/rad] (crisp's
      # variable_max_stiffness.rotational)
      max_rotational_stiffness: 60.0
      # clamp of the translation-rotation cross terms [N/rad] (crisp's
      # variable_max_stiffness.cross)
      max_cross_stiffness: 500.0
      # stiffness on the force-controlled axes of S [N/m, Nm/rad]: 0 = none, as
      # lfd_controller (crisp adds the wrench to its impedance)
      force_axis_stiffness: 0.0
