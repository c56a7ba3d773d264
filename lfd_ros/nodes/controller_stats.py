"""lfd_controller's statistics: the JSON dict, the log line, the overrun warning, the file.

Published on ``lfd/controller/stats`` (latched) every ``stats_period`` s and at exit;
the counters come from the node and its reference and lockstep objects.
"""
import json
import math
import time

from std_msgs.msg import String

from lfd_ros.ros.realtime import collect_young

__all__ = ['ControllerStats']


class ControllerStats:
    """Statistics of a :class:`lfd_ros.nodes.controller.ControllerNode` ``node``."""

    def __init__(self, node):
        self.node = node
        self._rate_mark = (time.monotonic(), None)   # (wall, clock) at the last report
        self._t_start_wall = time.monotonic()

    def as_dict(self, since_mark=False):
        """Timing (since the last report's mark, or all) and every counter."""
        nd = self.node
        law = nd.law
        if nd.rt is not None:                # the C tick's counters and times into the node's
            from lfd_ros.nodes.controller_rt import refresh
            refresh(nd, nd.rt)
        d = {'node': nd.get_name(), 'wall_time_s': time.monotonic() - self._t_start_wall,
             'tank_energy_J': law.tank.energy, 'overruns': nd.stats.missed,
             'law_backend': law.backend, 'tick_backend': 'c' if nd.rt else 'python',
             'constraint_frame': [round(float(v), 9) for v in law.frame[[1, 2, 3, 0]]],
             'realtime': nd.rt_grant.as_dict() if nd.rt_grant else None}
        d.update(nd.stats.summary(since_mark))
        d.update(nd.counts)
        d.update(nd.ref.counts)
        d.update(nd.sync.counts)
        d.update(nd.safety.counts)
        d['refused_setpoint_topics'] = {k: v for k, v in nd.safety.guard.refused.items()}
        return d

    def report(self, final=False):
        """Log and publish the statistics (``final``: all of the run, and the stats file)."""
        nd = self.node
        log = nd.get_logger()
        d = self.as_dict(since_mark=not final)
        txt = json.dumps(d)
        frac = d.get('missed_fraction', 0.0)
        limit = nd.params['overrun_warning_fraction']
        # overruns mean something only when the robot's clock runs at wall-clock speed (a
        # lockstep simulation runs as fast as the pair computes)
        wall, stamp = time.monotonic(), nd.t_now
        prev_wall, prev_stamp = self._rate_mark
        self._rate_mark = (wall, stamp)
        realtime = (stamp is not None and prev_stamp is not None and wall > prev_wall
                    and abs((stamp - prev_stamp) / (wall - prev_wall) - 1.0) < 0.1)
        if not final and realtime and frac > limit and math.isfinite(frac):
            log.warn(
                f'overruns: {100 * frac:.1f} % of the control periods of the last '
                f'{nd.params["stats_period"]:g} s were missed (> {limit * 100:g} %); '
                f'tick thread {nd.rt_grant.summary() if nd.rt_grant else "not started"}')
        collect_young()          # the cyclic GC is off (quiet_python): collect here
        fmt = ' '.join(f'{k}={v:.3f}' if isinstance(v, float) else f'{k}={v}'
                       for k, v in d.items() if k != 'node')
        log.info(('final stats: ' if final else 'stats: ') + fmt)
        if final:
            txt = json.dumps(self.as_dict(since_mark=False))
            path = nd.params['stats_file']
            if path:
                with open(path, 'w', encoding='utf-8') as f:
                    f.write(txt)
        nd.stats.mark()
        try:
            nd.pub_stats.publish(String(data=txt))
        except Exception:  # noqa: BLE001 - context may already be shut down at exit
            pass
