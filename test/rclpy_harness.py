"""Test-side ROS plumbing for topic-level tests: an in-process rclpy node on the domain of a
:class:`lfd_ros.experiment.processes.ProcessGroup`, and a fake simulation publishing /clock, the TCP
pose and the F/T wrench (so node tests need not wait for lfd_sim).

Everything runs on a private rclpy Context, spun in a background thread, and is torn down
by :meth:`RosHarness.close`.
"""
import contextlib
import itertools
import os
import threading
import time

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.experiment.processes import ProcessGroup, pick_domain_id
from lfd_ros.ros.conversions import fill_pose_msg, fill_wrench_msg

NS = 1_000_000_000
_domains = itertools.count(1)


def ns_to_time(t_ns):
    return Time(sec=int(t_ns // NS), nanosec=int(t_ns % NS))


def spin_until_stopped(owner, timeout=0.05):
    """Spin ``owner.executor`` until ``owner._stop`` is set or its context ends (the body of
    a test client's spin thread; an exception while stopping ends it quietly, an entity
    destroyed meanwhile is skipped)."""
    while not owner._stop and owner.context.ok():
        try:
            owner.executor.spin_once(timeout_sec=timeout)
        except InvalidHandle:
            # an entity destroyed by another thread while this one built its wait set (as
            # start_playback's state subscription): the next wait leaves it out. Ending the
            # thread here left the test deaf to every topic (seen on a loaded machine)
            continue
        except Exception:  # noqa: BLE001 - shutting down
            if owner._stop:
                return
            raise


class RosHarness:
    """A test node on ``domain_id`` with helpers to call services and collect messages."""

    def __init__(self, domain_id, name='test_harness'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._clients = {}
        self.lock = threading.Lock()

    def _spin(self):
        spin_until_stopped(self)

    def call(self, service, srv_type=Trigger, request=None, timeout=10.0):
        """Call ``service`` (waiting for it to appear); returns the response or raises."""
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {service} did not appear within {timeout} s')
        fut = client.call_async(request or srv_type.Request())
        deadline = time.monotonic() + timeout
        while not fut.done():
            if time.monotonic() > deadline:
                raise TimeoutError(f'service {service}: no response within {timeout} s')
            time.sleep(0.005)
        return fut.result()

    def start_playback(self, ns='', timeout=30.0,
                       wait_for=('no /clock', 'no /franka/ee_pose', 'subscriber(s) matched')):
        """``<ns>/playback/start``, retried while the fresh node answers that it still
        waits for one of ``wait_for`` (None: retried on any refusal) until ``timeout`` s.

        A reply can be lost when the server has not yet discovered the client's response
        reader (the client only waits for the server's endpoints); the node's latched
        ``lfd/playback/state`` then tells whether the request was taken."""
        from std_msgs.msg import String
        states = []
        sub = self.node.create_subscription(String, f'{ns}/lfd/playback/state',
                                            lambda m: states.append(m.data), qos.LATCHED)
        try:
            self.wait_for_service(f'{ns}/playback/start', timeout=timeout)
            deadline = time.monotonic() + timeout
            lost = False
            while True:
                try:
                    resp = self.call(f'{ns}/playback/start', timeout=10.0)
                except TimeoutError:
                    lost = True
                    if states[-1:] in (['running'], ['done']):
                        return Trigger.Response(success=True, message='started (reply lost)')
                    if time.monotonic() > deadline:
                        raise
                    continue
                if not resp.success and 'already running' in resp.message and lost:
                    return Trigger.Response(success=True, message='started (reply lost)')
                retry = (not resp.success and (wait_for is None
                                               or any(w in resp.message for w in wait_for)))
                if not retry or time.monotonic() > deadline:
                    return resp
                time.sleep(0.05)
        finally:
            self.node.destroy_subscription(sub)

    def wait_for_service(self, service, srv_type=Trigger, timeout=15.0):
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv_type, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {service} did not appear within {timeout} s')

    def set_params(self, node_name, **values):
        """Set parameters of a running node; returns the SetParametersResult list."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request()
        req.parameters = [(Parameter(k, Parameter.Type.DOUBLE_ARRAY, []) if isinstance(v, list)
                           and not v else Parameter(k, value=v)).to_parameter_msg()
                          for k, v in values.items()]
        return self.call(f'/{node_name}/set_parameters', SetParameters, req).results

    def collect(self, msg_type, topic, qos_profile):
        """Subscribe; returns a list that receives (receive_monotonic, msg) tuples."""
        box = []

        def cb(msg):
            with self.lock:
                box.append((time.monotonic(), msg))
        self.node.create_subscription(msg_type, topic, cb, qos_profile)
        return box

    def close(self):
        self._stop = True
        self._thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def linear_pose(t):
    """Known TCP motion: position linear in t [m], rotation about z at 0.3 rad/s (wxyz).

    Linear interpolation and slerp reproduce it exactly, so resampled bags can be checked
    against it to rounding.
    """
    pos = np.array([0.4 + 0.05 * t, -0.1 + 0.02 * t, 0.3 - 0.01 * t])
    half = 0.15 * t
    return pos, np.array([np.cos(half), 0.0, 0.0, np.sin(half)])


class FakeSim:
    """Publishes /clock, /franka/ee_pose and /ft_sensor/wrench at ``rate`` [Hz] from a thread.

    Simulated time starts at ``t0`` [s] and advances by exactly 1/rate per step; steps are
    paced to wall time. The pose at stamp t is :func:`linear_pose` of ``t - t0``; the
    wrench is stamped ``t + wrench_offset`` and carries its own stamp (minus t0) in
    force.x, so the pairing can be checked.
    ``nan_every`` > 0 makes every n-th pose NaN (its stamp recorded in ``nan_stamps``);
    ``pose_fn(t) -> (position, quat wxyz)`` replaces :func:`linear_pose`; with
    ``publish_state`` false only /clock is published.
    """

    def __init__(self, harness, rate=1000.0, t0=100.0, publish_clock=True, wrench_offset=4e-4,
                 nan_every=0, pose_fn=None, publish_state=True):
        node = harness.node
        self.rate = rate
        self.t0 = t0
        self.step_ns = int(round(NS / rate))
        self.t0_ns = int(round(t0 * NS))
        self.k = 0
        self.wrench_offset_ns = int(round(wrench_offset * NS))
        self.nan_every = nan_every
        self.nan_stamps = []
        self.publish_clock = publish_clock
        self.publish_state = publish_state
        self.pose_fn = pose_fn or linear_pose
        self.paused = threading.Event()   # time stands still, nothing published
        self.silent = threading.Event()   # time goes on, nothing published (dead driver)
        self._stop = threading.Event()
        self.pub_clock = node.create_publisher(Clock, '/clock', qos.CLOCK)
        self.pub_pose = node.create_publisher(PoseStamped, '/franka/ee_pose', qos.STATE)
        self.pub_wrench = node.create_publisher(WrenchStamped, '/ft_sensor/wrench', qos.STATE)
        self._thread = None

    @property
    def now_ns(self):
        return self.t0_ns + self.k * self.step_ns

    @property
    def now(self):
        return self.now_ns / NS

    def start(self):
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self):
        clock, pose, wrench = Clock(), PoseStamped(), WrenchStamped()
        pose.header.frame_id = wrench.header.frame_id = 'base'
        period = 1.0 / self.rate
        t_wall = time.monotonic()
        while not self._stop.is_set():
            t_wall += period
            delay = t_wall - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.05:
                t_wall = time.monotonic()  # far behind: do not burst
            if self.paused.is_set():
                continue  # a dead publisher: neither time nor data
            self.k += 1
            if self.silent.is_set():
                continue
            t_ns = self.now_ns
            if self.publish_clock:
                clock.clock = ns_to_time(t_ns)
                self.pub_clock.publish(clock)
            if not self.publish_state:
                continue
            pos, quat = self.pose_fn((t_ns - self.t0_ns) / NS)
            if self.nan_every and self.k % self.nan_every == 0:
                pos = pos * np.nan
                self.nan_stamps.append(t_ns)
            pose.header.stamp = ns_to_time(t_ns)
            fill_pose_msg(pose, pos, quat)
            self.pub_pose.publish(pose)
            tw = t_ns + self.wrench_offset_ns
            wrench.header.stamp = ns_to_time(tw)
            fill_wrench_msg(wrench, [(tw - self.t0_ns) / NS, 1.0, -2.0, 0.1, 0.2, 0.3])
            self.pub_wrench.publish(wrench)

    def stop(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)


def wait_log(proc, text, timeout):
    """Wait until ``text`` appears in a NodeProcess log; returns the log."""
    deadline = time.monotonic() + timeout
    while True:
        log = proc.log_text()
        if text in log or time.monotonic() > deadline:
            return log
        time.sleep(0.05)


@contextlib.contextmanager
def ros_session():
    """(ProcessGroup, RosHarness, sims) on a fresh ROS domain; a test appends the FakeSims it
    starts to ``sims``. Everything is stopped afterwards, processes by pid."""
    group = ProcessGroup(domain_id=pick_domain_id(os.getpid() * 31 + next(_domains)))
    group.__enter__()
    h = RosHarness(group.domain_id)
    sims = []
    try:
        yield group, h, sims
    finally:
        for sim in sims:
            sim.stop()
        group.__exit__(None, None, None)
        h.close()
