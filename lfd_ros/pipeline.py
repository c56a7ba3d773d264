"""What the nodes, the experiments and the command-line tools share: the learning job.

:func:`learn` is :func:`lfd_ros.core.learning.learn` with the task's selection matrix
from the task registry and a model that can be saved (:class:`lfd_ros.io.model_file.LfDModel`);
:func:`learn_from_paths` is the whole ``lfd-learn`` job (bags in, model file out), which
the ``lfd_learner`` node runs too, so both give the same model.
"""
import os
import time

import numpy as np

from lfd_ros.core import learning as _learning
from lfd_ros.core.learning import learner_defaults
from lfd_ros.io.bags import read_demonstrations
from lfd_ros.io.model_file import LfDModel

__all__ = ['learn', 'learn_from_paths', 'task_selection']


def task_selection(task):
    """Selection matrix diagonal (6,) of ``task`` from the task registry (zeros if ``task``
    is not registered: bags of an ad-hoc task learn a pure impedance model)."""
    from lfd_ros.tasks import get_task, task_names
    if task not in task_names():
        return np.zeros(6)
    return np.asarray(get_task(task).selection, dtype=float)


def learn(demos, params=None, task=None, base=None, progress=None):
    """:func:`lfd_ros.core.learning.learn` (same arguments) with S of ``task`` (default:
    the bags' ``task`` custom data) from the task registry; returns a file-capable
    :class:`~lfd_ros.io.model_file.LfDModel`."""
    if task is None and demos:
        task = demos[0].meta.get('custom_data', {}).get('task', '')
    model = _learning.learn(demos, params=params, task=task, base=base, progress=progress,
                            selection=task_selection(task))
    return LfDModel.from_model(model)


def learn_from_paths(bags, output, params=None, base=None, task=None, warn=None,
                     progress=None):
    """The whole lfd-learn job; also used by the lfd_learner node. Returns the model.

    ``params``: learning parameters (:data:`lfd_ros.core.learning.LEARNING_PARAMS`) to
    change; the others keep their defaults (the bag reading's too)."""
    p = dict(learner_defaults(), **(params or {}))
    kw = {k: p[k] for k in ('pose_topic', 'wrench_topic', 'sample_rate', 'pair_tolerance')}
    t0 = time.perf_counter()
    demos = read_demonstrations(bags, warn=warn, **kw)
    if progress:
        progress(f'read {len(demos)} demonstration(s) in {time.perf_counter() - t0:.3f} s: '
                 + ', '.join(f'{os.path.basename(d.source)} ({len(d)} samples, '
                             f'{d.duration:.2f} s)' for d in demos))
    model = learn(demos, params=p, task=task, base=base, progress=progress)
    model.meta['timings_s']['read'] = time.perf_counter() - t0 - sum(
        model.meta['timings_s'].values())
    model.save(output)
    return model
