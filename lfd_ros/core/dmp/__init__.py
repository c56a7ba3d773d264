"""Dynamic Movement Primitives for poses, wrenches and sigma profiles (thesis 3.4, App. B).

By concern:

* :mod:`~lfd_ros.core.dmp.basis`: kernels, phase (12), the normalised basis (10)-(11) and
  the ridge regression of the weights;
* :mod:`~lfd_ros.core.dmp.integrate`: the one integrator of the transformation systems
  (fixed-step RK4), used by the offline rollout and the online stepper alike;
* :mod:`~lfd_ros.core.dmp.pose`: :class:`PoseDMP` (fit, rollout, model-file arrays),
  :class:`DMPConfig` and the quaternion error with the corrections of 3.4.3;
* :mod:`~lfd_ros.core.dmp.stepper`: :class:`DMPStepper`, the online reproduction with
  goal changes.

Everything is importable from here (``from lfd_ros.core.dmp import PoseDMP, ...``).
"""
from lfd_ros.core.dmp.basis import kernel_centers_widths, normalized_basis, phase
from lfd_ros.core.dmp.integrate import default_max_substep
from lfd_ros.core.dmp.pose import (DMP_ARRAYS_VERSION, SETTLE_TOLERANCE, DMPConfig,
                                   DMPTrajectory, PoseDMP, goal_distance, hold_singularity,
                                   quaternion_error, quaternion_from_error)
from lfd_ros.core.dmp.stepper import DMPStepper, phase_stop_factor, tracking_error
from lfd_ros.core.synthetic import fig5_demonstration

__all__ = [
    'DMPConfig', 'DMPTrajectory', 'PoseDMP', 'DMPStepper', 'kernel_centers_widths',
    'phase', 'normalized_basis', 'quaternion_error', 'quaternion_from_error',
    'hold_singularity', 'fig5_demonstration', 'DMP_ARRAYS_VERSION', 'SETTLE_TOLERANCE',
    'goal_distance', 'default_max_substep', 'phase_stop_factor', 'tracking_error',
]
