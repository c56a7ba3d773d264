"""The learned task model in memory: DMP + mean demonstration + sigma + stiffness law + task.

What a rollout needs, and nothing of where it is stored: the file format (``.npz``) and
its reading and writing are :mod:`lfd_ros.io.model_file`.
"""
from dataclasses import dataclass, field

import numpy as np

from lfd_ros.core.constraint_frame import frames_from_profile
from lfd_ros.core.demonstration import SIGMA_DIMS, Demonstration
from lfd_ros.core.dmp import PoseDMP
from lfd_ros.core.stiffness import (STIFFNESS_MODELS, StiffnessParams, constant_stiffness,
                                    covariance_blocks, diagonal_matrices, stiffness_from_sigma,
                                    stiffness_full)

__all__ = ['LfDModel', 'Reproduction', 'STIFFNESS_MODES', 'CSV_COLUMNS']

#: Stiffness modes of a reproduction: variable (27), or constant (Table 1 comparison).
STIFFNESS_MODES = ('K_var', 'K_min', 'K_max', 'K_const')
#: Header of lfd-rollout's CSV (a fixed contract; sigma columns follow).
CSV_COLUMNS = ('t', 'x', 'y', 'z', 'qx', 'qy', 'qz', 'qw', 'fx', 'fy', 'fz', 'tx', 'ty', 'tz',
               'kx', 'ky', 'kz', 'krx', 'kry', 'krz')


@dataclass
class Reproduction:
    """A rolled-out reference: what playback publishes and lfd-rollout writes.

    t (n,) [s] from 0; position (n,3) [m]; quaternion (n,4) wxyz; wrench (n,6) [N, Nm];
    stiffness (n,6) [N/m x3, Nm/rad x3] (the diagonal of ``stiffness_matrix`` for a full
    model); sigma (n,12) or None; stiffness_matrix (n,6,6), base axes, only for a full
    model's K_var (else None: the diagonal is all).
    """

    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    wrench: np.ndarray
    stiffness: np.ndarray
    sigma: np.ndarray = None
    stiffness_matrix: np.ndarray = None
    constraint: np.ndarray = None

    def constraint_frames(self):
        """The rolled-out constraint frames (:class:`ConstraintFrames`), or None."""
        return None if self.constraint is None else frames_from_profile(self.constraint)

    def table(self):
        """(n, 20 [+12]) array in CSV_COLUMNS order (quaternion as qx, qy, qz, qw)."""
        q = self.quaternion
        cols = [self.t[:, None], self.position, q[:, 1:4], q[:, :1], self.wrench, self.stiffness]
        if self.sigma is not None:
            cols.append(self.sigma)
        return np.hstack(cols)

    def header(self):
        names = list(CSV_COLUMNS)
        if self.sigma is not None:
            names += ['sigma_' + d for d in SIGMA_DIMS]
        return names


@dataclass
class LfDModel:
    """A learned task; stored by :mod:`lfd_ros.io.model_file` (its docstring: the layout)."""

    dmp: PoseDMP
    mean: Demonstration
    sigma: np.ndarray = None
    stiffness_params: StiffnessParams = field(default_factory=StiffnessParams)
    task: str = ''
    selection: np.ndarray = field(default_factory=lambda: np.zeros(6))
    meta: dict = field(default_factory=dict)
    #: 'diagonal': (27) per base axis (the thesis); 'full': per principal axis of the
    #: covariance (``covariance`` holds its off-diagonal entries on the mean's time grid)
    stiffness_model: str = 'diagonal'
    covariance: np.ndarray = None
    #: the identified constraint frame on the mean's time grid (n, 4), or None
    constraint: np.ndarray = None

    def constraint_frames(self):
        """The identified constraint frames on the mean's time grid, or None."""
        return None if self.constraint is None else frames_from_profile(self.constraint)

    def __post_init__(self):
        if self.stiffness_model not in STIFFNESS_MODELS:
            raise ValueError(f'stiffness model {self.stiffness_model!r}, expected one of '
                             f'{STIFFNESS_MODELS}')
        if self.stiffness_model == 'full' and self.sigma is not None and \
                self.covariance is None:
            raise ValueError("stiffness model 'full' needs the covariance profile")
        if self.stiffness_model == 'full' and self.sigma is not None and \
                self.dmp.weights_covariance_ is None:
            raise ValueError("stiffness model 'full' needs the DMP's covariance weights "
                             "(dmp/weights_covariance)")

    @property
    def single_demo(self):
        """True when learned from one demonstration (constant stiffness, 3. of the thesis)."""
        return self.sigma is None

    def stiffness_profile(self, sigma, mode='K_var', covariance=None):
        """Stiffness (n, 6) for sigma (n, 12) per (27), or a constant mode; for a full
        model's K_var (with ``covariance`` (n, 6)) the diagonal of
        :meth:`stiffness_matrices`."""
        if self._full(sigma, mode, covariance):
            return np.diagonal(self.stiffness_matrices(sigma, mode, covariance),
                               axis1=-2, axis2=-1).copy()
        if mode not in STIFFNESS_MODES:
            raise ValueError(f'stiffness mode {mode!r}, expected one of {STIFFNESS_MODES}')
        n = 1 if sigma is None else sigma.shape[0]
        if mode == 'K_var' and (sigma is None or self.single_demo):
            mode = 'K_const'
        if mode == 'K_var':
            return stiffness_from_sigma(np.clip(sigma[:, :6], 0.0, None), self.stiffness_params)
        return np.tile(constant_stiffness(mode, self.stiffness_params), (n, 1))

    def full_stiffness(self, mode='K_var'):
        """True when ``mode`` gives full (non-diagonal) stiffness matrices."""
        return self.stiffness_model == 'full' and mode == 'K_var' and not self.single_demo

    def _full(self, sigma, mode, covariance):
        return self.full_stiffness(mode) and sigma is not None and covariance is not None

    def stiffness_matrices(self, sigma, mode='K_var', covariance=None):
        """Stiffness matrices (n, 6, 6), base axes: a full model's K_var from the
        covariance (sigma (n, 12) on the diagonal, ``covariance`` (n, 6) off it), else
        the diagonal of :meth:`stiffness_profile`."""
        if self._full(sigma, mode, covariance):
            cov = covariance_blocks(np.clip(sigma[:, :6], 0.0, None), covariance)
            return stiffness_full(cov, self.stiffness_params)
        return diagonal_matrices(self.stiffness_profile(sigma, mode))

    def rollout(self, start_position=None, start_quaternion=None, goal_position=None,
                goal_quaternion=None, tau=None, dt=0.01, mode='K_var', t_end=None, settle=None):
        """Roll the DMP out (:meth:`PoseDMP.rollout`, same arguments) into a
        :class:`Reproduction` with stiffness ``mode``."""
        traj = self.dmp.rollout(start_position=start_position,
                                start_quaternion=start_quaternion,
                                goal_position=goal_position, goal_quaternion=goal_quaternion,
                                tau=tau, dt=dt, t_end=t_end, settle=settle)
        n = traj.t.shape[0]
        wrench = traj.wrench if traj.wrench is not None else np.zeros((n, 6))
        sigma = traj.sigma
        k = self.stiffness_profile(sigma, mode, traj.covariance)
        if k.shape[0] != n:
            k = np.tile(k[:1], (n, 1))
        km = (self.stiffness_matrices(sigma, mode, traj.covariance)
              if self._full(sigma, mode, traj.covariance) else None)
        return Reproduction(t=traj.t, position=traj.position, quaternion=traj.quaternion,
                            wrench=wrench, stiffness=k, sigma=sigma, stiffness_matrix=km,
                            constraint=traj.constraint)
