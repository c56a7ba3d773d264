"""Metrics, figures and report of ``lfd-experiment`` (thesis section 4, Fig. 5-12, Tables 1-2).

Pure numpy + matplotlib (Agg): takes what the orchestrator logged (setpoints from the
topics, the recorded bags, the model) and writes ``metrics.json``, ``report.md`` and the
figures. The metrics.json schema is fixed by issue 6::

    {task, rms_sd: {dim: v}, variants: {name: {rms_err: {dim: v}}},
     generalisation: {goal_error_m, goal_error_rad}, timings_s: {phase: s},
     controller: {period_mean_ms, jitter_p99_ms, missed_cycles}}
"""
import json
import os

import numpy as np

from lfd_ros.core import quaternion as Q
from lfd_ros.io.bags import interp_quaternions
from lfd_ros.core.demonstration import Demonstration
from lfd_ros.core.evaluation import SIGMA_COLUMN, resample, rms, rms_sigma, tracking_errors
from lfd_ros.experiment.plotting import _figure, euler_xyz
from lfd_ros.tasks import Report, get_task, resolve

__all__ = ['reproduction_errors', 'write_robot_report', 'run_orientation', 'report_spec',
           'rms_table', 'generalisation_sentence', 'orientation_table']

#: Unit of each metric dimension (the task's Report.dims are some of these).
UNITS = {'x': 'm', 'y': 'm', 'z': 'm', 'theta_x': 'rad', 'theta_y': 'rad', 'theta_z': 'rad',
         'f_x': 'N', 'f_y': 'N', 'f_z': 'N'}


def report_spec(task):
    """The task's :class:`lfd_ros.tasks.Report` (dimensions, thesis numbers, figures);
    a task without one gets the position dimensions and no thesis numbers."""
    return get_task(task).report or Report(dims=('x', 'y', 'z'))


def reproduction_errors(rep, t_max=None):
    """Errors of one reproduction, setpoint minus recorded, on the setpoint times.

    The recorded bag (100 Hz, stamps in simulated time) is interpolated onto the
    setpoint stamps. ``t_max`` [s after the first setpoint] limits the window (default:
    the motion, tau). Returns (t from 0 (n,), {dim: error (n,)}, measured wrench (n, 6)).
    """
    t, pos, quat, wrench = (rep['setpoint_t'], rep['setpoint_position'],
                            rep['setpoint_quaternion'], rep['setpoint_wrench'])
    act = rep['actual']
    t_act = act.t + act.meta['t0_stamp']
    t_max = rep['tau'] if t_max is None else t_max
    keep = (t >= t_act[0]) & (t <= t_act[-1]) & (t - t[0] <= t_max + 1e-9)
    t, pos, quat, wrench = t[keep], pos[keep], quat[keep], wrench[keep]
    a_pos = resample(t_act, act.position, t)
    a_quat = interp_quaternions(t_act, act.quaternion, t)
    a_wr = resample(t_act, act.wrench, t)
    err = tracking_errors(pos, quat, wrench, a_pos, a_quat, a_wr)
    return t - rep['setpoint_t'][0], err, a_wr


def _controller_block(exp):
    rt = exp.reproductions.get('realtime')
    src = 'realtime'
    if rt is None or not rt.get('controller_stats'):
        rt = next(iter(exp.reproductions.values()), None)
        src = 'lockstep (no realtime run)'
    stats = (rt or {}).get('controller_stats') or {}
    return {'period_mean_ms': stats.get('period_mean_ms'),
            'jitter_p99_ms': stats.get('period_p99_jitter_ms'),
            'missed_cycles': stats.get('missed'),
            'missed_fraction': stats.get('missed_fraction'),
            'compute_p50_ms': stats.get('compute_p50_ms'),
            'compute_p99_ms': stats.get('compute_p99_ms'),
            'ticks': stats.get('ticks'), 'source': src,
            'machine_floor': getattr(exp, 'timing_floor', None),
            'granted': getattr(exp, 'realtime_grant', None)}


def write_robot_report(exp):
    """metrics.json, report.md and figures for a finished RobotExperiment."""
    task, model, out = exp.task, exp.model, exp.out
    dims = report_spec(task).dims
    sigma = model.sigma
    rms_sd = rms_sigma(sigma, dims)
    metrics = {'task': task, 'rms_sd': rms_sd, 'variants': {}, 'generalisation': {},
               'timings_s': dict(exp.progress.timings), 'controller': _controller_block(exp),
               'n_demos': model.meta.get('n_demos'), 'duration_s': model.meta.get('duration_s'),
               'learning_timings_s': model.meta.get('timings_s', {}),
               'ft_stream': getattr(exp, 'ft_mode', 'compensated'),
               'ft_calibration': getattr(exp, 'ft_calibration', None),
               'constraint_frame': constraint_summary(model)}
    curves = {}
    for name, rep in exp.reproductions.items():
        if name == 'generalised':
            continue
        t, err, a_wr = reproduction_errors(rep)
        curves[name] = (t, err)
        metrics['variants'][name] = {'rms_err': {d: rms(err[d]) for d in dims if d in err}}
    if 'generalised' in exp.reproductions:
        rep = exp.reproductions['generalised']
        act = rep['actual']
        g_pos, g_quat = exp.generalisation_goal
        metrics['generalisation'] = {
            'goal_error_m': float(np.linalg.norm(act.position[-1] - g_pos)),
            'goal_error_rad': float(Q.rotation_angle(act.quaternion[-1], g_quat)),
            'settle_time_after_tau_s': float(rep['hold'])}
    with open(os.path.join(out, 'metrics.json'), 'w', encoding='utf-8') as f:
        json.dump(metrics, f, indent=2, default=float)
    figs = _robot_figures(exp, curves)
    with open(os.path.join(out, 'report.md'), 'w', encoding='utf-8') as f:
        f.write(_robot_markdown(exp, metrics, figs))
    return metrics


# ---------------------------------------------------------------------- figures
def _demos(exp):
    from lfd_ros.core.alignment import align_all
    from lfd_ros.io.bags import read_demonstrations
    demos = read_demonstrations([os.path.join(exp.bag_root, exp.task)])
    aligned = align_all(demos, base=int(exp.model.meta.get('base', 0))) if len(demos) > 1 \
        else demos
    return demos, aligned


def _component(d, dim):
    if dim.startswith('theta_'):
        return euler_xyz(d.quaternion)[:, 'xyz'.index(dim[-1])]
    if dim.startswith('f_'):
        return d.wrench[:, 'xyz'.index(dim[-1])]
    return d.position[:, 'xyz'.index(dim)]


def _robot_figures(exp, curves):
    out, model, task = exp.out, exp.model, exp.task
    spec = report_spec(task)
    dims = spec.dims
    figs = {}
    demos, aligned = _demos(exp)
    # Fig. 6 / 11: raw, aligned, mean ± 95 % CI
    plt, fig, axes = _figure(len(dims), 3, (14, 3.0 * len(dims)))
    for r, dim in enumerate(dims):
        for d in demos:
            axes[r][0].plot(d.t, _component(d, dim), lw=1)
        for d in aligned:
            axes[r][1].plot(d.t, _component(d, dim), lw=1)
        mu = _component(model.mean, dim)
        if model.sigma is not None:
            s = model.sigma[:, SIGMA_COLUMN[dim]]
            axes[r][2].fill_between(model.mean.t, mu - 1.96 * s, mu + 1.96 * s, alpha=0.3,
                                    label='95 % CI')
        axes[r][2].plot(model.mean.t, mu, color='k', lw=1.2, label='mean')
        for c, title in enumerate(('demonstrations', 'aligned (DTW)', 'mean ± 95 % CI')):
            axes[r][c].set_title(f'{title}: {dim} [{UNITS[dim]}]', fontsize=9)
            axes[r][c].grid(alpha=0.3)
            axes[r][c].set_xlabel('t [s]')
    axes[0][2].legend(fontsize=8)
    fig.tight_layout()
    figs['demonstrations'] = _save(plt, fig, out, spec.figure('demonstrations'))
    # Fig. 7: stiffness over time
    plt, fig, axes = _figure(1, 2, (12, 3.5))
    for mode, style in (('K_var', '-'), ('K_min', '--'), ('K_max', ':')):
        rep = model.rollout(dt=0.01, mode=mode)
        axes[0][0].plot(rep.t, rep.stiffness[:, 0], style, label=f'{mode} x')
        axes[0][0].plot(rep.t, rep.stiffness[:, 2], style, label=f'{mode} z')
        axes[0][1].plot(rep.t, rep.stiffness[:, 4], style, label=f'{mode} ry')
    axes[0][0].set_title('translational stiffness [N/m]')
    axes[0][1].set_title('rotational stiffness about y [Nm/rad]')
    for ax in axes[0]:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
        ax.set_xlabel('t [s]')
    fig.tight_layout()
    figs['stiffness'] = _save(plt, fig, out, 'fig7_stiffness.png')
    # Fig. 8 / 12: sigma and |error| over time per variant
    plt, fig, axes = _figure(1, len(dims), (5 * len(dims), 3.6))
    for c, dim in enumerate(dims):
        ax = axes[0][c]
        if model.sigma is not None:
            ax.plot(model.mean.t, model.sigma[:, SIGMA_COLUMN[dim]], color='C0', lw=1.5,
                    label='σ')
        for k, (name, (t, err)) in enumerate(curves.items()):
            if dim in err:
                ax.plot(t, np.abs(err[dim]), color=f'C{k + 1}', lw=1, label=f'|error| {name}')
        ax.set_title(f'{dim} [{UNITS[dim]}]')
        ax.set_xlabel('t [s]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    figs['errors'] = _save(plt, fig, out, spec.figure('errors'))
    if spec.plane:
        figs[spec.plane] = _plane_figure(out, model, aligned, spec)
    if 'generalised' in exp.reproductions:
        figs['generalisation'] = _generalisation_figure(exp, dims)
    timelapse = _timelapse_figure(out)
    if timelapse:
        figs['timelapse'] = timelapse
    return figs


def _timelapse_figure(out):
    """Fig. 4: rows of sim frames (reproduction, generalisation), if they were rendered."""
    import glob
    rows = [(name, sorted(glob.glob(os.path.join(out, 'frames', f'{name}_*.png'))))
            for name in ('K_var', 'generalised')]
    rows = [(n, f) for n, f in rows if f]
    if not rows:
        return None
    import matplotlib.image as mpimg
    ncol = max(len(f) for _, f in rows)
    plt, fig, axes = _figure(len(rows), ncol, (3.2 * ncol, 2.6 * len(rows)))
    for r, (name, files) in enumerate(rows):
        for c in range(ncol):
            ax = axes[r][c]
            ax.axis('off')
            if c < len(files):
                ax.imshow(mpimg.imread(files[c]))
                ax.set_title(f'{name}: frame {c + 1}/{len(files)}', fontsize=8)
    fig.tight_layout()
    return _save(plt, fig, out, 'fig4_timelapse.png')


def _save(plt, fig, out, name):
    path = os.path.join(out, name)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return name


def _plane_figure(out, model, aligned, spec):
    """Fig. 11: mean and 95 % CI of the demonstrations in a plane (drawing: y-z), over the
    task's outline (the maze borders)."""
    a, b = ('xyz'.index(c) for c in spec.plane)
    plt, fig, axes = _figure(1, 1, (6.5, 5.5))
    ax = axes[0][0]
    if spec.outline is not None:
        try:
            for line in resolve(spec.outline)():
                line = np.asarray(line, dtype=float)
                ax.plot(line[:, 0], line[:, 1], color='0.4', lw=2)
        except Exception:  # noqa: BLE001 - the outline is decoration only
            pass
    for d in aligned:
        ax.plot(d.position[:, a], d.position[:, b], lw=0.8, alpha=0.6)
    m = model.mean.position
    ax.plot(m[:, a], m[:, b], color='k', lw=1.5, label='mean')
    if model.sigma is not None:
        s = model.sigma
        for k in range(0, len(m), max(1, len(m) // 150)):
            ax.add_patch(_ellipse(m[k, a], m[k, b], 2 * 1.96 * s[k, a], 2 * 1.96 * s[k, b]))
    ax.set_aspect('equal')
    ax.set_xlabel(f'{spec.plane[0]} [m]')
    ax.set_ylabel(f'{spec.plane[1]} [m]')
    ax.set_title(f'mean and 95 % CI in the {spec.plane[0]}-{spec.plane[1]} plane')
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(plt, fig, out, spec.figure('plane'))


def _ellipse(y, z, w, h):
    from matplotlib.patches import Ellipse
    return Ellipse((y, z), w, h, alpha=0.08, color='C0', lw=0)


def _generalisation_figure(exp, dims):
    """Fig. 9: the learned reference and the generalised one (and what the arm did)."""
    model, rep = exp.model, exp.reproductions['generalised']
    ref = model.rollout(dt=0.01)
    plt, fig, axes = _figure(1, len(dims), (14 * len(dims) / 3, 3.6))
    gen_t = rep['setpoint_t'] - rep['setpoint_t'][0]
    act = rep['actual']
    act_t = act.t + act.meta['t0_stamp'] - rep['setpoint_t'][0]
    g = Demonstration(t=gen_t, position=rep['setpoint_position'],
                      quaternion=rep['setpoint_quaternion'], wrench=rep['setpoint_wrench'])
    for ax, dim in zip(axes[0], dims):
        ax.plot(ref.t, _component(ref, dim), '--', label='original reference')
        ax.plot(gen_t, _component(g, dim), label='generalised reference')
        ax.plot(act_t, _component(act, dim), lw=0.8, label='arm (generalised)')
        ax.set_title(f'{dim} [{UNITS[dim]}]')
        ax.set_xlabel('t [s]')
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return _save(plt, fig, exp.out, 'fig9_generalisation.png')


# ---------------------------------------------------------------------- report
def _fmt(v, dim=None):
    if v is None:
        return '–'
    return f'{v:.3f}' if dim and dim.startswith('f_') else f'{v:.4f}'


def constraint_summary(model):
    """The identified constraint frame of ``model`` (None without one): the fraction of
    the mean demonstration in contact, the mean normal over the contact, its angle from
    base x and the largest angle of any contact sample's normal from that mean [deg]."""
    frames = model.constraint_frames()
    if frames is None or not frames.in_contact.any():
        return None
    c = frames.in_contact
    mean_n = frames.normal[c].mean(axis=0)
    mean_n /= np.linalg.norm(mean_n)
    ang = np.degrees(np.arccos(np.clip(frames.normal[c] @ mean_n, -1.0, 1.0)))
    return {'contact_fraction': float(c.mean()), 'mean_normal': [float(v) for v in mean_n],
            'normal_from_base_x_deg': float(np.degrees(np.arccos(np.clip(mean_n[0], -1, 1)))),
            'normal_spread_max_deg': float(ang.max())}


def _constraint_markdown(cf):
    if not cf:
        return []
    n = ', '.join(f'{v:+.3f}' for v in cf['mean_normal'])
    return ['', '## Constraint frame (identified from the demonstrations)', '',
            f'In contact over {100 * cf["contact_fraction"]:.0f} % of the mean demonstration '
            f'(elsewhere: no constraint). Mean surface normal ({n}), '
            f'{cf["normal_from_base_x_deg"]:.1f}° from base x; every contact sample within '
            f'{cf["normal_spread_max_deg"]:.1f}° of it (`lfd_ros.core.constraint_frame`: the '
            'force less its part along the motion, which is sliding friction).']


def rms_table(task, m):
    """The Markdown lines of ``task``'s RMS table: per dimension σ of the demonstrations
    (ours, the thesis') and each variant's RMS tracking error from the metrics ``m``, with
    the thesis' number beside each variant the thesis ran."""
    th = report_spec(task).thesis
    lines = ['| dimension | SD (ours) | SD (thesis) | ' + ' | '.join(
                 f'{v} (ours) | {v} (thesis)' if v in th['variants'] else f'{v} (ours)'
                 for v in m['variants']) + ' |',
             '|---|---|---|' + ''.join('---|---|' if v in th['variants'] else '---|'
                                       for v in m['variants'])]
    for d in report_spec(task).dims:
        row = [f'{d} [{UNITS[d]}]', _fmt(m['rms_sd'].get(d), d), _fmt(th['rms_sd'].get(d), d)]
        for v, res in m['variants'].items():
            row.append(_fmt(res['rms_err'].get(d), d))
            if v in th['variants']:   # a thesis column only beside a variant the thesis ran
                row.append(_fmt(th['variants'][v].get(d), d))
        lines.append('| ' + ' | '.join(row) + ' |')
    return lines


def generalisation_sentence(task, g):
    """The sentence on the generalised reproduction's final error (``g``: the metrics'
    ``generalisation``) against the task's targets."""
    gen = get_task(task).generalisation
    text = gen.describe()
    return (f'{text[0].upper()}{text[1:]}. Final error of the arm after τ + '
            f'{g["settle_time_after_tau_s"]:.0f} s: **{1e3 * g["goal_error_m"]:.2f} mm** '
            f'and **{g["goal_error_rad"]:.4f} rad** (target: {1e3 * gen.target_m:g} mm, '
            f'{gen.target_rad:g} rad).')


def _robot_markdown(exp, m, figs):
    task = exp.task
    lines = [f'# lfd-experiment: {task}', '',
             f'{m["n_demos"]} demonstrations by `lfd_demonstrator` in `lfd_sim` '
             f'(scene `{exp.scene}`, tool `{exp.tool}`), learned by `lfd_learner` '
             f'(duration {m["duration_s"]:.2f} s), reproduced by `lfd_playback` + '
             '`lfd_controller`; all over ROS 2 topics and services. Errors are setpoint '
             'minus recorded pose over the motion (0 ≤ t ≤ τ); orientation errors and σ are '
             'rotation-vector components about base y.', '']
    if m.get('ft_stream') == 'raw':
        lines += ['F/T path as on the real arm: `lfd_sim` published the raw, Bota-like '
                  'stream (sensor frame, tool weight and offset in it), the tool was '
                  'calibrated by `lfd-ft-calibrate` (' + (m.get('ft_calibration') or '?')
                  + '), and `lfd_robot_adapter` published the TCP pose and the compensated '
                  'wrench that the recorder, learner and controller used.', '']
    lines += ['## RMS σ and RMS tracking error', ''] + rms_table(task, m)
    lines += ['', '### What the numbers say', '']
    lines += _verdicts(exp, m)
    lines += _constraint_markdown(m.get('constraint_frame'))
    if m['generalisation']:
        lines += ['', '## Generalisation (4.2.3, Fig. 9)', '',
                  generalisation_sentence(task, m['generalisation'])]
    c = m['controller']
    if c.get('period_mean_ms') is not None:
        lines += ['', '## Controller timing', '',
                  f'Source: {c["source"]}. Command period mean {c["period_mean_ms"]:.3f} ms, '
                  f'p99 jitter {c["jitter_p99_ms"]:.3f} ms, missed cycles (> 1.5 ms) '
                  f'{c["missed_cycles"]} ({100 * (c["missed_fraction"] or 0):.2f} %), control '
                  f'compute p50 {c["compute_p50_ms"]:.3f} ms, p99 {c["compute_p99_ms"]:.3f} ms.']
        gr = c.get('granted') or {}
        if gr:
            ctl = gr.get('lfd_controller') or {}
            lines += ['', f'Real-time settings granted: lfd_sim {gr.get("lfd_sim")}; '
                      f'lfd_controller {ctl.get("policy")} priority {ctl.get("priority")}, '
                      f'CPUs {ctl.get("cpus")}, memory '
                      f'{"locked" if ctl.get("memory_locked") else "not locked"} '
                      f'({ctl.get("refused", 0)} refused); the other processes on the other '
                      'cores.']
        fl = c.get('machine_floor')
        if fl and fl.get('ticks'):
            lines += ['', f'The machine\'s own floor just before (a plain 1 kHz loop with the '
                      f'same settings, no ROS, `lfd_ros.core.timing`, 3 s): period mean '
                      f'{fl["period_mean_ms"]:.3f} ms, p99 jitter '
                      f'{fl["period_p99_jitter_ms"]:.3f} ms, missed '
                      f'{100 * fl["missed_fraction"]:.2f} %. No process on this machine can do '
                      'better.']
    lines += ['', '## Timings', '', '| phase | wall time [s] |', '|---|---|']
    lines += [f'| {k} | {v:.1f} |' for k, v in m['timings_s'].items()]
    lines += ['', '## Figures', '']
    lines += [f'![{k}]({v})' for k, v in figs.items()]
    return '\n'.join(lines) + '\n'


def _verdicts(exp, m):
    """The computed comparisons, then the task's notes (:attr:`lfd_ros.tasks.Report.notes`).

    With the three stiffness modes (``K_var``, ``K_min``, ``K_max``, the stiffness
    ablation of 4.2.2): per dimension, K_var against K_max (ratio, target <= 1.5), K_min
    against K_var (target >= 2) and K_var against sigma; otherwise, per variant and
    dimension, the error against sigma.
    """
    v, sd, out = m['variants'], m['rms_sd'], []
    spec = report_spec(exp.task)
    if {'K_var', 'K_min', 'K_max'} <= set(v):
        for d in spec.dims:
            kv, kmin, kmax = (v[k]['rms_err'][d] for k in ('K_var', 'K_min', 'K_max'))
            out.append(f'- {d}: K_var {_fmt(kv, d)} vs K_max {_fmt(kmax, d)} '
                       f'(ratio {kv / kmax:.2f}; target ≤ 1.5) and K_min {_fmt(kmin, d)} '
                       f'(K_min/K_var {kmin / kv:.1f}; target ≥ 2); K_var error '
                       f'{"below" if kv < sd.get(d, 0) else "ABOVE"} σ ({_fmt(sd.get(d), d)}).')
    else:
        for name, res in v.items():
            for d in spec.dims:
                e = res['rms_err'].get(d)
                if e is not None and d in sd:
                    out.append(f'- {name} {d}: error {_fmt(e, d)} '
                               f'{"below" if e < sd[d] else "ABOVE"} σ {_fmt(sd[d], d)}.')
    out += spec.note_lines(m)
    return out


# ---------------------------------------------------------------------- orientation
def run_orientation(out, progress, args=None):
    """Fig. 5: the pi / 2 pi demonstration with all corrections and each one off."""
    from lfd_ros.core.dmp import (DMPConfig, PoseDMP, fig5_demonstration, hold_singularity,
                                  quaternion_error)
    os.makedirs(out, exist_ok=True)
    progress.phase('fig5', 'DMP of the pi clockwise / 2 pi counter-clockwise demonstration')
    t, q = fig5_demonstration(rate=100.0, duration=20.0, seed=0)
    x = np.zeros((len(t), 3))
    qc = Q.make_continuous(q)
    variants = {'all': ({}, 1.0), 'no_continuity': ({'continuity': False}, 1.0),
                'no_singularity_hold': ({'singularity_hold': False}, 1.0),
                'no_goal_flip': ({'goal_flip': False}, -1.0)}
    theta_thres = DMPConfig().theta_thres
    results, metrics = {}, {'task': 'orientation', 'variants': {}, 'theta_thres_rad': theta_thres}
    for name, (flags, goal_sign) in variants.items():
        d = PoseDMP.fit(t, x, q, config=DMPConfig(**flags))
        traj = d.rollout(goal_quaternion=goal_sign * d.goal_quaternion_, dt=0.01)
        idx = np.clip(np.round(traj.t * 100.0).astype(int), 0, len(t) - 1)  # same 100 Hz grid
        dev = Q.rotation_angle(traj.quaternion, qc[idx])
        results[name] = traj
        metrics['variants'][name] = {'max_dev_rad': float(dev.max()),
                                     'rms_dev_rad': float(np.sqrt(np.mean(dev ** 2)))}
        if name == 'all':   # where the singularity hold (3.4.3 ii) acts, and elsewhere
            _, held = hold_singularity(quaternion_error(d.goal_quaternion_, qc), theta_thres)
            outside = dev[~held[idx]]
            metrics['variants'][name]['max_dev_outside_hold_rad'] = \
                float(outside.max()) if outside.size else None
        progress.note(f'{name}: max deviation {dev.max():.4f} rad')
    plt, fig, axes = _figure(1, 5, (20, 3.4))
    axes[0][0].plot(t, q, lw=1)
    axes[0][0].set_title('a) demonstration (w ≥ 0, as recorded)')
    for ax, (name, title) in zip(axes[0][1:], (('no_continuity', 'b) no sign continuity'),
                                               ('no_singularity_hold', 'c) no 2π hold'),
                                               ('no_goal_flip', 'd) no goal flip'),
                                               ('all', 'e) all corrections'))):
        ax.plot(results[name].t, results[name].quaternion, lw=1)
        ax.set_title(f'{title}: max dev {metrics["variants"][name]["max_dev_rad"]:.3f} rad',
                     fontsize=9)
    for ax in axes[0]:
        ax.set_xlabel('t [s]')
        ax.grid(alpha=0.3)
    axes[0][0].legend(['w', 'x', 'y', 'z'], fontsize=8)
    fig.tight_layout()
    _save(plt, fig, out, 'fig5_orientation.png')
    progress.end()
    metrics['timings_s'] = dict(progress.timings)
    with open(os.path.join(out, 'metrics.json'), 'w', encoding='utf-8') as f:
        json.dump(metrics, f, indent=2)
    with open(os.path.join(out, 'report.md'), 'w', encoding='utf-8') as f:
        f.write(_orientation_markdown(metrics))
    return metrics


def _orientation_markdown(metrics):
    """report.md of the orientation experiment, its sentences written from ``metrics``."""
    v, theta = metrics['variants'], metrics['theta_thres_rad']
    lines = ['# lfd-experiment: orientation (Fig. 5)', '',
             'The artificial demonstration of 4.1 (π clockwise about z, then 2π '
             'counter-clockwise, 20 s at 100 Hz, recorded with w ≥ 0 so its sign jumps, tiny '
             'axis noise so the 2π singularity is real), reproduced by the orientation DMP '
             'with all corrections of 3.4.3 and with each one off (for the goal flip, the '
             'reproduction goal is given with the opposite sign, as in the thesis).', '']
    lines += orientation_table(metrics)
    lines += ['', _orientation_summary(v, theta), '', '![fig5](fig5_orientation.png)']
    return '\n'.join(lines) + '\n'


def orientation_table(metrics):
    """The Markdown lines of the Fig. 5 table: each variant's max and RMS deviation."""
    return ['| variant | max deviation [rad] | RMS deviation [rad] |', '|---|---|---|'] + [
        f'| {k} | {r["max_dev_rad"]:.4f} | {r["rms_dev_rad"]:.4f} |'
        for k, r in metrics['variants'].items()]


def _orientation_summary(v, theta):
    """The sentence under the Fig. 5 table, from the measured deviations [rad] and θ_thres."""
    dev = v['all']['max_dev_rad']
    where = (f'within θ_thres = {theta:g} rad' if dev <= theta else
             f'{dev - theta:.4f} rad more than θ_thres = {theta:g} rad')
    text = (f'With every correction the largest deviation from the demonstration is '
            f'{dev:.4f} rad, {where}')
    outside = v['all'].get('max_dev_outside_hold_rad')
    if outside is not None:
        text += (f'; outside the region where the singularity hold freezes e_q '
                 f'(‖e_q‖ > 2π − θ_thres, near the turning point; there the reproduction '
                 f'cuts the turn by up to about θ_thres by design) it is {outside:.4f} rad')
    others = {k: x['max_dev_rad'] for k, x in v.items() if k != 'all'}
    if others:
        text += ('. With one correction off: ' +
                 ', '.join(f'{k} {x:.3f} rad ({x / dev:.0f}×)' if dev > 0 else f'{k} {x:.3f} rad'
                           for k, x in others.items()))
    return text + '.'
