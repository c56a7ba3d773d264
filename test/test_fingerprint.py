"""The reuse decision of lfd-experiment (issue 22): bags and a model are reused only when
their recorded fingerprint matches what the run would demonstrate, field by field."""
import json
import os

import pytest

from lfd_ros.experiment.fingerprint import (demo_fingerprint, plan_hash, read_fingerprint,
                                            remove_fingerprint, reuse_mismatch,
                                            write_fingerprint)

V = {'lfd_ros': '0.1.0', 'mujoco': '3.2.0', 'numpy': '2.0.0'}
PLAN = {'segments': 4, 'press_n': 5.0, 'start': (0.5, 0.0, 0.4)}


def _fp(**kw):
    args = dict(task='drawing', scene='whiteboard', plan_params=PLAN, seed=0, n_demos=5,
                versions=V, extra={'ft': 'compensated'})
    args.update(kw)
    return demo_fingerprint(**args)


def test_the_same_demonstrations_match_and_survive_the_file(tmp_path):
    fp = _fp()
    assert reuse_mismatch(fp, _fp()) is None
    path = write_fingerprint(str(tmp_path), fp, model_path=str(tmp_path / 'model.npz'))
    assert os.path.basename(path) == 'fingerprint.json'
    back = read_fingerprint(str(tmp_path))
    assert back['model'] == str(tmp_path / 'model.npz')
    assert reuse_mismatch(back, _fp()) is None          # the extra 'model' key is ignored
    remove_fingerprint(str(tmp_path))
    assert read_fingerprint(str(tmp_path)) is None
    remove_fingerprint(str(tmp_path))                   # absent: no error


@pytest.mark.parametrize('change, field', [
    ({'seed': 1}, 'seed'),
    ({'n_demos': 2}, 'n_demos'),
    ({'scene': 'whiteboard_tilted'}, 'scene'),
    ({'task': 'drawing_tilted'}, 'task'),
    ({'plan_params': dict(PLAN, segments=2)}, 'plan_hash'),          # --quick's plan
    ({'plan_params': dict(PLAN, press_n=5.000000001)}, 'plan_hash'),  # exact floats
    ({'extra': {'ft': 'raw'}}, 'extra'),
    ({'versions': dict(V, mujoco='3.3.0')}, 'versions'),
])
def test_any_difference_refuses_the_reuse_and_names_the_field(change, field):
    why = reuse_mismatch(_fp(), _fp(**change))
    assert why is not None and why.startswith(field)


def test_missing_or_broken_fingerprint_is_no_reuse(tmp_path):
    assert reuse_mismatch(None, _fp()) == 'no fingerprint recorded'
    assert read_fingerprint(str(tmp_path / 'nowhere')) is None
    (tmp_path / 'fingerprint.json').write_text('{not json')
    assert read_fingerprint(str(tmp_path)) is None
    (tmp_path / 'fingerprint.json').write_text(json.dumps([1, 2]))
    assert read_fingerprint(str(tmp_path)) is None


def test_plan_hash_ignores_order_and_tuple_or_list():
    a = plan_hash({'x': 1.0, 'p': (0.1, 0.2)})
    assert a == plan_hash({'p': [0.1, 0.2], 'x': 1.0})
    assert a != plan_hash({'x': 1.0, 'p': (0.1, 0.3)})
    assert len(a) == 16


def test_the_experiments_fingerprint_follows_quick_and_seed():
    """RobotExperiment.demo_fingerprint: the plan's defaults, --quick's overrides."""
    from argparse import Namespace
    from lfd_ros.experiment.robot import RobotExperiment
    args = Namespace(out='unused', quick=False, demos=None, seed=0, ft='compensated')
    full = RobotExperiment('drawing', args).demo_fingerprint()
    again = RobotExperiment('drawing', args).demo_fingerprint()
    quick = RobotExperiment('drawing', Namespace(**dict(vars(args), quick=True)))
    seed1 = RobotExperiment('drawing', Namespace(**dict(vars(args), seed=1)))
    assert reuse_mismatch(full, again) is None
    assert full['n_demos'] == 5 and full['scene'] == 'whiteboard'
    assert reuse_mismatch(full, quick.demo_fingerprint()).startswith(('plan_hash', 'n_demos'))
    assert reuse_mismatch(full, seed1.demo_fingerprint()).startswith('seed')
