"""When a kinesthetic demonstration starts and ends, from the TCP's motion.

ILoSA-style demo sessions: once armed, a recording begins when the TCP has left the
pose it had when armed by more than ``start_distance`` [m], and (optionally) ends when
the TCP has stayed within a ball of ``still_radius`` [m] for ``still_time`` [s] after it
began. Times are the poses' stamps (the publisher's clock), so the decision does not
depend on how busy the recorder is. Pure (no rclpy): ``lfd_recorder`` uses it.
"""
import numpy as np

__all__ = ['MotionGate']


class MotionGate:
    """``update(t, position)`` -> ``'moved'`` (the demonstration begins with this pose),
    ``'still'`` (it ended: still for ``still_time``), else None.

    ``start_distance`` 0: moving from the start (no 'moved' event); ``still_time`` 0:
    never still.
    """

    def __init__(self, start_distance=0.0, still_radius=0.002, still_time=0.0):
        self.start_distance = float(start_distance)
        self.still_radius = float(still_radius)
        self.still_time = float(still_time)
        self.moving = self.start_distance <= 0.0
        self._ref = None          # the pose when armed
        self._anchor = None       # (t, position) the TCP has stayed near since
        self._ended = False

    def update(self, t, position):
        p = np.asarray(position, dtype=float)
        if self._ended:
            return None
        if not self.moving:
            if self._ref is None:
                self._ref = p.copy()
            if np.linalg.norm(p - self._ref) <= self.start_distance:
                return None
            self.moving = True
            self._anchor = (t, p.copy())
            return 'moved'
        if self.still_time <= 0.0:
            return None
        if self._anchor is None:
            self._anchor = (t, p.copy())
            return None
        t_a, p_a = self._anchor
        if np.linalg.norm(p - p_a) > self.still_radius:
            self._anchor = (t, p.copy())
            return None
        if t - t_a >= self.still_time:
            self._ended = True
            return 'still'
        return None
