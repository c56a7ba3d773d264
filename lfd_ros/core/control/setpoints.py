"""Stamped setpoint streams rendered at the controller rate, by their header stamps.

Pure numpy (no rclpy): used by ``lfd_controller`` (:mod:`lfd_ros.nodes.controller`) and its tests.

Why by stamp and not by arrival: a setpoint ``k`` of ``lfd_playback`` carries the time
``t_k`` at which the arm should be there (simulated time in the sim, robot time on the
arm). Rendering it at ``t_k`` makes the reference a function of the stamps alone, so
what the arm is asked to do does not depend on when, under the machine's load, the
message happened to arrive: a lockstep simulation is then repeatable run after run, and
the tracking error measured against the setpoint stamps is the controller's, not a
transport delay. ``lfd_playback`` stamps each setpoint ``lookahead`` seconds ahead of
its publication so that the two setpoints around "now" have always arrived.

Rendering (:class:`SetpointTrack`)
    linear (vectors) or slerp (unit quaternions, sign-continuous) between the two
    stamped setpoints around ``t``; the segment velocity ``(v_{k+1} - v_k) / (t_{k+1} -
    t_k)`` (angular velocity in base axes for quaternions) is the exact derivative of that
    rendering, and the acceleration is the difference of neighbouring segment velocities
    (piecewise constant: the caller low-pass filters it).
    Past the newest stamp (a publisher without lookahead, or a stream that stopped), the
    last segment is extrapolated for at most ``max_extrapolation`` s, then held.
    Setpoints further apart than ``max_gap`` are not interpolated: the new value is a step
    at its stamp (sparse "go there" commands keep their meaning).
    The first setpoint after :meth:`~SetpointTrack.reset` ramps from the held value at
    the time it arrived to the setpoint at its stamp (or steps, if that stamp is not in
    the future).
Stamps that cannot be used
    zero stamps (a publisher that does not stamp) and stamps more than
    ``stamp_tolerance`` s away from the controller clock (another clock: wall time
    against simulated time) are replaced by the arrival time; stamps not newer than the
    newest one are dropped (an equal stamp replaces the value). The caller counts these.
"""
import bisect
import math

import numpy as np

from lfd_ros.core import quaternion as Q

__all__ = ['SetpointTrack', 'LatestBefore', 'ACCEPTED', 'REPLACED', 'RESTAMPED', 'DROPPED']

ACCEPTED, REPLACED, RESTAMPED, DROPPED = 'accepted', 'replaced', 'restamped', 'dropped'


class SetpointTrack:
    """A stream of stamped setpoints, rendered at any time (see the module docstring).

    Parameters
    ----------
    shape : tuple
        Shape of one value: ``(3,)`` position [m], ``(6,)`` wrench [N, Nm], ``(6, 6)``
        stiffness, or ``(4,)`` with ``quaternion=True`` (w, x, y, z).
    quaternion : bool
        Values are unit quaternions: slerp, sign continuity, angular velocity (3,).
    capacity : int
        Setpoints kept (the oldest half is dropped when full).
    max_extrapolation : float
        Longest extrapolation past the newest stamp [s] (0: hold at once).
    max_gap : float
        Stamps further apart than this [s] are a step, not a ramp.
    stamp_tolerance : float
        Stamps further than this [s] from the caller's clock are replaced by it.
    """

    def __init__(self, shape, quaternion=False, capacity=64, max_extrapolation=0.02,
                 max_gap=0.1, stamp_tolerance=1.0):
        self.shape = tuple(shape)
        self.quaternion = bool(quaternion)
        if self.quaternion and self.shape != (4,):
            raise ValueError('a quaternion track has shape (4,)')
        self.vshape = (3,) if self.quaternion else self.shape
        self.capacity = int(capacity)
        if self.capacity < 4:
            raise ValueError('capacity must be >= 4')
        self.max_extrapolation = float(max_extrapolation)
        self.max_gap = float(max_gap)
        self.stamp_tolerance = float(stamp_tolerance)
        self.t = np.zeros(self.capacity)
        self.v = np.zeros((self.capacity,) + self.shape)
        self.rate = np.zeros((self.capacity,) + self.vshape)   # velocity of segment i -> i+1
        self.accel = np.zeros((self.capacity,) + self.vshape)  # its acceleration (see _segment)
        self._tl = [0.0] * self.capacity       # the stamps as floats, for bisect in sample()
        self.step = np.zeros(self.capacity, dtype=bool)        # segment i -> i+1 is a step
        self.n = 0
        self.anchored = False                  # point 0 is the held value (no extrapolation)
        self.held = np.zeros(self.shape)
        if self.quaternion:
            self.held[0] = 1.0
        self.value = self.held.copy()          # output buffers of sample()
        self.velocity = np.zeros(self.vshape)
        self.acceleration = np.zeros(self.vshape)
        self._moving = False                   # velocity / acceleration may be non-zero

    # -- input -----------------------------------------------------------------------
    def reset(self, value):
        """Forget all setpoints and hold ``value`` (no motion) until the next push."""
        self.n = 0
        self.anchored = False
        self.held[...] = value
        if self.quaternion:
            self.held /= np.linalg.norm(self.held)

    @property
    def newest_stamp(self):
        """Stamp of the newest setpoint [s], or None."""
        return float(self.t[self.n - 1]) if self.n else None

    def push(self, stamp, value, t_now):
        """Add the setpoint ``value`` stamped ``stamp`` [s], arrived at ``t_now`` [s].

        Returns one of ACCEPTED, REPLACED (same stamp as the newest), RESTAMPED (the
        stamp was unusable: placed at ``t_now``), DROPPED (older than the newest).
        """
        status = ACCEPTED
        if stamp <= 0.0 or abs(stamp - t_now) > self.stamp_tolerance:
            stamp, status = t_now, RESTAMPED
        n = self.n
        if n:
            last = self.t[n - 1]
            if stamp < last:
                return DROPPED
            if stamp == last:
                self._store(n - 1, value)
                if n >= 2:
                    self._segment(n - 2)
                return REPLACED if status == ACCEPTED else status
        if n == 0:
            if stamp > t_now:                    # a ramp from what is held now
                self._append(t_now, self.held)
                self.anchored = True
        if self.n == self.capacity:
            keep = self.capacity // 2
            self.t[:keep] = self.t[self.n - keep:self.n]
            self.v[:keep] = self.v[self.n - keep:self.n]
            self.rate[:keep] = self.rate[self.n - keep:self.n]
            self.accel[:keep] = self.accel[self.n - keep:self.n]
            self.step[:keep] = self.step[self.n - keep:self.n]
            self._tl[:keep] = self._tl[self.n - keep:self.n]
            self.n = keep
            self.anchored = False
        self._append(stamp, value)
        if self.n >= 2:
            self._segment(self.n - 2)
        return status

    def _store(self, i, value):
        v = self.v[i]
        v[...] = value
        if self.quaternion:
            v /= math.sqrt(float(np.dot(v, v)))
            ref = self.v[i - 1] if i > 0 else self.held
            if float(np.dot(v, ref)) < 0.0:      # sign continuity: the short arc
                v *= -1.0

    def _append(self, stamp, value):
        i = self.n
        self.t[i] = stamp
        self._tl[i] = float(stamp)
        self._store(i, value)
        self.rate[i] = 0.0
        self.accel[i] = 0.0
        self.step[i] = False
        self.n = i + 1

    def _segment(self, i):
        """Velocity of the segment i -> i+1 (zero and a step when the gap is too long), and
        its acceleration: the difference to the previous segment's velocity over the
        distance of the two segments' mid-points (zero after a step)."""
        dt = self.t[i + 1] - self.t[i]
        self.accel[i] = 0.0
        if dt <= 0.0 or dt > self.max_gap:
            self.rate[i] = 0.0
            self.step[i] = True
            return
        self.step[i] = False
        if self.quaternion:
            self.rate[i] = Q.rotvec_between1(self.v[i + 1].tolist(), self.v[i].tolist())
            self.rate[i] /= dt
        else:
            np.subtract(self.v[i + 1], self.v[i], out=self.rate[i])
            self.rate[i] /= dt
        if i >= 1 and not self.step[i - 1]:
            np.subtract(self.rate[i], self.rate[i - 1], out=self.accel[i])
            self.accel[i] /= 0.5 * (self.t[i + 1] - self.t[i - 1])

    # -- output ----------------------------------------------------------------------
    def sample(self, t):
        """Rendered value at ``t`` [s]; also sets :attr:`velocity` and :attr:`acceleration`.

        Returns an internal buffer (copy it to keep it).
        """
        n = self.n
        val = self.value
        if n == 0:
            val[...] = self.held
            return self._still(val)
        tl = self._tl
        if t <= tl[0]:
            val[...] = self.v[0]
            return self._still(val)
        if t >= tl[n - 1]:
            if (n >= (3 if self.anchored else 2) and not self.step[n - 2]
                    and self.max_extrapolation > 0.0):
                h = t - tl[n - 1]
                if h <= self.max_extrapolation:
                    self._moving = True
                    self.velocity[...] = self.rate[n - 2]
                    self.acceleration[...] = self.accel[n - 2]
                else:
                    h = self.max_extrapolation
                    self._still(val)
                self._advance(n - 1, n - 2, h)
                return val
            val[...] = self.v[n - 1]
            return self._still(val)
        i = bisect.bisect_right(tl, t, 0, n) - 1         # tl[i] <= t < tl[i+1]
        if self.step[i]:
            val[...] = self.v[i]
            return self._still(val)
        self._moving = True
        self.velocity[...] = self.rate[i]
        self.acceleration[...] = self.accel[i]
        self._interpolate(i, (t - tl[i]) / (tl[i + 1] - tl[i]))
        return val

    def _still(self, val):
        if self._moving:
            self.velocity[...] = 0.0
            self.acceleration[...] = 0.0
            self._moving = False
        return val

    def _advance(self, i, seg, h):
        """value = point i moved on by segment ``seg``'s velocity for ``h`` s."""
        if self.quaternion:
            rx, ry, rz = self.rate[seg].tolist()
            self.value[:] = Q.mul1(Q.from_rotvec1(rx * h, ry * h, rz * h), self.v[i].tolist())
        else:
            np.multiply(self.rate[seg], h, out=self.value)
            self.value += self.v[i]

    def _interpolate(self, i, a):
        out = self.value
        if self.quaternion:                     # sign-continuous: v[i] . v[i+1] >= 0
            out[:] = Q.slerp1(self.v[i].tolist(), self.v[i + 1].tolist(), a)
        else:
            a0 = self.v[i]
            np.subtract(self.v[i + 1], a0, out=out)
            out *= a
            out += a0


class LatestBefore:
    """The newest of a few stamped samples that is not newer than a given time.

    For a measurement that arrives on its own topic beside the one that drives the loop
    (the F/T wrench beside ``/joint_states``): which of the two messages of one
    simulation step arrives first is up to the transport, so "the latest received"
    differs from run to run. Taking the newest sample stamped at least ``min_age`` before
    the tick makes the choice a function of the stamps (in a lockstep simulation: always
    the previous step's sample, one step of delay). Samples whose stamps are more than
    ``stamp_tolerance`` s from the tick (another clock, or no stamps) fall back to the
    newest received.

    Parameters
    ----------
    dim : int
    capacity : int
        Samples kept.
    min_age : float
        [s] (half a control period: the sample of the previous step qualifies, the one of
        the current step does not).
    stamp_tolerance : float
        [s].
    """

    def __init__(self, dim, capacity=8, min_age=0.0005, stamp_tolerance=1.0):
        self.t = np.full(int(capacity), -np.inf)
        self.v = np.zeros((int(capacity), int(dim)))
        self.i = 0                                  # slot of the next sample
        self.n = 0
        self.min_age = float(min_age)
        self.stamp_tolerance = float(stamp_tolerance)
        self.newest = None                          # slot of the newest sample
        self.last_stamp = None                      # [s] of the sample get() returned

    def push(self, stamp, value):
        i = self.i
        self.t[i] = stamp
        self.v[i] = value
        self.newest = i
        self.i = (i + 1) % self.t.size
        self.n = min(self.n + 1, self.t.size)

    def get(self, t):
        """The sample for a tick at ``t`` [s] (a view), or None before the first one."""
        if self.newest is None:
            return None
        if abs(self.t[self.newest] - t) > self.stamp_tolerance:
            self.last_stamp = None
            return self.v[self.newest]
        limit = t - self.min_age
        best, best_t = None, -np.inf
        for j in range(self.n):
            tj = self.t[j]
            if best_t < tj <= limit:
                best, best_t = j, tj
        j = self.newest if best is None else best
        self.last_stamp = float(self.t[j])
        return self.v[j]

    def newest_stamp(self):
        """[s] of the newest sample (-inf before the first)."""
        return -np.inf if self.newest is None else float(self.t[self.newest])
