"""The simulated Bota-like F/T sensor: from MuJoCo's force/torque sensors to Psi_F.

MuJoCo's ``force``/``torque`` sensors at ``ft_site`` (the sensor's tool-side face, on
body ``tool``) give the wrench the sensor body (parent) exerts on the tool subtree,
in the site frame, torque about the site. Like a real sensor driver with a configured
payload, :class:`FTSensor` removes the tool's own weight and reports the *contact
wrench that the tool exerts on the environment*, moved to the TCP, axes aligned with
``base`` (the thesis' Psi_F; the README's sign convention, "Conventions": pushing the
pen into a board that lies in +x gives F_x > 0). By default it also removes the tool's inertial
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

__all__ = ['contact_wrench_at_tcp', 'FTSensor']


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


#: Noise samples drawn at once (numpy's generator gives the same stream in blocks).
_NOISE_BLOCK = 1000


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
    raw : bool
        Also produce :attr:`raw`, what a Bota driver publishes (``lfd_sim``'s
        ``ft_output: raw``): the wrench *on the sensor* (minus MuJoCo's parent-on-tool
        reading), in the sensor frame (``ft_site`` axes = URDF frame ``tool``), torque
        about the measurement origin, the tool's weight and inertia in it, through the
        same low-pass, plus ``raw_offset`` and the noise (one measurement, two outputs:
        with ``raw`` the noise is drawn in the sensor frame and :attr:`wrench` carries
        it transformed to the TCP in base axes, with the sign of the contact wrench).
    raw_offset : array-like, shape (6,), optional
        The raw reading's offset (an un-tared sensor) [N, Nm], sensor frame.

    Call :meth:`read` after the acceleration stage of a step (``mj_step2`` or
    ``mj_forward``), before the next ``mj_step1``, so that the sensor data, the tool's
    acceleration and the kinematics belong to the same instant.
    """

    def __init__(self, model, data, *, noise_std=(0.0, 0.0), bias=None,
                 inertia_compensation=True, rng=None, filter_cutoff=0.0, raw=False,
                 raw_offset=None):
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
        # The sensor's own digital low-pass (a SensONE filters internally; its cut-off is a
        # device setting): two cascaded first-order stages at ``filter_cutoff`` [Hz]
        # (0 = off). Besides realism it turns the fast make/break chatter of a rigid pen
        # sliding on a rigid board into the contact force a real sensor would report.
        self.filter_cutoff = float(filter_cutoff)
        dt = float(model.opt.timestep)
        self._alpha = (dt / (dt + 1.0 / (2.0 * np.pi * self.filter_cutoff))
                       if self.filter_cutoff > 0.0 else 1.0)
        self._lp1, self._lp2 = [0.0] * 6, [0.0] * 6
        self._lp_primed = False
        self.raw_enabled = bool(raw)
        self.raw_offset = (np.zeros(6) if raw_offset is None
                           else np.asarray(raw_offset, dtype=float).copy())
        self.raw = np.zeros(6)          # last raw reading (see ``raw``)
        self._lpr1, self._lpr2 = [0.0] * 6, [0.0] * 6
        # views into MjData, valid for its lifetime (attribute access costs a wrapper each)
        self._sens_f = data.sensordata[self._slice_f]
        self._sens_t = data.sensordata[self._slice_t]
        self._site_xmat = data.site_xmat[self.site_id]
        self._site_pos = data.site_xpos[self.site_id]
        self._tcp_pos = data.site_xpos[self.tcp_site_id]
        self._com = data.xipos[self.tool_id]
        self._ximat = data.ximat[self.tool_id]
        self._g = tuple(self.gravity.tolist())
        sf, st = self.noise_std
        self._noise_scale = np.array([sf] * 3 + [st] * 3) if (sf > 0.0 or st > 0.0) else None
        self._noise = np.zeros((0, 6))
        self._noise_i = 0
        self.inertia_diag_t = tuple(self.inertia_diag.tolist())

    def reset_filter(self):
        """Restart the low-pass from the next reading (after a sim reset)."""
        self._lp_primed = False

    def read(self):
        """Update and return :attr:`wrench` (6,) [N, Nm]: tool on environment, TCP, base axes.

        The formula of :func:`contact_wrench_at_tcp` (test_sim_physics checks the two
        against each other), on Python floats: this runs once per physics step, and on
        3-vectors numpy's per-call overhead would dominate its cost.
        """
        sf = self._sens_f.tolist()
        st = self._sens_t.tolist()
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._site_xmat.tolist()
        fpx = r00 * sf[0] + r01 * sf[1] + r02 * sf[2]          # parent on tool, base axes
        fpy = r10 * sf[0] + r11 * sf[1] + r12 * sf[2]
        fpz = r20 * sf[0] + r21 * sf[1] + r22 * sf[2]
        tpx = r00 * st[0] + r01 * st[1] + r02 * st[2]
        tpy = r10 * st[0] + r11 * st[1] + r12 * st[2]
        tpz = r20 * st[0] + r21 * st[1] + r22 * st[2]
        cx, cy, cz = self._com.tolist()
        sx, sy, sz = self._site_pos.tolist()
        px, py, pz = self._tcp_pos.tolist()
        m = self.mass
        if self.inertia_compensation:
            acc, vel = self._acc, self._vel
            mujoco.mj_objectAcceleration(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY,
                                         self.tool_id, acc, 0)
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY,
                                     self.tool_id, vel, 0)
            aa = acc.tolist()
            fx, fy, fz = fpx - m * aa[3], fpy - m * aa[4], fpz - m * aa[5]
        else:
            gx, gy, gz = self._g
            fx, fy, fz = fpx + m * gx, fpy + m * gy, fpz + m * gz
        ax, ay, az = sx - cx, sy - cy, sz - cz                  # (s - c) x f_p
        tx = tpx + ay * fpz - az * fpy
        ty = tpy + az * fpx - ax * fpz
        tz = tpz + ax * fpy - ay * fpx
        ax, ay, az = cx - px, cy - py, cz - pz                  # + (c - p_tcp) x F
        tx += ay * fz - az * fy
        ty += az * fx - ax * fz
        tz += ax * fy - ay * fx
        if self.inertia_compensation:
            # - (I_c alpha + omega x I_c omega), I_c = R diag(I) R^T (R = ximat)
            q00, q01, q02, q10, q11, q12, q20, q21, q22 = self._ximat.tolist()
            ix, iy, iz = self.inertia_diag_t
            al = aa[0:3]
            om = vel[0:3].tolist()
            lx = (q00 * al[0] + q10 * al[1] + q20 * al[2]) * ix
            ly = (q01 * al[0] + q11 * al[1] + q21 * al[2]) * iy
            lz = (q02 * al[0] + q12 * al[1] + q22 * al[2]) * iz
            iax, iay, iaz = (q00 * lx + q01 * ly + q02 * lz, q10 * lx + q11 * ly + q12 * lz,
                             q20 * lx + q21 * ly + q22 * lz)
            lx = (q00 * om[0] + q10 * om[1] + q20 * om[2]) * ix
            ly = (q01 * om[0] + q11 * om[1] + q21 * om[2]) * iy
            lz = (q02 * om[0] + q12 * om[1] + q22 * om[2]) * iz
            iwx, iwy, iwz = (q00 * lx + q01 * ly + q02 * lz, q10 * lx + q11 * ly + q12 * lz,
                             q20 * lx + q21 * ly + q22 * lz)
            tx -= iax + om[1] * iwz - om[2] * iwy
            ty -= iay + om[2] * iwx - om[0] * iwz
            tz -= iaz + om[0] * iwy - om[1] * iwx
        w = (fx, fy, fz, tx, ty, tz)
        self.wrench_true[:] = w
        self.raw_force[:] = (fpx, fpy, fpz)
        self.raw_torque[:] = (tpx, tpy, tpz)
        r = ((-sf[0], -sf[1], -sf[2], -st[0], -st[1], -st[2]) if self.raw_enabled
             else None)
        if self._alpha < 1.0:
            a = self._alpha
            if not self._lp_primed:
                self._lp1, self._lp2 = list(w), list(w)
                if r is not None:
                    self._lpr1, self._lpr2 = list(r), list(r)
                self._lp_primed = True
            lp1, lp2 = self._lp1, self._lp2
            for i in range(6):
                lp1[i] += a * (w[i] - lp1[i])
                lp2[i] += a * (lp1[i] - lp2[i])
            w = lp2
            if r is not None:
                lp1, lp2 = self._lpr1, self._lpr2
                for i in range(6):
                    lp1[i] += a * (r[i] - lp1[i])
                    lp2[i] += a * (lp1[i] - lp2[i])
                r = lp2
        out = self.wrench
        out[:] = w
        out += self.bias
        if r is not None:
            raw = self.raw
            raw[:] = r
            raw += self.raw_offset
        if self._noise_scale is not None:
            if self._noise_i == len(self._noise):    # drawn in blocks: the same stream
                self._noise = self.rng.standard_normal((_NOISE_BLOCK, 6))
                self._noise *= self._noise_scale
                self._noise_i = 0
            noise = self._noise[self._noise_i]
            self._noise_i += 1
            if r is None:
                out += noise
            else:
                # one measurement: the noise is the sensor's, in its frame; the compensated
                # output (tool on environment: minus the wrench on the sensor) carries its
                # negative rotated to base and moved to the TCP
                self.raw += noise
                nf, nt = (-noise[:3]).tolist(), (-noise[3:]).tolist()
                bfx = r00 * nf[0] + r01 * nf[1] + r02 * nf[2]
                bfy = r10 * nf[0] + r11 * nf[1] + r12 * nf[2]
                bfz = r20 * nf[0] + r21 * nf[1] + r22 * nf[2]
                ax, ay, az = sx - px, sy - py, sz - pz              # (s - p_tcp) x F_n
                out[0] += bfx
                out[1] += bfy
                out[2] += bfz
                out[3] += r00 * nt[0] + r01 * nt[1] + r02 * nt[2] + ay * bfz - az * bfy
                out[4] += r10 * nt[0] + r11 * nt[1] + r12 * nt[2] + az * bfx - ax * bfz
                out[5] += r20 * nt[0] + r21 * nt[1] + r22 * nt[2] + ax * bfy - ay * bfx
        return out
