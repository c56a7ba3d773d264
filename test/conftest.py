"""Test tiers, applied here and nowhere else (markers registered in setup.cfg).

``processes``: the test starts node processes (lfd_ros.experiment.processes.NodeProcess,
directly or through a ProcessGroup, or lfd-experiment, which starts them) and talks to
them over DDS. ``slow``: longer than about 10 s even in-process.

``bash scripts/test.sh --fast`` runs ``-m "not processes and not slow"``; the full run
(no ``--fast``) is the README's and CI's. A test that starts a node process without the
``processes`` marker fails with a message naming this file, so the fast tier cannot
silently grow process tests.

Also here: the fixtures several modules share (:func:`model_path`).
"""
import os

import pytest

#: modules in which every test starts node processes
PROCESS_MODULES = {
    'test_check_robot', 'test_controller_topics', 'test_experiment',
    'test_ft_calibrate_node', 'test_learner_node', 'test_namespace', 'test_safety_topics',
    'test_phase_stopping_topics', 'test_pipeline_integration', 'test_playback',
    'test_robot_adapter_topics',
    'test_sim_node', 'test_teleop_topics', 'test_teleop_keyboard', 'test_workflow',
}

#: the process tests of modules that also hold in-process tests: module -> test names
#: (without the parametrization)
PROCESS_TESTS = {
    'test_collision_reflex': {
        'test_push_below_is_yielded_to_and_above_stops_the_arm_and_recovers'},
    'test_crisp': {'test_playback_crisp_streams',
                   'test_arrival_timing_from_the_crisp_streams_reproduces_watering'},
    'test_demonstrator': {'test_two_drawing_demonstrations_over_topics',
                          'test_two_sessions_from_one_seed_give_identical_bags'},
    'test_full_stiffness': {'test_a_push_along_and_across_the_spread'},
    'test_realtime': {'test_controller_and_sim_threads_get_the_settings',
                      'test_refused_priority_and_memory_lock_warn_and_the_controller_runs_on',
                      'test_overruns_are_counted_and_warned_about_once_per_stats_period'},
    'test_recorder': {'test_signal_mid_recording_leaves_complete_bag',
                      'test_stop_service_indices_and_malformed_input',
                      'test_publisher_dies_mid_demo',
                      'test_demo_session_begins_on_motion_ends_when_still_and_is_discarded',
                      'test_start_waits_for_the_first_messages_and_refuses_without_them'},
    'test_launch': {'test_each_file_starts_its_nodes_and_they_connect'},
    'test_view': {'test_the_window_shows_the_arm_and_changes_when_it_moves',
                  'test_a_mouse_drag_guides_the_arm_in_teach_mode_and_the_sensor_reads_no_contact'},
    'test_tasks': {'test_a_plugin_task_is_demonstrated_and_learned_by_the_nodes'},
}

#: in-process tests longer than about 10 s: module -> test names (none at present: the
#: longest in-process tests take a few seconds)
SLOW_TESTS = {
}


def _module(item):
    return item.module.__name__.rpartition('.')[2]


def _name(item):
    return getattr(item, 'originalname', None) or item.name.partition('[')[0]


def pytest_collection_modifyitems(config, items):
    for item in items:
        mod, name = _module(item), _name(item)
        if mod in PROCESS_MODULES or name in PROCESS_TESTS.get(mod, ()):
            item.add_marker(pytest.mark.processes)
        if name in SLOW_TESTS.get(mod, ()):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(autouse=True)
def _process_tests_are_marked(request, monkeypatch):
    """A test without the ``processes`` marker may not start a node process."""
    if request.node.get_closest_marker('processes') is not None:
        return
    from lfd_ros.experiment import processes

    def refuse(self, name, *args, **kwargs):
        raise RuntimeError(f'{request.node.nodeid} starts the node process {name!r}: list '
                           'it under PROCESS_MODULES or PROCESS_TESTS in test/conftest.py')
    monkeypatch.setattr(processes.NodeProcess, '__init__', refuse)


@pytest.fixture(scope='session')
def model_path(tmp_path_factory):
    """The watering model learned from lfd_ros/data/example_demos/watering with the
    learner's defaults (once per run; the playback, phase-stopping and namespace tests
    read it)."""
    from lfd_ros.pipeline import learn_from_paths
    examples = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            'lfd_ros', 'data', 'example_demos', 'watering')
    out = str(tmp_path_factory.mktemp('model') / 'watering.npz')
    learn_from_paths([examples], out, task='watering')
    return out
