"""The robot model shared by the controller and the simulation: one URDF, two loaders.

:func:`build_urdf` writes the single source of truth: the Franka Panda of
``example-robot-data`` with its hand and fingers removed (7 revolute arm joints), plus,
fixed to the flange, a Bota-SensONE-like F/T sensor body, the tool of the task (its mass,
centre of mass and inertia) and a massless ``tcp`` frame at the tool's working point.
Pinocchio loads that text here (:class:`RobotModel`, used by the 1 kHz controller);
``sim_bridge.sim.mujoco_model`` compiles the very same text with MuJoCo, so the mass
matrix, the bias torques and the TCP kinematics of the two agree to rounding error
(``test/test_robot_model.py`` checks 1e-6 relative at random states).

Frames (all right-handed, metres):

- ``base``: ``panda_link0``; the world frame of the simulation.
- ``flange``: ``panda_link7`` + 0.107 m along its z (Franka's ``panda_link8``), no
  rotation (the Franka hand's -45 deg about z is *not* applied).
- ``ft_sensor``: the sensor body, from the flange face to 0.025 m along flange z.
- ``tool``: origin at the sensor's tool-side face (the measurement reference point),
  axes = flange axes; the tool's inertial parameters are given in this frame.
- ``tcp`` (the thesis' Psi_EE): the flange axes rotated by pi about flange x (so TCP
  z points back towards the flange, and with the flange pointing down and flange x
  along base x the TCP axes equal the base axes: quaternions stay near (1, 0, 0, 0) in
  the task poses, away from the q/-q sign ambiguity). Origin per tool (:data:`TOOLS`):
  ``none`` the face of a light adapter plate; ``pen`` the marker tip, the pen held in
  an L-shaped holder along flange +x, so TCP x is the pen axis pointing at the
  board; ``watering_can`` the centre of the can body (close to its centre of mass,
  so tilting the TCP about y tilts the can about itself; spout along TCP +x).

Joint damping and friction (Gaz et al. 2019, identified on a Panda) are written into the
URDF ``<dynamics>`` tags; MuJoCo uses them as viscous damping and Coulomb
``frictionloss``, Pinocchio ignores them: they are *not* part of the rigid-body
:attr:`RobotModel.nonlinear`. A controller sees them as an unmodelled, dissipative
joint torque (at most 0.3..1.3 Nm Coulomb + 0.06..0.22 Nm s/rad viscous per joint);
it may add :data:`JOINT_FRICTION`-based feed-forward if it wants, but need not.

Pure: pinocchio + numpy (no rclpy, no mujoco).
"""
from dataclasses import dataclass
import importlib.metadata
import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from lfd_ros.core import quaternion as Q
from lfd_ros.core.limits import TORQUE_LIMITS  # noqa: F401 - re-exported

__all__ = [
    'JOINT_NAMES', 'TORQUE_LIMITS', 'Q_LIMITS',
    'Q_LOWER', 'Q_UPPER', 'JOINT_DAMPING', 'JOINT_FRICTION', 'SENSOR', 'TOOLS', 'Q_NEUTRAL',
    'FLANGE_OFFSET', 'panda_description_dir', 'build_urdf',
    'tool_inertia', 'RobotModel', 'ToolSpec', 'Shape',
]

#: The 7 arm joints, in the order of every q, dq, tau vector of lfd_ros.
JOINT_NAMES = tuple(f'panda_joint{i}' for i in range(1, 8))
#: Joint position limits [rad] (Panda URDF / datasheet).
Q_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
#: (lower, upper), each shape (7,) [rad].
Q_LIMITS = (Q_LOWER, Q_UPPER)
#: Viscous joint damping [Nm s/rad]: F_v of Gaz et al., "Dynamic identification of the
#: Franka Emika Panda robot with retrieval of feasible parameters using penalty-based
#: optimization", IEEE RA-L 4(4), 2019 (supplementary material). Simulation only.
JOINT_DAMPING = np.array([0.0628, 0.2088, 0.0361, 0.2174, 0.1021, 0.0016, 0.0632])
#: Coulomb joint friction [Nm]: F_c of Gaz et al. 2019 (same source), used as MuJoCo
#: ``frictionloss`` (stiction included). Simulation only.
JOINT_FRICTION = np.array([0.5462, 0.8722, 0.6407, 1.2794, 0.8390, 0.3030, 0.5649])
#: flange (panda_link8) origin in panda_link7, along z [m].
FLANGE_OFFSET = 0.107


@dataclass(frozen=True)
class Shape:
    """One rigid primitive of a payload, in the ``tool`` (or ``ft_sensor``) frame.

    ``kind`` is ``cylinder`` (size = radius, length; axis = local z), ``sphere``
    (size = radius,) or ``box`` (size = full x, y, z lengths). ``mass`` [kg] is
    spread uniformly (0 = geometry only); ``xyz`` [m] and ``rpy`` [rad] place it.
    """

    name: str
    kind: str
    size: tuple
    xyz: tuple = (0.0, 0.0, 0.0)
    rpy: tuple = (0.0, 0.0, 0.0)
    mass: float = 0.0
    rgba: tuple = (0.8, 0.8, 0.8, 1.0)


@dataclass(frozen=True)
class ToolSpec:
    """A tool fixed to the F/T sensor: its shapes and its TCP in the ``tool`` frame."""

    name: str
    shapes: tuple
    tcp_xyz: tuple
    tcp_rpy: tuple = (0.0, 0.0, 0.0)
    description: str = ''


#: The Bota SensONE-like sensor body between flange and tool: about its size and mass
#: (a SensONE weighs about 0.1 kg and is a ~60 mm disc about 25 mm high).
SENSOR = ToolSpec(
    name='ft_sensor',
    shapes=(Shape('ft_sensor_body', 'cylinder', (0.030, 0.025), (0, 0, 0.0125),
                  mass=0.100, rgba=(0.15, 0.15, 0.17, 1.0)),),
    tcp_xyz=(0.0, 0.0, 0.025),
    description='Bota SensONE-like 6-axis F/T sensor, 0.1 kg, tool-side face at z=0.025 m',
)

_SPOUT_DIR = (math.cos(math.pi / 4), 0.0, -math.sin(math.pi / 4))

#: Tools by name. Masses are realistic guesses for the thesis' tools.
TOOLS = {
    'none': ToolSpec(
        name='none',
        shapes=(Shape('adapter', 'cylinder', (0.030, 0.005), (0, 0, 0.0025), mass=0.010,
                      rgba=(0.6, 0.6, 0.62, 1.0)),),
        tcp_xyz=(0.0, 0.0, 0.005),
        tcp_rpy=(math.pi, 0.0, 0.0),
        description='adapter plate only; TCP on its face, 0.030 m beyond the flange',
    ),
    'pen': ToolSpec(
        name='pen',
        shapes=(
            Shape('pen_holder_base', 'cylinder', (0.025, 0.010), (0, 0, 0.005), mass=0.015,
                  rgba=(0.95, 0.55, 0.1, 1.0)),
            Shape('pen_holder_arm', 'box', (0.080, 0.024, 0.024), (0.040, 0, 0.022),
                  mass=0.025, rgba=(0.95, 0.55, 0.1, 1.0)),
            Shape('pen_body', 'cylinder', (0.009, 0.120), (0.080, 0, 0.022),
                  (0.0, math.pi / 2, 0.0), mass=0.015, rgba=(0.1, 0.2, 0.8, 1.0)),
            Shape('pen_tip', 'sphere', (0.004,), (0.141, 0, 0.022),
                  rgba=(0.05, 0.05, 0.05, 1.0)),
        ),
        tcp_xyz=(0.145, 0.0, 0.022),
        tcp_rpy=(math.pi, 0.0, 0.0),
        description='whiteboard marker in an L-shaped 3D-printed holder, perpendicular to '
                    'the flange axis along flange +x; TCP = pen tip',
    ),
    'watering_can': ToolSpec(
        name='watering_can',
        shapes=(
            Shape('can_bracket', 'cylinder', (0.030, 0.020), (0, 0, 0.010), mass=0.050,
                  rgba=(0.3, 0.3, 0.3, 1.0)),
            Shape('can_body', 'cylinder', (0.065, 0.150), (0, 0, 0.095), mass=0.200,
                  rgba=(0.1, 0.55, 0.25, 1.0)),
            # 0.7 l of water in the bottom (far from the flange) 0.10 m of the can.
            Shape('can_water', 'cylinder', (0.060, 0.100), (0, 0, 0.120), mass=0.700,
                  rgba=(0.2, 0.4, 0.9, 0.0)),
            Shape('can_spout', 'cylinder', (0.008, 0.180),
                  (0.065 + 0.09 * _SPOUT_DIR[0], 0.0, 0.150 + 0.09 * _SPOUT_DIR[2]),
                  (0.0, 3 * math.pi / 4, 0.0), mass=0.030, rgba=(0.1, 0.55, 0.25, 1.0)),
        ),
        tcp_xyz=(0.0, 0.0, 0.095),
        tcp_rpy=(math.pi, 0.0, 0.0),
        description='watering can (0.98 kg with 0.7 l water) hanging along flange z, spout '
                    'towards flange +x; TCP = centre of the can body, 0.120 m beyond flange',
    ),
}

#: Where the spout of the watering can ends, in the ``tool`` frame [m].
WATERING_CAN_SPOUT_TIP = np.array([0.065 + 0.18 * _SPOUT_DIR[0], 0.0,
                                   0.150 + 0.18 * _SPOUT_DIR[2]])

#: The arm's neutral configuration (7,) [rad]: the ``empty`` scene's home in the task
#: registry (:mod:`lfd_ros.tasks`, which holds every scene's home; its ``HOME_Q`` maps the
#: names), and the reference of :meth:`RobotModel.inverse_kinematics` without ``q_init``.
Q_NEUTRAL = np.array([0.0, -0.3294, 0.0, -2.2954, 0.0, 1.966, 0.0])


def panda_description_dir():
    """Directory of ``panda_description`` (urdf/, meshes/) of example-robot-data.

    Found through the installed pip distribution (cmeel prefix), else through the
    ament index of a ROS install; ``EXAMPLE_ROBOT_DATA_PANDA_DIR`` overrides both.
    """
    env = os.environ.get('EXAMPLE_ROBOT_DATA_PANDA_DIR')
    if env:
        return env
    rel = os.path.join('robots', 'panda_description')
    try:
        dist = importlib.metadata.distribution('example-robot-data')
        cand = str(dist.locate_file(os.path.join('cmeel.prefix', 'share',
                                                 'example-robot-data', rel)))
        if os.path.isdir(cand):
            return cand
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        from ament_index_python.packages import get_package_share_directory
        cand = os.path.join(get_package_share_directory('example-robot-data'), rel)
        if os.path.isdir(cand):
            return cand
    except Exception:  # noqa: BLE001 - no ament index either: clear error below
        pass
    raise FileNotFoundError('example-robot-data panda_description not found: pip install '
                            'example-robot-data or set EXAMPLE_ROBOT_DATA_PANDA_DIR')


def _rpy_matrix(rpy):
    return pin.rpy.rpyToMatrix(*map(float, rpy))


def _shape_inertia(shape):
    """pinocchio.Inertia of a uniform primitive placed in its parent frame."""
    if shape.kind == 'cylinder':
        local = pin.Inertia.FromCylinder(shape.mass, shape.size[0], shape.size[1])
    elif shape.kind == 'sphere':
        local = pin.Inertia.FromSphere(shape.mass, shape.size[0])
    elif shape.kind == 'box':
        local = pin.Inertia.FromBox(shape.mass, *shape.size)
    else:
        raise ValueError(f'unknown shape kind {shape.kind!r}')
    return pin.SE3(_rpy_matrix(shape.rpy), np.asarray(shape.xyz, float)).act(local)


def tool_inertia(spec):
    """Combined rigid-body inertia of a :class:`ToolSpec` in its own frame.

    Returns
    -------
    mass : float [kg]
    com : ndarray, shape (3,) [m]
    inertia : ndarray, shape (3, 3) [kg m^2], about the centre of mass, frame axes.
    """
    total = pin.Inertia.Zero()
    for shape in spec.shapes:
        if shape.mass > 0.0:
            total += _shape_inertia(shape)
    return float(total.mass), np.array(total.lever), np.array(total.inertia)


def _fmt(values):
    return ' '.join(repr(float(v)) for v in values)


def _sub(parent, tag, **attrs):
    el = ET.SubElement(parent, tag)
    for k, v in attrs.items():
        el.set(k, v)
    return el


def _add_payload_link(robot, name, spec):
    link = _sub(robot, 'link', name=name)
    mass, com, inertia = tool_inertia(spec)
    inertial = _sub(link, 'inertial')
    _sub(inertial, 'origin', xyz=_fmt(com), rpy='0 0 0')
    _sub(inertial, 'mass', value=repr(float(mass)))
    _sub(inertial, 'inertia', **{name: repr(float(inertia[i, j])) for name, (i, j) in (
        ('ixx', (0, 0)), ('ixy', (0, 1)), ('ixz', (0, 2)), ('iyy', (1, 1)), ('iyz', (1, 2)),
        ('izz', (2, 2)))})
    for shape in spec.shapes:
        if shape.rgba[3] == 0.0:    # invisible mass (water): no geometry
            continue
        col = _sub(link, 'collision', name=shape.name)
        _sub(col, 'origin', xyz=_fmt(shape.xyz), rpy=_fmt(shape.rpy))
        geom = _sub(col, 'geometry')
        if shape.kind == 'cylinder':
            _sub(geom, 'cylinder', radius=repr(float(shape.size[0])),
                 length=repr(float(shape.size[1])))
        elif shape.kind == 'sphere':
            _sub(geom, 'sphere', radius=repr(float(shape.size[0])))
        else:
            _sub(geom, 'box', size=_fmt(shape.size))
    return link


def _add_fixed_joint(robot, name, parent, child, xyz, rpy=(0.0, 0.0, 0.0)):
    joint = _sub(robot, 'joint', name=name, type='fixed')
    _sub(joint, 'origin', xyz=_fmt(xyz), rpy=_fmt(rpy))
    _sub(joint, 'parent', link=parent)
    _sub(joint, 'child', link=child)


_REMOVED = ('panda_link8', 'panda_joint8', 'panda_hand', 'panda_hand_joint', 'panda_hand_tcp',
            'panda_hand_tcp_joint', 'panda_leftfinger', 'panda_rightfinger',
            'panda_finger_joint1', 'panda_finger_joint2')


def build_urdf(tool='none'):
    """URDF text of the arm with F/T sensor, ``tool`` and ``tcp`` frame (one source of truth).

    Parameters
    ----------
    tool : {'none', 'pen', 'watering_can'}

    Returns
    -------
    str
        URDF with link chain panda_link0..7 -> flange -> ft_sensor -> tool -> tcp, the
        collision STL meshes of example-robot-data by absolute path (the DAE visuals are
        dropped: MuJoCo cannot read them), joint ``<dynamics>`` = :data:`JOINT_DAMPING`
        / :data:`JOINT_FRICTION`, and a ``<mujoco><compiler .../></mujoco>`` element
        (ignored by Pinocchio) so that MuJoCo keeps the fixed links as bodies and the
        inertias exactly as written.
    """
    if tool not in TOOLS:
        raise ValueError(f'unknown tool {tool!r}; known: {sorted(TOOLS)}')
    desc = panda_description_dir()
    with open(os.path.join(desc, 'urdf', 'panda.urdf'), encoding='utf-8') as f:
        robot = ET.fromstring(f.read())
    mesh_dir = os.path.join(desc, 'meshes', 'collision')
    for el in list(robot):
        if el.get('name') in _REMOVED:
            robot.remove(el)
    for link in robot.iter('link'):
        for visual in link.findall('visual'):
            link.remove(visual)
        for mesh in link.iter('mesh'):
            mesh.set('filename', os.path.join(mesh_dir, os.path.basename(mesh.get('filename'))))
    for joint in robot.iter('joint'):
        if joint.get('name') in JOINT_NAMES:
            i = JOINT_NAMES.index(joint.get('name'))
            for dyn in joint.findall('dynamics'):
                joint.remove(dyn)
            _sub(joint, 'dynamics', damping=repr(float(JOINT_DAMPING[i])),
                 friction=repr(float(JOINT_FRICTION[i])))
            for sc in joint.findall('safety_controller'):
                joint.remove(sc)
    _sub(robot, 'link', name='flange')
    _add_fixed_joint(robot, 'flange_joint', 'panda_link7', 'flange', (0, 0, FLANGE_OFFSET))
    _add_payload_link(robot, 'ft_sensor', SENSOR)
    _add_fixed_joint(robot, 'ft_sensor_joint', 'flange', 'ft_sensor', (0, 0, 0))
    _add_payload_link(robot, 'tool', TOOLS[tool])
    _add_fixed_joint(robot, 'tool_joint', 'ft_sensor', 'tool', SENSOR.tcp_xyz)
    _sub(robot, 'link', name='tcp')
    _add_fixed_joint(robot, 'tcp_joint', 'tool', 'tcp', TOOLS[tool].tcp_xyz, TOOLS[tool].tcp_rpy)
    mj = _sub(robot, 'mujoco')
    _sub(mj, 'compiler', balanceinertia='false', discardvisual='false', fusestatic='false',
         strippath='false', meshdir=mesh_dir, angle='radian')
    return ET.tostring(robot, encoding='unicode')


class RobotModel:
    """Pinocchio model of arm + sensor + tool, evaluated once per control cycle.

    >>> rm = RobotModel('pen')                                  # doctest: +SKIP
    >>> rm.update(q, dq)                                        # doctest: +SKIP
    >>> tau = rm.jacobian.T @ wrench + rm.nonlinear             # doctest: +SKIP

    After :meth:`update` the attributes hold the state's quantities (arrays are reused
    between calls: copy them if you keep them):

    - ``tcp_position`` (3,) [m] and ``tcp_quaternion`` (4,) (w, x, y, z), w >= 0,
      of ``tcp`` in ``base``; ``tcp_rotation`` (3, 3).
    - ``jacobian`` (6, 7): rows (v_x, v_y, v_z, w_x, w_y, w_z) of the TCP, LOCAL_WORLD_ALIGNED
      (TCP origin, base axes), so ``J.T @ wrench`` maps a wrench at the TCP in Psi_F.
    - ``mass_matrix`` (7, 7) [kg m^2], ``nonlinear`` (7,) = C(q, dq) dq + g(q) [Nm],
      ``gravity`` (7,) = g(q) [Nm]. Rigid body only: no joint damping / friction.
    """

    def __init__(self, tool='none'):
        self.tool = tool
        self.urdf = build_urdf(tool)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        self.tcp_frame_id = self.model.getFrameId('tcp')
        self.flange_frame_id = self.model.getFrameId('flange')
        if self.model.nq != 7 or tuple(self.model.names[1:]) != JOINT_NAMES:
            raise RuntimeError(f'unexpected joints {list(self.model.names)}')
        self.tcp_position = np.zeros(3)
        self.tcp_quaternion = np.array([1.0, 0.0, 0.0, 0.0])
        self.tcp_rotation = np.eye(3)
        self.jacobian = np.zeros((6, 7))
        self.mass_matrix = np.zeros((7, 7))
        self.nonlinear = np.zeros(7)
        self.gravity = np.zeros(7)
        self._lower = np.tril(np.ones((7, 7), dtype=bool), -1)
        # views of Pinocchio's data (valid for the lifetime of self.data)
        self._m_view, self._nle_view, self._g_view = self.data.M, self.data.nle, self.data.g
        self._tcp = self.data.oMf[self.tcp_frame_id]

    def update(self, q, dq):
        """Evaluate FK, TCP Jacobian, M, C dq + g and g at (q (7,) [rad], dq (7,) [rad/s]).

        Unchecked (the 1 kHz path): pass float arrays of shape (7,).
        """
        model, data, fid = self.model, self.data, self.tcp_frame_id
        pin.computeAllTerms(model, data, q, dq)   # M (upper triangle), nle, g, joint J
        pin.updateFramePlacement(model, data, fid)
        self.jacobian[:] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        m = self.mass_matrix
        m[:] = self._m_view                       # views into data: no conversion
        np.copyto(m, m.T, where=self._lower)      # mirror the upper triangle
        self.nonlinear[:] = self._nle_view
        self.gravity[:] = self._g_view
        self.tcp_position[:] = self._tcp.translation
        rot = self._tcp.rotation
        self.tcp_rotation[:] = rot
        self.tcp_quaternion[:] = Q.from_matrix1(rot.tolist())

    def tcp_pose(self, q):
        """TCP pose at q (7,): (position (3,) [m], quaternion (4,) wxyz, w >= 0), new arrays."""
        model, data = self.model, self.data
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
        placement = data.oMf[self.tcp_frame_id]
        xyzw = pin.Quaternion(placement.rotation).coeffs()
        quat = np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])
        return np.array(placement.translation), (quat if quat[0] >= 0.0 else -quat)

    def frame_pose(self, q, frame):
        """Pose (position (3,), rotation (3, 3)) of a URDF link/frame name at q."""
        model, data = self.model, self.data
        pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
        placement = data.oMf[model.getFrameId(frame)]
        return np.array(placement.translation), np.array(placement.rotation)

    def inverse_kinematics(self, position, quaternion, q_init=None, *, tol=1e-8,
                           max_iter=300, damping=1e-8, posture_gain=0.1, restarts=8,
                           seed=0, raise_on_failure=True):
        """Joint angles placing the TCP at a pose: damped least squares on SE(3).

        Iterates ``dq = J+ e + (I - J+ J) k (q_init - q)`` with ``e = log6(oMtcp^-1 oMdes)``
        (TCP frame), the ``Jlog6``-corrected Jacobian ``J`` (as in Pinocchio's
        inverse-kinematics example) and its damped pseudo-inverse
        ``J+ = J^T (J J^T + damping I)^-1``; the null-space term (gain ``posture_gain``)
        keeps the redundant DoF near ``q_init``. Joints are clamped to :data:`Q_LIMITS`;
        if the iteration stalls (e.g. at a limit) it restarts from ``q_init`` plus seeded
        noise, up to ``restarts`` times.

        Parameters
        ----------
        position : array-like, shape (3,) [m], in ``base``.
        quaternion : array-like, shape (4,), (w, x, y, z).
        q_init : array-like, shape (7,), optional. Start (default: the empty scene's
            home configuration).
        tol : float. Converged when ``|e| < tol`` (m and rad mixed).

        Returns
        -------
        ndarray, shape (7,). Raises RuntimeError if not converged (unless
        ``raise_on_failure`` is False, then the best iterate is returned).
        """
        model, data = self.model, self.data
        quat = np.asarray(quaternion, dtype=float)
        quat = quat / np.linalg.norm(quat)
        o_m_des = pin.SE3(pin.Quaternion(quat[0], quat[1], quat[2], quat[3]).matrix(),
                          np.asarray(position, dtype=float))
        q_ref = np.array(Q_NEUTRAL if q_init is None else q_init, dtype=float)
        fid = self.tcp_frame_id
        rng = np.random.default_rng(seed)
        eye6, eye7 = np.eye(6), np.eye(7)
        best_q, best_err = q_ref.copy(), np.inf
        for attempt in range(restarts + 1):
            q = q_ref.copy() if attempt == 0 else np.clip(
                q_ref + rng.normal(scale=0.5, size=7), Q_LOWER, Q_UPPER)
            for _ in range(max_iter):
                pin.framesForwardKinematics(model, data, q)
                i_m_d = data.oMf[fid].actInv(o_m_des)
                err = pin.log6(i_m_d).vector
                norm = float(np.linalg.norm(err))
                if norm < best_err:
                    best_q, best_err = q.copy(), norm
                if norm < tol:
                    return q
                jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
                jac = -pin.Jlog6(i_m_d.inverse()) @ jac
                j_pinv = jac.T @ np.linalg.inv(jac @ jac.T + damping * eye6)
                gain = posture_gain if norm > 1e-4 else 0.0
                dq = -j_pinv @ err + gain * (eye7 - j_pinv @ jac) @ (q_ref - q)
                q = np.clip(q + dq, Q_LOWER, Q_UPPER)
        if raise_on_failure:
            raise RuntimeError(f'inverse_kinematics did not converge: |error| = {best_err:.2e}')
        return best_q
