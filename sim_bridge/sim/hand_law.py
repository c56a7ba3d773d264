"""The scripted teacher's hand: a compliant spring-damper pulling the TCP to where it wants it.

A person guiding a gravity-compensated arm holds it with a compliant arm of their own;
to first order that is a Cartesian spring-damper between the hand's intended pose and the
robot's, plus a feed-forward of the intended velocity (people move their hand, they do
not wait for the error to build up). With the pen on the whiteboard the hand aims at
the board surface and pushes an intended force on top of that spring, and feels through
the arm how hard the pen presses (an integral correction on the measured contact force).
The spring makes the hand find the board from a distance and keeps the pen on it when
joint friction pulls it away; in contact it adds nothing and the push is the force.

The wrench :meth:`TeacherHand.wrench` returns acts at the TCP point, axes of ``base``
(the simulation applies it to ``panda_link7``, above the F/T sensor, so the sensor sees
only the tool-environment contact):

.. math::

    F = K_p (x_d - x) + D_p (\\dot x_d - \\dot x) + K_i \\int (x_d - x)\\, dt, \\qquad
    \\tau = K_r\\, 2 \\log(q_d \\bar q) + D_r (\\omega_d - \\omega)

(the slow integral, clamped, is the person watching the line and correcting an offset
that joint friction leaves), and, when a press force :math:`f_d` is given,
:math:`f_d + I` added along the press direction (a base axis, or any unit vector
given with the target: a tilted or curved surface's normal), with
:math:`\\dot I = k_i (f_d - \\bar f)`, :math:`|I| \\le I_{max}` (the target on the press
axis is then the contact surface). The integral runs while the pen is felt on the board
(:math:`\\bar f \\ge` ``contact_threshold``) or the target is at rest on the surface
(then, not feeling the board, the hand pushes harder, as a person does, which also
overcomes the joints' stiction) -- not during the approach, where it would wind up and
slam the pen onto the board. :math:`\\bar f` is the measured contact force through a
first-order low-pass of time constant ``force_filter_time`` (what a person feels is an
average; MuJoCo's sliding contact makes and breaks every few steps, see the
demonstrator docs). Force and torque are clipped to what a hand can do.

Velocities come from the published pose by backward differences in simulated time
(:class:`PoseDifferentiator`); there is no pose noise in the simulation, and a 1 ms
difference lags by half a step.

Pure numpy (scalar float arithmetic inside the 1 kHz path: cheaper than numpy calls on
3- and 4-vectors).
"""
import math

import numpy as np

from lfd_ros.core.quaternion import rotvec_between1

__all__ = ['HandGains', 'TeacherHand', 'PoseDifferentiator']


class HandGains:
    """Gains of the hand (a person's arm is a few hundred N/m stiff).

    Parameters
    ----------
    k_pos : float [N/m]. d_pos : float [N s/m]. k_rot : float [Nm/rad].
    d_rot : float [Nm s/rad].
    ki_pos : float [N/(m s)]. Integral gain on the position error (visual correction).
    position_integral_limit : float [N]. Clamp of that correction, per axis.
    force_ki : float [1/s]. Integral gain on the contact-force error.
    force_filter_time : float [s]. Time constant of the felt (low-passed) contact force.
    force_integral_limit : float [N]. Clamp of the integral correction.
    contact_threshold : float [N]. Felt force above which the pen counts as on the board.
    max_force : float [N]. max_torque : float [Nm]. Per-component clip of the output.
    """

    __slots__ = ('k_pos', 'd_pos', 'k_rot', 'd_rot', 'ki_pos', 'position_integral_limit',
                 'force_ki', 'force_filter_time',
                 'force_integral_limit', 'contact_threshold', 'max_force', 'max_torque')

    def __init__(self, k_pos=1000.0, d_pos=150.0, k_rot=40.0, d_rot=4.0, ki_pos=3000.0,
                 position_integral_limit=8.0, force_ki=20.0, force_filter_time=0.05,
                 force_integral_limit=10.0, contact_threshold=0.3,
                 max_force=60.0, max_torque=8.0):
        self.k_pos, self.d_pos = float(k_pos), float(d_pos)
        self.k_rot, self.d_rot = float(k_rot), float(d_rot)
        self.ki_pos = float(ki_pos)
        self.position_integral_limit = float(position_integral_limit)
        self.force_ki = float(force_ki)
        self.force_filter_time = float(force_filter_time)
        self.force_integral_limit = float(force_integral_limit)
        self.contact_threshold = float(contact_threshold)
        self.max_force, self.max_torque = float(max_force), float(max_torque)


def _clip(v, limit):
    return limit if v > limit else (-limit if v < -limit else v)


class TeacherHand:
    """The hand law of the module docstring, with its force-integral state.

    Parameters
    ----------
    gains : HandGains
    press_axis : int. Base axis (0 = x) along which the hand presses when asked to.
    press_sign : float. +1: pressing pushes the tool towards +axis (the whiteboard lies
        in +x, so the pen presses with F_x > 0 as the F/T sensor reports it).
    """

    def __init__(self, gains=None, press_axis=0, press_sign=1.0):
        self.gains = gains or HandGains()
        self.press_axis = int(press_axis)
        self.press_sign = float(press_sign)
        self.integral = 0.0       # force correction [N], along +press direction
        self.felt_force = 0.0     # low-passed measured press force [N]
        self.position_integral = np.zeros(3)   # visual position correction [N]
        self.out = np.zeros(6)

    def reset(self):
        """Forget the integrals and the felt force."""
        self.integral = 0.0
        self.felt_force = 0.0
        self.position_integral[:] = 0.0

    def wrench(self, dt, position, quaternion, velocity, omega, target_position,
               target_quaternion, target_velocity, target_omega, press=math.nan,
               measured_press=0.0, press_direction=None):
        """Hand wrench (6,) [N, Nm] at the TCP, base axes (the returned array is reused).

        Parameters
        ----------
        dt : float [s]. Time since the previous call (integral step).
        position, velocity : sequence of 3 floats [m], [m/s]. Measured TCP.
        quaternion : sequence of 4 floats (w, x, y, z). omega : 3 floats [rad/s], base axes.
        target_* : the intended pose and its rates, same conventions.
        press : float [N]. Intended pressing force along the press direction, added to
            the spring-damper (whose target is then the contact surface); NaN = none.
        measured_press : float [N]. Contact force along the press direction from the F/T
            sensor (tool on environment, so > 0 when pressing).
        press_direction : None or 3 floats (unit vector, base axes). The direction the
            hand pushes in (a tilted or curved surface's inward normal); None: the
            ``press_axis`` with ``press_sign``. ``measured_press`` is then the F/T
            force along it.
        """
        g = self.gains
        out = self.out
        pi = self.position_integral
        pressing = press == press      # not NaN
        if press_direction is None:
            a, s = self.press_axis, self.press_sign
            for i in range(3):
                e = target_position[i] - position[i]
                if pressing and i == a:
                    pi[i] = 0.0            # the force integral owns the press axis
                else:
                    pi[i] = _clip(pi[i] + g.ki_pos * dt * e, g.position_integral_limit)
                out[i] = g.k_pos * e + g.d_pos * (target_velocity[i] - velocity[i]) + pi[i]
            v_press = s * target_velocity[a]
        else:
            n0, n1, n2 = press_direction[0], press_direction[1], press_direction[2]
            e0, e1, e2 = (target_position[0] - position[0], target_position[1] - position[1],
                          target_position[2] - position[2])
            if pressing:
                # the force integral owns the press direction: the position integral
                # acts across it only
                en = e0 * n0 + e1 * n1 + e2 * n2
                e0, e1, e2 = e0 - en * n0, e1 - en * n1, e2 - en * n2
            pi[0] = _clip(pi[0] + g.ki_pos * dt * e0, g.position_integral_limit)
            pi[1] = _clip(pi[1] + g.ki_pos * dt * e1, g.position_integral_limit)
            pi[2] = _clip(pi[2] + g.ki_pos * dt * e2, g.position_integral_limit)
            if pressing:
                pn = pi[0] * n0 + pi[1] * n1 + pi[2] * n2
                pi[0], pi[1], pi[2] = pi[0] - pn * n0, pi[1] - pn * n1, pi[2] - pn * n2
            for i in range(3):
                out[i] = g.k_pos * (target_position[i] - position[i]) \
                    + g.d_pos * (target_velocity[i] - velocity[i]) + pi[i]
            v_press = target_velocity[0] * n0 + target_velocity[1] * n1 \
                + target_velocity[2] * n2
        ex, ey, ez = rotvec_between1(target_quaternion, quaternion)
        out[3] = g.k_rot * ex + g.d_rot * (target_omega[0] - omega[0])
        out[4] = g.k_rot * ey + g.d_rot * (target_omega[1] - omega[1])
        out[5] = g.k_rot * ez + g.d_rot * (target_omega[2] - omega[2])
        tf = g.force_filter_time
        alpha = 1.0 if tf <= dt else dt / tf
        self.felt_force += alpha * (measured_press - self.felt_force)
        if pressing:
            if self.felt_force >= g.contact_threshold or abs(v_press) < 1e-3:
                self.integral = _clip(
                    self.integral + g.force_ki * dt * (press - self.felt_force),
                    g.force_integral_limit)
            if press_direction is None:
                out[a] += s * (press + self.integral)
            else:
                f = press + self.integral
                out[0] += f * n0
                out[1] += f * n1
                out[2] += f * n2
        elif self.integral:
            self.integral = 0.0
        for i in range(3):
            out[i] = _clip(out[i], g.max_force)
            out[i + 3] = _clip(out[i + 3], g.max_torque)
        return out


class PoseDifferentiator:
    """TCP linear and angular velocity by backward differences of stamped poses.

    ``update(t, position, quaternion)`` returns ``(velocity (3,), omega (3,))`` (reused
    arrays, base axes, m/s and rad/s): the displacement, and the rotation vector of
    ``q_k conj(q_{k-1})``, over ``t_k - t_{k-1}``. The first pose after construction or
    :meth:`reset`, a pose whose stamp does not advance, or a step longer than
    ``max_gap`` [s] gives zero velocity (it restarts the difference).
    """

    def __init__(self, max_gap=0.05):
        self.max_gap = float(max_gap)
        self.velocity = np.zeros(3)
        self.omega = np.zeros(3)
        self._t = None
        self._p = [0.0, 0.0, 0.0]               # Python floats: cheap scalar arithmetic
        self._q = [1.0, 0.0, 0.0, 0.0]

    def reset(self):
        self._t = None
        self.velocity[:] = 0.0
        self.omega[:] = 0.0

    def update(self, t, position, quaternion):
        v, w = self.velocity, self.omega
        dt = None if self._t is None else t - self._t
        if dt is None or dt <= 0.0 or dt > self.max_gap:
            v[:] = 0.0
            w[:] = 0.0
        else:
            inv = 1.0 / dt
            p = self._p
            v[0] = (position[0] - p[0]) * inv
            v[1] = (position[1] - p[1]) * inv
            v[2] = (position[2] - p[2]) * inv
            rx, ry, rz = rotvec_between1(quaternion, self._q)
            w[0], w[1], w[2] = rx * inv, ry * inv, rz * inv
        self._t = t
        self._p = [float(position[0]), float(position[1]), float(position[2])]
        self._q = [float(quaternion[0]), float(quaternion[1]), float(quaternion[2]),
                   float(quaternion[3])]
        return v, w
