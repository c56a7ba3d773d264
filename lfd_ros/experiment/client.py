"""The orchestrator's side of the ROS graph: service calls, remote parameters, waits, logs.

``lfd-experiment`` drives the nodes only through topics and services, like a user with
``ros2 service call`` would. This module wraps one private-context rclpy node that is
spun in a background thread, with blocking helpers that never wait forever.
"""
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.core.evaluation import resample
from lfd_ros.ros.conversions import pose_from_msg, stamp_to_sec, wrench_from_msg

__all__ = ['ExperimentClient', 'OrchestrationError', 'SetpointLog']


class OrchestrationError(RuntimeError):
    """A phase of the protocol failed (message says which and where the logs are)."""


class SetpointLog:
    """Thread-safe log of the playback setpoints (pose and wrench, stamped in sim time)."""

    def __init__(self):
        self.lock = threading.Lock()
        self.clear()

    def clear(self):
        with self.lock:
            self.pose_t, self.pos, self.quat = [], [], []
            self.wrench_t, self.wrench = [], []

    def add_pose(self, msg):
        try:
            p, q = pose_from_msg(msg)
        except ValueError:
            return
        with self.lock:
            self.pose_t.append(stamp_to_sec(msg.header.stamp))
            self.pos.append(p)
            self.quat.append(q)

    def add_wrench(self, msg):
        try:
            w = wrench_from_msg(msg)
        except ValueError:
            return
        with self.lock:
            self.wrench_t.append(stamp_to_sec(msg.header.stamp))
            self.wrench.append(w)

    def arrays(self):
        """(t (n,), position (n,3), quaternion (n,4), wrench (n,6) on the pose stamps)."""
        with self.lock:
            t = np.array(self.pose_t)
            pos, quat = np.array(self.pos).reshape(-1, 3), np.array(self.quat).reshape(-1, 4)
            wt, w = np.array(self.wrench_t), np.array(self.wrench).reshape(-1, 6)
        order = np.argsort(t, kind='stable')
        t, pos, quat = t[order], pos[order], quat[order]
        if len(wt):
            o = np.argsort(wt, kind='stable')
            wt, w = wt[o], w[o]
            wr = resample(wt, w, t)
        else:
            wr = np.zeros((len(t), 6))
        return t, pos, quat, wr


class ExperimentClient:
    """One rclpy node in its own Context, spun in a daemon thread."""

    def __init__(self, name='lfd_experiment'):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states = {}
        self.setpoints = SetpointLog()
        self._clients = {}
        self._param_clients = {}
        self._sim_time = None
        n = self.node
        for topic in ('/lfd/playback/state', '/demonstrator/state'):
            n.create_subscription(String, topic, self._state_cb(topic), qos.LATCHED)
        n.create_subscription(String, '/lfd/controller/stats', self._state_cb('controller'),
                              qos.LATCHED)
        n.create_subscription(PoseStamped, '/lfd/desired_pose', self.setpoints.add_pose,
                              qos.SETPOINT)
        n.create_subscription(WrenchStamped, '/lfd/desired_wrench', self.setpoints.add_wrench,
                              qos.SETPOINT)
        # simulated time from /clock (the experiment runs it at 200 Hz), not from the 1 kHz
        # /franka/ee_pose: a fifth of the messages, CPU the lockstep pair needs on 2 cores
        n.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown races end the thread quietly
            pass

    def _state_cb(self, key):
        def cb(msg):
            self.states[key] = msg.data
        return cb

    def _on_clock(self, msg):
        self._sim_time = stamp_to_sec(msg.clock)

    # ------------------------------------------------------------------ queries
    def sim_time(self):
        """The latest /clock [s] (simulated time), or None."""
        return self._sim_time

    def wait_for(self, predicate, timeout, what, poll=None):
        """Poll ``predicate()`` every 50 ms (and ``poll()``, e.g. a progress bar, every
        0.5 s); OrchestrationError naming ``what`` on timeout."""
        deadline = time.monotonic() + timeout
        next_poll = 0.0
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            if poll is not None and time.monotonic() >= next_poll:
                poll()
                next_poll = time.monotonic() + 0.5
            time.sleep(0.05)
        raise OrchestrationError(f'timed out after {timeout:.0f} s waiting for {what}')

    def wait_state(self, key, values, timeout, poll=None):
        values = (values,) if isinstance(values, str) else tuple(values)
        return self.wait_for(lambda: self.states.get(key) in values and self.states[key],
                             timeout, f'{key} in {values} (last: {self.states.get(key)!r})',
                             poll=poll)

    def reset_sim_time(self):
        """Forget the last /clock (a new simulation starts its time from 0)."""
        self._sim_time = None

    def wait_for_sim(self, timeout):
        """Wait for the first /clock (it may be 0 in lockstep)."""
        self.wait_for(lambda: self._sim_time is not None, timeout,
                      'lfd_sim to publish /clock')

    def wait_sim_time(self, dt, timeout):
        """Wait until simulated time advanced by ``dt`` [s]."""
        self.wait_for_sim(timeout)
        t0 = self.sim_time()
        self.wait_for(lambda: self.sim_time() >= t0 + dt, timeout,
                      f'{dt} s of simulated time')

    # ------------------------------------------------------------------ actions
    def call(self, service, timeout=30.0, check=True, poll=None):
        """Call a std_srvs/Trigger service; returns its message (raises on failure).

        With ``check=False`` returns ``(success, message)`` instead of raising; ``poll()``
        is called every 0.5 s while the call is under way (a progress bar).
        """
        cli = self._clients.get(service)
        if cli is None:
            cli = self._clients[service] = self.node.create_client(Trigger, service)
        if not cli.wait_for_service(timeout_sec=min(timeout, 30.0)):
            raise OrchestrationError(f'service {service} not available')
        future = cli.call_async(Trigger.Request())
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + timeout
        while not done.wait(0.5 if poll is not None else timeout):
            if time.monotonic() >= deadline:
                raise OrchestrationError(f'service {service} did not answer within '
                                         f'{timeout:.0f} s')
            poll()
        res = future.result()
        if check and not res.success:
            raise OrchestrationError(f'{service} failed: {res.message}')
        return res.message if check else (res.success, res.message)

    def set_params(self, node_name, values, timeout=10.0):
        """Set parameters of a remote node (``{name: value}``); raises if any is refused."""
        pc = self._param_clients.get(node_name)
        if pc is None:
            pc = self._param_clients[node_name] = AsyncParameterClient(self.node, node_name)
        if not pc.wait_for_services(timeout_sec=timeout):
            raise OrchestrationError(f'parameter services of {node_name} not available')
        params = [_parameter(k, v) for k, v in values.items()]
        future = pc.set_parameters(params)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            raise OrchestrationError(f'{node_name}: set_parameters did not answer')
        for p, r in zip(params, future.result().results):
            if not r.successful:
                raise OrchestrationError(f'{node_name}: parameter {p.name} refused: {r.reason}')

    def close(self):
        try:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def _parameter(name, v):
    """rclpy Parameter; lists are DOUBLE_ARRAY (an empty list would be inferred as bytes)."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in v])
    return Parameter(name, value=v)
