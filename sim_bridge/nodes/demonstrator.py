"""lfd_demonstrator: the scripted person who teaches the simulated arm (sim only).

    lfd_sim --ros-args -p scene:=watering -p mode:=lockstep &
    lfd_recorder --ros-args -p demo_dir:=/tmp/demos -p task:=watering &
    lfd_demonstrator --ros-args -p task:=watering -p n_demos:=5

A *session* is N demonstrations of the task (its registry entry in :mod:`lfd_ros.tasks`
names the plan, e.g. one of :mod:`sim_bridge.teacher.plans`; the plan's fields are this
node's ``<task>.<field>`` parameters, :func:`task_params`): the node sets
``teach_mode`` of ``lfd_sim`` (gravity compensation; ``manage_teach_mode``), calls
``sim/reset`` (``reset_sim_first``), plans the whole session as a time-sampled hand
target from the arm's pose, and then streams it as the hand's intent to the hand that
``lfd_sim`` simulates (sim_bridge.sim.hand: a compliant spring-damper, plus pressing
along the task's press axis or the plan's ``press_direction``, a tilted or curved
surface's normal, with the felt F/T force; docs/simulation.md), calling
``recorder/start`` before and ``recorder/stop`` after each demonstration. At the end the
hand lets go and ``teach_mode`` goes off again, so the arm is ready for reproduction by
lfd_controller.

Interfaces (relative names, remappable)
---------------------------------------
Subscribes ``franka/ee_pose`` (PoseStamped, serialized: the stamp tells how far the
simulation is; the pose at the start of a session is the plan's start). Publishes the
intent ``hand/pose`` (PoseStamped), ``hand/twist`` (TwistStamped), ``hand/press``
(WrenchStamped: press [N] x unit direction, zero = none) stamped in simulated time,
``hand/engaged`` (std_msgs/Bool, latched: true for a session, false after), and, latched,
``demonstrator/state`` (std_msgs/String): ``idle``, ``demonstrating k/N`` (k counts from 1,
from the move to demonstration k's start pose on), ``done``, or ``error: <reason>``.
Service ``demonstrator/run`` (std_srvs/Trigger): runs a session and answers when it is
done (``busy`` if one is running); ``auto_start`` runs one at start-up.

The stream
----------
Plan sample ``i`` is stamped ``t0 + i dt`` (``t0``: the stamp of the start pose). Every
``1 / intent_rate`` of plan time, and at each event (recorder start / stop, end), a
sample goes out, up to ``intent_lookahead`` ahead of the newest ``franka/ee_pose``. In
lockstep the sim steps strictly up to the newest intent stamp: with
``pause_during_calls`` the stream stops at each event's sample until the service call
returned, so the sim waits at exactly the event's simulated time, and a recording
starts and stops at a deterministic simulated time; the simulated motion of a session
is then bitwise reproducible for a seed (checked on two runs' bags). With a realtime
sim set pause_during_calls false (the stream runs on; events are handled when the sim's
clock passes them). Nothing here runs per simulation step.

MuJoCo's contact lets a *sliding* frictional contact make and break every few steps (the
normal force alternates between near zero and well above its mean; a sphere on a plane
does it too);
lfd_sim's F/T sensor low-pass (like the real sensor's) smooths that, and the hand, which
presses with the demanded force on average, integrates a low-passed felt force.
"""
import json
import threading
import time

import numpy as np
import rclpy
import struct

from geometry_msgs.msg import PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
from std_srvs.srv import Trigger

from lfd_ros.ros import qos
from lfd_ros.ros.hand_intent import HandIntentWriter
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import ParamSpec, declare_parameters
from lfd_ros.tasks import get_task, task_names
from sim_bridge.teacher import plans

__all__ = ['Demonstrator', 'PARAMS', 'main', 'task_params', 'task_from_params']

NODE = 'demonstrator'
_NS = 1_000_000_000

_STAMP = struct.Struct('<iI')
#: wall time [s] the sim may stand still before the intent from its clock on is sent again
_RESEND_AFTER = 0.5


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
    'pause_during_calls': ParamSpec(True, 'lockstep: stop the intent stream at each event '
                                    'until its service call returned (determinism; false '
                                    'with a realtime sim)'),
    'service_timeout': ParamSpec(10.0, 'wall time for a service to appear and to answer [s]',
                                 0.1, 600.0),
    'state_timeout': ParamSpec(5.0, 'wall time without a new ee_pose before a session fails '
                               '[s]', 0.1, 600.0),
    'frame_id': ParamSpec('base', "frame_id of the hand's intent (the sim's base)"),
    'intent_rate': ParamSpec(100.0, "rate of the hand's intent stream (plan samples, "
                             'simulated time) [Hz]', 1.0, 1000.0),
    'intent_lookahead': ParamSpec(0.05, 'how far ahead of the newest franka/ee_pose the '
                                  'intent is streamed (simulated time) [s]', 0.0, 5.0),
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
        # the press direction when the plan gives none: the task's press axis and sign
        self._press_vector = np.zeros(3)
        self._press_vector[self._press_axis] = self._press_sign
        self.lock = threading.Lock()
        # newest state (written by the pose callback)
        self._t_ns = -1                 # stamp of the newest pose
        self._raw_pose = None           # the newest pose, serialized
        self._n_states = 0
        self._wall_last_state = time.monotonic()
        self.counters = {'rejected_poses': 0, 'intent_samples': 0, 'resent': 0}
        self._session_lock = threading.Lock()
        self._stop = threading.Event()
        self.session_result = None      # (success, message) of the last session
        # messages and interfaces: the hand's intent for lfd_sim's hand (sim_bridge.sim.hand)
        self.intent = HandIntentWriter(self, self.p['frame_id'])
        self.pub_state = self.create_publisher(String, 'demonstrator/state', qos.LATCHED)
        self.create_subscription(PoseStamped, 'franka/ee_pose', self._on_pose, qos.STATE,
                                 raw=True)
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
            f"seed={self.p['seed']} intent {self.p['intent_rate']:g} Hz, "
            f"{self.p['intent_lookahead'] * 1e3:g} ms ahead")

    # -- state in, intent out ------------------------------------------------------
    def _on_pose(self, raw):
        """The newest ``franka/ee_pose`` (serialized: only the stamp is read per message;
        the pose is deserialized when the session needs it, at its start)."""
        # CDR: 4-byte encapsulation header, then header.stamp (int32 sec, uint32 nanosec)
        sec, nanosec = _STAMP.unpack_from(raw, 4)
        with self.lock:
            self._wall_last_state = time.monotonic()
            self._n_states += 1
            self._t_ns = sec * _NS + nanosec
            self._raw_pose = raw

    def _state(self):
        """(t_ns, position (3,), quaternion (4,) w, x, y, z) of the newest pose, or None."""
        with self.lock:
            t_ns, raw = self._t_ns, self._raw_pose
        if raw is None:
            return None
        msg = deserialize_message(raw, PoseStamped)
        p, o = msg.pose.position, msg.pose.orientation
        quat = np.array([o.w, o.x, o.y, o.z])
        pos = np.array([p.x, p.y, p.z])
        n2 = float(quat @ quat)
        if not (abs(n2 - 1.0) < 1e-3 and np.isfinite(pos).all()):
            self.counters['rejected_poses'] += 1
            raise SessionError('franka/ee_pose: non-finite position or non-unit quaternion')
        return t_ns, pos, quat

    def _publish_engaged(self, on):
        self.intent.engage(on, always=True)

    def _publish_intent(self, plan, i, t_ns):
        """Plan sample ``i`` as the hand's intent stamped ``t_ns`` (pose, twist, press)."""
        press = float(plan.press[i])
        force = None
        if press == press:
            n = None if plan.press_direction is None else plan.press_direction[i]
            if n is None or n[0] != n[0]:
                n = self._press_vector
            force = (press * float(n[0]), press * float(n[1]), press * float(n[2]))
        self.intent.send(t_ns, plan.position[i], plan.quaternion[i],
                         (*plan.velocity[i], *plan.omega[i]), force)
        self.counters['intent_samples'] += 1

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
                ready = self._n_states > n_before
            if ready:
                return self._state()
            if time.monotonic() > deadline:
                raise SessionError(f'{what}: no franka/ee_pose within '
                                   f"{self.p['state_timeout']:g} s")
            if self._stop.is_set():
                raise SessionError('shutting down')
            time.sleep(0.005)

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
        engaged = False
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
            dt_ns = int(round(plan.dt * _NS))
            # the samples streamed: every stride-th, each event's, the last
            stride = max(1, int(round(1.0 / (p['intent_rate'] * plan.dt))))
            grid = sorted(set(range(0, len(plan), stride)) | {ev.index for ev in events}
                          | {len(plan) - 1})
            lookahead_ns = int(p['intent_lookahead'] * _NS)
            pause = p['pause_during_calls']
            # a sample sent before the sim's readers matched would be lost (volatile), and
            # the sim would wait for it: stream only to a matched hand
            deadline = time.monotonic() + p['state_timeout']
            while not self.intent.matched():
                if time.monotonic() > deadline or self._stop.is_set():
                    raise SessionError('nobody subscribes to hand/pose, hand/twist, '
                                       'hand/press and hand/engaged (is lfd_sim running?)')
                time.sleep(0.01)
            self._publish_engaged(True)
            engaged = True
            k = 0                       # next grid sample to publish
            t_seen, wall_seen = -1, time.monotonic()
            wall0, t_rec0 = time.monotonic(), t0_ns
            for ev in events:
                t_ev = t0_ns + ev.index * dt_ns
                while True:             # stream until the sim reached the event
                    with self.lock:
                        t_sim, wall_last = self._t_ns, self._wall_last_state
                    horizon = t_sim + lookahead_ns
                    limit = ev.index if pause else len(plan) - 1
                    while k < len(grid) and grid[k] <= limit and \
                            t0_ns + grid[k] * dt_ns <= horizon:
                        self._publish_intent(plan, grid[k], t0_ns + grid[k] * dt_ns)
                        k += 1
                    if t_sim >= t_ev:
                        break
                    if t_sim > t_seen:
                        t_seen, wall_seen = t_sim, time.monotonic()
                    elif time.monotonic() - wall_seen > _RESEND_AFTER:
                        # the sim waits for intent it did not get: send again from where
                        # it is (a repeated sample replaces itself: the same motion)
                        k0 = k
                        while k > 0 and t0_ns + grid[k - 1] * dt_ns > t_sim:
                            k -= 1
                        self.counters['resent'] += k0 - k
                        wall_seen = time.monotonic()
                    if self._stop.is_set():
                        raise SessionError('shutting down')
                    silent = time.monotonic() - wall_last
                    if silent > p['state_timeout']:
                        raise SessionError(f'{ev.kind}: the simulation is silent (no '
                                           f'franka/ee_pose for {silent:.1f} s)')
                    time.sleep(0.001)
                if ev.kind == 'record_start':
                    self._publish_state(f'demonstrating {ev.demo + 1}/{n}')
                    wall0, t_rec0 = time.monotonic(), t_sim
                    if p['record']:
                        log.info(f'demo {ev.demo + 1}/{n}: recorder/start: '
                                 + self._trigger(self.cli_rec_start, 'recorder/start'))
                elif ev.kind == 'record_stop':
                    msg = self._trigger(self.cli_rec_stop, 'recorder/stop') \
                        if p['record'] else 'not recorded'
                    ratio = (t_sim - t_rec0) * 1e-9 / max(time.monotonic() - wall0, 1e-9)
                    info = plan.info[ev.demo]
                    log.info(f'demo {ev.demo + 1}/{n} done ({info["duration"]:.2f} s, pause '
                             f'{info["pause"]:.2f} s, {ratio:.2f} x real time): {msg}')
                    if ev.demo + 1 < n:
                        self._publish_state(f'demonstrating {ev.demo + 2}/{n}')
                elif ev.kind == 'end':
                    break
            self._publish_engaged(False)
            engaged = False
            if teach_set:
                self._set_teach_mode(False)
                teach_set = False
            log.info(f"session done: {n} demonstrations, counters {json.dumps(self.counters)}")
            self._publish_state('done')
            return True, f'{n} demonstrations done'
        except SessionError as exc:
            if engaged:
                self._publish_engaged(False)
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
