# Reproduce a learned model on the simulated arm: lfd_sim (1 kHz wall clock), lfd_view,
# lfd_controller (hybrid force / variable impedance, config/controller.yaml) and
# lfd_playback (the DMP).
# Start the motion with: ros2 service call /playback/start std_srvs/srv/Trigger (or the
# keyboard's p).
#   lfd-launch reproduce.launch.yaml model:=~/lfd_models/teach.npz
launch:
- arg: {name: model, default: ~/lfd_models/teach.npz, description: the model file (lfd_learner / lfd-learn)}
- arg: {name: scene, default: empty, description: simulated scene}
- arg: {name: task, default: "", description: "registered task for the controller's tool and S ('' = none)"}
- node:
    pkg: lfd_ros
    exec: lfd_sim
    name: lfd_sim
    param:
    - {name: scene, value: $(var scene)}
    - {name: mode, value: realtime}
- node:
    pkg: lfd_ros
    exec: lfd_view
    name: view
    param:
    - {name: scene, value: $(var scene)}
    - {name: drag, value: false}
- node:
    pkg: lfd_ros
    exec: lfd_controller
    name: controller
    param:
    - {from: $(find-pkg-share lfd_ros)/config/controller.yaml}
    - {name: task, value: $(var task)}
- node:
    pkg: lfd_ros
    exec: lfd_playback
    name: playback
    param:
    - {name: model_path, value: $(var model)}
