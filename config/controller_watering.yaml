# lfd_controller overrides for the watering task (lfd_ros.tasks 'watering', layered over
# config/controller.yaml by lfd-experiment): the demonstrated pour turns the can at up to
# 1.6 rad/s, which drives joint 4 to about 94 % and joint 6 to about 81 % of their velocity
# limits (inverse kinematics of the learned rollout). The defaults, meant for a person
# near the arm (docs/safety.md), would slow it: a 1.0 rad/s reference and joint braking
# from 60 % of the limits. This task keeps the pose-error clip, the force and stiffness
# clamps and the joint position repulsion, with a 2.0 rad/s reference and no joint braking.
#   lfd_controller --ros-args --params-file config/controller_watering.yaml
controller:
  ros__parameters:
    limits:
      max_angular_speed: 2.0
      joint_velocity_damping: 0.0
