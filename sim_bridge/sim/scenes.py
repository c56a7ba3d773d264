"""Scene geometry shared by the simulation, the demonstrator and the evaluation.

Everything is in ``base`` (= the simulation's world frame, ``panda_link0`` on the
floor/table top at z = 0), metres. This module holds the numbers, small geometry helpers
and each scene's geometry function (numpy only): ``build_<scene>(world)`` adds the
scene's bodies through the :class:`sim_bridge.sim.mujoco_model.SceneWorld` it is given
(MuJoCo stays in mujoco_model); the demonstrator plans along the same numbers. Which
scenes exist, their tools and home configurations are registry entries
(:mod:`lfd_ros.tasks`, ``Scene(..., geometry='sim_bridge.sim.scenes:build_<scene>')``).

Scenes
------
- ``empty``: the floor plane only (tool ``none``).
- ``whiteboard``: a rigid board whose drawing surface is the plane ``x = BOARD_X``
  (facing the robot, outward normal -x), perpendicular to the base x axis, with a maze
  drawn on it (visual only): a centre line through :data:`MAZE_WAYPOINTS_YZ` with
  axis-parallel segments, each with its own corridor width :data:`MAZE_WIDTHS`, the
  borders given by :func:`maze_borders` (tool ``pen``).
- ``whiteboard_tilted``: the same board, frame and maze rotated about the maze centre
  on the surface by :data:`TILTED_BOARD_TILT_DEG` (about base y, then about base z);
  where it is: :func:`board_pose` (tool ``pen``).
- ``cylinder``: a rigid horizontal cylinder (axis along base y, radius
  :data:`CYLINDER_RADIUS`, centre line through :data:`CYLINDER_CENTER`) on two stands,
  for wiping over its front and top; its surface: :func:`cylinder_surface` (tool ``pen``).
- ``watering``: a plant in a pot on the floor in front of the robot (tool
  ``watering_can``); water poured from the spout should land inside
  :data:`POT_RADIUS` of :data:`PLANT_POSITION`.
"""
from typing import NamedTuple

import numpy as np

from lfd_ros.core import quaternion as Q

__all__ = ['FLOOR_Z', 'BOARD_X', 'BOARD_THICKNESS', 'BOARD_CENTER_YZ', 'BOARD_SIZE_YZ',
           'BOARD_CONTACT', 'MAZE_WAYPOINTS_YZ', 'MAZE_WIDTHS', 'MAZE_LINE_WIDTH',
           'PLANT_POSITION', 'POT_RADIUS', 'POT_HEIGHT', 'PLANT_HEIGHT', 'maze_borders',
           'build_whiteboard', 'build_watering', 'MAZE_CENTER_YZ', 'TILTED_BOARD_TILT_DEG',
           'BoardPose', 'board_pose', 'upright_to_board_pose', 'build_whiteboard_tilted',
           'CYLINDER_CENTER', 'CYLINDER_RADIUS', 'CYLINDER_LENGTH', 'CYLINDER_CONTACT',
           'CYLINDER_WIPE_ARC_DEG', 'cylinder_surface', 'build_cylinder', 'CylinderSurface',
           'surface_whiteboard', 'surface_whiteboard_tilted', 'surface_cylinder']

FLOOR_Z = 0.0

# --- whiteboard -------------------------------------------------------------------
#: x of the drawing surface [m] (the board occupies x in [BOARD_X, BOARD_X + thickness]).
BOARD_X = 0.55
BOARD_THICKNESS = 0.02
#: Centre (y, z) and size (width along y, height along z) of the board face [m].
BOARD_CENTER_YZ = np.array([0.0, 0.45])
BOARD_SIZE_YZ = np.array([0.60, 0.50])
#: Pen-board contact (MuJoCo solref = (time constant [s], damping ratio), solimp,
#: friction): stiff and well damped, stable at a 1 ms step (time constant 2 steps is
#: MuJoCo's lower bound; we take 4 ms), friction modest (marker on whiteboard ~0.2).
BOARD_CONTACT = {
    'solref': (0.004, 1.0),
    'solimp': (0.95, 0.99, 0.001, 0.5, 2.0),
    'friction': (0.2, 0.005, 0.0001),
}
#: Maze centre line on the board, (y, z) [m]; start at row 0, segments alternate
#: along y and z (the thesis' borders are parallel to y or z).
MAZE_WAYPOINTS_YZ = np.array([
    [-0.15, 0.55],
    [0.12, 0.55],
    [0.12, 0.43],
    [-0.10, 0.43],
    [-0.10, 0.31],
    [0.15, 0.31],
])
#: Corridor width (distance between the two borders) of each segment [m], shape (5,).
MAZE_WIDTHS = np.array([0.07, 0.04, 0.06, 0.03, 0.05])
#: Drawn border line thickness [m] (visual only).
MAZE_LINE_WIDTH = 0.004
#: Centre (y, z) of the maze's bounding box [m]: the pivot of a tilted board.
MAZE_CENTER_YZ = 0.5 * (MAZE_WAYPOINTS_YZ.min(axis=0) + MAZE_WAYPOINTS_YZ.max(axis=0))
#: Tilt of the ``whiteboard_tilted`` board [deg]: (about base y, then about base z).
#: +y tilts the top of the board away from the robot (the surface faces up and towards
#: it); +z turns the surface normal towards +y.
TILTED_BOARD_TILT_DEG = (30.0, 20.0)

# --- cylinder (wiping) -------------------------------------------------------------
#: A point on the cylinder's axis (the axis is parallel to base y) [m].
CYLINDER_CENTER = np.array([0.72, 0.0, 0.30])
#: Radius [m] and length along y [m] of the cylinder.
CYLINDER_RADIUS = 0.20
CYLINDER_LENGTH = 0.50
#: Pen-cylinder contact: the board's (stiff, well damped, stable at 1 ms).
CYLINDER_CONTACT = BOARD_CONTACT
#: The nominal wiping arc (:func:`cylinder_surface` angles, from, to) [deg] at y = 0:
#: from just above the front up towards the top, where the arm reaches it comfortably.
CYLINDER_WIPE_ARC_DEG = (5.0, 45.0)

# --- watering ---------------------------------------------------------------------
#: Centre of the pot's bottom on the floor [m].
PLANT_POSITION = np.array([0.72, 0.0, 0.0])
POT_RADIUS = 0.085
POT_HEIGHT = 0.16
#: Top of the foliage above the floor [m] (foliage is visual only).
PLANT_HEIGHT = 0.30


def _offset_lines(points, half_widths, side):
    """Offset each segment of a 2-D polyline by +-half width; returns (n-1, 2, 2) lines."""
    seg = np.diff(points, axis=0)
    tangent = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) * side
    start = points[:-1] + normal * half_widths[:, None]
    return np.stack([start, start + seg], axis=1), tangent


def maze_borders(waypoints=MAZE_WAYPOINTS_YZ, widths=MAZE_WIDTHS):
    """The two border polylines of the maze corridor, each shape (n, 2) in (y, z) [m].

    Each segment's centre line is offset by +-width/2 along its normal; consecutive
    offset lines are joined at their intersection (a mitre joint), the ends are the
    offset end points. ``left`` is on the +normal side of the direction of travel
    (normal = tangent rotated +90 deg in the y-z plane).
    """
    points = np.asarray(waypoints, dtype=float)
    half = 0.5 * np.asarray(widths, dtype=float)
    borders = []
    for side in (1.0, -1.0):
        lines, tangent = _offset_lines(points, half, side)
        out = [lines[0, 0]]
        for i in range(len(lines) - 1):
            p, d = lines[i, 0], tangent[i]
            r, e = lines[i + 1, 0], tangent[i + 1]
            den = d[0] * e[1] - d[1] * e[0]
            if abs(den) < 1e-12:            # collinear: continue straight
                out.append(lines[i, 1])
                continue
            t = ((r[0] - p[0]) * e[1] - (r[1] - p[1]) * e[0]) / den
            out.append(p + t * d)
        out.append(lines[-1, 1])
        borders.append(np.array(out))
    return borders[0], borders[1]


class BoardPose(NamedTuple):
    """Pose of a (possibly tilted) whiteboard: the board frame in ``base``.

    The board frame has its origin on the drawing surface at the maze centre
    (:data:`MAZE_CENTER_YZ` of the upright board), x = the inward surface normal (into
    the board: the pen's pressing direction; +x of base for the upright board), y and z
    in the surface (base y and z for the upright board, the maze's (y, z) axes).

    origin : ndarray (3,) [m]. rotation : ndarray (3, 3), base from board (columns: the
    board's x, y, z axes in base). quaternion : ndarray (4,), (w, x, y, z), the same
    rotation. tilt_deg : (about y, about z) [deg] of :func:`board_pose`.
    """

    origin: np.ndarray
    rotation: np.ndarray
    quaternion: np.ndarray
    tilt_deg: tuple = (0.0, 0.0)

    @property
    def normal(self):
        """The inward surface normal (3,) in base (the board's x axis)."""
        return self.rotation[:, 0].copy()

    def normal_at(self, points):
        """The inward normal at each of ``points`` (n, 3) [m]: (n, 3), the same for all."""
        return np.tile(self.rotation[:, 0], (len(points), 1))

    def to_base(self, points):
        """Board-frame points (..., 3) [m] -> base."""
        return self.origin + np.asarray(points, dtype=float) @ self.rotation.T


def board_pose(tilt_y_deg=0.0, tilt_z_deg=0.0, board_x=BOARD_X):
    """Where the whiteboard is: the :class:`BoardPose` of the board tilted by
    ``tilt_y_deg`` about base y, then by ``tilt_z_deg`` about base z [deg], both about
    the pivot ``(board_x, MAZE_CENTER_YZ)`` on the surface, ``R = R_z(tilt_z)
    R_y(tilt_y)``.

    The upright board (both 0) is exactly the identity rotation with the origin at the
    pivot; the ``whiteboard_tilted`` scene is ``board_pose(*TILTED_BOARD_TILT_DEG)``.
    The one definition of the board pose: the scene geometry and the scripted teacher
    use it.
    """
    ay, az = np.radians(float(tilt_y_deg)), np.radians(float(tilt_z_deg))
    cy, sy, cz, sz = np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    r_y = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    r_z = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    q_y = np.array([np.cos(ay / 2), 0.0, np.sin(ay / 2), 0.0])
    q_z = np.array([np.cos(az / 2), 0.0, 0.0, np.sin(az / 2)])
    origin = np.array([float(board_x), MAZE_CENTER_YZ[0], MAZE_CENTER_YZ[1]])
    return BoardPose(origin, r_z @ r_y, Q.multiply(q_z, q_y),
                     (float(tilt_y_deg), float(tilt_z_deg)))


def upright_to_board_pose(points, pose):
    """Move points (..., 3) [m] given in base for the upright board (surface x =
    ``pose.origin[0]``) with the board to ``pose``: ``origin + R (p - origin)``,
    evaluated as ``(origin - R origin) + R p`` so that the identity pose returns the
    points bit for bit."""
    shift = pose.origin - pose.rotation @ pose.origin
    return shift + np.asarray(points, dtype=float) @ pose.rotation.T


class _PosedWorld:
    """A :class:`~sim_bridge.sim.mujoco_model.SceneWorld` seen through a board pose: the
    geoms a builder places for the upright board are moved with the board to ``pose``
    (positions by :func:`upright_to_board_pose`, orientations rotated from the left)."""

    def __init__(self, world, pose):
        self.world = world
        self.spec = world.spec
        self.pose = pose

    def _place(self, pos, quat):
        p = upright_to_board_pose(np.asarray(pos, dtype=float), self.pose)
        q = Q.multiply(self.pose.quaternion, Q.IDENTITY if quat is None else
                       np.asarray(quat, dtype=float))
        return p.tolist(), q.tolist()

    def solid(self, shape, pos, size, *, quat=None, **kw):
        pos, quat = self._place(pos, quat)
        return self.world.solid(shape, pos, size, quat=quat, **kw)

    def visual(self, shape, pos, size, *, quat=None, **kw):
        pos, quat = self._place(pos, quat)
        return self.world.visual(shape, pos, size, quat=quat, **kw)


def build_whiteboard(world, stand=True):
    """The whiteboard (colliding), its stand and frame, and the maze lines (visual).

    ``stand``: add the two stand legs (a tilted board gets its own stand).
    """
    t = BOARD_THICKNESS
    cy, cz = BOARD_CENTER_YZ
    wy, hz = BOARD_SIZE_YZ
    world.solid('box', pos=[BOARD_X + t / 2, cy, cz], size=[t / 2, wy / 2, hz / 2],
                name='board', rgba=[0.97, 0.97, 0.97, 1.0], solref=BOARD_CONTACT['solref'],
                solimp=BOARD_CONTACT['solimp'], friction=BOARD_CONTACT['friction'], condim=3)
    frame_col = [0.55, 0.56, 0.6, 1.0]
    for sgn in (-1.0, 1.0):   # stand legs and the frame are visual only
        if stand:
            world.visual('box', pos=[BOARD_X + t + 0.015, cy + sgn * (wy / 2 - 0.02),
                                     cz / 2], size=[0.015, 0.015, cz / 2], rgba=frame_col)
        world.visual('box', pos=[BOARD_X + t / 2, cy, cz + sgn * (hz / 2 + 0.008)],
                     size=[t / 2 + 0.004, wy / 2 + 0.016, 0.008], rgba=frame_col)
        world.visual('box', pos=[BOARD_X + t / 2, cy + sgn * (wy / 2 + 0.008), cz],
                     size=[t / 2 + 0.004, 0.008, hz / 2], rgba=frame_col)
    # The maze: border lines drawn 0.5 mm in front of the surface (no collision).
    x_line = BOARD_X - 0.0005
    half_line = MAZE_LINE_WIDTH / 2
    for border in maze_borders():
        for (y0, z0), (y1, z1) in zip(border[:-1], border[1:]):
            length = float(np.hypot(y1 - y0, z1 - z0))
            angle = float(np.arctan2(z1 - z0, y1 - y0))
            quat = [np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0]   # about x
            world.visual('box', pos=[x_line, (y0 + y1) / 2, (z0 + z1) / 2], quat=quat,
                         size=[0.0004, length / 2 + half_line, half_line],
                         rgba=[0.05, 0.05, 0.1, 1.0])
    for (y, z), col in ((MAZE_WAYPOINTS_YZ[0], [0.1, 0.7, 0.2, 1.0]),
                        (MAZE_WAYPOINTS_YZ[-1], [0.85, 0.15, 0.1, 1.0])):
        world.visual('cylinder', pos=[x_line, y, z], quat=[np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0],
                     size=[0.008, 0.0004], rgba=col)


def build_whiteboard_tilted(world, tilt_deg=TILTED_BOARD_TILT_DEG):
    """The whiteboard of :func:`build_whiteboard` (board, frame, maze) tilted by
    ``tilt_deg`` = (about y, about z) [deg] (:func:`board_pose`), on a post (visual)
    from the floor to the middle of the board's back."""
    pose = board_pose(*tilt_deg)
    build_whiteboard(_PosedWorld(world, pose), stand=False)
    back = pose.to_base([BOARD_THICKNESS, BOARD_CENTER_YZ[0] - MAZE_CENTER_YZ[0],
                         BOARD_CENTER_YZ[1] - MAZE_CENTER_YZ[1]])
    world.visual('box', pos=[back[0], back[1], (back[2] + FLOOR_Z) / 2],
                 size=[0.015, 0.015, (back[2] - FLOOR_Z) / 2], rgba=[0.55, 0.56, 0.6, 1.0])


def cylinder_surface(angle, y=0.0):
    """Point and inward normal of the cylinder's surface at ``angle`` [rad] and ``y`` [m].

    ``angle`` is measured about base +y from the front (0: the point nearest the robot,
    at the axis' height, inward normal +x) towards the top (pi/2: the top, normal -z):
    ``p = CYLINDER_CENTER + (0, y, 0) + r (-cos a, 0, sin a)``, ``n = (cos a, 0, -sin a)``
    (= R_y(a) x, so a pen along R_y(a) points along the normal). Broadcasts; returns
    (points (..., 3) [m], normals (..., 3)).
    """
    a = np.asarray(angle, dtype=float)
    y = np.broadcast_to(np.asarray(y, dtype=float), a.shape)
    normal = np.stack([np.cos(a), np.zeros_like(a), -np.sin(a)], axis=-1)
    point = CYLINDER_CENTER + np.stack([np.zeros_like(a), y, np.zeros_like(a)], axis=-1) \
        - CYLINDER_RADIUS * normal
    return point, normal


class CylinderSurface(NamedTuple):
    """The cylinder's surface: ``center`` (3,) [m] a point on its axis (along base y),
    ``radius`` [m]."""

    center: np.ndarray
    radius: float

    def normal_at(self, points):
        """The inward normal (n, 3) at each of ``points`` (n, 3) [m] (towards the axis,
        in the plane normal to it)."""
        d = np.asarray(self.center, float) - np.asarray(points, float)
        d[:, 1] = 0.0
        return d / np.linalg.norm(d, axis=1, keepdims=True)


# The contact surface of each scene with one, the registry's ``Scene.surface``: what a
# measurement in the surface's axes needs (``normal_at``; a plane's pose).
def surface_whiteboard():
    """The upright board (:func:`board_pose` untilted)."""
    return board_pose(0.0, 0.0)


def surface_whiteboard_tilted():
    """The ``whiteboard_tilted`` board (:data:`TILTED_BOARD_TILT_DEG`)."""
    return board_pose(*TILTED_BOARD_TILT_DEG)


def surface_cylinder():
    """The ``cylinder`` scene's cylinder."""
    return CylinderSurface(CYLINDER_CENTER.copy(), CYLINDER_RADIUS)


def build_cylinder(world):
    """The cylinder (colliding; axis along base y) and its two end stands (visual)."""
    cx, cy, cz = CYLINDER_CENTER
    r, half = CYLINDER_RADIUS, CYLINDER_LENGTH / 2
    world.solid('cylinder', pos=[cx, cy, cz], size=[r, half],
                quat=[np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0],      # local z -> base -y
                name='cylinder', rgba=[0.8, 0.82, 0.86, 1.0],
                solref=CYLINDER_CONTACT['solref'], solimp=CYLINDER_CONTACT['solimp'],
                friction=CYLINDER_CONTACT['friction'], condim=3)
    for sgn in (-1.0, 1.0):
        world.visual('box', pos=[cx, cy + sgn * (half + 0.01), (cz + FLOOR_Z) / 2],
                     size=[0.03, 0.01, (cz - FLOOR_Z) / 2], rgba=[0.55, 0.56, 0.6, 1.0])


def build_watering(world):
    """The pot (colliding) with soil, stem and foliage (visual)."""
    px, py, pz = PLANT_POSITION
    r, h = POT_RADIUS, POT_HEIGHT
    world.solid('cylinder', pos=[px, py, pz + h / 2], size=[r, h / 2], name='pot',
                rgba=[0.72, 0.36, 0.2, 1.0])
    world.visual('cylinder', pos=[px, py, pz + h + 0.001], size=[r * 0.92, 0.002],
                 name='soil', rgba=[0.3, 0.2, 0.12, 1.0])
    stem_h = PLANT_HEIGHT - h
    world.visual('capsule', pos=[px, py, pz + h + stem_h / 2], size=[0.006, stem_h / 2],
                 rgba=[0.2, 0.5, 0.15, 1.0])
    rng = np.random.default_rng(7)   # fixed foliage layout
    for k in range(7):
        a = 2 * np.pi * k / 7
        rad = 0.04 + 0.02 * rng.random()
        zc = pz + h + 0.05 + stem_h * 0.7 * rng.random()
        world.visual('ellipsoid', pos=[px + rad * np.cos(a), py + rad * np.sin(a), zc],
                     quat=[np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)],
                     size=[0.045, 0.018, 0.006], rgba=[0.18, 0.55 + 0.1 * rng.random(), 0.2, 1])
