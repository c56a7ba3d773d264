"""The setpoint watchdog of one stream: how long its reference is known, and when it is stale.

Pure Python; times are seconds on the controller clock (the joint-state stamps).
"""

__all__ = ['StreamWatchdog']


class StreamWatchdog:
    """Trips once the clock is more than ``timeout`` s past the time the stream's reference
    is known until (its newest setpoint's place, or that setpoint's arrival if later).

    Parameters
    ----------
    timeout : float
        [s] (the ``watchdog_timeout`` parameter; may be changed at run time).
    """

    def __init__(self, timeout):
        self.timeout = float(timeout)
        self.active = False          # a setpoint came since the last stop()
        self.known_until = None      # [s]

    def feed(self, t_now, newest_place):
        """A setpoint arrived at ``t_now`` [s]; the stream's newest is placed at
        ``newest_place`` [s]: the reference is known until the later of the two."""
        self.known_until = max(t_now, newest_place)
        self.active = True

    def expired(self, t):
        """True if the stream is active and a tick at ``t`` [s] is more than ``timeout``
        past :attr:`known_until` (the caller then acts and calls :meth:`stop`)."""
        return self.active and t - self.known_until > self.timeout

    def stop(self):
        """The stream is not followed any more (held, timed out, or reset)."""
        self.active = False
