# Teach the simulated arm yourself: lfd_sim (1 kHz wall clock, teach mode: gravity
# compensation and the person's hand), lfd_view (the 3D window: Ctrl + right-drag a
# selected link to guide), lfd_teleop (twists -> the hand), lfd_recorder and
# lfd_learner. Then, in a terminal: lfd_teleop_keyboard (or any Twist device on cmd_vel).
#   lfd-launch teach.launch.yaml task:=my_task scene:=whiteboard
#   ros2 launch lfd_ros teach.launch.yaml task:=my_task        (on a ROS install)
launch:
- arg: {name: task, default: teach, description: "the demonstrations' task name (sub-directory of demo_dir)"}
- arg: {name: scene, default: empty, description: "simulated scene (lfd_ros.tasks: empty, whiteboard, watering, ...)"}
- arg: {name: demo_dir, default: ~/lfd_demos, description: root of the recorded bags}
- arg: {name: model_dir, default: ~/lfd_models, description: where the learned model goes}
- arg: {name: start_distance, default: "0.0", description: "begin a recording once the TCP has moved this far [m] (0: at once)"}
- node:
    pkg: lfd_ros
    exec: lfd_sim
    name: lfd_sim
    param:
    - {name: scene, value: $(var scene)}
    - {name: mode, value: realtime}
    - {name: teach_mode, value: true}
- node:
    pkg: lfd_ros
    exec: lfd_view
    name: view
    param:
    - {name: scene, value: $(var scene)}
- node:
    pkg: lfd_ros
    exec: lfd_teleop
    name: teleop
- node:
    pkg: lfd_ros
    exec: lfd_recorder
    name: recorder
    param:
    - {name: demo_dir, value: $(var demo_dir)}
    - {name: task, value: $(var task)}
    - {name: start_distance, value: $(var start_distance)}
- node:
    pkg: lfd_ros
    exec: lfd_learner
    name: learner
    param:
    - {name: demo_dir, value: $(var demo_dir)}
    - {name: task, value: $(var task)}
    - {name: model_path, value: "$(var model_dir)/{task}.npz"}
