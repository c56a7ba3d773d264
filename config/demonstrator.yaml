# lfd_demonstrator: the scripted person who teaches the simulated arm (sim only).
# Every parameter of node "demonstrator" with its default and description, generated from
# the schema (sim_bridge.nodes.demonstrator.PARAMS): do not edit here. To change a
# default, edit the schema and run `python -m lfd_ros.ros.parameters`
# (test/test_parameters.py checks that the two agree). The node does not need this file:
# pass a params file with only the values you change (--params-file).
demonstrator:
  ros__parameters:
    # demonstrations per session (the thesis: five) [-]
    n_demos: 5
    # seed: demonstration k draws from default_rng([seed, k])
    seed: 0
    # run a session at start-up (else wait for demonstrator/run)
    auto_start: true
    # call the recorder services around each demonstration
    record: true
    # std_srvs/Trigger that starts a recording (relative: in this node's namespace)
    recorder_start_service: recorder/start
    # std_srvs/Trigger that stops (and closes) a recording
    recorder_stop_service: recorder/stop
    # call sim_reset_service before a session (start from the scene's HOME_Q)
    reset_sim_first: true
    # std_srvs/Trigger that puts the arm back at its initial q
    sim_reset_service: sim/reset
    # set sim_node's teach_mode true for a session, false after
    manage_teach_mode: true
    # name of the simulation node (teach_mode owner; relative: in this node's
    # namespace)
    sim_node: lfd_sim
    # lockstep: stop the intent stream at each event until its service call returned
    # (determinism; false with a realtime sim)
    pause_during_calls: true
    # wall time for a service to appear and to answer [s]
    service_timeout: 10.0
    # wall time without a new ee_pose before a session fails [s]
    state_timeout: 5.0
    # frame_id of the hand's intent (the sim's base)
    frame_id: base
    # rate of the hand's intent stream (plan samples, simulated time) [Hz]
    intent_rate: 100.0
    # how far ahead of the newest franka/ee_pose the intent is streamed (simulated
    # time) [s]
    intent_lookahead: 0.05
    # task to demonstrate (a registered task with a plan)
    task: watering
    watering:
      # nominal start of the can centre (TCP) [m], 3 values
      start_position: [0.4, 0.0, 0.35]
      # can centre while pouring [m], 3 values
      pour_position: [0.48, 0.0, 0.45]
      # pour angle about base +y [rad]
      tilt: 0.8
      # sideways bulge of the transfer [m]
      sideways: 0.03
      # nominal motion without the pause [s]
      duration: 8.0
      # duration +- fraction [-]
      duration_variation: 0.15
      # size of the speed changes [-]
      speed_variation: 0.3
      # shortest pause [s]
      pause_min: 0.3
      # longest pause [s] (0: none)
      pause_max: 0.8
      # std of the start position offset [m]
      start_spread: 0.03
      # std of the start rotation offset [rad]
      start_rot_spread: 0.05
      # std of the transfer offset [m]
      spread: 0.025
      # std of the transfer rotation offset [rad]
      rot_spread: 0.06
      # std of the offset at the pouring spot [m]
      pour_spread: 0.003
      # std of the rotation offset while pouring [rad]
      pour_rot_spread: 0.015
      # mean speed between demonstrations [m/s]
      transit_speed: 0.15
      # mean rotation speed between demos [rad/s]
      transit_rot_speed: 0.5
      # still time before a recording starts [s]
      settle: 0.5
      # still time at both ends of a recording [s]
      lead: 0.3
    drawing:
      # mean pressing force into the surface, along its normal [N]
      force_mean: 5.0
      # slow force variation amplitude [N]
      force_variation: 1.0
      # std of a per-demo force offset [N]
      force_offset_spread: 0.3
      # force while touching before/after the motion [N]
      touch_force: 1.0
      # pen distance from the surface between demos [m]
      lift: 0.03
      # time to move onto the surface [s]
      approach: 1.2
      # still time on the surface before recording [s]
      settle: 1.0
      # press force ramp time [s]
      ramp: 0.5
      # still time at both ends of a recording [s]
      lead: 0.2
      # shortest pause [s]
      pause_min: 0.3
      # longest pause [s] (0: none)
      pause_max: 0.8
      # mean speed between demonstrations [m/s]
      transit_speed: 0.15
      # mean rotation speed between demos [rad/s]
      transit_rot_speed: 0.5
      # x of the board surface [m]
      board_x: 0.55
      # maze segments drawn [-]
      segments: 5
      # mean drawing speed at mean corridor width [m/s]
      speed: 0.06
      # segment speed +- fraction [-]
      speed_variation: 0.2
      # corner offset std / half corridor width [-]
      spread_fraction: 0.3
      # segment bulge / half corridor width [-]
      wobble: 0.1
      # std of the start offset on the board [m]
      start_spread: 0.0015
      # pen tilt variation amplitude [rad]
      rot_spread: 0.02
    drawing_tilted:
      # mean pressing force into the surface, along its normal [N]
      force_mean: 5.0
      # slow force variation amplitude [N]
      force_variation: 1.0
      # std of a per-demo force offset [N]
      force_offset_spread: 0.3
      # force while touching before/after the motion [N]
      touch_force: 1.0
      # pen distance from the surface between demos [m]
      lift: 0.03
      # time to move onto the surface [s]
      approach: 1.2
      # still time on the surface before recording [s]
      settle: 1.0
      # press force ramp time [s]
      ramp: 0.5
      # still time at both ends of a recording [s]
      lead: 0.2
      # shortest pause [s]
      pause_min: 0.3
      # longest pause [s] (0: none)
      pause_max: 0.8
      # mean speed between demonstrations [m/s]
      transit_speed: 0.15
      # mean rotation speed between demos [rad/s]
      transit_rot_speed: 0.5
      # x of the board surface [m]
      board_x: 0.55
      # maze segments drawn [-]
      segments: 5
      # mean drawing speed at mean corridor width [m/s]
      speed: 0.06
      # segment speed +- fraction [-]
      speed_variation: 0.2
      # corner offset std / half corridor width [-]
      spread_fraction: 0.3
      # segment bulge / half corridor width [-]
      wobble: 0.1
      # std of the start offset on the board [m]
      start_spread: 0.0015
      # pen tilt variation amplitude [rad]
      rot_spread: 0.02
      # board tilt about base y, then about base z, about the maze centre on the
      # surface [deg], 2 values
      board_tilt: [30.0, 20.0]
    wiping:
      # mean pressing force into the surface, along its normal [N]
      force_mean: 5.0
      # slow force variation amplitude [N]
      force_variation: 1.0
      # std of a per-demo force offset [N]
      force_offset_spread: 0.3
      # force while touching before/after the motion [N]
      touch_force: 1.0
      # pen distance from the surface between demos [m]
      lift: 0.03
      # time to move onto the surface [s]
      approach: 1.2
      # still time on the surface before recording [s]
      settle: 1.0
      # press force ramp time [s]
      ramp: 0.5
      # still time at both ends of a recording [s]
      lead: 0.2
      # shortest pause at a turn [s]
      pause_min: 0.2
      # longest pause at a turn [s] (0: none)
      pause_max: 0.5
      # mean speed between demonstrations [m/s]
      transit_speed: 0.15
      # mean rotation speed between demos [rad/s]
      transit_rot_speed: 0.5
      # wiping arc: surface angles above the front of the cylinder, from and to
      # [deg], 2 values
      arc_deg: [5.0, 45.0]
      # y of the stroke on the cylinder [m]
      y: 0.0
      # passes along the arc (1: up, 2: up and back, ...) [-]
      strokes: 2
      # mean wiping speed along the surface [m/s]
      speed: 0.05
      # pass speed +- fraction [-]
      speed_variation: 0.2
      # std of the stroke y offset [m]
      y_spread: 0.008
      # std of the offsets of the arc ends [deg]
      arc_spread: 1.5
