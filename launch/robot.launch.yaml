# The real arm (franka_ros2 and the Bota driver running): lfd_robot_adapter (TCP pose,
# compensated wrench), lfd_controller (torques to the effort controller) and
# lfd_playback, configured by config/franka_ros2.yaml. Run lfd-check-robot first.
#   lfd-launch robot.launch.yaml tool:=pen calibration:=~/.lfd_ros/ft_calibration_pen.yaml
#       model:=~/lfd_models/drawing.npz task:=drawing
launch:
- arg: {name: model, description: the model file to play}
- arg: {name: tool, default: pen, description: the tool on the sensor (robot_model.TOOLS)}
- arg: {name: calibration, description: the payload calibration from lfd-ft-calibrate}
- arg: {name: task, default: "", description: "registered task for the controller's tool and S"}
- node:
    pkg: lfd_ros
    exec: lfd_robot_adapter
    name: robot_adapter
    param:
    - {from: $(find-pkg-share lfd_ros)/config/franka_ros2.yaml}
    - {name: tool, value: $(var tool)}
    - {name: calibration_file, value: $(var calibration)}
- node:
    pkg: lfd_ros
    exec: lfd_controller
    name: controller
    param:
    - {from: $(find-pkg-share lfd_ros)/config/controller.yaml}
    - {from: $(find-pkg-share lfd_ros)/config/franka_ros2.yaml}
    - {name: task, value: $(var task)}
- node:
    pkg: lfd_ros
    exec: lfd_playback
    name: playback
    param:
    - {name: model_path, value: $(var model)}
