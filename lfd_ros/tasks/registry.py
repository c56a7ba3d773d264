"""The task and scene registries: what a task is, in one entry, found by name.

A :class:`Task` holds everything the stack needs to know about a task: its scene (and
through it the tool and the arm's home configuration), the selection matrix S, the
scripted teacher's plan with its tunable parameters, the experiment's variants, the
generalisation test and what the report compares with the thesis. A :class:`Scene` holds
the tool used there, the arm's home configuration and (for the simulation) the function
that adds its geometry. Entries are registered by name (:func:`register_task`,
:func:`register_scene`) and looked up by name (:func:`get_task`, :func:`get_scene`), like
ros2_control's plugins: nothing else in the stack lists the tasks.

Code that is not always importable -- the teacher's plans and the scene geometry live in
``sim_bridge``, the Fig. 5 run in the experiment harness -- is named by a reference
``'package.module:attribute'`` and imported only by the process that uses it
(:func:`resolve`), so lfd_ros imports neither sim_bridge nor mujoco through the registry.

Plugins: a package adds its tasks without editing lfd_ros by registering them in a module
named by an entry point of the group :data:`PLUGIN_GROUP` (``lfd_ros.tasks``) in its own
package metadata, or by a module listed in the environment variable :data:`PLUGIN_ENV`
(``LFD_ROS_TASK_PLUGINS``, comma-separated; child processes inherit it). They are imported
at the first look-up, after the built-in entries (:mod:`lfd_ros.tasks.builtin`).

Pure Python + numpy (no rclpy, mujoco or pinocchio).
"""
import dataclasses
import importlib
import math
import os
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from lfd_ros.core.checks import finite_array

__all__ = ['PLUGIN_GROUP', 'PLUGIN_ENV', 'STIFFNESS_MODES', 'Scene', 'Task', 'Generalisation',
           'Report', 'PlanParam', 'param', 'plan_parameters', 'register_scene', 'register_task',
           'unregister_scene', 'unregister_task', 'get_scene', 'get_task', 'scene_names',
           'task_names', 'home_q', 'HOME_Q', 'resolve', 'load_plugins']

#: Entry-point group of task plugins (a module that registers, or a callable to call).
PLUGIN_GROUP = 'lfd_ros.tasks'
#: Environment variable: comma-separated modules that register tasks when imported.
PLUGIN_ENV = 'LFD_ROS_TASK_PLUGINS'
#: Stiffness profiles of playback (``stiffness_profile``), the first part of a variant name.
STIFFNESS_MODES = ('K_var', 'K_min', 'K_max')

_N_JOINTS = 7
_AXES = 'xyz'


def resolve(ref):
    """The object a reference names: ``'package.module:attribute'`` (imported now), or
    ``ref`` itself if it is not a string. ValueError naming the reference otherwise."""
    if not isinstance(ref, str):
        return ref
    module, sep, attr = ref.partition(':')
    if not sep or not module or not attr:
        raise ValueError(f'reference {ref!r}: expected "package.module:attribute"')
    try:
        obj = importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f'reference {ref!r}: cannot import {module}: {exc}') from None
    for part in attr.split('.'):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ValueError(f'reference {ref!r}: {module} has no {attr}') from None
    return obj


# ----------------------------------------------------------------------------- plan params
@dataclass(frozen=True)
class PlanParam:
    """One tunable parameter of a teacher plan (a node parameter ``<task>.<name>``).

    ``default``: float, int, bool, str or a tuple of floats; ``low``/``high``: inclusive
    range or None.
    """

    name: str
    default: object
    description: str
    low: object = None
    high: object = None


def param(default, description, low=None, high=None):
    """A plan dataclass field with its default, one-line description (with the unit) and
    range: the single definition of the node parameter ``<task>.<field>`` of
    lfd_demonstrator."""
    return field(default=default, metadata={'description': description, 'low': low,
                                            'high': high})


def plan_parameters(plan_class):
    """``{field: PlanParam}`` of a plan dataclass, in field order.

    Every field must have a default (a plan is complete without any parameter set);
    a field made without :func:`param` gets an empty description and no range.
    """
    if not dataclasses.is_dataclass(plan_class):
        raise ValueError(f'plan {plan_class!r}: expected a dataclass')
    out = {}
    for f in dataclasses.fields(plan_class):
        if f.default is dataclasses.MISSING:
            raise ValueError(f'plan {plan_class.__name__}: field {f.name} has no default')
        md = f.metadata
        out[f.name] = PlanParam(f.name, f.default, md.get('description', ''),
                                md.get('low'), md.get('high'))
    return out


# --------------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class Scene:
    """A workcell: the tool used in it, where the arm starts, and its simulated geometry.

    Attributes
    ----------
    name : str
    tool : str. Tool on the flange (a key of ``lfd_ros.core.robot_model.TOOLS``); the
        default of lfd_sim's ``tool`` and of the tasks in this scene.
    home_q : 7 floats [rad]. The arm's start (lfd_sim's ``initial_q`` default, the
        posture of ``sim/reset``) and the home of the tasks in this scene.
    geometry : callable, ``'module:function'`` or None. ``geometry(world)`` adds the
        scene's bodies to the MuJoCo model (``world`` is a
        ``sim_bridge.sim.mujoco_model.SceneWorld``); None = the floor only.
    description : str
    surface : callable, ``'module:function'`` or None. ``surface()`` gives the scene's
        contact surface: ``normal_at(points (n, 3) [m])`` -> inward unit normals (n, 3)
        in base, and for a plane its pose (``origin`` [m], ``rotation``, ``quaternion``
        wxyz, ``tilt_deg``); None = no contact surface.
    """

    name: str
    tool: str
    home_q: tuple
    geometry: object = None
    description: str = ''
    surface: object = None

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str):
            raise ValueError(f'scene name {self.name!r}: expected a non-empty string')
        object.__setattr__(self, 'home_q', tuple(finite_array(
            f'scene {self.name}: home_q', self.home_q, _N_JOINTS).tolist()))

    def build_geometry(self, world):
        """Add the scene's bodies to ``world`` (resolves ``geometry``; None: nothing)."""
        if self.geometry is not None:
            resolve(self.geometry)(world)

    def surface_geometry(self):
        """The scene's contact surface (resolves ``surface``), or None."""
        return None if self.surface is None else resolve(self.surface)()


# ------------------------------------------------------------------------ generalisation
def _angle_text(a):
    """``+π/66`` for a multiple of π/n (n an integer up to 360), else ``+0.0476 rad``."""
    if a == 0.0:
        return '0'
    sign = '+' if a > 0 else '−'
    n = math.pi / abs(a)
    if abs(n - round(n)) < 1e-9 and 1 <= round(n) <= 360:
        return f'{sign}π' + ('' if round(n) == 1 else f'/{round(n)}')
    return f'{sign}{abs(a):.4g} rad'


def _change_text(offset, rotation):
    parts = [f'{v:+g} m in {_AXES[i]}' for i, v in enumerate(offset) if v]
    parts += [f'{_angle_text(v)} about {_AXES[i]}' for i, v in enumerate(rotation) if v]
    return ' and '.join(parts) or 'unchanged'


@dataclass(frozen=True)
class Generalisation:
    """The experiment's generalisation test (thesis 4.2.3): new start and goal poses.

    Offsets [m] are added to the learned start/goal position; rotations (rotation vectors
    [rad], base axes) act on the learned orientation from the left (a rotation about the
    base axes). After the motion the arm holds ``hold`` s (``quick_hold`` with
    ``--quick``); the report compares the final error with ``target_m`` / ``target_rad``.
    """

    start_offset: tuple = (0.0, 0.0, 0.0)
    start_rotation: tuple = (0.0, 0.0, 0.0)
    goal_offset: tuple = (0.0, 0.0, 0.0)
    goal_rotation: tuple = (0.0, 0.0, 0.0)
    hold: float = 6.0
    quick_hold: float = 4.0
    target_m: float = 0.002
    target_rad: float = 0.01

    def __post_init__(self):
        for name in ('start_offset', 'start_rotation', 'goal_offset', 'goal_rotation'):
            object.__setattr__(self, name, tuple(finite_array(
                f'generalisation: {name}', getattr(self, name), 3).tolist()))

    def apply(self, start_position, start_quaternion, goal_position, goal_quaternion):
        """((start position, quaternion), (goal position, quaternion)) of the test,
        from the learned ones (positions (3,) [m], quaternions (w, x, y, z))."""
        from lfd_ros.core import quaternion as Q
        start = (np.asarray(start_position, float) + self.start_offset,
                 Q.multiply(Q.quat_from_rotvec(self.start_rotation), start_quaternion))
        goal = (np.asarray(goal_position, float) + self.goal_offset,
                Q.multiply(Q.quat_from_rotvec(self.goal_rotation), goal_quaternion))
        return start, goal

    def describe(self):
        """One line: ``start +0.05 m in x and +π/66 about y, goal ...``."""
        return (f'start {_change_text(self.start_offset, self.start_rotation)}, '
                f'goal {_change_text(self.goal_offset, self.goal_rotation)}')


# -------------------------------------------------------------------------------- report
#: Metric dimensions the report can show (lfd_ros.core.evaluation.DIMENSION_INDEX).
_REPORT_DIMS = ('x', 'y', 'z', 'theta_x', 'theta_y', 'theta_z', 'f_x', 'f_y', 'f_z')


@dataclass(frozen=True)
class Report:
    """What lfd-experiment's report shows for a task.

    Attributes
    ----------
    dims : tuple of str. Metric dimensions of the tables and figures (``x``, ``theta_y``,
        ``f_x``, ... as in ``lfd_ros.core.evaluation.DIMENSION_INDEX``).
    thesis : mapping. The thesis' own numbers (real robot): ``{'rms_sd': {dim: v},
        'variants': {variant: {dim: v}}}``; missing entries show as a dash.
    figures : mapping. File names by figure: ``demonstrations``, ``errors``, ``plane``
        (default ``fig_<figure>.png``).
    plane : str or None. ``'yz'``: also plot the demonstrations in that plane (Fig. 11).
    outline : callable, ``'module:function'`` or None. ``outline()`` -> polylines (k, 2)
        drawn in the plane figure (decoration).
    notes : tuple of str, or callable(metrics) -> list of str. Markdown bullets after the
        computed comparisons (what the thesis found, what differs here and why).
    """

    dims: tuple
    thesis: object = field(default_factory=dict)
    figures: object = field(default_factory=dict)
    plane: str = None
    outline: object = None
    notes: object = ()

    def __post_init__(self):
        dims = tuple(self.dims)
        bad = [d for d in dims if d not in _REPORT_DIMS]
        if not dims or bad:
            raise ValueError(f'report dims {dims!r}: expected some of {_REPORT_DIMS}')
        object.__setattr__(self, 'dims', dims)
        if self.plane not in (None, 'xy', 'xz', 'yz'):
            raise ValueError(f'report plane {self.plane!r}: expected xy, xz, yz or None')
        thesis = {'rms_sd': dict(self.thesis.get('rms_sd', {})),
                  'variants': {k: dict(v) for k, v in self.thesis.get('variants', {}).items()}}
        object.__setattr__(self, 'thesis', MappingProxyType(thesis))
        object.__setattr__(self, 'figures', MappingProxyType(dict(self.figures)))

    def figure(self, kind):
        """File name of figure ``kind`` (``demonstrations``, ``errors``, ``plane``)."""
        return self.figures.get(kind, f'fig_{kind}.png')

    def note_lines(self, metrics):
        """The ``notes`` as markdown lines for ``metrics``."""
        return list(self.notes(metrics) if callable(self.notes) else self.notes)


# ---------------------------------------------------------------------------------- tasks
def _parse_variant(name):
    """``K_var`` / ``K_var_ff`` / ``K_var_fb`` -> (stiffness mode, feedback bool)."""
    for mode in STIFFNESS_MODES:
        if name == mode or name == mode + '_ff':
            return mode, False
        if name == mode + '_fb':
            return mode, True
    raise ValueError(f'variant {name!r}: expected <mode>[_ff|_fb] with mode one of '
                     f'{", ".join(STIFFNESS_MODES)}')


@dataclass(frozen=True)
class Task:
    """Everything a task is (see the module docstring); register with :func:`register_task`.

    Attributes
    ----------
    name : str. The value of the nodes' ``task`` parameter and of lfd-experiment's TASK.
    scene : str. A registered :class:`Scene`.
    selection : 6 numbers in {0, 1}. Diagonal of S (25): 1 = force-controlled axis,
        order (x, y, z, rx, ry, rz) in the base frame; stored in the learned model.
    tool : str or None. None: the scene's tool (filled in by :func:`register_task`).
    home_q : 7 floats [rad] or None. None: the scene's home (filled in on registration).
        The controller's ``nullspace_posture: home`` and the IK seed of the experiment.
    plan : class, ``'module:Class'`` or None. The scripted teacher's plan
        (``sim_bridge.teacher.plans``): a dataclass whose fields are its tunable
        parameters (made with :func:`param`; lfd_demonstrator's ``<task>.<field>``), with
        ``add_demo(builder, seed, k)`` appending demonstration k to a ``PlanBuilder``
        (moves, ``mark('record_start' / 'record_stop', k)``, and a dict with at least
        ``duration`` and ``pause`` [s] appended to ``builder.info``, for the log).
        None: the task cannot be demonstrated by lfd_demonstrator.
    quick_plan : mapping. Plan parameters of lfd-experiment ``--quick`` (shorter demos).
    press_axis : int or None. Base axis (0 = x) along which the teacher presses on a
        contact task; None: the single force-controlled translational axis of
        ``selection`` (or none).
    press_sign : +1 or -1. Pressing pushes the tool towards +axis (+1) or -axis.
    variants : tuple of str. The experiment's reproductions, ``<mode>[_ff|_fb]`` with mode
        a stiffness mode of playback (``K_var``, ``K_min``, ``K_max``); ``_fb`` = with
        force feedback, i.e. ``feedback_params`` layered over config/controller.yaml.
    main_variant : str or None. Ours (the realtime check's); None: the first variant.
    feedback_params : str or None. Params file in config/ for the ``_fb`` variants.
    controller_params : str or None. Params file in config/ layered over
        config/controller.yaml for every reproduction of the task (e.g. safety limits
        that its demonstrations' speed needs).
    generalisation : Generalisation or None.
    report : Report or None.
    experiment : callable, ``'module:function'`` or None. ``experiment(out_dir,
        progress, args)`` -> metrics for a task without the robot protocol (the Fig. 5
        ablation; ``args``: lfd-experiment's command line); None: lfd-experiment's robot
        protocol.
    part_of : str or None. The task whose experiment runs this one (``lfd-experiment
        all`` then leaves it out: e.g. the tilted drawing inside ``constraint``).
    description : str
    """

    name: str
    scene: str
    selection: tuple = (0, 0, 0, 0, 0, 0)
    tool: str = None
    home_q: tuple = None
    plan: object = None
    quick_plan: object = field(default_factory=dict)
    press_axis: int = None
    press_sign: float = 1.0
    variants: tuple = ()
    main_variant: str = None
    feedback_params: str = None
    controller_params: str = None
    generalisation: Generalisation = None
    report: Report = None
    experiment: object = None
    part_of: str = None
    description: str = ''

    def __post_init__(self):
        if not self.name or not isinstance(self.name, str) or '/' in self.name:
            raise ValueError(f'task name {self.name!r}: expected a plain non-empty string')
        what = f'task {self.name}'
        sel = tuple(finite_array(f'{what}: selection', self.selection, 6).tolist())
        if any(s not in (0.0, 1.0) for s in sel):
            raise ValueError(f'{what}: selection {sel}: expected 0 or 1 per axis')
        object.__setattr__(self, 'selection', sel)
        if self.home_q is not None:
            object.__setattr__(self, 'home_q', tuple(finite_array(
                f'{what}: home_q', self.home_q, _N_JOINTS).tolist()))
        if self.press_axis is None:
            forced = [i for i in range(3) if sel[i]]
            object.__setattr__(self, 'press_axis', forced[0] if len(forced) == 1 else None)
        elif self.press_axis not in (0, 1, 2):
            raise ValueError(f'{what}: press_axis {self.press_axis!r}: expected 0, 1 or 2')
        if self.press_sign not in (1, -1, 1.0, -1.0):
            raise ValueError(f'{what}: press_sign {self.press_sign!r}: expected +1 or -1')
        object.__setattr__(self, 'press_sign', float(self.press_sign))
        variants = tuple(self.variants)
        feedback = [v for v in variants if _parse_variant(v)[1]]
        if feedback and not self.feedback_params:
            raise ValueError(f'{what}: variants {feedback} need feedback_params')
        object.__setattr__(self, 'variants', variants)
        main = self.main_variant if self.main_variant is not None else \
            (variants[0] if variants else None)
        if main is not None and main not in variants:
            raise ValueError(f'{what}: main_variant {main!r} not in variants {variants}')
        object.__setattr__(self, 'main_variant', main)
        object.__setattr__(self, 'quick_plan', MappingProxyType(dict(self.quick_plan)))
        if self.plan is None and self.quick_plan:
            raise ValueError(f'{what}: quick_plan without a plan')

    # -- the demonstrator's plan ------------------------------------------------------
    @property
    def robot(self):
        """True for a task run with the robot (lfd-experiment's protocol)."""
        return self.experiment is None

    def plan_class(self):
        """The plan class (imported now); ValueError if the task has none."""
        if self.plan is None:
            raise ValueError(f'task {self.name}: no demonstrator plan')
        cls = resolve(self.plan)
        if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)
                and callable(getattr(cls, 'add_demo', None))):
            raise ValueError(f'task {self.name}: plan {self.plan!r} is not a dataclass with '
                             'add_demo(builder, seed, k)')
        return cls

    def plan_parameters(self):
        """``{field: PlanParam}`` of the plan (the node parameters ``<name>.<field>``)."""
        return plan_parameters(self.plan_class())

    def make_plan(self, **params):
        """The plan with ``params`` (field -> value) over its defaults.

        Lists are accepted for tuple fields (ROS array parameters) when they have the
        default's length; an unknown field raises ValueError naming it.
        """
        cls = self.plan_class()
        known = self.plan_parameters()
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(f'task {self.name}: unknown plan parameters {unknown}; known: '
                             f'{list(known)}')
        values = {}
        for k, v in params.items():
            default = known[k].default
            if isinstance(default, tuple):
                v = tuple(float(x) for x in v)
                if len(v) != len(default):
                    raise ValueError(f'task {self.name}: plan parameter {k}: expected '
                                     f'{len(default)} values, got {len(v)}')
            values[k] = v
        return cls(**values)

    def variant_mode(self, variant):
        """(playback stiffness mode, force feedback bool) of ``variant``."""
        return _parse_variant(variant)


# ---------------------------------------------------------------------------- registries
_lock = threading.RLock()
_scenes = {}
_tasks = {}
_plugins_loaded = False


def register_scene(scene, replace=False):
    """Add ``scene``; ValueError if its name is taken (unless ``replace``)."""
    if not isinstance(scene, Scene):
        raise TypeError(f'register_scene: expected a Scene, got {type(scene).__name__}')
    with _lock:
        if scene.name in _scenes and not replace:
            raise ValueError(f'scene {scene.name!r} is already registered')
        _scenes[scene.name] = scene
    return scene


def register_task(task, replace=False):
    """Add ``task`` (its scene must be registered); returns the stored entry, with the
    tool and home configuration filled in from the scene where None."""
    if not isinstance(task, Task):
        raise TypeError(f'register_task: expected a Task, got {type(task).__name__}')
    with _lock:
        if task.name in _tasks and not replace:
            raise ValueError(f'task {task.name!r} is already registered')
        scene = _scenes.get(task.scene)
        if scene is None:
            raise ValueError(f'task {task.name}: unknown scene {task.scene!r}; known: '
                             f'{sorted(_scenes)} (register the scene first)')
        task = dataclasses.replace(
            task, tool=task.tool or scene.tool,
            home_q=task.home_q if task.home_q is not None else scene.home_q)
        _tasks[task.name] = task
    return task


def unregister_task(name):
    """Remove a task (tests; a no-op for an unknown name)."""
    with _lock:
        _tasks.pop(name, None)


def unregister_scene(name):
    """Remove a scene (tests; a no-op for an unknown name)."""
    with _lock:
        _scenes.pop(name, None)


def load_plugins(force=False):
    """Import the task plugins (entry points of :data:`PLUGIN_GROUP`, then the modules of
    :data:`PLUGIN_ENV`), once per process. A plugin that fails raises ImportError naming
    it: a configured task that silently went missing would be worse."""
    global _plugins_loaded
    with _lock:
        if _plugins_loaded and not force:
            return
        _plugins_loaded = True
        from importlib.metadata import entry_points
        for ep in entry_points(group=PLUGIN_GROUP):
            try:
                obj = ep.load()
                if callable(obj):
                    obj()
            except Exception as exc:
                raise ImportError(f'task plugin {ep.name} = {ep.value} (entry point group '
                                  f'{PLUGIN_GROUP}): {exc}') from exc
        for module in filter(None, (m.strip() for m in
                                    os.environ.get(PLUGIN_ENV, '').split(','))):
            try:
                importlib.import_module(module)
            except Exception as exc:
                raise ImportError(f'task plugin {module} (from ${PLUGIN_ENV}): {exc}') from exc


def get_scene(name):
    """The registered scene ``name``; ValueError listing the known scenes otherwise."""
    load_plugins()
    try:
        return _scenes[name]
    except KeyError:
        raise ValueError(f'unknown scene {name!r}; known: {", ".join(scene_names())}') \
            from None


def get_task(name):
    """The registered task ``name``; ValueError listing the known tasks otherwise."""
    load_plugins()
    try:
        return _tasks[name]
    except KeyError:
        raise ValueError(f'unknown task {name!r}; known: {", ".join(task_names())} (a task '
                         f'is registered by lfd_ros.tasks.builtin, an entry point of '
                         f'{PLUGIN_GROUP} or a module in ${PLUGIN_ENV})') from None


def scene_names():
    """Names of the registered scenes, in registration order."""
    load_plugins()
    return tuple(_scenes)


def task_names():
    """Names of the registered tasks, in registration order."""
    load_plugins()
    return tuple(_tasks)


def home_q(name):
    """Copy of the home configuration (7,) [rad] of a task or scene ``name``."""
    load_plugins()
    entry = _tasks.get(name) or _scenes.get(name)
    if entry is None:
        raise ValueError(f'no home configuration for {name!r}; known: '
                         f'{", ".join(task_names() + scene_names())}')
    return np.array(entry.home_q, dtype=float)


class _HomeConfigurations(Mapping):
    """Read-only view ``name -> home configuration (7,) [rad]`` of the registered scenes
    and tasks (:func:`home_q`); each look-up is a copy."""

    def _names(self):
        return tuple(dict.fromkeys(scene_names() + task_names()))

    def __getitem__(self, name):
        try:
            return home_q(name)
        except ValueError:
            raise KeyError(name) from None

    def __iter__(self):
        return iter(self._names())

    def __len__(self):
        return len(self._names())


#: Home configurations by scene or task name (a view of the registry).
HOME_Q = _HomeConfigurations()
