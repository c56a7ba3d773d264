"""lfd_teleop_keyboard: teach the simulated arm from a terminal (curses; works over ssh).

    lfd_sim --ros-args -p teach_mode:=true &  lfd_teleop &  lfd_recorder &  lfd_learner &
    lfd_teleop_keyboard

Held keys send ``geometry_msgs/TwistStamped`` on ``teleop/twist`` (frame ``base`` or
``tcp``) at ``rate``; lfd_teleop turns them into the person's hand in lfd_sim. Nothing is
sent while no key is held, so lfd_teleop's deadman lets go of the arm. Other keys call
the workflow's services: ``recorder/start`` / ``recorder/stop``, ``recorder/discard``,
``sim/reset`` (home), ``learner/learn`` and ``playback/start`` (teach mode is switched
off first, and back on at the next motion key; playing needs lfd_controller and
lfd_playback running). The status line shows the recorder's state and its kept
demonstrations (``recorder/state``), the speed, the frame, |F| at the F/T sensor
(``ft_sensor/wrench``) and the last service answer (numbered: #n). The key map
(:func:`lfd_ros.core.teleop.key_help`) is printed on start.
"""
import argparse
import curses
import json
import math
import sys
import time

from lfd_ros.core.teleop import KeyboardTwist, key_help

__all__ = ['main']

SERVICES = {'record_start': 'recorder/start', 'record_stop': 'recorder/stop',
            'discard': 'recorder/discard', 'home': 'sim/reset', 'learn': 'learner/learn',
            'play': 'playback/start'}


class _Ros:
    """The node (background EventsExecutor), its clients and the status it listens to."""

    def __init__(self, sim_node):
        from geometry_msgs.msg import TwistStamped, WrenchStamped
        from rclpy.parameter_client import AsyncParameterClient
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from lfd_ros.ros import qos
        from lfd_ros.ros.background import BackgroundNode
        from lfd_ros.ros.cdr import read_wrench_stamped
        self.bg = BackgroundNode('teleop_keyboard')
        n = self.bg.node
        self.Trigger, self.TwistStamped = Trigger, TwistStamped
        self.pub = n.create_publisher(TwistStamped, 'teleop/twist', qos.INPUT)
        self.clients = {k: n.create_client(Trigger, v) for k, v in SERVICES.items()}
        self.params = AsyncParameterClient(n, sim_node)
        self.recorder = {}
        self.force = float('nan')
        self.answer = ''
        self.calls = 0      # numbers the answers: a repeated one shows as new
        self.pending = None  # (tag, monotonic time sent) of the call awaiting its answer

        def on_state(msg):
            try:
                self.recorder = json.loads(msg.data)
            except ValueError:
                pass

        def on_wrench(data):
            try:
                f = read_wrench_stamped(data)[3][:3]
                self.force = math.sqrt(sum(v * v for v in f))
            except (ValueError, TypeError):
                pass
        n.create_subscription(String, 'recorder/state', on_state, qos.LATCHED)
        n.create_subscription(WrenchStamped, 'ft_sensor/wrench', on_wrench, qos.STATE,
                              raw=True)
        self.msg = TwistStamped()
        self.bg.start()

    def twist(self, v, in_tcp):
        m = self.msg
        m.header.frame_id = 'tcp' if in_tcp else 'base'
        t = m.twist
        t.linear.x, t.linear.y, t.linear.z = (float(x) for x in v[:3])
        t.angular.x, t.angular.y, t.angular.z = (float(x) for x in v[3:])
        self.pub.publish(m)

    def call(self, key):
        cli = self.clients[key]
        self.calls += 1
        tag = f'#{self.calls} {SERVICES[key]}'
        if not cli.service_is_ready():
            self.answer = f'{tag}: no such service (is its node running?)'
            return
        self.answer = f'{tag} ...'
        self.pending = (tag, time.monotonic())

        def done(fut):
            if self.pending is not None and self.pending[0] == tag:
                self.pending = None
            try:
                r = fut.result()
                self.answer = f"{tag}: {'ok' if r.success else 'refused'}: {r.message}"
            except Exception as exc:  # noqa: BLE001 - shown to the person, not raised
                self.answer = f'{tag}: {exc}'
        cli.call_async(self.Trigger.Request()).add_done_callback(done)

    def expire(self, timeout):
        """A call unanswered for ``timeout`` s: say so (a reply can be lost while the
        server has not yet discovered this client's reader; the person presses again)."""
        pending = self.pending
        if pending is not None and time.monotonic() - pending[1] > timeout:
            self.pending = None
            self.answer = (f'{pending[0]}: no answer in {timeout:g} s (the reply may be '
                           'lost: press again)')

    def teach_mode(self, on):
        from rclpy.parameter import Parameter
        if self.params.services_are_ready():
            self.params.set_parameters([Parameter('teach_mode', value=bool(on))])


def _run(screen, ros, kb, rate, call_timeout):
    curses.curs_set(0)
    screen.nodelay(True)
    help_lines = key_help()
    teach_off = False
    period = 1.0 / rate
    while True:
        t = time.monotonic()
        while True:
            code = screen.getch()
            if code < 0:
                break
            key = chr(code) if 0 <= code < 256 else ''
            action = kb.press(t, key)
            if action == 'quit':
                return
            if action == 'move' and teach_off:
                ros.teach_mode(True)
                teach_off = False
            if action == 'record':
                ros.call('record_start' if ros.recorder.get('state', 'idle') == 'idle'
                         else 'record_stop')
            elif action in ('discard', 'home', 'learn'):
                ros.call(action)
            elif action == 'play':
                ros.teach_mode(False)
                teach_off = True
                ros.call('play')
        v = kb.twist(t)
        if v is not None:
            ros.twist(v, kb.in_tcp)
        ros.expire(call_timeout)
        rec = ros.recorder
        status = (f"[{rec.get('state', '?')}] kept {rec.get('kept', '?')}  "
                  f"speed {kb.scale * kb.linear:.3f} m/s {kb.scale * kb.angular:.2f} rad/s  "
                  f"frame {'tcp' if kb.in_tcp else 'base'}  |F| {ros.force:.2f} N  "
                  f"{'moving' if v is not None else 'let go'}")
        screen.erase()
        h, w = screen.getmaxyx()
        for i, line in enumerate(['lfd_teleop_keyboard'] + help_lines + ['', status,
                                                                        ros.answer]):
            if i < h - 1:
                screen.addnstr(i, 0, line, w - 1)
        screen.refresh()
        time.sleep(max(0.0, period - (time.monotonic() - t)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--linear', type=float, default=0.05, help='base speed [m/s]')
    ap.add_argument('--angular', type=float, default=0.3, help='base angular speed [rad/s]')
    ap.add_argument('--rate', type=float, default=50.0, help='twists per second while a '
                    'key is held [Hz]')
    ap.add_argument('--hold', type=float, default=0.6, help='a key counts as held this long '
                    'after its last repeat [s] (longer than the terminal\'s repeat delay)')
    ap.add_argument('--call-timeout', type=float, default=30.0, help='a service call '
                    'unanswered this long is reported as such [s]')
    ap.add_argument('--sim-node', default='lfd_sim', help="lfd_sim's node name (teach mode "
                    'is switched there)')
    args, _ = ap.parse_known_args(argv)   # (--ros-args ... is rclpy's)
    print('\n'.join(['lfd_teleop_keyboard: keys'] + key_help()), flush=True)
    kb = KeyboardTwist(args.linear, args.angular, args.hold)
    ros = _Ros(args.sim_node)
    try:
        curses.wrapper(_run, ros, kb, args.rate, args.call_timeout)
    except KeyboardInterrupt:
        pass
    finally:
        ros.bg.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
