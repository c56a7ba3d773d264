"""lfd_learner: learn a task model from recorded demonstrations, on request.

    lfd_learner --ros-args -p demo_dir:=/tmp/demos -p task:=watering
    # then: learner/learn (std_srvs/Trigger)

``learner/learn`` reads every bag under ``<demo_dir>/<task>`` (as ``lfd_recorder`` writes
them), aligns, infers and fits with the learner parameters (one schema for this node and
``lfd-learn``: :data:`lfd_ros.core.learning.LEARNER_PARAMS`) and writes ``model_path``. It
runs :func:`lfd_ros.pipeline.learn_from_paths`, the code path of ``lfd-learn``, so
the node and the offline tool give the same model. Progress and the DTW / inference / fit
timings go to the log; the response says which file was written, or why not.

The learning runs in a thread of a MultiThreadedExecutor (reentrant callback group), so
the node keeps answering while it works: a second ``learn`` call meanwhile returns
``success=False`` with a message starting with ``busy``. The response of the first call
comes when the model is written. Parameters are read at each call, so ``task`` or
``demo_dir`` may be changed between calls.

The learned mean path (the inferred mean demonstration) is published as nav_msgs/Path
on ``lfd/mean_path`` (relative: ``/lfd/mean_path`` in the root namespace; latched, frame
``frame_id``; pose ``i`` stamped ``stamp + t_i``), after each learning and at start-up
when ``model_path`` already exists; with it, latched, ``lfd/markers``
(visualization_msgs/MarkerArray, :mod:`lfd_ros.core.visual`): the mean path, sigma as
spheres, the stiffness ellipsoids (axes K's eigenvectors, radii growing with
compliance), the demonstrated force as arrows on contact tasks and the identified
constraint frames -- for RViz or Foxglove (frame ``frame_id``).
"""
import os
import threading
import time

from nav_msgs.msg import Path
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from lfd_ros.ros import qos
from lfd_ros.io.bags import DemoBagError
from lfd_ros.io.model_file import LfDModel, ModelError
from lfd_ros.core.learning import JOB_PARAMS, LEARNER_PARAMS, LEARNING_PARAMS
from lfd_ros.core.visual import model_shapes
from lfd_ros.ros.markers import marker_array, path_msg
from lfd_ros.ros.node import run_node
from lfd_ros.ros.parameters import declare_parameters, read_parameters
from lfd_ros.pipeline import learn_from_paths

__all__ = ['Learner', 'resolve_paths', 'main', 'PARAMS', 'NODE_PARAMS',
           'LEARNING_PARAMS']

NODE = 'learner'

#: The node's schema (pure, in lfd_ros.core.learning: lfd-learn reads the same): its job
#: (NODE_PARAMS) and the learning (LEARNING_PARAMS), whose defaults lfd-learn uses too.
NODE_PARAMS = JOB_PARAMS
PARAMS = LEARNER_PARAMS
PARAMS_SOURCE = 'lfd_ros.core.learning.LEARNER_PARAMS'


def resolve_paths(demo_dir, task, model_path):
    """(bag directory, model file) for the parameters; ``{task}`` in model_path expanded."""
    task = task.strip()
    root = os.path.expanduser(demo_dir)
    src = os.path.join(root, task) if task else root
    model = os.path.expanduser(model_path.replace('{task}', task or 'model'))
    return os.path.abspath(src), os.path.abspath(model)


class Learner(Node):
    """The ``learner`` node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE, **kwargs)
        declare_parameters(self, PARAMS)
        self._lock = threading.Lock()
        self._busy_since = None
        self._path_pub = self.create_publisher(Path, 'lfd/mean_path', qos.LATCHED)
        self._markers_pub = self.create_publisher(MarkerArray, 'lfd/markers', qos.LATCHED)
        self.create_service(Trigger, '~/learn', self._on_learn,
                            callback_group=ReentrantCallbackGroup())
        p = read_parameters(self, NODE_PARAMS)
        src, model_path = resolve_paths(p['demo_dir'], p['task'], p['model_path'])
        if os.path.isfile(model_path):
            try:
                model = LfDModel.load(model_path)
                self.publish_mean_path(model)
                self.get_logger().info(f'published the mean path of the existing {model_path}')
            except ModelError as exc:
                self.get_logger().warning(f'existing model not loaded: {exc}')
        self.get_logger().info(f'ready: ~/learn learns from {src} into {model_path}')

    def publish_mean_path(self, model):
        """lfd/mean_path and the model's markers (lfd/markers: lfd_ros.core.visual)."""
        frame = self.get_parameter('frame_id').value
        now = self.get_clock().now()
        self._path_pub.publish(path_msg(model.mean.t, model.mean.position,
                                        model.mean.quaternion, frame, now))
        self._markers_pub.publish(marker_array(model_shapes(model), frame, now.to_msg()))

    # ------------------------------------------------------------------ service
    def _on_learn(self, request, response):
        if not self._lock.acquire(blocking=False):
            response.success = False
            response.message = (f'busy: learning since {time.monotonic() - self._busy_since:.1f}'
                                ' s; call again when it is done')
            self.get_logger().warning(f'learn request refused: {response.message}')
            return response
        try:
            self._busy_since = time.monotonic()
            response.success, response.message = self.learn()
        finally:
            self._lock.release()
        return response

    def learn(self):
        """Learn with the current parameters; returns (success, message)."""
        log = self.get_logger()
        p = read_parameters(self, PARAMS)
        src, model_path = resolve_paths(p['demo_dir'], p['task'], p['model_path'])
        if not os.path.isdir(src):
            msg = (f'demo directory {src} does not exist (demo_dir {p["demo_dir"]!r}, task '
                   f'{p["task"]!r}); record demonstrations with lfd_recorder first')
            log.error(msg)
            return False, msg
        learning = {k: v for k, v in p.items() if k in LEARNING_PARAMS}
        log.info(f'learning from {src} ...')
        t0 = time.perf_counter()
        try:
            model = learn_from_paths([src], model_path, params=learning,
                                     task=p['task'].strip() or None,
                                     warn=lambda m: log.warning(m),
                                     progress=lambda m: log.info(m))
        except (DemoBagError, ModelError, ValueError, OSError) as exc:
            msg = f'learning from {src} failed: {exc}'
            log.error(msg)
            return False, msg
        except Exception as exc:  # noqa: BLE001 - a bug must not take the node down
            log.error(f'learning from {src} failed unexpectedly: {exc!r}')
            import traceback
            log.error(traceback.format_exc())
            return False, f'learning from {src} failed unexpectedly: {exc!r}'
        self.publish_mean_path(model)
        timings = ', '.join(f'{k} {v:.3f} s' for k, v in model.meta['timings_s'].items())
        msg = (f'wrote {model_path}: task {model.task or "?"}, {model.meta["n_demos"]} demos, '
               f'duration {model.meta["duration_s"]:.2f} s; timings: {timings}; total '
               f'{time.perf_counter() - t0:.3f} s')
        log.info(msg)
        return True, msg


def main(args=None):
    # a MultiThreadedExecutor: the learning runs in a reentrant callback for seconds, and
    # the node answers meanwhile (busy)
    run_node(Learner, args, name=NODE, executor='multi', threads=3)


if __name__ == '__main__':
    main()
