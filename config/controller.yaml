# lfd_controller: the 1 kHz hybrid force / variable-impedance torque controller node.
# Every parameter of node "controller" with its default and description, generated from
# the schema (lfd_ros.nodes.controller_params.PARAMS; the control law's from
# lfd_ros.core.control.config.LawConfig): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
controller:
  ros__parameters:
    # registered task (lfd_ros.tasks): its tool and selection matrix S are used unless
    # tool / selection are given; '' = none
    task: ''
    # tool on the flange (robot_model.TOOLS: none, pen, watering_can); '' = the task's
    # (or none)
    tool: ''
    # S flags (x, y, z, rx, ry, rz), 1 = force-controlled axis; [] = the task's (or
    # all 0)
    selection: []
    # constraint frame of S: rotation base-from-constraint-frame R_c as a quaternion
    # (x, y, z, w); S selects axes of this frame (S_base = R6 S R6^T); pose, wrench
    # and stiffness setpoints stay in base axes; [] = identity (base axes); the frame
    # topic, while it streams, overrides it
    constraint_frame: []
    # nominal control period [s]: the law runs once per /joint_states message; this is
    # only the reference of the jitter / missed-cycle statistics
    period: 0.001
    # stiffness until /lfd/stiffness arrives [N/m x3, Nm/rad x3]
    stiffness_default: [400.0, 400.0, 400.0, 12.0, 12.0, 12.0]
    # damping ratio zeta of every task-space mode (double diagonalisation with
    # Lambda(q); 1 = critical)
    damping_ratio: 1.0
    # damping D_f on the force-controlled axes [Ns/m, Nms/rad], 6 values (x, y, z, rx,
    # ry, rz) (0 = the thesis (25))
    force_damping: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    force_feedback:
      # proportional force feedback gain K_P of (26) [-], 6 values (x, y, z, rx, ry,
      # rz); 0 = feed-forward only (the thesis)
      kp: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      # integral force feedback gain K_I of (26) [1/s], 6 values (x, y, z, rx, ry,
      # rz)
      ki: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      # anti-windup: |K_I * integral| <= this [N x3, Nm x3], 6 values (x, y, z, rx,
      # ry, rz)
      integral_limit: [5.0, 5.0, 5.0, 0.5, 0.5, 0.5]
      # integrate an axis only while |measured| >= this (no wind-up before contact)
      # [N, Nm], 6 values (x, y, z, rx, ry, rz)
      contact_threshold: [1.0, 1.0, 1.0, 0.05, 0.05, 0.05]
      # first-order low-pass cut-off of the measured wrench [Hz] (0 = unfiltered)
      filter_cutoff: 30.0
    # null-space posture stiffness K_n (the redundant 7th DoF) [Nm/rad]
    nullspace_stiffness: 10.0
    # null-space posture damping D_n [Nms/rad]
    nullspace_damping: 2.0
    # joint torque saturation [Nm], 7 values; [] = the Franka limits
    # (robot_model.TORQUE_LIMITS)
    torque_limits: []
    # joint torque rate limit [Nm/s] (the Franka limit)
    torque_rate_limit: 1000.0
    # tau_comp = C dq + g (true) or g only (false)
    coriolis_compensation: true
    # add g(q) to the command (true: lfd_sim; false: a Franka through franka_ros2 /
    # libfranka, which adds gravity itself; the limits then act on the commanded part)
    gravity_compensation: true
    energy_tank:
      # energy tank at start [J] (keeps stiffness changes passive)
      initial: 0.5
      # energy tank cap [J] (a huge cap and initial energy: no limit on stiffness
      # changes)
      max: 1.0
      # energy tank floor [J]
      min: 0.01
    # added to J M^-1 J^T before inverting it (bounded Lambda near singularities)
    inertia_regularization: 1.0e-06
    # scale s of the joint friction feed-forward s (F_c tanh(.) + F_v dq) with the
    # robot model's joint friction [-]; s < 1 keeps the rest of the friction
    # dissipative; 0 = off (an arm that compensates its friction itself)
    friction_compensation: 0.9
    # torque scale of the smooth Coulomb sign tanh(tau_c / eps) [Nm]
    friction_torque_eps: 0.02
    # direction of the Coulomb feed-forward: 'torque' (the commanded torque beyond
    # gravity/Coriolis; also breaks away at rest), 'velocity' (the joint velocity),
    # 'reference' (the joint velocity of the reference twist: predictive) or 'blend'
    # (the sum of the reference's and the torque's arguments: leads a moving
    # reference, the torque's sign once it rests)
    friction_sign: blend
    # joint velocity scale of the smooth Coulomb sign tanh(v / eps) of friction_sign
    # velocity, reference and blend [rad/s]
    friction_velocity_eps: 0.01
    # with friction_sign reference or blend: also along the approach F_d / D_f of a
    # force axis out of contact (frees the joints' stiction, which J^T F_d of a few N
    # does not overcome, before the tool touches)
    friction_approach: true
    # largest approach speed that this feed-forward drives (a guarded move) [m/s]
    approach_speed: 0.02
    # damp the twist error V_d - J dq of the reference (true: the tracking form of
    # (24)) instead of -J dq (false: the thesis literal (24), which lags a moving
    # reference by ~K^-1 D V_d)
    reference_velocity_damping: true
    # add Lambda(q) A_d of the reference acceleration on the impedance axes
    acceleration_feedforward: true
    # stiffness setpoints are clamped to this largest translational eigenvalue [N/m]
    # (eigenvectors kept, counted; limits.enabled)
    stiffness_max_translational: 3000.0
    # stiffness setpoints are clamped to this largest rotational eigenvalue [Nm/rad]
    # (counted; limits.enabled)
    stiffness_max_rotational: 300.0
    limits:
      # the safety limits (limits.*, the stiffness clamp stiffness_max_*): false =
      # all off (a comparison run)
      enabled: true
      # the translation error the spring acts on is clipped to this norm [m]
      # (direction kept; crisp_controllers error_clip)
      max_pose_error: 0.1
      # the rotation error the spring acts on is clipped to this angle [rad]
      max_orientation_error: 0.5
      # the rendered reference moves at most this fast [m/s] (a far setpoint is
      # approached); 0 = no limit
      max_speed: 0.3
      # the rendered reference rotates at most this fast [rad/s]; 0 = no limit
      max_angular_speed: 1.0
      # the reference's feed-forward acceleration is clipped to this norm [m/s^2]
      # (libfranka's Cartesian limit); 0 = no limit
      max_acceleration: 13.0
      # the same for its angular acceleration [rad/s^2] (libfranka's)
      max_angular_acceleration: 25.0
      # desired force setpoints are clipped to this norm [N] (counted)
      max_force: 60.0
      # desired torque setpoints are clipped to this norm [Nm] (counted)
      max_torque: 10.0
      # joint position limit repulsion acts within this distance of a limit [rad] (0
      # = none)
      joint_band: 0.1
      # repulsion torque at a joint position limit [Nm]
      joint_repulsion: 5.0
      # joint velocities are braked before this fraction of the joint velocity
      # limits (damping from 75 % of it)
      joint_velocity_fraction: 0.8
      # gain of that braking [Nm s/rad] for joints 1-4, scaled by the torque limit
      # for 5-7 (0 = none)
      joint_velocity_damping: 20.0
    # setpoints are applied only while each setpoint topic has at most this many
    # publishers (0 = any number)
    max_setpoint_publishers: 1
    # how often the setpoint topics' publishers are counted [s] (wall clock)
    commander_check_period: 0.5
    # the arm's collision reflex (diagnostic_msgs/DiagnosticStatus, latched; '' = not
    # subscribed)
    reflex_topic: reflex
    # posture of the null-space term: 'initial' (the first joint state) or 'home'
    # (lfd_ros.tasks.HOME_Q of the task)
    nullspace_posture: initial
    # low-pass cut-off of the reference acceleration estimate A_d [Hz] (0 = none)
    feedforward_filter_cutoff: 10.0
    # the clock this far past the newest pose setpoint (its stamp, or its arrival if
    # later) -> hold the measured pose with zero desired wrench [s]
    watchdog_timeout: 0.1
    interpolation:
      # stamp: render setpoints at their header stamps; arrival: at their arrival (+
      # arrival_ramp), headers ignored, as crisp_controllers does
      timing: stamp
      # arrival timing: a setpoint is reached this long after it arrives, on a ramp
      # from the reference then [s] (0 = a step; best: the publisher's period)
      arrival_ramp: 0.01
      # setpoints are rendered by stamp (linear / slerp); past the newest stamp,
      # extrapolate at most this long, then hold [s]
      max_extrapolation: 0.02
      # setpoints further apart than this are a step, not a ramp [s]
      max_gap: 0.1
      # stamps further than this from the controller clock are replaced by the
      # arrival time [s]
      stamp_tolerance: 1.0
    # joints read by name from the joint states, in the robot model's order (the
    # torques are published in this order); franka_ros2: fr3_joint1..7
    joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
    # joint states (sensor_msgs/JointState) that drive the tick; franka_ros2:
    # franka/joint_states
    joint_state_topic: joint_states
    # joint torques (std_msgs/Float64MultiArray; franka_ros2: a
    # JointGroupEffortController's <controller_name>/commands)
    command_topic: franka/effort_command
    # QoS reliability of the command: reliable (what a ros2_control controller's and
    # the lockstep sim's subscriptions need) or best_effort (the realtime sim takes
    # the newest command anyway; a cheaper write on the 1 kHz path)
    command_reliability: reliable
    # pose setpoints (geometry_msgs/PoseStamped)
    desired_pose_topic: lfd/desired_pose
    # wrench setpoints (geometry_msgs/WrenchStamped)
    desired_wrench_topic: lfd/desired_wrench
    # stiffness setpoints (std_msgs/Float64MultiArray, 6 or 36 values)
    stiffness_topic: lfd/stiffness
    # constraint frame setpoints (geometry_msgs/QuaternionStamped: R_c,
    # base-from-constraint frame, stamped like the pose setpoints)
    constraint_frame_topic: lfd/constraint_frame
    # log and publish statistics (lfd/controller/stats) every ... [s] (wall time)
    stats_period: 5.0
    # ticks kept for the timing statistics
    stats_capacity: 600000
    # write the final statistics as JSON to this path at exit ('' = no)
    stats_file: ''
    # what runs the 1 kHz tick: c = a C thread on rcl (lfd_ros/ros/_rtcontroller.c:
    # takes the joint states and F/T readings, publishes the torques, no Python on the
    # way), python = the rclpy tick (the reference), auto = c where it is built (else
    # python, with a warning)
    tick_backend: python
    # SCHED_FIFO priority of the thread that runs the tick (and of the middleware
    # threads that deliver its messages); 0 = normal scheduling
    thread_priority: 50
    # CPUs of the tick thread; [] = any
    cpu_affinity: []
    # lock the pages the process touches in RAM (mlockall MCL_ONFAULT: no page faults
    # in the tick once warm)
    lock_memory: true
    # lockstep with an asynchronous F/T path (lfd_robot_adapter between the sim and
    # the controller): a tick whose F/T stream runs one reading behind waits for the
    # reading of the previous step, at most this long [s, wall time]; 0 = never waits
    # (realtime, a real arm)
    ft_sync_timeout: 0.0
    # lockstep: a tick whose time is past the newest stamped pose setpoint (the
    # playback fell behind the simulated clock, which runs as fast as the pair can
    # step) waits for the next setpoint, at most this long [s, wall time]; after a
    # timeout it waits again only once a new setpoint came (an ended stream is not
    # waited for); 0 = never waits (realtime, a real arm); with interpolation.timing
    # arrival the stamps of a publisher that stamps its send time (crisp) say when a
    # setpoint is due
    setpoint_sync_timeout: 0.0
    # warn (once per stats_period) when more than this fraction of the periods of the
    # last stats_period were missed (> 1.5 period)
    overrun_warning_fraction: 0.01
