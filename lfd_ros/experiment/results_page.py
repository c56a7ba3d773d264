"""The results page of ``lfd-experiment --results-md PATH`` (``docs/results.md``).

One page with every task's numbers from one run, stamped with the commit and the machine
they come from, so the numbers are never edited by hand: the tables are the reports' own
(:func:`lfd_ros.experiment.report.rms_table`, :func:`~lfd_ros.experiment.report.
orientation_table`, :func:`lfd_ros.experiment.constraint.constraint_tables`), written from
the metrics each task's experiment returned. The machine stamp names no host: CPU model,
core count, kernel and Python version.
"""
import os
import platform
import subprocess

__all__ = ['commit_stamp', 'machine_stamp', 'results_markdown', 'write_results_page']


def commit_stamp(path='.', ignore=()):
    """``git rev-parse HEAD`` of the work tree at ``path``, with ``-dirty`` when a tracked
    file other than those in ``ignore`` (paths; the page itself) differs from it;
    ``'unknown'`` outside git (or without git)."""
    def git(*args):
        return subprocess.run(['git', '-C', path, *args], capture_output=True, text=True,
                              timeout=30)
    try:
        head = git('rev-parse', 'HEAD')
        if head.returncode != 0:
            return 'unknown'
        root = git('rev-parse', '--show-toplevel').stdout.strip()
        status = git('status', '--porcelain', '--untracked-files=no').stdout
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    skip = {os.path.realpath(p) for p in ignore}
    changed = [ln[3:].split(' -> ')[-1] for ln in status.splitlines() if ln.strip()]
    dirty = [c for c in changed if os.path.realpath(os.path.join(root, c)) not in skip]
    return head.stdout.strip() + ('-dirty' if dirty else '')


def _cpu_model():
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as f:
            for line in f:
                if line.lower().startswith(('model name', 'hardware')):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or 'unknown'


def machine_stamp():
    """``{cpu, cores, kernel, python}`` of this machine (no host name)."""
    return {'cpu': _cpu_model(), 'cores': os.cpu_count(),
            'kernel': f'{platform.system()} {platform.release()}',
            'python': platform.python_version()}


def _task_section(task, m):
    """The lines of one task's section, from its metrics ``m`` (a robot task's, the
    orientation ablation's or the constraint experiment's)."""
    from lfd_ros.experiment.report import (generalisation_sentence, orientation_table,
                                           rms_table)
    if 'rms_sd' in m:                        # a robot task: write_robot_report's metrics
        lines = [f'## {task}', '', 'RMS σ of the demonstrations and RMS tracking error of '
                 'each reproduction (lockstep), beside the thesis\' numbers.', '']
        lines += rms_table(task, m)
        if m.get('generalisation'):
            lines += ['', generalisation_sentence(task, m['generalisation'])]
        return lines
    if 'tilted' in m and 'wiping' in m:       # run_constraint's metrics
        from lfd_ros.experiment.constraint import constraint_tables
        tilted, wiping = constraint_tables(m)
        ident = m['tilted'].get('identification') or {}
        lines = [f'## {task}', '', 'Errors in the surface\'s axes over the pressing part '
                 '(σ: the demonstrations\' spread of the same quantity).', '',
                 '### Drawing demonstrated upright, reproduced on the tilted board', '']
        lines += tilted + ['', '### Wiping over the cylinder', ''] + wiping
        if ident.get('contact_samples'):
            lines += ['', f"Identification on the tilted board: the normal within "
                      f"{ident['max_error_deg']:.2f}° of the board's over "
                      f"{ident['contact_samples']} contact samples (95 %: "
                      f"{ident['p95_error_deg']:.2f}°)."]
        return lines
    if 'variants' in m and all('max_dev_rad' in v for v in m['variants'].values()):
        return [f'## {task} (Fig. 5)', '', 'Deviation of the orientation DMP from the '
                'demonstration with all corrections and with each one off.', ''] + \
            orientation_table(m)
    return [f'## {task}', '', '(no table for these metrics)']


def results_markdown(summary, commit, machine, command='', out='results'):
    """The page: the stamp, then one section per task of ``summary`` ({task: metrics});
    ``out``: where the run wrote each task's report."""
    lines = ['# Results', '',
             'Written by `lfd-experiment --results-md` (`bash scripts/quickstart.sh` passes '
             'it as docs/results.md): do not edit by hand; run it again to refresh. The '
             'simulated arm runs in lockstep, so the numbers vary from run to run only by '
             'the timing of the side processes. Each task\'s full report, figures and '
             f'notes: `{out}/<task>/report.md`.', '',
             f'- commit: `{commit}`',
             f'- machine: {machine["cpu"]}, {machine["cores"]} cores, {machine["kernel"]}, '
             f'Python {machine["python"]}']
    if command:
        lines.append(f'- command: `{command}`')
    for task, m in summary.items():
        lines += [''] + _task_section(task, m)
    return '\n'.join(lines) + '\n'


def write_results_page(path, summary, command='', out='results'):
    """Write :func:`results_markdown` of ``summary`` to ``path``, stamped with the commit
    of the source tree lfd_ros runs from and this machine; returns the text."""
    src = os.path.dirname(os.path.abspath(__file__))
    text = results_markdown(summary, commit_stamp(src, ignore=(path,)), machine_stamp(),
                            command, out)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w', encoding='utf-8') as f:
        f.write(text)
    return text
