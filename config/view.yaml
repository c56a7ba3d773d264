# lfd_view: a live 3D view of the arm (MuJoCo's window), mirrored from its state topics.
# Every parameter of node "view" with its default and description, generated from the
# schema (sim_bridge.nodes.view.PARAMS): do not edit here. To change a default, edit the
# schema and run `python -m lfd_ros.ros.parameters` (test/test_parameters.py checks that
# the two agree). The node does not need this file: pass a params file with only the
# values you change (--params-file).
view:
  ros__parameters:
    # scene of the mirrored simulation (lfd_sim scene)
    scene: empty
    # frames per second the view aims at [Hz]
    rate: 30.0
    # wrench arrow length per N [m/N]
    force_scale: 0.01
    # stiffness ellipsoid radius x lambda [N]
    ellipsoid_scale: 5.0
    # Ctrl + right-drag of a selected arm link moves the person's hand (teach mode)
    drag: true
    # the drag's intent is stamped this far ahead of the newest joint state [s,
    # simulated time]
    lead: 0.02
    # the drag pulls the TCP at most this far [m]
    max_lead: 0.05
    # period of the frames-per-second log line [s]
    stats_period: 5.0
    # the camera looks at this point (base frame) [m]
    camera_lookat: [0.4, 0.0, 0.35]
    # from this far [m]
    camera_distance: 1.8
    # from this azimuth [deg]
    camera_azimuth: 60.0
    # and elevation [deg]
    camera_elevation: -25.0
