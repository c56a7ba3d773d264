"""The simulated Bota-like F/T sensor: from MuJoCo's force/torque sensors to Psi_F.

MuJoCo's ``force``/``torque`` sensors at ``ft_site`` (the sensor's tool-side face, on
body ``tool``) give the wrench the sensor body (parent) exerts on the tool subtree,
in the site frame, torque about the site. Like a real sensor driver with a configured
payload, :class:`FTSensor` removes the tool's own weight and reports the *contact
wrench that the tool exerts on the environment*, moved to the TCP, axes aligned with
``base`` (the thesis' Psi_F; SPEC.md's sign convention: pushing the pen into a board
that lies in +x gives F_x > 0). By default it also removes the tool's inertial
wrench (from the simulated tool acceleration — which a real driver would have to
estimate; switch it off for the realistic, gravity-only compensation).

Newton-Euler of the tool (mass m, centre of mass c, inertia I_c, proper acceleration
a_p = a_c - g of c, angular velocity/acceleration w, alpha), parent wrench
(f_p, tau_p about the site point s), all in base axes:

.. math::

    F = f_p - m a_p, \\qquad
    \\tau_{tcp} = \\tau_p + (s - c) \\times f_p - (I_c \\alpha + \\omega \\times I_c \\omega)
                 + (c - p_{tcp}) \\times F

With gravity-only compensation a_p = -g, alpha = omega = 0.
"""
import numpy as np
import mujoco

__all__ = ['contact_wrench_at_tcp', 'FTSensor', 'SENSOR_NOISE_DEFAULT']

#: Order of magnitude of a SensONE's noise (std) [N, Nm]: the default noise of the sim.
SENSOR_NOISE_DEFAULT = (0.03, 0.0015)


def contact_wrench_at_tcp(f_p, tau_p, p_site, p_com, p_tcp, mass, acc_proper,
                          inertia_world=None, omega=None, alpha=None, out=None):
    """Tool-on-environment wrench at the TCP in base axes from the parent wrench.

    Parameters
    ----------
    f_p, tau_p : ndarray, shape (3,)
        Force [N] and torque about ``p_site`` [Nm] the sensor exerts on the tool, base axes.
    p_site, p_com, p_tcp : ndarray, shape (3,)
        Sensor reference point, tool centre of mass, TCP [m], in base.
    mass : float [kg]
    acc_proper : ndarray, shape (3,)
        a_c - g [m/s^2] of the tool's centre of mass ((0, 0, 9.81) at rest).
    inertia_world : ndarray, shape (3, 3), optional
        I_c [kg m^2] in base axes; with ``omega``, ``alpha`` [rad/s, rad/s^2] adds the
        rotational inertial term (omitted when None).
    out : ndarray, shape (6,), optional

    Returns
    -------
    ndarray, shape (6,): (F_x, F_y, F_z [N], tau_x, tau_y, tau_z [Nm]).
    """
    out = np.empty(6) if out is None else out
    force = f_p - mass * np.asarray(acc_proper)
    c1, c2 = np.empty(3), np.empty(3)
    mujoco.mju_cross(c1, np.subtract(p_site, p_com), np.ascontiguousarray(f_p, dtype=float))
    mujoco.mju_cross(c2, np.subtract(p_com, p_tcp), force)
    torque = tau_p + c1 + c2
    if inertia_world is not None:
        i_omega = inertia_world @ omega
        mujoco.mju_cross(c1, np.ascontiguousarray(omega, dtype=float), i_omega)
        torque -= inertia_world @ alpha + c1
    out[:3] = force
    out[3:] = torque
    return out


class FTSensor:
    """Reads ``ft_force``/``ft_torque`` of a MuJoCo model and reports the Psi_F wrench.

    Parameters
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    noise_std : (float, float)
        Gaussian noise std of force [N] and torque [Nm] (0 = none).
    bias : array-like, shape (6,)
        Constant offset added to the reported wrench [N, Nm] (an un-tared sensor).
    inertia_compensation : bool
        Remove the tool's inertial wrench too (default) or gravity only.
    rng : numpy.random.Generator, optional (seeded by the caller for determinism).

    Call :meth:`read` after the acceleration stage of a step (``mj_step2`` or
    ``mj_forward``), before the next ``mj_step1``, so that the sensor data, the tool's
    acceleration and the kinematics belong to the same instant.
    """

    def __init__(self, model, data, *, noise_std=(0.0, 0.0), bias=None,
                 inertia_compensation=True, rng=None, filter_cutoff=0.0):
        self.model, self.data = model, data
        self.tool_id = model.body('tool').id
        self.site_id = model.site('ft_site').id
        self.tcp_site_id = model.site('tcp').id
        adr_f = model.sensor_adr[model.sensor('ft_force').id]
        adr_t = model.sensor_adr[model.sensor('ft_torque').id]
        self._slice_f = slice(adr_f, adr_f + 3)
        self._slice_t = slice(adr_t, adr_t + 3)
        self.mass = float(model.body_mass[self.tool_id])
        self.inertia_diag = np.array(model.body_inertia[self.tool_id])
        self.gravity = np.array(model.opt.gravity)
        self.noise_std = (float(noise_std[0]), float(noise_std[1]))
        self.bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float).copy()
        self.inertia_compensation = bool(inertia_compensation)
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._acc = np.zeros(6)
        self._vel = np.zeros(6)
        self.raw_force = np.zeros(3)    # parent-on-tool force, base axes [N]
        self.raw_torque = np.zeros(3)   # about the site, base axes [Nm]
        self.wrench = np.zeros(6)       # last reported wrench (noise, bias included)
        self.wrench_true = np.zeros(6)  # same without noise and bias
        self._force, self._tmp, self._c = np.zeros(3), np.zeros(3), np.zeros(3)
        self._ia, self._iw, self._local = np.zeros(3), np.zeros(3), np.zeros(3)
        # The sensor's own digital low-pass (a SensONE filters internally; its cut-off is a
        # device setting): two cascaded first-order stages at ``filter_cutoff`` [Hz]
        # (0 = off). Besides realism it turns the 250-500 Hz make/break chatter of a rigid
        # pen sliding on a rigid board into the contact force a real sensor would report.
        self.filter_cutoff = float(filter_cutoff)
        dt = float(model.opt.timestep)
        self._alpha = (dt / (dt + 1.0 / (2.0 * np.pi * self.filter_cutoff))
                       if self.filter_cutoff > 0.0 else 1.0)
        self._lp1, self._lp2 = np.zeros(6), np.zeros(6)
        self._lp_primed = False

    def reset_filter(self):
        """Restart the low-pass from the next reading (after a sim reset)."""
        self._lp_primed = False

    def read(self):
        """Update and return :attr:`wrench` (6,) [N, Nm]: tool on environment, TCP, base axes.

        The same formula as :func:`contact_wrench_at_tcp`, written with MuJoCo's 3-vector
        routines into preallocated buffers (this runs once per physics step).
        """
        m, d = self.model, self.data
        mat = d.site_xmat[self.site_id]
        f_p, tau_p, force, tmp, c = (self.raw_force, self.raw_torque, self._force, self._tmp,
                                     self._c)
        mujoco.mju_mulMatVec3(f_p, mat, d.sensordata[self._slice_f])
        mujoco.mju_mulMatVec3(tau_p, mat, d.sensordata[self._slice_t])
        p_com = d.xipos[self.tool_id]
        w = self.wrench_true
        if self.inertia_compensation:
            acc, vel = self._acc, self._vel
            mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_BODY, self.tool_id, acc, 0)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, self.tool_id, vel, 0)
            mujoco.mju_scl3(force, acc[3:], -self.mass)
        else:
            mujoco.mju_scl3(force, self.gravity, self.mass)
        mujoco.mju_addTo3(force, f_p)
        w[:3] = force
        mujoco.mju_sub3(tmp, d.site_xpos[self.site_id], p_com)
        mujoco.mju_cross(c, tmp, f_p)
        mujoco.mju_add3(tmp, tau_p, c)
        w[3:] = tmp
        mujoco.mju_sub3(tmp, p_com, d.site_xpos[self.tcp_site_id])
        mujoco.mju_cross(c, tmp, force)
        w[3:] += c
        if self.inertia_compensation:
            # I_c alpha + omega x I_c omega, with I_c = R diag(I) R^T (R = ximat)
            rot = d.ximat[self.tool_id]
            i_alpha, i_omega, local = self._ia, self._iw, self._local
            mujoco.mju_mulMatTVec3(local, rot, acc[:3])
            local *= self.inertia_diag
            mujoco.mju_mulMatVec3(i_alpha, rot, local)
            mujoco.mju_mulMatTVec3(local, rot, vel[:3])
            local *= self.inertia_diag
            mujoco.mju_mulMatVec3(i_omega, rot, local)
            mujoco.mju_cross(c, vel[:3], i_omega)
            w[3:] -= i_alpha
            w[3:] -= c
        out = self.wrench
        if self._alpha < 1.0:
            lp1, lp2 = self._lp1, self._lp2
            if not self._lp_primed:
                lp1[:] = w
                lp2[:] = w
                self._lp_primed = True
            lp1 += self._alpha * (w - lp1)
            lp2 += self._alpha * (lp1 - lp2)
            out[:] = lp2
        else:
            out[:] = w
        out += self.bias
        sf, st = self.noise_std
        if sf > 0.0 or st > 0.0:
            noise = self.rng.standard_normal(6)
            out[:3] += sf * noise[:3]
            out[3:] += st * noise[3:]
        return out
