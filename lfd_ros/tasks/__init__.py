"""Tasks and scenes, one registry entry each (see :mod:`lfd_ros.tasks.registry`).

    from lfd_ros.tasks import get_task
    task = get_task('drawing')      # task.tool, task.selection, task.home_q, task.variants...

The built-in entries (:mod:`lfd_ros.tasks.builtin`) are registered on import; plugins
(entry-point group ``lfd_ros.tasks``, environment variable ``LFD_ROS_TASK_PLUGINS``) at
the first look-up. ``python -m lfd_ros.tasks`` lists what is registered.
"""
from lfd_ros.tasks.registry import (HOME_Q, PLUGIN_ENV, PLUGIN_GROUP, STIFFNESS_MODES,
                                    Generalisation, PlanParam, Report, Scene, Task, get_scene,
                                    get_task, home_q, load_plugins, param, plan_parameters,
                                    register_scene, register_task, resolve, scene_names,
                                    task_names, unregister_scene, unregister_task)
from lfd_ros.tasks import builtin  # noqa: F401  (registers the thesis' scenes and tasks)

__all__ = ['HOME_Q', 'PLUGIN_ENV', 'PLUGIN_GROUP', 'STIFFNESS_MODES', 'Generalisation',
           'PlanParam', 'Report', 'Scene', 'Task', 'get_scene', 'get_task', 'home_q',
           'load_plugins', 'param', 'plan_parameters', 'register_scene', 'register_task',
           'resolve', 'scene_names', 'task_names', 'unregister_scene', 'unregister_task']
