"""lfd_view: a live 3D view of the arm (MuJoCo's window), mirrored from its state topics.

    lfd_view --ros-args -p scene:=whiteboard       # beside lfd_sim (or a real arm)

A separate process, not a window inside lfd_sim: the view (software OpenGL under Xvfb
takes a core) can never slow the 1 kHz simulation, whose loop runs at real-time
priority, and the same view works for the real arm, whose joint states it mirrors the
same way. It loads the scene's MuJoCo model (the one ``lfd_sim`` steps), sets the arm to
the newest ``joint_states`` (serialized, read by name) at ``rate`` and draws, over the
scene (``viewer.user_scn``):

* the measured TCP pose (``franka/ee_pose``) as a frame, the desired pose
  (``lfd/desired_pose``) as a translucent ghost frame;
* the measured wrench (``ft_sensor/wrench``) as an arrow at the TCP (``force_scale``
  m per N);
* the commanded stiffness (``lfd/stiffness``, 6 or 36 values) as an ellipsoid at the TCP:
  axes the eigenvectors of its translational block, radii ``ellipsoid_scale`` / lambda
  (:func:`lfd_ros.core.visual.stiffness_ellipsoid`: long where the arm is compliant);
* the learned mean path (``lfd/mean_path``) while a model plays, and MuJoCo's contact
  points and forces of the mirrored configuration.

Mouse guidance (teach mode): double-click a link of the arm or the tool to select it,
then Ctrl + right-drag. The drag becomes the person's hand: its intent (``hand/pose``
etc., as ``lfd_teleop`` and the scripted teacher send it) pulls the TCP by the drag's
offset, so lfd_sim applies it above the F/T sensor and the sensor measures only contact.
MuJoCo's own perturbation (``xfrc_applied``, cleared by the passive viewer at every
sync) acts only on this mirror, which is never stepped.

Frames per second and the view's state go to the log every ``stats_period`` s.
"""
import os
import threading
import time

import numpy as np

from lfd_ros.core.config import ParamSpec

__all__ = ['main', 'PARAMS', 'NODE', 'drag_intent']

NODE = 'view'
PARAMS_SOURCE = 'sim_bridge.nodes.view.PARAMS'
_NS = 1_000_000_000

PARAMS = {
    'scene': ParamSpec('empty', 'scene of the mirrored simulation (lfd_sim scene)'),
    'rate': ParamSpec(30.0, 'frames per second the view aims at [Hz]', 1.0, 240.0),
    'force_scale': ParamSpec(0.01, 'wrench arrow length per N [m/N]', 0.0, 1.0),
    'ellipsoid_scale': ParamSpec(5.0, 'stiffness ellipsoid radius x lambda [N]',
                                 0.0, 1e4),
    'drag': ParamSpec(True, 'Ctrl + right-drag of a selected arm link moves the '
                      "person's hand (teach mode)"),
    'lead': ParamSpec(0.02, "the drag's intent is stamped this far ahead of the newest "
                      'joint state [s, simulated time]', 0.0, 1.0),
    'max_lead': ParamSpec(0.05, 'the drag pulls the TCP at most this far [m]',
                          0.0, 1.0),
    'stats_period': ParamSpec(5.0, 'period of the frames-per-second log line [s]',
                              0.1, 3600.0),
    'camera_lookat': ParamSpec([0.4, 0.0, 0.35], 'the camera looks at this point '
                               '(base frame) [m]', size=3),
    'camera_distance': ParamSpec(1.8, 'from this far [m]', 0.05, 100.0),
    'camera_azimuth': ParamSpec(60.0, 'from this azimuth [deg]', -360.0, 360.0),
    'camera_elevation': ParamSpec(-25.0, 'and elevation [deg]', -90.0, 90.0),
}


def drag_intent(tcp_position, grab_point, drag_point, max_lead):
    """Target [m] of the hand for a mouse drag: the TCP moved by the drag's offset (the
    point of the link where it was grabbed -> where the mouse holds it now), at most
    ``max_lead`` from the TCP."""
    d = np.asarray(drag_point, float) - np.asarray(grab_point, float)
    n = float(np.linalg.norm(d))
    if n > max_lead > 0.0:
        d *= max_lead / n
    return np.asarray(tcp_position, float) + d


class _Latest:
    """The newest inputs, written by the ROS thread, read by the drawing loop."""

    def __init__(self):
        self.lock = threading.Lock()
        self.q = None
        self.stamp_ns = None
        self.ee = None            # (position, quaternion)
        self.desired = None
        self.wrench = None
        self.k3 = None
        self.path = None          # (n, 3)


def _frame(scn, pos, quat, length, width, alpha):
    import mujoco
    from lfd_ros.core import quaternion as Q
    rot = Q.matrix_from_quat(np.asarray(quat, float))
    for a, rgb in enumerate(((1, 0, 0), (0, 0.8, 0), (0, 0.3, 1))):
        _connector(scn, mujoco.mjtGeom.mjGEOM_ARROW, width, pos, pos + length * rot[:, a],
                   (*rgb, alpha))


def _connector(scn, kind, width, a, b, rgba):
    import mujoco
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))
    scn.ngeom += 1


def _ellipsoid(scn, pos, quat, radii, rgba):
    import mujoco
    from lfd_ros.core import quaternion as Q
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ELLIPSOID, np.asarray(radii, float),
                        np.asarray(pos, float), Q.matrix_from_quat(quat).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    scn.ngeom += 1


def draw_overlays(scn, latest, p):
    """The overlays of the newest inputs into ``scn`` (a viewer's ``user_scn``)."""
    import mujoco
    from lfd_ros.core.visual import stiffness_ellipsoid
    scn.ngeom = 0
    with latest.lock:
        ee, desired, wrench, k3, path = (latest.ee, latest.desired, latest.wrench,
                                         latest.k3, latest.path)
    if path is not None:
        step = max(1, len(path) // 300)
        pts = path[::step]
        for a, b in zip(pts[:-1], pts[1:]):
            _connector(scn, mujoco.mjtGeom.mjGEOM_LINE, 3.0, a, b, (0.1, 0.4, 1.0, 1.0))
    if desired is not None:
        _frame(scn, desired[0], desired[1], 0.08, 0.006, 0.5)
    if ee is not None:
        _frame(scn, ee[0], ee[1], 0.06, 0.004, 1.0)
        if wrench is not None and np.linalg.norm(wrench[:3]) > 1e-3:
            _connector(scn, mujoco.mjtGeom.mjGEOM_ARROW, 0.006, ee[0],
                       ee[0] + p['force_scale'] * wrench[:3], (0.9, 0.1, 0.1, 1.0))
        if k3 is not None:
            q, r = stiffness_ellipsoid(k3, p['ellipsoid_scale'])
            _ellipsoid(scn, ee[0], q, r, (1.0, 0.6, 0.0, 0.5))


class ViewNode:
    """The ROS side: subscriptions into :class:`_Latest`, the drag's intent out."""

    def __init__(self, latest):
        import rclpy
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from nav_msgs.msg import Path
        from rclpy.experimental import EventsExecutor
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from lfd_ros.core.robot_model import JOINT_NAMES
        from lfd_ros.ros import qos
        from lfd_ros.ros.cdr import read_wrench_stamped
        from lfd_ros.ros.conversions import LatestPose, pose_from_msg
        from lfd_ros.ros.joint_input import JointStateInput
        from lfd_ros.ros.parameters import declare_parameters
        rclpy.init()
        self.node = n = rclpy.create_node(NODE)
        self.p = declare_parameters(n, PARAMS)
        self.latest = latest
        log = n.get_logger()
        joints = JointStateInput(JOINT_NAMES)
        ee = LatestPose('franka/ee_pose', log)

        def on_js(data):
            try:
                t = joints.read(data)
            except ValueError as exc:
                log.warning(f'joint_states: {exc}', throttle_duration_sec=1.0)
                return
            with latest.lock:
                latest.q = joints.q.copy()
                latest.stamp_ns = int(round(t * _NS))

        def on_ee(data):
            if ee(data):
                with latest.lock:
                    latest.ee = (ee.position, ee.quaternion)

        def on_desired(msg):
            try:
                pose = pose_from_msg(msg)
            except ValueError:
                return
            with latest.lock:
                latest.desired = pose

        def on_wrench(data):
            try:
                w = np.array(read_wrench_stamped(data)[3], float)
            except (ValueError, TypeError):
                return
            if np.isfinite(w).all():
                with latest.lock:
                    latest.wrench = w

        def on_k(msg):
            k = np.asarray(msg.data, float)
            if k.size == 6:
                k3 = np.diag(k[:3])
            elif k.size == 36:
                k3 = k.reshape(6, 6)[:3, :3]
            else:
                return
            if np.isfinite(k3).all():
                with latest.lock:
                    latest.k3 = k3

        def on_path(msg):
            pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                            for p in msg.poses])
            with latest.lock:
                latest.path = pts if len(pts) > 1 else None
        n.create_subscription(JointState, 'joint_states', on_js, qos.STATE, raw=True)
        n.create_subscription(PoseStamped, 'franka/ee_pose', on_ee, qos.STATE, raw=True)
        n.create_subscription(PoseStamped, 'lfd/desired_pose', on_desired, qos.SETPOINT)
        n.create_subscription(WrenchStamped, 'ft_sensor/wrench', on_wrench, qos.STATE,
                              raw=True)
        n.create_subscription(Float64MultiArray, 'lfd/stiffness', on_k, qos.SETPOINT)
        n.create_subscription(Path, 'lfd/mean_path', on_path, qos.LATCHED)
        from lfd_ros.ros.hand_intent import HandIntentWriter
        self.intent = HandIntentWriter(n, 'base')
        self.executor = EventsExecutor()
        self.executor.add_node(n)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        import rclpy
        while not self._stop and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def hand(self, target, quat):
        """Stream the drag's intent (``target`` None: let go)."""
        if target is None:
            if self.intent.engaged:
                self.intent.engage(False)
            return
        with self.latest.lock:
            stamp = self.latest.stamp_ns
        if stamp is None:
            return
        self.intent.engage(True)
        # zero twist (the drag is a position, not a speed), zero press (guiding)
        self.intent.send(stamp + int(self.p['lead'] * _NS), target, quat)

    def close(self):
        import rclpy
        self.hand(None, None)
        self._stop = True
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()


def run(view, sim, viewer, latest, should_stop):
    """The drawing loop: mirror, overlays, drag, sync, at ``rate``; logs frames/s."""
    import mujoco
    p = view.p
    m, d = sim.model, sim.data
    arm = {i for i in range(m.nbody) if m.body(i).name.startswith('panda_link')
           or m.body(i).name in ('flange', 'ft_sensor', 'tool', 'tcp')}
    period = 1.0 / p['rate']
    log = view.node.get_logger()
    frames, t_stats = 0, time.monotonic()
    while viewer.is_running() and not should_stop():
        t0 = time.monotonic()
        with latest.lock:
            q = latest.q
        with viewer.lock():
            if q is not None:
                d.qpos[:7] = q
                d.qvel[:] = 0.0
            mujoco.mj_forward(m, d)
            draw_overlays(viewer.user_scn, latest, p)
            pert = viewer.perturb
            target = None
            if p['drag'] and (pert.active & mujoco.mjtPertBit.mjPERT_TRANSLATE) and \
                    pert.select in arm:
                b = pert.select
                grab = d.xpos[b] + d.xmat[b].reshape(3, 3) @ pert.localpos
                tcp = d.site_xpos[sim.tcp_site_id].copy()
                target = drag_intent(tcp, grab, pert.refpos, p['max_lead'])
            quat = sim.tcp_quaternion()
        view.hand(target, quat)
        viewer.sync()
        frames += 1
        now = time.monotonic()
        if now - t_stats >= p['stats_period']:
            log.info(f'view: {frames / (now - t_stats):.1f} frames/s'
                     + (' (dragging)' if target is not None else ''))
            frames, t_stats = 0, now
        time.sleep(max(0.0, period - (time.monotonic() - t0)))


def main(args=None):
    import signal
    import mujoco.viewer
    from sim_bridge.sim.simulation import Simulation
    latest = _Latest()
    view = ViewNode(latest)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        if not (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
            view.node.get_logger().fatal(
                'cannot start: no display (DISPLAY is not set): run it on a desktop, over '
                'ssh -X, or under Xvfb (xvfb-run lfd_view)')
            return 2
        sim = Simulation(view.p['scene'])
        viewer = mujoco.viewer.launch_passive(sim.model, sim.data, show_left_ui=False,
                                              show_right_ui=False)
        with viewer.lock():
            viewer.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True
            viewer.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = True
            p = view.p
            viewer.cam.lookat[:] = p['camera_lookat']
            viewer.cam.distance = p['camera_distance']
            viewer.cam.azimuth, viewer.cam.elevation = p['camera_azimuth'], p['camera_elevation']
        view.node.get_logger().info(f"view: scene {view.p['scene']}, drawing at up to "
                                    f"{view.p['rate']:g} Hz; Ctrl + right-drag a selected "
                                    'link to guide (teach mode)')
        run(view, sim, viewer, latest, stop.is_set)
        viewer.close()
    finally:
        view.close()
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
