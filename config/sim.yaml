# lfd_sim: the simulated Franka + F/T sensor as a ROS 2 node (stands in for franka_ros2 +
# Bota).
# Every parameter of node "lfd_sim" with its default and description, generated from the
# schema (sim_bridge.nodes.sim.PARAMS): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
lfd_sim:
  ros__parameters:
    # a registered scene (lfd_ros.tasks): empty, whiteboard, watering, ...
    scene: empty
    # tool on the flange (none, pen, watering_can); '' = the scene's (its registry
    # entry)
    tool: ''
    # realtime (the 1 kHz wall clock) or lockstep (one step per command)
    mode: realtime
    # initial joint angles, 7 values [rad]; [] = the scene's home_q; run-time
    # settable: used by the next sim/reset
    initial_q: []
    # physics time step [s]
    timestep: 0.001
    # scale of the joint viscous damping (robot_model.JOINT_DAMPING, Gaz et al. 2019)
    # [-]
    joint_damping_scale: 1.0
    # scale of the joint Coulomb friction (robot_model.JOINT_FRICTION, Gaz et al.
    # 2019) [-]
    joint_friction_scale: 1.0
    # F/T force noise std [N]
    ft_noise_force: 0.03
    # F/T torque noise std [Nm]
    ft_noise_torque: 0.0015
    # offset of the compensated F/T output ft_sensor/wrench, 6 values [N, Nm]
    ft_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    # the F/T sensor's internal low-pass, 2 x first order [Hz]; 0 = raw
    ft_filter_cutoff: 60.0
    # F/T stream: compensated (ft_sensor/wrench, lfd_ros's convention), raw
    # (ft_raw_topic, as the Bota driver publishes it) or both
    ft_output: compensated
    # topic of the raw F/T stream (ft_output raw / both)
    ft_raw_topic: bus0/ft_sensor0/ft_sensor_readings/wrench
    # frame_id of the raw F/T stream (the sensor frame: URDF frame 'tool', flange
    # axes)
    ft_raw_frame_id: ft_sensor0
    # offset of the raw reading (an un-tared sensor), sensor frame, 6 values [N, Nm]
    ft_raw_offset: [0.8, -0.5, 1.5, 0.02, -0.015, 0.01]
    # remove the tool's inertial wrench too (else its gravity only)
    ft_inertia_compensation: true
    # std of the published joint angles [rad]
    joint_position_noise: 0.0
    # std of the published joint velocities [rad/s]
    joint_velocity_noise: 0.0
    # noise seed (a lockstep run is deterministic per seed) [-]
    seed: 0
    # joint_states rate [Hz], a divisor of the physics rate; 0 = off
    joint_states_rate: 1000.0
    # franka/ee_pose rate [Hz], 0 = off
    ee_pose_rate: 1000.0
    # ft_sensor/wrench rate [Hz], 0 = off
    wrench_rate: 1000.0
    # /clock rate [Hz] when publish_clock
    clock_rate: 1000.0
    # publish /clock and stamp with simulated time (else wall time)
    publish_clock: true
    # realtime: a command older than this engages the hold (the reflex) [s]
    command_timeout: 0.01
    # lockstep: wall time before the state is re-published [s]
    lockstep_timeout: 0.1
    # gravity compensation + the person's hand (hand/* intent, sim/hand_wrench push;
    # run-time settable)
    teach_mode: false
    # realtime teach mode: a hand wrench older than this is dropped [s]
    hand_wrench_timeout: 0.2
    # frame of ee_pose and of the wrench axes
    frame_id: base
    # period of sim/stats and of the log line [s]
    stats_period: 1.0
    # sim/render camera (mujoco_model.CAMERAS: overview, side, back, front, closeup)
    camera: overview
    # sim/render width [px]
    render_width: 640
    # sim/render height [px]
    render_height: 480
    # PNG file written by sim/render
    render_path: /tmp/lfd_sim.png
    # joint stiffness of the hold, 7 values [Nm/rad]
    hold_stiffness: [400.0, 400.0, 400.0, 400.0, 100.0, 60.0, 30.0]
    # joint damping of the hold, 7 values [Nm s/rad]
    hold_damping: [40.0, 40.0, 30.0, 30.0, 8.0, 5.0, 2.0]
    # realtime mode: SCHED_FIFO priority of the stepping loop (and of the middleware
    # threads that deliver its commands); 0 = normal scheduling
    thread_priority: 50
    # realtime mode: CPUs of the stepping loop; [] = any
    cpu_affinity: []
    # realtime mode: lock the pages the process touches in RAM (mlockall MCL_ONFAULT:
    # no page faults in the loop once warm)
    lock_memory: true
    # realtime mode: spin to each step deadline instead of sleeping (the core never
    # idles: no wake-up latency, warm caches; costs that core, and on a core shared
    # with the controller the loop needs a lower thread_priority than it)
    busy_wait: false
    # estimate the external joint torques and TCP wrench from the model and stop the
    # arm (brake + hold) when one exceeds its threshold, as the Franka does; event on
    # reflex, cleared by reflex/recover
    collision_reflex: false
    reflex:
      # collision thresholds on the external joint torques, 7 values [Nm] (libfranka
      # setDefaultBehavior)
      torque_thresholds: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0]
      # collision thresholds on the external TCP wrench, x, y, z [N], rx, ry, rz
      # [Nm] (libfranka setDefaultBehavior)
      force_thresholds: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0]
      # first-order low-pass of the external load estimate [Hz]; 0 = none
      filter_cutoff: 100.0
      # joint spring that holds the arm where the reflex engaged, 7 values [Nm/rad]
      brake_stiffness: [40000.0, 40000.0, 40000.0, 40000.0, 8000.0, 8000.0, 3000.0]
      # joint damping the reflex adds to stop the arm, 7 values [Nm s/rad]
      brake_damping: [1500.0, 1500.0, 1500.0, 1500.0, 300.0, 300.0, 300.0]
    push:
      # push/hold: stiffness of the hand that holds a body at a point [N/m]
      hold_stiffness: 3000.0
      # push/hold: its damping [N s/m]
      hold_damping: 100.0
    # realtime teach mode: the hand lets go when its newest intent (hand/pose,
    # hand/twist, hand/press) is older than this [s]
    hand_intent_timeout: 0.2
    hand:
      # hand stiffness [N/m] (a person's arm: a few hundred to ~1000 N/m)
      k_pos: 1000.0
      # hand damping [N s/m]
      d_pos: 150.0
      # hand rotational stiffness [Nm/rad]
      k_rot: 40.0
      # hand rotational damping [Nm s/rad]
      d_rot: 4.0
      # integral gain on the position error (slow visual correction of offsets)
      # [N/(m s)]
      ki_pos: 3000.0
      # clamp of the position integral [N]
      position_integral_limit: 8.0
      # integral gain on the felt press-force error [1/s]
      force_ki: 20.0
      # time constant of the felt contact force [s]
      force_filter_time: 0.05
      # clamp of the force integral [N]
      force_integral_limit: 10.0
      # felt force that counts as contact (the force integral runs) [N]
      contact_threshold: 0.3
      # per-component clip of the hand force [N]
      max_force: 60.0
      # per-component clip of the hand torque [Nm]
      max_torque: 8.0
