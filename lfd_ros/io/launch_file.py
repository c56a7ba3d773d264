"""The subset of ros2 launch's YAML format that lfd_ros' launch files use, read without
the ``launch`` package (not on PyPI): ``lfd-launch`` runs what this returns, and on a ROS
install ``ros2 launch lfd_ros <file>`` reads the same files.

Supported, and nothing else (anything else is refused with a line naming it)::

    launch:
    - arg: {name: task, default: drawing, description: ...}
    - node:
        pkg: lfd_ros
        exec: lfd_sim
        name: lfd_sim            # optional
        namespace: arm           # optional
        param:
        - {name: scene, value: whiteboard}
        - {from: $(find-pkg-share lfd_ros)/config/sim.yaml}
        remap:
        - {from: cmd_vel, to: spacenav/twist}

Substitutions in any string: ``$(var NAME)`` (a declared ``arg``) and
``$(find-pkg-share lfd_ros)``. A parameter value that held a substitution is read as
YAML after substitution (``$(var rate)`` -> 100.0, a double), as ros2 launch does.
Pure: no rclpy.
"""
import os
import re
from dataclasses import dataclass, field

import yaml

__all__ = ['LaunchError', 'LaunchNode', 'parse_launch', 'load_launch', 'PACKAGE']

PACKAGE = 'lfd_ros'
_SUBST = re.compile(r'\$\(([^()]*)\)')
_NODE_KEYS = {'pkg', 'exec', 'name', 'namespace', 'param', 'remap'}
_ARG_KEYS = {'name', 'default', 'description'}


class LaunchError(ValueError):
    """A launch file or argument this reader does not accept (names what and where)."""


@dataclass
class LaunchNode:
    executable: str
    name: str = None
    namespace: str = None
    params: dict = field(default_factory=dict)       # name -> value
    params_files: list = field(default_factory=list)
    remap: dict = field(default_factory=dict)


def _share_dir():
    """The directory holding lfd_ros' config/ and launch/ (the source tree, or
    share/lfd_ros of an install)."""
    from lfd_ros.io.params import config_dir
    return os.path.dirname(os.path.normpath(config_dir()))


def _substitute(value, args, where):
    if not isinstance(value, str):
        return value

    def one(m):
        parts = m.group(1).split()
        if len(parts) == 2 and parts[0] == 'var':
            if parts[1] not in args:
                raise LaunchError(f'{where}: $(var {parts[1]}): no arg {parts[1]!r} declared')
            return str(args[parts[1]])
        if len(parts) == 2 and parts[0] == 'find-pkg-share':
            if parts[1] != PACKAGE:
                raise LaunchError(f'{where}: $(find-pkg-share {parts[1]}): only {PACKAGE} '
                                  'is known without ros2 launch')
            return _share_dir()
        raise LaunchError(f'{where}: substitution $({m.group(1)}) is not supported (only '
                          '$(var NAME) and $(find-pkg-share lfd_ros))')
    return _SUBST.sub(one, value)


def _param_value(value, args, where):
    out = _substitute(value, args, where)
    if isinstance(value, str) and _SUBST.search(value):
        out = yaml.safe_load(out) if out.strip() else out
    if isinstance(out, list):
        return [_param_value(v, args, where) for v in out]
    return out


def _mapping(entry, keys, where):
    if not isinstance(entry, dict):
        raise LaunchError(f'{where}: expected a mapping, got {type(entry).__name__}')
    unknown = set(entry) - keys
    if unknown:
        raise LaunchError(f'{where}: unsupported key(s) {", ".join(sorted(unknown))} '
                          f'(supported: {", ".join(sorted(keys))})')
    return entry


def parse_launch(text, overrides=None, source='<launch>'):
    """``(nodes, args)`` of a launch file's text: the :class:`LaunchNode` list and the
    arguments' values (defaults, then ``overrides`` {name: value}). LaunchError names
    an unknown tag, key, substitution or argument, or a missing one."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise LaunchError(f'{source}: not YAML: {exc}') from None
    if not isinstance(doc, dict) or set(doc) != {'launch'} or \
            not isinstance(doc['launch'], list):
        raise LaunchError(f'{source}: expected one top-level "launch:" list')
    args, declared, nodes = {}, [], []
    overrides = dict(overrides or {})
    for i, item in enumerate(doc['launch']):
        where = f'{source}: launch[{i}]'
        if not isinstance(item, dict) or len(item) != 1:
            raise LaunchError(f'{where}: expected one tag (arg or node)')
        tag, body = next(iter(item.items()))
        if tag == 'arg':
            body = _mapping(body, _ARG_KEYS, f'{where} (arg)')
            name = body.get('name')
            if not name:
                raise LaunchError(f'{where} (arg): no name')
            declared.append(name)
            if name in overrides:
                args[name] = overrides.pop(name)
            elif 'default' in body:
                args[name] = _substitute(str(body['default']), args, where)
            else:
                raise LaunchError(f'{source}: argument {name!r} has no default: give it as '
                                  f'{name}:=VALUE')
        elif tag == 'node':
            nodes.append(_node(_mapping(body, _NODE_KEYS, f'{where} (node)'), args, where))
        else:
            raise LaunchError(f'{where}: tag {tag!r} is not supported (only arg and node)')
    if overrides:
        raise LaunchError(f'{source}: unknown argument(s) {", ".join(sorted(overrides))} '
                          f'(declared: {", ".join(declared) or "none"})')
    return nodes, args


def _node(body, args, where):
    for key in ('pkg', 'exec'):
        if key not in body:
            raise LaunchError(f'{where} (node): no {key}')
    pkg = _substitute(body['pkg'], args, where)
    if pkg != PACKAGE:
        raise LaunchError(f'{where} (node): pkg {pkg!r}: only {PACKAGE} executables can be '
                          'started without ros2 launch')
    node = LaunchNode(_substitute(body['exec'], args, where),
                      _substitute(body.get('name'), args, where),
                      _substitute(body.get('namespace'), args, where))
    for j, p in enumerate(body.get('param') or ()):
        w = f'{where} (node {node.executable}) param[{j}]'
        if isinstance(p, dict) and set(p) == {'from'}:
            path = os.path.expanduser(_substitute(p['from'], args, w))
            if not os.path.isfile(path):
                raise LaunchError(f'{w}: params file {path} not found')
            node.params_files.append(path)
        elif isinstance(p, dict) and set(p) == {'name', 'value'}:
            node.params[p['name']] = _param_value(p['value'], args, w)
        else:
            raise LaunchError(f'{w}: expected {{name, value}} or {{from}}, got {p!r}')
    for j, r in enumerate(body.get('remap') or ()):
        w = f'{where} (node {node.executable}) remap[{j}]'
        _mapping(r, {'from', 'to'}, w)
        if set(r) != {'from', 'to'}:
            raise LaunchError(f'{w}: expected from and to')
        node.remap[_substitute(r['from'], args, w)] = _substitute(r['to'], args, w)
    return node


def load_launch(path, overrides=None):
    """:func:`parse_launch` of a file; ``path`` may also name a file in lfd_ros'
    launch/ directory (``teach.launch.yaml``)."""
    if not os.path.isfile(path):
        candidate = os.path.join(_share_dir(), 'launch', path)
        if os.path.isfile(candidate):
            path = candidate
        else:
            raise LaunchError(f'{path}: no such launch file (nor in {os.path.dirname(candidate)})')
    with open(path, encoding='utf-8') as f:
        return parse_launch(f.read(), overrides, source=path)
