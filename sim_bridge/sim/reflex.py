"""The arm's collision reflex, as libfranka's: estimated external loads, thresholds, a latch.

Pure numpy (no MuJoCo): :class:`~sim_bridge.sim.simulation.Simulation` hands in the model
terms of each step.

Estimate (what the Franka does: measured motion against its dynamic model, never the
contact forces themselves). Over one step of width ``h`` the joint velocity changes by
``dq+ - dq``; the integrator (MuJoCo's implicit-in-damping Euler / implicitfast) solves
``(M + h D)(dq+ - dq)/h = tau_known + tau_ext - b``, with ``M`` the joint-space inertia,
``D`` the joint damping, ``b`` the bias forces (gravity, Coriolis) and ``tau_known`` the
torques the arm knows of (its motors, its joint damping, the gravity compensation). So

    tau_ext_hat = (M + h D)(dq+ - dq)/h + b - tau_known

which is the external joint torque (contacts, a person's push) plus what the model does
not know (the joints' Coulomb friction, up to 1.3 Nm here: robot_model.JOINT_FRICTION),
low-passed by a first-order filter (``cutoff`` [Hz], like the finite bandwidth of the
Franka's observer). The external TCP wrench is ``F_hat = (J J^T)^-1 J tau_ext_hat``
(``J^+T tau_ext``, ``J`` the 6x7 TCP Jacobian, rows linear then angular, base axes): the
wrench [N, Nm] the environment exerts on the arm at the TCP point.

Reflex (:class:`CollisionReflex`): the first step whose ``|tau_ext_hat_i|`` exceeds
``torque_thresholds[i]`` or ``|F_hat_j|`` exceeds ``force_thresholds[j]`` latches it
(the simulation then brakes and holds the arm); :meth:`CollisionReflex.recover` clears it
only while every load is below its threshold. Defaults: libfranka's examples
(``examples_common.cpp``, ``setDefaultBehavior``: ``setCollisionBehavior`` with joint
torques 20, 20, 18, 18, 16, 14, 12 Nm and TCP wrench 20, 20, 20 N, 25, 25, 25 Nm, the
same for the lower and upper, acceleration and nominal thresholds).
"""
import math

import numpy as np

__all__ = ['ExternalLoadEstimator', 'CollisionReflex', 'TORQUE_THRESHOLDS',
           'FORCE_THRESHOLDS']

#: libfranka setDefaultBehavior: collision thresholds on the external joint torques [Nm]
TORQUE_THRESHOLDS = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
#: ... and on the external TCP wrench, x, y, z [N], rx, ry, rz [Nm]
FORCE_THRESHOLDS = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)


class ExternalLoadEstimator:
    """External joint torques and TCP wrench from the model and the measured motion.

    Parameters
    ----------
    dt : float
        Step [s].
    cutoff : float
        First-order low-pass of the estimate [Hz]; 0 = none.
    """

    def __init__(self, dt, cutoff=100.0):
        self.dt = float(dt)
        self.gain = 1.0 if cutoff <= 0.0 else 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
        self.tau_ext = np.zeros(7)      # filtered estimate [Nm]
        self.wrench = np.zeros(6)       # filtered TCP wrench [N, Nm]

    def reset(self):
        self.tau_ext[:] = 0.0
        self.wrench[:] = 0.0

    @staticmethod
    def raw(m_eff, bias, tau_known, dq, dq_next, dt):
        """Unfiltered ``tau_ext_hat`` (7,) [Nm] of one step (module docstring); ``m_eff``
        = ``M + h D`` (7, 7)."""
        return m_eff @ ((np.asarray(dq_next) - np.asarray(dq)) / dt) + bias - tau_known

    @staticmethod
    def tcp_wrench(jac, tau_ext, damping=1e-9):
        """``(J J^T)^-1 J tau_ext`` (6,) [N, Nm] for the TCP Jacobian ``jac`` (6, 7)."""
        jjt = jac @ jac.T
        jjt[np.diag_indices(6)] += damping
        return np.linalg.solve(jjt, jac @ tau_ext)

    def update(self, m_eff, bias, tau_known, dq, dq_next, jac):
        """Filter in the estimate of one step; returns ``(tau_ext (7,), wrench (6,))``."""
        raw = self.raw(m_eff, bias, tau_known, dq, dq_next, self.dt)
        self.tau_ext += self.gain * (raw - self.tau_ext)
        self.wrench[:] = self.tcp_wrench(jac, self.tau_ext)
        return self.tau_ext, self.wrench


class CollisionReflex:
    """Thresholds and the latched reflex state (see the module docstring).

    Attributes
    ----------
    active : bool
        The reflex holds the arm.
    event : dict or None
        The trigger of the active (or last) reflex: ``trigger`` ('joint_torque' |
        'tcp_wrench'), ``index``, ``value``, ``threshold``, ``stamp`` [s], ``message``.
    count : int
        Reflexes so far.
    """

    AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')

    def __init__(self, torque_thresholds=TORQUE_THRESHOLDS, force_thresholds=FORCE_THRESHOLDS):
        self.torque_thresholds = np.array(torque_thresholds, dtype=float)
        self.force_thresholds = np.array(force_thresholds, dtype=float)
        if self.torque_thresholds.shape != (7,) or self.force_thresholds.shape != (6,):
            raise ValueError('torque_thresholds: 7 values [Nm], force_thresholds: 6 [N, Nm]')
        if np.any(self.torque_thresholds <= 0.0) or np.any(self.force_thresholds <= 0.0):
            raise ValueError('collision thresholds must be > 0')
        self.active = False
        self.event = None
        self.count = 0

    def exceeded(self, tau_ext, wrench):
        """The largest load over its threshold (by ratio) as ``(trigger, index, value,
        threshold)``, or None when all are below."""
        rt = np.abs(tau_ext) / self.torque_thresholds
        rw = np.abs(wrench) / self.force_thresholds
        it, iw = int(np.argmax(rt)), int(np.argmax(rw))
        if rt[it] <= 1.0 and rw[iw] <= 1.0:
            return None
        if rt[it] >= rw[iw]:
            return 'joint_torque', it, float(tau_ext[it]), float(self.torque_thresholds[it])
        return 'tcp_wrench', iw, float(wrench[iw]), float(self.force_thresholds[iw])

    def describe(self, trigger, index, value, threshold):
        if trigger == 'joint_torque':
            return f'joint {index + 1} external torque {value:.1f} Nm > {threshold:g} Nm'
        unit = 'N' if index < 3 else 'Nm'
        return (f'TCP external {"force" if index < 3 else "torque"} {self.AXES[index]} '
                f'{value:.1f} {unit} > {threshold:g} {unit}')

    def check(self, tau_ext, wrench, stamp):
        """Latch the reflex if a load exceeds its threshold; returns the new event (dict)
        or None (none, or already active)."""
        if self.active:
            return None
        hit = self.exceeded(tau_ext, wrench)
        if hit is None:
            return None
        trigger, index, value, threshold = hit
        self.active = True
        self.count += 1
        self.event = dict(trigger=trigger, index=index, value=value, threshold=threshold,
                          stamp=float(stamp), message=self.describe(*hit))
        return self.event

    def recover(self, tau_ext, wrench):
        """Clear the reflex if every load is below its threshold: ``(success, message)``."""
        if not self.active:
            return True, 'no reflex active'
        hit = self.exceeded(tau_ext, wrench)
        if hit is not None:
            return False, 'external load still above the threshold: ' + self.describe(*hit)
        self.active = False
        return True, f'recovered from: {self.event["message"]}'
