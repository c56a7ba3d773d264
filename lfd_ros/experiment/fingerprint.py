"""What a set of demonstrations came from, recorded next to the bags, so another part of
the run can reuse them instead of demonstrating the same thing again (issue 22).

A fingerprint is a JSON-able dict: the task, the scene, the plan's parameters (its
defaults with the run's overrides, hashed), the seed, the number of demonstrations and
the versions of the code that shapes a demonstration (lfd_ros, MuJoCo, NumPy). Reuse
is decided by comparing every field, never by a directory's existence alone: bags from
another seed, another plan or another demonstration count are not reused.

Pure: no rclpy, no MuJoCo import (its version is read from the installed metadata).
"""
import hashlib
import json
import os

__all__ = ['FILE_NAME', 'demo_fingerprint', 'plan_hash', 'read_fingerprint',
           'remove_fingerprint', 'reuse_mismatch', 'write_fingerprint']

#: the fingerprint's file name, in the task's bag root (``OUT/<task>/bags``)
FILE_NAME = 'fingerprint.json'

#: bump when the fingerprint's meaning changes (old files then never match)
FORMAT = 1


def _version(dist):
    from importlib import metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def code_versions():
    """{distribution: version} of what shapes a demonstration (None: not installed)."""
    return {d: _version(d) for d in ('lfd_ros', 'mujoco', 'numpy')}


def _plain(v):
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, float):
        return repr(v)          # exact: 0.1 and 0.10000000000000002 differ
    return v


def plan_hash(plan_params):
    """SHA-256 (hex, 16 digits) of the plan's parameters ``{field: value}`` (order-free;
    tuples and lists alike, floats exactly)."""
    text = json.dumps({k: _plain(v) for k, v in sorted(plan_params.items())},
                      sort_keys=True, separators=(',', ':'))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def demo_fingerprint(task, scene, plan_params, seed, n_demos, versions=None, extra=None):
    """The fingerprint of ``n_demos`` demonstrations of ``task`` on ``scene`` with the
    plan ``plan_params`` (every field, defaults included) and ``seed``; ``extra``: other
    settings that change what is recorded (e.g. the F/T path), compared as well."""
    return {'format': FORMAT, 'task': str(task), 'scene': str(scene),
            'extra': {k: _plain(v) for k, v in sorted((extra or {}).items())},
            'plan_hash': plan_hash(plan_params),
            'plan': {k: _plain(v) for k, v in sorted(plan_params.items())},
            'seed': int(seed), 'n_demos': int(n_demos),
            'versions': dict(code_versions() if versions is None else versions)}


#: the fields that must agree for a reuse ('plan' is covered by its hash)
_KEYS = ('format', 'task', 'scene', 'plan_hash', 'seed', 'n_demos', 'extra', 'versions')


def reuse_mismatch(recorded, wanted):
    """None when bags with the fingerprint ``recorded`` can stand for ``wanted``, else a
    short reason naming the first field that differs (or that nothing was recorded)."""
    if not recorded:
        return 'no fingerprint recorded'
    for k in _KEYS:
        if recorded.get(k) != wanted.get(k):
            return f'{k} differs ({recorded.get(k)!r} recorded, {wanted.get(k)!r} wanted)'
    return None


def write_fingerprint(bag_root, fingerprint, model_path=None):
    """Write ``fingerprint`` (plus the model file it was learned into, if any) to
    ``bag_root/fingerprint.json``; returns the path."""
    os.makedirs(bag_root, exist_ok=True)
    path = os.path.join(bag_root, FILE_NAME)
    data = dict(fingerprint)
    if model_path is not None:
        data['model'] = os.path.abspath(model_path)
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as f:
        json.dump(data, f, indent=1, sort_keys=True)
    os.replace(tmp, path)           # never a half-written fingerprint
    return path


def read_fingerprint(bag_root):
    """The fingerprint in ``bag_root`` (dict), or None when absent or unreadable."""
    try:
        with open(os.path.join(bag_root, FILE_NAME), encoding='utf-8') as f:
            data = json.load(f)
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def remove_fingerprint(bag_root):
    """Forget the fingerprint (before the bags are rewritten: a crash then leaves none)."""
    try:
        os.remove(os.path.join(bag_root, FILE_NAME))
    except FileNotFoundError:
        pass
