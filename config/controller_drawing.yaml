# lfd_controller overrides for the drawing task (whiteboard scene): S = diag(1,0,0,0,0,0)
# from config/tasks.yaml and PI force feedback (26) tuned on the simulated whiteboard
# (lfd_sim scene whiteboard, pen tool): see test/test_controller_mujoco.py and
# test/test_controller_topics.py for the measured force errors with and without it.
#   lfd_controller --ros-args --params-file config/controller.yaml \
#                             --params-file config/controller_drawing.yaml
controller:
  ros__parameters:
    task: drawing
    # no joint friction feed-forward in contact: it follows the commanded torque, and
    # against a surface that blocks the motion (where real friction does not oppose) it adds
    # ~2 N to the pressing force; the force loop handles the friction instead (measured in
    # test_controller_mujoco: feed-forward-only static force 7.0 N instead of 2.5 N, impact
    # peak 31 N instead of 9.5 N; with feedback both give the desired force)
    friction_compensation: 0.0
    # damping along the pressing axis: limits the approach speed to the board
    # (F_d / d = 5 N / 60 Ns/m = 8 cm/s) and so the impact force
    force_damping: [60.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    force_feedback:
      kp: [1.5, 0.0, 0.0, 0.0, 0.0, 0.0]
      ki: [60.0, 0.0, 0.0, 0.0, 0.0, 0.0]
      integral_limit: [5.0, 5.0, 5.0, 0.5, 0.5, 0.5]
      contact_threshold: [1.0, 1.0, 1.0, 0.05, 0.05, 0.05]
      filter_cutoff: 10.0
