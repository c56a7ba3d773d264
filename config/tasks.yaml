# The task definitions shared by every node: which tool is on the flange (the controller's
# Pinocchio model and the simulation must agree on it), which scene, and the selection
# matrix S of (25): 1 = force-controlled axis, 0 = impedance-controlled, order
# (x, y, z, rx, ry, rz) in the base frame. A learned model stores its task's S, so
# playback and the controller agree.
tasks:
  ros__parameters:
    watering:
      tool: watering_can
      scene: watering
      selection: [0, 0, 0, 0, 0, 0]
    drawing:
      tool: pen
      scene: whiteboard
      selection: [1, 0, 0, 0, 0, 0]
    orientation:
      tool: none
      scene: empty
      selection: [0, 0, 0, 0, 0, 0]
