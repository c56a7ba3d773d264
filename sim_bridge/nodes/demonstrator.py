"""lfd_demonstrator: the scripted person who teaches the simulated arm (sim only).

    lfd_sim --ros-args -p scene:=watering -p mode:=lockstep &
    lfd_recorder --ros-args -p demo_dir:=/tmp/demos -p task:=watering &
    lfd_demonstrator --ros-args -p task:=watering -p n_demos:=5

A *session* is N demonstrations of the task (its registry entry in :mod:`lfd_ros.tasks`
names the plan, e.g. one of :mod:`sim_bridge.teacher.plans`; the plan's fields are this
node's ``<task>.<field>`` parameters, :func:`task_params`): the node sets
``teach_mode`` of ``lfd_sim`` (gravity compensation; ``manage_teach_mode``), calls
``sim/reset`` (``reset_sim_first``), plans the whole session as a time-sampled hand
target from the arm's pose, and then guides the arm with ``sim/hand_wrench``
(:mod:`sim_bridge.teacher.hand`: a compliant spring-damper hand, plus pressing for drawing
along the task's press axis, or along the plan's ``press_direction``, a tilted or curved
surface's normal, with the F/T force projected on it as the felt force),
calling ``recorder/start`` before and ``recorder/stop`` after each demonstration. At the
end it stops guiding and switches ``teach_mode`` off again, so the arm is ready for
reproduction by lfd_controller.

Interfaces (relative names, remappable)
---------------------------------------
Subscribes ``franka/ee_pose`` (PoseStamped: the state it answers) and ``ft_sensor/wrench``
(WrenchStamped: the felt contact force). Publishes ``sim/hand_wrench`` (WrenchStamped,
stamped with the state it answers, ``frame_id`` axes, at the TCP) and, latched,
``demonstrator/state`` (std_msgs/String): ``idle``, ``demonstrating k/N`` (k counts from 1,
from the move to demonstration k's start pose on), ``done``, or ``error: <reason>``.
Service ``demonstrator/run`` (std_srvs/Trigger): runs a session and answers when it is
done (``busy`` if one is running); ``auto_start`` runs one at start-up.

The loop
--------
Each new ``franka/ee_pose`` (one per simulation step) is answered with exactly one hand
wrench, computed from the plan sample at the pose's stamp (simulated time since the
session began) and the TCP velocity by backward differences of the stamped poses. In
lockstep teach mode the simulation steps once per hand wrench, so the demonstrator is
the loop's controller: a re-published state (the sim's watchdog, same stamp) is not
answered twice. The callback is lean (preallocated message, scalar math); the session
runs in its own thread and never blocks the callback. With ``pause_during_calls`` the
callback withholds the answer to the state at which a service call is due until the call
returned, so in lockstep a recording starts and stops at a deterministic simulated time;
the simulated motion of a session is then bitwise reproducible for a seed (checked on
the raw poses of two runs). A recorder starved of CPU may still drop a few best-effort
messages (its log counts the gaps). With a realtime sim set pause_during_calls false.

MuJoCo's contact lets a *sliding* frictional contact make and break every few steps (the
normal force alternates between near zero and well above its mean; a sphere on a plane
does it too);
lfd_sim's F/T sensor low-pass (like the real sensor's) smooths that, and the hand, which
presses with the demanded force on average, integrates a low-passed felt force.
"""
import json
import math
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import ParamSpec, declare_parameters
from lfd_ros.tasks import get_task, task_names
from sim_bridge.teacher import plans
from sim_bridge.teacher.hand import HandGains, PoseDifferentiator, TeacherHand

__all__ = ['Demonstrator', 'PARAMS', 'main', 'task_params', 'task_from_params',
           'hand_gains_from_params']

NODE = 'demonstrator'
_NS = 1_000_000_000

_HAND = HandGains()


# The task parameters ('task' and every task's plan parameters '<task>.<field>') come from
# the task registry: task_params().
PARAMS = {
    'n_demos': ParamSpec(5, 'demonstrations per session (the thesis: five) [-]', 1, 1000),
    'seed': ParamSpec(0, 'seed: demonstration k draws from default_rng([seed, k])',
                      0, 2 ** 31 - 1),
    'auto_start': ParamSpec(True, 'run a session at start-up (else wait for '
                            'demonstrator/run)'),
    'record': ParamSpec(True, 'call the recorder services around each demonstration'),
    'recorder_start_service': ParamSpec('recorder/start', 'std_srvs/Trigger that starts a '
                                        'recording (relative: in this node\'s namespace)'),
    'recorder_stop_service': ParamSpec('recorder/stop', 'std_srvs/Trigger that stops (and '
                                       'closes) a recording'),
    'reset_sim_first': ParamSpec(True, 'call sim_reset_service before a session (start from '
                                 'the scene\'s HOME_Q)'),
    'sim_reset_service': ParamSpec('sim/reset', 'std_srvs/Trigger that puts the arm back at '
                                   'its initial q'),
    'manage_teach_mode': ParamSpec(True, "set sim_node's teach_mode true for a session, "
                                   'false after'),
    'sim_node': ParamSpec('lfd_sim', 'name of the simulation node (teach_mode owner; '
                          'relative: in this node\'s namespace)'),
    'pause_during_calls': ParamSpec(True, 'lockstep: withhold the answer while a service '
                                    'call is pending (determinism; false with a realtime '
                                    'sim)'),
    'service_timeout': ParamSpec(10.0, 'wall time for a service to appear and to answer [s]',
                                 0.1, 600.0),
    'state_timeout': ParamSpec(5.0, 'wall time without a new ee_pose before a session fails '
                               '[s]', 0.1, 600.0),
    'frame_id': ParamSpec('base', 'frame_id of the hand wrench (axes of the sim base)'),
    'hand.k_pos': ParamSpec(_HAND.k_pos, 'hand stiffness [N/m] (a person\'s arm: a few '
                            'hundred to ~1000 N/m)', 0.0, 1e5),
    'hand.d_pos': ParamSpec(_HAND.d_pos, 'hand damping [N s/m]', 0.0, 1e4),
    'hand.k_rot': ParamSpec(_HAND.k_rot, 'hand rotational stiffness [Nm/rad]', 0.0, 1e4),
    'hand.d_rot': ParamSpec(_HAND.d_rot, 'hand rotational damping [Nm s/rad]', 0.0, 1e3),
    'hand.ki_pos': ParamSpec(_HAND.ki_pos, 'integral gain on the position error (slow '
                             'visual correction of offsets) [N/(m s)]', 0.0, 1e6),
    'hand.position_integral_limit': ParamSpec(_HAND.position_integral_limit,
                                              'clamp of the position integral [N]', 0.0, 1e3),
    'hand.force_ki': ParamSpec(_HAND.force_ki, 'integral gain on the felt press-force error '
                               '[1/s]', 0.0, 1e4),
    'hand.force_filter_time': ParamSpec(_HAND.force_filter_time, 'time constant of the felt '
                                        'contact force [s]', 0.0, 10.0),
    'hand.force_integral_limit': ParamSpec(_HAND.force_integral_limit,
                                           'clamp of the force integral [N]', 0.0, 1e3),
    'hand.contact_threshold': ParamSpec(_HAND.contact_threshold, 'felt force that counts as '
                                        'contact (the force integral runs) [N]', 0.0, 100.0),
    'hand.max_force': ParamSpec(_HAND.max_force, 'per-component clip of the hand force [N]',
                                0.0, 1e4),
    'hand.max_torque': ParamSpec(_HAND.max_torque, 'per-component clip of the hand torque '
                                 '[Nm]', 0.0, 1e3),
}


def node_params():
    """The node's whole schema: :data:`PARAMS` and the registry's task parameters."""
    return {**PARAMS, **task_params()}


def task_params():
    """The task parameters, from the task registry: ``task`` (one of the registered tasks
    with a demonstrator plan) and, for each of them, its plan's parameters
    ``<task>.<field>`` (default, description and range of the plan field:
    :meth:`lfd_ros.tasks.Task.plan_parameters`). Tuples become double arrays."""
    names = tuple(n for n in task_names() if get_task(n).plan is not None)
    specs = {'task': ParamSpec(names[0] if names else '', 'task to demonstrate (a '
                               'registered task with a plan)', choices=names)}
    for name in names:
        for field, pp in get_task(name).plan_parameters().items():
            default = [float(x) for x in pp.default] if isinstance(pp.default, tuple) \
                else pp.default
            specs[f'{name}.{field}'] = ParamSpec(default, pp.description, pp.low, pp.high)
    return specs


def task_from_params(p):
    """The plan of task ``p['task']`` with its ``<task>.*`` parameters."""
    name = p['task']
    prefix = name + '.'
    fields = {k[len(prefix):]: v for k, v in p.items() if k.startswith(prefix)}
    try:
        return get_task(name).make_plan(**fields)
    except ValueError as exc:
        raise ValueError(f'parameters {prefix}*: {exc}') from None


def hand_gains_from_params(p):
    """:class:`HandGains` from the ``hand.*`` parameters."""
    return HandGains(**{k[5:]: v for k, v in p.items() if k.startswith('hand.')})


class SessionError(RuntimeError):
    """A session could not go on (a service missing or failing, the sim silent)."""


class Demonstrator(Node):
    """The ``demonstrator`` node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        self.p = declare_parameters(self, node_params())
        self.task = task_from_params(self.p)          # validates the task parameters now
        entry = get_task(self.p['task'])
        # the felt force: the F/T force along the task's press axis, > 0 when pressing
        self._press_axis = 0 if entry.press_axis is None else entry.press_axis
        self._press_sign = entry.press_sign
        self.hand = TeacherHand(hand_gains_from_params(self.p), press_axis=self._press_axis,
                                press_sign=self._press_sign)
        self.diff = PoseDifferentiator()
        self.lock = threading.Lock()
        # latest state (written by the pose callback)
        self._pos = np.zeros(3)
        self._quat = np.array([1.0, 0.0, 0.0, 0.0])
        self._t_ns = -1                 # stamp of the latest pose
        self._n_states = 0
        self._wall_last_state = time.monotonic()
        self._force_press = 0.0         # latest F/T force along the press direction [N]
        self._force = [0.0, 0.0, 0.0]   # latest F/T force [N] (for a plan's press_direction)
        self.counters = {'rejected_poses': 0, 'rejected_wrenches': 0, 'republished': 0,
                         'answered': 0}
        # session state (plan and events); None plan = not guiding
        self._plan = None
        self._t0_ns = 0
        self._dt_ns = 1
        self._t_answered_ns = -1
        self._next_event = None         # sample index of the pending event
        self._event_due = threading.Event()
        self._held = False              # an answer is withheld (pause_during_calls)
        self._t_prev_answer = None
        self._session_lock = threading.Lock()
        self._stop = threading.Event()
        self.session_result = None      # (success, message) of the last session
        # messages and interfaces
        self.msg_wrench = WrenchStamped()
        self.msg_wrench.header.frame_id = self.p['frame_id']
        self.pub_wrench = self.create_publisher(WrenchStamped, 'sim/hand_wrench', qos.INPUT)
        self.pub_state = self.create_publisher(String, 'demonstrator/state', qos.LATCHED)
        self.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, qos.STATE)
        self.create_subscription(WrenchStamped, 'ft_sensor/wrench', self._on_wrench, qos.STATE)
        # The service clients, and demonstrator/run, live on two helper nodes, each with
        # its own SingleThreadedExecutor thread, in a context of their own: the blocking
        # run call must not stop the 1 kHz loop and client calls must complete while it
        # blocks. In our tests with this rclpy, cross-process client responses did not
        # arrive while an EventsExecutor spun a node with a subscription in the same
        # context, and came only seconds late under a MultiThreadedExecutor.
        from rclpy.context import Context
        self._helper_context = Context()
        rclpy.init(context=self._helper_context, domain_id=self.context.get_domain_id())
        self._helpers = []
        side = self._helper_node('_calls')
        self.cli_rec_start = side.create_client(Trigger, self.p['recorder_start_service'])
        self.cli_rec_stop = side.create_client(Trigger, self.p['recorder_stop_service'])
        self.cli_reset = side.create_client(Trigger, self.p['sim_reset_service'])
        from rcl_interfaces.srv import SetParameters
        self._srv_set_parameters = SetParameters
        self.cli_sim_params = side.create_client(
            SetParameters, self.p['sim_node'].rstrip('/') + '/set_parameters')
        self._helper_node('_run').create_service(
            Trigger, self.get_fully_qualified_name().rstrip('/') + '/run', self._on_run)
        self._publish_state('idle')
        self.get_logger().info(
            f"demonstrator: task={self.p['task']} n_demos={self.p['n_demos']} "
            f"seed={self.p['seed']} hand K={self.hand.gains.k_pos:g} N/m "
            f"D={self.hand.gains.d_pos:g} Ns/m, {self.hand.gains.k_rot:g} Nm/rad")

    # -- the 1 kHz path -----------------------------------------------------------
    def _on_wrench(self, msg):
        f = msg.wrench.force
        fp = self._press_sign * (f.x, f.y, f.z)[self._press_axis]
        if fp == fp and abs(fp) < 1e6:
            self._force_press = fp
            self._force = [f.x, f.y, f.z]
        else:
            self.counters['rejected_wrenches'] += 1

    def _on_pose(self, msg):
        st = msg.header.stamp
        t_ns = st.sec * _NS + st.nanosec
        p, o = msg.pose.position, msg.pose.orientation
        x, y, z, qw, qx, qy, qz = p.x, p.y, p.z, o.w, o.x, o.y, o.z
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if not (abs(n2 - 1.0) < 1e-3 and math.isfinite(x + y + z)):
            self.counters['rejected_poses'] += 1
            self.get_logger().warn('ee_pose rejected (non-finite or non-unit quaternion); '
                                   f"{self.counters['rejected_poses']} so far",
                                   throttle_duration_sec=1.0)
            return
        with self.lock:
            self._wall_last_state = time.monotonic()
            self._n_states += 1
            new = t_ns > self._t_ns
            pos, quat = self._pos, self._quat
            pos[0], pos[1], pos[2] = x, y, z
            quat[0], quat[1], quat[2], quat[3] = qw, qx, qy, qz
            if new:
                self.diff.update(t_ns * 1e-9, pos, quat)
                self._t_ns = t_ns
            if self._plan is None or self._held:
                return
            if t_ns <= self._t_answered_ns:
                self.counters['republished'] += 1     # the sim's watchdog: answered already
                return
            i = (t_ns - self._t0_ns + self._dt_ns // 2) // self._dt_ns
            if self._next_event is not None and i >= self._next_event:
                self._event_due.set()
                if self.p['pause_during_calls']:
                    self._held = True
                    return
            self._answer(t_ns, i)

    def _answer(self, t_ns, i):
        """Publish the hand wrench for the latest state at plan sample i (lock held)."""
        plan = self._plan
        i = min(max(int(i), 0), len(plan) - 1)
        dt = 1e-3 if self._t_prev_answer is None else \
            min(max((t_ns - self._t_prev_answer) * 1e-9, 1e-5), 0.05)
        measured, direction = self._force_press, None
        if plan.press_direction is not None:     # pressing along a surface normal
            n = plan.press_direction[i]
            if n[0] == n[0]:
                direction = n
                f = self._force
                measured = f[0] * n[0] + f[1] * n[1] + f[2] * n[2]
        w = self.hand.wrench(dt, self._pos, self._quat, self.diff.velocity, self.diff.omega,
                             plan.position[i], plan.quaternion[i], plan.velocity[i],
                             plan.omega[i], plan.press[i], measured, direction)
        msg = self.msg_wrench
        msg.header.stamp.sec = t_ns // _NS
        msg.header.stamp.nanosec = t_ns % _NS
        f, tq = msg.wrench.force, msg.wrench.torque
        f.x, f.y, f.z = float(w[0]), float(w[1]), float(w[2])
        tq.x, tq.y, tq.z = float(w[3]), float(w[4]), float(w[5])
        self.pub_wrench.publish(msg)
        self._t_answered_ns = t_ns
        self._t_prev_answer = t_ns
        self.counters['answered'] += 1

    def _release(self):
        """Answer a withheld state (after a service call) and let the loop run on."""
        with self.lock:
            if self._held and self._plan is not None:
                i = (self._t_ns - self._t0_ns + self._dt_ns // 2) // self._dt_ns
                self._answer(self._t_ns, i)
            self._held = False

    # -- services / session -----------------------------------------------------------
    def _publish_state(self, text):
        if text == getattr(self, 'state', None):
            return
        self.state = text
        self.pub_state.publish(String(data=text))

    def _call(self, client, request, what, attempts=1):
        """Call a service from the session thread; ``attempts`` > 1 only for idempotent
        calls (a request sent just after the server appeared can lose its response while
        DDS discovery completes; the call then times out and is sent again)."""
        timeout = self.p['service_timeout']
        if not client.service_is_ready():
            if not client.wait_for_service(timeout_sec=timeout):
                raise SessionError(f'{what}: service {client.srv_name} not available '
                                   f'within {timeout:g} s')
            time.sleep(0.5)     # let the server discover our response reader too
        for attempt in range(attempts):
            fut = client.call_async(request)
            deadline = time.monotonic() + timeout / attempts
            while not fut.done():
                if self._stop.is_set():
                    raise SessionError(f'{what}: shutting down')
                if time.monotonic() > deadline:
                    break
                time.sleep(0.001)
            if fut.done():
                break
            client.remove_pending_request(fut)
            self.get_logger().warn(f'{what}: no answer (attempt {attempt + 1}/{attempts})')
        else:
            raise SessionError(f'{what}: no answer within {timeout:g} s')
        res = fut.result()
        if res is None:
            raise SessionError(f'{what}: call failed ({fut.exception()})')
        return res

    def _trigger(self, client, what, attempts=1):
        res = self._call(client, Trigger.Request(), what, attempts)
        if not res.success:
            raise SessionError(f'{what}: {res.message}')
        return res.message

    def _set_teach_mode(self, on):
        from rclpy.parameter import Parameter
        req = self._srv_set_parameters.Request()
        req.parameters = [Parameter('teach_mode', value=bool(on)).to_parameter_msg()]
        res = self._call(self.cli_sim_params, req, f'teach_mode:={on}', attempts=3)
        if not res.results or not res.results[0].successful:
            reason = res.results[0].reason if res.results else 'no result'
            raise SessionError(f'teach_mode:={on} refused: {reason}')

    def _wait_state_after(self, n_before, what):
        """Wait until a pose newer than the ``n_before``-th arrived; (t_ns, pos, quat)."""
        deadline = time.monotonic() + self.p['state_timeout']
        while True:
            with self.lock:
                if self._n_states > n_before:
                    return self._t_ns, self._pos.copy(), self._quat.copy()
            if time.monotonic() > deadline:
                raise SessionError(f'{what}: no franka/ee_pose within '
                                   f"{self.p['state_timeout']:g} s")
            if self._stop.is_set():
                raise SessionError('shutting down')
            time.sleep(0.005)

    def _wait_event(self, what):
        """Wait (wall clock) until the callback reaches the pending event."""
        timeout = self.p['state_timeout']
        while not self._event_due.wait(0.05):
            if self._stop.is_set():
                raise SessionError('shutting down')
            with self.lock:
                silent = time.monotonic() - self._wall_last_state
            if silent > timeout:
                raise SessionError(f'{what}: the simulation is silent (no franka/ee_pose '
                                   f'for {silent:.1f} s)')

    def run_session(self):
        """Run one session of ``n_demos`` demonstrations; returns (success, message)."""
        if not self._session_lock.acquire(blocking=False):
            return False, 'busy: a session is running'
        try:
            return self._run_session()
        finally:
            self._session_lock.release()

    def _run_session(self):
        p = self.p
        n = int(p['n_demos'])
        log = self.get_logger()
        teach_set = False
        try:
            self._publish_state(f'demonstrating 1/{n}')
            if p['manage_teach_mode']:
                self._set_teach_mode(True)
                teach_set = True
            with self.lock:
                n_before = self._n_states
            if p['reset_sim_first']:
                log.info('sim/reset: ' + self._trigger(self.cli_reset, 'sim/reset', 3))
                with self.lock:
                    n_before = self._n_states
                time.sleep(0.2)     # the reset state (re-)published after the reply
            t0_ns, pos, quat = self._wait_state_after(n_before, 'start')
            plan = plans.plan_session(self.task, n, p['seed'], pos, quat)
            log.info(f'session: {n} x {p["task"]}, plan {plan.duration:.1f} s simulated '
                     f'from pose {np.round(pos, 4).tolist()}')
            events = list(plan.events)
            with self.lock:
                self.hand.reset()
                self.diff.reset()
                self._t0_ns = self._t_ns
                self._dt_ns = int(round(plan.dt * _NS))
                self._t_answered_ns = -1
                self._t_prev_answer = None
                self._next_event = events[0].index
                self._event_due.clear()
                self._plan = plan
                self._held = True       # the thread answers the first state itself
            self._release()
            wall0 = time.monotonic()
            steps0 = self.counters['answered']
            for k_ev, ev in enumerate(events):
                self._wait_event(ev.kind)
                if ev.kind == 'record_start':
                    self._publish_state(f'demonstrating {ev.demo + 1}/{n}')
                    wall0, steps0 = time.monotonic(), self.counters['answered']
                    if p['record']:
                        log.info(f'demo {ev.demo + 1}/{n}: recorder/start: '
                                 + self._trigger(self.cli_rec_start, 'recorder/start'))
                elif ev.kind == 'record_stop':
                    msg = self._trigger(self.cli_rec_stop, 'recorder/stop') \
                        if p['record'] else 'not recorded'
                    rate = (self.counters['answered'] - steps0) / max(
                        time.monotonic() - wall0, 1e-9)
                    info = plan.info[ev.demo]
                    log.info(f'demo {ev.demo + 1}/{n} done ({info["duration"]:.2f} s, pause '
                             f'{info["pause"]:.2f} s, loop {rate:.0f} steps/s wall): {msg}')
                    if ev.demo + 1 < n:
                        self._publish_state(f'demonstrating {ev.demo + 2}/{n}')
                with self.lock:
                    self._next_event = events[k_ev + 1].index if k_ev + 1 < len(events) \
                        else None
                    self._event_due.clear()   # (set again meanwhile without a pause)
                if ev.kind == 'end':
                    break
                self._release()
            with self.lock:
                self._plan = None
                self._held = False
            if teach_set:
                self._set_teach_mode(False)
                teach_set = False
            log.info(f"session done: {n} demonstrations, counters {json.dumps(self.counters)}")
            self._publish_state('done')
            return True, f'{n} demonstrations done'
        except SessionError as exc:
            with self.lock:
                self._plan = None
                self._held = False
            log.error(f'session failed: {exc}')
            self._publish_state(f'error: {exc}')
            if teach_set and not self._stop.is_set():
                try:
                    self._set_teach_mode(False)
                except SessionError as exc2:
                    log.error(f'could not switch teach_mode off: {exc2}')
            return False, str(exc)

    def _helper_node(self, suffix):
        ctx = self._helper_context
        node = rclpy.create_node(self.get_name() + suffix, namespace=self.get_namespace(),
                                 context=ctx, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def spin():
            try:
                executor.spin()
            except Exception:  # noqa: BLE001 - the context went down at exit
                pass
        thread = threading.Thread(target=spin, name='demonstrator' + suffix, daemon=True)
        thread.start()
        self._helpers.append((node, executor, thread))
        return node

    def _on_run(self, request, response):
        response.success, response.message = self.run_session()
        return response

    def start_session_thread(self):
        """Run a session in a background thread (auto_start)."""
        def work():
            self.session_result = self.run_session()
        thread = threading.Thread(target=work, name='demonstrator_session', daemon=True)
        thread.start()
        return thread

    def shutdown(self):
        """Make a running session give up (it fails with 'shutting down')."""
        self._stop.set()

    def on_start(self):
        """Before spinning (lfd_ros.ros.node): with auto_start, run a session."""
        if self.p['auto_start']:
            self.start_session_thread()

    def on_exit(self):
        """At shutdown (lfd_ros.ros.node): a running session gives up."""
        self.shutdown()

    def destroy_node(self):
        self._stop.set()
        for node, executor, thread in self._helpers:
            executor.shutdown(timeout_sec=1.0)
            thread.join(timeout=1.0)
            node.destroy_node()
        rclpy.try_shutdown(context=self._helper_context)
        return super().destroy_node()


def main(args=None):
    run_node(Demonstrator, args, name=NODE)


if __name__ == '__main__':
    main()
