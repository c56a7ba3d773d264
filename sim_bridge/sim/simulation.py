"""The simulated Franka without ROS: one MuJoCo step per :meth:`Simulation.step` call.

What the real arm does on its own, the simulation does here: clip joint torques at
:data:`~lfd_ros.core.robot_model.TORQUE_LIMITS`; gravity compensation in teach (guiding)
mode, with the teacher's hand wrench acting on ``panda_link7`` (above the F/T sensor,
so the sensor sees only tool-environment contact); and a *hold* (gravity compensation
plus a joint-space spring-damper at the configuration where it started) that the
node engages when commands go stale, like the arm's communication reflex.

Step order (``mj_step`` split in two, so that a published state is consistent):
``step(tau)`` applies ``tau`` to the current state (``mj_step2``: acceleration,
constraint solve, sensors, integration), reads the F/T sensor, then computes the
kinematics of the new state (``mj_step1``). Hence after ``step`` the joint state and
TCP pose belong to time ``t``, and :attr:`wrench` is the contact wrench during the
step that led there (from ``t - dt`` to ``t``), i.e. 1 ms older — as with a real sensor.
"""
import numpy as np
import mujoco

from lfd_ros.core.robot_model import JOINT_NAMES, TORQUE_LIMITS
from lfd_ros.tasks import get_scene
from sim_bridge.sim.ft_sensor import FTSensor
from sim_bridge.sim.mujoco_model import build_model

__all__ = ['Simulation', 'HOLD_STIFFNESS', 'HOLD_DAMPING']

#: Joint stiffness [Nm/rad] and damping [Nm s/rad] of the stale-command hold.
HOLD_STIFFNESS = np.array([400.0, 400.0, 400.0, 400.0, 100.0, 60.0, 30.0])
HOLD_DAMPING = np.array([40.0, 40.0, 30.0, 30.0, 8.0, 5.0, 2.0])


class Simulation:
    """MuJoCo Panda + F/T sensor + tool in a scene.

    Parameters
    ----------
    scene : str. A registered scene (``lfd_ros.tasks.scene_names()``).
    tool : str or None. Default: the scene's tool (its registry entry).
    q0 : array-like, shape (7,), optional. Initial configuration [rad]
        (default the scene's ``home_q``).
    timestep : float [s]
    damping_scale, friction_scale : float. Scale of the joint damping / Coulomb friction
        of ``robot_model`` (0 switches them off).
    ft_noise : (float, float). F/T noise std [N], [Nm].
    ft_bias : array-like, shape (6,), optional. F/T bias [N, Nm].
    ft_inertia_compensation : bool. See :class:`~sim_bridge.sim.ft_sensor.FTSensor`.
    ft_raw, ft_raw_offset : bool, array-like (6,). The raw (Bota driver) reading too, with
        this offset [N, Nm] (``FTSensor``'s ``raw``, ``raw_offset``).
    seed : int. Seed of the noise generator (runs are deterministic for a seed).
    model : mujoco.MjModel, optional. A model from ``mujoco_model.build_spec`` (e.g. with
        extra bodies for a test) used instead of building one; ``timestep`` and the
        scales are then ignored.
    """

    def __init__(self, scene='empty', tool=None, *, q0=None, timestep=0.001,
                 damping_scale=1.0, friction_scale=1.0, ft_noise=(0.0, 0.0), ft_bias=None,
                 ft_inertia_compensation=True, ft_filter_cutoff=0.0, seed=0,
                 ft_raw=False, ft_raw_offset=None, hold_stiffness=HOLD_STIFFNESS,
                 hold_damping=HOLD_DAMPING, model=None):
        self.scene = scene
        entry = get_scene(scene)
        self.tool = entry.tool if tool is None else tool
        if model is None:
            model = build_model(scene, self.tool, timestep=timestep,
                                damping_scale=damping_scale, friction_scale=friction_scale)
        self.model = model
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
        self.dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in JOINT_NAMES])
        if not (np.array_equal(self.qadr, np.arange(7)) and np.array_equal(self.dadr,
                                                                          np.arange(7))):
            raise RuntimeError('expected the 7 arm joints to be the only DoF, in order')
        self.rng = np.random.default_rng(seed)
        self.sensor = FTSensor(m, self.data, noise_std=ft_noise, bias=ft_bias,
                               inertia_compensation=ft_inertia_compensation, rng=self.rng,
                               filter_cutoff=ft_filter_cutoff, raw=ft_raw,
                               raw_offset=ft_raw_offset)
        self.hand_body_id = m.body('panda_link7').id
        # Gravity compensation acts on the robot, sensor and tool (their weights are
        # "configured" in the arm), not on anything else (a test weight, say).
        self._gravcomp_bodies = np.array([
            i for i in range(m.nbody) if m.body(i).name.startswith('panda_link')
            or m.body(i).name in ('flange', 'ft_sensor', 'tool', 'tcp')])
        m.body_gravcomp[:] = 0.0
        self.tcp_site_id = m.site('tcp').id
        self.hold_stiffness = np.asarray(hold_stiffness, dtype=float).copy()
        self.hold_damping = np.asarray(hold_damping, dtype=float).copy()
        self.q_initial = np.array(entry.home_q if q0 is None else q0, dtype=float)
        self.teach_mode = False
        self.holding = False
        self.q_hold = np.zeros(7)
        self.hand_wrench = np.zeros(6)          # at the TCP, base axes [N, Nm]
        self.tau_command = np.zeros(7)          # last command after clipping [Nm]
        self.tau_motor = np.zeros(7)            # all motor torque of the last step [Nm]
        self.n_clipped = 0                      # steps whose command hit a torque limit
        self.n_diverged = 0                     # numerical blow-ups (reset to q_initial)
        self._bad = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                     mujoco.mjtWarning.mjWARN_BADQPOS)
        self._gravcomp_on = False
        self._tau_hold = np.zeros(7)
        self._clipped = np.zeros(7)
        self._over = np.zeros(7, dtype=bool)
        # views into MjData (valid for its lifetime; each attribute access makes a wrapper)
        d = self.data
        self._qfrc_applied, self._qfrc_gravcomp = d.qfrc_applied, d.qfrc_gravcomp
        self._xfrc_hand = d.xfrc_applied[self.hand_body_id]
        self._xfrc_set = True
        self._tcp_pos = d.site_xpos[self.tcp_site_id]
        self._hand_com = d.xipos[self.hand_body_id]
        self._dt = float(m.opt.timestep)
        # the external push (push input) and the collision reflex (set_push, set_brake,
        # enable_estimator); all off by default, then step() is what it was without them
        self.push_body_id = None
        self._push_xfrc = np.zeros(6)          # at the body's centre of mass, base axes
        self.braking = False
        self.hold_body_id = None               # set_push_hold: the held body, point, gains
        self._hold_point = np.zeros(3)
        self._hold_gains = (0.0, 0.0)
        self._hold_prev = np.zeros(3)
        self._damping_nominal = m.dof_damping[:7].copy()
        self.estimator = None                  # reflex.ExternalLoadEstimator or None
        self._m_eff = np.zeros((7, 7))
        self._jac = np.zeros((6, 7))
        self._jacp, self._jacr = np.zeros((3, 7)), np.zeros((3, 7))
        self._est_dq = np.zeros(7)
        self._est_known = np.zeros(7)
        self._est_bias = np.zeros(7)
        self.reset()

    # -- state -------------------------------------------------------------------
    @property
    def time(self):
        """Simulated time [s]."""
        return self.data.time

    @property
    def q(self):
        """Joint positions (7,) [rad] (a view: copy to keep)."""
        return self.data.qpos

    @property
    def dq(self):
        """Joint velocities (7,) [rad/s] (a view)."""
        return self.data.qvel

    @property
    def wrench(self):
        """Last F/T reading (6,): tool-on-environment wrench at the TCP, base axes."""
        return self.sensor.wrench

    def tcp_position(self):
        """TCP position (3,) [m] in base (a view)."""
        return self.data.site_xpos[self.tcp_site_id]

    def tcp_quaternion(self, out=None):
        """TCP orientation (4,) (w, x, y, z) in base."""
        out = np.empty(4) if out is None else out
        mujoco.mju_mat2Quat(out, self.data.site_xmat[self.tcp_site_id])
        return out

    # -- control -----------------------------------------------------------------
    def reset(self, q=None):
        """Put the arm at rest at ``q`` (default: the initial configuration); time runs on."""
        d = self.data
        q = self.q_initial if q is None else np.asarray(q, dtype=float)
        d.qpos[:] = q
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.qfrc_applied[:] = 0.0
        d.xfrc_applied[:] = 0.0
        self.tau_command[:] = 0.0
        self.hand_wrench[:] = 0.0
        if self.holding:
            self.q_hold[:] = q
        self._set_gravcomp(self.teach_mode or self.holding)
        mujoco.mj_forward(self.model, d)
        self.sensor.reset_filter()
        self.sensor.read()

    def set_teach_mode(self, on):
        """Gravity compensation on/off; the hand wrench acts only in teach mode."""
        self.teach_mode = bool(on)
        if not on:
            self.hand_wrench[:] = 0.0

    def set_hold(self, on):
        """Engage (at the current configuration) or release the stale-command hold."""
        if on and not self.holding:
            self.q_hold[:] = self.data.qpos
        self.holding = bool(on)

    def set_hand_wrench(self, wrench):
        """Teacher's hand wrench (6,) [N, Nm], at the TCP point in base axes, acting on link7."""
        self.hand_wrench[:] = wrench

    def _set_gravcomp(self, on):
        if on != self._gravcomp_on:
            self.model.body_gravcomp[self._gravcomp_bodies] = 1.0 if on else 0.0
            self._gravcomp_on = on
            mujoco.mj_passive(self.model, self.data)   # refresh qfrc_passive for this step

    def step(self, tau=None):
        """Advance one time step applying joint torques ``tau`` (7,) [Nm].

        ``tau`` is clipped at the torque limits (counted in :attr:`n_clipped`); None
        applies zero command torque. While holding, the command is ignored.
        Returns the new simulated time [s].
        """
        m, d = self.model, self.data
        applied = self._qfrc_applied
        if self.holding or self.braking:
            tau_h = self._tau_hold
            np.subtract(self.q_hold, d.qpos, out=tau_h)
            tau_h *= self.hold_stiffness
            tau_h -= self.hold_damping * d.qvel
            np.clip(tau_h, -TORQUE_LIMITS, TORQUE_LIMITS, out=tau_h)
            applied[:] = tau_h
        else:
            cmd = self.tau_command
            if tau is None:
                cmd[:] = 0.0
            else:
                cmd[:] = tau
                np.abs(cmd, out=self._clipped)
                if np.greater(self._clipped, TORQUE_LIMITS, out=self._over).any():
                    np.clip(cmd, -TORQUE_LIMITS, TORQUE_LIMITS, out=cmd)
                    self.n_clipped += 1
            applied[:] = cmd
        self._set_gravcomp(self.teach_mode or self.holding or self.braking)
        xfrc = self._xfrc_hand
        if self.teach_mode and self.hand_wrench.any():
            # A wrench given at the TCP point, acting on link7: move its moment to
            # link7's centre of mass (where xfrc_applied acts).
            f = self.hand_wrench[:3]
            lever = self._tcp_pos - self._hand_com
            xfrc[:3] = f
            xfrc[3:] = self.hand_wrench[3:] + np.cross(lever, f)
            self._xfrc_set = True
        elif self._xfrc_set:
            xfrc[:] = 0.0
            self._xfrc_set = False
        t_next = d.time + self._dt
        if self.hold_body_id is not None:
            self._update_push_hold()
        push = self.push_body_id
        if push is not None:
            d.xfrc_applied[push] += self._push_xfrc
        if self.estimator is not None:
            self._estimate_before()
        mujoco.mj_step2(m, d)
        if push is not None:
            d.xfrc_applied[push] -= self._push_xfrc
        if d.time != t_next and self._diverged(t_next):
            return d.time
        if self.estimator is not None:
            self.estimator.update(self._m_eff, self._est_bias, self._est_known,
                                  self._est_dq, d.qvel, self._jac)
        self.sensor.read()
        np.add(applied, self._qfrc_gravcomp, out=self.tau_motor)
        mujoco.mj_step1(m, d)
        if d.time != t_next:
            self._diverged(t_next)
        return d.time

    # -- external push and collision reflex ------------------------------------------
    def set_push(self, body, wrench):
        """External push (outside teach mode too): ``wrench`` (6,) [N, Nm] in base axes at
        the origin of MuJoCo body ``body`` (a name), held until the next call; a zero
        wrench ends it. Raises ValueError naming an unknown body."""
        try:
            bid = self.model.body(body).id
        except KeyError:
            raise ValueError(f'unknown body {body!r}') from None
        w = np.asarray(wrench, dtype=float)
        if not w.any():
            self.push_body_id = None
            self._push_xfrc[:] = 0.0
            return
        # xfrc_applied acts at the body's centre of mass: move the moment there
        lever = self.data.xpos[bid] - self.data.xipos[bid]
        self._push_xfrc[:3] = w[:3]
        self._push_xfrc[3:] = w[3:] + np.cross(lever, w[:3])
        self.push_body_id = bid

    def set_push_hold(self, body, point, stiffness, damping):
        """A person who holds ``body`` (a name) at ``point`` (3,) [m, base]: each step a
        push ``stiffness (point - x) - damping x'`` [N] at the body's origin ``x``
        (``stiffness`` [N/m], ``damping`` [N s/m]); ``point`` None lets go (and ends the
        push). Replaces a set_push wrench while it holds."""
        if point is None:
            self.hold_body_id = None
            self.set_push(body, np.zeros(6))
            return
        self.set_push(body, np.zeros(6))
        bid = self.model.body(body).id
        self._hold_point[:] = point
        self._hold_gains = (float(stiffness), float(damping))
        self._hold_prev[:] = self.data.xpos[bid]
        self._hold_name = body
        self.hold_body_id = bid

    def _update_push_hold(self):
        bid = self.hold_body_id
        x = self.data.xpos[bid]
        k, c = self._hold_gains
        v = (x - self._hold_prev) / self._dt
        self._hold_prev[:] = x
        f = k * (self._hold_point - x) - c * v
        lever = x - self.data.xipos[bid]
        self._push_xfrc[:3] = f
        self._push_xfrc[3:] = np.cross(lever, f)
        self.push_body_id = bid

    def set_brake(self, on, damping=None, stiffness=None):
        """The collision reflex's brake: ignore commands, compensate gravity, hold the
        joints at the configuration where it engaged with the joint spring ``stiffness``
        (7,) [Nm/rad] (default hold_stiffness; torques within the limits) and add
        ``damping`` (7,) [Nm s/rad] to the joint damping (integrated implicitly by
        MuJoCo, so stable at any value). Off restores the nominal damping and the hold's
        stiffness."""
        m = self.model
        if on and not self.braking:
            self.q_hold[:] = self.data.qpos
            m.dof_damping[:7] = self._damping_nominal + np.asarray(damping, dtype=float)
            self._hold_stiffness_saved = self.hold_stiffness
            if stiffness is not None:
                self.hold_stiffness = np.asarray(stiffness, dtype=float).copy()
        elif not on and self.braking:
            m.dof_damping[:7] = self._damping_nominal
            self.hold_stiffness = self._hold_stiffness_saved
            if self.holding:                  # the stale hold goes on from here
                self.q_hold[:] = self.data.qpos
        self.braking = bool(on)

    def enable_estimator(self, estimator):
        """Estimate the external loads every step (reflex.ExternalLoadEstimator; None:
        off)."""
        self.estimator = estimator

    def _estimate_before(self):
        """The model terms of the state the step starts from (after mj_step1 and the
        torques of this step are set): M + h D, bias, known torques, the TCP Jacobian."""
        m, d = self.model, self.data
        mujoco.mj_fullM(m, d, self._m_eff)
        self._m_eff[np.diag_indices(7)] += self._dt * m.dof_damping[:7]
        self._est_bias[:] = d.qfrc_bias
        # the motors (command or hold) and the passive forces the arm knows of: joint
        # damping and gravity compensation (MuJoCo's qfrc_passive holds both)
        np.add(d.qfrc_applied, d.qfrc_passive, out=self._est_known)
        self._est_dq[:] = d.qvel
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, self.tcp_site_id)
        self._jac[:3], self._jac[3:] = self._jacp, self._jacr

    def _diverged(self, t_next):
        """MuJoCo resets the state to qpos0 (outside joint 4's range) and the time to 0
        when it blows up (NaN / huge values); put the arm back at rest at its initial
        configuration instead, at time ``t_next`` [s], and count it. (The caller checks
        the time first: a step that did not reset it did not blow up.)"""
        warning = self.data.warning
        if not any(warning[w].number for w in self._bad):
            return False
        for w in self._bad:
            warning[w].number = 0
        self.n_diverged += 1
        self.data.time = t_next
        self.reset()
        return True
