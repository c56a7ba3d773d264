"""The person's hand inside the simulation: the hand's intent, rendered by stamp, and its
spring-damper (:class:`~sim_bridge.sim.hand_law.TeacherHand`) run at the physics rate.

A person guiding the arm changes what they *want* (where the tool should go, how hard
the pen should press) on a 10-100 ms scale; what makes the guiding a 1 kHz loop is the
hand's compliance reacting to the arm's motion and to the felt contact force. So the
loop runs here, next to the physics, and only the intent crosses a process boundary:

* target pose (position [m], quaternion (w, x, y, z), base axes),
* target twist (linear [m/s], angular [rad/s], base axes; the hand's feed-forward),
* press: a force vector [N] (base axes) = the intended pressing force along the unit
  press direction (a surface's inward normal); the zero vector = no pressing.

Each is a stamped stream rendered at the simulated time by
:class:`lfd_ros.core.control.setpoints.SetpointTrack` (linear / slerp between the two
samples around ``t``, as the controller renders its setpoints). The intent at ``t`` is
*available* when every stream has a sample stamped at or after ``t``
(:meth:`HandIntent.covers`): in lockstep the simulation steps only that far, so the
stepping is a function of the stamps alone (deterministic), and waits when its clock
passes the newest intent.

:meth:`SimulatedHand.wrench` returns the hand wrench at the TCP (base axes, acting on
``panda_link7`` above the F/T sensor) from the state at ``t`` and the F/T reading the
demonstrator used to feel (the compensated contact force, projected on the press
direction, or the last one pressed in: before the first press of a grip the hand feels
nothing, where the teacher felt along its task's press axis; the pen is off the board
then). With intent samples at every physics step it is the wrench the scripted teacher
computed in its own process before (test_sim_hand.py checks it to 1e-12). A press of
exactly 0 N is no press (the zero vector).

Pure numpy (no rclpy, no mujoco).
"""
import math

import numpy as np

from lfd_ros.core.control.setpoints import SetpointTrack
from sim_bridge.sim.hand_law import HandGains, PoseDifferentiator, TeacherHand

__all__ = ['HandIntent', 'SimulatedHand']


class HandIntent:
    """The hand's intent as three stamped streams (pose, twist, press), rendered by stamp.

    Stamps [s] are the simulation's clock. ``max_extrapolation`` [s]: past the newest
    stamp the last segment is extrapolated that long, then held (realtime only: in
    lockstep the caller never renders past :meth:`newest`).
    """

    def __init__(self, capacity=256, max_extrapolation=0.02, max_gap=0.1):
        kw = dict(capacity=capacity, max_extrapolation=max_extrapolation, max_gap=max_gap,
                  stamp_tolerance=1e12)          # one clock, ours: every stamp is usable
        self.position = SetpointTrack((3,), **kw)
        self.quaternion = SetpointTrack((4,), quaternion=True, **kw)
        self.twist = SetpointTrack((6,), **kw)
        self.press = SetpointTrack((3,), **kw)
        self._tracks = (self.position, self.quaternion, self.twist, self.press)
        self.velocity = np.zeros(3)
        self.omega = np.zeros(3)

    def clear(self, position=(0.0, 0.0, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0)):
        """Forget all samples (the hand let go)."""
        self.position.reset(position)
        self.quaternion.reset(quaternion)
        self.twist.reset(np.zeros(6))
        self.press.reset(np.zeros(3))

    def newest(self):
        """Stamp [s] up to which every stream has intent, or None (no complete intent)."""
        s = [tr.newest_stamp for tr in self._tracks]
        return None if None in s else min(s)

    def covers(self, t):
        """True if the intent at ``t`` [s] is known (every stream has a sample >= t)."""
        s = self.newest()
        return s is not None and s >= t

    def push_pose(self, stamp, position, quaternion, t_now):
        self.position.push(stamp, position, t_now)
        return self.quaternion.push(stamp, quaternion, t_now)

    def push_twist(self, stamp, twist, t_now):
        return self.twist.push(stamp, twist, t_now)

    def push_press(self, stamp, force, t_now):
        return self.press.push(stamp, force, t_now)

    def sample(self, t):
        """(position (3,), quaternion (4,), velocity (3,), omega (3,), press [N] or NaN,
        press direction (3,) or None) at ``t`` [s]; internal buffers."""
        p = self.position.sample(t)
        q = self.quaternion.sample(t)
        tw = self.twist.sample(t)
        self.velocity[:] = tw[:3]
        self.omega[:] = tw[3:]
        f = self.press.sample(t)
        fx, fy, fz = float(f[0]), float(f[1]), float(f[2])
        mag = math.sqrt(fx * fx + fy * fy + fz * fz)
        if mag > 0.0:
            inv = 1.0 / mag
            return p, q, self.velocity, self.omega, mag, (fx * inv, fy * inv, fz * inv)
        return p, q, self.velocity, self.omega, math.nan, None


class SimulatedHand:
    """The hand law of :class:`TeacherHand` fed by a :class:`HandIntent` at each step.

    Parameters
    ----------
    gains : HandGains
    intent : HandIntent, optional (a new one by default).
    """

    def __init__(self, gains=None, intent=None):
        self.law = TeacherHand(gains or HandGains())
        self.intent = intent or HandIntent()
        self.diff = PoseDifferentiator()
        self._t_prev = None
        self._felt_direction = None     # the direction last pressed in

    def reset(self):
        """Forget the integrals, the felt force and the velocity estimate (new grip)."""
        self.law.reset()
        self.diff.reset()
        self._t_prev = None
        self._felt_direction = None

    def observe(self, t, position, quaternion):
        """The TCP pose of the state at ``t`` [s] (each step while engaged: the velocity
        estimate by backward differences, as the demonstrator's)."""
        self.diff.update(t, position.tolist(), quaternion.tolist())

    def wrench(self, t, position, quaternion, ft_force):
        """Hand wrench (6,) [N, Nm] at the TCP, base axes, for the state at ``t`` [s]
        (after :meth:`observe`), with the F/T contact force ``ft_force`` (first 3 values
        [N]: tool on environment, base axes) felt along the press direction. Arrays in;
        the returned array is reused."""
        dt = 1e-3 if self._t_prev is None else min(max(t - self._t_prev, 1e-5), 0.05)
        self._t_prev = t
        tp, tq, tv, tw, press, direction = self.intent.sample(t)
        # Python floats, not numpy scalars, into the scalar law (several times cheaper)
        position, quaternion = position.tolist(), quaternion.tolist()
        ft_force = ft_force[:3].tolist()
        tp, tq, tv, tw = tp.tolist(), tq.tolist(), tv.tolist(), tw.tolist()
        # the felt force: the contact force along the direction pressed in now, or last
        # (the teacher's hand kept feeling along its press axis between presses)
        if direction is not None:
            self._felt_direction = direction
        n = self._felt_direction
        measured = 0.0 if n is None else \
            ft_force[0] * n[0] + ft_force[1] * n[1] + ft_force[2] * n[2]
        return self.law.wrench(dt, position, quaternion, self.diff.velocity.tolist(),
                               self.diff.omega.tolist(), tp, tq, tv, tw, press, measured,
                               direction)
