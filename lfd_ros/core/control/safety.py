"""The controller's safety layer near a person (issue 20; pure numpy, no rclpy).

Applied around the law in lfd_controller, identically for the numpy and the compiled
backend (the law's inputs are limited before the tick, the joint-limit term is added
after it), so the two backends stay equal to the last bit:

* :func:`clamp_wrench` / :func:`clamp_stiffness`: a commanded force / torque above a
  maximum (by norm, direction kept) and a stiffness block with an eigenvalue above a
  maximum (eigenvectors kept) are clamped when the setpoint arrives;
* :class:`SpeedLimiter`: the rendered reference moves at most ``max_speed`` [m/s] and
  ``max_angular_speed`` [rad/s], so a far setpoint is approached, not jumped to;
* :func:`clip_pose_error`: the pose error the spring acts on is clipped by norm
  (translation and rotation separately, direction kept): a bounded spring;
* :class:`JointLimitTerm`: a repulsion torque near the joint position limits and a
  damping torque above a fraction of the joint velocity limits;
* :class:`CommanderGuard`: at most N publishers per setpoint topic;
* :class:`ReflexHold`: the state of the arm's collision reflex (lfd_sim's ``reflex``).

Every limit is an exact no-op below its threshold (the inputs pass through unchanged,
bit for bit). Units: m, rad, s, N, Nm; quaternions (w, x, y, z). docs/safety.md.
"""
import math

import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.core.control.terms import orientation_error

__all__ = ['clip_norm', 'clamp_wrench', 'clamp_stiffness', 'clip_pose_error',
           'SpeedLimiter', 'JointLimitTerm', 'CommanderGuard', 'ReflexHold']


def clip_norm(v, limit):
    """Scale ``v`` (in place) to norm ``limit`` if its norm is above it; True if clipped.
    ``limit`` <= 0 or inf: no limit."""
    if not 0.0 < limit < math.inf:
        return False
    n = math.sqrt(float(v @ v))
    if n <= limit:
        return False
    v *= limit / n
    return True


def clamp_wrench(wrench, max_force, max_torque):
    """A wrench (6,) [N, Nm] with its force and torque clipped by norm to ``max_force``
    [N] / ``max_torque`` [Nm] (direction kept); returns (wrench, clamped?). The input
    itself is returned unchanged when below both."""
    w = np.array(wrench, dtype=float)
    f = clip_norm(w[:3], max_force)
    t = clip_norm(w[3:], max_torque)
    return (w, True) if (f or t) else (wrench, False)


def _clamp_block(block, high):
    lam, v = np.linalg.eigh(block)
    if not np.max(lam) > high:
        return block, False
    return (v * np.minimum(lam, high)) @ v.T, True


def clamp_stiffness(k, max_translational, max_rotational):
    """A stiffness (6, 6) [N/m, Nm/rad] with each 3x3 diagonal block's eigenvalues clamped
    to ``max_translational`` / ``max_rotational`` (eigenvectors kept; the cross blocks
    scaled by the same congruence so that K stays positive semi-definite). Returns
    (k, clamped?); ``k`` itself when no eigenvalue is above its maximum."""
    k = np.asarray(k, dtype=float)
    a, ca = _clamp_block(k[:3, :3], max_translational)
    b, cb = _clamp_block(k[3:, 3:], max_rotational)
    if not (ca or cb):
        return k, False
    out = k.copy()
    out[:3, :3], out[3:, 3:] = a, b
    if np.any(k[:3, 3:]):
        # T = blkdiag(T_a, T_b), T_x = V sqrt(lam_c / lam) V^T: K' = T K T is PSD
        def factor(block, high):
            lam, v = np.linalg.eigh(block)
            lam = np.maximum(lam, 0.0)
            f = np.where(lam > 0.0, np.sqrt(np.minimum(lam, high) / np.where(lam > 0.0, lam,
                                                                            1.0)), 0.0)
            return (v * f) @ v.T
        c = factor(k[:3, :3], max_translational) @ k[:3, 3:] @ factor(k[3:, 3:],
                                                                      max_rotational)
        out[:3, 3:], out[3:, :3] = c, c.T
    return 0.5 * (out + out.T), True


def clip_pose_error(position, quaternion, position_d, quaternion_d, max_error,
                    max_angle, out_position, out_quaternion):
    """The desired pose with its error to the measured one clipped by norm.

    ``out_position`` = ``position + e * max_error / |e|`` (e = p_d - p) if ``|e| >
    max_error`` [m], else ``position_d`` (copied unchanged); ``out_quaternion`` =
    ``exp(r_c / 2) * q`` with ``r_c`` the rotation error ``r = 2 log(q_d conj(q))`` clipped
    to ``max_angle`` [rad], else ``quaternion_d``. The law's spring then acts on the
    clipped error (the same direction). Returns (translation clipped?, rotation clipped?).
    """
    e = np.subtract(position_d, position)
    ct = clip_norm(e, max_error)
    if ct:
        np.add(position, e, out=out_position)
    else:
        out_position[:] = position_d
    r = orientation_error(quaternion_d, quaternion)
    cr = clip_norm(r, max_angle)
    if cr:
        out_quaternion[:] = Q.normalize(Q.multiply(Q.quat_from_rotvec(r), quaternion))
    else:
        out_quaternion[:] = quaternion_d
    return ct, cr


class SpeedLimiter:
    """The rendered reference pose with a bounded speed.

    Each :meth:`step` moves the held pose towards the target by at most ``max_speed * dt``
    [m] and ``max_angular_speed * dt`` [rad] (straight line, shortest rotation); a target
    within that reach is taken exactly (a reference slower than the limit passes through
    bit for bit). 0 or inf: no limit on that part.
    """

    def __init__(self, max_speed, max_angular_speed):
        self.max_speed = float(max_speed)
        self.max_angular_speed = float(max_angular_speed)
        self.position = np.zeros(3)
        self.quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.initialized = False
        self.limited = (False, False)
        #: the held pose's twist [m/s, rad/s] (6,) of the last step, where it was limited
        self.velocity = np.zeros(6)
        self._e = np.zeros(3)

    def reset(self, position, quaternion):
        """Hold ``position`` [m], ``quaternion`` (w, x, y, z) (a hold of the measured pose)."""
        self.position[:] = position
        self.quaternion[:] = quaternion
        self.initialized = True

    def step(self, position, quaternion, dt):
        """The limited pose (the held arrays) for the target ``position``, ``quaternion``
        after ``dt`` [s]; :attr:`limited` says which part was limited."""
        if not self.initialized:
            self.reset(position, quaternion)
            self.limited = (False, False)
            return self.position, self.quaternion
        e = np.subtract(position, self.position, out=self._e)
        lt = clip_norm(e, self.max_speed * dt)
        if lt:
            self.position += e
            self.velocity[:3] = e / dt
        else:
            self.position[:] = position
        r = orientation_error(quaternion, self.quaternion)
        lr = clip_norm(r, self.max_angular_speed * dt)
        if lr:
            self.quaternion[:] = Q.normalize(Q.multiply(Q.quat_from_rotvec(r),
                                                        self.quaternion))
            self.velocity[3:] = r / dt
        else:
            self.quaternion[:] = quaternion
        self.limited = (lt, lr)
        return self.position, self.quaternion


class JointLimitTerm:
    """Joint torques [Nm] (n,) that keep the arm off its joint limits.

    * position: within ``band`` [rad] of a limit a repulsion rising linearly from 0 at the
      band's edge to ``max_torque`` [Nm] at the limit (and held beyond it), pointing away
      from the limit (crisp_controllers: 0.1 rad, 5 Nm);
    * velocity: above ``onset * fraction * v_max`` a damping ``-gain_i (|dq| - v_on)
      sign(dq)`` [Nm s/rad], so a joint is braked before ``fraction * v_max``; ``gain_i``
      = ``gain`` scaled by the joint's share of the largest torque limit (``torque_limits``;
      the wrist's small inertia would make the full gain chatter at 1 kHz).

    Zero (exactly) away from the limits. ``enabled`` False: always zero.
    """

    def __init__(self, q_lower, q_upper, v_max, band=0.1, max_torque=5.0, fraction=0.8,
                 gain=20.0, onset=0.75, torque_limits=None):
        self.q_lower = np.asarray(q_lower, float)
        self.q_upper = np.asarray(q_upper, float)
        self.v_max = np.asarray(v_max, float)
        self.band = float(band)
        self.max_torque = float(max_torque)
        self.onset, self.fraction = float(onset), float(fraction)
        self.v_on = onset * fraction * self.v_max
        self.gain = float(gain)
        share = (np.ones(self.v_max.size) if torque_limits is None else
                 np.asarray(torque_limits, float) / np.max(torque_limits))
        self.gains = self.gain * share
        self.enabled = self.band > 0.0 or self.gain > 0.0
        self.tau = np.zeros(self.q_lower.size)

    def torque(self, q, dq):
        """The term (n,) [Nm] at ``q`` [rad], ``dq`` [rad/s] (an internal buffer); the
        number of joints it acts on is :attr:`n_active`."""
        tau = self.tau
        tau[:] = 0.0
        if not self.enabled:
            self.n_active = 0
            return tau
        if self.band > 0.0:
            lo = np.clip(1.0 - (q - self.q_lower) / self.band, 0.0, 1.0)
            hi = np.clip(1.0 - (self.q_upper - q) / self.band, 0.0, 1.0)
            tau += self.max_torque * (lo - hi)
        if self.gain > 0.0:
            over = np.abs(dq) - self.v_on
            np.maximum(over, 0.0, out=over)
            tau -= self.gains * over * np.sign(dq)
        self.n_active = int(np.count_nonzero(tau))
        return tau


class CommanderGuard:
    """At most ``max_publishers`` publishers per setpoint topic ("one commander").

    :meth:`update` takes, per topic key, the publishers seen (node names with namespace);
    a topic with more than the limit is refused until the count is back within it.
    """

    def __init__(self, max_publishers=1):
        self.max_publishers = int(max_publishers)
        self.refused = {}        # key -> publishers while refused
        self.n_refusals = 0      # times a topic went from accepted to refused

    def update(self, publishers):
        """``publishers``: {key: [name, ...]}. Returns the messages of the changes
        (refused: the names; accepted again)."""
        changes = []
        for key, names in publishers.items():
            too_many = self.max_publishers > 0 and len(names) > self.max_publishers
            if too_many and key not in self.refused:
                self.n_refusals += 1
                changes.append(f'{key}: {len(names)} publishers ({", ".join(names)}) > '
                               f'max_setpoint_publishers {self.max_publishers}: nothing '
                               'on it is applied until only one commander is left')
            elif not too_many and key in self.refused:
                changes.append(f'{key}: {len(names)} publisher(s) again: accepted')
            if too_many:
                self.refused[key] = list(names)
            else:
                self.refused.pop(key, None)
        return changes

    def accepts(self, key):
        return key not in self.refused


class ReflexHold:
    """The state of the arm's collision reflex (DiagnosticStatus levels on ``reflex``).

    :meth:`on_status` with ERROR holds (the controller holds its reference at the measured
    pose each tick, no force integration); with OK it releases, and the next tick resumes
    from the measured pose once (:meth:`take_release`).
    """

    def __init__(self):
        self.holding = False
        self._released = False
        self.n_reflexes = 0
        self.reason = ''

    def on_status(self, error, reason=''):
        """``error``: the level is ERROR. Returns True if the state changed."""
        if error and not self.holding:
            self.holding, self.reason = True, reason
            self.n_reflexes += 1
            return True
        if not error and self.holding:
            self.holding, self._released = False, True
            return True
        return False

    def take_release(self):
        """True once after a release (then False until the next one)."""
        r, self._released = self._released, False
        return r
