# lfd_controller on a real Franka (FR3; FER/Panda: change the joint names) under
# franka_ros2 (jazzy), torque path: franka_ros2's joint states in, joint torques out to a
# ros2_control JointGroupEffortController. Pass it with --params-file (after a task overlay
# such as controller_drawing.yaml); every other parameter keeps its default
# (config/controller.yaml). Setup and the controller to add to franka_ros2: docs/crisp.md
# ("franka_ros2 profile").
#   lfd_controller --ros-args --params-file config/franka_ros2.yaml -p task:=watering
controller:
  ros__parameters:
    # franka_ros2's joint_state_broadcaster is remapped to franka/joint_states (1 kHz,
    # stamped with the controller manager's time); /joint_states is a 30 Hz restamped merge
    # with the gripper and must not drive the loop
    joint_state_topic: franka/joint_states
    # the tick as a C thread on rcl (docs/realtime.md): the 1 kHz loop without Python on
    # the way; auto runs the Python tick, with a warning, where it was not built
    tick_backend: auto
    # <arm_prefix><robot_type>_joint1..7 (fer_joint* on a FER); read by name, a state
    # without these names is rejected and logged
    joint_names: [fr3_joint1, fr3_joint2, fr3_joint3, fr3_joint4, fr3_joint5, fr3_joint6,
                  fr3_joint7]
    # effort_controllers/JointGroupEffortController named lfd_effort_controller, claiming
    # fr3_joint1..7/effort. It holds the last command while no new one comes: lfd_controller's
    # watchdog covers the setpoints, the arm's reflexes (and the user stop) cover a dead
    # lfd_controller
    command_topic: lfd_effort_controller/commands
    # libfranka adds its own gravity model (arm + the end-effector load set in Desk: enter
    # the tool's mass, centre of mass and inertia there); the commanded torque, which the
    # saturation and rate limit act on, then excludes g(q)
    gravity_compensation: false
    # the arm compensates its joint friction itself
    friction_compensation: 0.0
    # real time: the tick thread SCHED_FIFO below the controller manager's loop (98 in
    # franka_bringup) and above the robot state broadcaster's publisher thread (50);
    # needs rtprio and memlock granted (README "Real-time"); pin it away from the
    # controller manager with cpu_affinity on a machine with cores to spare
    thread_priority: 80
    lock_memory: true
    cpu_affinity: []
    # the arm runs on the wall clock: warn when more than 1 % of the periods are missed
    overrun_warning_fraction: 0.01

# lfd_robot_adapter for the same arm with a Bota SensONE (bota_driver_ros2): joint states
# from franka_ros2, the raw readings from the driver; pass this file to the adapter too.
#   lfd_robot_adapter --ros-args --params-file config/franka_ros2.yaml -p tool:=pen \
#     -p calibration_file:=~/.lfd_ros/ft_calibration_pen.yaml
robot_adapter:
  ros__parameters:
    joint_states_topic: franka/joint_states
    joint_names: [fr3_joint1, fr3_joint2, fr3_joint3, fr3_joint4, fr3_joint5, fr3_joint6,
                  fr3_joint7]
    # bota_driver_ros2 (node bota_driver_node); the older rokubimini driver publishes on
    # bus0/ft_sensor0/ft_sensor_readings/wrench (the default)
    raw_wrench_topic: bota_driver_node/wrench
    sensor_frame_id: bota_driver_node_wrench
    # the sensor's axes as mounted on the flange adapter: measure them (push the tool
    # along the flange's x and watch which axis reads it) and set the rotation here
    sensor_mounting: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    # the driver's sign convention: verify with lfd-check-robot (a hanging tool must read
    # its weight along gravity in the sensor frame; lfd-ft-calibrate refuses a negative mass)
    sensor_sign: on_sensor
