"""The learning pipeline of the thesis' Fig. 1: align (3.2) -> infer (3.3) -> fit the DMP (3.4).

Pure: demonstrations in, an in-memory :class:`~lfd_ros.core.model.LfDModel` out; the task's
selection matrix comes in as an argument. :mod:`lfd_ros.pipeline` adds the task registry,
the bags and the model file: one code path for ``lfd-learn`` (offline) and the
``lfd_learner`` node. A single demonstration skips alignment and inference and gives
constant stiffness (section 3).
"""
import datetime
import time

import numpy as np

from lfd_ros.core.alignment import DTWWeights, align_all
from lfd_ros.core.config import ParamSpec
from lfd_ros.core.constraint_frame import ConstraintParams, identify
from lfd_ros.core.dmp import DMPConfig, PoseDMP
from lfd_ros.core.inference import infer
from lfd_ros.core.model import LfDModel
from lfd_ros.core.stiffness import STIFFNESS_MODELS, StiffnessParams, covariance_pairs

__all__ = ['learn', 'learner_defaults', 'version', 'JOB_PARAMS',
           'LEARNING_PARAMS', 'LEARNER_PARAMS']

# ------------------------------------------------------------------- the learner's schema
# The parameters of node "learner" (config/learner.yaml): one schema for the lfd_learner
# node, which declares them all, and for lfd-learn (--params), which reads the learning
# ones. The DMP, DTW and stiffness defaults are those of their dataclasses (the thesis'
# Appendix B values).
_DTW, _DMP, _K, _C = DTWWeights(), DMPConfig(), StiffnessParams(), ConstraintParams()

#: The lfd_learner node's job (lfd-learn takes bags, output and task on its command line).
JOB_PARAMS = {
    'demo_dir': ParamSpec('~/lfd_demos', 'lfd_learner: root of the demonstration '
                          'directories (lfd_recorder demo_dir); learns from '
                          '<demo_dir>/<task> (~ is expanded)'),
    'task': ParamSpec('watering', 'lfd_learner: task to learn, bags under <demo_dir>/<task>; '
                      'also selects S from the task registry, lfd_ros.tasks (empty: the bags in '
                      'demo_dir, '
                      'the task from their custom data)'),
    'model_path': ParamSpec('~/lfd_models/{task}.npz', 'lfd_learner: model file to write; '
                            '"{task}" is replaced by the task name'),
    'frame_id': ParamSpec('base', 'lfd_learner: frame of the published mean path '
                          '(lfd/mean_path; the base frame of the demonstrations)'),
}

#: How demonstrations become a model (what :func:`learn` and the bag reader use).
LEARNING_PARAMS = {
    'pose_topic': ParamSpec('/franka/ee_pose', 'PoseStamped topic read from the bags'),
    'wrench_topic': ParamSpec('/ft_sensor/wrench', 'WrenchStamped topic read from the bags'),
    'pair_tolerance': ParamSpec(0.006, 'pose/wrench pairing: max stamp difference [s] for '
                                'a wrench to pair with a pose', 0.0, 1.0),
    'sample_rate': ParamSpec(100.0, 'resampling rate of the paired samples [Hz] '
                             '(Appendix B: 100 Hz)', 1.0, 10000.0),
    'base': ParamSpec(0, 'base demonstration for the DTW alignment (index into the sorted '
                      'bag list; Appendix B: the first)', 0, 10000),
    'dtw.w_position': ParamSpec(_DTW.position, 'DTW weight W^P of the position distance (1) '
                                '[1/m]', 0.0, 1e6),
    'dtw.w_orientation': ParamSpec(_DTW.orientation, 'DTW weight W^O of the orientation '
                                   'distance (2) [1/rad]', 0.0, 1e6),
    'dtw.w_force': ParamSpec(_DTW.force, 'DTW weight W^F of the force distance (3) [1/N]',
                             0.0, 1e6),
    'dtw.w_torque': ParamSpec(_DTW.torque, 'DTW weight W^T of the torque distance (3) '
                              '[1/Nm]', 0.0, 1e6),
    'inference.window': ParamSpec(0.04, 'rolling window length T of the inference (6) [s]',
                                  0.0, 10.0),
    'dmp.n_kernels': ParamSpec(_DMP.n_kernels, 'Gaussian kernels per DMP dimension',
                               2, 100000),
    'dmp.stiffness': ParamSpec(_DMP.stiffness, 'DMP spring constant K (14); D = 2 sqrt(K)',
                               1e-6, 1e6),
    'dmp.alpha': ParamSpec(_DMP.alpha, 'canonical system decay alpha (12): '
                           's(tau) = exp(-alpha)', 1e-6, 100.0),
    'dmp.theta_thres': ParamSpec(_DMP.theta_thres, 'singularity avoidance region around '
                                 '|e_q| = 2 pi (3.4.3 ii) [rad]', 0.0, 3.14),
    'dmp.max_step': ParamSpec(_DMP.max_step, 'maximum step of the adaptive RK45 rollout [s]',
                              1e-6, 10.0),
    'dmp.regularization': ParamSpec(_DMP.regularization, 'ridge regularisation of the '
                                    'weight fit (relative)', 0.0, 1.0),
    'dmp.continuity': ParamSpec(_DMP.continuity, 'correction i of 3.4.3: sign-continuous '
                                'demonstration'),
    'dmp.singularity_hold': ParamSpec(_DMP.singularity_hold, 'correction ii of 3.4.3: hold '
                                      'e_q near 2 pi'),
    'dmp.goal_flip': ParamSpec(_DMP.goal_flip, 'correction iii of 3.4.3: goal in the '
                               'training hemisphere'),
    'constraint.identify': ParamSpec(True, 'identify the constraint frame (surface normal '
                                     'and tangent plane) from the force and motion of a '
                                     'demonstration with a wrench '
                                     '(lfd_ros.core.constraint_frame)'),
    'constraint.force_min': ParamSpec(_C.force_min, 'normal force below which a sample is '
                                      'not in contact ("no constraint") [N]', 1e-6, 1e4),
    'constraint.force_full': ParamSpec(_C.force_full, 'normal force above which a sample '
                                       'is fully in contact [N]', 1e-6, 1e4),
    'constraint.max_normal_speed': ParamSpec(_C.max_normal_speed, 'speed along the '
                                             'normal above which the motion leaves the '
                                             'surface (no constraint) [m/s]', 1e-6, 10.0),
    'constraint.window': ParamSpec(_C.window, 'window whose positions span the tangent '
                                   'plane [s]', 1e-3, 100.0),
    'constraint.min_spread': ParamSpec(_C.min_spread, 'spread of the positions in the '
                                       'window above which a direction counts as motion '
                                       'along the surface [m]', 1e-6, 1.0),
    'stiffness.model': ParamSpec('diagonal', 'diagonal: (27) per base axis (the thesis); '
                                 'full: (27) per principal axis of the 3x3 covariance of '
                                 'the position and of the rotation vector, K = V diag(k) '
                                 'V^T (36-value lfd/stiffness)', choices=STIFFNESS_MODELS),
    'stiffness.k_pos_min': ParamSpec(_K.k_pos_min, 'K^P_min of (27) [N/m]', 1e-6, 1e5),
    'stiffness.k_pos_max': ParamSpec(_K.k_pos_max, 'K^P_max of (27) [N/m]', 1e-6, 1e5),
    'stiffness.sigma_pos_max': ParamSpec(_K.sigma_pos_max, 'sigma^P_max of (27) [m]',
                                         1e-9, 10.0),
    'stiffness.sigma_pos_min': ParamSpec(_K.sigma_pos_min, 'sigma^P_min of (27) [m]',
                                         1e-9, 10.0),
    'stiffness.k_rot_min': ParamSpec(_K.k_rot_min, 'K^O_min of (27) [Nm/rad]', 1e-6, 1e4),
    'stiffness.k_rot_max': ParamSpec(_K.k_rot_max, 'K^O_max of (27) [Nm/rad]', 1e-6, 1e4),
    'stiffness.sigma_rot_max': ParamSpec(_K.sigma_rot_max, 'sigma^O_max of (27) [rad]',
                                         1e-9, 7.0),
    'stiffness.sigma_rot_min': ParamSpec(_K.sigma_rot_min, 'sigma^O_min of (27) [rad]',
                                         1e-9, 7.0),
    'stiffness.k_pos_const': ParamSpec(_K.k_pos_const, 'constant translational stiffness '
                                       '(a single demonstration, K_const) [N/m]', 1e-6, 1e5),
    'stiffness.k_rot_const': ParamSpec(_K.k_rot_const, 'constant rotational stiffness '
                                       '(a single demonstration, K_const) [Nm/rad]',
                                       1e-6, 1e4),
}

#: Every parameter of node "learner".
LEARNER_PARAMS = {**JOB_PARAMS, **LEARNING_PARAMS}


def version():
    """lfd_ros version (package metadata, else package.xml in the source tree)."""
    try:
        from importlib.metadata import version as _v
        return _v('lfd_ros')
    except Exception:  # noqa: BLE001 - not installed: source checkout
        return 'unknown'


def learner_defaults():
    """The learning parameters' defaults (:data:`LEARNING_PARAMS`), flattened names."""
    return {name: spec.default for name, spec in LEARNING_PARAMS.items()}


def learn(demos, params=None, task=None, base=None, progress=None, selection=None):
    """Learn an :class:`~lfd_ros.core.model.LfDModel` from demonstrations.

    Parameters
    ----------
    demos : list of Demonstration
        Resampled demonstrations (see :func:`lfd_ros.io.bags.read_demonstrations`).
    params : dict, optional
        Flattened learning parameters (:data:`LEARNING_PARAMS`, config/learner.yaml);
        missing keys take their defaults.
    task : str, optional
        Task name stored in the model; default: the bags' ``task`` custom data.
    base : int, optional
        Index of the base demonstration for DTW (overrides ``params['base']``).
    progress : callable(str), optional
        Receives one line per finished phase, with its time.
    selection : array-like (6,), optional
        Diagonal of the task's selection matrix S (1: force-controlled axis); default
        zeros (a pure impedance model). :func:`lfd_ros.pipeline.learn` takes it from the
        task registry.

    Returns
    -------
    LfDModel
        ``meta['timings_s']`` holds the seconds spent in alignment, inference and fitting.
    """
    if not demos:
        raise ValueError('learn: no demonstrations')
    p = learner_defaults()
    p.update(params or {})
    progress = progress or (lambda msg: None)
    base = int(p['base'] if base is None else base)
    if not 0 <= base < len(demos):
        raise ValueError(f'base demonstration {base} out of range (have {len(demos)})')
    if task is None:
        task = demos[0].meta.get('custom_data', {}).get('task', '')
    timings = {}
    full = p['stiffness.model'] == 'full'
    cov = None
    if p['stiffness.model'] not in STIFFNESS_MODELS:
        raise ValueError(f"stiffness.model {p['stiffness.model']!r}, expected one of "
                         f'{STIFFNESS_MODELS}')
    if len(demos) == 1:
        mean, sigma = demos[0], None
        progress('single demonstration: no alignment or inference, constant stiffness')
    else:
        t0 = time.perf_counter()
        weights = DTWWeights(position=float(p['dtw.w_position']),
                             orientation=float(p['dtw.w_orientation']),
                             force=float(p['dtw.w_force']), torque=float(p['dtw.w_torque']))
        aligned = align_all(demos, base=base, weights=weights)
        timings['alignment'] = time.perf_counter() - t0
        progress(f'aligned {len(demos)} demonstrations to #{base} by DTW '
                 f'in {timings["alignment"]:.3f} s')
        t0 = time.perf_counter()
        inferred = infer(aligned, window=float(p['inference.window']), covariance=full)
        mean, sigma = inferred[:2]
        if full:
            cov = covariance_pairs(inferred[2])
        timings['inference'] = time.perf_counter() - t0
        progress(f'inferred mean and sigma (window {p["inference.window"]} s) '
                 f'in {timings["inference"]:.3f} s')
    t0 = time.perf_counter()
    has_wrench = any(d.meta.get('has_wrench', True) for d in demos)
    frames = None
    if has_wrench and p['constraint.identify']:
        frames = identify(mean.t, mean.position, mean.wrench, ConstraintParams(
            p['constraint.force_min'], p['constraint.force_full'],
            p['constraint.max_normal_speed'], p['constraint.window'],
            p['constraint.min_spread']))
        if not frames.in_contact.any():
            frames = None                      # never in contact: no constraint to keep
        timings['constraint'] = time.perf_counter() - t0
        t0 = time.perf_counter()
    dmp = PoseDMP.fit(mean.t, mean.position, mean.quaternion,
                      wrench=mean.wrench if has_wrench else None, sigma=sigma,
                      config=DMPConfig.from_params(p), covariance=cov,
                      constraint=None if frames is None else frames.profile())
    timings['dmp_fit'] = time.perf_counter() - t0
    progress(f'fitted DMP ({p["dmp.n_kernels"]} kernels) in {timings["dmp_fit"]:.3f} s')
    stiff = StiffnessParams.from_params(p)
    meta = {
        'created': datetime.datetime.now(datetime.timezone.utc).isoformat(),
        'lfd_ros_version': version(),
        'sources': [d.source for d in demos],
        'source_custom_data': [d.meta.get('custom_data', {}) for d in demos],
        'n_demos': len(demos),
        'base': base,
        'learner_params': {k: v for k, v in p.items()},
        'timings_s': timings,
        'duration_s': float(mean.duration),
    }
    return LfDModel(dmp=dmp, mean=mean, sigma=sigma, stiffness_params=stiff, task=task,
                    selection=np.zeros(6) if selection is None else
                    np.asarray(selection, dtype=float), meta=meta,
                    stiffness_model=p['stiffness.model'], covariance=cov,
                    constraint=None if frames is None else frames.profile())
