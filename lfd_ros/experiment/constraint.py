"""``lfd-experiment constraint``: motion and force on a geometry that is not the base axes
(the thesis' open problem, sections 5-6), over the real node processes:

1. **tilted**: drawing demonstrated on the upright board (or the drawing task's model of
   the same run reused, when its recorded fingerprint -- scene, plan, seed, count --
   matches: :mod:`lfd_ros.experiment.fingerprint`), reproduced on the board tilted
   30 deg about y and 20 deg about z (``whiteboard_tilted``), its pose given to
   ``lfd_playback`` as a vision system would (``surface.pose``), PI force feedback;
   once with S in the board's frame (``constraint_frame: surface``) and once with the
   thesis' base-axis S (``constraint_frame: base``), side by side;
2. **identification**: drawing demonstrated on the tilted board (three demonstrations
   of the short plan); the learner's identified normal against the board's;
3. **wiping**: wiping over the cylinder (``cylinder`` scene), reproduced with S following
   the identified frame along the curve (``constraint_frame: identified``): contact kept,
   normal force.

Errors are measured in the surface's axes: the normal force (setpoint minus recorded
along the surface normal), and the path error in the tangent plane, against the
demonstrations' sigma of the same quantities.
"""
import os

import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.core.evaluation import resample, rms

__all__ = ['run_constraint', 'surface_errors']

#: the wiping reproduction counts contact lost where the measured normal force is below
#: this while the setpoint asks for more than twice it [N]
CONTACT_FORCE = 0.5


def surface_errors(rep, normal_fn, t_max=None, press_min=1.0, series=None):
    """Errors of one reproduction in the surface's axes, over the samples whose setpoint
    presses (normal force > ``press_min`` [N]).

    ``normal_fn(positions (n, 3)) -> unit normals (n, 3)`` (into the surface). Returns
    dict: ``f_n`` normal-force error [N] (setpoint minus measured), ``tangent`` in-plane
    path error [m] (norm of the setpoint-minus-measured position projected on the
    tangent plane), ``contact_lost`` fraction of those samples with a measured normal
    force below :data:`CONTACT_FORCE`, ``n`` the number of samples. ``series`` (a dict)
    receives the time series (t from the first setpoint [s], normal force set and
    measured [N], in-plane error [m]) for the figures.
    """
    t, pos, wrench = rep['setpoint_t'], rep['setpoint_position'], rep['setpoint_wrench']
    act = rep['actual']
    t_act = act.t + act.meta['t0_stamp']
    t_max = rep['tau'] if t_max is None else t_max
    keep = (t >= t_act[0]) & (t <= t_act[-1]) & (t - t[0] <= t_max + 1e-9)
    t, pos, wrench = t[keep], pos[keep], wrench[keep]
    a_pos = resample(t_act, act.position, t)
    a_wr = resample(t_act, act.wrench, t)
    n = normal_fn(pos)
    f_set = np.sum(wrench[:, :3] * n, axis=1)
    press = f_set > press_min
    f_act = np.sum(a_wr[:, :3] * n, axis=1)
    d = pos - a_pos
    d_t = d - np.sum(d * n, axis=1)[:, None] * n
    if series is not None:
        series.update(t=t - rep['setpoint_t'][0], f_set=f_set, f_act=f_act,
                      tangent=np.linalg.norm(d_t, axis=1), press=press)
    out = {'n': int(press.sum())}
    if press.any():
        out.update(f_n=float(rms(f_set[press] - f_act[press])),
                   tangent=float(rms(np.linalg.norm(d_t[press], axis=1))),
                   contact_lost=float(np.mean(f_act[press] < CONTACT_FORCE)),
                   f_n_mean_set=float(f_set[press].mean()),
                   f_n_mean_measured=float(f_act[press].mean()))
    return out


def _sigma_in_surface(model, normal_fn, press_min=1.0):
    """The demonstrations' sigma in the surface's axes over the pressing part of the mean:
    the normal force's and the tangent plane's (RMS over time of the in-plane spread)."""
    sigma = model.sigma
    if sigma is None:
        return {}
    mean = model.mean
    n = normal_fn(mean.position)
    press = np.sum(mean.wrench[:, :3] * n, axis=1) > press_min
    if not press.any():
        return {}
    # per-axis sigma to the surface's axes (the axes' spreads taken as independent)
    s_pos, s_f = sigma[press, :3], sigma[press, 6:9]
    nn = n[press]
    f_n = np.sqrt(np.sum((s_f * nn) ** 2, axis=1))
    tan = np.sqrt(np.maximum(np.sum(s_pos ** 2, axis=1) - np.sum((s_pos * nn) ** 2, axis=1),
                             0.0))
    return {'f_n': float(rms(f_n)), 'tangent': float(rms(tan))}


class _Base:
    """The pieces of lfd-experiment's robot protocol this experiment reuses."""

    def __init__(self, args, out, progress):
        from lfd_ros.experiment.robot import RobotExperiment
        self.args, self.out, self.progress = args, out, progress

        class Exp(RobotExperiment):
            def __init__(inner, task):
                super().__init__(task, args)
                inner.out = os.path.join(out, task)
                inner.bag_root = os.path.join(inner.out, 'bags')
                inner.model_path = os.path.join(inner.out, 'model.npz')
                inner.progress = progress
                os.makedirs(os.path.join(inner.out, 'logs'), exist_ok=True)   # stats files
        self.Exp = Exp


def _demonstrate_and_learn(exp, g, client, scene=None, sim_extra=None):
    """lfd_sim on ``scene`` (default the task's) in teach mode, the demonstrator and the
    learner: the model of ``exp.task``; returns the sim process."""
    p = exp.progress
    sim = g.start('lfd_sim', log_name=f'lfd_sim_{exp.task}', params=dict({
        'scene': scene or exp.scene, 'mode': 'lockstep', 'teach_mode': True,
        'publish_clock': True, 'clock_rate': 200.0, 'seed': exp.args.seed},
        **(sim_extra or {})))
    rec = g.start('lfd_recorder', log_name=f'recorder_{exp.task}',
                  params={'demo_dir': exp.bag_root, 'task': exp.task, 'record_raw': False})
    client.wait_for_sim(60)
    p.phase('demonstrate', f'{exp.task}: {exp.n_demos} demonstrations (scene '
                           f'{scene or exp.scene})')
    demo_dir = os.path.join(exp.bag_root, exp.task)
    from lfd_ros.experiment.fingerprint import remove_fingerprint
    remove_fingerprint(exp.bag_root)
    if os.path.isdir(demo_dir):
        import shutil
        shutil.rmtree(demo_dir)
    demo_params = {'task': exp.task, 'n_demos': exp.n_demos, 'seed': exp.args.seed,
                   'auto_start': False}
    if exp.quick:
        demo_params.update({f'{exp.task}.{k}': v for k, v in exp.spec.quick_plan.items()})
    demonstrator = g.start('lfd_demonstrator', params=demo_params,
                           log_name=f'demonstrator_{exp.task}')
    client.call('/demonstrator/run', timeout=1800 if not exp.quick else 600,
                poll=exp.demo_poll(client))
    demonstrator.stop()
    p.phase('learn', f'{exp.task}: learner/learn')
    learner = g.start('lfd_learner', log_name=f'learner_{exp.task}', params={
        'demo_dir': exp.bag_root, 'task': exp.task, 'model_path': exp.model_path})
    p.note(client.call('/learner/learn', timeout=600))
    learner.stop()
    from lfd_ros.io.model_file import LfDModel
    exp.model = LfDModel.load(exp.model_path)
    from lfd_ros.experiment.fingerprint import write_fingerprint
    write_fingerprint(exp.bag_root, exp.demo_fingerprint(), exp.model_path)
    return sim, rec


def _reusable_model(exp, other_out):
    """The model file of ``other_out`` (another task directory of the same run, e.g.
    ``OUT/drawing``) when its recorded fingerprint matches what ``exp`` would demonstrate
    (:func:`lfd_ros.experiment.fingerprint.reuse_mismatch`), else None (with a note why)."""
    from lfd_ros.experiment.fingerprint import read_fingerprint, reuse_mismatch
    recorded = read_fingerprint(os.path.join(other_out, 'bags'))
    if recorded is None:
        return None
    why = reuse_mismatch(recorded, exp.demo_fingerprint())
    model = recorded.get('model') or os.path.join(other_out, 'model.npz')
    if why is None and not os.path.isfile(model):
        why = f'model {model} missing'
    if why is not None:
        exp.progress.note(f'{exp.task}: not reusing {other_out}: {why}')
        return None
    return model


def force_figure(path, title, runs, sigma):
    """Normal force set and measured, and the in-plane path error, over time, for each
    reproduction (``runs``: label -> :func:`surface_errors` series); σ shaded."""
    from lfd_ros.experiment.plotting import _figure
    plt, fig, axes = _figure(2, 1, (10, 6.5))
    ax_f, ax_t = axes[0, 0], axes[1, 0]
    for i, (label, sr) in enumerate(runs.items()):
        col = f'C{i}'
        if i == 0:
            ax_f.plot(sr['t'], sr['f_set'], 'k--', lw=1.2, label='setpoint')
            ax_f.fill_between(sr['t'], sr['f_set'] - sigma.get('f_n', 0.0),
                              sr['f_set'] + sigma.get('f_n', 0.0), color='0.85',
                              label='± σ of the demonstrations')
        ax_f.plot(sr['t'], sr['f_act'], color=col, lw=1.0, label=label)
        ax_t.plot(sr['t'], 1e3 * np.where(sr['press'], sr['tangent'], np.nan), color=col,
                  lw=1.0, label=label)
    ax_t.axhline(1e3 * sigma.get('tangent', 0.0), color='0.5', ls=':',
                 label='σ of the demonstrations')
    ax_f.set_ylabel('normal force [N]')
    ax_t.set_ylabel('in-plane path error [mm]')
    ax_t.set_xlabel('t [s]')
    ax_f.set_title(title)
    for ax in (ax_f, ax_t):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='best')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return os.path.basename(path)


def _stop(*procs):
    for proc in procs:
        if proc is not None:
            proc.stop()


def _pose_list(p, q):
    return [*map(float, p), *map(float, Q.xyzw_from_wxyz(q))]


def _frames_side_by_side(exp, g, client, out, prefix, where, frames, start_p, start_q,
                         normal_fn):
    """One K_var_fb reproduction per ``(constraint_frame, label)`` of ``frames`` from the
    start pose; their :func:`surface_errors` go into ``out['<prefix>_S_<frame>']``.
    Returns label -> time series, for :func:`force_figure`."""
    p = exp.progress
    runs = {}
    for frame, label in frames:
        name = f'{prefix}_S_{frame}'
        p.phase('reproduce', f'{name}: {where}, S in {frame} axes')
        client.set_params('playback', {'constraint_frame': frame})
        rep = exp._reproduce(g, client, 'K_var_fb', start_p, start_q, name=name)
        runs[label] = {}
        out[name] = surface_errors(rep, normal_fn, series=runs[label])
        p.note(f'{name}: {out[name]}')
    return runs


def _tilted(base, g, client):
    """Part 1 and 2 (see the module docstring); returns their metrics."""
    from lfd_ros.core.robot_model import RobotModel
    from lfd_ros.tasks import get_scene
    p = base.progress
    exp = base.Exp('drawing')
    model = _reusable_model(exp, os.path.join(base.args.out, 'drawing'))
    if model is not None:      # the drawing task's, from the same scene, plan and seed
        p.phase('demonstrate', f'drawing: reusing the drawing task\'s model {model} '
                               '(same scene, plan, seed and count: fingerprint matches)')
        from lfd_ros.io.model_file import LfDModel
        exp.model_path = model
        exp.model = LfDModel.load(model)
        rec = g.start('lfd_recorder', log_name=f'recorder_{exp.task}',
                      params={'demo_dir': exp.bag_root, 'task': exp.task,
                              'record_raw': False})
    else:
        sim, rec = _demonstrate_and_learn(exp, g, client)
        _stop(sim)
    upright = get_scene(exp.scene).surface_geometry()           # the board, upright
    tilted = get_scene('whiteboard_tilted').surface_geometry()
    rot = tilted.rotation @ upright.rotation.T
    shift = tilted.origin - rot @ upright.origin
    normal = tilted.rotation[:, 0]
    sim = g.start('lfd_sim', log_name='lfd_sim_tilted', params={
        'scene': 'whiteboard_tilted', 'mode': 'lockstep', 'publish_clock': True,
        'clock_rate': 200.0, 'seed': exp.args.seed})
    client.wait_for_sim(60)
    dmp = exp.model.dmp
    start_p = rot @ dmp.start_position_ + shift
    start_q = Q.multiply(tilted.quaternion, Q.multiply(Q.conjugate(upright.quaternion),
                                                       dmp.start_quaternion_))
    home = get_scene('whiteboard_tilted').home_q
    exp._ik = lambda pos, quat: RobotModel(exp.tool).inverse_kinematics(pos, quat,
                                                                        q_init=home)
    playback = g.start('lfd_playback', log_name='playback_tilted', params={
        'model_path': exp.model_path, 'use_sim_time': True, 'hold_after': exp.hold_after,
        'start_from_current': True, 'min_subscribers': 2,
        'surface.demonstrated_pose': _pose_list(upright.origin, upright.quaternion),
        'surface.pose': _pose_list(tilted.origin, tilted.quaternion)})
    out = {'board_tilt_deg': list(tilted.tilt_deg)}
    sig = _sigma_in_surface(exp.model, lambda x: np.tile(upright.rotation[:, 0],
                                                         (len(x), 1)))
    out['sigma'] = sig
    runs = _frames_side_by_side(exp, g, client, out, 'tilted', 'on the tilted board',
                                (('surface', 'S in the board frame'),
                                 ('base', 'S in base axes')),
                                start_p, start_q, lambda x: np.tile(normal, (len(x), 1)))
    _stop(playback, sim, rec)
    out['figure'] = force_figure(os.path.join(base.out, 'fig_tilted_force.png'),
                                 'drawing demonstrated upright, reproduced on the tilted '
                                 'board', runs, sig)

    # part 2: demonstrations on the tilted board, the identified normal
    from lfd_ros.experiment.report import constraint_summary
    exp2 = base.Exp('drawing_tilted')
    # three demonstrations of the short plan: enough to identify a plane, and the tilted
    # board's contacts step the simulation about 3x slower than the upright one
    exp2.n_demos = min(exp2.n_demos, 3)
    exp2.quick = True
    sim, rec = _demonstrate_and_learn(exp2, g, client)
    _stop(sim, rec)
    frames = exp2.model.constraint_frames()
    c = frames.in_contact
    err = np.degrees(np.arccos(np.clip(frames.normal[c] @ normal, -1.0, 1.0)))
    out['identification'] = dict(constraint_summary(exp2.model) or {},
                                 board_normal=[float(v) for v in normal],
                                 max_error_deg=float(err.max()),
                                 p95_error_deg=float(np.percentile(err, 95)),
                                 contact_samples=int(c.sum()))
    p.note(f"identification on the tilted board: {out['identification']}")
    return out


def _wiping(base, g, client):
    """Part 3 (see the module docstring); returns its metrics."""
    from lfd_ros.tasks import get_scene
    exp = base.Exp('wiping')
    sim, rec = _demonstrate_and_learn(exp, g, client)
    client.set_params('lfd_sim', {'teach_mode': False})
    normal_fn = get_scene(exp.scene).surface_geometry().normal_at   # into the cylinder
    playback = g.start('lfd_playback', log_name='playback_wiping', params={
        'model_path': exp.model_path, 'use_sim_time': True, 'hold_after': exp.hold_after,
        'start_from_current': True, 'min_subscribers': 2, 'constraint_frame': 'identified'})
    dmp = exp.model.dmp
    out = {'sigma': _sigma_in_surface(exp.model, normal_fn)}
    runs = _frames_side_by_side(exp, g, client, out, 'wiping', 'over the cylinder',
                                (('identified', 'S along the identified frame'),
                                 ('base', 'S in base axes')),
                                dmp.start_position_, dmp.start_quaternion_, normal_fn)
    _stop(playback, sim, rec)
    out['figure'] = force_figure(os.path.join(base.out, 'fig_wiping_force.png'),
                                 'wiping over the cylinder', runs, out['sigma'])
    return out


def run_constraint(out, progress, args):
    """The experiment (module docstring): metrics.json and report.md in ``out``."""
    import json
    from lfd_ros.experiment.client import ExperimentClient, OrchestrationError
    from lfd_ros.experiment.processes import ProcessGroup, free_domain_id
    os.makedirs(out, exist_ok=True)
    base = _Base(args, out, progress)
    metrics = {'task': 'constraint'}
    try:
        with ProcessGroup(domain_id=free_domain_id(os.getpid() + 977),
                          log_dir=os.path.join(out, 'logs')) as g:
            client = ExperimentClient()
            try:
                metrics['tilted'] = _tilted(base, g, client)
                metrics['wiping'] = _wiping(base, g, client)
            finally:
                client.close()
    except OrchestrationError as exc:
        raise OrchestrationError(f'constraint: {exc} (node logs in {out}/logs)') from None
    progress.end()
    with open(os.path.join(out, 'metrics.json'), 'w', encoding='utf-8') as f:
        json.dump(metrics, f, indent=2, default=float)
    with open(os.path.join(out, 'report.md'), 'w', encoding='utf-8') as f:
        f.write(constraint_markdown(metrics))
    return metrics


def _row(name, m, sig):
    if not m.get('n'):
        return f'| {name} | – | – | – | – |'
    return (f"| {name} | {m['f_n']:.3f} ({m['f_n'] / sig['f_n']:.2f} σ) | "
            f"{1e3 * m['tangent']:.2f} ({m['tangent'] / sig['tangent']:.2f} σ) | "
            f"{100 * m['contact_lost']:.1f} % | {m['f_n_mean_set']:.2f} / "
            f"{m['f_n_mean_measured']:.2f} |")


#: The head of the constraint tables (rows: :func:`_row`).
TABLE_HEAD = ['| reproduction | normal-force error [N] | in-plane path error [mm] | contact '
              'lost | mean normal force set / measured [N] |', '|---|---|---|---|---|']


def constraint_tables(m):
    """The Markdown tables of :func:`run_constraint`'s metrics ``m``: (tilted board,
    wiping), each a list of lines, head and one row per reproduction."""
    t, w = m['tilted'], m['wiping']
    tilted = [_row('S in the board frame (ours)', t['tilted_S_surface'], t['sigma']),
              _row("S in base axes (the thesis')", t['tilted_S_base'], t['sigma'])]
    wiping = [_row('S along the identified frame (ours)', w['wiping_S_identified'], w['sigma']),
              _row("S in base axes (the thesis')", w['wiping_S_base'], w['sigma'])]
    return TABLE_HEAD + tilted, TABLE_HEAD + wiping


def constraint_markdown(m):
    """report.md of :func:`run_constraint`'s metrics."""
    t, w = m['tilted'], m['wiping']
    st, sw = t['sigma'], w['sigma']
    tilted, wiping = constraint_tables(m)
    ident = t['identification']
    lines = [
        '# lfd-experiment: constraint frames', '',
        'Errors in the surface\'s axes over the pressing part of each reproduction '
        '(setpoint minus recorded; σ: the demonstrations\' spread of the same quantity).',
        '', f"## Drawing demonstrated upright, reproduced on the board tilted "
        f"{t['board_tilt_deg'][0]:g}° about y and {t['board_tilt_deg'][1]:g}° about z", '',
        f"σ of the demonstrations: normal force {st.get('f_n', float('nan')):.3f} N, "
        f"in-plane {1e3 * st.get('tangent', float('nan')):.2f} mm.", ''] + tilted + ['',
        '## Identification on demonstrations made on the tilted board', '',
        f"Identified normal within {ident['max_error_deg']:.2f}° of the board's over "
        f"{ident['contact_samples']} contact samples (95 %: {ident['p95_error_deg']:.2f}°); "
        f"in contact over {100 * ident.get('contact_fraction', 0):.0f} % of the mean "
        'demonstration, no constraint elsewhere.', '',
        '## Wiping over the cylinder', '',
        f"σ of the demonstrations: normal force {sw.get('f_n', float('nan')):.3f} N, "
        f"in-plane {1e3 * sw.get('tangent', float('nan')):.2f} mm.", ''] + wiping + ['',
        '## Figures', ''] + [f'![{k}]({v})' for k, v in (
            ('tilted', t.get('figure')), ('wiping', w.get('figure'))) if v]
    return '\n'.join(lines) + '\n'
