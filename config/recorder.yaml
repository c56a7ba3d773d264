# lfd_recorder: record demonstrations (paired pose + wrench at a fixed rate) into rosbag2
# bags.
# Every parameter of node "recorder" with its default and description, generated from the
# schema (lfd_ros.nodes.recorder.PARAMS): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
recorder:
  ros__parameters:
    # root of the demonstration directories; bags go to <demo_dir>/<task>/demo_NNN
    # (NNN = the next free index; never overwritten; ~ is expanded)
    demo_dir: ~/lfd_demos
    # task name: sub-directory of demo_dir and "task" custom data of the bag
    # (lfd-learn takes the selection matrix from it)
    task: watering
    # sample rate of the paired pose + wrench samples [Hz] (thesis 3.1: 100 Hz)
    rate: 100.0
    # rosbag2 storage plugin of new bags
    storage: mcap
    # also record every received pose/wrench message, unpaired, under raw_prefix
    record_raw: true
    # prefix of the raw topics in the bag (raw poses on <raw_prefix>/franka/ee_pose)
    raw_prefix: /raw
    # geometry_msgs/PoseStamped TCP pose to record (frame base; a relative name
    # resolves in the node's namespace); the bag stores it as /<pose_topic>, where
    # lfd-learn reads it
    pose_topic: franka/ee_pose
    # geometry_msgs/WrenchStamped contact wrench to record; stored in the bag as
    # /<wrench_topic>
    wrench_topic: ft_sensor/wrench
    # largest |pose stamp - wrench stamp| [s] of a written pair (the learner's
    # pair_tolerance reads bags with the same)
    max_pair_age: 0.006
    # most wrenches kept for pairing (older than any pairing can use are dropped
    # anyway; at least one sample period of the F/T stream)
    wrench_buffer: 10000
    # wrench of a sample: 'mean' over the sample period centred on the pose stamp
    # (anti-aliased decimation of the F/T stream), or the 'closest' in stamp
    wrench_pairing: mean
    # wall time [s] without a valid pose or wrench before warning that its publisher
    # is gone
    stale_timeout: 0.5
    # on stop / SIGINT / SIGTERM, wall time [s] to wait for queued poses stamped
    # before the stop
    stop_drain_timeout: 0.5
    # above 0: after start the recording begins only once the TCP has moved this far
    # from where it was (ILoSA: 5 mm) [m]; 0 = at start
    start_distance: 0.0
    # above 0: the recording ends by itself once the TCP has stayed within
    # still_radius this long after it began [s, pose stamps]; 0 = only on stop
    stop_when_still: 0.0
    # the ball the TCP stays in to count as still [m]
    still_radius: 0.002
    # start waits up to this long [s, wall time] for the first pose and wrench when
    # none has come yet (a publisher still being discovered), then refuses
    start_timeout: 5.0
