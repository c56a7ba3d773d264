"""What the scripted teacher does: the two tasks of the thesis as time-sampled hand targets.

The demonstrator (``sim_bridge.nodes.demonstrator``) guides the gravity-compensated arm
with a compliant hand (:mod:`sim_bridge.sim.hand_law`, run by lfd_sim) along a :class:`HandPlan`: the intended
TCP pose, its velocity and (for drawing) the intended pressing force, sampled every
``dt`` of simulated time for a whole session of N demonstrations, with the instants at
which the recorder is started and stopped. This module builds those plans; it is pure
numpy (the geometry comes from :mod:`sim_bridge.sim.scenes`).

A *plan* (:class:`WateringTask`, :class:`DrawingTask`; on posed and curved surfaces
:class:`TiltedDrawingTask` and :class:`WipingTask`) is a frozen dataclass whose fields,
made with :func:`lfd_ros.tasks.param`, are its tunable parameters (default, description,
range: lfd_demonstrator's ``<task>.<field>`` parameters are made from them), with
``add_demo(builder, seed, k)`` appending demonstration ``k`` to a :class:`PlanBuilder`.
The task registry entry (:mod:`lfd_ros.tasks.builtin`) binds a plan to its task;
:func:`plan_session` turns a plan into a session.

Demonstrations differ as a person's do (thesis 4.1; the tasks: docs/tasks.md):

- **timing**: each has its own duration, a smooth speed change along the way and one
  pause (:func:`phase_profile`; drawing: its own speed per maze segment, slower in
  narrow ones, and a pause at one corner);
- **start pose** (watering: "five demonstrations from different start poses"; drawing:
  all begin at the start of the maze, within a millimetre or two);
- **spread** that follows the task: watering large in the transfer, small at the
  pouring spot and after (:meth:`WateringTask.spread_envelope`); drawing proportional
  to the corridor width of each maze segment (:meth:`DrawingTask.spread_envelope`);
- **force** (drawing): a pressing force along +x that varies slowly around a mean
  (:meth:`ContactTask.press_profile`).

Every random choice of demonstration ``k`` comes from ``np.random.default_rng([seed,
k])``, so a demonstration does not depend on how many came before it, and a session
is reproducible from its seed.

Frames and units: ``base``, metres, radians, seconds, newtons; quaternions (w, x, y, z).
The TCP axes equal the base axes in both tasks' home poses (``robot_model`` docstring),
so orientations here are small rotations about identity (watering: the tilt about y).
On a tilted board or the cylinder the pen axis (TCP x) is the surface's inward normal,
and the plan carries that normal per sample (:attr:`HandPlan.press_direction`): the
hand presses along it instead of along a base axis.
"""
from dataclasses import dataclass, field

import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.core.synthetic import smoothstep, watering_reference
from lfd_ros.tasks import param
from sim_bridge.sim import scenes

__all__ = ['PLAN_DT', 'PlanEvent', 'HandPlan', 'PlanBuilder', 'phase_profile', 'minimum_jerk',
           'WateringVariation', 'WateringTask', 'DrawingVariation', 'DrawingTask',
           'ContactTask', 'DemoMotion', 'plan_session', 'point_in_polygon', 'maze_corridor_polygon',
           'TiltedDrawingTask', 'WipingVariation', 'WipingTask']

#: Sample period of hand plans [s] (the simulation's 1 kHz step).
PLAN_DT = 0.001


def minimum_jerk(u):
    """Quintic 0 -> 1 profile of u in [0, 1] (zero velocity and acceleration at both ends)."""
    return smoothstep(u)


def _smooth_window(t, t0, t1, ramp):
    """1 on [t0, t1], 0 outside [t0 - ramp, t1 + ramp], quintic ramps in between."""
    if ramp <= 0.0:
        return ((t >= t0) & (t <= t1)).astype(float)
    return smoothstep((t - (t0 - ramp)) / ramp) * (1.0 - smoothstep((t - t1) / ramp))


def phase_profile(duration, dt, speed_variation=0.0, speed_harmonics=(0.0, 0.0, 0.0),
                  pause_at=0.0, pause=0.0, pause_ramp=0.25):
    """Task phase phi(t) in [0, 1] of one demonstration: monotone, with speed changes and a pause.

    The phase rate is a positive speed profile ``1 + v (a1 cos(pi u) + a2 sin(2 pi u +
    psi))`` over the motion (``u`` = normalised time, ``|a1| + |a2| <= 1`` and ``v < 1``
    keep it positive), multiplied by ``1 - w(t)`` with ``w`` a smooth plateau that is 1
    for ``pause`` seconds from ``pause_at * duration`` (quintic ramps of ``pause_ramp``
    s on either side); phi is its running integral normalised to end at 1.

    Parameters
    ----------
    duration : float [s]. Length of the motion without the pause.
    dt : float [s]. Sample period.
    speed_variation : float in [0, 1). Relative size of the speed changes.
    speed_harmonics : (a1, a2, psi). Shape of the speed change (|a1| + |a2| <= 1).
    pause_at : float in [0, 1]. Where the pause starts, as a fraction of ``duration``.
    pause : float [s]. Time spent still (0 = no pause).

    Returns
    -------
    t : ndarray, shape (n,) [s], from 0 to ``duration + pause``.
    phi : ndarray, shape (n,), phi[0] = 0, phi[-1] = 1, non-decreasing.
    """
    if not 0.0 <= speed_variation < 1.0:
        raise ValueError(f'speed_variation {speed_variation} outside [0, 1)')
    a1, a2, psi = speed_harmonics
    if abs(a1) + abs(a2) > 1.0 + 1e-12:
        raise ValueError('speed_harmonics: |a1| + |a2| must not exceed 1')
    total = duration + pause
    n = max(2, int(round(total / dt)) + 1)
    t = np.arange(n) * dt
    u = np.clip(t / total, 0.0, 1.0)
    rate = 1.0 + speed_variation * (a1 * np.cos(np.pi * u) + a2 * np.sin(2 * np.pi * u + psi))
    if pause > 0.0:
        t0 = pause_at * duration
        rate = rate * (1.0 - _smooth_window(t, t0, t0 + pause, min(pause_ramp, t0)))
    # trapezoidal running integral: phi[0] = 0 exactly, monotone since rate >= 0
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]))])
    return t, phi / phi[-1]


# ------------------------------------------------------------------------------ plans
@dataclass(frozen=True)
class PlanEvent:
    """Something the sequencer does when the plan reaches sample ``index``.

    ``kind`` is ``record_start`` / ``record_stop`` (call the recorder) or ``end``.
    ``demo`` is the demonstration index (0-based; -1 for ``end``).
    """

    index: int
    kind: str
    demo: int


@dataclass
class HandPlan:
    """Intended hand target for a session, sampled every ``dt`` from plan time 0.

    Attributes
    ----------
    dt : float [s]
    position : ndarray (n, 3) [m]. velocity : ndarray (n, 3) [m/s].
    quaternion : ndarray (n, 4) (w, x, y, z). omega : ndarray (n, 3) [rad/s], base axes.
    press : ndarray (n,) [N]. Intended force along the press axis; NaN = no pressing.
    events : list of PlanEvent, in index order.
    info : list of dict. Per demonstration: its variation parameters (for logs/tests).
    press_direction : ndarray (n, 3) or None. Unit vector (base axes) the hand presses
        along at each sample (a tilted or curved surface's inward normal; NaN rows: the
        task's press axis); None: the press axis throughout (the upright tasks).
    """

    dt: float
    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    press: np.ndarray
    events: list
    info: list = field(default_factory=list)
    press_direction: np.ndarray = None

    def __len__(self):
        return len(self.position)

    @property
    def duration(self):
        """Plan length [s]."""
        return (len(self.position) - 1) * self.dt

    def recorded_slices(self):
        """[(demo, slice of samples between its record_start and record_stop)]."""
        starts = {e.demo: e.index for e in self.events if e.kind == 'record_start'}
        return [(e.demo, slice(starts[e.demo], e.index + 1)) for e in self.events
                if e.kind == 'record_stop']


class PlanBuilder:
    """Append motions to a hand plan, from a start pose.

    >>> b = PlanBuilder([0.4, 0, 0.35], [1, 0, 0, 0])
    >>> b.move_to([0.45, 0, 0.35], [1, 0, 0, 0], 1.0).hold(0.5)   # doctest: +ELLIPSIS
    <...PlanBuilder object at ...>
    >>> round(b.build().duration, 3)
    1.5
    """

    def __init__(self, position, quaternion, dt=PLAN_DT):
        self.dt = float(dt)
        self._pos = [np.asarray(position, dtype=float).reshape(1, 3)]
        self._quat = [Q.normalize(np.asarray(quaternion, dtype=float)).reshape(1, 4)]
        self._press = [np.full(1, np.nan)]
        self._dir = [np.full((1, 3), np.nan)]
        self._n = 1
        self.events = []
        self.info = []

    @property
    def n(self):
        """Samples so far."""
        return self._n

    @property
    def last_position(self):
        return self._pos[-1][-1].copy()

    @property
    def last_quaternion(self):
        return self._quat[-1][-1].copy()

    def _steps(self, duration):
        return max(1, int(round(duration / self.dt)))

    @staticmethod
    def _press_samples(press, u):
        if press is None:
            return np.full(u.shape, np.nan)
        if np.ndim(press) == 0:
            return np.full(u.shape, float(press))
        f0, f1 = press
        return f0 + (f1 - f0) * smoothstep(u)

    def append(self, position, quaternion, press=None, press_direction=None):
        """Append samples (m, 3), (m, 4) [and press (m,), NaN = none] continuing at dt.

        ``press_direction``: None (the task's press axis) or unit vector(s) (3,) / (m, 3),
        base axes, along which the hand presses. The quaternions are made
        sign-continuous with the plan so far.
        """
        pos = np.asarray(position, dtype=float).reshape(-1, 3)
        quat = np.asarray(quaternion, dtype=float).reshape(-1, 4)
        if quat[0] @ self._quat[-1][-1] < 0.0:
            quat = -quat
        quat = Q.make_continuous(quat)
        prs = np.full(len(pos), np.nan) if press is None else \
            np.broadcast_to(np.asarray(press, dtype=float), (len(pos),)).copy()
        self._pos.append(pos)
        self._quat.append(quat)
        self._press.append(prs)
        self._dir.append(np.full((len(pos), 3), np.nan) if press_direction is None else
                         np.broadcast_to(np.asarray(press_direction, dtype=float),
                                         (len(pos), 3)).copy())
        self._n += len(pos)
        return self

    def move_to(self, position, quaternion, duration, press=None, press_direction=None):
        """Minimum-jerk move (slerp for the orientation) to a pose in ``duration`` [s].

        ``press``: None, a force [N], or (f0, f1), a smooth ramp over the move;
        ``press_direction`` as in :meth:`append`.
        """
        m = self._steps(duration)
        u = np.arange(1, m + 1) / m
        s = minimum_jerk(u)
        p0, q0 = self.last_position, self.last_quaternion
        p1 = np.asarray(position, dtype=float)
        pos = p0 + s[:, None] * (p1 - p0)
        quat = Q.slerp(q0, Q.normalize(np.asarray(quaternion, dtype=float)), s)
        return self.append(pos, quat, self._press_samples(press, u), press_direction)

    def hold(self, duration, press=None, press_direction=None):
        """Stay at the last pose for ``duration`` [s] (press, press_direction as in
        :meth:`move_to`)."""
        m = self._steps(duration)
        u = np.arange(1, m + 1) / m
        pos = np.repeat(self._pos[-1][-1:], m, axis=0)
        quat = np.repeat(self._quat[-1][-1:], m, axis=0)
        return self.append(pos, quat, self._press_samples(press, u), press_direction)

    def mark(self, kind, demo=-1):
        """An event at the last sample so far."""
        self.events.append(PlanEvent(self._n - 1, kind, int(demo)))
        return self

    def build(self):
        """The :class:`HandPlan` (target velocities by central differences;
        ``press_direction`` None unless some sample has one)."""
        pos = np.concatenate(self._pos)
        quat = np.concatenate(self._quat)
        press = np.concatenate(self._press)
        press_dir = np.concatenate(self._dir)
        if np.isnan(press_dir).all():
            press_dir = None
        vel = np.gradient(pos, self.dt, axis=0) if len(pos) > 1 else np.zeros_like(pos)
        omega = np.zeros_like(pos)
        if len(quat) > 1:
            step = Q.rotvec_from_quat(Q.relative(quat[1:], quat[:-1])) / self.dt  # (n-1, 3)
            omega[1:-1] = 0.5 * (step[1:] + step[:-1])
            omega[0], omega[-1] = step[0], step[-1]
        return HandPlan(self.dt, pos, quat, vel, omega, press, list(self.events),
                        list(self.info), press_direction=press_dir)


def _rotation_angle(q0, q1):
    return float(Q.rotation_angle(q0, q1))


def _transit_time(builder, position, quaternion, speed, rot_speed, minimum):
    d = float(np.linalg.norm(np.asarray(position) - builder.last_position))
    a = _rotation_angle(builder.last_quaternion, quaternion)
    # a minimum-jerk move peaks at 1.875 x its mean speed
    return max(minimum, 1.875 * d / speed, 1.875 * a / rot_speed)


@dataclass
class DemoMotion:
    """The recorded part of one demonstration, sampled at the plan's dt.

    ``press`` is NaN where the hand does not press. ``info`` holds the variation.
    ``press_direction``: where the hand presses along (a curved surface's normal).
    """

    position: np.ndarray
    quaternion: np.ndarray
    press: np.ndarray
    info: dict
    press_direction: np.ndarray = None     # (n, 3) unit, base axes; None: the press axis


def _clipped_normal(rng, scale, size=None, clip=2.0):
    return np.clip(rng.standard_normal(size), -clip, clip) * scale


# ---------------------------------------------------------------------------- watering
@dataclass(frozen=True)
class WateringVariation:
    """Random choices of one watering demonstration (see :meth:`WateringTask.variation`)."""

    start_offset: np.ndarray        # (3,) [m]
    start_rotation: np.ndarray      # (3,) rotation vector [rad]
    transfer_offset: np.ndarray     # (3,) [m], peak of the transfer bump
    transfer_rotation: np.ndarray   # (3,) [rad]
    pour_offset: np.ndarray         # (3,) [m], from the pouring spot on
    pour_rotation: np.ndarray       # (3,) [rad]
    duration: float                 # [s] without the pause
    speed_harmonics: tuple
    pause_at: float                 # fraction of the duration
    pause: float                    # [s]


@dataclass(frozen=True)
class WateringTask:
    """Raise the can, move towards the plant, tilt about base y until it pours, tilt back.

    The nominal path in phase phi in [0, 1] (:meth:`path`) is
    :func:`lfd_ros.core.synthetic.watering_reference` from ``start_position`` to
    ``pour_position`` with this ``tilt`` and ``sideways`` bulge: up and forward, tilt
    about +y (spout down), pour, tilt back, stay. Per-demonstration offsets (rotation
    vectors likewise) are

    .. math::

        \\delta(\\phi) = \\delta_0 (1 - s(\\phi / 0.4)) + \\delta_1 \\sin^2(\\pi
        \\min(\\phi / 0.5, 1)) + \\delta_p\\, s((\\phi - 0.3) / 0.2)

    with ``s`` the quintic ramp: the start offset (different start poses) fades out,
    the transfer wobble is a bump, the small pouring offset stays to the end. Their
    standard deviations (:meth:`spread_envelope`) are ``start_spread``, ``spread`` and
    ``pour_spread`` (x, y; z half of it), and the ``*_rot_spread`` about x, y, z
    (the pour tilt about y also varies by ``pour_rot_spread``).
    """

    start_position: tuple = param((0.40, 0.0, 0.35),
                                  'nominal start of the can centre (TCP) [m], 3 values')
    pour_position: tuple = param((0.48, 0.0, 0.45), 'can centre while pouring [m], 3 values')
    tilt: float = param(0.8, 'pour angle about base +y [rad]', -3.2, 3.2)
    sideways: float = param(0.03, 'sideways bulge of the transfer [m]', -1.0, 1.0)
    duration: float = param(8.0, 'nominal motion without the pause [s]', 0.1, 600.0)
    duration_variation: float = param(0.15, 'duration +- fraction [-]', 0.0, 0.9)
    speed_variation: float = param(0.3, 'size of the speed changes [-]', 0.0, 0.95)
    pause_min: float = param(0.3, 'shortest pause [s]', 0.0, 60.0)
    pause_max: float = param(0.8, 'longest pause [s] (0: none)', 0.0, 60.0)
    start_spread: float = param(0.03, 'std of the start position offset [m]', 0.0, 0.5)
    start_rot_spread: float = param(0.05, 'std of the start rotation offset [rad]', 0.0, 1.0)
    spread: float = param(0.025, 'std of the transfer offset [m]', 0.0, 0.5)
    rot_spread: float = param(0.06, 'std of the transfer rotation offset [rad]', 0.0, 1.0)
    pour_spread: float = param(0.003, 'std of the offset at the pouring spot [m]', 0.0, 0.5)
    pour_rot_spread: float = param(0.015, 'std of the rotation offset while pouring [rad]',
                                   0.0, 1.0)
    transit_speed: float = param(0.15, 'mean speed between demonstrations [m/s]', 0.01, 2.0)
    transit_rot_speed: float = param(0.5, 'mean rotation speed between demos [rad/s]',
                                     0.01, 5.0)
    settle: float = param(0.5, 'still time before a recording starts [s]', 0.0, 60.0)
    lead: float = param(0.3, 'still time at both ends of a recording [s]', 0.0, 60.0)

    #: Per-axis scale of the position spreads (z varies less: the can is carried level).
    AXIS_SCALE = np.array([1.0, 1.0, 0.5])
    ROT_AXIS_SCALE = np.array([0.5, 1.0, 0.5])

    # -- geometry ----------------------------------------------------------------
    @staticmethod
    def _weights(phi):
        phi = np.asarray(phi, dtype=float)
        a = 1.0 - smoothstep(phi / 0.40)
        b = np.sin(np.pi * np.clip(phi / 0.50, 0.0, 1.0)) ** 2
        c = smoothstep((phi - 0.30) / 0.20)
        return a, b, c

    def spread_envelope(self, phi):
        """Standard deviation of the demonstrations' offsets at phase(s) phi.

        Returns (position std (..., 3) [m], rotation std (..., 3) [rad]) of the offset
        model of the class docstring (clipping at 2 sigma ignored).
        """
        a, b, c = (w[..., None] for w in self._weights(phi))
        pos = np.sqrt((self.start_spread * a) ** 2 + (self.spread * b) ** 2
                      + (self.pour_spread * c) ** 2) * self.AXIS_SCALE
        rot = np.sqrt((self.start_rot_spread * a) ** 2 + (self.rot_spread * b) ** 2
                      + (self.pour_rot_spread * c) ** 2) * self.ROT_AXIS_SCALE
        return pos, rot

    def path(self, phi, var=None):
        """Pose at phase(s) phi: position (..., 3) [m], quaternion (..., 4).

        ``var``: a :class:`WateringVariation` (None: the nominal path).
        """
        phi = np.asarray(phi, dtype=float)
        pos, quat = watering_reference(phi, self.start_position, self.pour_position, self.tilt,
                                       self.sideways)
        if var is not None:
            a, b, c = (w[..., None] for w in self._weights(phi))
            pos = pos + a * var.start_offset + b * var.transfer_offset + c * var.pour_offset
            offs = a * var.start_rotation + b * var.transfer_rotation + c * var.pour_rotation
            # the offset rotation acts on top of the tilt (a person's wrist is not exact)
            return pos, Q.multiply(Q.quat_from_rotvec(offs), quat)
        return pos, quat

    # -- variation ---------------------------------------------------------------
    def variation(self, rng):
        """Draw one :class:`WateringVariation` (normals clipped at 2 sigma)."""
        ps, rs = self.AXIS_SCALE, self.ROT_AXIS_SCALE
        a1 = rng.uniform(-0.6, 0.6)
        a2 = rng.uniform(-1.0, 1.0) * (1.0 - abs(a1))
        return WateringVariation(
            start_offset=_clipped_normal(rng, self.start_spread * ps, 3),
            start_rotation=_clipped_normal(rng, self.start_rot_spread * rs, 3),
            transfer_offset=_clipped_normal(rng, self.spread * ps, 3),
            transfer_rotation=_clipped_normal(rng, self.rot_spread * rs, 3),
            pour_offset=_clipped_normal(rng, self.pour_spread * ps, 3),
            pour_rotation=_clipped_normal(rng, self.pour_rot_spread * rs, 3),
            duration=self.duration * (1.0 + self.duration_variation * rng.uniform(-1, 1)),
            speed_harmonics=(a1, a2, rng.uniform(0, 2 * np.pi)),
            pause_at=rng.uniform(0.12, 0.40),
            pause=rng.uniform(self.pause_min, self.pause_max) if self.pause_max > 0 else 0.0)

    def demonstration(self, seed, k, dt=PLAN_DT):
        """The recorded motion of demonstration ``k`` (:class:`DemoMotion`)."""
        var = self.variation(np.random.default_rng([int(seed), int(k)]))
        _, phi = phase_profile(var.duration, dt, self.speed_variation, var.speed_harmonics,
                               var.pause_at, var.pause)
        pos, quat = self.path(phi, var)
        info = {'demo': int(k), 'duration': var.duration + var.pause,
                'pause': var.pause, 'pause_at': var.pause_at,
                'start_offset': var.start_offset.tolist()}
        return DemoMotion(pos, quat, np.full(len(phi), np.nan), info)

    def add_demo(self, builder, seed, k):
        """Append demonstration ``k`` (transit to its start, settle, recorded motion)."""
        motion = self.demonstration(seed, k, builder.dt)
        p0, q0 = motion.position[0], motion.quaternion[0]
        builder.move_to(p0, q0, _transit_time(builder, p0, q0, self.transit_speed,
                                              self.transit_rot_speed, 1.5))
        builder.hold(self.settle).mark('record_start', k)
        builder.hold(self.lead).append(motion.position, motion.quaternion)
        builder.hold(self.lead).mark('record_stop', k)
        builder.info.append(motion.info)
        return motion


# ------------------------------------------------------------------- contact tasks
@dataclass(frozen=True)
class ContactTask:
    """What the pen tasks (drawing, wiping) share: pressing onto a surface.

    The teacher brings the pen ``lift`` m off the surface in front of the motion's
    start (at ``transit_speed`` / ``transit_rot_speed``), moves onto it in ``approach``
    s pressing with ``touch_force``, settles, starts the recording, ramps the press up
    over ``ramp`` s, makes the motion, ramps down, holds ``lead`` s at both ends of
    the recording; pauses of ``pause_min..pause_max`` s; the press force along the
    motion is :meth:`press_profile`. A subclass adds its own fields after these.
    """

    force_mean: float = param(5.0, 'mean pressing force into the surface, along its '
                              'normal [N]', 0.0, 50.0)
    force_variation: float = param(1.0, 'slow force variation amplitude [N]', 0.0, 20.0)
    force_offset_spread: float = param(0.3, 'std of a per-demo force offset [N]', 0.0, 10.0)
    touch_force: float = param(1.0, 'force while touching before/after the motion [N]',
                               0.0, 20.0)
    lift: float = param(0.03, 'pen distance from the surface between demos [m]', 0.005, 0.3)
    approach: float = param(1.2, 'time to move onto the surface [s]', 0.1, 60.0)
    settle: float = param(1.0, 'still time on the surface before recording [s]', 0.0, 60.0)
    ramp: float = param(0.5, 'press force ramp time [s]', 0.0, 60.0)
    lead: float = param(0.2, 'still time at both ends of a recording [s]', 0.0, 60.0)
    pause_min: float = param(0.3, 'shortest pause [s]', 0.0, 60.0)
    pause_max: float = param(0.8, 'longest pause [s] (0: none)', 0.0, 60.0)
    transit_speed: float = param(0.15, 'mean speed between demonstrations [m/s]', 0.01, 2.0)
    transit_rot_speed: float = param(0.5, 'mean rotation speed between demos [rad/s]',
                                     0.01, 5.0)

    def press_profile(self, progress, var):
        """Intended pressing force [N] at motion progress(es) in [0, 1].

        ``force_mean + force_offset + force_variation * g(p)``, with ``g`` two slow
        sines (``var.force_harmonics``: 0.5-1.5 and 1.5-3 periods over the motion)
        weighted to ``|g| <= 1``.
        """
        a1, f1, p1, a2, f2, p2 = var.force_harmonics
        p = np.asarray(progress, dtype=float)
        g = a1 * np.sin(2 * np.pi * f1 * p + p1) + a2 * np.sin(2 * np.pi * f2 * p + p2)
        return self.force_mean + var.force_offset + self.force_variation * g

    def _contact_stroke(self, builder, k, motion, p_front, n_start, n_path, n_end):
        """The contact part of demonstration ``k``: transit to ``p_front`` (off the
        surface in front of the motion's start), touch, settle, [record: press ramp up,
        the motion, ramp down]; the hand presses along ``n_start`` before the motion,
        ``n_path`` (one per sample, or one) during it and ``n_end`` after (None: the
        task's press axis). The lift off is the caller's."""
        p0, q0 = motion.position[0], motion.quaternion[0]
        builder.move_to(p_front, q0, _transit_time(builder, p_front, q0, self.transit_speed,
                                                   self.transit_rot_speed, 1.0))
        builder.hold(0.2)
        builder.move_to(p0, q0, self.approach, press=self.touch_force, press_direction=n_start)
        builder.hold(self.settle, press=self.touch_force,
                     press_direction=n_start).mark('record_start', k)
        f = motion.press
        builder.hold(self.lead, press=self.touch_force, press_direction=n_start)
        builder.hold(self.ramp, press=(self.touch_force, f[0]), press_direction=n_start)
        builder.append(motion.position, motion.quaternion, f, press_direction=n_path)
        builder.hold(self.ramp, press=(f[-1], self.touch_force), press_direction=n_end)
        builder.hold(self.lead, press=self.touch_force,
                     press_direction=n_end).mark('record_stop', k)
        builder.info.append(motion.info)


# ----------------------------------------------------------------------------- drawing
def maze_corridor_polygon(waypoints=scenes.MAZE_WAYPOINTS_YZ, widths=scenes.MAZE_WIDTHS):
    """Closed polygon (m, 2) in (y, z) [m] of the maze corridor (between its borders)."""
    left, right = scenes.maze_borders(waypoints, widths)
    return np.concatenate([left, right[::-1]])


def point_in_polygon(points, polygon):
    """Even-odd rule: bool (m,) for points (m, 2) inside a simple polygon (k, 2)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    poly = np.asarray(polygon, dtype=float)
    x, y = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide='ignore', invalid='ignore'):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


@dataclass(frozen=True)
class DrawingVariation:
    """Random choices of one drawing demonstration (see :meth:`DrawingTask.variation`)."""

    corners: np.ndarray          # (m + 1, 2) perturbed centre-line points (y, z) [m]
    wobble: np.ndarray           # (m,) lateral bump amplitude per segment [m]
    speeds: np.ndarray           # (m,) mean speed per segment [m/s]
    pause_corner: int            # interior corner index where the teacher pauses
    pause: float                 # [s]
    force_offset: float          # [N]
    force_harmonics: tuple       # (a1, f1, psi1, a2, f2, psi2)
    tilt_harmonics: tuple        # (ry amplitude, ry phase, rz amplitude, rz phase)


@dataclass(frozen=True)
class DrawingTask(ContactTask):
    """Draw through the whiteboard maze pressing the pen into the board (+x).

    The teacher brings the pen ``lift`` m in front of the maze start, pushes it onto the
    board with ``touch_force``, starts the recording, ramps the press up, draws along
    the maze's first ``segments`` segments, ramps the press down, stops the recording
    and lifts the pen. The drawn line goes through perturbed corner points: each
    interior corner is moved by a clipped normal of standard deviation
    ``spread_fraction * w / 2`` across each of its two segments (``w`` that segment's
    corridor width, :data:`scenes.MAZE_WIDTHS`), the start by ``start_spread``, and each
    segment bulges sideways by up to ``wobble * w / 2`` -- so the spread is
    proportional to the corridor width, and the line stays inside the corridor
    (at most ``(2 spread_fraction + wobble) w / 2`` from the centre line).
    Each segment is drawn with a minimum-jerk profile (stopping at the corners) at a
    mean speed ``speed * sqrt(w / mean w)`` (slower where narrow), times ``1 +
    speed_variation * U(-1, 1)``; one pause of ``pause_min..pause_max`` s at a random
    interior corner. Press force: :meth:`press_profile`.
    """

    board_x: float = param(scenes.BOARD_X, 'x of the board surface [m]', -2.0, 2.0)
    segments: int = param(5, 'maze segments drawn [-]', 1, 5)
    speed: float = param(0.06, 'mean drawing speed at mean corridor width [m/s]', 0.001, 1.0)
    speed_variation: float = param(0.2, 'segment speed +- fraction [-]', 0.0, 0.9)
    spread_fraction: float = param(0.3, 'corner offset std / half corridor width [-]', 0.0, 0.45)
    wobble: float = param(0.1, 'segment bulge / half corridor width [-]', 0.0, 0.5)
    start_spread: float = param(0.0015, 'std of the start offset on the board [m]', 0.0, 0.01)
    rot_spread: float = param(0.02, 'pen tilt variation amplitude [rad]', 0.0, 0.5)

    def _maze(self):
        m = int(self.segments)
        if not 1 <= m <= len(scenes.MAZE_WIDTHS):
            raise ValueError(f'segments {m} outside [1, {len(scenes.MAZE_WIDTHS)}]')
        return scenes.MAZE_WAYPOINTS_YZ[:m + 1], scenes.MAZE_WIDTHS[:m]

    def spread_envelope(self):
        """Standard deviation [m] of the corner offsets across each segment, shape (m,):
        ``spread_fraction * w / 2`` (clipping at 2 sigma ignored)."""
        _, widths = self._maze()
        return self.spread_fraction * 0.5 * widths

    # -- variation ---------------------------------------------------------------
    def variation(self, rng):
        """Draw one :class:`DrawingVariation`."""
        points, widths = self._maze()
        m = len(widths)
        seg = np.diff(points, axis=0)
        tangent = seg / np.linalg.norm(seg, axis=1, keepdims=True)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        half = 0.5 * widths
        corners = points.copy()
        corners[0] += _clipped_normal(rng, self.start_spread, 2)
        for j in range(1, m + 1):
            a = _clipped_normal(rng, self.spread_fraction * half[j - 1])
            if j == m:      # the end: across the last segment only
                corners[j] += a * normal[j - 1]
                continue
            b = _clipped_normal(rng, self.spread_fraction * half[j])
            # offset d with n_{j-1} . d = a and n_j . d = b (segments not parallel)
            corners[j] += np.linalg.solve(np.stack([normal[j - 1], normal[j]]), [a, b])
        wobble = rng.uniform(-1.0, 1.0, m) * self.wobble * half
        speeds = self.speed * np.sqrt(widths / np.mean(scenes.MAZE_WIDTHS)) \
            * (1.0 + self.speed_variation * rng.uniform(-1.0, 1.0, m))
        a1 = rng.uniform(0.3, 0.7)
        return DrawingVariation(
            corners=corners, wobble=wobble, speeds=speeds,
            pause_corner=int(rng.integers(1, m)) if m > 1 else 0,
            pause=rng.uniform(self.pause_min, self.pause_max) if self.pause_max > 0 else 0.0,
            force_offset=float(_clipped_normal(rng, self.force_offset_spread)),
            force_harmonics=(a1, rng.uniform(0.5, 1.5), rng.uniform(0, 2 * np.pi),
                             1.0 - a1, rng.uniform(1.5, 3.0), rng.uniform(0, 2 * np.pi)),
            tilt_harmonics=(rng.uniform(-1, 1) * self.rot_spread, rng.uniform(0, 2 * np.pi),
                            rng.uniform(-1, 1) * self.rot_spread, rng.uniform(0, 2 * np.pi)))

    def _orientation(self, progress, var):
        ay, py, az, pz = var.tilt_harmonics
        p = np.asarray(progress, dtype=float)
        rv = np.stack([np.zeros_like(p), ay * np.sin(np.pi * p + py) - ay * np.sin(py),
                       az * np.sin(np.pi * p + pz) - az * np.sin(pz)], axis=-1)
        return Q.quat_from_rotvec(rv)

    def drawing_line(self, var, dt=PLAN_DT):
        """The drawn motion: (t (n,), yz (n, 2) [m], progress (n,) in [0, 1]).

        Segment ``i`` runs from corner i to corner i+1 with a minimum-jerk profile of
        duration ``L_i / speeds_i`` (mean speed ``speeds_i``, at rest at the corners);
        the pause is spent at corner ``pause_corner``.
        """
        corners = var.corners
        seg = np.diff(corners, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1) / lengths[:, None]
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        yz, prog = [corners[:1]], [np.zeros(1)]
        for i, (length, v) in enumerate(zip(lengths, var.speeds)):
            if i == var.pause_corner and var.pause > 0.0:
                k = max(1, int(round(var.pause / dt)))
                yz.append(np.repeat(yz[-1][-1:], k, axis=0))
                prog.append(np.full(k, prog[-1][-1]))
            k = max(1, int(round(length / v / dt)))
            s = minimum_jerk(np.arange(1, k + 1) / k)
            pts = corners[i] + s[:, None] * seg[i] \
                + (var.wobble[i] * np.sin(np.pi * s))[:, None] * normal[i]
            yz.append(pts)
            prog.append((cum[i] + s * length) / cum[-1])
        yz, prog = np.concatenate(yz), np.concatenate(prog)
        return np.arange(len(yz)) * dt, yz, prog

    def demonstration(self, seed, k, dt=PLAN_DT):
        """The drawing part of demonstration ``k`` (between the press ramps)."""
        var = self.variation(np.random.default_rng([int(seed), int(k)]))
        t, yz, prog = self.drawing_line(var, dt)
        pos = np.column_stack([np.full(len(yz), self.board_x), yz])
        info = {'demo': int(k), 'duration': float(t[-1]),
                'pause': var.pause, 'pause_corner': var.pause_corner,
                'force_offset': var.force_offset, 'speeds': var.speeds.tolist()}
        return DemoMotion(pos, self._orientation(prog, var), self.press_profile(prog, var),
                          info)

    # -- where the board is (overridden by TiltedDrawingTask) -------------------------
    def _press_direction(self):
        """Press direction (3,) of the hand, or None: the task's press axis (+x)."""
        return None

    def _lifted(self, position, distance):
        """``position`` moved ``distance`` [m] off the board, towards the robot."""
        return position - np.array([distance, 0.0, 0.0])

    def _near_board(self, position):
        """True if ``position`` is closer to the board than ``lift`` (or in it)."""
        return position[0] > self.board_x - self.lift

    def _in_front(self, position, reference):
        """``position`` moved along the normal to ``reference``'s distance off the board."""
        return position - [position[0] - reference[0], 0, 0]

    def add_demo(self, builder, seed, k):
        """Append demonstration ``k``: transit in front of the maze start, touch, settle,
        [record: press ramp up, draw, ramp down], lift."""
        motion = self.demonstration(seed, k, builder.dt)
        p0 = motion.position[0]
        n = self._press_direction()
        p_front = self._lifted(p0, self.lift)
        if self._near_board(builder.last_position):   # on the board: lift first
            front = self._in_front(builder.last_position, p_front)
            builder.move_to(front, builder.last_quaternion, 0.8)
        self._contact_stroke(builder, k, motion, p_front, n, n, n)
        end = self._lifted(builder.last_position, self.lift)
        builder.move_to(end, builder.last_quaternion, 0.8)
        return motion


@dataclass(frozen=True)
class TiltedDrawingTask(DrawingTask):
    """:class:`DrawingTask` on a tilted whiteboard (scene ``whiteboard_tilted``).

    The board is :func:`sim_bridge.sim.scenes.board_pose` ``(*board_tilt, board_x)``.
    The plan is the upright one in board coordinates -- the drawn line at depth 0 and
    (y, z) = the upright line's minus the maze centre, the pen tilt variation about the
    board's y and z axes, lifting along the board's outward normal -- mapped to base by
    the board pose (:func:`~sim_bridge.sim.scenes.upright_to_board_pose`, the map that
    places the scene's maze): the path lies on the tilted surface, the pen axis (TCP x)
    is the board's inward normal (up to the tilt variation) and the hand presses along
    it. ``board_tilt`` (0, 0) draws the upright task's line (bit for bit).
    """

    board_tilt: tuple = param(tuple(scenes.TILTED_BOARD_TILT_DEG),
                              'board tilt about base y, then about base z, about the maze '
                              'centre on the surface [deg], 2 values')

    def board_pose(self):
        """The board's :class:`sim_bridge.sim.scenes.BoardPose` in base."""
        return scenes.board_pose(*self.board_tilt, board_x=self.board_x)

    def demonstration(self, seed, k, dt=PLAN_DT):
        """The drawing part of demonstration ``k`` on the tilted board (base frame)."""
        up = super().demonstration(seed, k, dt)     # in the upright board's base frame
        pose = self.board_pose()
        quat = Q.multiply(pose.quaternion, up.quaternion)   # tilt about the board's axes
        return DemoMotion(scenes.upright_to_board_pose(up.position, pose), quat, up.press,
                          up.info)

    def _press_direction(self):
        return self.board_pose().normal

    def _depth(self, position):
        """Signed distance [m] of ``position`` into the board along its normal."""
        pose = self.board_pose()
        return float((np.asarray(position, dtype=float) - pose.origin) @ pose.normal)

    def _lifted(self, position, distance):
        return np.asarray(position, dtype=float) - distance * self.board_pose().normal

    def _near_board(self, position):
        return self._depth(position) > -self.lift

    def _in_front(self, position, reference):
        shift = self._depth(reference) - self._depth(position)
        return np.asarray(position, dtype=float) + shift * self.board_pose().normal


# ----------------------------------------------------------------------------- wiping
@dataclass(frozen=True)
class WipingVariation:
    """Random choices of one wiping demonstration (see :meth:`WipingTask.variation`)."""

    arc: tuple                   # (from, to) surface angles of the stroke [rad]
    y: float                     # y of the stroke [m]
    speeds: np.ndarray           # (strokes,) mean speed of each pass [m/s]
    pause_turn: int              # turn (1 .. strokes - 1) where the teacher pauses; 0: none
    pause: float                 # [s]
    force_offset: float          # [N]
    force_harmonics: tuple       # (a1, f1, psi1, a2, f2, psi2), as DrawingVariation's


@dataclass(frozen=True)
class WipingTask(ContactTask):
    """Wipe over the cylinder (scene ``cylinder``) pressing the pen along the surface normal.

    The stroke is an arc of the cylinder's surface at constant ``y``
    (:func:`sim_bridge.sim.scenes.cylinder_surface`): ``strokes`` passes between the
    surface angles ``arc_deg`` (up, back, ...), each with a minimum-jerk profile (at
    rest at the turns) at its own mean speed ``speed * (1 + speed_variation U(-1,
    1))``, with one pause of ``pause_min..pause_max`` s at a random turn. The pen axis
    (TCP x) is the local inward normal (the TCP frame is ``R_y(angle)``) and the hand
    presses along it, so the force direction follows the curvature. Demonstrations
    differ by the speeds, the pause, a clipped normal offset of ``y`` (``y_spread``) and
    of both arc ends (``arc_spread``), and the press force (:meth:`press_profile`: the
    drawing task's slow variation around ``force_mean``). The teacher brings the pen
    ``lift`` m out from the arc start, touches with ``touch_force``, starts the
    recording, ramps the press up, wipes, ramps down, stops and lifts radially.
    """

    arc_deg: tuple = param(tuple(scenes.CYLINDER_WIPE_ARC_DEG),
                           'wiping arc: surface angles above the front of the cylinder, '
                           'from and to [deg], 2 values')
    y: float = param(0.0, 'y of the stroke on the cylinder [m]', -0.2, 0.2)
    strokes: int = param(2, 'passes along the arc (1: up, 2: up and back, ...) [-]', 1, 10)
    speed: float = param(0.05, 'mean wiping speed along the surface [m/s]', 0.001, 1.0)
    speed_variation: float = param(0.2, 'pass speed +- fraction [-]', 0.0, 0.9)
    y_spread: float = param(0.008, 'std of the stroke y offset [m]', 0.0, 0.1)
    arc_spread: float = param(1.5, 'std of the offsets of the arc ends [deg]', 0.0, 10.0)
    pause_min: float = param(0.2, 'shortest pause at a turn [s]', 0.0, 60.0)
    pause_max: float = param(0.5, 'longest pause at a turn [s] (0: none)', 0.0, 60.0)

    def variation(self, rng):
        """Draw one :class:`WipingVariation` (normals clipped at 2 sigma)."""
        m = int(self.strokes)
        a0, a1 = np.radians(np.asarray(self.arc_deg, dtype=float))
        da = _clipped_normal(rng, np.radians(self.arc_spread), 2)
        speeds = self.speed * (1.0 + self.speed_variation * rng.uniform(-1.0, 1.0, m))
        a1_force = rng.uniform(0.3, 0.7)
        return WipingVariation(
            arc=(float(a0 + da[0]), float(a1 + da[1])),
            y=float(self.y + _clipped_normal(rng, self.y_spread)), speeds=speeds,
            pause_turn=int(rng.integers(1, m)) if m > 1 else 0,
            pause=rng.uniform(self.pause_min, self.pause_max) if self.pause_max > 0 else 0.0,
            force_offset=float(_clipped_normal(rng, self.force_offset_spread)),
            force_harmonics=(a1_force, rng.uniform(0.5, 1.5), rng.uniform(0, 2 * np.pi),
                             1.0 - a1_force, rng.uniform(1.5, 3.0), rng.uniform(0, 2 * np.pi)))

    def stroke(self, var, dt=PLAN_DT):
        """The wiping motion: (t (n,) [s], surface angle (n,) [rad], progress (n,) in
        [0, 1]). Pass ``i`` (0-based) runs between the arc ends (from ``arc[0]`` for
        even ``i``) in ``r |a1 - a0| / speeds_i`` s; the pause is spent at turn
        ``pause_turn`` (before pass ``pause_turn``)."""
        a0, a1 = var.arc
        span = a1 - a0
        m = len(var.speeds)
        angle, prog = [np.array([a0])], [np.zeros(1)]
        for i, v in enumerate(var.speeds):
            if i == var.pause_turn and i > 0 and var.pause > 0.0:
                k = max(1, int(round(var.pause / dt)))
                angle.append(np.repeat(angle[-1][-1:], k))
                prog.append(np.full(k, prog[-1][-1]))
            k = max(1, int(round(scenes.CYLINDER_RADIUS * abs(span) / v / dt)))
            s = minimum_jerk(np.arange(1, k + 1) / k)
            start, sign = (a0, 1.0) if i % 2 == 0 else (a1, -1.0)
            angle.append(start + sign * s * span)
            prog.append((i + s) / m)
        angle, prog = np.concatenate(angle), np.concatenate(prog)
        return np.arange(len(angle)) * dt, angle, prog

    def demonstration(self, seed, k, dt=PLAN_DT):
        """The wiping part of demonstration ``k`` (between the press ramps)."""
        var = self.variation(np.random.default_rng([int(seed), int(k)]))
        t, angle, prog = self.stroke(var, dt)
        pos, normal = scenes.cylinder_surface(angle, var.y)
        quat = Q.quat_from_rotvec(angle[:, None] * np.array([0.0, 1.0, 0.0]))
        info = {'demo': int(k), 'duration': float(t[-1]), 'pause': var.pause,
                'pause_turn': var.pause_turn, 'arc': list(var.arc), 'y': var.y,
                'force_offset': var.force_offset, 'speeds': var.speeds.tolist()}
        return DemoMotion(pos, quat, self.press_profile(prog, var), info, normal)

    @staticmethod
    def _radial_out(position, distance):
        """``position`` moved radially (in x-z, away from the axis) to ``distance`` [m]
        from the cylinder's axis."""
        c = scenes.CYLINDER_CENTER
        d = np.asarray(position, dtype=float) - c
        r = np.hypot(d[0], d[2])
        return np.array([c[0] + d[0] * distance / r, position[1], c[2] + d[2] * distance / r])

    def add_demo(self, builder, seed, k):
        """Append demonstration ``k``: transit out from the arc start, touch, settle,
        [record: press ramp up, wipe, ramp down], lift radially."""
        motion = self.demonstration(seed, k, builder.dt)
        p0, n0 = motion.position[0], motion.press_direction[0]
        n1 = motion.press_direction[-1]
        out = scenes.CYLINDER_RADIUS + self.lift
        p_front = p0 - self.lift * n0
        last = builder.last_position
        if np.hypot(*(last - scenes.CYLINDER_CENTER)[[0, 2]]) < out - 1e-6:   # lift first
            builder.move_to(self._radial_out(last, out), builder.last_quaternion, 0.8)
        self._contact_stroke(builder, k, motion, p_front, n0, motion.press_direction, n1)
        builder.move_to(builder.last_position - self.lift * n1, builder.last_quaternion, 0.8)
        return motion


def plan_session(task, n_demos, seed, position, quaternion, dt=PLAN_DT, final_hold=0.2):
    """The hand plan of ``n_demos`` demonstrations from the arm's current pose.

    Parameters
    ----------
    task : a plan (WateringTask, DrawingTask, ...: anything with ``add_demo``)
    n_demos : int
    seed : int
    position : (3,) [m], quaternion : (4,) (w, x, y, z). Current TCP pose.

    Returns
    -------
    HandPlan with events record_start/record_stop per demonstration and a final ``end``.
    """
    if n_demos < 1:
        raise ValueError('n_demos must be >= 1')
    builder = PlanBuilder(position, quaternion, dt)
    for k in range(int(n_demos)):
        task.add_demo(builder, seed, k)
    builder.hold(final_hold).mark('end')
    return builder.build()
