"""Build C sources of lfd_ros into a throw-away shared library and load it with ctypes.

For the unit tests of the pure C parts of the 1 kHz paths (``lfd_ros/core/control/csrc``):
each test compares a C function with its Python reference on the same inputs, so it needs
the C compiled on its own, without rcl or Python's C API. ``build(sources)`` compiles once
per test session (cached by the sources' contents) and skips the test where there is no C
compiler (the package then runs the Python paths; the C ones are never used).
"""
import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CSRC = os.path.join(ROOT, 'lfd_ros', 'core', 'control', 'csrc')
_cache = {}

#: ctypes type of a float64 array argument (C-contiguous)
DOUBLES = np.ctypeslib.ndpointer(dtype=np.float64, flags='C_CONTIGUOUS')


def build(sources, extra_args=()):
    """ctypes.CDLL of ``sources`` (paths relative to csrc/, or absolute) compiled with
    ``-O2 -shared -fPIC``; skips the calling test without a C compiler."""
    cc = os.environ.get('CC') or shutil.which('gcc') or shutil.which('cc')
    if cc is None:
        pytest.skip('no C compiler (the C paths are optional; the Python ones run)')
    paths = [s if os.path.isabs(s) else os.path.join(CSRC, s) for s in sources]
    h = hashlib.sha1()
    for p in paths + sorted(os.path.join(CSRC, f) for f in os.listdir(CSRC)
                            if f.endswith('.h')):
        with open(p, 'rb') as f:
            h.update(f.read())
    h.update(' '.join(extra_args).encode())
    key = h.hexdigest()
    if key not in _cache:
        out = os.path.join(tempfile.mkdtemp(prefix='lfd_cbuild_'), f'lib_{key[:12]}.so')
        cmd = [cc, '-O2', '-std=c99', '-Wall', '-Werror', '-shared', '-fPIC', '-I', CSRC,
               *paths, '-o', out, '-lm', *extra_args]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode:
            raise AssertionError(f'{" ".join(cmd)} failed:\n{res.stderr}')
        _cache[key] = ctypes.CDLL(out)
    return _cache[key]
