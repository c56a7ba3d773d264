"""Teleoperation of the person's virtual hand: a twist command becomes the hand's intent.

A teleop device (a keyboard, a SpaceMouse through ``spacenav``, a gamepad through
``teleop_twist_joy``) sends twists; :class:`TwistHand` integrates them into the target
pose the simulated hand pulls the TCP towards (``sim_bridge.sim.hand``: the same
spring-damper the scripted teacher drives, applied above the F/T sensor), the way MoveIt
Servo integrates a twist into a pose target:

* a twist is given in the base frame or the TCP frame (rotated into base by the
  measured TCP orientation when it is integrated);
* speeds above ``max_linear`` / ``max_angular`` are scaled down to them (direction kept,
  counted); a twist above ``reject_linear`` / ``reject_angular`` or not finite is refused
  (a ValueError naming the field);
* a twist is integrated for ``twist_hold`` s after it arrived (a device streaming at
  >= 10 Hz moves continuously; one that stops stops the target at once);
* the target leads the measured TCP by at most ``max_lead`` m / ``max_lead_rot`` rad
  (a leash: an arm held back, or a slow simulation, is not pulled ever harder);
* the deadman: no twist for ``deadman`` s and the hand lets go (``engaged`` false); the
  next twist grips again at the measured pose.

Pure numpy (no rclpy): ``lfd_ros.nodes.teleop`` is the ROS wrapper.
"""
from dataclasses import dataclass

import numpy as np

from lfd_ros.core import quaternion as Q

__all__ = ['JoyMap', 'TeleopLimits', 'TwistHand', 'clamp_twist']


@dataclass
class TeleopLimits:
    max_linear: float = 0.25      #: TCP speed the target moves at most [m/s]
    max_angular: float = 1.0      #: its angular speed at most [rad/s]
    reject_linear: float = 2.0    #: a twist faster than this is refused [m/s] (Franka: 1.7)
    reject_angular: float = 5.0   #: [rad/s] (Franka: 2.5)
    twist_hold: float = 0.1       #: a twist moves the target this long after arrival [s]
    deadman: float = 0.2          #: no twist this long: the hand lets go [s]
    max_lead: float = 0.05        #: target ahead of the measured TCP at most [m]
    max_lead_rot: float = 0.3     #: [rad]


def clamp_twist(linear, angular, limits):
    """(linear, angular, clamped) with each norm scaled down to its limit; ValueError
    naming the field for a non-finite twist or one above the reject limits."""
    lin = np.asarray(linear, dtype=float).reshape(3)
    ang = np.asarray(angular, dtype=float).reshape(3)
    for name, v, reject, unit in (('linear', lin, limits.reject_linear, 'm/s'),
                                  ('angular', ang, limits.reject_angular, 'rad/s')):
        if not np.isfinite(v).all():
            raise ValueError(f'twist.{name}: non-finite value {v.tolist()}')
        n = float(np.linalg.norm(v))
        if n > reject:
            raise ValueError(f'twist.{name}: |{n:.3g}| {unit} above the limit {reject:g} '
                             f'{unit}')
    clamped = False
    n = float(np.linalg.norm(lin))
    if n > limits.max_linear:
        lin, clamped = lin * (limits.max_linear / n), True
    n = float(np.linalg.norm(ang))
    if n > limits.max_angular:
        ang, clamped = ang * (limits.max_angular / n), True
    return lin, ang, clamped


class TwistHand:
    """The virtual hand's target, integrated from twists (see the module docstring).

    Times are seconds on one clock (the node's wall clock): :meth:`command` when a twist
    arrives, :meth:`step` at the node's rate with the measured TCP pose.
    """

    def __init__(self, limits=None):
        self.limits = limits or TeleopLimits()
        self.engaged = False
        self.position = np.zeros(3)                     # target [m], base frame
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self._lin = np.zeros(3)        # the newest twist, base frame or TCP frame
        self._ang = np.zeros(3)
        self._in_tcp = False
        self._t_cmd = None             # when it arrived [s]
        self._t_step = None
        self.counts = {'twists': 0, 'clamped_twists': 0, 'rejected_twists': 0,
                       'deadman_releases': 0}

    def command(self, t, linear, angular, in_tcp_frame=False):
        """A twist arrived at ``t`` [s]: linear [m/s], angular [rad/s], in the base frame
        or (``in_tcp_frame``) the TCP's. Returns whether it was clamped; ValueError (and
        counted) if refused, the previous command staying in force."""
        try:
            lin, ang, clamped = clamp_twist(linear, angular, self.limits)
        except ValueError:
            self.counts['rejected_twists'] += 1
            raise
        self._lin, self._ang, self._in_tcp, self._t_cmd = lin, ang, bool(in_tcp_frame), t
        self.counts['twists'] += 1
        self.counts['clamped_twists'] += clamped
        return clamped

    def step(self, t, tcp_position, tcp_quaternion):
        """Advance to ``t`` [s] given the measured TCP pose (base frame, quaternion
        (w, x, y, z)). Returns ``(engaged, position, quaternion, twist6)``: the target
        pose and the base-frame twist it moves with (zero when the twist has lapsed)."""
        p = np.asarray(tcp_position, dtype=float)
        q = np.asarray(tcp_quaternion, dtype=float)
        lim = self.limits
        fresh = self._t_cmd is not None and t - self._t_cmd <= lim.deadman
        if not fresh:
            if self.engaged:
                self.counts['deadman_releases'] += 1
            self.engaged = False
            self._t_step = t
            return False, p.copy(), q.copy(), np.zeros(6)
        if not self.engaged:                   # grip at the measured pose
            self.engaged = True
            self.position, self.quaternion = p.copy(), q.copy()
            self._t_step = t
        # integrate the newest twist over the part of (t_step, t] it still covers (a twist
        # that arrived mid-interval counts from the interval's start: each interval is
        # integrated once, so the moved distance does not depend on the phase of the two
        # rates)
        dt = max(0.0, min(t, self._t_cmd + lim.twist_hold) - self._t_step)
        self._t_step = t
        lin, ang = self._lin, self._ang
        if self._in_tcp:
            lin, ang = Q.rotate(q, lin), Q.rotate(q, ang)
        moving = t <= self._t_cmd + lim.twist_hold
        twist = np.concatenate([lin, ang]) if moving else np.zeros(6)
        if dt > 0.0:
            self.position = self.position + lin * dt
            self.quaternion = Q.normalize(Q.multiply(Q.quat_from_rotvec(ang * dt),
                                                     self.quaternion))
        self._leash(p, q)
        return True, self.position.copy(), self.quaternion.copy(), twist

    def _leash(self, p, q):
        lim = self.limits
        d = self.position - p
        n = float(np.linalg.norm(d))
        if n > lim.max_lead:
            self.position = p + d * (lim.max_lead / n)
        if self.quaternion @ q < 0.0:
            self.quaternion = -self.quaternion
        r = Q.rotvec_from_quat(Q.relative(self.quaternion, q))
        a = float(np.linalg.norm(r))
        if a > lim.max_lead_rot:
            self.quaternion = Q.normalize(Q.multiply(
                Q.quat_from_rotvec(r * (lim.max_lead_rot / a)), q))


# ------------------------------------------------------------------------ a gamepad
@dataclass
class JoyMap:
    """A gamepad's ``sensor_msgs/Joy`` as a twist, as ``teleop_twist_joy`` maps it: each
    twist component is one axis (index into ``axes``; -1: none) times its scale at full
    deflection, and only while the enable button is held (the deadman: let go of it and
    no twist is sent, so the hand lets go). The defaults suit an Xbox-style pad in
    joy_node's layout: left stick x / y, right stick z / yaw, button 0 (A) enables."""
    linear_axes: tuple = (1, 0, 4)       #: axes of vx, vy, vz
    angular_axes: tuple = (-1, -1, 3)    #: axes of wx, wy, wz
    scale_linear: float = 0.1            #: [m/s] at full deflection
    scale_angular: float = 0.5           #: [rad/s] at full deflection
    enable_button: int = 0               #: held: the twist moves the hand (-1: always)

    def twist(self, axes, buttons):
        """(linear, angular) for one Joy message, or None while the enable button is not
        held; ValueError naming the field when an index is out of the message's range
        or an axis is not finite."""
        b = self.enable_button
        if b >= 0:
            if b >= len(buttons):
                raise ValueError(f'buttons has {len(buttons)} entries: enable_button {b} '
                                 'is not among them')
            if not buttons[b]:
                return None
        out = []
        for name, idx, scale in (('linear', self.linear_axes, self.scale_linear),
                                 ('angular', self.angular_axes, self.scale_angular)):
            v = np.zeros(3)
            for k, a in enumerate(idx):
                if a < 0:
                    continue
                if a >= len(axes):
                    raise ValueError(f'axes has {len(axes)} entries: the {name} axis '
                                     f'{"xyz"[k]} maps to index {a}')
                v[k] = float(axes[a]) * scale
            if not np.isfinite(v).all():
                raise ValueError(f'axes: non-finite value in the {name} axes {v.tolist()}')
            out.append(v)
        return out[0], out[1]


# ------------------------------------------------------------------------ the keyboard
#: key -> (axis 0-5 of the twist (vx, vy, vz, wx, wy, wz), sign): held keys move the hand
MOTION_KEYS = {
    'w': (0, +1), 's': (0, -1), 'a': (1, +1), 'd': (1, -1), 'q': (2, +1), 'e': (2, -1),
    'j': (3, +1), 'l': (3, -1), 'i': (4, +1), 'k': (4, -1), 'u': (5, +1), 'o': (5, -1),
}
#: key -> action of lfd_teleop_keyboard
ACTION_KEYS = {
    'r': 'record',      # start / stop recording (recorder/start, recorder/stop)
    'x': 'discard',     # remove the last demonstration (recorder/discard)
    'h': 'home',        # reset the arm to the task's home (sim/reset)
    'g': 'learn',       # learn from the kept demonstrations (learner/learn)
    'p': 'play',        # play the learned model back (playback/start)
    't': 'frame',       # twists in the base frame <-> the TCP frame
    '+': 'faster', '=': 'faster', '-': 'slower',
    ' ': 'stop',        # let go at once
    'Q': 'quit',
}


def key_help():
    """The key map as lines of text (printed on start and in the README)."""
    return [
        'move (hold):  w/s +x/-x   a/d +y/-y   q/e +z/-z',
        'rotate:       j/l +-roll (x)   i/k +-pitch (y)   u/o +-yaw (z)',
        't  twists in base / TCP frame     +/-  speed up / down     space  let go',
        'r  start / stop recording   x  discard the last demonstration   h  home',
        'g  learn from the kept demonstrations   p  play the model back   Q  quit',
    ]


class KeyboardTwist:
    """Twist from key presses: a terminal reports key repeats, not releases, so a key
    counts as held until ``hold`` s after its last repeat (longer than a terminal's
    initial repeat delay). Speeds scale by ``step`` per faster/slower key, within
    ``(min_scale, max_scale)`` of the base speeds ``linear`` [m/s] and ``angular``
    [rad/s]."""

    def __init__(self, linear=0.05, angular=0.3, hold=0.6, step=1.25, min_scale=0.1,
                 max_scale=5.0):
        self.linear, self.angular, self.hold, self.step = linear, angular, hold, step
        self.min_scale, self.max_scale = min_scale, max_scale
        self.scale = 1.0
        self.in_tcp = False
        self._axis = None        # (axis, sign) of the held key
        self._t_key = -1e9

    def press(self, t, key):
        """A key at ``t`` [s]: returns the action name of an action key, 'move' for a
        motion key, None for any other key."""
        if key in MOTION_KEYS:
            self._axis, self._t_key = MOTION_KEYS[key], t
            return 'move'
        action = ACTION_KEYS.get(key)
        if action == 'faster':
            self.scale = min(self.scale * self.step, self.max_scale)
        elif action == 'slower':
            self.scale = max(self.scale / self.step, self.min_scale)
        elif action == 'frame':
            self.in_tcp = not self.in_tcp
        elif action == 'stop':
            self._axis = None
        return action

    def twist(self, t):
        """(6,) twist at ``t`` (linear [m/s], angular [rad/s]), or None when no key is
        held (nothing to send: the hand's deadman lets go)."""
        if self._axis is None or t - self._t_key > self.hold:
            self._axis = None
            return None
        axis, sign = self._axis
        out = np.zeros(6)
        out[axis] = sign * self.scale * (self.linear if axis < 3 else self.angular)
        return out
