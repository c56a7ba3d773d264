"""The model file: a learned task (:class:`lfd_ros.core.model.LfDModel`) in one file.

File format (``.npz``, loadable with numpy alone, no pickle)::

    format        'lfd_ros.io.model_file'            (0-d str array)
    version       2                           (format version; files of every earlier
                                               version load)
    meta          JSON: task, selection, stiffness params and model (diagonal | full),
                  learner config, provenance
                  (source bags, their custom data, created time, lfd_ros version),
                  timings of the learning phases, n_demos
    dmp/<key>     every array of PoseDMP.to_arrays()
    mean/t, mean/position, mean/quaternion, mean/wrench   the inferred mean demonstration
    sigma         (n, 12) sigma(t), SIGMA_DIMS order (absent for a single demonstration)
    covariance    (n, 6) off-diagonal covariances of position and rotation vector
                  (stiffness model full only; version 2)
    constraint    (n, 4) the identified constraint frame (confidence-weighted normal,
                  confidence; lfd_ros.core.constraint_frame), contact tasks; version 2

Version history: 1 (diagonal stiffness only), 2 (``covariance``, ``dmp/weights_covariance``
and ``meta.stiffness_model``; ``constraint``, ``dmp/weights_constraint``; a version-1 file
is a diagonal model without a constraint frame).

Everything a rollout needs is inside; nothing refers back to the bags. This module does
the file I/O only (:func:`save_model`, :func:`load_model`); the model itself is pure
(:mod:`lfd_ros.core.model`, re-exported here with its names).
"""
import datetime
import json
import os
from dataclasses import fields

import numpy as np

from lfd_ros.core import model as _model
from lfd_ros.core.demonstration import Demonstration
from lfd_ros.core.dmp import PoseDMP
from lfd_ros.core.model import CSV_COLUMNS, STIFFNESS_MODES, Reproduction
from lfd_ros.core.stiffness import StiffnessParams

__all__ = ['MODEL_FORMAT', 'MODEL_VERSION', 'ModelError', 'LfDModel', 'Reproduction',
           'STIFFNESS_MODES', 'CSV_COLUMNS', 'save_model', 'load_model']

MODEL_FORMAT = 'lfd_ros.io.model_file'
MODEL_VERSION = 2


class ModelError(ValueError):
    """A model file that cannot be used; the message names the file."""


class LfDModel(_model.LfDModel):
    """:class:`lfd_ros.core.model.LfDModel` with its file I/O as methods
    (``model.save(path)``, ``LfDModel.load(path)``: :func:`save_model`, :func:`load_model`).
    """

    @classmethod
    def from_model(cls, model):
        """The same model (shared arrays) as this class."""
        if isinstance(model, cls):
            return model
        return cls(**{f.name: getattr(model, f.name) for f in fields(_model.LfDModel)})

    def save(self, path):
        """Write the model to ``path`` exactly (no suffix added)."""
        return save_model(self, path)

    @classmethod
    def load(cls, path):
        """Read a model file; ModelError naming the file for anything wrong with it."""
        return load_model(path, cls)


def save_model(model, path):
    """Write ``model`` (:class:`LfDModel`) to ``path`` exactly (no suffix added); returns
    ``path``."""
    meta = dict(model.meta)
    meta.update(task=model.task, selection=[float(v) for v in model.selection],
                stiffness=model.stiffness_params.__dict__,
                stiffness_model=model.stiffness_model,
                saved=datetime.datetime.now(datetime.timezone.utc).isoformat())
    arrays = {'format': np.array(MODEL_FORMAT), 'version': np.array(MODEL_VERSION),
              'meta': np.array(json.dumps(meta, default=_json_default))}
    for k, v in model.dmp.to_arrays().items():
        arrays['dmp/' + k] = np.asarray(v)
    arrays.update({'mean/t': model.mean.t, 'mean/position': model.mean.position,
                   'mean/quaternion': model.mean.quaternion, 'mean/wrench': model.mean.wrench})
    if model.sigma is not None:
        arrays['sigma'] = model.sigma
    for name in ('covariance', 'constraint'):
        if getattr(model, name) is not None:
            arrays[name] = getattr(model, name)
    for k, v in arrays.items():
        if v.dtype.kind == 'f' and not np.all(np.isfinite(v)):
            raise ModelError(f'{path}: refusing to write non-finite values in {k}')
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + '.tmp'
    with open(tmp, 'wb') as f:  # file object: numpy must not append '.npz'
        np.savez_compressed(f, **arrays)
    os.replace(tmp, path)
    return path


def load_model(path, cls=None):
    """Read a model file into ``cls`` (default :class:`LfDModel`, the file-capable one);
    ModelError naming the file for anything wrong with it."""
    cls = LfDModel if cls is None else cls
    if not os.path.isfile(path):
        raise ModelError(f'{path}: no such model file')
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - zip/npy errors of several kinds
        raise ModelError(f'{path}: not an lfd_ros model file ({exc})') from None
    if str(arrays.get('format', '')) != MODEL_FORMAT:
        raise ModelError(f'{path}: not an lfd_ros model file (format field missing)')
    version = int(arrays['version'])
    if version > MODEL_VERSION:
        raise ModelError(f'{path}: model format version {version} is newer than this '
                         f'lfd_ros understands ({MODEL_VERSION}); upgrade lfd_ros')
    meta = json.loads(str(arrays['meta']))
    dmp = PoseDMP.from_arrays({k[4:]: v for k, v in arrays.items() if k.startswith('dmp/')})
    mean = Demonstration(t=arrays['mean/t'], position=arrays['mean/position'],
                         quaternion=arrays['mean/quaternion'], wrench=arrays['mean/wrench'],
                         source='mean')
    sp = StiffnessParams(**meta.get('stiffness', {}))
    try:
        return cls(dmp=dmp, mean=mean, sigma=arrays.get('sigma'), stiffness_params=sp,
                   task=meta.get('task', ''),
                   selection=np.asarray(meta.get('selection', [0] * 6), dtype=float),
                   meta=meta, stiffness_model=meta.get('stiffness_model', 'diagonal'),
                   covariance=arrays.get('covariance'),
                   constraint=arrays.get('constraint'))
    except ValueError as exc:
        raise ModelError(f'{path}: {exc}') from None


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)
